"""The numpy k-nearest-neighbour search against scipy's cKDTree (the reference), and
statistical outlier removal on top of it: the same distances and the same kept points,
on clouds made to break a grid search (isolated points, far outliers, duplicates,
exact ties, density varying by orders of magnitude, real scans)."""

import os
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from model_runtime.pointcloud import knn, preprocess, read_cloud, statistical_inliers
from model_runtime.pointcloud.knn import knn_distances, knn_grid

SAMPLES = Path(os.environ.get("SCENESCRIPT_SAMPLES") or Path(__file__).parents[2].parent / "shared" / "samples" / "real")
PCL = SAMPLES / "pcl_room_scan1.pcd"
ARIA = SAMPLES / "aria_mps_sample_semidense_points.csv.gz"
needs_samples = pytest.mark.skipif(not PCL.exists() or not ARIA.exists(), reason=f"real samples not found in {SAMPLES}")


def reference(xyz, k):
    xyz = np.asarray(xyz, dtype=np.float64)
    return cKDTree(xyz).query(xyz, k + 1)[0][:, 1:]


def reference_inliers(xyz, k, std_ratio):
    """PCL's StatisticalOutlierRemoval, written out on scipy's distances."""
    mean = reference(xyz, k).mean(axis=1)
    return mean <= mean.mean() + std_ratio * mean.std(ddof=1)


def room(rng, n=24_000):
    """Walls, floor and ceiling of a 6 × 4 m room with 1 cm noise."""
    u = rng.uniform(size=(n, 2))
    face = rng.integers(0, 6, size=n)
    xyz = np.empty((n, 3))
    xyz[:, 0], xyz[:, 1], xyz[:, 2] = u[:, 0] * 6, u[:, 1] * 4, rng.uniform(0, 2.7, n)
    xyz[face == 0, 2], xyz[face == 1, 2] = 0.0, 2.7
    xyz[face == 2, 0], xyz[face == 3, 0] = 0.0, 6.0
    xyz[face == 4, 1], xyz[face == 5, 1] = 0.0, 4.0
    return xyz + rng.normal(scale=0.01, size=xyz.shape)


def clouds():
    rng = np.random.default_rng(7)
    walls = room(rng)
    isolated = np.concatenate([walls, rng.uniform(-20, 20, size=(300, 3)), [[5e3, -2e3, 40.0], [-1e4, 0, 0]]])
    duplicates = np.concatenate([walls[:12_000], walls[:3000], walls[:500], np.repeat(walls[:1], 40, axis=0)])
    lattice = np.stack(np.meshgrid(np.arange(30.0), np.arange(30.0), np.arange(12.0)), -1).reshape(-1, 3) * 0.05
    scales = rng.choice([0.002, 0.02, 0.2, 2.0], size=20_000)  # density varying by 10^6 in volume
    blobs = rng.normal(size=(20_000, 3)) * scales[:, None] + rng.uniform(-10, 10, size=(20_000, 1))
    flat = np.c_[rng.uniform(0, 8, 15_000), rng.uniform(0, 3, 15_000), np.zeros(15_000)]  # exactly planar
    far_away = walls[:8000] + [1.0e5, -3.0e5, 250.0]  # large coordinates: rounding inside a cell
    return {"isolated": isolated, "duplicates": duplicates, "lattice": lattice, "blobs": blobs,
            "flat": flat, "far_away": far_away}


CLOUDS = clouds()


@pytest.mark.parametrize("name", sorted(CLOUDS))
def test_grid_distances_and_mask_equal_scipy(name):
    xyz = CLOUDS[name]
    ours = knn_grid(xyz, 16)
    np.testing.assert_allclose(ours, reference(xyz, 16), rtol=1e-12, atol=1e-12)
    mean = ours.mean(axis=1)
    keep = mean <= mean.mean() + 2.0 * mean.std(ddof=1)
    np.testing.assert_array_equal(keep, reference_inliers(xyz, 16, 2.0))


def test_outliers_found_and_duplicates_kept():
    rng = np.random.default_rng(3)
    scattered = rng.uniform(-20, 20, size=(200, 3))
    scattered = scattered[((scattered < [-1, -1, -1]) | (scattered > [7, 5, 3.7])).any(axis=1)][:60]  # off the room
    xyz = np.concatenate([room(rng), scattered])
    keep = statistical_inliers(xyz, k=16, std_ratio=2.0)
    assert not keep[-60:].any() and keep[:-60].mean() > 0.97  # every scattered point goes, walls stay
    # kilometre outliers widen the spread so much that only they go (SOR's known masking)
    keep = statistical_inliers(CLOUDS["isolated"], k=16, std_ratio=2.0)
    assert not keep[-2:].any() and keep[:-2].all()
    stack = statistical_inliers(CLOUDS["duplicates"], k=16, std_ratio=2.0)
    assert stack[-40:].all()  # 40 coincident points: mean distance 0, an inlier (PCL keeps it)


@pytest.mark.parametrize("k", [1, 4, 30])
def test_other_k_and_small_clouds(k):
    rng = np.random.default_rng(k)
    xyz = np.concatenate([room(rng, 6000), rng.uniform(-5, 5, size=(50, 3))])
    np.testing.assert_allclose(knn_grid(xyz, k), reference(xyz, k), rtol=1e-12, atol=1e-12)
    few = rng.normal(size=(k + 1, 3))  # exactly k neighbours each
    np.testing.assert_allclose(knn_grid(few, k), reference(few, k), rtol=1e-12, atol=1e-12)


def test_hashed_cell_keys_give_the_same_answer(monkeypatch):
    # a cloud spanning more cells than an int64 packs falls back to hashed keys
    xyz = CLOUDS["isolated"][:6000]
    monkeypatch.setattr(knn, "_packing", lambda cells: (cells.min(axis=0) - 1, None))
    np.testing.assert_allclose(knn_grid(xyz, 16), reference(xyz, 16), rtol=1e-12, atol=1e-12)
    # collisions, forced: 7 keys for all cells — more candidates, the same answer
    hashed = knn._cell_keys
    monkeypatch.setattr(knn, "_cell_keys", lambda cells, low, spans: hashed(cells, low, spans) % 7)
    np.testing.assert_allclose(knn_grid(xyz, 16), reference(xyz, 16), rtol=1e-12, atol=1e-12)
    huge = np.concatenate([xyz, [[1e15, 1e15, -1e15]]])
    monkeypatch.undo()
    np.testing.assert_allclose(knn_grid(huge, 8), reference(huge, 8), rtol=1e-12, atol=1e-12)


@needs_samples
def test_real_scans_equal_scipy():
    lidar = read_cloud(PCL).xyz[::3]  # 38k points of the lidar room scan, density varying 100×
    aria = read_cloud(ARIA, max_inv_dist_std=np.inf, max_dist_std=np.inf).xyz[::5]  # 20k, kilometres of outliers
    for xyz in (lidar, aria):
        ours = knn_grid(xyz, 16)
        np.testing.assert_allclose(ours, reference(xyz, 16), rtol=1e-12, atol=1e-12)
        mean = ours.mean(axis=1)
        np.testing.assert_array_equal(mean <= mean.mean() + 2 * mean.std(ddof=1), reference_inliers(xyz, 16, 2.0))


def test_without_scipy_the_grid_is_used(monkeypatch):
    xyz = CLOUDS["blobs"][:5000]
    expected = reference_inliers(xyz, 8, 1.5)
    monkeypatch.setitem(sys.modules, "scipy.spatial", None)  # `from scipy.spatial import …` now fails
    calls = []
    monkeypatch.setattr(knn, "knn_grid", lambda *args: calls.append(1) or knn_grid(*args))
    np.testing.assert_array_equal(statistical_inliers(xyz, k=8, std_ratio=1.5, backend="numpy"), expected)
    assert calls == [1]
    with pytest.raises(ImportError):
        knn_distances(xyz, 8, method="scipy")
    np.testing.assert_allclose(knn_distances(xyz, 8, method="auto"), reference(xyz, 8), rtol=1e-12, atol=1e-12)


def test_degenerate_input():
    same = np.zeros((50, 3))
    assert statistical_inliers(same, k=8).all()  # all distances 0: nothing is an outlier
    assert knn_distances(np.zeros((1, 3)), 8).shape == (1, 0)
    assert statistical_inliers(np.ones((5, 3)), k=16).all()  # fewer points than k: kept
    with pytest.raises(ValueError, match="k must be"):
        knn_grid(np.zeros((5, 3)), 5)
    with pytest.raises(ValueError, match="method"):
        knn_distances(same, 4, method="faiss")
    with pytest.raises(ValueError, match="backend"):
        preprocess(CLOUDS["flat"], remove_outliers=True, backend="jax")


def test_preprocess_numpy_backend_removes_the_far_points():
    prepared = preprocess(CLOUDS["isolated"], remove_outliers=True, backend="numpy")
    removed = len(CLOUDS["isolated"]) - len(prepared.cloud)
    assert removed == 2 and prepared.warnings[-1] == f"{removed} statistical outliers removed"
