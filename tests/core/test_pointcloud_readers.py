"""Readers per format: round trips through real files, and every kind of bad input."""

import gzip
import struct

import numpy as np
import pytest

from model_runtime.pointcloud import (
    SUPPORTED_EXTENSIONS, CloudReadError, read_cloud, write_pcd, write_ply, write_semidense_csv, write_xyz,
)
from model_runtime.pointcloud import lzf

RNG = np.random.default_rng(7)
XYZ = (RNG.normal(size=(500, 3)) * [4, 3, 1.2] + [10, -20, 1.4]).astype(np.float32)
COLORS = RNG.random((500, 3)).astype(np.float32)


def expect_error(path, *words, **options):
    with pytest.raises(CloudReadError) as caught:
        read_cloud(path, **options)
    message = str(caught.value)
    assert "\n" not in message and str(path) in message
    for word in words:
        assert word in message, message
    return message


# --- PLY ---------------------------------------------------------------------------------

@pytest.mark.parametrize("binary,big_endian,double", [
    (True, False, False), (True, True, False), (True, False, True), (True, True, True), (False, False, False)])
def test_ply_round_trip(tmp_path, binary, big_endian, double):
    path = write_ply(tmp_path / "c.ply", XYZ, COLORS, binary=binary, big_endian=big_endian, double=double)
    cloud = read_cloud(path)
    assert cloud.xyz.dtype == np.float32 and cloud.xyz.shape == XYZ.shape
    np.testing.assert_allclose(cloud.xyz, XYZ, atol=1e-5 if binary else 1e-5 * 30)
    assert cloud.colors.dtype == np.float32
    np.testing.assert_allclose(cloud.colors, np.rint(COLORS * 255) / 255, atol=1e-6)
    assert cloud.warnings == [] and cloud.source == str(path)


def test_ply_float_colours_and_faces_are_skipped(tmp_path):
    header = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
              "property float red\nproperty float green\nproperty float blue\n"
              "element face 1\nproperty list uchar int vertex_indices\nend_header\n")
    body = "0 0 0 1 0 0.5\n1 0 0 0 1 0\n0 1 0 0 0 1\n3 0 1 2\n"
    (tmp_path / "f.ply").write_text(header + body)
    cloud = read_cloud(tmp_path / "f.ply")
    np.testing.assert_array_equal(cloud.xyz, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_allclose(cloud.colors[0], [1, 0, 0.5])


def test_ply_binary_with_element_before_vertices(tmp_path):
    cam = np.zeros(2, dtype=[("a", "<f4"), ("b", "<i4")]).tobytes()
    vert = XYZ[:4].astype("<f4").tobytes()
    header = (b"ply\nformat binary_little_endian 1.0\nelement camera 2\nproperty float a\nproperty int b\n"
              b"element vertex 4\nproperty float x\nproperty float y\nproperty float z\nend_header\n")
    (tmp_path / "c.ply").write_bytes(header + cam + vert)
    np.testing.assert_array_equal(read_cloud(tmp_path / "c.ply").xyz, XYZ[:4])


def test_ply_bad_inputs(tmp_path):
    path = tmp_path / "empty.ply"
    path.write_bytes(b"")
    expect_error(path, "empty file")

    good = write_ply(tmp_path / "good.ply", XYZ).read_bytes()
    cut = tmp_path / "truncated.ply"
    cut.write_bytes(good[: len(good) - 100])
    expect_error(cut, "truncated", "500 vertices")

    lying = tmp_path / "lying.ply"
    lying.write_bytes(good.replace(b"element vertex 500", b"element vertex 501"))
    expect_error(lying, "truncated")

    huge = tmp_path / "huge.ply"
    huge.write_bytes(good.replace(b"element vertex 500", b"element vertex 999999999999999"))
    expect_error(huge, "truncated", "999999999999999")

    negative = tmp_path / "negative.ply"
    negative.write_bytes(good.replace(b"element vertex 500", b"element vertex -5"))
    expect_error(negative, "negative")

    text = write_ply(tmp_path / "a.ply", XYZ[:10], binary=False).read_bytes()
    short = tmp_path / "short.ply"
    short.write_bytes(text.replace(b"element vertex 10", b"element vertex 12"))
    expect_error(short, "header says 12 vertices", "10 rows")

    expect_error(write_ply(tmp_path / "zero.ply", XYZ[:0]), "0 vertices")
    (tmp_path / "noend.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\n")
    expect_error(tmp_path / "noend.ply", "end_header")
    (tmp_path / "notply.ply").write_bytes(b"hello world\n")
    expect_error(tmp_path / "notply.ply", "not a PLY")


def test_ply_nan_rows_are_dropped_and_counted(tmp_path):
    xyz = XYZ.copy()
    xyz[[3, 50, 60], 1] = np.nan
    xyz[7, 0] = np.inf
    for binary in (True, False):
        cloud = read_cloud(write_ply(tmp_path / f"n{binary}.ply", xyz, binary=binary))
        assert len(cloud) == 496 and cloud.warnings == ["4 rows with NaN/inf dropped"]
        assert np.isfinite(cloud.xyz).all()
    allbad = np.full((5, 3), np.nan, np.float32)
    expect_error(write_ply(tmp_path / "allnan.ply", allbad), "0 valid points")


# --- PCD ---------------------------------------------------------------------------------

def _lzf_literals(data: bytes) -> bytes:
    """A valid LZF stream made only of literal runs (no compression)."""
    out = bytearray()
    for start in range(0, len(data), 32):
        run = data[start : start + 32]
        out += bytes([len(run) - 1]) + run
    return bytes(out)


def _pcd_header(points: int, data: str, fields="x y z rgb", size="4 4 4 4", types="F F F F") -> bytes:
    return (f"# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {types}\nCOUNT 1 1 1 1\n"
            f"WIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {data}\n").encode()


def _packed(colors):
    rgb = np.rint(colors * 255).astype(np.uint32)
    return ((rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]).view(np.float32)


def test_lzf_overlapping_back_reference():
    stream = bytes([2]) + b"abc" + bytes([224, 0, 2])  # "abc", then 9 bytes from 3 back
    assert lzf.decompress(stream, 12) == b"abcabcabcabc"
    with pytest.raises(lzf.LZFError):
        lzf.decompress(bytes([224, 0, 200]), 9)  # reference before the start


@pytest.mark.parametrize("data", ["ascii", "binary", "binary_compressed"])
def test_pcd_round_trip_with_packed_rgb(tmp_path, data):
    n = len(XYZ)
    rgb = _packed(COLORS)
    if data == "ascii":
        rows = [f"{x:.6f} {y:.6f} {z:.6f} {c!r}" for (x, y, z), c in zip(XYZ.tolist(), rgb.tolist())]
        body = ("\n".join(rows) + "\n").encode()
    elif data == "binary":
        table = np.empty(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<f4")])
        table["x"], table["y"], table["z"], table["rgb"] = *XYZ.T, rgb
        body = table.tobytes()
    else:
        raw = b"".join(column.astype("<f4").tobytes() for column in (*XYZ.T, rgb))
        packed = _lzf_literals(raw)
        body = struct.pack("<II", len(packed), len(raw)) + packed
    path = tmp_path / "c.pcd"
    path.write_bytes(_pcd_header(n, data) + body)
    cloud = read_cloud(path)
    np.testing.assert_allclose(cloud.xyz, XYZ, atol=1e-5 if data != "ascii" else 1e-4)
    np.testing.assert_allclose(cloud.colors, np.rint(COLORS * 255) / 255, atol=1e-6)


def test_pcd_writer_round_trip(tmp_path):
    for binary in (True, False):
        cloud = read_cloud(write_pcd(tmp_path / f"w{binary}.pcd", XYZ, binary=binary))
        np.testing.assert_allclose(cloud.xyz, XYZ, atol=1e-5)
        assert cloud.colors is None


def test_pcd_bad_inputs(tmp_path):
    (tmp_path / "empty.pcd").write_bytes(b"")
    expect_error(tmp_path / "empty.pcd", "empty file")
    (tmp_path / "nodata.pcd").write_bytes(b"VERSION 0.7\nFIELDS x y z\n")
    expect_error(tmp_path / "nodata.pcd", "no DATA line")

    good = write_pcd(tmp_path / "g.pcd", XYZ, binary=True).read_bytes()
    (tmp_path / "cut.pcd").write_bytes(good[:-7])
    expect_error(tmp_path / "cut.pcd", "truncated", "500 points")
    (tmp_path / "huge.pcd").write_bytes(good.replace(b"POINTS 500", b"POINTS 88888888888888"))
    expect_error(tmp_path / "huge.pcd", "truncated", "88888888888888")
    (tmp_path / "word.pcd").write_bytes(good.replace(b"POINTS 500", b"POINTS many"))
    expect_error(tmp_path / "word.pcd", "not an integer")

    text = write_pcd(tmp_path / "t.pcd", XYZ[:10]).read_bytes()
    (tmp_path / "lies.pcd").write_bytes(text.replace(b"POINTS 10", b"POINTS 11"))
    expect_error(tmp_path / "lies.pcd", "header says 11 points", "10 rows")
    fewer = read_cloud(tmp_path / "t.pcd")  # the reference itself reads
    assert len(fewer) == 10
    (tmp_path / "more.pcd").write_bytes(text.replace(b"POINTS 10", b"POINTS 8"))
    assert read_cloud(tmp_path / "more.pcd").warnings == ["2 rows beyond the header's POINTS 8 ignored"]

    raw = XYZ[:4].T.astype("<f4").tobytes()
    header = _pcd_header(4, "binary_compressed", "x y z", "4 4 4", "F F F").replace(b"COUNT 1 1 1 1", b"COUNT 1 1 1")
    (tmp_path / "badsize.pcd").write_bytes(header + struct.pack("<II", 10, 99) + b"\0" * 10)
    expect_error(tmp_path / "badsize.pcd", "unpacks to 99 bytes")
    (tmp_path / "corrupt.pcd").write_bytes(header + struct.pack("<II", 3, len(raw)) + bytes([224, 0, 200]))
    expect_error(tmp_path / "corrupt.pcd", "corrupt binary_compressed")
    (tmp_path / "short.pcd").write_bytes(header + struct.pack("<II", 1000, len(raw)) + b"\0" * 10)
    expect_error(tmp_path / "short.pcd", "truncated")


def test_pcd_nan_points_of_organised_cloud(tmp_path):
    xyz = XYZ[:20].copy()
    xyz[::4] = np.nan
    cloud = read_cloud(write_pcd(tmp_path / "org.pcd", xyz, binary=True))
    assert len(cloud) == 15 and cloud.warnings == ["5 rows with NaN/inf dropped"]
    expect_error(write_pcd(tmp_path / "allnan.pcd", np.full((4, 3), np.nan)), "0 valid points")


# --- XYZ / TXT / CSV ------------------------------------------------------------------------

def test_text_tables(tmp_path):
    cloud = read_cloud(write_xyz(tmp_path / "c.xyz", XYZ, COLORS))
    np.testing.assert_allclose(cloud.xyz, XYZ, atol=1e-5)
    np.testing.assert_allclose(cloud.colors, np.rint(COLORS * 255) / 255, atol=1e-6)
    comma = read_cloud(write_xyz(tmp_path / "c.csv", XYZ, separator=b","))
    np.testing.assert_allclose(comma.xyz, XYZ, atol=1e-5)
    assert comma.colors is None

    (tmp_path / "h.csv").write_text("id,Z,Y,X,red,green,blue\npt1,3,2,1,255,0,0\npt2,6,5,4,0,0,255\n")
    named = read_cloud(tmp_path / "h.csv")
    np.testing.assert_array_equal(named.xyz, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(named.colors, [[1, 0, 0], [0, 0, 1]])

    (tmp_path / "n.txt").write_text("# a comment\n1 2 3 0.1 -0.5 0.8\n4 5 6 0 1 0\n")  # normals, not colours
    assert read_cloud(tmp_path / "n.txt").colors is None
    (tmp_path / "s.pts").write_text("2\n1 2 3 -1200 10 20 30\n4 5 6 -900 40 50 60\n")
    pts = read_cloud(tmp_path / "s.pts")
    np.testing.assert_allclose(pts.colors * 255, [[10, 20, 30], [40, 50, 60]], atol=1e-4)


def test_text_bad_inputs(tmp_path):
    (tmp_path / "e.xyz").write_bytes(b"")
    expect_error(tmp_path / "e.xyz", "empty file")
    (tmp_path / "blank.xyz").write_text("\n\n  \n")
    expect_error(tmp_path / "blank.xyz", "empty file")
    (tmp_path / "header.csv").write_text("x,y,z\n")
    expect_error(tmp_path / "header.csv", "a header and no rows")
    (tmp_path / "two.xyz").write_text("1 2\n3 4\n")
    expect_error(tmp_path / "two.xyz", "at least 3 numeric columns")

    (tmp_path / "nan.xyz").write_text("1 2 3\nnan 2 3\n4 inf 6\n7 8 9\n")
    cloud = read_cloud(tmp_path / "nan.xyz")
    assert len(cloud) == 2 and cloud.warnings == ["2 rows with NaN/inf dropped"]
    (tmp_path / "allnan.xyz").write_text("nan nan nan\nnan 1 1\n")
    expect_error(tmp_path / "allnan.xyz", "0 valid points")

    (tmp_path / "mixed.xyz").write_text("1 2 3\n4 5\n7 8 9\n1 2 oops\n1 1 1")  # short row, text, no final newline
    mixed = read_cloud(tmp_path / "mixed.xyz")
    assert len(mixed) == 3 and mixed.warnings == ["2 malformed rows skipped (first at line 2)"]
    (tmp_path / "garbage.txt").write_text("1 2 3\n" + "a b c\n" * 5)
    assert read_cloud(tmp_path / "garbage.txt").warnings == ["5 malformed rows skipped (first at line 2)"]


# --- Aria semi-dense CSV.GZ --------------------------------------------------------------------

def test_aria_round_trip_and_thresholds(tmp_path):
    inv = np.where(np.arange(500) % 5 == 0, 0.002, 0.0005)  # every fifth point too uncertain
    std = np.where(np.arange(500) % 7 == 0, 0.02, 0.005)
    path = write_semidense_csv(tmp_path / "semidense_points.csv.gz", XYZ, inv, std)
    keep = (inv <= 0.001) & (std <= 0.01)
    cloud = read_cloud(path)
    assert len(cloud) == keep.sum()
    np.testing.assert_allclose(cloud.xyz, XYZ[keep], atol=1e-6 * 30)
    np.testing.assert_allclose(cloud.confidence, 1 / (1 + std[keep] / 0.01), rtol=1e-6)
    assert cloud.warnings == [f"{500 - keep.sum()} points above inv_dist_std 0.001 or dist_std 0.01 dropped"]
    assert len(read_cloud(path, max_inv_dist_std=1.0, max_dist_std=1.0)) == 500
    expect_error(path, "0 valid points", "exceed", max_inv_dist_std=0.0001)


def test_aria_bad_inputs(tmp_path):
    header = "uid,graph_uid,px_world,py_world,pz_world,inv_dist_std,dist_std\n"
    path = tmp_path / "p.csv.gz"
    with gzip.open(path, "wt") as f:
        f.write(header + "1,ab-cd,1,2,3,0.0001,0.001\n2,ab-cd,nan,2,3,0.0001,0.001\n3,ab-cd,1,2,3,inf,0.001\n")
    cloud = read_cloud(path)
    assert len(cloud) == 1 and cloud.warnings == ["2 rows with NaN/inf dropped"]
    path.write_bytes(b"")
    expect_error(path, "empty file")
    with gzip.open(path, "wt") as f:
        f.write(header)
    expect_error(path, "a header and no rows")
    path.write_bytes(gzip.compress((header + "1,ab,1,2,3,0.0001,0.001\n" * 1000).encode())[:-40])
    expect_error(path, "cannot read the file")  # a gzip cut short


# --- dispatch ----------------------------------------------------------------------------------

def test_dispatch_and_optional_formats(tmp_path):
    assert ".csv.gz" in SUPPORTED_EXTENSIONS and ".ply" in SUPPORTED_EXTENSIONS
    (tmp_path / "scan.obj").write_text("v 0 0 0\n")
    expect_error(tmp_path / "scan.obj", "unknown point-cloud extension", ".obj")
    expect_error(tmp_path / "missing.ply", "no such file")
    upper = write_ply(tmp_path / "UPPER.PLY", XYZ)
    assert len(read_cloud(upper)) == 500
    (tmp_path / "scan.las").write_bytes(b"LASF" + b"\0" * 300)
    (tmp_path / "scan.e57").write_bytes(b"ASTM-E57" + b"\0" * 300)
    for name, module in (("scan.las", "laspy"), ("scan.e57", "pye57")):
        try:
            __import__(module)
        except ImportError:
            expect_error(tmp_path / name, module, "pip install")
        else:
            with pytest.raises(CloudReadError):
                read_cloud(tmp_path / name)
