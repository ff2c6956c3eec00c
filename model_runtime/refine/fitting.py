"""Robust fitting of a wall's line to the points near it, and of edges along a line.

Walls stand upright, so a wall's plane is a line in the floor plan: everything here
works on 2D coordinates (along the wall `s`, across it `d`) and heights `z`. The
geometric method (`--method geometric`) and the refinement share these fits.

numpy only (it runs in Blender); open3d, where installed, only proposes the plane
(`propose_offset`), and the same robust polish follows, so both give the same line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PEAK_BIN = 0.01  # m: histogram bin of offsets across a wall
CLEAR_SHARE = 0.1  # of the strongest peak across a wall: a weaker one is no clear surface
INLIER = 0.04  # m: points this close to the peak's line take part in the fit
MIN_SCALE = 0.004  # m: noise floor of the robust scale (a perfect synthetic plane has none)


@dataclass
class LineFit:
    """A fitted wall line: a point on it, its unit direction, and how well the points support it."""

    point: np.ndarray  # (2,)
    direction: np.ndarray  # (2,) unit
    rms: float  # m: robust RMS distance of the inliers
    inliers: np.ndarray  # (k,) indices into the points given to fit_line

    @property
    def normal(self) -> np.ndarray:
        return np.array([-self.direction[1], self.direction[0]])

    @property
    def angle(self) -> float:
        return math.atan2(self.direction[1], self.direction[0]) % math.pi

    def offset(self, xy: np.ndarray) -> np.ndarray:
        """Signed distance of points (…, 2) from the line."""
        return (np.asarray(xy) - self.point) @ self.normal


def histogram_peaks(values: np.ndarray, lo: float, hi: float, bin_size: float, min_count: float) -> list[tuple[float, float]]:
    """(position, weight) of the local maxima of a lightly smoothed histogram of the values
    in [lo, hi), strongest first. Values outside are left out, not piled into the end
    bins: there they would make a peak at the range's edge where no surface is."""
    n = max(1, int(math.ceil((hi - lo) / bin_size)))
    index = np.floor((np.asarray(values, float) - lo) / bin_size)
    index = index[(index >= 0) & (index < n)].astype(np.int64)
    if len(index) == 0:
        return []
    counts = np.bincount(index, minlength=n).astype(float)
    smooth = np.convolve(counts, [1, 2, 3, 2, 1], "same") / 9.0
    padded = np.r_[-1.0, smooth, -1.0]
    is_peak = (padded[1:-1] >= padded[:-2]) & (padded[1:-1] > padded[2:]) & (smooth >= min_count)
    peaks = [(lo + (i + 0.5) * bin_size, float(smooth[i])) for i in np.flatnonzero(is_peak)]
    return sorted(peaks, key=lambda p: -p[1])


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of each run of True."""
    edges = np.diff(np.r_[0, mask.astype(int), 0])
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def line_crossing(p: np.ndarray, u: np.ndarray, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
    """Where line p + t·u meets line q + r·v; None for (nearly) parallel lines."""
    det = u[0] * (-v[1]) - u[1] * (-v[0])
    if abs(det) < math.sin(math.radians(10.0)):
        return None
    t = ((q - p)[0] * (-v[1]) - (q - p)[1] * (-v[0])) / det
    return p + t * u


def level_of(values: np.ndarray, peak: float) -> float:
    """A histogram peak's height to below its bin: the mean of the values in its centimetres."""
    close = values[np.abs(values - peak) < 0.015]
    return float(close.mean()) if len(close) else peak


def clear_surfaces(d: np.ndarray, lo: float, hi: float, min_support: int) -> list[float]:
    """Offsets in [lo, hi) where a surface clearly is: histogram peaks (PEAK_BIN) of at
    least CLEAR_SHARE of the strongest. The few points of walls running across the range
    (their ends) and of clutter make weak peaks anywhere; a surface seen even sparsely
    stands out of them."""
    peaks = histogram_peaks(d, lo, hi, PEAK_BIN, min_count=max(2.0, min_support / 40))
    return [p for p, weight in peaks if weight >= CLEAR_SHARE * peaks[0][1]]


def candidate_offsets(d: np.ndarray, band: float, min_support: int, count: int = 3) -> list[float]:
    """Offsets across the predicted line where a surface clearly is (`clear_surfaces`),
    nearest the prediction first. The nearest is not always the wall's: a partition's
    other face is a surface too, 10–25 cm away, and so is furniture in front of a wall."""
    return sorted(clear_surfaces(d, -band, band, min_support), key=abs)[:count]


def fit_line(xy: np.ndarray, point: np.ndarray, direction: np.ndarray, *, fixed_direction: bool = False,
             iterations: int = 4) -> LineFit | None:
    """Total-least-squares line through `xy`, started from (point, direction), with Tukey
    weights so that clutter and the far side of a partition do not pull it. With
    `fixed_direction` only the offset is fitted. None if fewer than 3 points take part."""
    xy = np.asarray(xy, np.float64)
    point, direction = np.asarray(point, float), np.asarray(direction, float)
    direction = direction / np.linalg.norm(direction)
    weights = np.ones(len(xy))
    for _ in range(iterations):
        normal = np.array([-direction[1], direction[0]])
        r = (xy - point) @ normal
        scale = max(1.4826 * _median(np.abs(r)) if len(r) else 0.0, MIN_SCALE)
        c = 4.685 * scale
        weights = np.where(np.abs(r) < c, (1 - (r / c) ** 2) ** 2, 0.0)
        if np.count_nonzero(weights) < 3:
            return None
        centre = weights @ xy / weights.sum()
        if not fixed_direction:  # the principal axis of the weighted 2×2 covariance, in closed form
            qx, qy = xy[:, 0] - centre[0], xy[:, 1] - centre[1]
            wx, wy = weights * qx, weights * qy
            angle = 0.5 * math.atan2(2.0 * float(wx @ qy), float(wx @ qx) - float(wy @ qy))
            new = np.array([math.cos(angle), math.sin(angle)])
            direction = new if new @ direction >= 0 else -new
        point = point + ((centre - point) @ normal) * normal if fixed_direction else centre
    normal = np.array([-direction[1], direction[0]])
    r = (xy - point) @ normal
    inliers = np.flatnonzero(weights > 0)
    rms = math.sqrt(float(weights @ r ** 2) / float(weights.sum()))  # the outliers' weights are 0
    return LineFit(point=point, direction=direction, rms=rms, inliers=inliers)


def _median(values: np.ndarray) -> float:
    """np.median of a non-empty 1D array, without its generality's cost (a wall's fit takes
    thousands of them)."""
    n = len(values)
    if n % 2:
        return float(np.partition(values, n // 2)[n // 2])
    low, high = np.partition(values, (n // 2 - 1, n // 2))[n // 2 - 1: n // 2 + 1]
    return 0.5 * (float(low) + float(high))


def propose_offset(xyz: np.ndarray, point: np.ndarray, normal: np.ndarray) -> float | None:
    """open3d's RANSAC plane on the band's points, as an offset along `normal` (None without
    open3d, or if its plane is not upright). Only a starting point: fit_line polishes it."""
    try:
        import open3d as o3d
    except ImportError:
        return None
    if len(xyz) < 10:
        return None
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(xyz, np.float64)))
    o3d.utility.random.seed(0)
    (a, b, c, d), _ = cloud.segment_plane(distance_threshold=0.02, ransac_n=3, num_iterations=200)
    n = np.array([a, b])
    if abs(c) > 0.2 or np.linalg.norm(n) < 0.9:
        return None
    # plane: n·p + d = 0 → offset of the plane from `point` along `normal`
    sign = 1.0 if n @ normal >= 0 else -1.0
    return float(sign * (-(d) - n @ point) / np.linalg.norm(n))


def empty_run(values: np.ndarray, centre: float, lo: float, hi: float, bin_size: float,
              max_count: int = 0, open_start: bool = False) -> tuple[float, float] | None:
    """The stretch around `centre` with no points (at most `max_count` per bin), measured
    to the nearest points on either side: (start, end), or None if `centre` is not empty
    or the stretch reaches `lo`/`hi` (no edge seen) — with `open_start` it may reach `lo`
    (a door's opening reaches the floor), and start is then `lo`."""
    n = max(1, int(math.ceil((hi - lo) / bin_size)))
    idx = ((values - lo) / bin_size).astype(np.int64)
    inside = (idx >= 0) & (idx < n)
    counts = np.bincount(idx[inside], minlength=n)
    k = int((centre - lo) / bin_size)
    if not 0 <= k < n:
        return None
    if counts[k] > max_count:  # the predicted centre sits on points: look a little to either side
        near = [j for j in range(max(0, k - 3), min(n, k + 4)) if counts[j] <= max_count]
        if not near:
            return None
        k = min(near, key=lambda j: abs(j - k))
    left = k
    while left > 0 and counts[left - 1] <= max_count:
        left -= 1
    right = k
    while right < n - 1 and counts[right + 1] <= max_count:
        right += 1
    if (left == 0 and not open_start) or right == n - 1:
        return None
    v = values[inside]
    start, end = lo + left * bin_size, lo + (right + 1) * bin_size
    below = v[(v < start) & (v >= start - bin_size)]
    above = v[(v >= end) & (v < end + bin_size)]
    start = float(below.max()) if len(below) and left > 0 else start
    return start, float(above.min()) if len(above) else end
