"""Preprocessing that the model and the add-on share: drop invalid points, optionally
remove statistical outliers, move into the canonical frame, voxelise.

    prepared = preprocess(cloud)                 # or an (N,3) array
    prepared.voxels, prepared.counts             # mean xyz per voxel (canonical), points per voxel
    prepared.to_scan @ [x, y, z, 1]              # a canonical prediction back in scan coordinates
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .cloud import PointCloud, make_cloud
from .frame import Frame, estimate_frame, invert_rigid
from .knn import knn_distances, knn_grid as _knn_grid  # noqa: F401  (_knn_grid: the numpy path, for tests)

VOXEL_SIZE = 0.04  # m: the thesis's choice
_KEY_BITS = 21  # voxel indices packed into one int64 key: ±2^20 voxels per axis (±41 km at 4 cm)


@dataclass
class Prepared:
    cloud: PointCloud  # the cleaned cloud in the canonical frame
    voxels: np.ndarray  # (M,3) float32: mean position of the points of each voxel
    counts: np.ndarray  # (M,) int32: points per voxel
    coords: np.ndarray  # (M,3) int32: voxel indices, floor(position / voxel_size)
    voxel_size: float
    to_canonical: np.ndarray  # 4×4 float64, scan → canonical
    to_scan: np.ndarray  # 4×4 float64, canonical → scan (the exact inverse)
    frame: Frame | None = None
    warnings: list[str] = field(default_factory=list)


def voxelize(xyz: np.ndarray, voxel_size: float = VOXEL_SIZE):
    """(means (M,3) float32, counts (M,) int32, coords (M,3) int32), voxels sorted by index."""
    if voxel_size <= 0:
        raise ValueError(f"voxel_size must be positive, got {voxel_size}")
    coords = np.floor(np.asarray(xyz, dtype=np.float64) / voxel_size).astype(np.int64)
    half = 1 << (_KEY_BITS - 1)
    if len(coords) and (coords.min() < -half or coords.max() >= half):
        raise ValueError(f"the cloud spans more than {2 * half} voxels of {voxel_size} m along an axis")
    shifted = coords + half
    keys = (shifted[:, 0] << (2 * _KEY_BITS)) | (shifted[:, 1] << _KEY_BITS) | shifted[:, 2]
    del shifted
    unique, first, inverse, counts = np.unique(keys, return_index=True, return_inverse=True, return_counts=True)
    means = np.empty((len(unique), 3), dtype=np.float32)
    for axis in range(3):
        means[:, axis] = np.bincount(inverse, weights=xyz[:, axis], minlength=len(unique)) / counts
    return means, counts.astype(np.int32), coords[first].astype(np.int32)


def statistical_inliers(xyz: np.ndarray, k: int = 16, std_ratio: float = 2.0, *,
                        backend: str = "numpy") -> np.ndarray:
    """Boolean mask of the points kept by statistical outlier removal, PCL's definition:
    d_i = mean distance from point i to its k nearest other points; keep d_i ≤ mean(d) +
    std_ratio × std(d) (sample std, ddof=1).

    backend 'numpy' (exact kNN, numpy alone or scipy's cKDTree), 'open3d' (its
    remove_statistical_outlier; see open3d_backend for how it differs) or 'auto'."""
    if choose_backend(backend) == "open3d":
        from .open3d_backend import statistical_inliers_open3d

        return statistical_inliers_open3d(xyz, k, std_ratio)
    if len(xyz) <= k:
        return np.ones(len(xyz), dtype=bool)
    mean_distance = knn_distances(xyz, k).mean(axis=1)
    limit = mean_distance.mean() + std_ratio * mean_distance.std(ddof=1)
    return mean_distance <= limit


def choose_backend(backend: str) -> str:
    """'numpy' or 'open3d' for a requested backend ('auto' takes open3d where it imports)."""
    if backend not in ("auto", "numpy", "open3d"):
        raise ValueError(f"backend must be 'auto', 'numpy' or 'open3d', not {backend!r}")
    if backend == "numpy":
        return backend
    from .open3d_backend import open3d_available

    if open3d_available():
        return "open3d"
    if backend == "open3d":
        raise ImportError("backend='open3d' needs the optional library open3d: pip install open3d-cpu")
    return "numpy"


def preprocess(cloud, *, voxel_size: float = VOXEL_SIZE, remove_outliers: bool = False,
               outlier_neighbors: int = 16, outlier_std_ratio: float = 2.0,
               canonical: bool = True, up: str = "auto", backend: str = "auto") -> Prepared:
    """A cloud (PointCloud or (N,3) array) → voxels in the canonical frame + the transforms.

    backend ('auto', 'numpy', 'open3d') chooses who removes the outliers; the voxels are
    always numpy's, so that their indices do not depend on what is installed."""
    if not isinstance(cloud, PointCloud):
        cloud = make_cloud("array", np.asarray(cloud))  # drops NaN/inf, refuses empty
    else:
        valid = np.isfinite(cloud.xyz).all(axis=1)
        if not valid.all():
            cloud = cloud.subset(valid)
            cloud.warnings.append(f"{int(np.count_nonzero(~valid))} rows with NaN/inf dropped")
    notes = list(cloud.warnings)
    if remove_outliers and len(cloud) > outlier_neighbors:
        keep = statistical_inliers(cloud.xyz, outlier_neighbors, outlier_std_ratio, backend=backend)
        if not keep.all():
            notes.append(f"{int(np.count_nonzero(~keep))} statistical outliers removed")
            cloud = cloud.subset(keep)
    if up == "auto" and cloud.up:  # the format says which axis is vertical: no guess from the extents
        up = cloud.up
    frame = estimate_frame(cloud.xyz, up=up) if canonical else None
    to_canonical = frame.to_canonical if frame else np.eye(4)
    moved = cloud.transformed(to_canonical) if frame else cloud
    moved.warnings = notes
    voxels, counts, coords = voxelize(moved.xyz, voxel_size)
    return Prepared(moved, voxels, counts, coords, float(voxel_size), to_canonical,
                    frame.to_scan if frame else invert_rigid(to_canonical), frame, notes)
