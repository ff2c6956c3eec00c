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


def thinned(xyz: np.ndarray, max_points: int) -> np.ndarray:
    """At most `max_points` of the points, evenly: a fixed draw (the same points every
    run), in their order."""
    if len(xyz) <= max_points:
        return xyz
    return xyz[np.sort(np.random.default_rng(0).choice(len(xyz), max_points, replace=False))]


class PointGrid:
    """The points inside the scan's extent (`within_extent`), bucketed by floor-plan cell;
    with `max_points`, a denser scan thinned to that many first (the same points every
    run: a fixed draw). `xyz` holds them in cell order (row by row, each cell's points
    in their original order), so that the points of a run of cells are one slice."""

    def __init__(self, xyz: np.ndarray, cell: float = CELL, max_points: int | None = None):
        xyz = within_extent(xyz)  # before thinning: far outliers would take a share of the thinned points
        if max_points is not None:
            xyz = thinned(xyz, max_points)
        self.cell = cell
        if len(xyz) == 0:
            self.xyz, self.origin, self.shape = xyz, np.zeros(2), (1, 1)
            self.starts = np.zeros(2, np.int64)
            return
        x, y = xyz[:, 0], xyz[:, 1]  # a column at a time: numpy is several times slower on the (n, 2) slice
        self.origin = np.array([x.min(), y.min()])
        i = ((x - self.origin[0]) * (1.0 / cell)).astype(np.int64)  # ≥ 0: truncation is the floor
        j = ((y - self.origin[1]) * (1.0 / cell)).astype(np.int64)
        self.shape = (int(i.max()) + 1, int(j.max()) + 1)
        key = i * self.shape[1] + j
        cells = self.shape[0] * self.shape[1]
        if cells <= np.iinfo(np.uint16).max:  # numpy sorts 16-bit keys by radix: ten times faster, as stable
            key = key.astype(np.uint16)
        self.xyz = xyz[np.argsort(key, kind="stable")]
        self.starts = np.r_[0, np.cumsum(np.bincount(key, minlength=cells))]  # cell k: xyz[starts[k]:starts[k + 1]]

    def points_near(self, a, b, reach: float) -> np.ndarray:
        """The points whose cells lie within `reach` of the segment a–b's bounding box."""
        if len(self.xyz) == 0:
            return self.xyz
        lo = (np.minimum(a[:2], b[:2]) - reach - self.origin) / self.cell
        hi = (np.maximum(a[:2], b[:2]) + reach - self.origin) / self.cell
        i0, j0 = max(0, math.floor(lo[0])), max(0, math.floor(lo[1]))
        i1, j1 = min(self.shape[0] - 1, math.floor(hi[0])), min(self.shape[1] - 1, math.floor(hi[1]))
        if i1 < i0 or j1 < j0:
            return self.xyz[:0]
        rows = [self.xyz[self.starts[i * self.shape[1] + j0]: self.starts[i * self.shape[1] + j1 + 1]]
                for i in range(i0, i1 + 1)]  # one row of cells is one slice
        return rows[0] if len(rows) == 1 else np.concatenate(rows)
