"""LZF decompression (liblzf's format), as used by PCD's `binary_compressed` bodies.

Pure Python over bytearrays: literal runs and non-overlapping back-references are
single slice copies, so the loop runs once per token, not once per byte (PCL's
112k-point room scan, 1.3 MB unpacked, decodes in well under a second).
"""

from __future__ import annotations


class LZFError(ValueError):
    pass


def decompress(data: bytes, expected_size: int) -> bytes:
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        ctrl = data[i]
        i += 1
        if ctrl < 32:  # a run of ctrl + 1 literal bytes
            run = ctrl + 1
            if i + run > n:
                raise LZFError("literal run past the end of the compressed data")
            out += data[i : i + run]
            i += run
            continue
        length = ctrl >> 5  # a back-reference: length - 2 (7 means "read one more byte")
        if length == 7:
            if i >= n:
                raise LZFError("back-reference past the end of the compressed data")
            length += data[i]
            i += 1
        if i >= n:
            raise LZFError("back-reference past the end of the compressed data")
        distance = ((ctrl & 0x1F) << 8) + data[i] + 1
        i += 1
        length += 2
        start = len(out) - distance
        if start < 0:
            raise LZFError("back-reference before the start of the output")
        if distance >= length:
            out += out[start : start + length]
        else:  # overlapping copy: the pattern repeats
            pattern = out[start:]
            out += (pattern * (length // distance + 1))[:length]
        if len(out) > expected_size:
            break
    if len(out) != expected_size:
        raise LZFError(f"decompressed {len(out)} bytes, expected {expected_size}")
    return bytes(out)
