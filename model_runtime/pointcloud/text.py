"""Text tables of points: XYZ / TXT / CSV / PTS (whitespace, comma or semicolon;
optional header; optional colour columns), and the number parser that the ASCII
bodies of PLY and PCD share.

Speed: `np.fromstring(..., sep=" ")` parses a whole body in C (several times faster
than `np.loadtxt`). Only when the body is not a clean grid of numbers (a malformed
or short row, a blank line, text in a number column) do we fall back to a per-line
parser that skips and counts the bad rows.
"""

from __future__ import annotations

import gzip
import re
import warnings as _warnings
from pathlib import Path

import numpy as np

from .cloud import CloudReadError, PointCloud, make_cloud

_AXIS_NAMES = {
    axis: (axis, f"p{axis}", f"p{axis}_world", f"{axis}_world", f"pos_{axis}", f"{axis}_m", f"//{axis}")
    for axis in "xyz"
}
_COLOR_NAMES = (("r", "red", "diffuse_red"), ("g", "green", "diffuse_green"), ("b", "blue", "diffuse_blue"))
_CONFIDENCE_NAMES = ("confidence", "conf", "quality")


def _is_number(token: bytes) -> bool:
    try:
        float(token)
        return True
    except ValueError:
        return False


def _split(line: bytes, delimiter: bytes | None) -> list[bytes]:
    if delimiter is None:
        return line.split()
    return [t.strip() for t in line.split(delimiter)]


def guess_delimiter(line: bytes) -> bytes | None:
    for delimiter in (b",", b";", b"\t"):
        if delimiter in line:
            return None if delimiter == b"\t" else delimiter
    return None


def _line_count(body: bytes) -> int:
    lines = body.count(b"\n")
    tail = body[body.rfind(b"\n") + 1 :]
    return lines + (1 if tail.strip() else 0)


def _drop_columns(body: bytes, ncols: int, drop: set[int], delimiter: bytes | None) -> bytes:
    """Remove text columns (e.g. Aria's graph_uid) with one regular expression over the body."""
    field_re = rb"[^,\n]*" if delimiter == b"," else rb"[^;\n]*" if delimiter == b";" else rb"\S+"
    sep_re = re.escape(delimiter) if delimiter else rb"[ \t]+"
    parts = [field_re if i in drop else b"(" + field_re + b")" for i in range(ncols)]
    pattern = re.compile(rb"^[ \t]*" + sep_re.join(parts) + rb"[ \t\r]*$", re.M)
    kept = b" ".join(b"\\%d" % (k + 1) for k in range(ncols - len(drop)))
    return pattern.sub(kept, body)


def _parse_slowly(source, body: bytes, ncols: int, delimiter, drop: set[int], line_offset: int):
    """Per-line parse that keeps the good rows and counts the malformed ones."""
    rows, bad, first_bad = [], 0, None
    keep = [i for i in range(ncols) if i not in drop]
    for number, line in enumerate(body.split(b"\n"), start=line_offset + 1):
        if not line.strip():
            continue
        tokens = _split(line, delimiter)
        try:
            if len(tokens) != ncols:
                raise ValueError
            rows.append([float(tokens[i]) for i in keep])
        except ValueError:
            bad += 1
            first_bad = first_bad or number
    notes = [f"{bad} malformed rows skipped (first at line {first_bad})"] if bad else []
    if not rows:
        raise CloudReadError(source, f"0 valid points ({bad} malformed rows, first at line {first_bad})")
    return np.asarray(rows, dtype=np.float64).reshape(-1, len(keep)), notes


def parse_numbers(source, body: bytes, ncols: int, *, delimiter: bytes | None = None,
                  drop: set[int] = frozenset(), line_offset: int = 0):
    """Rows of `ncols` fields → (rows, ncols - len(drop)) float64 and warnings.

    `drop` names text columns to discard; `line_offset` is the number of lines before
    `body` in the file, so that messages point at the right line.
    """
    drop = set(drop)
    expected = _line_count(body)
    if expected == 0:
        raise CloudReadError(source, "0 points: the body holds no rows")
    fast = body
    if drop:
        fast = _drop_columns(fast, ncols, drop, delimiter)
    if delimiter:
        fast = fast.replace(delimiter, b" ")
    width = ncols - len(drop)
    with _warnings.catch_warnings():
        _warnings.simplefilter("error", DeprecationWarning)  # numpy warns when it stops early
        try:
            values = np.fromstring(fast, dtype=np.float64, sep=" ")
        except (DeprecationWarning, ValueError):
            values = None
    del fast
    if values is not None and values.size == expected * width:
        return values.reshape(expected, width), []
    return _parse_slowly(source, body, ncols, delimiter, drop, line_offset)


def _column(names: list[str], candidates) -> int | None:
    for name in candidates:
        if name in names:
            return names.index(name)
    return None


def _looks_like_colors(block: np.ndarray) -> bool:
    finite = block[np.isfinite(block).all(axis=1)]
    if finite.size == 0 or finite.min() < 0:
        return False
    return finite.max() <= 1.0 or (finite.max() <= 255.0 and np.all(finite == np.round(finite)))


def read_table(source, data: bytes):
    """A text table → (column names or None, float64 rows, warnings).

    Comment lines (#, //) at the top are skipped; a first row with any non-number is a
    header; columns that hold text in the first data row (ids, uuids) are dropped.
    """
    pos, header, skipped = 0, None, 0
    while True:  # skip comments and blank lines, find the header if any
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end
        line = data[pos:end].strip()
        if pos >= len(data):
            raise CloudReadError(source, "empty file: no rows")
        if not line or line.startswith(b"#") or (line.startswith(b"//") and header is None and b"," not in line):
            pos, skipped = end + 1, skipped + 1
            continue
        break
    delimiter = guess_delimiter(line)
    tokens = _split(line, delimiter)
    if not all(_is_number(t) for t in tokens):
        header = [t.decode("utf-8", "replace").strip().strip('"').lower() for t in tokens]
        pos, skipped = end + 1, skipped + 1
        end = data.find(b"\n", pos)
        first = data[pos : len(data) if end < 0 else end].strip()
        if not first:
            raise CloudReadError(source, "0 points: a header and no rows")
        tokens = _split(first, delimiter)
    elif len(tokens) == 1 and tokens[0].isdigit():  # .pts: a count line, then the points
        pos, skipped = end + 1, skipped + 1
        end = data.find(b"\n", pos)
        tokens = _split(data[pos : len(data) if end < 0 else end].strip(), delimiter)
    ncols = len(tokens)
    drop = {i for i, t in enumerate(tokens) if not _is_number(t)}
    if header is not None and len(header) != ncols:
        raise CloudReadError(source, f"the header names {len(header)} columns but row 1 has {ncols}")
    if ncols - len(drop) < 3:
        raise CloudReadError(source, f"need at least 3 numeric columns (x y z), found {ncols - len(drop)}")
    rows, notes = parse_numbers(source, data[pos:], ncols, delimiter=delimiter, drop=drop, line_offset=skipped)
    names = None if header is None else [n for i, n in enumerate(header) if i not in drop]
    return names, rows, notes


def open_bytes(path) -> bytes:
    """A file's bytes, gunzipped when the name ends in .gz."""
    path = Path(path)
    try:
        if path.name.lower().endswith(".gz"):
            with gzip.open(path, "rb") as f:
                return f.read()
        return path.read_bytes()
    except (OSError, EOFError, gzip.BadGzipFile) as error:
        raise CloudReadError(path, f"cannot read the file ({error})") from None


def cloud_from_table(source, names, rows: np.ndarray, notes, *, pts_layout: bool = False) -> PointCloud:
    """Pick xyz, colours and confidence out of a parsed table by name or by position."""
    colors = confidence = None
    if names:
        axes = [_column(names, _AXIS_NAMES[a]) for a in "xyz"]
        if None in axes:
            axes = [0, 1, 2]
            notes = notes + [f"no x/y/z column names in {names}; using the first three columns"]
        rgb = [_column(names, c) for c in _COLOR_NAMES]
        if None not in rgb:
            colors = rows[:, rgb]
        conf = _column(names, _CONFIDENCE_NAMES)
        if conf is not None:
            confidence = rows[:, conf]
    else:
        axes = [0, 1, 2]
        start = 4 if pts_layout and rows.shape[1] >= 7 else 3  # .pts: x y z intensity r g b
        if rows.shape[1] >= start + 3 and _looks_like_colors(rows[:, start : start + 3]):
            colors = rows[:, start : start + 3]
    return make_cloud(source, rows[:, axes], colors, confidence, notes)


def read_text(path, **options) -> PointCloud:
    """XYZ / TXT / CSV / PTS (optionally .gz)."""
    names, rows, notes = read_table(path, open_bytes(path))
    return cloud_from_table(path, names, rows, notes, pts_layout=str(path).lower().endswith(".pts"))
