"""Writers: PLY (binary or ASCII), PCD (ASCII or binary), XYZ, and the Aria semi-dense
CSV.GZ that the training scenes use.

Text is formatted by a vectorised fixed-point formatter (digits computed with integer
arithmetic on whole columns) because `np.savetxt` formats row by row, which is far
too slow for generating thousands of scenes.
"""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np

ARIA_COLUMNS = ("uid", "graph_uid", "px_world", "py_world", "pz_world", "inv_dist_std", "dist_std")
_GRAPH_UID = b"00000000-0000-0000-0000-000000000000"  # one SLAM graph for a whole synthetic scene


def _check_finite(name: str, values: np.ndarray) -> None:
    if not np.isfinite(values).all():
        raise ValueError(f"{name} holds NaN or inf values; only finite values can be written")


def _fixed_point(values, decimals: int) -> np.ndarray:
    """Numbers → (N, W) uint8 ASCII; 0 bytes mark padding that the caller removes."""
    values = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(values)
    if not finite.all():  # written as nan / inf / -inf, as numpy and PCL do
        return _with_non_finite(values, finite, decimals)
    scale = 10**decimals
    v = np.rint(np.abs(values) * scale).astype(np.int64)
    negative = (values < 0) & (v != 0)
    whole, frac = np.divmod(v, scale)
    top = int(whole.max(initial=0))
    width = max(1, len(str(top)))
    powers = 10 ** np.arange(width - 1, -1, -1, dtype=np.int64)
    digits = (whole[:, None] // powers) % 10
    ndigits = 1 + (whole[:, None] >= 10 ** np.arange(1, width, dtype=np.int64)).sum(axis=1) if width > 1 else np.ones(len(v), int)
    is_pad = np.arange(width)[None, :] < (width - ndigits)[:, None]
    int_chars = np.where(is_pad, 0, digits + 48).astype(np.uint8)
    parts = [np.where(negative, ord("-"), 0).astype(np.uint8)[:, None], int_chars]
    if decimals:
        fpowers = 10 ** np.arange(decimals - 1, -1, -1, dtype=np.int64)
        parts.append(np.full((len(v), 1), ord("."), np.uint8))
        parts.append(((frac[:, None] // fpowers) % 10 + 48).astype(np.uint8))
    return np.hstack(parts)


def _with_non_finite(values, finite, decimals):
    table = _fixed_point(np.where(finite, values, 0.0), decimals)
    if table.shape[1] < 4:
        table = np.hstack([table, np.zeros((len(table), 4 - table.shape[1]), np.uint8)])
    for word, where in ((b"nan", np.isnan(values)), (b"inf", values == np.inf), (b"-inf", values == -np.inf)):
        table[where] = 0
        table[np.ix_(where, np.arange(len(word)))] = np.frombuffer(word, np.uint8)
    return table


def format_rows(columns, separator: bytes = b" ") -> bytes:
    """Columns (arrays with their decimals, or one bytes constant) → text rows ending in \\n."""
    n = next(len(c) for c, _ in columns if not isinstance(c, bytes))
    blocks = []
    for i, (column, decimals) in enumerate(columns):
        if i:
            blocks.append(np.full((n, len(separator)), np.frombuffer(separator, np.uint8), np.uint8))
        if isinstance(column, bytes):
            blocks.append(np.broadcast_to(np.frombuffer(column, np.uint8), (n, len(column))))
        else:
            blocks.append(_fixed_point(column, decimals))
    blocks.append(np.full((n, 1), 10, np.uint8))
    table = np.hstack(blocks).ravel()
    return table[table != 0].tobytes()


def write_semidense_csv(path, xyz, inv_dist_std, dist_std) -> Path:
    """Aria's `semidense_points.csv.gz`: uid, graph_uid, px/py/pz_world, inv_dist_std, dist_std."""
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    inv_dist_std = np.broadcast_to(np.asarray(inv_dist_std, dtype=np.float64), (len(xyz),))
    dist_std = np.broadcast_to(np.asarray(dist_std, dtype=np.float64), (len(xyz),))
    for name, values in (("xyz", xyz), ("inv_dist_std", inv_dist_std), ("dist_std", dist_std)):
        _check_finite(name, values)
    body = format_rows(
        [(np.arange(len(xyz)), 0), (_GRAPH_UID, 0), (xyz[:, 0], 6), (xyz[:, 1], 6), (xyz[:, 2], 6),
         (inv_dist_std, 6), (dist_std, 6)],
        separator=b",",
    ) if len(xyz) else b""
    path = Path(path)
    with gzip.open(path, "wb", compresslevel=3) as f:  # level 3: near-best size, much faster than 9
        f.write(",".join(ARIA_COLUMNS).encode() + b"\n")
        f.write(body)
    return path


def _ply_vertex_dtype(colors, double: bool, big_endian: bool, confidence) -> np.dtype:
    order = ">" if big_endian else "<"
    coord = f"{order}f8" if double else f"{order}f4"
    fields = [("x", coord), ("y", coord), ("z", coord)]
    if colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    if confidence is not None:
        fields += [("confidence", f"{order}f4")]
    return np.dtype(fields)


_PLY_TYPE = {"f4": "float", "f8": "double", "u1": "uchar"}


def write_ply(path, xyz, colors=None, *, confidence=None, binary: bool = True,
              big_endian: bool = False, double: bool = False) -> Path:
    """A PLY of vertices only; colours (N,3) in [0,1] are stored as uchar."""
    xyz = np.asarray(xyz).reshape(-1, 3)
    dtype = _ply_vertex_dtype(colors, double, big_endian, confidence)
    fmt = ("binary_big_endian" if big_endian else "binary_little_endian") if binary else "ascii"
    header = [b"ply", b"format " + fmt.encode() + b" 1.0", b"comment written by model_runtime.pointcloud",
              b"element vertex %d" % len(xyz)]
    for name in dtype.names:
        header.append(b"property %s %s" % (_PLY_TYPE[dtype[name].str[1:]].encode(), name.encode()))
    header.append(b"end_header\n")
    rgb = None if colors is None else np.rint(np.clip(np.asarray(colors, float), 0, 1) * 255).astype(np.uint8)
    path = Path(path)
    with open(path, "wb") as f:
        f.write(b"\n".join(header))
        if binary:
            table = np.empty(len(xyz), dtype=dtype)
            table["x"], table["y"], table["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
            if rgb is not None:
                table["red"], table["green"], table["blue"] = rgb.T
            if confidence is not None:
                table["confidence"] = confidence
            table.tofile(f)
        elif len(xyz):
            columns = [(xyz[:, i], 6) for i in range(3)]
            if rgb is not None:
                columns += [(rgb[:, i], 0) for i in range(3)]
            if confidence is not None:
                columns += [(np.asarray(confidence), 6)]
            f.write(format_rows(columns))
    return path


def write_pcd(path, xyz, *, binary: bool = False) -> Path:
    """A PCD v0.7 of x y z float32 (ASCII or binary)."""
    xyz = np.asarray(xyz, dtype=np.float32).reshape(-1, 3)
    n = len(xyz)
    header = (f"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\n"
              f"TYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\n"
              f"DATA {'binary' if binary else 'ascii'}\n").encode()
    path = Path(path)
    with open(path, "wb") as f:
        f.write(header)
        if binary:
            xyz.astype("<f4").tofile(f)
        elif n:
            f.write(format_rows([(xyz[:, i], 6) for i in range(3)]))
    return path


def write_xyz(path, xyz, colors=None, *, separator: bytes = b" ") -> Path:
    """A text table x y z [r g b] with no header."""
    xyz = np.asarray(xyz).reshape(-1, 3)
    columns = [(xyz[:, i], 6) for i in range(3)]
    if colors is not None:
        rgb = np.rint(np.clip(np.asarray(colors, float), 0, 1) * 255)
        columns += [(rgb[:, i], 0) for i in range(3)]
    path = Path(path)
    path.write_bytes(format_rows(columns, separator) if len(xyz) else b"")
    return path
