"""Rooms from the points alone: wall faces, the grid of cells they cut the floor plan
into, the cells that are free space, the rooms those make, and each room's loop of walls.

Works in a frame where z is up, the floor at 0 and the main walls along x and y (the
data layer's canonical frame). numpy only.

    points near the ceiling ──face_lines──▶ x = c and y = c lines where walls' faces are
    lines ──▶ a grid of cells; each cell edge a wall or not (points along it, up to the
              ceiling: the room's, where a wardrobe's top reads as its cells' ceiling;
              no floor right beside it on both sides, as furniture has)
    cells ──▶ outside (reached from beyond the scan without crossing a wall), solid
              (the inside of a partition: thin, walled on both long sides), or free
    free cells joined through open edges ──▶ rooms ──▶ each room's boundary: its walls
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..language import Wall
from ..refine.fitting import histogram_peaks, true_runs

CEILING_CELL = 0.5  # m: the ceiling-height map's cells
LOW_CELL = 0.5  # m: a cell whose ceiling reads this much under its neighbours' has furniture's top for it
TOP_BAND = (0.7, 0.03)  # m below the local ceiling: the band whose points propose wall faces
EDGE_FLOOR = 0.1  # m: points above this count for a wall's coverage
LINE_BIN = 0.01  # m
LINE_MERGE = 0.05  # m: face lines closer than this are one
MIN_LINE_POINTS = 8  # the smoothed histogram peak (about 25 points within ±2 cm of the line)
LINE_SHARE = 0.002  # of the points near the ceiling: a face line has at least this many, and MIN_LINE_POINTS
LINE_RELATIVE = 0.03  # of the strongest face line: a weaker peak is clutter
EDGE_BIN = (0.05, 0.3)  # m: resolution of a line's coverage, finest and coarsest (see _edge_bin)
POINTS_PER_BIN = 1.5  # expected points per coverage bin on a wall: a sparse scan gets coarser bins
EDGE_BAND = 0.03  # m: points this close to a line lie on it
TOP_Z = (0.4, 0.06)  # m below the local ceiling: where a wall's points reach and furniture's rarely do
TOP_SUPPORT = 0.15  # share of a cell edge with points just under the ceiling for it to be a wall
CONTINUED_TOP = 0.08  # …or this much, where it continues a wall along its line (`_continued`)
SAME_FACE = 0.1  # m: a line this near a wall's line, and parallel, reads the same face (`_continued`)
WALL_COVERAGE = 0.45  # share of a cell edge with points along it for the edge to be a wall (measured on the
# development scenes against 0.5: walls +0.004/0/+0.015/+0.013, mean F1 +0.003; the same sign with 1 cm more
# noise and with 70 % or 85 % of the points; 0.4 and 0.35 no better, 0.3 worse)
FLOOR_SURFACE = 0.03  # m: points this close to the floor (z = 0) are the floor's own
FLOOR_BESIDE = (0.025, 0.07)  # m either side of a line: where the floor shows right up to what stands on it
FLOOR_RUNS_ON = 0.6  # share of an edge's covered stretch with the floor beside it on both sides: furniture, no wall
BEHIND_REACH = (0.35, 1.2)  # m: how far behind a wardrobe's front the wall it stands against is
PARTITION_MAX = 0.32  # m: a cell this thin between two walls is the inside of a partition
GAP_FILL = 1.0  # m: an open stretch of a line this short between two walls is filled…
FURNITURE_SIDE = 1.0  # m: …but not one from a partition's face to a box's side shorter than this (`_box_sides`)
BOX_DEPTH = (0.2, 1.5)  # m: a box's two sides are this far apart
CROSS_REACH = 0.3  # m: a wall this far either side of a line crosses it
MIN_ROOM_AREA = 1.5  # m²
MIN_ROOM_WIDTH = 0.7  # m: a room's floor area over its longest side; a corridor is wider
MIN_FREE_WALL = 1.0  # m
MIN_EDGE = 0.25  # m: a room's boundary step shorter than this is a reveal or a frame, not a wall
FLOOR_BIN = 0.1  # m: squares of the floor counted as seen or not
FLOOR_SEEN = 0.5  # share of a cell's floor seen for walls in two directions to enclose it
FLOOR_Z = 0.08  # m: points this close to the floor (z = 0) are the floor


@dataclass
class Grid:
    xs: np.ndarray  # sorted x of the lines x = c
    ys: np.ndarray  # sorted y of the lines y = c
    wall_x: np.ndarray  # (len(xs), len(ys) - 1): edge on line x = xs[i] between ys[j] and ys[j + 1] is a wall
    wall_y: np.ndarray  # (len(ys), len(xs) - 1): edge on line y = ys[j] between xs[i] and xs[i + 1] is a wall


def ceiling_map(xyz: np.ndarray, cell: float = CEILING_CELL) -> tuple[np.ndarray, np.ndarray]:
    """Per point, the ceiling height above it: a high quantile of the heights in its map
    cell; and the *room's* ceiling there — the median of those of its cell and the eight
    around it, where that is more than LOW_CELL higher. A wardrobe's top, scanned where
    the ceiling above it barely was, makes its cells read low; its neighbours in the open
    room read the ceiling (a cell's few stray points above the ceiling move no median)."""
    if len(xyz) == 0:
        return np.zeros(0), np.zeros(0)
    ij = np.floor(xyz[:, :2] / cell).astype(np.int64)
    ij -= ij.min(0)
    key = ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1]  # one integer per cell: a 1D sort, not a sort of rows
    order = np.lexsort((xyz[:, 2], key))  # by cell, then by height within it
    starts = np.flatnonzero(np.r_[True, key[order][1:] != key[order][:-1]])
    counts = np.diff(np.r_[starts, len(order)])
    top = xyz[order[starts + np.floor(0.98 * (counts - 1)).astype(np.int64)], 2]  # 98th percentile per cell
    inverse = np.empty(len(xyz), np.int64)
    inverse[order] = np.repeat(np.arange(len(starts)), counts)  # each point's cell, in the cells' order
    i, j = (ij[order[starts]] + 1).T  # each occupied cell, in an image with a border of empty cells
    image = np.full((int(i.max()) + 2, int(j.max()) + 2), np.nan)
    image[i, j] = top
    around = np.stack([image[i + di, j + dj] for di in (-1, 0, 1) for dj in (-1, 0, 1)])
    room = np.nanmedian(around, axis=0)  # the cell itself is never empty: no all-nan column
    return top[inverse], np.where(room > top + LOW_CELL, room, top)[inverse]


def face_lines(xyz: np.ndarray, ceiling: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x and y coordinates of wall faces: peaks of the histograms of the points just below
    the ceiling (furniture rarely reaches there; walls always do)."""
    band = (xyz[:, 2] > ceiling - TOP_BAND[0]) & (xyz[:, 2] < ceiling - TOP_BAND[1]) & (xyz[:, 2] > 1.0)
    top = xyz[band]
    lines = []
    for axis in (0, 1):
        v = top[:, axis]
        if len(v) == 0:
            lines.append(np.zeros(0))
            continue
        least = max(MIN_LINE_POINTS, LINE_SHARE * len(v))  # a dense scan's furniture tops make peaks of a few points
        peaks = histogram_peaks(v, float(v.min()) - 0.05, float(v.max()) + 0.05, LINE_BIN, least)
        strongest = peaks[0][1] if peaks else 0.0
        kept: list[float] = []
        for position, weight in peaks:  # strongest first: a weaker peak next to a kept one is its shoulder
            if weight >= LINE_RELATIVE * strongest and all(abs(position - k) >= LINE_MERGE for k in kept):
                kept.append(position)
        lines.append(np.array(sorted(kept)))
    return lines[0], lines[1]


def _coverage(along: np.ndarray, lo: float, n: int, bin_size: float) -> np.ndarray:
    """Which bins (n of them from lo) have points."""
    idx = np.floor((along - lo) / bin_size).astype(np.int64)
    hit = np.zeros(n, bool)
    hit[idx[(idx >= 0) & (idx < n)]] = True
    return hit


def wall_edges(xyz: np.ndarray, xs: np.ndarray, ys: np.ndarray, ceiling: np.ndarray,
               room_ceiling: np.ndarray | None = None) -> Grid:
    """Which edges of the grid the points show as walls: covered along at least WALL_COVERAGE
    of their length by points of any height, and reaching up to the ceiling somewhere
    along it (TOP_SUPPORT of it near the ceiling): furniture stands against walls, and
    its faces are covered too, but it stops short of the ceiling (an edge that continues
    a wall along its line needs less of it: `_continued`). Where the ceiling
    above a wardrobe was barely scanned its top reads as the ceiling, and its front as
    a wall; so with `room_ceiling` (`ceiling_map`'s second map) an edge that reaches
    only the low local ceiling, not the room's, is furniture where a line BEHIND_REACH
    from it (too far for a partition's other face) has an edge that reaches the room's
    ceiling over the same stretch: the wall the wardrobe stands against. And an edge
    whose covered stretch has the floor's own points right beside it on both sides
    (FLOOR_BESIDE, along FLOOR_RUNS_ON of it) is something standing in the room — a
    desk's or a table's side, whose top can read as its cells' ceiling where the scan
    missed the ceiling above — never a wall: beyond a wall's face lies the wall itself,
    a partition's inside or the outside, with no floor (measured on the development
    scenes: walls +0.008, +0.004 and +0.018 on three sets of four, the first unchanged;
    means +0.006, +0.002, +0.004, the fourth set's doors −0.003 and windows −0.004; with
    1 cm more noise or 70 % of the points kept, no mean lower by more than 0.001). Only
    the covered stretch is read: through a doorway in the edge the floor runs on, and
    nothing stands there."""
    z = xyz[:, 2]
    body = xyz[(z > EDGE_FLOOR) & (z < ceiling - 0.05)]
    top = xyz[(z > ceiling - TOP_Z[0]) & (z < ceiling - TOP_Z[1])]
    floor = xyz[np.abs(z) < FLOOR_SURFACE]
    high = xyz[(z > room_ceiling - TOP_Z[0]) & (z < room_ceiling - TOP_Z[1])] if room_ceiling is not None else None
    step = _edge_bin(top, xs, ys)
    wall_x = np.zeros((len(xs), max(len(ys) - 1, 0)), bool)
    wall_y = np.zeros((len(ys), max(len(xs) - 1, 0)), bool)
    for lines, other, walls, axis in ((xs, ys, wall_x, 0), (ys, xs, wall_y, 1)):
        if len(other) < 2:
            continue
        lo = float(other[0])
        n = int(math.ceil((other[-1] - lo) / step)) + 1
        bins = np.floor((other - lo) / step + 0.5).astype(np.int64)
        body_near, top_near = _line_lookup(body, axis), _line_lookup(top, axis)
        high_near = _line_lookup(high, axis) if high is not None else None
        floor_ahead = _line_lookup(floor, axis, FLOOR_BESIDE)
        floor_behind = _line_lookup(floor, axis, (-FLOOR_BESIDE[1], -FLOOR_BESIDE[0]))
        reaches_room = np.zeros_like(walls)
        continues = np.zeros_like(walls)  # covered, and seen a little near the ceiling
        for i, c in enumerate(lines):
            covered = _coverage(body_near(c), lo, n, step)
            reaches = _coverage(top_near(c), lo, n, step)
            reaches_high = _coverage(high_near(c), lo, n, step) if high_near else None
            floor_on = covered & _coverage(floor_ahead(c), lo, n, step) & _coverage(floor_behind(c), lo, n, step)
            for j in range(len(other) - 1):
                a, b = bins[j], max(bins[j + 1], bins[j] + 1)
                standing = floor_on[a:b].sum() >= FLOOR_RUNS_ON * max(int(covered[a:b].sum()), 1)
                continues[i, j] = covered[a:b].mean() >= WALL_COVERAGE and reaches[a:b].mean() >= CONTINUED_TOP \
                    and not standing
                walls[i, j] = continues[i, j] and reaches[a:b].mean() >= TOP_SUPPORT
                if reaches_high is not None:
                    reaches_room[i, j] = walls[i, j] and reaches_high[a:b].mean() >= TOP_SUPPORT
        walled = walls.copy()
        for i, c in enumerate(lines):
            near = (np.abs(lines - c) < SAME_FACE) & (np.arange(len(lines)) != i)
            _continued(walls[i], continues[i] & ~walled[near].any(0))
        if high is not None:
            for i, c in enumerate(lines):
                behind = (np.abs(lines - c) > BEHIND_REACH[0]) & (np.abs(lines - c) < BEHIND_REACH[1])
                walls[i] &= reaches_room[i] | ~reaches_room[behind].any(0)
    # Both directions' edges first: a gap between two walls of one line is a corridor's width,
    # not a patch the scan missed, where the corridor's walls cross the line at both its ends.
    unfilled_x, unfilled_y = wall_x.copy(), wall_y.copy()
    boxes_x = _box_sides(unfilled_x, unfilled_y, xs, ys)
    boxes_y = _box_sides(unfilled_y, unfilled_x, ys, xs)
    for lines, other, walls, across, boxes in ((xs, ys, wall_x, unfilled_y, boxes_x), (ys, xs, wall_y, unfilled_x, boxes_y)):
        for i in range(len(lines)):
            _fill_gaps(walls[i], np.diff(other), _crossed(across, lines, i), _across_a_partition(across, np.diff(other), i),
                       boxes[i])
    return Grid(xs, ys, wall_x, wall_y)


def _continued(edges: np.ndarray, continues: np.ndarray) -> None:
    """A line's edges that `continue` a wall edge — an unbroken run of them along the line
    holds one — become wall: covered, and seen near the ceiling at least CONTINUED_TOP of
    their length. A partition's top the scan saw sparsely along part of it would leave
    gaps the rooms on both sides flood through as one; furniture standing on the line
    is covered too, but has nothing near the ceiling (measured on the development
    scenes, with SAME_FACE below: walls +0.025, +0.017 and +0.004 on three sets, the
    fourth unchanged; with no top asked, −0.012 and −0.016 on the clean sets: a cabinet's
    front continued the wall it stands in line with). The caller leaves out the edges
    where a line within SAME_FACE is wall already: there the continued edge only fences
    off a strip of that wall's own face (the real Aria walk's room lost a 13 cm strip so,
    and with it its ceiling's reading: 4.8 m for 6.4 m; on the development scenes, walls
    +0.005 on one set)."""
    for k0, k1 in true_runs(continues):
        if edges[k0:k1].any():
            edges[k0:k1] = True


def _crossed(across: np.ndarray, lines: np.ndarray, i: int) -> np.ndarray:
    """Per line of the other direction: whether it has walls on both sides of line i
    within CROSS_REACH of it (`across`: its edges, between consecutive `lines`): a wall
    crossing line i, not ending at it."""
    c = lines[i]
    below = (lines[1:] <= c + 1e-9) & (lines[1:] > c - CROSS_REACH)  # edges k: lines[k] to lines[k + 1]
    above = (lines[:-1] >= c - 1e-9) & (lines[:-1] < c + CROSS_REACH)
    return across[:, below].any(1) & across[:, above].any(1)


def _line_lookup(points: np.ndarray, axis: int, band: tuple[float, float] = (-EDGE_BAND, EDGE_BAND)):
    """A lookup: for a line `axis` = c, the other coordinate of the points from c + band[0]
    to c + band[1] (within EDGE_BAND of it by default; sorted once, sliced per line)."""
    order = np.argsort(points[:, axis], kind="stable")
    along, across = points[order, axis], points[order, 1 - axis]
    return lambda c: across[np.searchsorted(along, c + band[0]):np.searchsorted(along, c + band[1])]


def _edge_bin(top: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> float:
    """The coverage bin for this scan: long enough that a scanned wall puts POINTS_PER_BIN
    points near the ceiling into each, judged on the best-covered tenth of the face
    lines (most others are furniture, or walls the scan barely saw)."""
    rates = []
    for lines, axis, other in ((xs, 0, ys), (ys, 1, xs)):
        if len(other) < 2:
            continue
        extent = float(other[-1] - other[0])
        rates += [np.count_nonzero(np.abs(top[:, axis] - c) < EDGE_BAND) / max(extent, 1e-6) for c in lines]
    if not rates:
        return EDGE_BIN[0]
    rate = float(np.quantile(rates, 0.9))  # points per metre along a well-seen wall's top
    return float(np.clip(POINTS_PER_BIN / max(rate, 1e-6), *EDGE_BIN))


def _across_a_partition(across: np.ndarray, lengths: np.ndarray, i: int) -> np.ndarray:
    """Per edge of line i: whether it crosses a partition's inside — a cell thinner than
    PARTITION_MAX whose two faces (`across`: the other direction's edges) are walls beside
    the line, within two cells either side (a face can have a gap the scan left right at
    the line). Any line crossing a partition is covered there by the faces' own points,
    so such an edge is a wall of no line's own."""
    sides = [k for k in range(i - 2, i + 2) if 0 <= k < across.shape[1]]
    faced = np.zeros(len(lengths), bool)
    for k in sides:
        faced |= across[:-1, k] & across[1:, k]
    return (lengths < PARTITION_MAX) & faced


def _box_sides(walls: np.ndarray, across: np.ndarray, lines: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Per line, which of its edges are a box's side — a wardrobe's, a cabinet's: a run
    of wall shorter than FURNITURE_SIDE with a parallel run BOX_DEPTH beside it over
    the same stretch (half of the longer of the two), the two joined at one end by a
    wall across (`across`: the other direction's edges), its front or the wall it stands
    against. A tall one reaches the ceiling band, and its sides read as walls."""
    lengths = np.diff(other)
    sides = np.zeros_like(walls)
    runs = [list(true_runs(walls[i])) for i in range(len(lines))]
    for i, line_runs in enumerate(runs):
        for a, b in line_runs:
            if lengths[a:b].sum() >= FURNITURE_SIDE:
                continue
            for i2 in np.flatnonzero((np.abs(lines - lines[i]) > BOX_DEPTH[0]) & (np.abs(lines - lines[i]) < BOX_DEPTH[1])):
                lo, hi = sorted((i, int(i2)))
                twin = any(lengths[max(a, a2):min(b, b2)].sum() >= 0.5 * max(lengths[a:b].sum(), lengths[a2:b2].sum())
                           for a2, b2 in runs[i2])
                closed = any(across[end, lo:hi].all() for end in (a, b) if end < across.shape[0])
                if twin and closed:
                    sides[i, a:b] = True
                    break
    return sides


def _fill_gaps(edges: np.ndarray, lengths: np.ndarray, crossed: np.ndarray, in_partition: np.ndarray,
               box_side: np.ndarray) -> None:
    """Short open stretches between two wall edges of one line become wall: a patch of
    the wall the scan missed (glass, a dark picture, a shadow), not a way through —
    unless walls cross the line at both ends of the stretch (`crossed`, per line of the
    other direction): then it is the width of a corridor between them; or unless it
    runs from where the line crosses a partition's inside (`in_partition`, see
    `_across_a_partition`) to a box's side (`box_side`, see `_box_sides`): a tall
    wardrobe standing a little off a partition would otherwise be walled on to it and
    cut the room in two (measured on the development scenes: walls +0.012 on one set
    of four, a room no longer split, a hard set's windows +0.003, the rest unchanged;
    with 1 cm more noise means +0.009, 0, +0.007, +0.001, with 85 % of the points 0, 0,
    +0.008, 0, with 70 % −0.001, 0, 0, 0. Asking only that the line's own wall there be
    shorter than FURNITURE_SIDE, whatever its shape, gained a little more on the
    development scenes but split the real Aria walk's room, whose walls the sparse
    points show in short pieces)."""
    walled = np.flatnonzero(edges)
    for k0, k1 in zip(walled[:-1], walled[1:]):
        if k1 - k0 > 1 and lengths[k0 + 1:k1].sum() <= GAP_FILL and not (crossed[k0 + 1] and crossed[k1]):
            if in_partition[k0] != in_partition[k1] and box_side[k1 if in_partition[k0] else k0]:
                continue
            edges[k0 + 1:k1] = True


def _enclosed(grid: Grid, floor: np.ndarray | None = None) -> np.ndarray:
    """Cells with a wall ahead in at least three of the four axis directions. Asking for
    three, not all four, keeps a room whose wall the scan left a gap in: a flood from
    outside would pour through the gap and take the whole room. A cell with walls in two
    directions is enclosed too where the scan saw its floor (`floor`: the floor points'
    x, y) over FLOOR_SEEN of it: beside a cut corner the wall ahead is a diagonal, which
    no axis direction meets, and outside the rooms no floor is seen."""
    wx, wy = grid.wall_x.astype(int), grid.wall_y.astype(int)  # (nx + 1, ny), (ny + 1, nx)
    left = np.cumsum(wx, 0)[:-1] > 0  # a wall on some line x_k, k <= i
    right = np.cumsum(wx[::-1], 0)[::-1][1:] > 0  # on some line k >= i + 1
    below = (np.cumsum(wy, 0)[:-1] > 0).T
    above = (np.cumsum(wy[::-1], 0)[::-1][1:] > 0).T
    walled = left.astype(int) + right + below + above
    if floor is None or len(floor) == 0:
        return walled >= 3
    return (walled >= 3) | ((walled == 2) & (floor_seen(grid, floor) >= FLOOR_SEEN))


def floor_seen(grid: Grid, floor: np.ndarray) -> np.ndarray:
    """(len(xs) - 1, len(ys) - 1): the share of each cell's FLOOR_BIN squares with floor points."""
    nx, ny = len(grid.xs) - 1, len(grid.ys) - 1
    fx = np.arange(grid.xs[0] + FLOOR_BIN / 2, grid.xs[-1], FLOOR_BIN)  # the squares' centres
    fy = np.arange(grid.ys[0] + FLOOR_BIN / 2, grid.ys[-1], FLOOR_BIN)
    hit = np.zeros((len(fx), len(fy)), bool)
    ij = np.floor((floor - (grid.xs[0], grid.ys[0])) / FLOOR_BIN).astype(np.int64)
    keep = (ij[:, 0] >= 0) & (ij[:, 0] < len(fx)) & (ij[:, 1] >= 0) & (ij[:, 1] < len(fy))
    hit[ij[keep, 0], ij[keep, 1]] = True
    ci = np.clip(np.searchsorted(grid.xs, fx) - 1, 0, nx - 1)  # the cell each square lies in
    cj = np.clip(np.searchsorted(grid.ys, fy) - 1, 0, ny - 1)
    cell = (ci[:, None] * ny + cj[None, :]).ravel()
    seen = np.bincount(cell, weights=hit.ravel(), minlength=nx * ny)
    total = np.bincount(cell, minlength=nx * ny)
    return (seen / np.maximum(total, 1)).reshape(nx, ny)


def room_cells(grid: Grid, floor: np.ndarray | None = None) -> np.ndarray:
    """(len(xs) - 1, len(ys) - 1) labels: -1 outside or solid, else the room's index.
    `floor`: the floor points' x, y (see `_enclosed`)."""
    nx, ny = len(grid.xs) - 1, len(grid.ys) - 1
    if nx < 1 or ny < 1:
        return np.full((max(nx, 0), max(ny, 0)), -1)
    w, h = np.diff(grid.xs), np.diff(grid.ys)
    solid = np.zeros((nx, ny), bool)
    for i in range(nx):
        for j in range(ny):
            if w[i] < PARTITION_MAX and grid.wall_x[i, j] and grid.wall_x[i + 1, j]:
                solid[i, j] = True
            if h[j] < PARTITION_MAX and grid.wall_y[j, i] and grid.wall_y[j + 1, i]:
                solid[i, j] = True

    def neighbours(i, j):
        """Cells reached from (i, j) through an edge that is not a wall."""
        if i > 0 and not grid.wall_x[i, j]:
            yield i - 1, j
        if i < nx - 1 and not grid.wall_x[i + 1, j]:
            yield i + 1, j
        if j > 0 and not grid.wall_y[j, i]:
            yield i, j - 1
        if j < ny - 1 and not grid.wall_y[j + 1, i]:
            yield i, j + 1

    outside = ~_enclosed(grid, floor)
    labels = np.full((nx, ny), -1)
    areas = []
    for i in range(nx):
        for j in range(ny):
            if labels[i, j] >= 0 or outside[i, j] or solid[i, j]:
                continue
            labels[i, j], area, queue = len(areas), 0.0, deque([(i, j)])
            while queue:
                cell = queue.popleft()
                area += w[cell[0]] * h[cell[1]]
                for n in neighbours(*cell):
                    if labels[n] < 0 and not outside[n] and not solid[n]:
                        labels[n] = len(areas)
                        queue.append(n)
            areas.append(area)
    return _merge_small(labels, np.array(areas), w, h)


def _merge_small(labels: np.ndarray, areas: np.ndarray, w: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Regions too small to be rooms are dropped: too little floor, or too narrow (a
    strip between two faces, seen through a doorway) — except one that lies inside a
    room's bounding box and borders it: the floor behind a wardrobe whose front reads
    as a wall. It joins that room, so the room's wall runs behind the wardrobe, not
    along its front. Rooms are then numbered 0, 1, … in order."""
    nx, ny = labels.shape
    x_at, y_at = np.r_[0.0, np.cumsum(w)], np.r_[0.0, np.cumsum(h)]
    boxes = {}  # each region's cell bounding box (i0, i1, j0, j1)
    for r in range(len(areas)):
        ii, jj = np.nonzero(labels == r)
        boxes[r] = (ii.min(), ii.max(), jj.min(), jj.max())

    def mean_width(r: int) -> float:  # floor area over the longer side of its bounding box
        i0, i1, j0, j1 = boxes[r]
        return areas[r] / max(x_at[i1 + 1] - x_at[i0], y_at[j1 + 1] - y_at[j0], 1e-9)

    small = {r for r in range(len(areas)) if areas[r] < MIN_ROOM_AREA or mean_width(r) < MIN_ROOM_WIDTH}
    boxes = {r: box for r, box in boxes.items() if r not in small}
    for region in small:
        ii, jj = np.nonzero(labels == region)
        target = -1
        for r, (i0, i1, j0, j1) in boxes.items():
            inside = ii.min() >= i0 and ii.max() <= i1 and jj.min() >= j0 and jj.max() <= j1
            borders = any(labels[a, b] == r for i, j in zip(ii, jj)
                          for a, b in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)) if 0 <= a < nx and 0 <= b < ny)
            if inside and borders:
                target = r
                break
        labels[labels == region] = target
    kept = sorted(set(np.unique(labels[labels >= 0]).tolist()))
    renumber = np.full(len(areas) + 1, -1)
    renumber[kept] = np.arange(len(kept))
    return np.where(labels >= 0, renumber[labels], -1)


def room_loops(grid: Grid, labels: np.ndarray) -> list[list[tuple[float, float]]]:
    """Each room's outer boundary, counter-clockwise, corners only (collinear edges merged)."""
    loops = []
    nx, ny = labels.shape
    for room in range(int(labels.max()) + 1 if labels.size else 0):
        inside = labels == room
        edges = {}  # start grid point → end grid point, interior on the left
        for i in range(nx):
            for j in range(ny):
                if not inside[i, j]:
                    continue
                if j == 0 or not inside[i, j - 1]:
                    edges[(i, j)] = (i + 1, j)  # bottom, walking +x
                if i == nx - 1 or not inside[i + 1, j]:
                    edges[(i + 1, j)] = (i + 1, j + 1)  # right, walking +y
                if j == ny - 1 or not inside[i, j + 1]:
                    edges[(i + 1, j + 1)] = (i, j + 1)  # top, walking -x
                if i == 0 or not inside[i - 1, j]:
                    edges[(i, j + 1)] = (i, j)  # left, walking -y
        best = []
        while edges:  # each loop of the boundary; the room is the one of largest area
            start, loop = next(iter(edges)), []
            point = start
            while point in edges:
                loop.append(point)
                point = edges.pop(point)
            coords = [(float(grid.xs[i]), float(grid.ys[j])) for i, j in loop]
            if _area(coords) > _area(best):
                best = coords
        if len(best) >= 3:
            loop = _without_steps(_corners_only(best))
            if len(loop) >= 3:
                loops.append(loop)
    return loops


def _area(poly) -> float:
    if len(poly) < 3:
        return 0.0
    p = np.array(poly)
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def _corners_only(poly):
    """Drop the points where the boundary goes straight on."""
    out = []
    n = len(poly)
    for k in range(n):
        a, b, c = np.array(poly[k - 1]), np.array(poly[k]), np.array(poly[(k + 1) % n])
        if abs((b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])) > 1e-12:
            out.append(poly[k])
    return out


def _without_steps(loop, min_edge: float = MIN_EDGE):
    """The loop without its short steps: the boundary jogs a few centimetres at a window's
    reveal, a door frame or a shelf's face near the ceiling, and each jog would be a
    wall. An axis-aligned loop's shortest edge lies between two parallel edges: where
    both run the same way (a step) the shorter one moves onto the longer one's line;
    where they run back (a spike) the spike is cut back to its shorter side."""
    loop = [np.array(p, float) for p in loop]
    while len(loop) >= 4:
        n = len(loop)
        lengths = [float(np.abs(loop[(k + 1) % n] - loop[k]).sum()) for k in range(n)]
        k = int(np.argmin(lengths))
        if lengths[k] >= min_edge:
            break
        prev, a, b, nxt = loop[k - 1], loop[k], loop[(k + 1) % n], loop[(k + 2) % n]
        d_prev, d_next = a - prev, nxt - b
        axis = 0 if abs(d_prev[0]) > abs(d_prev[1]) else 1  # the axis the two neighbours run along
        across = 1 - axis
        if d_prev[axis] * d_next[axis] > 0:  # a step: one line for both neighbours
            if _length_on_line(loop, lengths, k, axis, a[across]) >= _length_on_line(loop, lengths, k, axis, b[across]):
                b[across] = nxt[across] = a[across]
            else:
                a[across] = prev[across] = b[across]
        else:  # a spike: cut back to where its shorter side ends
            depth = min(abs(d_prev[axis]), abs(d_next[axis]))
            back = np.sign(d_prev[axis])
            a[axis] -= back * depth
            b[axis] -= back * depth
        cleaned = _corners_only([tuple(p) for p in _distinct(loop)])
        if len(cleaned) == len(loop):  # nothing merged (should not happen): stop rather than loop forever
            break
        loop = [np.array(p, float) for p in cleaned]
    return [(float(p[0]), float(p[1])) for p in loop]


def _length_on_line(loop, lengths, k: int, axis: int, at: float, reach: int = 3) -> float:
    """How much of the boundary near edge k runs along `axis` on the line at `at`: a
    window's reveal is a notch, its two steps either side of a stretch of the outer
    line, and the wall's line is the one its stretches either side of the notch share,
    however long the notch is beside each of them alone."""
    n = len(loop)
    total = 0.0
    for e in {(k + d) % n for d in range(-reach, reach + 1)}:
        a, b = loop[e], loop[(e + 1) % n]
        if abs(a[1 - axis] - at) < 1e-9 and abs(b[1 - axis] - at) < 1e-9:
            total += lengths[e]
    return total


def _distinct(loop):
    """The loop without repeated consecutive points."""
    out = []
    for p in loop:
        if not out or np.abs(p - out[-1]).sum() > 1e-9:
            out.append(p)
    if len(out) > 1 and np.abs(out[0] - out[-1]).sum() <= 1e-9:
        out.pop()
    return out


def free_walls(grid: Grid, labels: np.ndarray) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Stretches of wall (runs of wall edges at least MIN_FREE_WALL long) that bound no
    room: what a partial scan — a walk past rooms it never closed — shows of its walls."""
    nx, ny = labels.shape
    segments = []

    def room_beside(cells) -> bool:
        return any(0 <= i < nx and 0 <= j < ny and labels[i, j] >= 0 for i, j in cells)

    for walls, lines, other, is_x in ((grid.wall_x, grid.xs, grid.ys, True), (grid.wall_y, grid.ys, grid.xs, False)):
        for k, c in enumerate(lines):
            free = np.array([walls[k, m] and not room_beside([(k - 1, m), (k, m)] if is_x else [(m, k - 1), (m, k)])
                             for m in range(walls.shape[1])], bool)
            edges = np.diff(np.r_[0, free.astype(int), 0])
            for m0, m1 in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
                if other[m1] - other[m0] >= MIN_FREE_WALL:
                    a, b = (c, other[m0]), (c, other[m1])
                    segments.append((a, b) if is_x else (a[::-1], b[::-1]))
    return [((float(a[0]), float(a[1])), (float(b[0]), float(b[1]))) for a, b in segments]


def walls_of_rooms(loops, levels: list[tuple[float, float]]) -> list[Wall]:
    """One wall per boundary side, room after room, written along the loop (interior on
    the left), from the room's floor to its ceiling (levels: (floor, ceiling) per room)."""
    walls: list[Wall] = []
    for loop, (floor, ceiling) in zip(loops, levels):
        for k in range(len(loop)):
            a, b = loop[k], loop[(k + 1) % len(loop)]
            walls.append(Wall(id=len(walls), a=(a[0], a[1], float(floor)), b=(b[0], b[1], float(floor)),
                              height=float(ceiling - floor)))
    return walls
