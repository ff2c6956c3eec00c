"""Canonical frame and preprocessing on synthetic rooms moved by random yaws, tens of
metres of translation and a wrong up axis; voxelisation and outlier removal."""

import math

import numpy as np
import pytest

from model_runtime.geometry import yaw_translation
from model_runtime.pointcloud import (
    PointCloud, apply, canonical_frame, estimate_frame, invert_rigid, preprocess, statistical_inliers, voxelize,
)
from model_runtime.pointcloud.preprocess import _knn_grid, knn_distances

Y_UP = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 0], [0, 0, 0, 1.0]])  # z-up → y-up


def room_cloud(rng, n=40_000, size=(6.0, 4.5), height=2.7):
    """An L-shaped two-room flat in its canonical frame: floor at 0, walls on x/y, a table."""
    w, d = size
    parts = []

    def plane(count, lo, hi):
        parts.append(rng.uniform(lo, hi, size=(count, 3)))

    plane(n // 5, (0, 0, 0), (w, d, 0))  # floor
    plane(n // 10, (0, 0, height), (w, d, height))  # ceiling, sparser
    for x in (0.0, w, 3.5):  # two outer walls and an inner wall along y
        plane(n // 10, (x, 0, 0), (x, d, height))
    for y in (0.0, d):
        plane(n // 10, (0, y, 0), (w, y, height))
    plane(n // 20, (1.0, 1.0, 0.75), (2.2, 1.8, 0.75))  # a table top
    xyz = np.concatenate(parts)
    xyz += rng.normal(scale=0.01, size=xyz.shape)  # a centimetre of noise
    far = rng.uniform(-30, 30, size=(n // 200, 3))  # a few wild returns
    return np.concatenate([xyz, far])


def aligned_to_axes(rotation: np.ndarray, tol_deg: float) -> bool:
    yaw = math.degrees(math.atan2(rotation[1, 0], rotation[0, 0]))
    return abs((yaw + 45) % 90 - 45) < tol_deg and abs(rotation[2, 2] - 1) < 1e-9


@pytest.mark.parametrize("seed", range(6))
def test_random_yaw_and_translation_are_undone(seed):
    rng = np.random.default_rng(seed)
    canonical = room_cloud(rng)
    move = yaw_translation(rng.uniform(0, 2 * math.pi), rng.uniform(-50, 50, size=3))
    scan = apply(move, canonical)

    frame = estimate_frame(scan)
    assert frame.up == "z"
    # Canonical ∘ move is a pure rotation about z by a multiple of 90° (plus a translation).
    assert aligned_to_axes(frame.to_canonical[:3, :3] @ move[:3, :3], tol_deg=0.2)
    # The floor lands at z = 0 (within a centimetre), the ceiling at the room's height.
    back = apply(frame.to_canonical, scan)
    floor_points = back[: len(canonical) // 5 * 0 + 8000]
    assert abs(np.median(floor_points[:, 2])) < 0.01
    # The inverse is exact: predictions map back to the scan's own coordinates.
    np.testing.assert_allclose(frame.to_scan @ frame.to_canonical, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(apply(frame.to_scan, back), scan, atol=2e-5)


def test_wrong_up_axis_is_found():
    rng = np.random.default_rng(11)
    canonical = room_cloud(rng)
    scan = apply(Y_UP @ yaw_translation(0.4, (12.0, -33.0, 4.0)), canonical)
    frame = estimate_frame(scan)
    assert frame.up == "y"
    assert aligned_to_axes(frame.to_canonical[:3, :3] @ Y_UP[:3, :3], tol_deg=0.2) is False  # not a pure yaw...
    combined = frame.to_canonical @ Y_UP @ yaw_translation(0.4, (12.0, -33.0, 4.0))
    assert aligned_to_axes(combined[:3, :3], tol_deg=0.2)  # ...but the whole chain is
    assert abs(np.median(apply(frame.to_canonical, scan)[:8000, 2])) < 0.01
    forced = estimate_frame(scan, up="z")
    assert forced.up == "z"
    with pytest.raises(ValueError, match="up must be"):
        estimate_frame(scan, up="w")


def test_small_tilt_is_levelled():
    rng = np.random.default_rng(3)
    canonical = room_cloud(rng)
    c, s = math.cos(math.radians(1.5)), math.sin(math.radians(1.5))
    tilt = np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])
    back = apply(canonical_frame(apply(tilt, canonical)), apply(tilt, canonical))
    floor = back[:8000, 2]
    assert np.abs(floor).max() < 0.06 and abs(np.median(floor)) < 0.01  # flat, not a 16 cm slope


def test_invert_rigid_is_exact():
    rng = np.random.default_rng(0)
    m = yaw_translation(rng.uniform(-3, 3), rng.uniform(-80, 80, size=3)) @ Y_UP
    np.testing.assert_allclose(invert_rigid(m) @ m, np.eye(4), atol=1e-13)


def test_voxelize_means_and_counts():
    xyz = np.array([[0.01, 0.01, 0.01], [0.03, 0.03, 0.03], [0.05, 0.0, 0.0], [-0.01, 0, 0]], np.float32)
    means, counts, coords = voxelize(xyz, 0.04)
    order = np.lexsort(coords.T[::-1])
    np.testing.assert_array_equal(coords[order], [[-1, 0, 0], [0, 0, 0], [1, 0, 0]])
    np.testing.assert_array_equal(counts[order], [1, 2, 1])
    np.testing.assert_allclose(means[order][1], [0.02, 0.02, 0.02], atol=1e-7)
    with pytest.raises(ValueError):
        voxelize(xyz, 0.0)
    with pytest.raises(ValueError, match="spans more"):
        voxelize(np.array([[0, 0, 0], [1e6, 0, 0]], np.float32), 0.04)


def test_preprocess_end_to_end():
    rng = np.random.default_rng(5)
    canonical = room_cloud(rng)
    move = yaw_translation(2.0, (40.0, -25.0, 7.0))
    scan = apply(move, canonical)
    scan[10] = np.nan
    prepared = preprocess(PointCloud(scan, source="synthetic"))
    assert prepared.voxel_size == 0.04 and prepared.counts.sum() == len(scan) - 1
    assert prepared.warnings == ["1 rows with NaN/inf dropped"]
    assert len(prepared.voxels) == len(prepared.counts) == len(prepared.coords)
    np.testing.assert_array_equal(np.floor(prepared.voxels / 0.04).astype(int), prepared.coords)
    np.testing.assert_allclose(prepared.to_scan @ prepared.to_canonical, np.eye(4), atol=1e-12)
    assert abs(np.median(prepared.cloud.xyz[:8000, 2])) < 0.01
    cleaned = preprocess(scan, remove_outliers=True)
    assert len(cleaned.cloud) < len(scan) - 1
    assert "statistical outliers removed" in cleaned.warnings[-1]
    with pytest.raises(ValueError, match="0 valid points"):
        preprocess(np.full((5, 3), np.nan))


def test_numpy_knn_matches_kdtree_and_finds_outliers():
    rng = np.random.default_rng(2)
    xyz = np.concatenate([rng.normal(scale=0.5, size=(6000, 3)), rng.uniform(-20, 20, size=(30, 3))])
    np.testing.assert_allclose(_knn_grid(xyz, 8), knn_distances(xyz, 8), atol=1e-12)
    keep = statistical_inliers(xyz, k=8, std_ratio=2.0)
    assert not keep[6000:].any() and keep[:6000].mean() > 0.95


def test_the_formats_up_axis_beats_the_guess_from_extents(tmp_path):
    """A tall narrow room (2.7 m deep, 3.4 m high) read from a format that defines z as
    up (Aria's gravity-aligned semi-dense points): its extents alone would make y the
    up axis, and the whole room would be read lying on its side."""
    from model_runtime.pointcloud import read_cloud
    from model_runtime.pointcloud.writers import write_semidense_csv

    rng = np.random.default_rng(5)
    xyz = room_cloud(rng, size=(5.0, 2.7), height=3.4)
    xyz = xyz[np.abs(xyz - xyz.mean(0)).max(1) < 10]  # the wild returns would make no extent plausible
    assert estimate_frame(xyz).up == "y"  # the guess from extents alone
    path = write_semidense_csv(tmp_path / "tall.csv.gz", xyz, np.full(len(xyz), 1e-4), np.full(len(xyz), 1e-3))
    cloud = read_cloud(path)
    assert cloud.up == "z" and cloud.subset(np.arange(10)).up == "z"
    prepared = preprocess(cloud)
    assert prepared.frame.up == "z"
    assert abs(np.median(prepared.cloud.xyz[:, 2])) < 1.7  # standing: half the points below mid-height
    assert preprocess(cloud, up="y").frame.up == "y"  # an explicit choice still wins
    assert preprocess(xyz).frame.up == "y"  # a bare array says nothing of its format
