"""PLY reader: ASCII, binary little and big endian; float or double coordinates;
colours as uchar or float; other elements (faces, edges) are skipped.

Binary vertices are read a block at a time (`np.fromfile` into a structured array of
_BLOCK_VERTICES) and cast column by column into the preallocated float32 result, so
that a 20-million-point file never exists twice in memory.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .cloud import CloudReadError, PointCloud, make_cloud, parse_count
from .text import parse_numbers

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_COLOR_NAMES = (("red", "r", "diffuse_red"), ("green", "g", "diffuse_green"), ("blue", "b", "diffuse_blue"))
_CONFIDENCE_NAMES = ("confidence", "quality", "scalar_confidence")
MAX_HEADER_BYTES = 1 << 20
_BLOCK_VERTICES = 1 << 20  # binary vertices read at a time (15 MB for xyz + rgb)


@dataclass
class _Element:
    name: str
    count: int
    properties: list  # (name, numpy type code) ; a list property has type None

    def dtype(self, order: str) -> np.dtype:
        return np.dtype([(name, order + code) for name, code in self.properties])

    @property
    def has_lists(self) -> bool:
        return any(code is None for _, code in self.properties)


def _read_header(path, f, file_size: int):
    head = f.read(min(MAX_HEADER_BYTES, file_size))
    if not head:
        raise CloudReadError(path, "empty file")
    if not head.startswith(b"ply"):
        raise CloudReadError(path, "not a PLY file (it does not start with 'ply')")
    end = head.find(b"end_header")
    if end < 0:
        raise CloudReadError(path, "PLY header has no 'end_header' line (truncated or not a PLY)")
    body_start = head.find(b"\n", end) + 1
    if body_start == 0:
        body_start = len(head)
    fmt, elements = None, []
    for raw in head[:end].decode("ascii", "replace").splitlines()[1:]:
        words = raw.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3:
            elements.append(_Element(words[1], parse_count(path, words[2], f"'element {words[1]}' count"), []))
        elif words[0] == "property" and elements:
            if len(words) == 5 and words[1] == "list":
                elements[-1].properties.append((words[4], None))
            elif len(words) == 3 and words[1] in _TYPES:
                elements[-1].properties.append((words[2], _TYPES[words[1]]))
            else:
                raise CloudReadError(path, f"unsupported PLY property line {raw.strip()!r}")
        else:
            raise CloudReadError(path, f"malformed PLY header line {raw.strip()!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise CloudReadError(path, f"unknown PLY format {fmt!r}")
    vertex = next((e for e in elements if e.name == "vertex"), None)
    if vertex is None:
        raise CloudReadError(path, "PLY has no 'vertex' element")
    names = [p for p, _ in vertex.properties]
    if not all(a in names for a in "xyz"):
        raise CloudReadError(path, f"PLY vertices have no x y z properties (found {names})")
    if vertex.has_lists:
        raise CloudReadError(path, "PLY vertices with list properties are not supported")
    return fmt, elements, vertex, body_start


def _pick(names, candidates):
    return next((c for c in candidates if c in names), None)


def _cloud(path, blocks, n: int, types: dict, count_note):
    """Fill the float32 outputs straight from blocks of (structured or plain) columns:
    `blocks` yields (first row, {name: column}); `types` maps each name to its type."""
    names = list(types)
    xyz = np.empty((n, 3), dtype=np.float32)
    rgb = [_pick(names, c) for c in _COLOR_NAMES]
    colors = None if None in rgb else np.empty((n, 3), dtype=np.dtype(types[rgb[0]]).type)
    conf = _pick(names, _CONFIDENCE_NAMES)
    confidence = None if conf is None else np.empty(n, dtype=np.dtype(types[conf]).type)
    for start, columns in blocks:
        rows = slice(start, start + len(columns["x"]))
        for i, axis in enumerate("xyz"):
            xyz[rows, i] = columns[axis]
        if colors is not None:
            for i, name in enumerate(rgb):
                colors[rows, i] = columns[name]
        if confidence is not None:
            confidence[rows] = columns[conf]
    return make_cloud(path, xyz, colors, confidence, count_note)


def _skip_lines(data: bytes, start: int, lines: int) -> int:
    """Position just after `lines` more newlines from `start` (or -1 when there are fewer)."""
    pos, chunk = start, 1 << 24
    while lines > 0:
        if pos >= len(data):
            return -1
        block = data[pos : pos + chunk]
        found = block.count(b"\n")
        if found < lines:
            lines -= found
            pos += len(block)
            continue
        view = np.frombuffer(block, dtype=np.uint8)
        return pos + int(np.flatnonzero(view == 10)[lines - 1]) + 1
    return pos


def _read_ascii(path, f, elements, vertex):
    data = f.read()
    pos = 0
    for element in elements:
        if element is vertex:
            break
        pos = _skip_lines(data, pos, element.count)
        if pos < 0:
            raise CloudReadError(path, f"truncated: the body ends inside the '{element.name}' element")
    end = _skip_lines(data, pos, vertex.count)
    if end < 0:  # the last line may lack its newline
        end = len(data)
    block = data[pos:end]
    names = [p for p, _ in vertex.properties]
    rows, notes = parse_numbers(path, block, len(names))
    if len(rows) < vertex.count:
        raise CloudReadError(path, f"header says {vertex.count} vertices but the body holds {len(rows)} rows")
    columns = {name: rows[:vertex.count, i] for i, name in enumerate(names)}
    return _cloud(path, [(0, columns)], vertex.count, {name: rows.dtype for name in names}, notes)


def read_ply(path, **options) -> PointCloud:
    file_size = os.path.getsize(path)
    with open(path, "rb") as f:
        fmt, elements, vertex, body_start = _read_header(path, f, file_size)
        f.seek(body_start)
        if vertex.count == 0:
            raise CloudReadError(path, "0 points: the header declares 0 vertices")
        if fmt == "ascii":
            return _read_ascii(path, f, elements, vertex)
        order = "<" if fmt == "binary_little_endian" else ">"
        offset = body_start
        for element in elements:
            if element is vertex:
                break
            if element.has_lists:
                raise CloudReadError(path, f"cannot skip the list element '{element.name}' stored before the vertices")
            offset += element.count * element.dtype(order).itemsize
        dtype = vertex.dtype(order)
        available = file_size - offset
        if vertex.count * dtype.itemsize > available:
            raise CloudReadError(
                path, f"truncated: header says {vertex.count} vertices ({vertex.count * dtype.itemsize} bytes) "
                f"but only {max(available, 0)} bytes follow the header")
        f.seek(offset)

        def blocks():
            for start in range(0, vertex.count, _BLOCK_VERTICES):
                count = min(_BLOCK_VERTICES, vertex.count - start)
                table = np.fromfile(f, dtype=dtype, count=count)
                if len(table) < count:  # the file shrank after its size was checked
                    raise CloudReadError(path, f"truncated: the body ends after {start + len(table)} vertices")
                yield start, table

        return _cloud(path, blocks(), vertex.count, {name: dtype[name] for name in dtype.names}, [])
