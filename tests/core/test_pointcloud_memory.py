"""Readers that work a block at a time (so that a 20M-point file is never held twice) must
give exactly what one pass over the whole file gives; and the fixed-point text writer
must write what it is given, to its precision. (Peak memory itself is measured by
`benchmarks/bench_readers.py --memory`, on 20M points, not here.)"""

import re

import numpy as np
import pytest

from model_runtime.pointcloud import ply, read_cloud, text, write_ply, write_xyz
from model_runtime.pointcloud.writers import format_rows

RNG = np.random.default_rng(7)
XYZ = RNG.uniform(-30, 30, (1000, 3)).astype(np.float32)
COLORS = RNG.random((1000, 3))


def _same(a, b):
    np.testing.assert_array_equal(a.xyz, b.xyz)
    for name in ("colors", "confidence"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None)
        if x is not None:
            np.testing.assert_array_equal(x, y)
    assert a.warnings == b.warnings


@pytest.mark.parametrize("binary", [True, False])
def test_ply_in_small_blocks_equals_one_block(tmp_path, monkeypatch, binary):
    path = write_ply(tmp_path / "c.ply", XYZ, COLORS, confidence=RNG.random(1000), binary=binary)
    whole = read_cloud(path)
    monkeypatch.setattr(ply, "_BLOCK_VERTICES", 7)  # 143 blocks, the last one short
    _same(read_cloud(path), whole)
    np.testing.assert_allclose(whole.xyz, XYZ, atol=1e-6 * 30 if not binary else 0)


def test_ply_file_cut_inside_a_later_block(tmp_path, monkeypatch):
    path = write_ply(tmp_path / "c.ply", XYZ)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 100])
    monkeypatch.setattr(ply, "_BLOCK_VERTICES", 7)
    with pytest.raises(ValueError, match="truncated"):
        read_cloud(path)


@pytest.mark.parametrize("block", [1, 5, 64, 1000])
def test_text_in_small_blocks_equals_one_block(tmp_path, monkeypatch, block):
    plain = write_xyz(tmp_path / "c.xyz", XYZ, COLORS)
    lines = plain.read_bytes().split(b"\n")
    lines[10] = b"1 2 oops"  # malformed rows in different blocks, a blank line, no final newline
    lines[500] = b"4 5"
    lines[700] = b""
    messy = tmp_path / "m.txt"
    messy.write_bytes(b"# comment\n" + b"\n".join(lines).rstrip(b"\n"))
    header = tmp_path / "h.xyz"
    header.write_bytes(b"X Y Z red green blue\n" + plain.read_bytes())
    expected = {p: read_cloud(p) for p in (plain, messy, header)}
    monkeypatch.setattr(text, "_BLOCK_BYTES", block)
    for path, whole in expected.items():
        _same(read_cloud(path), whole)
    assert expected[messy].warnings == ["2 malformed rows skipped (first at line 12)"]
    assert len(expected[messy]) == 1000 - 3  # two malformed rows and a blank line
    np.testing.assert_allclose(expected[plain].xyz, XYZ, atol=1e-6 * 30)
    np.testing.assert_allclose(expected[plain].colors, np.rint(COLORS * 255) / 255, atol=1e-6)


def test_text_colour_guess_looks_at_every_row(tmp_path, monkeypatch):
    rows = np.concatenate([XYZ, RNG.integers(0, 256, (1000, 3))], axis=1)
    rows[-1, 4] = -3  # one row far from the start says these are not colours
    path = tmp_path / "n.xyz"
    path.write_bytes(format_rows([(rows[:, i], 3 if i < 3 else 0) for i in range(6)]))
    monkeypatch.setattr(text, "_BLOCK_BYTES", 100)
    assert read_cloud(path).colors is None


@pytest.mark.parametrize("decimals", [0, 1, 3, 6, 7])
def test_fixed_point_text_reads_back_to_its_precision(decimals):
    values = np.concatenate([RNG.normal(0, 5, 3000), RNG.normal(0, 5e4, 1000), RNG.uniform(-1e-3, 1e-3, 1000),
                             [0.0, -0.0, 1e-12, -1e-12, 999.5, 1000.0, -1e5, 123456789.0]])
    body = format_rows([(values, decimals), (b"k", 0), (np.arange(len(values)), 0)], separator=b",")
    rows = body.split(b"\n")
    assert rows[-1] == b"" and len(rows) == len(values) + 1
    number = re.compile(rb"-?\d+\.\d{%d}" % decimals if decimals else rb"-?\d+")
    for i, (value, row) in enumerate(zip(values, rows)):
        token, constant, index = row.split(b",")
        assert number.fullmatch(token) and not re.match(rb"-?0\d", token), token  # no padding left over
        assert abs(float(token) - value) <= 0.5 * 10.0**-decimals * (1 + 1e-9) + 1e-9 * abs(value)
        assert constant == b"k" and int(index) == i
    assert b"-0\n" not in body and not re.search(rb"-0\.0*,", body)  # no negative zero


def test_fixed_point_refuses_what_int64_cannot_hold():
    with pytest.raises(ValueError, match="too large"):
        format_rows([(np.array([1e13]), 6)])
