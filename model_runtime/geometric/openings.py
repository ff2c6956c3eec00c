"""Doors and windows from the points alone: every hole through each wall's face.

The holes are the refinement's (`refine.holes`: a face image's empty runs that go
through the wall). On a partition the other face must be open there too. Each
candidate is then fitted exactly as the refinement fits a predicted opening
(`refine.openings.fit_opening`; a hole from the floor as a door is; a window's side
the fit puts far outside its hole goes back onto the hole's, and so does the top of
one a reveal cluster found; in an outside wall, the
jambs' reveal has the last word on a height the face misleads the fit about: a
window's bottom goes down to where a jamb reaches, or up from the floor to a sill both
jambs begin at, a door's top to where its jambs end), and kept only if
that finds its edges and the fitted rectangle still has an opening's size: a hole from
the floor through an outside wall that is no door's size is a window reaching the
floor. A window through a partition must be fitted surely (PARTITION_WINDOW): rooms
have their windows in outside walls, and a hole through both faces of a partition
that is no door is more often a stretch of both the scan missed. Whether an opening
is in a partition is read where it is: a wall can be a partition's face along one
stretch and an outside wall along the next (a window there must be fitted a little
surer than one in a wall with no partition face at all). A window whose reveal
outlines its hole (its sill, head and a jamb show) is that outline: its points are
denser and surer than the face's edges around it, which a stretch of face the scan
missed beside the window moves; outlined all round, it needs no partition's bar. Of
two that overlap, such a window stands first, then a window whose
reveal shows its sill (no door has one), then a door, then the better fit (of fits
equally sure, the larger) — so an opening seen from both faces of a partition is one
opening, fitted from the face that shows it best. (In a partition the sill does not
put a window first: there a door is the likelier opening.) numpy only.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .. import geometry
from ..language import DOOR_ID_BASE, WINDOW_ID_BASE, Door, Scene, Wall, Window
from ..refine import with_confidence
from ..refine.grid import PointGrid
from ..refine.holes import (DOOR_MIN_TOP, DOOR_TALLEST, OPEN_SHARE, REVEAL_MIN, WINDOW_MIN_HEIGHT, WINDOW_WIDTH,
                            box_shape, densities, face_density, face_points, floor_hole_kind, image_holes,
                            reveal_sides, reveal_windows)
from ..refine.openings import FACE_BAND, HOLE_JAMB_REACH, REVEAL_DEPTH, REVEAL_EDGE, SEARCH, behind_face, fit_opening

PARTITION_DEPTH = 0.4  # m: a parallel wall this close behind a face is the partition's other face
BELOW_CEILING = 0.1  # m: a window reaching the floor stops at least this far below the ceiling
FLOOR_WINDOW_MAX_HEIGHT = 3.5  # m: and is no taller than a storey
PARTITION_COVER = 0.5  # share of an opening's width a face behind must cover for the opening to be in a partition
TWIN_REACH = 0.4  # m: an opening seen from both faces of a partition: its two fits' centres are this close
PARTITION_WINDOW = 0.8  # a window through a partition (rare: rooms have them in outside walls) needs a fit this sure
PARTLY_PARTITION_WINDOW = 0.6  # …and one beside it, in a wall that is a partition along another stretch, this sure
SIDE_GROWTH = 0.35  # m: a window's side fitted farther outside its hole's goes back onto the hole's
SURE_STEP = 0.1  # fits whose confidences round alike are equally sure (measured: dev windows +0.001 to +0.015, doors +0.005)
MIN_FACE_DENSITY = 10.0  # points per m²: a face seen more sparsely tells nothing of its holes
JAMB_BELOW = 0.05  # m: jambs ending this far beyond a fitted edge move it (a window's bottom down, a door's top down)
JAMB_QUANTILE = 0.01  # how low a jamb reaches: its points' quantile, clear of a stray one
MIN_SILL = 0.2  # m above the floor: a jamb reaching lower is a floor window's, which the fit reads as a door's
FLOOR_REACH = 0.02  # m: a fitted bottom this near the floor is the floor


def find_openings(scene: Scene, xyz: np.ndarray) -> Scene:
    """The scene's walls with the doors and windows their faces show."""
    grid = PointGrid(xyz)
    candidates: list = []
    density = {}  # points per m² on each wall's face
    outlined = {}  # the window candidates their reveal outlines (`_outlines`): id → the sides it shows
    clusters = set()  # the other window candidates a reveal cluster gave: its top is where the reveal's points end
    behind_spans = {}  # each wall's partition faces behind it: (offset, where along it they begin, end)
    faces = {}  # each wall's face points, for the jambs read after the fit
    for wall in scene.walls:
        face = faces[wall.id] = face_points(grid, wall)
        density[wall.id] = face_density(face, wall)
        behind = behind_spans[wall.id] = faces_behind(wall, scene.walls)
        # Where the image and a reveal find one window, the better fit stands. A reveal is
        # read only where no partition's other face lies behind the wall.
        revealed = reveal_windows(face, wall, [(s0, s1) for _, s0, s1 in behind])
        holes = image_holes(face, wall) + [("window", box) for box in revealed]
        if behind:  # no opening where the partition's other face is seen closed behind the hole (`_covers`)
            holes = [(kind, box) for kind, box in holes
                     if not any(_closed_at(face, d, box) for d, s0, s1 in behind if kind == "door" or _covers(s0, s1, box))]
        for kind, box in holes:
            from_floor = box[2] <= geometry.wall_base(wall) + 1e-6  # fitted as a door is: its bottom is the floor
            cls, base = (Door, DOOR_ID_BASE) if kind == "door" or from_floor else (Window, WINDOW_ID_BASE)
            candidates.append(cls(id=base + len(candidates), wall0_id=wall.id, wall1_id=-1, **box_shape(wall, box)))
            if cls is Window and box in revealed and _outlines(sides := reveal_sides(face, box)):
                outlined[candidates[-1].id] = sides
            elif cls is Window and box in revealed:
                clusters.add(candidates[-1].id)
    walls = scene.wall_by_id()
    openings = []
    for o in candidates:
        attached = geometry.attach_opening(o, scene.walls)
        if attached is None:
            continue
        behind = walls.get(attached.wall1_id) if isinstance(attached, Door) else None
        wall = walls[attached.wall0_id]
        fit = fit_opening(grid, attached, wall, behind, density[wall.id], level_reach=SEARCH,
                          jamb_reach=HOLE_JAMB_REACH, door_head=True, room_on_left=True)
        if attached.id in outlined:  # its reveal's outline is surer than the fit's edges
            fit = replace(fit, opening=replace(fit.opening, position=attached.position, width=attached.width,
                                               height=attached.height), edges_found=4)
        elif isinstance(attached, Window):
            fit = replace(fit, opening=_sides_near_the_hole(fit.opening, attached, wall, head=attached.id in clusters))
            if not behind_spans[wall.id]:  # behind a partition's face lies the other room, no reveal
                fit = replace(fit, opening=_down_to_its_jambs(fit.opening, faces[wall.id], wall))
        elif behind is None and not behind_spans[wall.id]:  # a door in an outside wall
            fit = replace(fit, opening=_head_at_its_jambs(fit.opening, faces[wall.id], wall))
        sized = _as_sized(fit.opening, wall, behind)
        if isinstance(sized, Window) and isinstance(attached, Door) and not behind_spans[wall.id]:
            sized = _up_to_its_jambs(sized, faces[wall.id], wall)  # fitted from the floor, in an outside wall
        sure = 0.25 * fit.edges_found * fit.emptiness
        if fit.edges_found < 3 or sized is None:
            continue
        in_partition = _in_partition(sized, wall, behind_spans[wall.id])
        # A window its reveal outlines all round is one whatever the wall: reveals are read off partitions
        if isinstance(sized, Window) and not all(outlined.get(attached.id, (False,))) \
                and sure < _window_needs(in_partition, bool(behind_spans[wall.id])):
            continue
        # A window with its sill seen stands first (no door has one) — in an outside wall: in a
        # partition a door is the likelier opening, and what looks like a sill above it a head.
        sill_first = isinstance(sized, Window) and fit.sill_seen and not in_partition
        rank = 0 if attached.id in outlined else (1 if sill_first else (2 if isinstance(sized, Door) else 3))
        openings.append((rank, with_confidence(sized, sure)))
    kept: list = []
    # Of two that overlap, a window its reveal outlines, then one in an outside wall whose
    # sill the reveal shows, then a door (a hole from the floor is the surer sign than a
    # window's), else the surer fit — and of fits equally sure (to SURE_STEP), the larger:
    # the whole hole, not a part of it (the image can split a window into runs its reveal
    # outlines as one).
    for _, o in sorted(openings, key=lambda ro: (ro[0], -round(float(ro[1].extra.get("confidence", 0)) / SURE_STEP),
                                                 -ro[1].width * ro[1].height)):
        if _twin(o, kept, walls) is None and not geometry.check_openings(
                Scene(walls=list(scene.walls), doors=[k for k in kept + [o] if isinstance(k, Door)],
                      windows=[k for k in kept + [o] if isinstance(k, Window)])):
            kept.append(o)
    found = Scene(walls=list(scene.walls),
                  doors=[replace(o, id=DOOR_ID_BASE + i) for i, o in enumerate(k for k in kept if isinstance(k, Door))],
                  windows=[replace(o, id=WINDOW_ID_BASE + i) for i, o in enumerate(k for k in kept if isinstance(k, Window))],
                  bboxes=list(scene.bboxes))
    return without_overlaps(found)


def _outlines(sides: tuple[bool, bool, bool, bool]) -> bool:
    """Whether the sides a reveal shows (left, right, bottom, top: `holes.reveal_sides`)
    outline a window, which then is that outline: its sill (no door has one), its head
    (so its height is the window's, not where the points stop) and a jamb. Its points
    are denser and surer than the face's edges around the hole, which a stretch of face
    the scan missed beside it moves (measured on the development scenes: windows +0.005
    to +0.039 with all four sides asked; with one jamb, +0.005 and +0.015 more on two
    sets, one unchanged, one −0.004 — a window it had missed found 12 cm narrow; taken
    without its head, an outline read windows' tops too low, −0.011 on one set)."""
    left, right, bottom, top = sides
    return bottom and top and (left or right)


def _sides_near_the_hole(fitted: Window, hole: Window, wall: Wall, head: bool = False) -> Window:
    """The fitted window with each side that lies more than SIDE_GROWTH outside the hole
    the face image showed put back on the hole's side: a stretch of face beside the
    window that the scan missed reads as part of the window's empty run, while the image
    took only the columns with wall below the sill (measured on the development scenes:
    windows +0.006 to +0.029, none lower; held to the hole as well, the sill and head
    lost up to 0.01 — a sill hidden by furniture is read lower by the fit, rightly).
    With `head` (the hole is a reveal cluster's, whose points end at the window's head
    where the face above it was missed) the top too: a fit more than SIDE_GROWTH above
    the cluster's top goes down onto it (measured on the development scenes: windows
    +0.014 on one set of four, the others unchanged; the sill held so too lost 0.005)."""
    at, _ = geometry.offset_on_wall(fitted.position, wall)
    centre, _ = geometry.offset_on_wall(hole.position, wall)
    left, right = at - fitted.width / 2, at + fitted.width / 2
    hole_left, hole_right = centre - hole.width / 2, centre + hole.width / 2
    left = hole_left if left < hole_left - SIDE_GROWTH else left
    right = hole_right if right > hole_right + SIDE_GROWTH else right
    bottom, top = _levels(fitted)
    hole_top = _levels(hole)[1]
    if head and top > hole_top + SIDE_GROWTH:
        fitted = _with_levels(fitted, bottom, hole_top)
    if (left, right) == (at - fitted.width / 2, at + fitted.width / 2):
        return fitted
    x, y = np.array(wall.a[:2]) + geometry.wall_vector(wall)[0] * (left + right) / 2
    return replace(fitted, position=(float(x), float(y), fitted.position[2]), width=float(right - left))


def _jambs(fitted, face, wall: Wall) -> list[np.ndarray]:
    """The heights of the reveal's points along each side of a fitted opening (left, right;
    behind the face, within REVEAL_EDGE of the side), for the sides with a few of them."""
    s, z, d, _ = face
    at, _ = geometry.offset_on_wall(fitted.position, wall)
    behind = behind_face(d) & (z > geometry.wall_base(wall) + 0.1)
    sides = [z[behind & (np.abs(s - side) < REVEAL_EDGE)] for side in (at - fitted.width / 2, at + fitted.width / 2)]
    return [jamb for jamb in sides if len(jamb) >= REVEAL_MIN // 2]


def _jamb_feet(fitted, face, wall: Wall) -> list[float]:
    """How low each jamb (`_jambs`) with points below the fitted top reaches."""
    top = _levels(fitted)[1]
    return [float(np.quantile(jamb[jamb < top], JAMB_QUANTILE)) for jamb in _jambs(fitted, face, wall)
            if np.any(jamb < top)]


def _levels(opening) -> tuple[float, float]:
    """(bottom, top) of an opening."""
    return opening.position[2] - opening.height / 2, opening.position[2] + opening.height / 2


def _with_levels(fitted, bottom: float, top: float):
    return replace(fitted, position=(fitted.position[0], fitted.position[1], (bottom + top) / 2), height=top - bottom)


def _down_to_its_jambs(fitted: Window, face, wall: Wall) -> Window:
    """The fitted window with its bottom lowered to where a jamb's reveal reaches, where
    that is more than JAMB_BELOW lower: furniture in front of a window hides its lower
    part on the face, which the fit then reads as wall, but not the reveal through the
    wall beside it, seen from further along the room (measured on the development
    scenes: windows +0.007, +0.006 and +0.003 on three sets of four, the fourth
    unchanged; each of the 14 windows it moved came nearer its true sill. Asking both
    jambs to reach as low moved fewer and gained less; raising the head to the jambs'
    top changed nothing; widening a window to its sill's or head's reveal lost up to
    0.037: a neighbour's reveal ran on past a narrow pier)."""
    bottom, top = _levels(fitted)
    lowest = _jamb_feet(fitted, face, wall)
    if not lowest or not geometry.wall_base(wall) + MIN_SILL < min(lowest) < bottom - JAMB_BELOW:
        return fitted
    return _with_levels(fitted, min(lowest), top)


def _up_to_its_jambs(fitted: Window, face, wall: Wall) -> Window:
    """A window fitted from the floor (its hole reads open down to it) with its bottom
    raised to its sill, where both jambs' reveals begin more than MIN_SILL above the
    floor and the reveal shows the sill there between them: something in front of the
    wall below a window — a chair, a stretch of face the scan missed — opens the face
    down to the floor, but the hole through the wall begins at the sill, which only a
    window has (measured on the development scenes: windows +0.007 on one hard set of
    four — three windows of one scene read down to the floor — the others unchanged,
    and unchanged on all four with the scans perturbed; on the jambs alone, without the
    sill, windows −0.011 and −0.007 on the hard sets: a floor window's jambs are hidden
    low by what stands before it as often)."""
    bottom, top = _levels(fitted)
    base = geometry.wall_base(wall)
    feet = _jamb_feet(fitted, face, wall)
    if bottom > base + FLOOR_REACH or len(feet) < 2:
        return fitted
    sill = min(feet)  # both jambs begin above it
    if sill < base + MIN_SILL or top - sill < WINDOW_MIN_HEIGHT:
        return fitted
    s, z, d, _ = face
    at, _ = geometry.offset_on_wall(fitted.position, wall)
    on_sill = behind_face(d) & (np.abs(s - at) < fitted.width / 2 - REVEAL_EDGE) & (np.abs(z - sill) < REVEAL_EDGE)
    return _with_levels(fitted, sill, top) if np.count_nonzero(on_sill) >= REVEAL_MIN // 2 else fitted


def _head_at_its_jambs(fitted: Door, face, wall: Wall) -> Door:
    """The fitted hole from the floor with its top where its jambs end, where it was
    fitted to no door's height and its jambs end at one (DOOR_MIN_TOP–DOOR_TALLEST).
    Taller than a door: a patch of face the scan missed over a door reads the hole up to
    the ceiling, a window reaching the floor, but the door's reveal stops at its head —
    the top goes down to the higher jamb's end (measured on the development scenes:
    doors +0.014 and +0.006 on two sets of four, the others unchanged — two doors found
    that were floor windows or nothing; through a partition, where the reveal is read
    between its faces, it lost 0.002 on two sets). Lower than a door: something at the
    face in the doorway's upper part (a leaf, a curtain) ends the face's empty run early,
    but both jambs run on past it — the top goes up to the lower jamb's end (one door on
    the development scenes, a hard set's doors +0.041, and as much with the scans
    perturbed; nothing else moved)."""
    bottom, top = _levels(fitted)
    base = geometry.wall_base(wall)
    lowest_head, highest_head = base + DOOR_MIN_TOP, base + DOOR_TALLEST
    if lowest_head <= top <= highest_head:
        return fitted
    reach = top if top > highest_head else highest_head + JAMB_BELOW  # the jambs' points that can be the door's
    jambs = [jamb[jamb < reach] for jamb in _jambs(fitted, face, wall)]
    if len(jambs) < 2 or not all(len(jamb) for jamb in jambs):
        return fitted
    if top > highest_head:
        head = max(float(np.max(jamb)) for jamb in jambs)
        moved = head <= top - JAMB_BELOW
    else:
        head = min(float(np.max(jamb)) for jamb in jambs)  # both must reach it: a stray point raises neither
        moved = head >= top + JAMB_BELOW
    return _with_levels(fitted, bottom, head) if moved and lowest_head <= head <= highest_head else fitted


def _as_sized(o, wall: Wall, behind: Wall | None):
    """The fitted opening as what its size says it is, or None where it has neither a
    door's size nor a window's: the fit may find a hole's edges beyond the image's run
    (a stretch of missing wall beside it). A hole from the floor through an outside wall
    that is taller than a door, or narrower or wider, is a window that reaches the floor
    — if it stops below the ceiling and is at most a storey tall: a gap the wall's whole
    height, or a double-height room's, is a stretch of wall the scan missed."""
    if isinstance(o, Window):
        return o if WINDOW_WIDTH[0] <= o.width <= WINDOW_WIDTH[1] and o.height >= WINDOW_MIN_HEIGHT else None
    kind = floor_hole_kind(o.width, o.height)
    if kind == "door":
        return o
    top = o.position[2] + o.height / 2
    if kind == "window" and behind is None and o.height <= FLOOR_WINDOW_MAX_HEIGHT \
            and top <= geometry.wall_base(wall) + wall.height - BELOW_CEILING:
        # On the wall's face, as every window of an outside wall is: fitted as a door, it
        # may have been moved onto a partition's centre line (the ground seen beyond it).
        along, _ = geometry.offset_on_wall(o.position, wall)
        x, y = np.array(wall.a[:2]) + geometry.wall_vector(wall)[0] * along
        return Window(id=WINDOW_ID_BASE, wall0_id=o.wall0_id, wall1_id=-1, position=(float(x), float(y), o.position[2]),
                      width=o.width, height=o.height, extra=dict(o.extra))
    return None


def faces_behind(wall: Wall, walls: list[Wall]) -> list[tuple[float, float, float]]:
    """(offset, s0, s1) of the other faces of the partition this wall is a face of:
    parallel walls within PARTITION_DEPTH behind it (offset negative: behind the face),
    overlapping it from s0 to s1 along it. In plain floats (`geometry.plain_direction`,
    `plain_offset`): this runs for every pair of walls."""
    ux, uy, length = geometry.plain_direction(wall)
    parallel = math.sin(geometry.PARALLEL_TOL)
    found = []
    for other in walls:
        if other is wall:
            continue
        vx, vy, _ = geometry.plain_direction(other)
        if abs(ux * vy - uy * vx) > parallel:
            continue
        (sa, da, _), (sb, db, _) = geometry.plain_offset(other.a, wall), geometry.plain_offset(other.b, wall)
        if -PARTITION_DEPTH < (da + db) / 2 < -REVEAL_DEPTH[0] and min(sa, sb) < length and max(sa, sb) > 0:
            found.append(((da + db) / 2, max(min(sa, sb), 0.0), min(max(sa, sb), length)))
    return found


def _window_needs(in_partition: bool, partly_partition: bool) -> float:
    """How sure a window's fit must be to stand: through a partition, PARTITION_WINDOW; in
    a wall that is a partition's face elsewhere along it, PARTLY_PARTITION_WINDOW (such a
    wall is more often inside the home than out; measured on the development scenes:
    windows +0.004 over the four sets, where holding the whole wall to PARTITION_WINDOW
    lost the windows of outside walls that meet a partition's end); else any fit."""
    return PARTITION_WINDOW if in_partition else (PARTLY_PARTITION_WINDOW if partly_partition else 0.0)


def _in_partition(o, wall: Wall, behind: list[tuple[float, float, float]]) -> bool:
    """Whether the opening lies where its wall is a face of a partition: a face behind
    covers at least PARTITION_COVER of its width. A wall can be a partition along part of
    its length and an outside wall along the rest, where its windows are."""
    at, _ = geometry.offset_on_wall(o.position, wall)
    lo, hi = at - o.width / 2, at + o.width / 2
    return any(min(hi, s1) - max(lo, s0) >= PARTITION_COVER * o.width for _, s0, s1 in behind)


def _covers(s0: float, s1: float, box) -> bool:
    """Whether a partition face behind, from s0 to s1 along the wall, lies behind at least
    PARTITION_COVER of the hole `box` — asked of a window before its other face is looked
    at: beyond the partition's ends the wall is an outside wall, and the points behind
    its face there are a window's reveal and the glazing frame set into it, which
    `_closed_at` would read as the other face closed (measured on the
    development scenes: windows +0.004 to +0.009 on three sets of four; for doors, whose
    holes through a partition the other face's span can end short of, no gain)."""
    return min(box[1], s1) - max(box[0], s0) >= PARTITION_COVER * (box[1] - box[0])


def _closed_at(face, offset: float, box) -> bool:
    """Whether the partition's other face, `offset` behind this one, is seen closed where
    this face has a hole: an opening goes through both faces; a hole in one is a stretch
    the scan missed. An other face seen too sparsely to tell does not close it."""
    s, z, d, _ = face
    on = np.abs(d - offset) < FACE_BAND
    inside, around = densities(s[on], z[on], box)
    return around >= MIN_FACE_DENSITY and inside >= OPEN_SHARE * around


def _twin(o, kept: list, walls: dict[int, Wall]):
    """The kept opening that is `o` seen from the other face of its partition, if any: a
    window is on one wall, so its twin on the other face overlaps nothing."""
    return next((k for k in kept if type(k) is type(o) and math.dist(k.position[:2], o.position[:2]) < TWIN_REACH
                 and geometry.are_parallel(walls[k.wall0_id], walls[o.wall0_id])), None)


def without_overlaps(scene: Scene) -> Scene:
    """Openings the validator refuses (overlapping an earlier one on a wall) are left out."""
    from ..language import validate

    entities = [replace(e, line=i + 1) for i, e in enumerate(scene.entities)]
    for _ in range(len(entities)):
        bad = {error.line for error in validate(Scene.from_entities(entities))}
        if not bad:
            break
        entities = [e for e in entities if e.line not in bad or isinstance(e, Wall)]
    result = Scene.from_entities(replace(e, line=0) for e in entities)
    result.doors = [replace(o, id=DOOR_ID_BASE + i) for i, o in enumerate(result.doors)]
    result.windows = [replace(o, id=WINDOW_ID_BASE + i) for i, o in enumerate(result.windows)]
    return result
