"""Open3D and the numpy path give the same clouds: the same points read from the real
scans, the same voxels, the same outliers, the same floor. These run wherever open3d
imports (the dev environment has it); the numpy path is tested without it elsewhere."""

import os
from pathlib import Path

import numpy as np
import pytest

from model_runtime.pointcloud import CloudReadError, preprocess, read_cloud, statistical_inliers, voxelize, write_ply
from model_runtime.pointcloud import open3d_backend
from model_runtime.pointcloud.knn import knn_distances
from model_runtime.pointcloud.open3d_backend import (
    estimate_normals, open3d_available, read_cloud_open3d, segment_plane, statistical_inliers_open3d,
    voxel_down_sample_open3d,
)

# `make setup` installs open3d and CI its system libraries: there, a failed import is a
# broken environment to report, not a reason to skip the comparison.
if os.environ.get("CI") and not open3d_available():
    raise RuntimeError("open3d does not import in CI; see requirements-open3d.txt and .ci/run")
pytestmark = pytest.mark.skipif(not open3d_available(), reason="open3d is not installed")
SAMPLES = Path(os.environ.get("SCENESCRIPT_SAMPLES") or Path(__file__).parents[2].parent / "shared" / "samples" / "real")
PCL = SAMPLES / "pcl_room_scan1.pcd"
ARIA = SAMPLES / "aria_mps_sample_semidense_points.csv.gz"
needs_samples = pytest.mark.skipif(not PCL.exists() or not ARIA.exists(), reason=f"real samples not found in {SAMPLES}")


def as_set(xyz):
    """Rows in lexicographic order, so that two readers' orders do not matter."""
    xyz = np.asarray(xyz, dtype=np.float64)
    return xyz[np.lexsort(xyz.T[::-1])]


def tilted_room(rng, n=30_000, tilt_deg=2.0):
    """A 5 × 4 × 2.6 m room with its floor at z = -1.2, tilted about x, 1 cm of noise."""
    u = rng.uniform(size=(n, 2))
    face = rng.integers(0, 5, size=n)
    xyz = np.c_[u[:, 0] * 5, u[:, 1] * 4, rng.uniform(0, 2.6, n)]
    xyz[face <= 1, 2] = 0.0  # floor: two parts in five
    xyz[face == 2, 0], xyz[face == 3, 1], xyz[face == 4, 2] = 0.0, 4.0, 2.6
    xyz += rng.normal(scale=0.01, size=xyz.shape)
    a = np.radians(tilt_deg)
    turn = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    return xyz @ turn.T + [0.0, 0.0, -1.2]


@needs_samples
def test_open3d_reads_the_same_points():
    import open3d as o3d

    ours = read_cloud(PCL)
    theirs = np.asarray(o3d.io.read_point_cloud(str(PCL)).points)
    assert theirs.shape == ours.xyz.shape == (112_586, 3)
    np.testing.assert_allclose(as_set(theirs), as_set(ours.xyz), atol=1e-6, rtol=0)
    fast = read_cloud_open3d(PCL)
    np.testing.assert_allclose(as_set(fast.xyz), as_set(ours.xyz), atol=1e-6, rtol=0)


def test_open3d_reads_our_ply_files(tmp_path):
    rng = np.random.default_rng(1)
    xyz = rng.uniform(-30, 30, size=(5000, 3)).astype(np.float32)
    colors = rng.integers(0, 256, size=(5000, 3)).astype(np.uint8)
    for binary in (True, False):
        path = write_ply(tmp_path / f"cloud_{binary}.ply", xyz, colors, binary=binary)
        theirs, ours = read_cloud_open3d(path), read_cloud(path)
        np.testing.assert_allclose(as_set(theirs.xyz), as_set(ours.xyz), atol=1e-6, rtol=0)
        np.testing.assert_allclose(np.sort(theirs.colors, axis=0), np.sort(ours.colors, axis=0), atol=1e-6)


def test_open3d_reader_errors_are_one_line(tmp_path):
    with pytest.raises(CloudReadError, match="open3d reads"):
        read_cloud_open3d(tmp_path / "scan.e57")
    with pytest.raises(CloudReadError, match="no such file"):
        read_cloud_open3d(tmp_path / "missing.ply")
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(b"not a ply at all\n" * 10)
    with pytest.raises(CloudReadError, match="0 points"):
        read_cloud_open3d(garbage)


@needs_samples
@pytest.mark.parametrize("voxel", [0.04, 0.1])
def test_voxel_down_sample_matches_voxelize(voxel):
    xyz = read_cloud(PCL).xyz.astype(np.float64)
    # open3d's grid starts at the minimum − voxel/2; moved so that this corner is 0, its
    # voxels are exactly those of `voxelize` (whose grid starts at 0)
    moved = xyz - (xyz.min(axis=0) - voxel / 2)
    means, counts, coords = voxelize(moved, voxel)
    theirs, their_counts = voxel_down_sample_open3d(moved, voxel)
    index = np.floor(theirs / voxel).astype(np.int64)  # a mean lies inside its own voxel
    order = np.lexsort(index.T[::-1])
    np.testing.assert_array_equal(index[order], coords)
    np.testing.assert_array_equal(their_counts[order], counts)
    np.testing.assert_allclose(theirs[order], means, atol=1e-5, rtol=0)  # ours are float32: 2e-6 at 30 m
    assert counts.sum() == len(xyz)


def agreement(xyz, k=16, std_ratio=2.0):
    """(fraction of points with the same verdict, the points that differ, our mean distances, limit)."""
    ours = statistical_inliers(xyz, k, std_ratio, backend="numpy")
    theirs = statistical_inliers_open3d(xyz, k, std_ratio)
    mean = knn_distances(xyz, k).mean(axis=1)
    limit = mean.mean() + std_ratio * mean.std(ddof=1)
    return float(np.mean(ours == theirs)), np.flatnonzero(ours != theirs), mean, limit


@needs_samples
def test_outlier_masks_agree_on_real_scans():
    lidar = read_cloud(PCL).xyz
    aria = read_cloud(ARIA, max_inv_dist_std=0.005, max_dist_std=0.05).xyz
    for xyz in (lidar, aria):
        agree, differ, mean, limit = agreement(xyz)
        assert agree >= 0.995, agree
        # where the two differ it is one of Open3D's two edge cases (see open3d_backend)
        assert np.all((mean[differ] == 0) | np.isclose(mean[differ], limit, rtol=1e-9))


def test_outlier_masks_with_duplicates_differ_only_at_stacks():
    rng = np.random.default_rng(4)
    room = tilted_room(rng, 20_000)
    xyz = np.concatenate([room, room[:2000], np.repeat(room[:3], 20, axis=0), rng.uniform(-15, 15, (40, 3))])
    agree, differ, mean, _ = agreement(xyz)
    assert agree >= 0.995
    # 22 copies of a point (itself, the 2000 repeated, 20 more): its 16 nearest at distance
    # 0 — PCL keeps them, Open3D drops them
    assert set(differ) == set(np.flatnonzero(mean == 0)) and len(differ) == 3 * 22


def test_preprocess_backends_give_the_same_cloud():
    rng = np.random.default_rng(5)
    xyz = np.concatenate([tilted_room(rng), rng.uniform(-20, 20, size=(100, 3))])
    numpy_path = preprocess(xyz, remove_outliers=True, backend="numpy")
    open3d_path = preprocess(xyz, remove_outliers=True, backend="open3d")
    auto = preprocess(xyz, remove_outliers=True)  # open3d is installed here: auto takes it
    np.testing.assert_array_equal(open3d_path.cloud.xyz, numpy_path.cloud.xyz)
    np.testing.assert_array_equal(auto.voxels, open3d_path.voxels)
    np.testing.assert_allclose(open3d_path.to_scan, numpy_path.to_scan, atol=0)


def test_backend_open3d_without_open3d_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(open3d_backend, "open3d_available", lambda: False)
    xyz = tilted_room(np.random.default_rng(6), 2000)
    with pytest.raises(ImportError, match="pip install open3d"):
        preprocess(xyz, remove_outliers=True, backend="open3d")
    assert len(preprocess(xyz, remove_outliers=True, backend="auto").cloud) > 1900  # auto: numpy


def floor_plane_in_canonical_frame(prepared):
    """segment_plane on the canonical cloud's points within 15 cm of z = 0: (plane, share
    of inliers, the corners of the floor's extent (5–95 % of its inliers' x and y))."""
    xyz = prepared.cloud.xyz.astype(np.float64)
    slab = xyz[np.abs(xyz[:, 2]) < 0.15]
    plane, inliers = segment_plane(slab, distance=0.02, iterations=2000)
    lo, hi = np.percentile(slab[inliers, :2], [5, 95], axis=0)
    corners = np.array([[x, y] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])])
    return plane, inliers.mean(), corners


def height(plane, xy):
    return -(plane[3] + xy @ plane[:2]) / plane[2]


@needs_samples
def test_floor_plane_of_segment_plane_matches_our_floor():
    prepared = preprocess(read_cloud(PCL))
    plane, share, corners = floor_plane_in_canonical_frame(prepared)
    assert share > 0.5  # the slab is mostly floor
    assert np.degrees(np.arccos(plane[2])) < 0.3  # level
    assert np.ptp(corners[:, 0]) > 4 and np.ptp(corners[:, 1]) > 3  # the whole room's floor
    assert np.abs(height(plane, corners)).max() < 0.01  # our floor (z = 0) within 1 cm everywhere


def test_floor_plane_of_a_tilted_room():
    xyz = tilted_room(np.random.default_rng(8), tilt_deg=2.0)
    ransac, _ = segment_plane(xyz, distance=0.02, iterations=2000)  # the floor is the largest plane
    assert np.degrees(np.arccos(ransac[2])) == pytest.approx(2.0, abs=0.1)
    plane, _, corners = floor_plane_in_canonical_frame(preprocess(xyz))
    assert np.abs(height(plane, corners)).max() < 0.01


def test_normals_of_a_plane_face_up():
    rng = np.random.default_rng(9)
    xyz = np.c_[rng.uniform(0, 4, 5000), rng.uniform(0, 3, 5000), rng.normal(0, 0.002, 5000)]
    normals = estimate_normals(xyz, k=20)
    assert normals.shape == (5000, 3)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)
    assert np.percentile(normals[:, 2], 5) > 0.99
