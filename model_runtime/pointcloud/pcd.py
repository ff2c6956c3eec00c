"""PCD reader (PCL's format, v0.5–0.7): DATA ascii, binary and binary_compressed (LZF,
stored field by field). Packed `rgb`/`rgba` fields become colours; NaN points of
organised clouds are dropped and counted.
"""

from __future__ import annotations

import os
import struct

import numpy as np

from . import lzf
from .cloud import CloudReadError, PointCloud, make_cloud, parse_count
from .text import parse_numbers

MAX_HEADER_LINES = 64
_KINDS = {"F": "f", "I": "i", "U": "u"}


def _read_header(path, f):
    header, lines = {}, 0
    while True:
        raw = f.readline(4096)
        lines += 1
        if not raw:
            raise CloudReadError(path, "empty file" if lines == 1 else "PCD header has no DATA line (truncated?)")
        if lines > MAX_HEADER_LINES:
            raise CloudReadError(path, "PCD header has no DATA line in its first 64 lines")
        words = raw.decode("ascii", "replace").split()
        if not words or words[0].startswith("#"):
            continue
        header[words[0].upper()] = words[1:]
        if words[0].upper() == "DATA":
            return header, f.tell(), lines


def _fields(path, header):
    names = header.get("FIELDS")
    if not names:
        raise CloudReadError(path, "PCD header has no FIELDS line")
    k = len(names)
    sizes = header.get("SIZE", [])
    types = header.get("TYPE", [])
    counts = header.get("COUNT", ["1"] * k)
    if not (len(sizes) == len(types) == len(counts) == k):
        raise CloudReadError(path, f"PCD header FIELDS/SIZE/TYPE/COUNT disagree ({k}, {len(sizes)}, {len(types)}, {len(counts)} entries)")
    fields = []
    for name, size, kind, count in zip(names, sizes, types, counts):
        size = parse_count(path, size, f"SIZE of {name}", 8)
        count = parse_count(path, count, f"COUNT of {name}", 1 << 16)
        if kind.upper() not in _KINDS or (kind.upper() == "F" and size not in (4, 8)) or size not in (1, 2, 4, 8):
            raise CloudReadError(path, f"PCD field {name} has unsupported TYPE {kind} SIZE {size}")
        fields.append((name, np.dtype(f"<{_KINDS[kind.upper()]}{size}"), max(count, 1)))
    if not all(a in names for a in "xyz"):
        raise CloudReadError(path, f"PCD has no x y z fields (found {names})")
    return fields


def _packed_rgb(values: np.ndarray) -> np.ndarray:
    """PCL packs rgb as 0x00RRGGBB in a float32 (or uint32); colours as uint8 (N,3)."""
    bits = np.ascontiguousarray(values).view(np.uint32) if values.dtype.itemsize == 4 else values.astype(np.uint32)
    return np.stack([(bits >> 16) & 255, (bits >> 8) & 255, bits & 255], axis=1).astype(np.uint8)


def _cloud(path, columns, notes):
    xyz = np.empty((len(columns["x"]), 3), dtype=np.float32)
    for i, axis in enumerate("xyz"):
        xyz[:, i] = columns[axis]
    colors = None
    for name in ("rgb", "rgba"):
        if name in columns:
            colors = _packed_rgb(columns[name])
    return make_cloud(path, xyz, colors, None, notes)


def read_pcd(path, **options) -> PointCloud:
    file_size = os.path.getsize(path)
    with open(path, "rb") as f:
        header, body_start, header_lines = _read_header(path, f)
        fields = _fields(path, header)
        point_bytes = sum(dtype.itemsize * count for _, dtype, count in fields)
        width = parse_count(path, (header.get("WIDTH") or ["0"])[0], "WIDTH")
        height = parse_count(path, (header.get("HEIGHT") or ["1"])[0], "HEIGHT")
        points = parse_count(path, (header.get("POINTS") or [str(width * height)])[0], "POINTS")
        data = (header.get("DATA") or [""])[0].lower()
        if points == 0:
            raise CloudReadError(path, "0 points: the header declares POINTS 0")
        if data == "ascii":
            columns, notes = _ascii(path, f.read(), fields, points, header_lines)
        elif data == "binary":
            need = points * point_bytes
            if need > file_size - body_start:
                raise CloudReadError(path, f"truncated: header says {points} points ({need} bytes) "
                                     f"but only {file_size - body_start} bytes follow the header")
            dtype = np.dtype([(n if n != "_" else f"_pad{i}", d, (c,) if c > 1 else ()) for i, (n, d, c) in enumerate(fields)])
            table = np.fromfile(f, dtype=dtype, count=points)
            columns, notes = {n: table[n] for n, _, _ in fields if n != "_"}, []
        elif data == "binary_compressed":
            columns, notes = _compressed(path, f.read(), fields, points, point_bytes)
        else:
            raise CloudReadError(path, f"unknown PCD DATA type {data!r}")
    return _cloud(path, columns, notes)


def _ascii(path, body, fields, points, header_lines):
    widths = [c for _, _, c in fields]
    rows, notes = parse_numbers(path, body, sum(widths), line_offset=header_lines)
    if len(rows) < points:
        raise CloudReadError(path, f"header says {points} points but the body holds {len(rows)} rows")
    if len(rows) > points:
        notes = notes + [f"{len(rows) - points} rows beyond the header's POINTS {points} ignored"]
        rows = rows[:points]
    columns, col = {}, 0
    for name, dtype, count in fields:
        if count == 1:
            value = rows[:, col]
            if name in ("rgb", "rgba"):  # the packed value written as a number
                value = value.astype(np.float32) if dtype.kind == "f" else value.astype(np.uint32)
            columns[name] = value
        col += count
    return columns, notes


def _compressed(path, body, fields, points, point_bytes):
    if len(body) < 8:
        raise CloudReadError(path, "truncated: the binary_compressed body has no size words")
    packed, unpacked = struct.unpack("<II", body[:8])
    if unpacked != points * point_bytes:
        raise CloudReadError(path, f"header says {points} points ({points * point_bytes} bytes) but the "
                             f"compressed body unpacks to {unpacked} bytes")
    if packed > len(body) - 8:
        raise CloudReadError(path, f"truncated: compressed body of {packed} bytes, only {len(body) - 8} present")
    try:
        raw = lzf.decompress(body[8 : 8 + packed], unpacked)
    except lzf.LZFError as error:
        raise CloudReadError(path, f"corrupt binary_compressed body ({error})") from None
    columns, offset = {}, 0
    for name, dtype, count in fields:  # stored field by field: all x, then all y, ...
        size = points * dtype.itemsize * count
        if name != "_" and count == 1:
            columns[name] = np.frombuffer(raw, dtype=dtype, count=points, offset=offset)
        offset += size
    return columns, []
