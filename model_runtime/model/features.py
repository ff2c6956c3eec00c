"""What the network sees: voxels of the scan in the *network frame*, with their features.

The network frame is the data layer's canonical frame (z up, floor at 0, walls along
x and y, scan centred in x/y) shifted by half the codec's EXTENT in x and y, so that
every coordinate the network reads or writes is non-negative. numpy only: training
and both inference backends share it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..pointcloud import voxelize
from .codec import EXTENT

SHIFT = np.array([EXTENT / 2, EXTENT / 2, 0.0])
MAX_HEIGHT = 5.0  # m: points above this (or below -0.5 m) cannot belong to one storey's walls


@dataclass
class VoxelInput:
    coords: np.ndarray  # (M, 3) int64 voxel indices on the network grid, all >= 0
    feats: np.ndarray  # (M, 5) float32: offset of the points' mean inside the voxel (3), log count, height


def canonical_to_network(xyz: np.ndarray) -> np.ndarray:
    return np.asarray(xyz, np.float64) + SHIFT


def network_to_canonical_matrix() -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = -SHIFT
    return m


def voxel_input(canonical_xyz: np.ndarray, voxel_size: float = 0.04) -> VoxelInput:
    """Voxelise a canonical-frame cloud for the network; points outside its frame are left out."""
    xyz = canonical_to_network(canonical_xyz)
    inside = ((xyz[:, 0] >= 0) & (xyz[:, 0] < EXTENT) & (xyz[:, 1] >= 0) & (xyz[:, 1] < EXTENT)
              & (xyz[:, 2] >= -0.5) & (xyz[:, 2] < MAX_HEIGHT))
    xyz = xyz[inside]
    xyz[:, 2] += 0.5  # voxel indices must be non-negative; heights from -0.5 m
    means, counts, coords = voxelize(xyz, voxel_size)
    centres = (coords + 0.5) * voxel_size
    feats = np.empty((len(means), 5), np.float32)
    feats[:, :3] = (means - centres) / voxel_size
    feats[:, 3] = np.log1p(counts)
    feats[:, 4] = (means[:, 2] - 0.5) / 3.0
    return VoxelInput(coords.astype(np.int64), feats)
