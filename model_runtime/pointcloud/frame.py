"""The canonical frame: z up, the floor at z = 0, the main walls along x and y, the
scan centred in x/y — and the rigid transform back to the scan's own coordinates.

Estimation, in order (each step on a fixed subsample, so it costs the same for any scan):
1. Up axis. A single-storey indoor scan is 1.8–4.5 m tall, and that is usually its
   smallest dimension; see `estimate_up` (y-up exports are the common wrong case).
   `up=` forces an axis. The sign of the axis is kept: upside-down scans need `up="-z"`.
2. Floor: the lowest strong peak of the height histogram (2 cm bins), refined to the
   mean height of the points within 3 cm of it. A plane fitted to the floor points
   corrects a small tilt (a robot's or a tripod's, up to 5°) before the floor is
   measured again.
3. Yaw: walls are vertical planes, so when the walls lie along x and y the horizontal
   histograms of the wall-height points are sharpest. We search yaw in [0°, 90°)
   for the largest sum of squared bin counts, coarse then fine (0.05°).
The transform is built from exact pieces (a permutation, a rotation about z, a
translation) and its inverse is computed in closed form (Rᵀ, −Rᵀt), not by inversion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SAMPLE = 200_000  # points used for estimation
STOREY = (1.8, 4.5)  # m: the plausible height range of a single-storey indoor scan
_UP_ROTATIONS = {  # rotations (det +1) that bring the named axis to +z
    "z": np.eye(3),
    "y": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),  # y-up → z-up, as Blender imports glTF
    "x": np.array([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]]),
    "-z": np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]]),
    "-y": np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]),
    "-x": np.array([[0, -1.0, 0], [0, 0, 1.0], [-1.0, 0, 0]]),
}


@dataclass
class Frame:
    """What was estimated, and the transforms (float64 4×4) both ways."""

    to_canonical: np.ndarray
    to_scan: np.ndarray
    up: str  # the scan axis that became +z
    floor: float  # the floor's height along the up axis (after turning it to +z), in metres
    yaw: float  # radians, in [-π/4, π/4): the rotation about z that aligned the walls


def invert_rigid(matrix: np.ndarray) -> np.ndarray:
    """The exact inverse of a rigid transform: [Rᵀ | −Rᵀ t]."""
    m = np.asarray(matrix, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = m[:3, :3].T
    out[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return out


def _sample(xyz: np.ndarray) -> np.ndarray:
    xyz = np.asarray(xyz)
    xyz = xyz[np.isfinite(xyz).all(axis=1)]
    if len(xyz) > SAMPLE:  # an even stride: deterministic and spread over the whole scan
        xyz = xyz[:: len(xyz) // SAMPLE + 1]
    return xyz.astype(np.float64)


def _extent(values: np.ndarray) -> float:
    lo, hi = np.percentile(values, [1, 99])
    return float(hi - lo)


def estimate_up(xyz: np.ndarray) -> str:
    """The axis (x, y or z, sign kept) that is most likely vertical.

    A storey is 1.8–4.5 m tall and usually the scan's smallest dimension: we take the
    smallest axis of plausible extent, preferring z unless another is clearly (0.3 m)
    smaller; when no axis is plausible, z. `up=` overrides this guess.
    """
    extents = {axis: _extent(xyz[:, i]) for i, axis in enumerate("xyz")}
    plausible = [a for a, e in extents.items() if STOREY[0] <= e <= STOREY[1]]
    if not plausible:
        return "z"
    smallest = min(plausible, key=extents.get)
    if "z" in plausible and extents["z"] <= extents[smallest] + 0.3:
        return "z"
    return smallest


def estimate_floor(heights: np.ndarray, bin_size: float = 0.02) -> float:
    """The lowest strong peak of the height histogram, refined to a mean."""
    lo, hi = np.percentile(heights, [0.5, 99.5])
    lo, hi = lo - 0.1, hi + 0.1
    bins = max(1, int(math.ceil((hi - lo) / bin_size)))
    counts, edges = np.histogram(heights, bins=bins, range=(lo, hi))
    lower = counts[: max(1, int(bins * 0.4))]  # floor peak lies in the lower part of the scan
    strong = np.flatnonzero(lower >= 0.25 * lower.max())
    centre = (edges[strong[0]] + edges[strong[0] + 1]) / 2
    near = heights[np.abs(heights - centre) <= 0.03]
    return float(near.mean()) if len(near) else float(np.percentile(heights, 1))


def _tilt_to_level(upright: np.ndarray, floor: float) -> np.ndarray:
    """The rotation (3×3) that levels the plane fitted to the floor points, or identity."""
    slab = upright[np.abs(upright[:, 2] - floor) <= 0.08]
    if len(slab) < 500:
        return np.eye(3)
    for _ in range(3):  # least squares, then trim what lies off the plane (furniture feet, noise)
        design = np.c_[slab[:, 0], slab[:, 1], np.ones(len(slab))]
        coef = np.linalg.lstsq(design, slab[:, 2], rcond=None)[0]
        residual = slab[:, 2] - design @ coef
        slab = slab[np.abs(residual) <= max(0.02, 2.5 * residual.std())]
    normal = np.array([-coef[0], -coef[1], 1.0])
    normal /= np.linalg.norm(normal)
    angle = math.acos(min(1.0, normal[2]))
    if angle < math.radians(0.1) or angle > math.radians(5.0):  # level already, or not a tilt
        return np.eye(3)
    axis = np.cross(normal, [0.0, 0.0, 1.0])
    axis /= np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)  # Rodrigues


def _sharpness(xy: np.ndarray, angles: np.ndarray, bin_size: float) -> np.ndarray:
    scores = np.empty(len(angles))
    for k, angle in enumerate(angles):
        c, s = math.cos(angle), math.sin(angle)
        u = xy[:, 0] * c + xy[:, 1] * s
        v = -xy[:, 0] * s + xy[:, 1] * c
        total = 0.0
        for w in (u, v):
            counts = np.bincount(((w - w.min()) / bin_size).astype(np.int64)).astype(np.float64)
            total += float(counts @ counts)
        scores[k] = total
    return scores


def estimate_yaw(xy: np.ndarray) -> float:
    """The yaw in [-π/4, π/4) that turns the dominant walls onto the x and y axes."""
    if len(xy) > 50_000:
        xy = xy[:: len(xy) // 50_000 + 1]
    lo, hi = np.percentile(xy, [1, 99], axis=0)
    xy = xy[((xy >= lo - 1.0) & (xy <= hi + 1.0)).all(axis=1)]  # far returns would only widen the bins
    xy = xy - np.median(xy, axis=0)
    coarse = np.radians(np.arange(0.0, 90.0, 1.0))
    best = coarse[int(np.argmax(_sharpness(xy, coarse, 0.05)))]
    fine = best + np.radians(np.arange(-1.5, 1.5, 0.05))
    best = fine[int(np.argmax(_sharpness(xy, fine, 0.02)))]
    return float((best + math.pi / 4) % (math.pi / 2) - math.pi / 4)


def estimate_frame(xyz: np.ndarray, *, up: str = "auto") -> Frame:
    """Estimate the canonical frame of a scan (N×3, any origin, yaw and up axis)."""
    points = _sample(xyz)
    if len(points) < 3:
        raise ValueError(f"a canonical frame needs at least 3 finite points, got {len(points)}")
    if up == "auto":
        up = estimate_up(points)
    if up not in _UP_ROTATIONS:
        raise ValueError(f"up must be 'auto' or one of {sorted(_UP_ROTATIONS)}, not {up!r}")
    level = _UP_ROTATIONS[up]
    upright = points @ level.T
    floor = estimate_floor(upright[:, 2])
    tilt = _tilt_to_level(upright, floor)
    if not np.array_equal(tilt, np.eye(3)):
        level = tilt @ level
        upright = points @ level.T
        floor = estimate_floor(upright[:, 2])
    top = np.percentile(upright[:, 2], 99)
    walls = upright[(upright[:, 2] > floor + 0.2) & (upright[:, 2] < max(top - 0.2, floor + 0.4))]
    yaw = estimate_yaw((walls if len(walls) >= 100 else upright)[:, :2])

    c, s = math.cos(-yaw), math.sin(-yaw)
    spin = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rotation = spin @ level
    turned = points @ rotation.T
    lo, hi = np.percentile(turned[:, :2], [2, 98], axis=0)
    centre = (lo + hi) / 2
    to_canonical = np.eye(4)
    to_canonical[:3, :3] = rotation
    to_canonical[:3, 3] = [-centre[0], -centre[1], -floor]
    return Frame(to_canonical, invert_rigid(to_canonical), up, floor, yaw)


def canonical_frame(xyz: np.ndarray, *, up: str = "auto") -> np.ndarray:
    """The 4×4 transform (float64) from scan coordinates to the canonical frame."""
    return estimate_frame(xyz, up=up).to_canonical


def apply(matrix: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """Points moved by a 4×4 transform (computed in float64, returned float32)."""
    m = np.asarray(matrix, dtype=np.float64)
    return (np.asarray(xyz, dtype=np.float64) @ m[:3, :3].T + m[:3, 3]).astype(np.float32)
