"""A partition seen from one side only.

A wall between two rooms has two faces, one per room, a wall's thickness apart. When
the scan shows only one of them (a face far from the walk, or hidden behind furniture)
the two rooms' loops share one line, and one room's wall stands on the other room's
face. Which one it is, and where its own face lies, the floor and the ceiling show:
they run up to each room's own face, so the room whose wall is misplaced has a strip
without floor or ceiling points along it, as wide as the partition is thick. That
room's boundary moves across the strip. Where the floor is too sparse to show where it
begins (a semi-dense scan), the far face's own foot and top — the floor's and the
ceiling's points on it — are a row of points beyond an empty strip, and mark it as
well. numpy only.

Works on the room loops in the frame where both wall families are axis-aligned
(`directions.to_oblique`), before walls are made of them.
"""

from __future__ import annotations

import numpy as np

SAME_LINE = 0.02  # m: two rooms' edges this close share a line
MIN_OVERLAP = 0.5  # m
END_MARGIN = 0.2  # m: points this near an edge's ends are left out (corners, door reveals)
DEPTH = 0.6  # m: how far into the room the floor and ceiling are looked at
BIN = 0.02  # m
REFERENCE = 0.35  # m: beyond this the floor is the room's own (no partition is this thick)
STRIP = (0.06, 0.35)  # m: an empty strip this wide is a partition's body (the generator's and real walls: 10–25 cm)
OWN_FACE = BIN  # m: the room owning the face has floor points this close to it
FAR_FACE = 0.5  # a partition's other face has at least this share of the points on this line's foot and top …
FAR_FACE_MIN = 20  # … and at least this many …
EMPTY_STRIP = 0.2  # … beyond a strip with at most this share of its own per bin


def _edges(loops):
    """(room, k, axis, c, lo, hi, inward): edge k of loop `room` lies on the line
    coordinate[axis] = c between lo and hi along the other axis; inward (±1) is where the
    room is across it."""
    out = []
    for r, loop in enumerate(loops):
        n = len(loop)
        for k in range(n):
            (x0, y0), (x1, y1) = loop[k], loop[(k + 1) % n]
            if abs(x1 - x0) < 1e-9:  # on x = c, walking ±y; counter-clockwise: the room is on the left
                out.append((r, k, 0, x0, min(y0, y1), max(y0, y1), -1.0 if y1 > y0 else 1.0))
            elif abs(y1 - y0) < 1e-9:
                out.append((r, k, 1, y0, min(x0, x1), max(x0, x1), 1.0 if x1 > x0 else -1.0))
    return out


def _depth_counts(pq: np.ndarray, axis: int, c: float, lo: float, hi: float, inward: float) -> np.ndarray:
    """The floor and ceiling points along this edge (away from its ends), counted in BIN
    bins by how far into the room they lie, up to DEPTH."""
    along = pq[:, 1 - axis]
    d = (pq[:, axis] - c) * inward
    near = (along > lo + END_MARGIN) & (along < hi - END_MARGIN) & (d >= 0) & (d < DEPTH)
    return np.bincount((d[near] / BIN).astype(np.int64), minlength=int(round(DEPTH / BIN)))


def _empty_depth(counts: np.ndarray) -> float | None:
    """How far into the room the floor and ceiling points along an edge (`_depth_counts`)
    begin: the first two bins (from BIN on: the wall's own bottom and top lie on the line)
    that are each at least half as full as the room is further in."""
    reference = float(np.median(counts[int(round(REFERENCE / BIN)):]))
    if reference < 2:
        return None
    full = counts >= 0.5 * reference
    for k in range(1, len(counts) - 1):
        if full[k] and full[k + 1]:
            return k * BIN
    return None


def _far_face(counts: np.ndarray) -> float | None:
    """How far into the room a partition's other face stands, where the floor and ceiling
    are too sparse to show where they begin: in the edge's `_depth_counts`, the face's own
    foot and top (the floor's and ceiling's points on it) are a row of points as strong
    as this line's, beyond a strip nearly empty beside that row. This line's own row may
    be weak on this side: the face on it is the other room's, and its points lie on the
    far side of the line as often as not. None if there is none within STRIP."""
    own = max(counts[0], counts[1])
    first, last = int(round(STRIP[0] / BIN)), int(round(STRIP[1] / BIN))
    for k in range(first, last):
        if counts[k] >= max(FAR_FACE * own, FAR_FACE_MIN) and counts[2:k].mean() < EMPTY_STRIP * counts[k]:
            return (k + 0.5) * BIN
    return None


def separate_shared_lines(loops, floor_and_ceiling: np.ndarray):
    """The loops, with each room whose boundary stands on its neighbour's face of a
    partition moved onto its own face. floor_and_ceiling: (n, 2) oblique coordinates of
    the points on the floor and on the ceiling."""
    loops = [[list(p) for p in loop] for loop in loops]
    edges = _edges(loops)
    moves = {}  # (room, k) → how far inwards
    for i, (r1, k1, ax1, c1, lo1, hi1, in1) in enumerate(edges):
        for r2, k2, ax2, c2, lo2, hi2, in2 in edges[i + 1:]:
            if r1 == r2 or ax1 != ax2 or abs(c1 - c2) > SAME_LINE or in1 == in2:
                continue
            lo, hi = max(lo1, lo2), min(hi1, hi2)
            if hi - lo < MIN_OVERLAP:
                continue
            counts1 = _depth_counts(floor_and_ceiling, ax1, c1, lo, hi, in1)
            counts2 = _depth_counts(floor_and_ceiling, ax2, c2, lo, hi, in2)
            d1, d2 = _empty_depth(counts1), _empty_depth(counts2)
            seen = d1 is not None and d2 is not None  # both floors show where they begin
            if seen and STRIP[0] <= d1 <= STRIP[1] and d2 <= OWN_FACE:
                moves[(r1, k1)] = (d1, ax1, in1)
            elif seen and STRIP[0] <= d2 <= STRIP[1] and d1 <= OWN_FACE:
                moves[(r2, k2)] = (d2, ax2, in2)
            else:  # a sparse floor: the other face's own foot and top show it
                f1, f2 = _far_face(counts1), _far_face(counts2)
                if f1 is not None and f2 is None:
                    moves[(r1, k1)] = (f1, ax1, in1)
                elif f2 is not None and f1 is None:
                    moves[(r2, k2)] = (f2, ax2, in2)
    for (r, k), (depth, axis, inward) in moves.items():
        loop = loops[r]
        for p in (loop[k], loop[(k + 1) % len(loop)]):  # the neighbouring edges lengthen or shorten with it
            p[axis] += depth * inward
    return [[(float(p[0]), float(p[1])) for p in loop] for loop in loops]
