"""LAS and E57 through their libraries (both in the dev environment): real files written
by laspy and pye57 read back to the same points and colours."""

import numpy as np
import pytest

from model_runtime.pointcloud import CloudReadError, read_cloud

laspy = pytest.importorskip("laspy")
pye57 = pytest.importorskip("pye57")


def _points(n=500, seed=0):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform([-3, -2, 0], [4, 5, 2.7], size=(n, 3))
    rgb = rng.integers(0, 256, size=(n, 3))
    return xyz, rgb


def test_las_with_colours_reads_back(tmp_path):
    xyz, rgb = _points()
    header = laspy.LasHeader(point_format=2, version="1.2")
    header.scales = [0.001, 0.001, 0.001]
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.red, las.green, las.blue = (rgb[:, i] * 257 for i in range(3))  # LAS stores 16-bit colour
    las.write(tmp_path / "scan.las")
    cloud = read_cloud(tmp_path / "scan.las")
    assert len(cloud) == len(xyz)
    assert np.allclose(cloud.xyz, xyz, atol=1e-3)
    assert np.allclose(cloud.colors, rgb / 255.0, atol=1e-3)
    assert cloud.up == "z"  # LAS's z is elevation: the frame takes it as up, whatever the extents say


def test_e57_reads_back(tmp_path):
    xyz, rgb = _points(seed=1)
    e57 = pye57.E57(str(tmp_path / "scan.e57"), mode="w")
    e57.write_scan_raw({"cartesianX": xyz[:, 0], "cartesianY": xyz[:, 1], "cartesianZ": xyz[:, 2],
                        "colorRed": rgb[:, 0].astype(np.uint8), "colorGreen": rgb[:, 1].astype(np.uint8),
                        "colorBlue": rgb[:, 2].astype(np.uint8)})
    e57.close()
    cloud = read_cloud(tmp_path / "scan.e57")
    assert len(cloud) == len(xyz)
    assert np.allclose(cloud.xyz, xyz, atol=1e-5)
    assert cloud.colors is not None and np.allclose(cloud.colors, rgb / 255.0, atol=1e-3)


@pytest.mark.parametrize("name", ["scan.las", "scan.e57"])
def test_a_truncated_file_is_one_clear_error(tmp_path, name):
    xyz, _ = _points()
    if name.endswith(".las"):
        las = laspy.LasData(laspy.LasHeader(point_format=0, version="1.2"))
        las.x, las.y, las.z = xyz.T
        las.write(tmp_path / name)
    else:
        e57 = pye57.E57(str(tmp_path / name), mode="w")
        e57.write_scan_raw({"cartesianX": xyz[:, 0], "cartesianY": xyz[:, 1], "cartesianZ": xyz[:, 2]})
        e57.close()
    data = (tmp_path / name).read_bytes()
    (tmp_path / name).write_bytes(data[: len(data) // 2])
    with pytest.raises(CloudReadError) as info:
        read_cloud(tmp_path / name)
    assert name in str(info.value) and "\n" not in str(info.value)
