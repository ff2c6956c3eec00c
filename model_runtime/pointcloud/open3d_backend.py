"""Open3D, where it is installed: faster readers, voxel down-sampling, statistical outlier
removal, normals and RANSAC planes. Nothing here is needed: the numpy path does the
same work everywhere (Blender's Python has no open3d), and the tests check that both
give the same clouds.

How Open3D's definitions differ from ours (and why results still agree):
- remove_statistical_outlier(nb_neighbors=n) averages the distances to the n nearest
  points *including the point itself* (distance 0). We pass n = k + 1, which scales
  every mean distance by k/(k+1) — and the threshold with it — so the kept set is
  PCL's. What remains different: Open3D keeps d < limit (we keep d ≤ limit), and it
  drops and leaves out of the statistics any point whose mean distance is exactly 0
  (k + 1 coincident points); both touch only exact ties and stacks of duplicates.
- voxel_down_sample puts its grid's corner at the cloud's minimum − voxel/2, not at 0,
  so its voxels are ours only for a cloud whose minimum lies at voxel/2 (+ any multiple).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from .cloud import CloudReadError, PointCloud, make_cloud

INSTALL = "pip install open3d-cpu (and, on Linux, the system library libusb-1.0)"
READABLE = (".ply", ".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts")  # what open3d.io reads as a cloud


@lru_cache(maxsize=1)
def open3d_available() -> bool:
    """Whether open3d imports here (it can be installed yet fail to load a system library)."""
    try:
        _import()
    except Exception:  # a broken install (ABI, missing library) means: use the numpy path
        return False
    return True


def _import():
    try:
        import open3d
    except (ImportError, OSError) as error:  # OSError: a shared library open3d links to is missing
        raise ImportError(f"this needs the optional library open3d ({error}): {INSTALL}") from None
    return open3d


def _cloud(xyz: np.ndarray):
    o3d = _import()
    points = np.ascontiguousarray(np.asarray(xyz, dtype=np.float64).reshape(-1, 3))
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))


def read_cloud_open3d(path) -> PointCloud:
    """A scan read by open3d.io (PLY, PCD, XYZ, PTS): xyz and colours; one-line errors."""
    path = Path(path)
    if path.suffix.lower() not in READABLE:
        raise CloudReadError(path, f"open3d reads {' '.join(READABLE)} clouds, not {path.suffix or '(none)'!r}")
    if not path.is_file():
        raise CloudReadError(path, "no such file")
    o3d = _import()
    cloud = o3d.io.read_point_cloud(str(path))  # prints a warning and returns an empty cloud on failure
    xyz = np.asarray(cloud.points)
    if len(xyz) == 0:
        raise CloudReadError(path, "open3d read 0 points (unreadable, or an empty cloud)")
    colors = np.asarray(cloud.colors) if cloud.has_colors() else None
    return make_cloud(path, xyz, colors)


def statistical_inliers_open3d(xyz: np.ndarray, k: int = 16, std_ratio: float = 2.0) -> np.ndarray:
    """The mask that open3d's remove_statistical_outlier keeps, with k neighbours besides the
    point itself (see the module's notes for the two edge cases where it differs from ours)."""
    keep = np.zeros(len(xyz), dtype=bool)
    if len(xyz) <= k:
        keep[:] = True
        return keep
    _, index = _cloud(xyz).remove_statistical_outlier(nb_neighbors=k + 1, std_ratio=std_ratio)
    keep[np.asarray(index, dtype=np.int64)] = True
    return keep


def voxel_down_sample_open3d(xyz: np.ndarray, voxel_size: float):
    """(means (M,3) float64, counts (M,) int64) from open3d's voxel grid, whose corner lies
    at the cloud's minimum − voxel_size/2 (so not the grid of `voxelize`, which is at 0)."""
    if voxel_size <= 0:
        raise ValueError(f"voxel_size must be positive, got {voxel_size}")
    cloud = _cloud(xyz)
    lo, hi = cloud.get_min_bound(), cloud.get_max_bound()
    half = voxel_size / 2
    down, _, members = cloud.voxel_down_sample_and_trace(voxel_size, lo - half, hi + half)
    counts = np.fromiter(map(len, members), dtype=np.int64, count=len(members))
    return np.asarray(down.points), counts


def estimate_normals(xyz: np.ndarray, k: int = 30, towards=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(N,3) unit normals from the k nearest points (PCA), turned to face `towards`."""
    o3d = _import()
    cloud = _cloud(xyz)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=k))
    cloud.orient_normals_to_align_with_direction(np.asarray(towards, dtype=np.float64))
    return np.asarray(cloud.normals)


def segment_plane(xyz: np.ndarray, distance: float = 0.02, iterations: int = 1000, seed: int = 0):
    """RANSAC plane: ((a, b, c, d) with a unit normal, a·x + b·y + c·z + d = 0, and c ≥ 0;
    boolean inlier mask). Seeded, so a run repeats."""
    o3d = _import()
    if len(xyz) < 3:
        raise ValueError(f"a plane needs at least 3 points, got {len(xyz)}")
    o3d.utility.random.seed(seed)
    plane, index = _cloud(xyz).segment_plane(distance_threshold=distance, ransac_n=3, num_iterations=iterations)
    plane = np.asarray(plane, dtype=np.float64)
    plane /= np.linalg.norm(plane[:3])
    if plane[2] < 0:
        plane = -plane
    inliers = np.zeros(len(xyz), dtype=bool)
    inliers[np.asarray(index, dtype=np.int64)] = True
    return plane, inliers
