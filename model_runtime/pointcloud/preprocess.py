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


def knn_distances(xyz: np.ndarray, k: int) -> np.ndarray:
    """(N, k) distances from each point to its k nearest other points (exact)."""
    xyz = np.asarray(xyz, dtype=np.float64)
    k = min(k, len(xyz) - 1)
    if k < 1:
        return np.zeros((len(xyz), 0))
    try:
        from scipy.spatial import cKDTree  # fast where installed; the numpy path below is exact too
    except ImportError:
        return _knn_grid(xyz, k)
    return cKDTree(xyz).query(xyz, k + 1)[0][:, 1:]


def _knn_brute(queries: np.ndarray, xyz: np.ndarray, k: int) -> np.ndarray:
    out = np.empty((len(queries), k))
    chunk = max(1, 2_000_000 // len(xyz))  # bounded temporary arrays
    squared = (xyz**2).sum(axis=1)
    for start in range(0, len(queries), chunk):
        q = queries[start : start + chunk]
        d2 = np.maximum((q**2).sum(axis=1)[:, None] - 2 * q @ xyz.T + squared[None, :], 0.0)
        out[start : start + chunk] = np.sqrt(np.sort(np.partition(d2, k, axis=1)[:, : k + 1], axis=1)[:, 1:])  # [0] is the point itself
    return out


def _knn_grid(xyz: np.ndarray, k: int) -> np.ndarray:
    """Exact kNN in numpy: search the 27 cells around each cell; points whose k-th
    neighbour lies beyond one cell (isolated points) are searched against all points."""
    n = len(xyz)
    if n <= 2048:
        return _knn_brute(xyz, xyz, k)
    lo = xyz.min(axis=0)
    size = 0.01
    while True:  # the smallest cell in which a typical point has about k/2 companions
        cells = np.floor((xyz - lo) / size).astype(np.int64)
        keys = (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]
        if cells.max() < (1 << 21):
            counts = np.unique(keys, return_counts=True)[1].astype(np.float64)
            if (counts @ counts) / n >= k / 2 or size > 1e4:  # occupancy seen by the average point
                break
        size *= 1.5
    order = np.lexsort(cells.T[::-1])
    cells, points = cells[order], xyz[order]
    unique, starts = np.unique(cells, axis=0, return_index=True)
    ends = np.append(starts[1:], n)
    where = {tuple(c): i for i, c in enumerate(unique.tolist())}
    offsets = [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)]
    result = np.empty((n, k))
    for i, cell in enumerate(unique.tolist()):
        near = [where.get((cell[0] + a, cell[1] + b, cell[2] + c)) for a, b, c in offsets]
        index = np.concatenate([np.arange(starts[j], ends[j]) for j in near if j is not None])
        own = points[starts[i] : ends[i]]
        d2 = ((own[:, None, :] - points[index][None, :, :]) ** 2).sum(-1)
        kk = min(k + 1, d2.shape[1])
        nearest = np.sqrt(np.sort(np.partition(d2, kk - 1, axis=1)[:, :kk], axis=1))[:, 1:]
        row = np.full((len(own), k), np.inf)
        row[:, : nearest.shape[1]] = nearest
        result[starts[i] : ends[i]] = row
    unsure = np.flatnonzero(result[:, -1] > size)  # a nearer point may lie outside the 27 cells
    if len(unsure):
        result[unsure] = _knn_brute(points[unsure], points, k)
    out = np.empty_like(result)
    out[order] = result
    return out


def statistical_inliers(xyz: np.ndarray, k: int = 16, std_ratio: float = 2.0) -> np.ndarray:
    """Boolean mask of points whose mean distance to their k nearest neighbours is at most
    mean + std_ratio × std of that distance over the cloud (PCL/Open3D's definition)."""
    if len(xyz) <= k:
        return np.ones(len(xyz), dtype=bool)
    mean_distance = knn_distances(xyz, k).mean(axis=1)
    limit = mean_distance.mean() + std_ratio * mean_distance.std()
    return mean_distance <= limit


def preprocess(cloud, *, voxel_size: float = VOXEL_SIZE, remove_outliers: bool = False,
               outlier_neighbors: int = 16, outlier_std_ratio: float = 2.0,
               canonical: bool = True, up: str = "auto") -> Prepared:
    """A cloud (PointCloud or (N,3) array) → voxels in the canonical frame + the transforms."""
    if not isinstance(cloud, PointCloud):
        cloud = make_cloud("array", np.asarray(cloud))  # drops NaN/inf, refuses empty
    else:
        valid = np.isfinite(cloud.xyz).all(axis=1)
        if not valid.all():
            cloud = cloud.subset(valid)
            cloud.warnings.append(f"{int(np.count_nonzero(~valid))} rows with NaN/inf dropped")
    notes = list(cloud.warnings)
    if remove_outliers and len(cloud) > outlier_neighbors:
        keep = statistical_inliers(cloud.xyz, outlier_neighbors, outlier_std_ratio)
        if not keep.all():
            notes.append(f"{int(np.count_nonzero(~keep))} statistical outliers removed")
            cloud = cloud.subset(keep)
    frame = estimate_frame(cloud.xyz, up=up) if canonical else None
    to_canonical = frame.to_canonical if frame else np.eye(4)
    moved = cloud.transformed(to_canonical) if frame else cloud
    moved.warnings = notes
    voxels, counts, coords = voxelize(moved.xyz, voxel_size)
    return Prepared(moved, voxels, counts, coords, float(voxel_size), to_canonical,
                    frame.to_scan if frame else invert_rigid(to_canonical), frame, notes)
