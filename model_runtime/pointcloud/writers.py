"""Writers: PLY (binary or ASCII), PCD (ASCII or binary), XYZ, and the Aria semi-dense
CSV.GZ that the training scenes use.

Text is formatted by a vectorised fixed-point formatter because `np.savetxt` formats
row by row, which is far too slow for generating thousands of scenes: whole columns
are split into groups of three digits with integer arithmetic, each group is looked
up in a table and stored as one uint32 into a byte table of fixed-width rows, some
thousands of rows at a time (so that the table stays in cache); the padding (0
bytes) is then deleted in one `bytes.translate`. Numbers read as "%.6f" does, but
rounded as np.rint(|x| · 10⁶) (a tie can differ in the last digit) and with no "-0".
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

try:  # ISA-L writes the same gzip format 3× faster than zlib at the same size; optional
    from isal import igzip as _gzip
except ImportError:
    import gzip as _gzip

ARIA_COLUMNS = ("uid", "graph_uid", "px_world", "py_world", "pz_world", "inv_dist_std", "dist_std")
_GRAPH_UID = b"00000000-0000-0000-0000-000000000000"  # one SLAM graph for a whole synthetic scene


def _check_finite(name: str, values: np.ndarray) -> None:
    if not np.isfinite(values).all():
        raise ValueError(f"{name} holds NaN or inf values; only finite values can be written")


def _digit_tables() -> dict:
    """Lookup tables of decimal digits, one integer per entry holding its digits as bytes:
    {digits (1, 2 or 3): (every digit, leading zeros as 0 bytes (padding) but a lone "0"
    kept, leading zeros and a lone "0" as padding)}. The 3-digit entries are uint32 whose
    4th byte is scratch, so that a whole column of triples is one store."""
    text = np.zeros((3, 1000, 4), np.uint8)
    for i in range(1000):
        text[0, i, :3] = list(b"%03d" % i)
        text[1, i, 3 - len(str(i)):3] = list(str(i).encode())
        if i:
            text[2, i] = text[1, i]
    return {1: text[:, :10, 2].copy(), 2: text[:, :100, 1:3].copy().view("<u2")[..., 0],
            3: text.view("<u4")[..., 0]}


_DIGITS = _digit_tables()
_STORE_TYPE = {1: "u1", 2: "<u2", 3: "<u4"}


def _write_digits(table: np.ndarray, at: int, numbers: np.ndarray, width: int, *, strip: bool) -> None:
    """Non-negative integers (< 10**width) as `width` decimal digits in byte columns
    at … at+width-1 of the C-contiguous uint8 `table`.

    The digits go a group at a time, from the left: a leading group of 1 or 2, then
    triples, each stored as one unaligned uint32 whose scratch byte lands on the next
    column; the next triple overwrites it, and after the last the caller must write
    that column later (a separator, a newline). strip: leading zeros become padding
    (the units digit always stays).
    """
    sizes = [width % 3] * (width % 3 > 0) + [3] * (width // 3)
    groups, rest = [], numbers.astype(np.int32) if width <= 9 else numbers  # int32 divides faster
    for size in reversed(sizes):  # least significant first
        above = rest // 10**size
        groups.append((size, rest - above * 10**size, above == 0))
        rest = above
    for k, (size, group, nothing_above) in enumerate(reversed(groups)):
        every, kept_zero, no_zero = _DIGITS[size]
        lead = kept_zero if k == len(groups) - 1 else no_zero  # the units group keeps a lone "0"
        if not strip:
            digits = every[group]
        elif k == 0:  # the leading group: nothing precedes it
            digits = lead[group]
        else:  # padding while nothing precedes
            digits = np.where(nothing_above, lead[group], every[group])
        np.ndarray((len(table),), _STORE_TYPE[size], buffer=table, offset=at, strides=(table.shape[1],))[...] = digits
        at += size


class _Numbers:
    """One column of finite numbers as fixed-point text: its width, and how to write it
    into a row table (0 bytes in it are padding that the caller removes)."""

    def __init__(self, values, decimals: int):
        values = np.asarray(values, dtype=np.float64)
        scale = 10**decimals
        magnitude = np.abs(values)
        if len(values) and float(magnitude.max()) * scale >= 2.0**62:  # the digits come from int64
            raise ValueError(f"values up to {float(magnitude.max()):g} are too large to write with {decimals} decimals")
        v = np.rint(magnitude * scale).astype(np.int64)
        self.whole = v // scale
        self.frac = v - self.whole * scale
        self.negative = (values < 0) & (v != 0)
        self.decimals = decimals
        self.sign_width = 1 if self.negative.any() else 0
        self.whole_width = len(str(int(self.whole.max(initial=0))))
        self.width = self.sign_width + self.whole_width + (1 + decimals if decimals else 0)

    def write(self, table: np.ndarray, at: int) -> None:
        """Write into byte columns at … at+width-1, and scratch into column at+width."""
        whole_at = at + self.sign_width
        _write_digits(table, whole_at, self.whole, self.whole_width, strip=True)
        if self.decimals:
            point = whole_at + self.whole_width
            _write_digits(table, point + 1, self.frac, self.decimals, strip=False)
            table[:, point] = ord(".")  # over the whole part's scratch byte
        if self.sign_width:
            table[:, at] = self.negative.view(np.uint8) * ord("-")


def _fixed_point(values, decimals: int) -> np.ndarray:
    """Numbers → (N, W) uint8 ASCII; 0 bytes mark padding that the caller removes."""
    values = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(values)
    if not finite.all():  # written as nan / inf / -inf, as numpy and PCL do
        return _with_non_finite(values, finite, decimals)
    column = _Numbers(values, decimals)
    table = np.empty((len(values), column.width + 1), np.uint8)  # + the scratch column
    column.write(table, 0)
    return table[:, :column.width]


def _with_non_finite(values, finite, decimals):
    table = _fixed_point(np.where(finite, values, 0.0), decimals)
    if table.shape[1] < 4:
        table = np.hstack([table, np.zeros((len(table), 4 - table.shape[1]), np.uint8)])
    for word, where in ((b"nan", np.isnan(values)), (b"inf", values == np.inf), (b"-inf", values == -np.inf)):
        table[where] = 0
        table[np.ix_(where, np.arange(len(word)))] = np.frombuffer(word, np.uint8)
    return table


_CHUNK_ROWS = 8192  # rows formatted at a time, so that the table and its temporaries stay in cache


def format_rows(columns, separator: bytes = b" ") -> bytes:
    """Columns (arrays with their decimals, or one bytes constant) → text rows ending in \\n."""
    n = next(len(c) for c, _ in columns if not isinstance(c, bytes))
    return b"".join(_format_chunk([(c if isinstance(c, bytes) else np.asarray(c)[i:i + _CHUNK_ROWS], d)
                                   for c, d in columns], separator) for i in range(0, n, _CHUNK_ROWS))


def _format_chunk(columns, separator: bytes) -> bytes:
    n = next(len(c) for c, _ in columns if not isinstance(c, bytes))
    parts = []  # finite columns are written straight into the table, the rest copied in
    for column, decimals in columns:
        if isinstance(column, bytes):
            parts.append(np.frombuffer(column, np.uint8))
        elif np.isfinite(column).all():
            parts.append(_Numbers(column, decimals))
        else:
            parts.append(_fixed_point(column, decimals))
    widths = [p.width if isinstance(p, _Numbers) else p.shape[-1] for p in parts]
    sep = np.frombuffer(separator, np.uint8)
    table = np.empty((n, sum(widths) + len(sep) * (len(parts) - 1) + 1), np.uint8)
    # Numbers go first, left to right: each writes one scratch byte past its end,
    # which the separator, constant or newline written afterwards covers.
    at, later = 0, []
    for i, (part, width) in enumerate(zip(parts, widths)):
        if i:
            later.append((at, sep))
            at += len(sep)
        if isinstance(part, _Numbers):
            part.write(table, at)
        else:
            later.append((at, part))  # bytes constants and columns with nan/inf
        at += width
    later.append((at, np.frombuffer(b"\n", np.uint8)))
    for at, block in later:
        table[:, at:at + block.shape[-1]] = block  # a 1-D block broadcasts down the rows
    # Drop the padding: bytes.translate deletes the 0 bytes faster than a boolean mask.
    return table.tobytes().translate(None, b"\0")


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
    # Level 1: the text is mostly digits, so higher levels shrink it by a few per cent
    # at twice the time. mtime 0 and no name: the same points give the same file.
    with open(path, "wb") as raw, _gzip.GzipFile(filename="", mode="wb", fileobj=raw, compresslevel=1, mtime=0) as f:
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
