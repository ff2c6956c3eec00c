"""The hybrid method's rule: the geometric reconstruction, exact where the points are,
unless the scan clearly supports the network's refined layout better.

Both scenes have been fitted to the same points, so every wall carries a confidence
(the share of its surface the scan covers, times how tight its fit is). A scene's
*support* is the sum over its walls of length × (confidence − DOUBT): a wall the
points show well adds its length, a wall the points contradict (confidence below
DOUBT: little or nothing of it was scanned) takes length away, so neither inventing
walls nor leaving real ones out pays; a stretch of surface counts once, so writing a
wall twice gains nothing. The network's scene is taken when its support
exceeds the geometric one's by MARGIN (a share of the larger), or when the geometric
method found no walls — a walk that closed no room still gets the network's reading
of it, its confidences telling the user which entities to check — or when both read
the same lines (AGREE of each one's wall length along the other's walls) and the
network, with no less support, reads them with fewer walls: its walls were refined
onto those lines, so it is as exact there, and the geometric method's extra walls are
steps it took around furniture standing against a wall — unless one of them runs
parallel to none of the network's: a corner the points show cut by a diagonal wall,
which the network squared off (measured on the development scenes: a hard set's
walls +0.009, one scene's 0.78 → 1.00; nothing else moved). The network's scene then
takes in the geometric walls it missed that the points show (confidence at least
CLEAR, not along a wall of its own), and carries the geometric method's doors and windows where
they fit its walls, each on one parallel to the wall it was found in, a door it found
on one face only that goes through two of them centred between them (the network
places few openings yet). Otherwise the geometric scene stands: where both explain
the points equally, the one read from the points is the exact one — but a geometric
wall the points barely show (confidence at most WEAK: a sparse far wall, a partition
read on its far face) is moved onto the network's wall of the same room side where
that one is clearly better supported (by BETTER), its corners kept joined.
numpy only.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from . import geometry
from .geometric.openings import without_overlaps
from .language import Door, Scene, Wall, validate
from .refine import CONFIDENCE_KEY, confidence, follow_wall
from .refine.fitting import line_crossing

DOUBT = 0.25
MARGIN = 0.20
SAME_SURFACE = 0.1  # m: walls this close along one line stand on one surface
CLEAR = 0.3  # a geometric wall this well supported (a third of it covered, tightly) is added where the network has none
WEAK = 0.5  # a geometric wall supported this little may be moved onto the network's reading of its surface…
BETTER = 0.15  # …where that one's confidence is higher by this, and at least CLEAR
SAME_LINE = math.radians(3.0), 0.04  # parallel within this, and this close (m) across: one line
MOVE = 1.0  # m: the farthest a geometric wall is moved across
AGREE = 0.9  # share of each scene's wall length along the other's walls: the two read the same lines


def support(scene: Scene) -> float:
    """Σ over the walls of length × (confidence − DOUBT), each stretch of surface counted
    once: a wall's length that lies along a better-supported wall of the same scene (a
    duplicate, an overlap) does not count again. A wall without a confidence counts as
    doubtful."""
    total = 0.0
    kept: list = []
    for wall in sorted(scene.walls, key=lambda w: -(confidence(w) or 0.0)):
        c = confidence(wall)
        length = geometry.wall_vector(wall)[1]
        total += (length - _overlap(wall, kept)) * ((c if c is not None else 0.0) - DOUBT)
        kept.append(wall)
    return total


def _overlap(wall, others) -> float:
    """How much of `wall`'s length lies along (parallel, within SAME_SURFACE of) the others."""
    length = geometry.wall_vector(wall)[1]
    if length <= 0:
        return 0.0
    spans = []
    for other in others:
        (s0, d0), (s1, d1) = geometry.offset_on_wall(other.a, wall), geometry.offset_on_wall(other.b, wall)
        if not geometry.are_parallel(wall, other) or max(abs(d0), abs(d1)) > SAME_SURFACE:
            continue
        lo, hi = sorted((s0, s1))
        if min(hi, length) > max(lo, 0.0):
            spans.append((max(lo, 0.0), min(hi, length)))
    covered, end = 0.0, 0.0
    for lo, hi in sorted(spans):  # the union of the spans
        lo = max(lo, end)
        if hi > lo:
            covered, end = covered + hi - lo, hi
    return covered


def choose(network: Scene, geometric: Scene) -> tuple[Scene, dict]:
    """(the chosen scene, {"chosen": "network" | "geometric", "support": {...}})."""
    s_net, s_geo = support(network), support(geometric)
    take_network = (not geometric.walls or s_net > s_geo + MARGIN * max(abs(s_net), abs(s_geo), 1e-9)
                    or (len(network.walls) < len(geometric.walls) and s_net >= s_geo and _same_lines(network, geometric)
                        and not _directions_it_lacks(geometric, network)))
    take_geometric = not take_network
    moved = 0
    if take_geometric:
        chosen, moved = _weak_walls_onto_network(geometric, network)
    else:
        chosen = _with_openings_of(_with_walls_it_missed(network, geometric), geometric)
    return chosen, {
        "chosen": "geometric" if take_geometric else "network", "walls_from_network": moved,
        "support": {"network": round(s_net, 3), "geometric": round(s_geo, 3)}}


def _same_lines(a: Scene, b: Scene) -> bool:
    """Whether the two scenes' walls stand on the same lines: AGREE of each one's wall
    length lies along the other's walls."""
    return all(sum(_overlap(w, other.walls) for w in one.walls) >= AGREE * sum(geometry.wall_vector(w)[1] for w in one.walls)
               for one, other in ((a, b), (b, a)))


def _directions_it_lacks(scene: Scene, other: Scene) -> list[Wall]:
    """The walls of `scene` parallel to none of `other`'s: a corner the points show cut by
    a diagonal wall, which a reading without that direction squares off."""
    return [w for w in scene.walls if not any(geometry.are_parallel(w, o) for o in other.walls)]


def _weak_walls_onto_network(geometric: Scene, network: Scene) -> tuple[Scene, int]:
    """(the geometric scene with each weak wall moved onto the network's better-supported
    reading of the same surface, how many moved). The network's wall must face the same
    room (a partition's other face belongs to the room beyond), lie along at least half
    the geometric one within MOVE across it, and stand on a line no other geometric wall
    already takes. The moved wall's corners move with it, along its neighbours' lines,
    and its openings keep their place along it; if the result does not validate, the
    geometric scene stands as it was."""
    side_geo = geometry.interior_sides(geometric.walls, geometry.find_rooms(geometric.walls))
    side_net = geometry.interior_sides(network.walls, geometry.find_rooms(network.walls))
    walls = list(geometric.walls)
    openings = list(geometric.openings)
    moved = 0
    for i, weak in enumerate(geometric.walls):
        if (confidence(weak) or 0.0) > WEAK or not side_geo.get(weak.id):
            continue
        target = _better_reading(weak, side_geo[weak.id], network, side_net, geometric.walls)
        if target is None:
            continue
        old = walls[i]
        walls = _moved_onto(walls, i, target)
        openings = [follow_wall(o, old, walls[i]) if old.id in o.wall_ids else o for o in openings]
        moved += 1
    if not moved:
        return geometric, 0
    result = Scene(walls=walls, doors=[o for o in openings if isinstance(o, Door)],
                   windows=[o for o in openings if not isinstance(o, Door)], bboxes=list(geometric.bboxes))
    return (result, moved) if not validate(result) else (geometric, 0)


def _better_reading(weak: Wall, side: int, network: Scene, side_net: dict[int, int], taken: list[Wall]) -> Wall | None:
    """The network's wall that reads `weak`'s surface better (the best supported of them), or None."""
    floor = max(CLEAR, (confidence(weak) or 0.0) + BETTER)
    u, length = geometry.wall_vector(weak)
    best = None
    for wall in network.walls:
        c = confidence(wall) or 0.0
        if c < floor or not side_net.get(wall.id) or not geometry.are_parallel(weak, wall, SAME_LINE[0]):
            continue
        (s0, d0), (s1, d1) = geometry.offset_on_wall(wall.a, weak), geometry.offset_on_wall(wall.b, weak)
        lo, hi = sorted((s0, s1))
        if not SAME_LINE[1] < abs(d0 + d1) / 2 <= MOVE or min(hi, length) - max(lo, 0.0) < 0.5 * length:
            continue
        facing = side_net[wall.id] * (1 if geometry.wall_vector(wall)[0] @ u > 0 else -1)
        if facing != side or any(_on_line(other, wall) for other in taken if other.id != weak.id):
            continue
        if best is None or c > confidence(best):
            best = wall
    return best


def _on_line(wall: Wall, line: Wall) -> bool:
    """Whether `wall` stands on `line`'s line along a good share (30 %) of its length."""
    return (geometry.are_parallel(wall, line, SAME_LINE[0])
            and max(abs(geometry.offset_on_wall(wall.a, line)[1]), abs(geometry.offset_on_wall(wall.b, line)[1])) < SAME_LINE[1]
            and _overlap(wall, [line]) > 0.3 * geometry.wall_vector(wall)[1])


def _moved_onto(walls: list[Wall], i: int, line: Wall) -> list[Wall]:
    """`walls` with wall i moved onto `line`'s line (its confidence taken too), each end to
    where that line crosses the neighbour meeting it there (or straight across, where
    none does or it is within 10° of parallel); the neighbours' ends follow."""
    wall = walls[i]
    p, v = np.array(line.a[:2], float), geometry.wall_vector(line)[0]
    ends = []
    for end in (wall.a, wall.b):
        corner = p + (np.array(end[:2]) - p) @ v * v
        for j, other in enumerate(walls):
            if j != i and min(math.dist(other.a[:2], end[:2]), math.dist(other.b[:2], end[:2])) < geometry.CORNER_TOL:
                crossing = line_crossing(p, v, np.array(other.a[:2], float), geometry.wall_vector(other)[0])
                corner = crossing if crossing is not None else corner
        ends.append((float(corner[0]), float(corner[1])))
    out = []
    for j, other in enumerate(walls):
        a, b = other.a, other.b
        for end, new in zip((wall.a, wall.b), ends):
            a = (*new, a[2]) if math.dist(a[:2], end[:2]) < geometry.CORNER_TOL else a
            b = (*new, b[2]) if math.dist(b[:2], end[:2]) < geometry.CORNER_TOL else b
        out.append(replace(other, a=a, b=b))
    extra = dict(wall.extra)
    extra[CONFIDENCE_KEY] = line.extra[CONFIDENCE_KEY]
    out[i] = replace(out[i], extra=extra)
    return out


def _with_walls_it_missed(network: Scene, geometric: Scene) -> Scene:
    """The network's scene plus the geometric walls it missed that the points show
    clearly: confidence at least CLEAR, and at most half their length along a network
    wall. They get ids after the network's."""
    first = max((w.id for w in network.walls), default=-1) + 1
    missed = [w for w in geometric.walls if (confidence(w) or 0.0) >= CLEAR
              and _overlap(w, network.walls) < 0.5 * geometry.wall_vector(w)[1]]
    if not missed:
        return network
    walls = list(network.walls) + [replace(w, id=first + k) for k, w in enumerate(missed)]
    return replace(network, walls=walls)


def _with_openings_of(network: Scene, geometric: Scene) -> Scene:
    """The network's walls with the geometric method's doors and windows on them, each on
    a network wall parallel to the wall it was found in (an opening's rectangle stands
    along its wall: on a wall at another angle it would be turned off its hole), a door
    it found on one face only that goes through two of them centred between them."""
    if not geometric.openings:
        return network
    walls, network_walls = geometric.wall_by_id(), network.wall_by_id()
    moved = []
    for o in geometric.openings:
        found_in = walls.get(o.wall0_id)
        along = [w for w in network.walls if found_in is None or geometry.are_parallel(w, found_in)]
        attached = geometry.attach_opening(replace(o, wall0_id=-1, wall1_id=-1), along)
        # A door the geometric method found through both faces of a partition is already
        # on its centre line, read from the points; one it found on a single face is not.
        moved.append(attached if attached is None or o.wall1_id != -1 else _between_its_walls(attached, network_walls))
    moved = [o for o in moved if o is not None]
    return without_overlaps(Scene(walls=list(network.walls), doors=[o for o in moved if isinstance(o, Door)],
                                  windows=[o for o in moved if not isinstance(o, Door)], bboxes=list(network.bboxes)))


def _between_its_walls(o, walls: dict[int, Wall]):
    """A door through two walls moved across onto the line midway between them, as the
    dataset writes a door between two rooms: the geometric method may have found it on
    the one face of a partition it read, where the network reads both. (The second wall
    is at most MAX_OPENING_OFFSET from the door: `geometry.attach_opening`.)"""
    if not isinstance(o, Door) or o.wall0_id not in walls or o.wall1_id not in walls:
        return o
    first, second = walls[o.wall0_id], walls[o.wall1_id]
    u0, u1 = geometry.wall_vector(first)[0], geometry.wall_vector(second)[0]
    n0 = np.array([-u0[1], u0[0]])
    at = geometry.offset_on_wall(o.position, first)[1]  # across the first wall, whose line is at 0
    second_line = at - geometry.offset_on_wall(o.position, second)[1] * float(u1 @ u0)  # the second's (normals turn as the walls do)
    x, y = np.array(o.position[:2]) + (second_line / 2 - at) * n0
    return replace(o, position=(float(x), float(y), o.position[2]))
