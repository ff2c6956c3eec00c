"""Corners cut diagonally: the walls of a third direction.

The rooms are found in two wall directions, so a corner cut by a short diagonal wall
(a bay, a chamfered outside corner) comes out square — or, where the grid's cells
cannot follow the diagonal, as a staircase of two walls without points. Both are
recognised from the points in the upper part of the room, where walls reach and most
furniture does not:

    a square corner whose two walls have no points for the last stretch before it, or
    a staircase (convex, concave, convex) whose two middle walls have none, taken as
    the square corner its outer walls would meet in,
    ──▶ the strongest few lines through the points inside that corner, away from both
        walls, nearest the corner first (furniture stands inside the cut, not beyond it)
    ──▶ the first whose points lie on it from wall to wall cuts the corner — or, where
        another does up to REVEAL_BEHIND farther from the corner, that one: the first
        was a window's reveal behind the cut's face.

Works on the room loops in the frame where both wall families are axis-aligned
(`directions.to_oblique`), before walls are made of them; the refinement then fits the
diagonal like any other wall. numpy only.
"""

from __future__ import annotations

import numpy as np

from ..refine.fitting import line_crossing

REACH = 1.8  # m: how far back from the corner a cut may start (the generator's cuts: up to 1.6 m)
MIN_CUT = 0.3  # m
KEEP = 0.3  # m: a cut leaves at least this much of each wall
CLEAR = 0.06  # m: points this close to either wall are that wall's
BAND = 0.03  # m: a diagonal's points lie this close to its line
BIN = 0.05  # m: resolution of a wall's coverage
EMPTY = 0.3  # a stretch of wall is without points if fewer of its bins than this have points
MIN_POINTS = 12
SPAN = 0.5  # share of the cut's length (in SPAN_BIN bins) that its points must cover (a window in the cut leaves
# its face bare over half of it; measured against 0.6 on the development scenes: walls +0.005 and +0.002 on two
# sets, +0.011 on a hard set with 70 % of the points, nothing lower)
SPAN_BIN = 0.1  # m
DIAGONAL_ANGLES = (16.0, 74.0)  # degrees from a wall's normal: the directions a cut may take
DIAGONAL_STEP = 2.0  # degrees
REVEAL_BEHIND = 0.3  # m: a cut's line this much nearer the corner than another is a window's reveal behind its face
# (measured on the development scenes: walls +0.013 on a hard set, +0.012 with 1 cm more noise or 70 % of the points)
TOP_LINES = 4  # the strongest diagonal lines tried, nearest the corner first


def _coverage(top: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
    """Share of the BIN bins along segment p→q with points within BAND of it."""
    length = float(np.linalg.norm(q - p))
    if length < BIN:
        return 1.0
    u = (q - p) / length
    rel = top - p
    s, d = rel @ u, rel @ np.array([-u[1], u[0]])
    on = (np.abs(d) < BAND) & (s >= 0) & (s < length)
    n = max(1, int(length / BIN))
    hit = np.zeros(n, bool)
    hit[np.minimum((s[on] / BIN).astype(np.int64), n - 1)] = True
    return float(hit.mean())


def _turn(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """> 0 where the loop turns left (a convex corner of a counter-clockwise loop) at b."""
    return float((b - a)[0] * (c - b)[1] - (b - a)[1] * (c - b)[0])


def _cut(top: np.ndarray, before: np.ndarray, corner: np.ndarray, after: np.ndarray):
    """Where a diagonal crosses the corner's two walls, (on the wall into the corner, on
    the wall out of it), or None if the points show no diagonal there."""
    len_a, len_b = float(np.linalg.norm(corner - before)), float(np.linalg.norm(after - corner))
    if len_a < MIN_CUT + KEEP or len_b < MIN_CUT + KEEP:
        return None
    ua, ub = (corner - before) / len_a, (after - corner) / len_b
    if abs(float(ua @ ub)) > 0.1:  # only a right angle is cut (the cut's own corners are not)
        return None
    max_a, max_b = min(REACH, len_a - KEEP), min(REACH, len_b - KEEP)
    rel = top - corner
    back, into = -(rel @ ua), rel @ ub  # distance from the outgoing wall's line, from the incoming one's
    inside = (back > CLEAR) & (back < max_a) & (into > CLEAR) & (into < max_b)
    pts = np.c_[back[inside], into[inside]]
    if len(pts) < MIN_POINTS:
        return None
    # The strongest lines, nearest the corner first: the wall bounds the room, and a cabinet set
    # square to the cut stands inside it, its top's edges often holding more points than the wall.
    # But a window in the cut has its reveal behind the face, nearer the corner: of the lines that
    # cut it within REVEAL_BEHIND of the first, the farthest from the corner is the face.
    # Each is checked against the walls' points near the corner only (a scan's whole top is large).
    near = top[(back > -BAND) & (back < max_a + BAND) & (into > -BAND) & (into < max_b + BAND)]
    if _coverage(near, corner - ua * MIN_CUT, corner) >= EMPTY or _coverage(near, corner, corner + ub * MIN_CUT) >= EMPTY:
        return None  # the walls run into the corner: no cut, whatever stands inside it
    first, cut = None, None
    for offset, inliers in _diagonal_lines(pts):
        if first is not None and offset > first + REVEAL_BEHIND:
            break
        fitted = _fitted_cut(near, pts, inliers, corner, ua, ub, max_a, max_b)
        if fitted is not None:
            if first is None:
                first = offset
            cut = fitted
    return cut


def _fitted_cut(top, pts, inliers, corner, ua, ub, max_a: float, max_b: float):
    """The cut along the line through `inliers` (total least squares, refitted on the points
    near it) where it runs from wall to wall with points along it, the walls empty beyond."""
    for _ in range(4):  # total least squares on the points near the line, and again
        if np.count_nonzero(inliers) < MIN_POINTS:
            return None
        centre = pts[inliers].mean(0)
        _, _, vt = np.linalg.svd(pts[inliers] - centre, full_matrices=False)
        normal = vt[1]
        inliers = np.abs((pts - centre) @ normal) < BAND
    if np.count_nonzero(inliers) < MIN_POINTS or abs(normal[0]) < 1e-6 or abs(normal[1]) < 1e-6:
        return None
    # The line n·(x − centre) = 0 meets back = 0 (the outgoing wall) and into = 0 (the incoming one).
    cut_b = float(centre[1] + normal[0] * centre[0] / normal[1])  # along the outgoing wall
    cut_a = float(centre[0] + normal[1] * centre[1] / normal[0])  # back along the incoming wall
    if not (MIN_CUT <= cut_a <= max_a and MIN_CUT <= cut_b <= max_b):
        return None
    start, end = corner - ua * cut_a, corner + ub * cut_b
    direction = (end - start) / np.linalg.norm(end - start)
    on_line = corner - np.outer(pts[inliers, 0], ua) + np.outer(pts[inliers, 1], ub)
    along = (on_line - start) @ direction
    length = float(np.linalg.norm(end - start))
    bins = np.zeros(max(1, int(length / SPAN_BIN)), bool)
    bins[np.clip((along / SPAN_BIN).astype(np.int64), 0, len(bins) - 1)] = True
    if bins.mean() < SPAN:
        return None
    if _coverage(top, start, corner) >= EMPTY or _coverage(top, corner, end) >= EMPTY:
        return None  # the walls go on into the corner: the points inside it are something else
    return start, end


def _diagonal_lines(pts: np.ndarray) -> list[tuple[float, np.ndarray]]:
    """(distance from the corner, the points on it) of each of the TOP_LINES diagonal lines
    that hold the most points (a Hough vote over the diagonal directions, within BAND of
    each line), nearest the corner first. Each line is voted for by the points no
    stronger line has taken, so a line turned a little is not found twice. The corner's box can hold more than the diagonal
    (heavy-tailed noise off both walls, a shelf's or cabinet's top), and a fit to all of
    them leans toward the rest."""
    angles = np.radians(np.arange(DIAGONAL_ANGLES[0], DIAGONAL_ANGLES[1] + 1e-9, DIAGONAL_STEP))
    offset = pts @ np.c_[np.cos(angles), np.sin(angles)].T  # (points, directions): distance from the corner
    phases = []
    for shift in (0.0, BAND):  # bins of both phases, so a line on a bin's edge is not split
        bins = np.floor((offset + shift) / (2 * BAND)).astype(np.int64)
        bins -= bins.min(0)
        n = int(bins.max()) + 1
        phases.append((bins, n, (bins + np.arange(len(angles)) * n).ravel()))
    free = np.ones(len(pts), bool)
    lines = []  # (distance from the corner, the line's points)
    for _ in range(TOP_LINES):
        best = None
        weights = np.repeat(free.astype(np.float64), len(angles))  # the cells are point-major
        for bins, n, cells in phases:
            counts = np.bincount(cells, weights=weights, minlength=len(angles) * n)
            k = int(np.argmax(counts))
            if counts[k] >= MIN_POINTS and (best is None or counts[k] > best[0]):
                best = (counts[k], bins[:, k // n] == k % n, k // n)
        if best is None:
            break
        _, on, direction = best
        lines.append((float(np.median(offset[on, direction])), on))
        free &= ~on
    return sorted(lines, key=lambda v: v[0])


def cut_corners(loops, top: np.ndarray):
    """The loops with their diagonally cut corners. top: (n, 2) oblique coordinates of the
    points in the upper part of the room."""
    out = []
    for loop in loops:
        loop = [np.array(p, float) for p in loop]
        k = 0
        while k < len(loop) and len(loop) >= 4:
            r = loop[k:] + loop[:k]  # the corner looked at first
            a, b, c = r[-1], r[0], r[1]
            cut, rest = None, r[1:]
            if _turn(a, b, c) > 0:
                cut = _cut(top, a, b, c)
            if cut is None and len(r) >= 6:  # a staircase b (convex) → c (concave) → d (convex)
                d, e = r[2], r[3]
                if _turn(a, b, c) > 0 and _turn(b, c, d) < 0 and _turn(c, d, e) > 0 \
                        and _coverage(top, b, c) < EMPTY and _coverage(top, c, d) < EMPTY:
                    square = line_crossing(a, (b - a) / np.linalg.norm(b - a), d, (e - d) / np.linalg.norm(e - d))
                    if square is not None:
                        cut, rest = _cut(top, a, square, e), r[3:]
            if cut is None:
                k += 1
                continue
            loop, k = list(cut) + rest, 2
        out.append([(float(p[0]), float(p[1])) for p in loop])
    return out

