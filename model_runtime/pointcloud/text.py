"""Text tables of points: XYZ / TXT / CSV / PTS (whitespace, comma or semicolon;
optional header; optional colour columns), and the number parser that the ASCII
bodies of PLY and PCD share.

Speed: `np.fromstring(..., sep=" ")` parses a block of rows in C (several times faster
than `np.loadtxt`). Only when a block is not a clean grid of numbers (a malformed or
short row, a blank line, text in a number column) do we fall back to a per-line
parser that skips and counts the bad rows.

Memory: bodies are parsed a block of lines at a time into preallocated outputs, and a
plain (not gzipped) XYZ/TXT/PTS file is streamed from disk, its lines counted first,
so that a 20-million-point file is never held as text and as float64 at once.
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


_BLOCK_BYTES = 1 << 22  # text parsed at a time: a few MB of temporaries


def _parse_slowly(source, body: bytes, ncols: int, delimiter, drop: set[int], line_offset: int):
    """Per-line parse that keeps the good rows and counts the malformed ones:
    → (rows (M, kept columns) float64, malformed rows, line of the first or None)."""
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
    return np.asarray(rows, dtype=np.float64).reshape(-1, len(keep)), bad, first_bad


def _parse_block(source, block: bytes, ncols: int, delimiter, drop: set[int], line_offset: int):
    """One block of whole lines → (rows float64, malformed rows, line of the first)."""
    expected = _line_count(block)
    fast = block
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
        return values.reshape(expected, width), 0, None
    return _parse_slowly(source, block, ncols, delimiter, drop, line_offset)


def _blocks_of(body: bytes, size: int = _BLOCK_BYTES):
    """`body` in pieces of whole lines, about `size` bytes each."""
    start = 0
    while start < len(body):
        end = body.find(b"\n", min(start + size, len(body)) - 1)
        end = len(body) if end < 0 else end + 1
        yield body[start:end]
        start = end


def _parse_into(source, blocks, expected: int, ncols: int, outputs, *, delimiter=None, drop=frozenset(),
                line_offset: int = 0):
    """Parse blocks of whole lines (`expected` lines in all) into preallocated outputs:
    `outputs` is [(indices of kept columns, array (expected, len(indices)))]. → (rows
    filled, warnings); raises when no row is valid."""
    drop = set(drop)
    filled = bad = 0
    first_bad = None
    for block in blocks:
        rows, block_bad, block_first = _parse_block(source, block, ncols, delimiter, drop, line_offset)
        rows = rows[: expected - filled]  # a file that grew since its lines were counted
        for columns, out in outputs:
            out[filled:filled + len(rows)] = rows[:, columns]
        filled += len(rows)
        bad += block_bad
        first_bad = first_bad or block_first
        line_offset += block.count(b"\n")
    if filled == 0:
        raise CloudReadError(source, f"0 valid points ({bad} malformed rows, first at line {first_bad})")
    return filled, [f"{bad} malformed rows skipped (first at line {first_bad})"] if bad else []


def parse_numbers(source, body: bytes, ncols: int, *, delimiter: bytes | None = None,
                  drop: set[int] = frozenset(), line_offset: int = 0, dtype=np.float64):
    """Rows of `ncols` fields → (rows, ncols - len(drop)) of `dtype`, and warnings.

    `drop` names text columns to discard; `line_offset` is the number of lines before
    `body` in the file, so that messages point at the right line.
    """
    expected = _line_count(body)
    if expected == 0:
        raise CloudReadError(source, "0 points: the body holds no rows")
    width = ncols - len(set(drop))
    rows = np.empty((expected, width), dtype=dtype)
    filled, notes = _parse_into(source, _blocks_of(body), expected, ncols, [(list(range(width)), rows)],
                                delimiter=delimiter, drop=drop, line_offset=line_offset)
    return rows[:filled], notes


def _column(names: list[str], candidates) -> int | None:
    for name in candidates:
        if name in names:
            return names.index(name)
    return None


def _looks_like_colors(block: np.ndarray) -> bool:
    """Whether three columns hold colours (0..1, or whole numbers 0..255), judged on their
    finite rows; a million rows at a time, so that a huge table is not copied whole."""
    low, high, whole, seen = np.inf, -np.inf, True, False
    for start in range(0, len(block), 1 << 20):
        finite = block[start:start + (1 << 20)]
        finite = finite[np.isfinite(finite).all(axis=1)]
        if finite.size:
            seen = True
            low, high = min(low, float(finite.min())), max(high, float(finite.max()))
            whole = whole and bool(np.all(finite == np.round(finite)))
    if not seen or low < 0:
        return False
    return high <= 1.0 or (high <= 255.0 and whole)


def read_table(source, data: bytes):
    """A text table → (column names or None, float64 rows, warnings).

    Comment lines (#, //) at the top are skipped; a first row with any non-number is a
    header; columns that hold text in the first data row (ids, uuids) are dropped.
    """
    pos, names, ncols, delimiter, drop, skipped = _layout(source, data)
    rows, notes = parse_numbers(source, data[pos:], ncols, delimiter=delimiter, drop=drop, line_offset=skipped)
    return names, rows, notes


def _layout(source, data: bytes):
    """How a table is laid out, from its first lines → (where the rows start, names of
    the kept columns or None, columns per row, delimiter, dropped columns, lines skipped)."""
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
    names = None if header is None else [n for i, n in enumerate(header) if i not in drop]
    return pos, names, ncols, delimiter, drop, skipped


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


def _roles(names, width: int, notes, pts_layout: bool):
    """Which columns are x y z, colours and confidence → (axes, rgb or None, confidence
    column or None, whether rgb is only a guess to check on the values, notes)."""
    if names:
        axes = [_column(names, _AXIS_NAMES[a]) for a in "xyz"]
        if None in axes:
            axes = [0, 1, 2]
            notes = notes + [f"no x/y/z column names in {names}; using the first three columns"]
        rgb = [_column(names, c) for c in _COLOR_NAMES]
        return axes, None if None in rgb else rgb, _column(names, _CONFIDENCE_NAMES), False, notes
    start = 4 if pts_layout and width >= 7 else 3  # .pts: x y z intensity r g b
    rgb = list(range(start, start + 3)) if width >= start + 3 else None
    return [0, 1, 2], rgb, None, rgb is not None, notes


def cloud_from_table(source, names, rows: np.ndarray, notes, *, pts_layout: bool = False) -> PointCloud:
    """Pick xyz, colours and confidence out of a parsed table by name or by position."""
    axes, rgb, conf, guessed, notes = _roles(names, rows.shape[1], notes, pts_layout)
    colors = None if rgb is None else rows[:, rgb]
    if guessed and not _looks_like_colors(colors):
        colors = None
    return make_cloud(source, rows[:, axes], colors, None if conf is None else rows[:, conf], notes)


def read_text(path, **options) -> PointCloud:
    """XYZ / TXT / CSV / PTS (optionally .gz)."""
    pts_layout = str(path).lower().endswith(".pts")
    if not Path(path).name.lower().endswith(".gz"):
        return _stream_text(path, pts_layout)
    names, rows, notes = read_table(path, open_bytes(path))
    return cloud_from_table(path, names, rows, notes, pts_layout=pts_layout)


_HEAD_BYTES = 1 << 20  # enough for any header and first row


def _stream_text(path, pts_layout: bool) -> PointCloud:
    """A plain text table read from disk a block at a time: its lines are counted in a
    first pass, then parsed straight into float32 xyz (and colours, confidence), so that
    neither the text nor a float64 table of the whole file is ever held."""
    try:
        with open(path, "rb") as f:
            head = f.read(_HEAD_BYTES)
            pos, names, ncols, delimiter, drop, skipped = _layout(path, head)
            width = ncols - len(drop)
            f.seek(pos)
            expected = _count_lines(f)
            if expected == 0:
                raise CloudReadError(path, "0 points: the body holds no rows")
            axes, rgb, conf, guessed, notes = _roles(names, width, [], pts_layout)
            xyz = np.empty((expected, 3), np.float32)
            outputs = [(axes, xyz)]
            colors = confidence = None
            if rgb is not None:
                colors = np.empty((expected, 3), np.float32)
                outputs.append((rgb, colors))
            if conf is not None:
                confidence = np.empty((expected, 1), np.float32)
                outputs.append(([conf], confidence))
            f.seek(pos)
            filled, parse_notes = _parse_into(path, _file_blocks(f), expected, ncols, outputs,
                                              delimiter=delimiter, drop=drop, line_offset=skipped)
    except OSError as error:
        raise CloudReadError(path, f"cannot read the file ({error})") from None
    xyz = xyz[:filled]
    colors = None if colors is None else colors[:filled]
    if guessed and not _looks_like_colors(colors):
        colors = None
    if colors is not None and _whole_bytes(colors):
        colors = _as_bytes(colors)  # 0..255: a quarter of the memory, and the cheaper normalisation
    confidence = None if confidence is None else confidence[:filled, 0]
    return make_cloud(path, xyz, colors, confidence, parse_notes + notes)


def _whole_bytes(values: np.ndarray) -> bool:
    """Whether every value is a whole number 0..255 (and none is NaN)."""
    return all(bool(np.all((part >= 0) & (part <= 255) & (part == np.round(part))))
               for part in (values[i:i + (1 << 20)] for i in range(0, len(values), 1 << 20)))


def _as_bytes(values: np.ndarray) -> np.ndarray:
    out = np.empty(values.shape, np.uint8)
    for i in range(0, len(values), 1 << 20):
        out[i:i + (1 << 20)] = values[i:i + (1 << 20)]
    return out


def _count_lines(f) -> int:
    """Lines from the file position to the end, as _line_count counts them."""
    lines, tail = 0, b""
    while block := f.read(_BLOCK_BYTES):
        lines += block.count(b"\n")
        cut = block.rfind(b"\n")
        tail = block[cut + 1:] if cut >= 0 else tail + block
        tail = tail[-256:] if tail.strip() else b""  # only whether it is blank matters
    return lines + (1 if tail.strip() else 0)


def _file_blocks(f, size: int = _BLOCK_BYTES):
    """The rest of a file in pieces of whole lines, about `size` bytes each."""
    carry = b""
    while block := f.read(size):
        block = carry + block
        cut = block.rfind(b"\n") + 1
        if cut == 0:
            carry = block
            continue
        carry = block[cut:]
        yield block[:cut]
    if carry:
        yield carry
