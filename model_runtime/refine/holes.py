"""The holes in a wall's face: where the scan shows the wall open, and whether the hole
goes through it.

Each wall's face points (within FACE_BAND of its line) are binned into an image along
the wall × up. A door's hole is a run of columns empty from the floor to at least
DOOR_MIN_TOP; a window's a run of columns empty over a stretch with wall below and above
it (grown sideways over columns whose wall below the sill is hidden). No hole counts
unless it goes through the wall: its reveal shows behind the face (jambs, head, sill),
or, where the reveal was not seen, the face's points edge it square on all four sides —
a stretch of wall the scan missed is round-edged or ragged, and one furniture hid has
the furniture in front. On a sparsely seen face the reveals alone outline the windows.

Both users read the same holes: the geometric method takes every hole as an opening,
the refinement looks for the hole nearest an opening the network placed roughly.
Each returns boxes (s0, s1, z0, z1): along the wall from its first corner, and height.
numpy only.
"""

from __future__ import annotations

import math
from statistics import median  # of a few Python numbers: numpy's call costs more than the work

import numpy as np

from .. import geometry
from ..language import Wall
from .fitting import true_runs
from .grid import PointGrid
from .openings import FACE_BAND, REVEAL_EDGE, behind_face

DOOR_MIN_TOP = 1.8  # m above the floor: a door's hole reaches at least this high
DOOR_WIDTH = (0.6, 2.0)  # m
DOOR_TALLEST = 2.3  # m: a hole from the floor that is taller is a French window (doors are of a standard height)
WINDOW_WIDTH = (0.35, 3.0)  # m
WINDOW_MIN_HEIGHT = 0.35  # m
SPAN_AGREE = 0.75  # a window's sill and head: where this share of its columns' gaps start and end, at least
SPAN_SHARE = 0.5  # a window's end column whose gap covers less of the rows so agreed is beside it
NARROW_SLACK = 2.0  # cells: a run of empty columns falls short of its hole by up to a cell each side (edge cells hold the frame)
SLACK_MIN_POINTS = 1.0  # expected points per cell, at least, for the slack: sparser, a cell is empty by chance
FRAMED = 0.4  # share of the ring of cells around a window's hole that must have points
SHADOW = 0.5  # a hole whose cells are this often covered by points in front of the wall is hidden, not open
FRONT = (0.05, 1.2)  # m in front of the face (into the room) that can hide it
LOW_PART, HIGH_PART = 1.0, 0.5  # m: a door-sized hole from the floor hidden in its lowest metre…
HIGH_CLEAR = 0.35  # …but in under this share of its top half metre is a window over furniture, no door
REVEAL_MIN = 8  # points
JAMB_FOOT = 0.5  # m above the floor: where a door's jambs show…
JAMB_FOOT_POINTS = 2  # …with this many reveal points each, at least
REVEAL_BIN = 0.05  # m: resolution along the wall of the points behind its face
OUTLINE_SPREAD = 0.5  # share of a hole's side its reveal's points along that side cover, for the reveal to outline it
BEHIND_CELL = 0.2  # m: squares of a wall's area counted as having points behind its face or not
BEHIND_PARTITION = 0.35  # share of them: more, and what is behind the face is a partition's other side
REVEAL_QUANTILE = 0.03  # a reveal's extent: its points' quantiles, clear of a stray few
OPEN_SHARE = 0.3  # a window's face holds at most this share of the density beside it
STRAIGHT_AT = (0.15, 0.5, 0.85)  # of a hole's height (and width): where its edges are read
STRAIGHT_BAND = 0.04  # m: the points this close to each reading's line take part…
STRAIGHT_SPACING = 0.03  # m: …or, round a window of a sparse face, as many more as put its points this close along the line
STRAIGHT_TOLERANCE = (0.05, 0.03)  # m, and share of the hole's size: how far the readings of one edge may differ

Box = tuple[float, float, float, float]
Face = tuple[np.ndarray, np.ndarray, np.ndarray, float]  # face_points: s, z, d of the points near a wall, and its length


def wall_holes(grid: PointGrid, wall: Wall) -> list[tuple[str, Box]]:
    """("door" | "window", box) of every hole through the wall: those of its face image,
    then the windows its reveals outline (the same window may be in both)."""
    face = face_points(grid, wall)
    return image_holes(face, wall) + [("window", box) for box in reveal_windows(face, wall)]


def floor_hole_kind(width: float, height: float) -> str | None:
    """What a hole through a wall from the floor up is: a door if it has a door's width
    and height, else a window that reaches the floor (a French window, a narrow
    full-height light, a glazed wall) if it has a window's width, else nothing."""
    if DOOR_WIDTH[0] <= width <= DOOR_WIDTH[1] and height <= DOOR_TALLEST:
        return "door"
    if WINDOW_WIDTH[0] <= width <= WINDOW_WIDTH[1]:
        return "window"
    return None


def box_shape(wall: Wall, box: Box) -> dict:
    """The opening a hole's box stands for, as Door/Window fields: position (its centre,
    on the wall's line), width and height."""
    s0, s1, z0, z1 = box
    xy = np.array(wall.a[:2]) + geometry.wall_vector(wall)[0] * (s0 + s1) / 2
    return {"position": (float(xy[0]), float(xy[1]), (z0 + z1) / 2), "width": s1 - s0, "height": z1 - z0}


def face_points(grid: PointGrid, wall: Wall) -> Face:
    """(s, z, d, length): the points near the wall's line, along it from its first corner,
    height, and across it (d: towards the room, the wall's left); and the wall's length."""
    a, b = np.array(wall.a[:2]), np.array(wall.b[:2])
    u, length = geometry.wall_vector(wall)
    xyz = grid.points_near(a, b, FRONT[1] + 0.05)
    rel = xyz[:, :2] - a
    s, d = rel @ u, rel @ np.array([-u[1], u[0]])
    keep = (s > 0) & (s < length)
    return s[keep], xyz[keep, 2], d[keep], length


def image_holes(face: Face, wall: Wall) -> list[tuple[str, Box]]:
    """("door" | "window", box) of the holes the wall's face image (`face_points`) shows
    that go through it. The image's cells are sized to the face's density (about four
    points each, 4–15 cm)."""
    s, z, d, length = face
    base = geometry.wall_base(wall)
    on = np.abs(d) < FACE_BAND
    if np.count_nonzero(on) < 30 or length < 0.5 or wall.height <= 0:
        return []
    density = np.count_nonzero(on) / (length * wall.height)
    cell = float(np.clip(math.sqrt(4.0 / max(density, 1e-6)), 0.04, 0.15))
    nu, nz = max(1, int(length / cell)), max(1, int(wall.height / cell))
    occupied = _image(s[on], z[on] - base, nu, nz, cell)
    front = (d > FRONT[0]) & (d < FRONT[1])
    hidden = _image(s[front], z[front] - base, nu, nz, cell)
    holes = []
    door_rows = max(1, int(DOOR_MIN_TOP / cell))
    door_cols = ~occupied[:, 1:door_rows].any(1)  # empty from just above the floor to DOOR_MIN_TOP
    slack = NARROW_SLACK * cell if density * cell ** 2 >= SLACK_MIN_POINTS else 0.0
    for k0, k1 in true_runs(door_cols):
        width = (k1 - k0) * cell
        if width < WINDOW_WIDTH[0] <= width + slack:  # a narrow light from the floor, its edge cells on the face
            width = WINDOW_WIDTH[0]
        if WINDOW_WIDTH[0] <= width <= WINDOW_WIDTH[1]:
            tops = [np.argmax(occupied[k, door_rows:]) + door_rows if occupied[k, door_rows:].any() else nz
                    for k in range(k0, k1)]
            top_row = float(median(tops))
            top = top_row * cell
            box = (k0 * cell, k1 * cell, base, base + top)
            kind = floor_hole_kind(width, top - cell)  # the image's top is a cell coarse
            # An open leaf can stand in front of a door, so what hides a door is not asked (its
            # reveal is) — unless only its lower part is hidden: furniture under a window.
            if kind == "door" and _hidden_below_only(hidden, k0, k1, int(top_row), cell):
                continue
            if not kind or top >= wall.height - 0.02:
                continue
            through = _revealed(s, z, d, *box) or _square_cut(s[on], z[on], *box, door=True)
            if not through and kind == "door":
                # The run's end columns can hold the jambs' own points at the face (a coarse
                # image's cells reach into the reveal): the reveal is looked for a cell wider.
                wide = (max(k0 - 1, 0) * cell, min(k1 + 1, nu) * cell, base, base + top)
                through = _revealed(s, z, d, *wide) and _jambs_from_the_floor(s, z, d, wide)
            if through:
                holes.append((kind, box))
    window_cols = np.zeros(nu, bool)
    spans = [None] * nu
    for k in range(nu):
        if door_cols[k]:
            continue
        span = _longest_gap(occupied[k], hidden[k])
        if span and (span[1] - span[0]) * cell >= WINDOW_MIN_HEIGHT and span[0] * cell >= 0.2:
            window_cols[k], spans[k] = True, span
    for k0, k1 in true_runs(window_cols):
        width = (k1 - k0) * cell
        if not WINDOW_WIDTH[0] <= width + slack and width <= WINDOW_WIDTH[1]:
            continue
        # The rows most of the run's columns agree are open: a patch the scan missed above
        # or below part of a window lengthens only some columns' gaps.
        # (Rows, not heights, are rounded down: a row's height over the cell can come out a hair under it.)
        r0 = _quantile([spans[k][0] for k in range(k0, k1)], SPAN_AGREE)
        r1 = _quantile([spans[k][1] for k in range(k0, k1)], 1 - SPAN_AGREE)
        z0, z1 = r0 * cell, r1 * cell
        if z1 - z0 < WINDOW_MIN_HEIGHT:  # the columns' gaps agree on too little (or on nothing: z1 < z0)
            continue
        i0, i1 = int(r0), max(int(r1), int(r0) + 1)
        k0, k1 = _trimmed(spans, k0, k1, i0, i1)
        k0, k1 = _widened(occupied, k0, k1, i0, i1)
        if (k1 - k0) * cell > WINDOW_WIDTH[1]:
            continue
        box = (k0 * cell, k1 * cell, base + z0, base + z1)
        if hidden[k0:k1, i0:i1].mean() < SHADOW and _framed(occupied, k0, k1, i0, i1) \
                and (_revealed(s, z, d, *box) or _square_cut(s[on], z[on], *box)):
            holes.append(("window", box))
    return holes


def _jambs_from_the_floor(s, z, d, box: Box) -> bool:
    """Whether the reveal shows both jambs of a hole from the floor (`box`) in its lowest
    JAMB_FOOT: a door's jambs stand on the floor; a window over furniture, whose wall
    below the sill is hidden, has its reveal only from the sill up."""
    s0, s1, z0, _ = box
    low = behind_face(d) & (z < z0 + JAMB_FOOT)
    return all(np.count_nonzero(low & (np.abs(s - edge) < REVEAL_EDGE)) >= JAMB_FOOT_POINTS for edge in (s0, s1))


def _hidden_below_only(hidden: np.ndarray, k0: int, k1: int, top_row: int, cell: float) -> bool:
    """Whether something in front hides the columns [k0, k1) of a hole from the floor in
    its lowest LOW_PART (SHADOW of those cells) but not in its top HIGH_PART (under
    HIGH_CLEAR of them): furniture standing under a window, the wall behind it unseen,
    makes the window look as if it reached the floor; a door's open leaf stands as
    high as the door."""
    low = hidden[k0:k1, 1:max(2, int(LOW_PART / cell))]
    high = hidden[k0:k1, max(1, top_row - int(HIGH_PART / cell)):top_row]
    return low.size > 0 and high.size > 0 and low.mean() >= SHADOW and high.mean() < HIGH_CLEAR


def _quantile(values: list, q: float) -> float:
    """The q-quantile of a few numbers, interpolated as numpy's is (the median at 0.5);
    plain Python, for the reason `_longest_gap` gives."""
    ordered = sorted(values)
    at = q * (len(ordered) - 1)
    lo = int(at)
    hi = min(lo + 1, len(ordered) - 1)
    return float(ordered[lo] + (at - lo) * (ordered[hi] - ordered[lo]))


def _trimmed(spans: list, k0: int, k1: int, i0: int, i1: int) -> tuple[int, int]:
    """The window's columns [k0, k1) without the end columns whose gap covers less than
    SPAN_SHARE of its rows [i0, i1): a column half on the face beside the window has
    its longest gap elsewhere (a stretch below the sill), and a box a column too wide
    reads the face beside the hole as its edge."""
    def share(k: int) -> float:
        lo, hi = spans[k]
        return max(0, min(hi, i1) - max(lo, i0)) / max(i1 - i0, 1)

    while k1 - k0 > 1 and share(k0) < SPAN_SHARE:
        k0 += 1
    while k1 - k0 > 1 and share(k1 - 1) < SPAN_SHARE:
        k1 -= 1
    return k0, k1


def _widened(occupied: np.ndarray, k0: int, k1: int, i0: int, i1: int) -> tuple[int, int]:
    """The window's columns [k0, k1) grown sideways over columns empty at its height: a
    column whose wall below the sill is hidden too (a cabinet, a tall sofa in front) has no sill
    of its own, yet is the same window."""
    while k0 > 0 and not occupied[k0 - 1, i0:i1].any():
        k0 -= 1
    while k1 < len(occupied) and not occupied[k1, i0:i1].any():
        k1 += 1
    return k0, k1


def reveal_windows(face: Face, wall: Wall, partition_spans: list[tuple[float, float]] = ()) -> list[Box]:
    """Windows found from their reveals: behind an outside wall's face there are no points
    but an opening's jambs, sill, head and frame, so each cluster of them along the wall
    outlines a window — where the face is open inside it. This finds the windows a
    sparse face hides from the hole image (its cells must be coarse there). A partition
    (its other face fills the space behind) shows none. `face`: the wall's `face_points`;
    `partition_spans`: stretches of the wall known to be a partition's face, left out —
    a wall can be a partition along one stretch and an outside wall, with its windows,
    along the next."""
    s, z, d, length = face
    base = geometry.wall_base(wall)
    behind = behind_face(d) & (z > base + 0.1) & (z < base + wall.height - 0.05) & _outside(s, partition_spans)
    if np.count_nonzero(behind) < REVEAL_MIN or length < 0.5:
        return []
    if _behind_share(s[behind], z[behind] - base, length, wall.height, partition_spans) > BEHIND_PARTITION:
        return []  # something all over behind the face: a partition's other side
    n = max(1, int(length / REVEAL_BIN))
    filled = np.zeros(n, bool)
    filled[np.clip((s[behind] / REVEAL_BIN).astype(int), 0, n - 1)] = True
    on = np.abs(d) < FACE_BAND
    found = []
    for k0, k1 in true_runs(_closed(filled, 2)):
        mine = behind & (s >= k0 * REVEAL_BIN) & (s < k1 * REVEAL_BIN)
        if np.count_nonzero(mine) < REVEAL_MIN:
            continue
        # The cluster's own extent, not its bins': a jamb stands at the hole's edge, and
        # a box a bin too wide takes the face's dense rim beside it for points inside.
        s0, s1 = (float(v) for v in np.quantile(s[mine], [REVEAL_QUANTILE, 1 - REVEAL_QUANTILE]))
        z0, z1 = (float(v) for v in np.quantile(z[mine], [REVEAL_QUANTILE, 1 - REVEAL_QUANTILE]))
        if not (WINDOW_WIDTH[0] <= s1 - s0 <= WINDOW_WIDTH[1] and z1 - z0 >= WINDOW_MIN_HEIGHT and z0 >= base + 0.2):
            continue
        inside, around = densities(s[on], z[on], (s0, s1, z0, z1))
        if inside < OPEN_SHARE * around:
            found.append((s0, s1, z0, z1))
    return found


def reveal_sides(face: Face, box: Box) -> tuple[bool, bool, bool, bool]:
    """Which sides of the hole `box` — left, right, bottom, top — the reveal behind the
    face shows: a jamb's points along OUTLINE_SPREAD of the hole's height, a sill's or
    head's along as much of its width. (Where it shows only some, those alone are no
    surer than a fit: measured on the development scenes, moving a fit's edges onto
    each side shown lost windows on three sets of four.)"""
    s, z, d, _ = face
    s0, s1, z0, z1 = box
    behind = behind_face(d) & (s > s0 - REVEAL_EDGE) & (s < s1 + REVEAL_EDGE) & (z > z0 - REVEAL_EDGE) & (z < z1 + REVEAL_EDGE)
    s, z = s[behind], z[behind]
    shown = []
    for along, across, edge, lo, hi in ((z, s, s0, z0, z1), (z, s, s1, z0, z1), (s, z, z0, s0, s1), (s, z, z1, s0, s1)):
        at = along[np.abs(across - edge) < REVEAL_EDGE]
        bins = np.unique(((at - lo) / REVEAL_BIN).astype(np.int64))
        shown.append(len(at) >= REVEAL_MIN // 2 and len(bins) * REVEAL_BIN >= OUTLINE_SPREAD * (hi - lo))
    return tuple(shown)


def _behind_share(s, z, length: float, height: float, left_out: list[tuple[float, float]] = ()) -> float:
    """The share of the wall's area (in BEHIND_CELL squares) with points behind its face,
    of its columns outside the stretches `left_out`. A partition's other face fills it
    all over; an opening's reveal is a ring round the hole, so even a wide window's sill
    along most of the wall fills little of its area."""
    nu, nz = max(1, int(length / BEHIND_CELL)), max(1, int(height / BEHIND_CELL))
    image = _image(s, z, nu, nz, BEHIND_CELL)
    kept = _outside((np.arange(nu) + 0.5) * BEHIND_CELL, left_out)  # the columns, by their centres
    return float(image[kept].mean()) if kept.any() else 1.0


def _outside(s: np.ndarray, spans) -> np.ndarray:
    """Which of the places `s` along a wall lie outside every stretch (s0, s1) of `spans`."""
    outside = np.ones(len(s), bool)
    for s0, s1 in spans:
        outside &= (s < s0) | (s > s1)
    return outside


def densities(s, z, box) -> tuple[float, float]:
    """Points per m² of a face inside the box (clear of its edges) and in the 0.3 m of
    face either side of it."""
    s0, s1, z0, z1 = box
    inside = (s > s0 + REVEAL_EDGE) & (s < s1 - REVEAL_EDGE) & (z > z0 + REVEAL_EDGE) & (z < z1 - REVEAL_EDGE)
    around = (s > s0 - 0.3) & (s < s1 + 0.3) & (z > z0) & (z < z1) & ~((s > s0) & (s < s1))
    area_in = max((s1 - s0 - 2 * REVEAL_EDGE) * (z1 - z0 - 2 * REVEAL_EDGE), 1e-6)
    return np.count_nonzero(inside) / area_in, np.count_nonzero(around) / (0.6 * max(z1 - z0, 1e-6))


def _closed(mask: np.ndarray, gap: int) -> np.ndarray:
    """The mask with runs of at most `gap` False between two Trues filled."""
    out = mask.copy()
    idx = np.flatnonzero(mask)
    for a, b in zip(idx[:-1], idx[1:]):
        if 1 < b - a <= gap + 1:
            out[a:b] = True
    return out


def _revealed(s, z, d, s0: float, s1: float, z0: float, z1: float) -> bool:
    """Whether the hole goes through the wall: a window's reveal (jambs, sill, head, the
    frame set into it) shows behind the face along the hole's edges. A hole that is only
    a stretch the scan missed has nothing behind it, or — on a partition — the other
    face, evenly, not along the edges."""
    inside = behind_face(d) & (s > s0 - REVEAL_EDGE) & (s < s1 + REVEAL_EDGE) & (z > z0 - REVEAL_EDGE) & (z < z1 + REVEAL_EDGE)
    centre = inside & (s > s0 + 2 * REVEAL_EDGE) & (s < s1 - 2 * REVEAL_EDGE) \
        & (z > z0 + 2 * REVEAL_EDGE) & (z < z1 - 2 * REVEAL_EDGE)
    edge = inside & ~centre
    area_edge = (s1 - s0 + 2 * REVEAL_EDGE) * (z1 - z0 + 2 * REVEAL_EDGE) \
        - max(s1 - s0 - 4 * REVEAL_EDGE, 0.0) * max(z1 - z0 - 4 * REVEAL_EDGE, 0.0)
    area_centre = max(s1 - s0 - 4 * REVEAL_EDGE, 0.0) * max(z1 - z0 - 4 * REVEAL_EDGE, 0.0)
    n_edge, n_centre = np.count_nonzero(edge), np.count_nonzero(centre)
    if n_edge < REVEAL_MIN:
        return False
    return area_centre == 0.0 or n_edge / area_edge >= 2.0 * n_centre / area_centre


def _square_cut(s, z, s0: float, s1: float, z0: float, z1: float, door: bool = False) -> bool:
    """Whether the face's points edge the hole straight on all four sides: a window is
    cut square even where its reveal was not seen, and a patch the scan missed (glass,
    a black or shiny surface, a spot the tracker lost) is round-edged or ragged. The
    edges are read at three heights and three places across, as the nearest face points
    to the hole's centre; each side's three readings must agree. A door's bottom is the
    floor, and not read. Round a window each reading's band is sized to the face's
    density — wide enough for a point every STRAIGHT_SPACING along it, but at most
    STRAIGHT_AT[0] of the hole's size, so that the three readings of a narrow hole do
    not share their points — and its readings may differ by half the step expected
    between its points as well: in a sparse face's narrow band the nearest point lies
    anywhere within 10–15 cm of the edge (measured on the development scenes: windows
    +0.01 to +0.02)."""
    cs, cz = (s0 + s1) / 2, (z0 + z1) / 2
    width, height = s1 - s0, z1 - z0
    around = 0.0 if door else densities(s, z, (s0, s1, z0, z1))[1]
    for along, across, centre, size, other, floor in ((s, z, cs, width, (z0, z1), False),
                                                      (z, s, cz, height, (s0, s1), door)):
        lows, highs = [], []
        band, slack = STRAIGHT_BAND, 0.0
        if not door:  # a door keeps the narrow band: an open leaf at its jamb reads into a wide one
            band = min(max(STRAIGHT_BAND, 1.0 / (2 * STRAIGHT_SPACING * max(around, 1e-6))),
                       STRAIGHT_AT[0] * (other[1] - other[0]))
            slack = 0.5 / max(2 * band * around, 1e-6)  # half the expected step between its points
        for t in STRAIGHT_AT:
            at = other[0] + t * (other[1] - other[0])
            row = along[np.abs(across - at) < band]
            below, above = row[row < centre], row[row > centre]
            if len(above) == 0 or (len(below) == 0 and not floor):
                return False
            lows.append(float(below.max()) if not floor else z0)
            highs.append(float(above.min()))
        tolerance = STRAIGHT_TOLERANCE[0] + STRAIGHT_TOLERANCE[1] * size + slack
        if any(max(v) - min(v) > tolerance for v in (lows, highs)):
            return False
    return True


def _framed(occupied: np.ndarray, k0: int, k1: int, i0: int, i1: int) -> bool:
    """Whether the wall around a hole (one cell wide ring) mostly has points: a window is a
    hole in a seen wall, not a stretch of wall the scan never saw."""
    nu, nz = occupied.shape
    ring = np.zeros_like(occupied)
    ring[max(k0 - 1, 0):min(k1 + 1, nu), max(i0 - 1, 0):min(i1 + 1, nz)] = True
    ring[k0:k1, i0:i1] = False
    return bool(ring.any()) and occupied[ring].mean() >= FRAMED


def _image(s, z, nu, nz, cell) -> np.ndarray:
    image = np.zeros((nu, nz), bool)
    iu, iz = (s / cell).astype(int), (z / cell).astype(int)
    keep = (iu >= 0) & (iu < nu) & (iz >= 0) & (iz < nz)
    image[iu[keep], iz[keep]] = True
    return image


def _longest_gap(column: np.ndarray, hidden: np.ndarray) -> tuple[int, int] | None:
    """The longest run of empty cells with points below it (a sill; a tall window may
    reach the ceiling, so points above are not asked for), of those not mostly hidden by
    something in front of the wall (a sofa below a window leaves a longer gap). Plain
    Python over one column: it runs for every column of every wall, where numpy's calls
    cost more than the few dozen cells."""
    seen, covered = column.tolist(), hidden.tolist()
    best, k, n = None, 0, len(seen)
    while k < n:
        if seen[k]:
            k += 1
            continue
        k0 = k
        while k < n and not seen[k]:
            k += 1
        if k0 > 0 and sum(covered[k0:k]) < SHADOW * (k - k0) and (best is None or k - k0 > best[1] - best[0]):
            best = (k0, k)
    return best


def face_density(face: Face, wall: Wall) -> float:
    """Points per m² on the wall's face (`face_points`)."""
    _, _, d, length = face
    return np.count_nonzero(np.abs(d) < FACE_BAND) / max(length * wall.height, 1e-6)
