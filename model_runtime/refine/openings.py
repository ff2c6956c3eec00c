"""Doors and windows fitted to the scan: the hole in the points of their refined wall.

Around the predicted opening, the wall's points are projected onto the wall (position
along it, height). Across the middle of the opening's height the empty stretch around
its centre gives the left and right edges; across the middle of its width, the bottom
and top; where the reveal behind the face shows the hole's jambs, sill or head, those
stand. A door's bottom is the floor. An interior door stays centred between its two
walls (for the geometric method, also where only one of them is a wall of the scene:
on the centre line its jambs and the room seen beyond it show). An opening whose hole
is not found (or is far from the prediction) keeps the model's values.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from statistics import median  # of a few Python numbers: numpy's call costs more than the work

import numpy as np

from ..language import Door, Opening, Wall
from .fitting import empty_run, histogram_peaks
from .grid import PointGrid

FACE_BAND = 0.03  # m: points this close to a wall's face belong to it
SEARCH = 0.8  # m: how far beyond the predicted edges the search for the real ones reaches
MIN_BIN, MAX_BIN = 0.01, 0.15  # m: histogram bins, chosen from the wall's point density
POINTS_PER_BIN = 4.0  # the density a bin should see on a wall without a hole
REVEAL_DEPTH = (0.03, 0.35)  # m behind the face: where an opening's reveal (its faces through the wall) lies
REVEAL_EDGE = 0.06  # m: a reveal's points lie this close to the hole's edges
BETWEEN_FACES = 0.01  # m: a door's reveal between its two walls' faces lies this far inside each (a partition is
# 10-15 cm thick, and its jambs' points crowd to their edges at the faces; measured: dev doors +0.006 to +0.018
# against REVEAL_DEPTH's 3 cm, which left 4-9 cm of a thin partition's depth to its jambs)
REVEAL_SURFACE_POINTS = 6  # points on a sill, head or jamb, at least
REVEAL_SURFACE_BAND = 0.03  # m: and this close to its place
REVEAL_SURFACE_BIN = 0.05  # m: across the hole, in bins of this
REVEAL_SURFACE_SPREAD = 0.3  # share of the hole's width (for a jamb, of its middle half's height) they cover
SILL_ABOVE_FLOOR = 0.15  # m: a reveal's surface this far above the floor at a hole's bottom is a sill
LEVEL_REACH = 0.3  # m: how far from a guessed opening's bottom and top its sill and head may be read
REVEAL_SIDE_REACH = 0.15  # m: how far from the face's edge a jamb may be
JAMB_DEPTH_SPREAD = 0.04  # m: a window's jamb spreads this far through the wall (measured: dev windows -0.005 to +0.019, doors
# lose up to 0.012 with it: a door's frame lines its jambs)
HOLE_JAMB_REACH = 0.45  # m: how far outside a hole's face edge its jamb may be, where the hole was outlined by its reveal
JAMB_BAND = 0.04  # m: a door's jamb points lie this close to its edge
BEYOND_FLOOR = 0.08  # m: points this close above the floor beyond a doorway are the next room's floor
BEYOND_MIN = 6  # points of that floor
DOOR_HEAD_ABOVE = 1.5  # m above the floor: a door's head is looked for higher (a handle, a leaf's edge are lower)
DOOR_HEAD_RISE = 0.3  # m: how far above the face's reading a door's head may be (far more: the next room's ceiling)


@dataclass
class OpeningFit:
    opening: Opening
    edges_found: int  # of 4 (a door's bottom counts as found: it is the floor)
    emptiness: float  # share of the fitted rectangle with no points in it
    sill_seen: bool = False  # a window whose sill's surface the reveal shows: no door has one


def _run(values: np.ndarray, centre: float, width: float, bin_size: float) -> tuple[float, float] | None:
    """The empty stretch around `centre` in one row, if its width is plausible for the prediction."""
    lo, hi = centre - width / 2 - SEARCH, centre + width / 2 + SEARCH
    run = empty_run(values, centre, lo, hi, bin_size)
    if run is None:
        return None
    if not 0.5 * width < run[1] - run[0] < 1.6 * width or abs((run[0] + run[1]) / 2 - centre) > max(0.3, width / 2):
        return None
    return run


def behind_face(d: np.ndarray) -> np.ndarray:
    """Which points (d: offset from the face, towards the room positive) lie where an
    opening's reveal would, behind the face of a wall with no face behind it."""
    return (d < -REVEAL_DEPTH[0]) & (d > -REVEAL_DEPTH[1])


def wall_axes(wall: Wall):
    """(first corner, unit direction a→b, unit normal to its left), in the floor plan."""
    a, b = np.array(wall.a[:2], float), np.array(wall.b[:2], float)
    u = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
    return a, u, np.array([-u[1], u[0]])


def fit_opening(grid: PointGrid, opening: Opening, wall: Wall, behind: Wall | None, density: float,
                level_reach: float = LEVEL_REACH, jamb_reach: float = REVEAL_SIDE_REACH,
                door_head: bool = False, room_on_left: bool = False) -> OpeningFit:
    """`wall` and `behind` (a door's second wall, or None) are the refined walls; `density`
    the wall's points per square metre. `room_on_left`: the wall is known to face its room
    on its left (the geometric method's walls run counter-clockwise round their rooms; a
    network's may run either way, and an open door leaf in the room then reads as a jamb),
    so a door with no wall behind may move onto the centre line of a partition
    (`_depth_to_a_room_beyond`). `level_reach`: how far from the opening's bottom
    and top its reveal's sill and head are looked for — as far as the edges themselves
    (SEARCH) for the geometric method's holes, each outlined by its own reveal; less for
    the refinement of a layout, whose openings a reveal nearby misleads (measured: the
    network's windows lose a quarter of their F1 with the longer reach). `jamb_reach`: the
    same for a jamb outside the face's edge — HOLE_JAMB_REACH for the geometric method's
    holes, whose faces' edges a door leaf or furniture in the hole narrows (measured:
    dev-set doors +0.03 to +0.06); for a layout's openings, where a neighbour's jamb
    lies as near, REVEAL_SIDE_REACH either way (its windows lose 0.02–0.03 with the
    longer reach). `door_head`: a door's top moves onto the head its reveal shows, as a
    window's does (down by up to `level_reach`, up by DOOR_HEAD_RISE) — for the geometric
    method's holes: the face above a door is often ragged (a patch missed over it reads
    the door taller than any door; measured: dev-set doors +0.01 to +0.05); a layout's
    doors, placed roughly, lose 0.02–0.03 with it, another opening's head misleading them.

    The edges are read on each face of the wall on its own, from the points within
    FACE_BAND of it: a glazing frame set into the reveal, or an open door leaf, stands
    inside the hole but off the faces. Where both faces of a door show the hole, the
    wider reading is the hole (what stands in a hole only ever narrows it). Then the
    reveal (the hole's own surfaces through the wall) has the last word where it shows
    them: each edge moves onto the jamb, sill or head nearest it."""
    a, u, n = wall_axes(wall)
    centre = np.array(opening.position[:2], float)
    reach = opening.width / 2 + SEARCH
    xyz = grid.points_near(centre - u * reach, centre + u * reach, 0.4)
    rel = xyz[:, :2] - a
    s, d, z = rel @ u, rel @ n, xyz[:, 2]
    far = float((np.array(behind.a[:2]) - a) @ n) if behind is not None else 0.0  # the second face, either side
    faces = [np.abs(d) < FACE_BAND] + ([np.abs(d - far) < FACE_BAND] if behind is not None else [])
    if behind is not None:  # the reveal: inside the wall, between its faces, or behind the one face
        depth = d * np.sign(far)
        reveal = (depth > BETWEEN_FACES) & (depth < abs(far) - BETWEEN_FACES)
    else:
        reveal = behind_face(d)

    centre_s = float((centre - a) @ u)
    centre_z, width, height = float(opening.position[2]), opening.width, opening.height
    base = min(wall.a[2], wall.b[2])
    is_door = isinstance(opening, Door)
    found = 0
    sill_seen = False

    # Left and right: per face, the median over three rows across the middle of the height.
    bin_s = float(np.clip(POINTS_PER_BIN / max(density * height / 4, 1e-6), MIN_BIN, MAX_BIN))
    sides = []
    for face in faces:
        fs, fz = s[face], z[face]
        runs = [_run(fs[np.abs(fz - row) < height / 8], centre_s, width, bin_s)
                for row in centre_z + height * np.array([-0.25, 0.0, 0.25])]
        runs = [r for r in runs if r is not None]
        if runs:
            sides.append((median(r[0] for r in runs), median(r[1] for r in runs)))
    if sides:
        left, right = min(r[0] for r in sides), max(r[1] for r in sides)
        found += 2
    else:
        left, right = centre_s - width / 2, centre_s + width / 2
    # The jambs, where the reveal shows them, are surer than the face's edges: a glazing or
    # door frame set into the reveal, or an open leaf hinged at a jamb, stands inside the
    # hole close to a face, and narrows its empty run there.
    middle = reveal & (z > centre_z - height / 4) & (z < centre_z + height / 4)
    jambs = _surfaces(s[middle], z[middle], centre_z - height / 4, centre_z + height / 4)
    if not is_door:  # a window's glazing frame is a plane parallel to the face: its bars are no jambs
        jambs = _through_the_wall(jambs, s[middle], np.abs(d[middle]))
    left, right, moved = _nearest(jambs, left, right, REVEAL_SIDE_REACH, jamb_reach)
    found += 0 if sides else sum(moved)

    # Bottom and top: per face, the median over three columns across the middle of the width.
    bin_z = float(np.clip(POINTS_PER_BIN / max(density * (right - left) / 4, 1e-6), MIN_BIN, MAX_BIN))
    bottom, top = centre_z - height / 2, centre_z + height / 2
    lo, hi = (base - 0.02 if is_door else bottom - SEARCH), top + SEARCH
    ends = []
    for face in faces:
        fs, fz = s[face], z[face]
        runs = []
        for col in (left + right) / 2 + (right - left) * np.array([-0.25, 0.0, 0.25]):
            run = empty_run(fz[np.abs(fs - col) < (right - left) / 8], centre_z, lo, hi, bin_z, open_start=is_door)
            if run is not None and 0.5 * height < run[1] - (base if is_door else run[0]) < 1.6 * height:
                runs.append(run)
        if runs:
            ends.append((median(r[0] for r in runs), median(r[1] for r in runs)))
    if ends:
        bottom, top = min(e[0] for e in ends), max(e[1] for e in ends)
        found += 2
    elif is_door:  # the top was not seen; the bottom is the floor all the same
        found += 1
    margin = min(REVEAL_EDGE, (right - left) / 4)  # off the jambs
    between_jambs = reveal & (s > left + margin) & (s < right - margin)
    if is_door:
        bottom = base
        if door_head:  # where the reveal shows the head, it is surer than the face's ragged edge above
            high = between_jambs & (z > base + DOOR_HEAD_ABOVE)
            heads = [h for h in _surfaces(z[high], s[high], left, right) if -level_reach < h - top < DOOR_HEAD_RISE]
            top = min(heads, key=lambda h: abs(h - top)) if heads else top
    else:  # a window's sill and head, where its reveal shows them, are surer than the face's edges
        levels = _surfaces(z[between_jambs], s[between_jambs], left, right)
        bottom, top, moved = _nearest(levels, bottom, top, level_reach)
        found += 0 if ends else sum(moved)
        sill_seen = moved[0] and bottom > base + SILL_ABOVE_FLOOR

    on_faces = np.logical_or.reduce(faces)
    emptiness = _emptiness(s[on_faces], z[on_faces], left, right, bottom, top, bin_s)
    mid = (left + right) / 2
    if behind is not None:
        across = far / 2  # an interior door is written between its walls
    else:
        across = -_depth_to_a_room_beyond(s, d, z, left, right, base) / 2 if is_door and room_on_left else 0.0
    xy = a + mid * u + across * n
    refined = replace(opening, position=(float(xy[0]), float(xy[1]), float((bottom + top) / 2)),
                      width=float(right - left), height=float(top - bottom))
    return OpeningFit(refined, found, emptiness, sill_seen)


def _through_the_wall(jambs: list[float], along: np.ndarray, depth: np.ndarray) -> list[float]:
    """The jambs whose points spread JAMB_DEPTH_SPREAD or more through the wall (from
    their 10th to 90th percentile of depth): a jamb is a surface across the wall's
    depth, while the bars of a glazing frame set into the reveal all stand at one
    depth — taken for the jambs, they narrowed windows by the frame's width."""
    kept = []
    for x in jambs:
        at = depth[np.abs(along - x) < REVEAL_SURFACE_BAND]
        if len(at) >= 2 and float(np.ptp(np.quantile(at, (0.1, 0.9)))) >= JAMB_DEPTH_SPREAD:
            kept.append(x)
    return kept


def _depth_to_a_room_beyond(s, d, z, left: float, right: float, base: float) -> float:
    """How deep the wall is at a door whose wall behind was not found, where a room lies
    beyond it: the depth its jambs reach through the wall, if the floor beyond them is
    seen through the doorway; else 0 (an outside door is written on the room's face).
    The dataset writes a door between two rooms on the partition's centre line."""
    jamb = behind_face(d) & (z > base + 0.1) & ((np.abs(s - left) < JAMB_BAND) | (np.abs(s - right) < JAMB_BAND))
    if np.count_nonzero(jamb) < REVEAL_SURFACE_POINTS:
        return 0.0
    depth = float(np.quantile(-d[jamb], 0.95))
    beyond = (z < base + BEYOND_FLOOR) & (d < -depth - FACE_BAND) & (d > -depth - 1.0) & (s > left) & (s < right)
    return depth if np.count_nonzero(beyond) >= BEYOND_MIN else 0.0


def _surfaces(values: np.ndarray, across: np.ndarray, lo: float, hi: float) -> list[float]:
    """Where the reveal's points stand on a surface through the wall: a sill or a head
    (values: heights, across: along the wall) or a jamb (values: along the wall, across:
    heights). A surface is a peak of `values` whose points spread over a good share of
    [lo, hi] `across` it; its place, their median. (Asking them to reach into the wall
    too, which a frame set into the reveal does not, loses the sparse scans' sills.)"""
    if len(values) < REVEAL_SURFACE_POINTS or hi <= lo:
        return []
    order = np.argsort(values, kind="stable")  # sorted once: each peak's points are a slice
    values, across = values[order], across[order]
    surfaces = []
    for peak, _ in histogram_peaks(values, float(values[0]) - 0.05, float(values[-1]) + 0.05, 0.01,
                                   REVEAL_SURFACE_POINTS / 9):
        i0 = int(np.searchsorted(values, peak - REVEAL_SURFACE_BAND, "right"))
        i1 = int(np.searchsorted(values, peak + REVEAL_SURFACE_BAND, "left"))
        if i1 - i0 < REVEAL_SURFACE_POINTS:
            continue
        bins = np.unique(((across[i0:i1] - lo) / REVEAL_SURFACE_BIN).astype(np.int64))
        if len(bins) * REVEAL_SURFACE_BIN >= REVEAL_SURFACE_SPREAD * (hi - lo):
            surfaces.append(float(np.median(values[i0:i1])))
    return surfaces


def _nearest(surfaces: list[float], low: float, high: float, reach: float,
             outward_reach: float | None = None) -> tuple[float, float, tuple[bool, bool]]:
    """The hole's two edges (low, high) moved each onto the surface nearest it within
    `reach` (or `outward_reach`, where given, outside the hole), and which moved. A move
    that would close the hole is not made."""
    edges, moved = [low, high], [False, False]
    outward_reach = reach if outward_reach is None else outward_reach
    for k, outward in ((0, -1.0), (1, 1.0)):
        near = [x for x in surfaces if abs(x - edges[k]) < (outward_reach if (x - edges[k]) * outward > 0 else reach)]
        if near:
            edges[k] = min(near, key=lambda x: abs(x - edges[k]))
            moved[k] = True
    if edges[1] - edges[0] < 0.5 * (high - low):
        return low, high, (False, False)
    return edges[0], edges[1], tuple(moved)


def _emptiness(s: np.ndarray, z: np.ndarray, left: float, right: float, bottom: float, top: float, cell: float) -> float:
    """Share of the rectangle's cells with no point in them."""
    inside = (s > left) & (s < right) & (z > bottom) & (z < top)
    nu, nz = max(1, int((right - left) / cell)), max(1, int((top - bottom) / cell))
    occupied = np.zeros((nu, nz), bool)
    occupied[np.minimum(((s[inside] - left) / cell).astype(int), nu - 1),
             np.minimum(((z[inside] - bottom) / cell).astype(int), nz - 1)] = True
    return 1.0 - float(occupied.mean())
