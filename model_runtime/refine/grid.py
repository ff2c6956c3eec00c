"""A floor-plan grid over the points, so that each wall looks only at the points near it.

Refining an apartment asks for the points near each of ~40 walls and openings; a
bucket grid turns each ask into a gather of a few cells instead of a pass over every
point. numpy only.
"""

from __future__ import annotations

import math

import numpy as np

CELL = 0.5  # m
EXTENT_QUANTILE = 0.0005  # the floor plan's extent: this far into the points from either side …
EXTENT_MARGIN = 1.0  # m … plus this much


def within_extent(xyz: np.ndarray) -> np.ndarray:
    """The points inside the scan's floor-plan extent (quantiles, plus a margin): a few far
    outliers — a depth that crossed zero lands kilometres away — must not size a grid
    or a histogram. The points themselves (no copy) where every one is inside."""
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    with np.errstate(over="ignore", invalid="ignore"):  # a sum with an inf or a nan in it is not finite
        finite = np.isfinite(xyz[:, 0] + xyz[:, 1] + xyz[:, 2])
    if not finite.all():
        xyz = xyz[finite]
    if len(xyz) == 0:
        return xyz
    lo, hi = np.quantile(xyz[:, :2], [EXTENT_QUANTILE, 1 - EXTENT_QUANTILE], axis=0)
    lo, hi = lo - EXTENT_MARGIN, hi + EXTENT_MARGIN
    x, y = xyz[:, 0], xyz[:, 1]
    inside = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])
    return xyz if inside.all() else xyz[inside]


class PointGrid:
    """The points inside the scan's extent (`within_extent`), bucketed by floor-plan cell;
    with `max_points`, a denser scan thinned to that many first (the same points every
    run: a fixed draw)."""

    def __init__(self, xyz: np.ndarray, cell: float = CELL, max_points: int | None = None):
        self.xyz = within_extent(xyz)  # before thinning: far outliers would take a share of the thinned points
        if max_points is not None and len(self.xyz) > max_points:
            self.xyz = self.xyz[np.sort(np.random.default_rng(0).choice(len(self.xyz), max_points, replace=False))]
        self.cell = cell
        if len(self.xyz) == 0:
            self.origin, self.shape = np.zeros(2), (1, 1)
            self.order, self.starts = np.zeros(0, np.int64), np.zeros(2, np.int64)
            return
        self.origin = self.xyz[:, :2].min(0)
        ij = np.floor((self.xyz[:, :2] - self.origin) / cell).astype(np.int64)
        self.shape = (int(ij[:, 0].max()) + 1, int(ij[:, 1].max()) + 1)
        key = ij[:, 0] * self.shape[1] + ij[:, 1]
        self.order = np.argsort(key, kind="stable")
        counts = np.bincount(key, minlength=self.shape[0] * self.shape[1])
        self.starts = np.r_[0, np.cumsum(counts)]  # cell k's points: order[starts[k]:starts[k + 1]]

    def near_segment(self, a, b, reach: float) -> np.ndarray:
        """Indices of the points whose cells lie within `reach` of the segment a–b's bounding box."""
        if len(self.order) == 0:
            return np.zeros(0, np.int64)
        lo = (np.minimum(a[:2], b[:2]) - reach - self.origin) / self.cell
        hi = (np.maximum(a[:2], b[:2]) + reach - self.origin) / self.cell
        i0, j0 = max(0, math.floor(lo[0])), max(0, math.floor(lo[1]))
        i1, j1 = min(self.shape[0] - 1, math.floor(hi[0])), min(self.shape[1] - 1, math.floor(hi[1]))
        if i1 < i0 or j1 < j0:
            return np.zeros(0, np.int64)
        parts = [self.order[self.starts[i * self.shape[1] + j0]: self.starts[i * self.shape[1] + j1 + 1]]
                 for i in range(i0, i1 + 1)]  # one row of cells is one contiguous run of the sort
        return np.concatenate(parts) if parts else np.zeros(0, np.int64)
