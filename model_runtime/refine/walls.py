"""Walls fitted to the scan: each predicted wall's line, then directions made consistent,
then corners where adjacent walls' lines cross, then base and top from floor and ceiling.

A wall the points do not support (too few of them near it) keeps the model's values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..language import Wall
from .fitting import (INLIER, MIN_SCALE, LineFit, candidate_offsets, clear_surfaces, fit_line, histogram_peaks, level_of,
                      line_crossing, propose_offset)
from .grid import PointGrid

PRE_SNAP = math.radians(6.0)  # a predicted direction this close to the main axes is searched along them
SNAP_ANGLE = math.radians(2.0)  # a fitted direction this close to the scene's main axes is taken as exactly on them
PARALLEL_ANGLE = math.radians(1.0)  # other walls this close in direction are made parallel
CORNER_REACH = 0.35  # m: wall ends this close (in the prediction) are one corner of the room
CHAIN_TIE = 0.001  # m: of ends this close to the nearest (the same point), one that chains on goes first
FACE_END = 0.05  # m: a wall whose points end this close to a partition's nearer face ends there
FREE_END_REACH = 0.5  # m: a free end moves to the last points at most this far
HEIGHT_REACH = 0.3  # m: floor/ceiling peaks this close to the predicted base/top are taken
BESIDE = 0.6  # m: floor and ceiling are read this far either side of a wall
PARTITION = (0.06, 0.32)  # m: two parallel faces this far apart can be the two sides of one partition
COLLAPSED = 0.03  # m: two walls fitted this close to each other were fitted to one face
COVERAGE_CELL = 0.2  # m: cells of a wall's surface counted as seen or not
WEAK_SUPPORT = 0.2  # a wall with fewer inliers per metre than this share of the scene's median is barely seen
MAX_FIT_POINTS = 1500
THIN = 0.01  # m: with prefer_thin, a surface's score is × exp(-½ (fit RMS / this)²)


@dataclass
class WallSupport:
    """What the scan says about one wall."""

    fit: LineFit | None  # None: too few points, the model's wall is kept
    xy: np.ndarray  # (k, 2) the inlier points in the floor plan
    z: np.ndarray  # (k,) their heights


NO_SUPPORT = WallSupport(None, np.zeros((0, 2)), np.zeros(0))


def _frame(wall: Wall):
    a, b = np.array(wall.a[:2], float), np.array(wall.b[:2], float)
    length = float(np.linalg.norm(b - a))
    u = (b - a) / length if length > 0 else np.array([1.0, 0.0])
    return a, b, length, u, np.array([-u[1], u[0]])


def dominant_axis(angles: np.ndarray, weights: np.ndarray) -> float:
    """The direction (mod 90°) that most weight follows: the peak of a histogram of the
    angles mod 90°, refined to the weighted mean of the angles near it. Not the mean of
    all: a plan with a slanted family of walls must not tilt the main axes towards it."""
    if len(angles) == 0:
        return 0.0
    folded = np.mod(angles, math.pi / 2)
    bins = np.floor(folded / math.radians(0.5)).astype(int) % 180
    peak = (int(np.argmax(np.bincount(bins, weights=weights, minlength=180))) + 0.5) * math.radians(0.5)
    offset = (folded - peak + math.pi / 4) % (math.pi / 2) - math.pi / 4  # each angle's offset from the peak
    near = np.abs(offset) < math.radians(1.0)
    return float(peak + np.average(offset[near], weights=weights[near]))


def main_axis(walls: list[Wall]) -> float:
    """The direction (mod 90°) most wall length follows."""
    frames = [_frame(w) for w in walls]
    angles = np.array([math.atan2(f[3][1], f[3][0]) for f in frames])
    return dominant_axis(angles, np.array([f[2] for f in frames], float))


def fit_wall(grid: PointGrid, wall: Wall, *, band: float, min_points: int, axis: float | None = None,
             interior: int = 0, use_open3d: bool = False, prefer_thin: bool = False) -> WallSupport:
    """The line of the surface nearest the predicted wall, fitted robustly: the predicted
    direction (on the scene's main axes if it is within PRE_SNAP of them), the clear
    surfaces across it (`candidate_offsets`), each fitted (`_fit_from`), and of those
    the one that covers the wall best, the nearer preferred. With `prefer_thin` (a wall
    measured from the points, so every candidate lies within the narrow band of its
    measured face) the tighter fit is preferred too: a wall face is thin, while a cabinet against
    it spreads points from its front back to the wall (its sides, its top), and the
    densest stretch of that spread can outnumber a face seen only beside the cabinet.
    A predicted wall's band is wide, and there the nearest surface is the surer sign."""
    a, b, length, u, n = _frame(wall)
    if length <= 0:
        return NO_SUPPORT
    if axis is not None:
        angle = math.atan2(u[1], u[0])
        snapped = axis + round((angle - axis) / (math.pi / 2)) * math.pi / 2
        if abs(angle - snapped) < PRE_SNAP:
            u = np.array([math.cos(snapped), math.sin(snapped)])
            n = np.array([-u[1], u[0]])
            a = (a + b) / 2 - u * length / 2
    xyz = grid.points_near(a, a + u * length, band + 0.05)
    rel = xyz[:, :2] - a
    s, d, z = rel @ u, rel @ n, xyz[:, 2]
    base = min(wall.a[2], wall.b[2])
    along = (s > -0.2) & (s < length + 0.2) & (z > base + 0.15) & (z < base + wall.height - 0.15)
    in_band = along & (np.abs(d) < band)
    if np.count_nonzero(in_band) < min_points:
        return NO_SUPPORT
    # The surface is looked for in the wall's upper part where it has enough points
    # there: furniture stands in front of the lower part, and is a surface too.
    upper = in_band & (z > base + 0.75 * wall.height)
    pick = upper if np.count_nonzero(upper) >= min_points // 2 else in_band
    offsets = candidate_offsets(d[pick], band, min_points // 2)
    proposal = propose_offset(xyz[in_band], a, n) if use_open3d else None
    if proposal is not None and offsets:  # open3d's plane, where the histogram shows that surface too
        nearest = min(offsets, key=lambda o: abs(o - proposal))
        if abs(nearest - proposal) < INLIER:
            offsets = [nearest, *(o for o in offsets if o != nearest)]
    local = along & (np.abs(d) < band + 0.1)  # the fits below never reach farther out
    xyz, along = xyz[local], along[local]
    best, best_score = NO_SUPPORT, -1.0
    for offset in offsets:  # each candidate surface fitted; the one covering the wall best, nearer preferred
        support = _fit_from(xyz, along, a + offset * n, u, min_points)
        if support.fit is None:
            continue
        score = surface_coverage(support, support.fit.point, length, base, wall.height) * (1 - 0.5 * abs(offset) / band)
        if prefer_thin:
            score *= math.exp(-0.5 * (support.fit.rms / THIN) ** 2)
        if interior:  # of a partition's two faces, the one on the room's side is the room's wall
            if any(PARTITION[0] < interior * (offset - o) < PARTITION[1] for o in offsets):
                score *= 1.5
            elif any(PARTITION[0] < interior * (o - offset) < PARTITION[1] for o in offsets):
                score *= 0.5
        if score > best_score:
            best, best_score = support, score
    return best


def _fit_from(xyz: np.ndarray, along: np.ndarray, point: np.ndarray, direction: np.ndarray, min_points: int) -> WallSupport:
    """Two rounds of robust line fitting, each on the points close to the line before
    (at most MAX_FIT_POINTS of them, evenly spread: a line needs no more, and a dense
    scan's long wall has tens of thousands)."""
    fit = None
    for _ in range(2):
        normal = np.array([-direction[1], direction[0]])
        near = np.flatnonzero(along & (np.abs((xyz[:, :2] - point) @ normal) < INLIER))
        if len(near) < min_points:
            return NO_SUPPORT
        stride = -(-len(near) // MAX_FIT_POINTS)  # ceiling division
        fit = fit_line(xyz[near[::stride], :2], point, direction)
        if fit is None:
            return NO_SUPPORT
        point, direction = fit.point, fit.direction
    residual = np.abs(fit.offset(xyz[near, :2]))
    keep = near[residual < max(3.0 * fit.rms, 2.0 * MIN_SCALE)]  # the inliers among all the near points
    if len(keep) < min_points:
        return NO_SUPPORT
    return WallSupport(fit, xyz[keep, :2], xyz[keep, 2])


def surface_coverage(support: WallSupport, origin: np.ndarray, length: float, base: float, height: float,
                     holes=(), cell: float = COVERAGE_CELL) -> float:
    """Share of the wall's surface (from `origin` along the fitted line, `length` long, from
    `base` up `height`) that has points on it; `holes` ((s, z, width, height) rectangles:
    its openings) are left out of the count."""
    if support.fit is None or length <= 0 or height <= 0:
        return 0.0
    nu, nz = max(1, int(length / cell)), max(1, int(height / cell))
    s = (support.xy - origin) @ support.fit.direction
    inside = (s >= 0) & (s < length) & (support.z >= base) & (support.z < base + height)
    seen = np.zeros((nu, nz), bool)
    seen[(s[inside] / length * nu).astype(int), ((support.z[inside] - base) / height * nz).astype(int)] = True
    free = np.ones((nu, nz), bool)
    cu, cz = (np.arange(nu) + 0.5) / nu * length, base + (np.arange(nz) + 0.5) / nz * height
    for hs, hz, hw, hh in holes:
        free &= ~((np.abs(cu - hs) < hw / 2)[:, None] & (np.abs(cz - hz) < hh / 2)[None, :])
    return float(seen[free].mean()) if free.any() else 0.0


def separate_partition_faces(grid: PointGrid, walls: list[Wall], supports: list[WallSupport], *,
                             min_points: int) -> None:
    """A partition has two faces, one per room, 10–25 cm apart, and the prediction has a
    wall on each. Where both walls were fitted to the same face, the one predicted on
    the other side moves to the face found there — a clear surface (`clear_surfaces`),
    not the few points of the walls running across the line — of the two ways to split
    them, the one nearer the prediction."""
    frames = [_frame(w) for w in walls]
    for i, j in _parallel_neighbours(frames):
        fi, fj = supports[i].fit, supports[j].fit
        if fi is None or fj is None or abs(fi.offset(fj.point)) > COLLAPSED:
            continue
        a, _, length, u, n = frames[i]
        predicted = float((frames[j][0] - a) @ n)  # where j was predicted, across i's predicted line
        face = float((fi.point - a) @ n)
        side = 1.0 if predicted > 0 else -1.0
        rel = grid.points_near(a, a + u * length, PARTITION[1] + 0.1)[:, :2] - a
        s, d = rel @ u, rel @ n
        overlap = (s > 0) & (s < length)
        peaks = clear_surfaces(d[overlap], face - PARTITION[1], face + PARTITION[1], min_points)
        options = []  # (cost, which wall moves, to which offset)
        for p in peaks:
            gap = (p - face) * side
            if PARTITION[0] < gap < PARTITION[1]:  # a face beyond: j belongs there
                options.append((abs(predicted - p), j, p))
            elif PARTITION[0] < -gap < PARTITION[1]:  # a face before: i belongs there
                options.append((abs(0.0 - p) + abs(predicted - face), i, p))
        if not options:
            continue
        _, mover, offset = min(options)
        # Fit again from the face found, with a band that keeps to it.
        start = _on_offset(walls[mover], frames[i], offset)
        supports[mover] = fit_wall(grid, start, band=PARTITION[0] / 2, min_points=min_points)


def _on_offset(wall: Wall, frame, offset: float) -> Wall:
    """`wall` moved across onto the line at `offset` from frame's line (same direction as the frame)."""
    a, _, _, u, n = frame
    wa, wb = np.array(wall.a[:2]), np.array(wall.b[:2])
    pa = a + ((wa - a) @ u) * u + offset * n
    pb = a + ((wb - a) @ u) * u + offset * n
    return replace(wall, a=(float(pa[0]), float(pa[1]), wall.a[2]), b=(float(pb[0]), float(pb[1]), wall.b[2]))


def _parallel_neighbours(frames) -> list[tuple[int, int]]:
    """Pairs of predicted walls that could be the two faces of one partition: parallel,
    overlapping along their length, at most PARTITION[1] + a margin apart."""
    pairs = []
    for i, (a, _, length, u, n) in enumerate(frames):
        for j in range(i + 1, len(frames)):
            c, d_, lj, v, _ = frames[j]
            if abs(u @ v) < math.cos(math.radians(5.0)):
                continue
            across = abs((c - a) @ n)
            s0, s1 = sorted(((c - a) @ u, (d_ - a) @ u))
            if across < PARTITION[1] + 0.12 and min(s1, length) - max(s0, 0.0) > 0.3:
                pairs.append((i, j))
    return pairs


def consistent_directions(supports: list[WallSupport], axis: float) -> None:
    """Snap fitted directions near the scene's two main (perpendicular) axes onto them, and
    make the remaining near-parallel ones parallel; offsets are refitted with the direction held.
    The main axes come from the fitted walls, or from `axis` (the prediction's) when
    fewer than three walls were fitted (refining a selection)."""
    fitted = [i for i, s in enumerate(supports) if s.fit is not None]
    if not fitted:
        return
    weights = np.array([len(supports[i].xy) for i in fitted], float)
    angles = np.array([supports[i].fit.angle for i in fitted])
    main = dominant_axis(angles, weights) if len(fitted) >= 3 else axis
    wrap = lambda x: (x + math.pi / 2) % math.pi - math.pi / 2  # noqa: E731 (difference of undirected angles)
    targets: dict[int, float] = {}
    rest = []
    for i, angle, w in zip(fitted, angles, weights):
        axis = main + round((angle - main) / (math.pi / 2)) * math.pi / 2
        if abs(angle - axis) < SNAP_ANGLE:
            targets[i] = axis
        else:
            rest.append((i, angle, w))
    while rest:  # greedy groups of near-parallel walls, the best supported first
        rest.sort(key=lambda r: -r[2])
        angle0 = rest[0][1]
        group = [r for r in rest if abs(wrap(r[1] - angle0)) < PARALLEL_ANGLE]
        w = np.array([r[2] for r in group])
        mean = angle0 + float((w * np.array([wrap(r[1] - angle0) for r in group])).sum() / w.sum())
        targets.update({r[0]: mean for r in group})
        rest = [r for r in rest if r not in group]
    for i, angle in targets.items():
        support = supports[i]
        direction = np.array([math.cos(angle), math.sin(angle)])
        if direction @ support.fit.direction < 0:
            direction = -direction
        refit = fit_line(support.xy, support.fit.point, direction, fixed_direction=True)
        if refit is not None:
            support.fit = replace(refit, inliers=np.arange(len(support.xy)))


def refine_walls(grid: PointGrid, walls: list[Wall], supports: list[WallSupport], held: set[int] = frozenset(),
                 keep_levels: bool = False, weak_ends: bool = False) -> list[Wall]:
    """New corners: where a wall's fitted line crosses the fitted line of the wall it met
    in the prediction, or at its last points for a free end; base and top from the floor
    and ceiling near it (or, with `keep_levels`, as they are). Walls in `held` (indices:
    not being refined) are returned as they are, except for an end they share with a
    fitted wall, which follows it.

    Where two walls' ends are near this one's, the nearest's is the corner (of ends at the
    very same point, the one that chains on: `_nearest_first`), unless the wall's points
    stop at the other's line: the two faces of a partition (`_nearer_face`).

    With `weak_ends` (a predicted layout), a wall the points barely show (`_barely_seen`)
    fixes no corner: its line is the network's, often centimetres off, and would end its
    well-seen neighbours there. They end at their own last points instead, and the weak
    wall's ends move onto theirs (measured: network walls' F1@5cm +0.02 on the dev scans)."""
    ends = np.array([[w.a[:2], w.b[:2]] for w in walls], float).reshape(-1, 2)  # end 2i = a, 2i + 1 = b
    lines = []
    for w, sup in zip(walls, supports):
        if sup.fit is not None:
            lines.append((sup.fit.point, sup.fit.direction))
        else:
            a, _, _, u, _ = _frame(w)
            lines.append((a, u))
    weak = _barely_seen(supports, ends) if weak_ends else np.zeros(len(walls), bool)
    weak[sorted(held)] = False  # a held wall's line stands: it is not being refined (Refine selected's neighbours)
    new_ends = ends.copy()
    for e in range(len(ends)):
        i = e // 2
        if i in held and not _meets_fitted(e, ends, supports, held):
            continue
        p, u = lines[i]
        foot = p + ((ends[e] - p) @ u) * u  # the predicted end, on the fitted line
        distance = np.linalg.norm(ends - ends[e], axis=1)
        distance[[2 * i, 2 * i + 1]] = np.inf
        corners = []
        for other in _nearest_first(distance, e):  # the ends of other, non-parallel walls near this one
            if weak[other // 2] and not weak[i]:
                continue
            q, v = lines[other // 2]
            crossing = line_crossing(p, u, q, v)
            if crossing is not None and np.linalg.norm(crossing - foot) < 2 * CORNER_REACH:
                corners.append((crossing, v))
        corner = corners[0][0] if corners else None
        if len(corners) > 1:
            corner = _nearer_face(corner, corners, _last_points(supports[i], p, u, foot, ends[e ^ 1]), u,
                                  towards_body=(ends[e ^ 1] - ends[e]) @ u > 0)
        if corner is None:
            corner = _free_end(foot, supports[i], p, u, other_end=ends[e ^ 1])
        new_ends[e] = corner
    for e in np.flatnonzero(np.repeat(weak, 2)):  # a weak wall's ends onto its well-seen neighbours' new ends
        distance = np.linalg.norm(ends - ends[e], axis=1)
        distance[[e - e % 2, e - e % 2 + 1]] = np.inf
        other = int(np.argmin(distance))
        if distance[other] <= CORNER_REACH and not weak[other // 2]:
            new_ends[e] = new_ends[other]
    out = []
    for i, (w, sup) in enumerate(zip(walls, supports)):
        a, b = new_ends[2 * i], new_ends[2 * i + 1]
        if i in held:
            out.append(w if (a == ends[2 * i]).all() and (b == ends[2 * i + 1]).all() else
                       replace(w, a=(float(a[0]), float(a[1]), w.a[2]), b=(float(b[0]), float(b[1]), w.b[2])))
            continue
        base, height = (min(w.a[2], w.b[2]), w.height) if keep_levels else _base_and_height(grid, w, a, b, sup)
        out.append(replace(w, a=(float(a[0]), float(a[1]), base), b=(float(b[0]), float(b[1]), base), height=height))
    return out


def _nearest_first(distance: np.ndarray, e: int) -> np.ndarray:
    """The ends within CORNER_REACH of end `e`, nearest first, where a near tie goes to the end
    that chains on from it: a room's walls run round it end to start, so its wall ending
    here meets the next one's start. Two rooms on one line (a partition seen from one
    side) have their corners at the very same points; by distance alone each wall's end
    would pair with the other room's wall as often as with its own room's."""
    near = np.flatnonzero(distance <= CORNER_REACH)
    tie = np.where(near % 2 == e % 2, CHAIN_TIE, 0.0)  # an end of the same kind (b at b) does not chain on
    return near[np.argsort(distance[near] + tie, kind="stable")]


def _barely_seen(supports: list[WallSupport], ends: np.ndarray) -> np.ndarray:
    """Per wall: whether the points barely show it — unfitted, or with fewer inliers per
    metre than WEAK_SUPPORT of the scene's median wall."""
    lengths = np.maximum(np.linalg.norm(ends[1::2] - ends[0::2], axis=1), 0.1)
    per_metre = np.array([len(s.xy) if s.fit is not None else 0.0 for s in supports]) / lengths
    seen = per_metre[per_metre > 0]
    return per_metre < WEAK_SUPPORT * float(np.median(seen)) if len(seen) else np.zeros(len(supports), bool)


def _meets_fitted(e: int, ends: np.ndarray, supports: list[WallSupport], held) -> bool:
    """Whether wall end `e` is a corner shared with a wall that is being fitted."""
    distance = np.linalg.norm(ends - ends[e], axis=1)
    return any(distance[o] <= CORNER_REACH and o // 2 != e // 2 and o // 2 not in held
               and supports[o // 2].fit is not None for o in range(len(ends)))


def _nearer_face(corner: np.ndarray, corners: list, last: np.ndarray | None, u: np.ndarray, towards_body: bool) -> np.ndarray:
    """The corner where a wall meets a partition: the prediction pairs each end with the
    nearest end of another wall, and at a partition the two faces' walls end within a
    thickness of each other — the nearest may be the face of the room beyond. Where the
    wall's points stop short of that corner, at the crossing with a wall parallel to that
    one and PARTITION away on the wall's own side (within FACE_END), that is its room's
    face of the partition and the wall ends there. `corners`: (crossing, the other
    wall's direction), nearest end first; `last`: where the wall's points end (None: too
    few to tell)."""
    if last is None or np.linalg.norm(last - corner) <= PARTITION[0]:
        return corner
    for crossing, v in corners[1:]:
        step = float((crossing - corner) @ u) * (1.0 if towards_body else -1.0)
        if abs(float(v @ corners[0][1])) > math.cos(math.radians(5.0)) and PARTITION[0] < step < PARTITION[1] \
                and np.linalg.norm(last - crossing) < FACE_END:
            return crossing
    return corner


def _last_points(support: WallSupport, p: np.ndarray, u: np.ndarray, foot: np.ndarray, other_end: np.ndarray) -> np.ndarray | None:
    """Where the wall's points end towards `foot` (on its fitted line p + s·u), or None if too few."""
    if support.fit is None or len(support.xy) < 10:
        return None
    s = (support.xy - p) @ u
    last = np.quantile(s, 0.002) if (foot - p) @ u < (other_end - p) @ u else np.quantile(s, 0.998)
    return p + last * u


def _free_end(foot: np.ndarray, support: WallSupport, p: np.ndarray, u: np.ndarray, *, other_end: np.ndarray) -> np.ndarray:
    """A wall end no other wall meets: at the last of its points, if they end near the prediction."""
    last = _last_points(support, p, u, foot, other_end)
    return last if last is not None and np.linalg.norm(last - foot) < FREE_END_REACH else foot


def _base_and_height(grid: PointGrid, wall: Wall, a: np.ndarray, b: np.ndarray, support: WallSupport) -> tuple[float, float]:
    """Base from the floor beside the wall; top where the wall's own surface ends, taken
    at the ceiling beside it when there is one within a few centimetres. The
    prediction where the scan shows neither."""
    base, height = float(min(wall.a[2], wall.b[2])), float(wall.height)
    length = float(np.linalg.norm(b - a))
    if support.fit is None or length <= 0:
        return base, height
    u = (b - a) / length
    xyz = grid.points_near(a, b, BESIDE)
    rel = xyz[:, :2] - a
    s, d, z = rel @ u, rel @ np.array([-u[1], u[0]]), xyz[:, 2]
    beside = (np.abs(d) < BESIDE) & (s > 0) & (s < length)
    floor, ceiling = floor_and_ceiling_peaks(z[beside], base, base + height)
    if floor is not None:
        base = floor
    own = (np.abs(d) < INLIER) & (s > 0) & (s < length) & (np.abs(z - (base + height)) < HEIGHT_REACH)
    if np.count_nonzero(own) >= 10:
        top = float(np.quantile(z[own], 0.99))
        near_top = [c for c in floor_and_ceiling_peaks(z[beside], top, top, reach=0.05)[1:] if c is not None]
        height = (near_top[0] if near_top else top) - base
    elif ceiling is not None:
        height = ceiling - base
    return float(base), float(height)


def floor_and_ceiling_peaks(z: np.ndarray, near_floor: float, near_ceiling: float,
                            reach: float = HEIGHT_REACH) -> tuple[float | None, float | None]:
    """The strongest horizontal surfaces within `reach` of the expected floor and ceiling heights."""
    def peak(near: float) -> float | None:
        values = z[np.abs(z - near) < reach]
        found = histogram_peaks(values, near - reach, near + reach, 0.01, min_count=5)
        if not found:
            return None
        centre = found[0][0]  # sub-bin: the mean of the points in the peak's own centimetres
        return level_of(values, centre)

    return peak(near_floor), peak(near_ceiling)
