"""Geometry of the scene language: corners, frames, wall/opening relations, rooms, meshes.

Everything the other layers need to place an entity in space is here, so that the
Blender layer only turns these arrays into objects and the metric, the model and the
refinement all agree on what a wall *is*.

Conventions
- A wall's frame has its origin at the midpoint of a→b at the base height, x along
  a→b, z up; y is the left normal of a→b.
- An opening's frame has its origin at its centre (`position`) and the yaw of its
  first wall.
- A room is a closed loop of walls whose endpoints meet (within `CORNER_TOL`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .language import MIN_WALL_LENGTH, BBox, Door, Entity, LineError, Opening, Scene, Wall, Window

CORNER_TOL = 0.05  # m: endpoints closer than this are one corner
MAX_OPENING_OFFSET = 0.35  # m: farthest an opening's centre may lie from its wall's line
ALONG_TOL = 0.05  # m: how far an opening may overhang its wall's ends or top
PARALLEL_TOL = math.radians(5.0)
CUTTER_MARGIN = 0.01  # m: cutters stick out of walls by this, so no faces are coplanar
MITRE_LIMIT = 4.0  # a mitre reaching farther out than this many wall depths keeps the plain end (sharp corners)


# ---------------------------------------------------------------------------------
# Frames and corners


def wall_vector(wall: Wall) -> tuple[np.ndarray, float]:
    """Unit direction of a→b in the plane, and the wall's length."""
    d = np.array([wall.b[0] - wall.a[0], wall.b[1] - wall.a[1]], dtype=float)
    length = float(np.hypot(*d))
    if length == 0.0:
        return np.array([1.0, 0.0]), 0.0
    return d / length, length


def wall_yaw(wall: Wall) -> float:
    return math.atan2(wall.b[1] - wall.a[1], wall.b[0] - wall.a[0])


def wall_base(wall: Wall) -> float:
    return min(wall.a[2], wall.b[2])


def wall_frame(wall: Wall) -> tuple[tuple[float, float, float], float, float]:
    """(origin, yaw, length): the origin is the midpoint of a→b at the base."""
    _, length = wall_vector(wall)
    origin = ((wall.a[0] + wall.b[0]) / 2, (wall.a[1] + wall.b[1]) / 2, wall_base(wall))
    return origin, wall_yaw(wall), length


def wall_from_frame(template: Wall, origin, yaw: float, length: float, height: float) -> Wall:
    """The inverse of `wall_frame`: a wall of `template`'s id and fields, re-placed."""
    half = np.array([math.cos(yaw), math.sin(yaw)]) * (length / 2)
    a = (float(origin[0] - half[0]), float(origin[1] - half[1]), float(origin[2]))
    b = (float(origin[0] + half[0]), float(origin[1] + half[1]), float(origin[2]))
    return replace(template, a=a, b=b, height=float(height))


def wall_corners(wall: Wall) -> np.ndarray:
    """(4, 3): a, b, b raised by the height, a raised by the height.

    Both bottom corners stand at the wall's base (the lower of a_z and b_z), as its
    slab does; in the dataset a_z == b_z, so this is a and b themselves."""
    base = wall_base(wall)
    a = np.array([wall.a[0], wall.a[1], base], float)
    b = np.array([wall.b[0], wall.b[1], base], float)
    up = np.array([0.0, 0.0, wall.height])
    return np.stack([a, b, b + up, a + up])


def opening_corners(opening: Opening, wall: Wall | None) -> np.ndarray:
    """(4, 3): the opening's rectangle in its wall's plane (x-aligned without a wall)."""
    u = wall_vector(wall)[0] if wall is not None else np.array([1.0, 0.0])
    c = np.array(opening.position, float)
    du = np.array([u[0], u[1], 0.0]) * opening.width / 2
    dz = np.array([0.0, 0.0, opening.height / 2])
    return np.stack([c - du - dz, c + du - dz, c + du + dz, c - du + dz])


def opening_wall(opening: Opening, walls: dict[int, Wall]) -> Wall | None:
    """The wall an opening's frame follows: wall0, or wall1 where wall0 is missing."""
    return next((walls[i] for i in opening.wall_ids if i in walls), None)


def entity_corners(entity: Entity, walls: dict[int, Wall]) -> np.ndarray:
    """The 4 corners the metric compares; for openings, in their first wall's plane."""
    if isinstance(entity, Wall):
        return wall_corners(entity)
    if isinstance(entity, Opening):
        return opening_corners(entity, opening_wall(entity, walls))
    raise TypeError(f"{type(entity).__name__} has no 4-corner rectangle")


def bbox_corners(box: BBox) -> np.ndarray:
    """(8, 3) corners of an oriented box; `scale` is its full size."""
    sx, sy, sz = (s / 2 for s in box.scale)
    local = np.array([[x, y, z] for z in (-sz, sz) for y in (-sy, sy) for x in (-sx, sx)])
    c, s = math.cos(box.angle_z), math.sin(box.angle_z)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return local @ rot.T + np.array(box.position, float)


# ---------------------------------------------------------------------------------
# Openings and their walls


def offset_on_wall(point, wall: Wall) -> tuple[float, float]:
    """(s, d): distance along a→b from a, and signed distance to the left of the line."""
    u, _ = wall_vector(wall)
    p = np.array([point[0] - wall.a[0], point[1] - wall.a[1]])
    return float(p @ u), float(u[0] * p[1] - u[1] * p[0])


def plain_direction(wall: Wall) -> tuple[float, float, float]:
    """(ux, uy, length): `wall_vector` in plain floats, for loops over every pair of walls
    or openings, where numpy's per-call cost on 2-vectors would dominate."""
    dx, dy = wall.b[0] - wall.a[0], wall.b[1] - wall.a[1]
    length = math.hypot(dx, dy)
    return (dx / length, dy / length, length) if length > 0 else (1.0, 0.0, 0.0)


def plain_offset(point, wall: Wall) -> tuple[float, float, float]:
    """(along, across, the wall's length): `offset_on_wall` in plain floats
    (`plain_direction`), for loops over every opening-wall or wall-wall pair."""
    ux, uy, length = plain_direction(wall)
    px, py = point[0] - wall.a[0], point[1] - wall.a[1]
    return px * ux + py * uy, ux * py - uy * px, length


def _fits_on_wall(opening: Opening, wall: Wall, offset: float = MAX_OPENING_OFFSET) -> str | None:
    """None if the opening lies on the wall, else why not."""
    s, d, length = plain_offset(opening.position, wall)
    if length < MIN_WALL_LENGTH:
        return f"stands on wall {wall.id}, which has zero length"
    if abs(d) > offset:
        return f"lies {abs(d):.2f} m off wall {wall.id}"
    half = opening.width / 2
    if s - half < -ALONG_TOL or s + half > length + ALONG_TOL:
        return f"runs past the ends of wall {wall.id}"
    bottom, top = opening.position[2] - opening.height / 2, opening.position[2] + opening.height / 2
    base = wall_base(wall)
    if bottom < base - ALONG_TOL or top > base + wall.height + ALONG_TOL:
        return f"runs past the floor or top of wall {wall.id}"
    return None


def are_parallel(w0: Wall, w1: Wall, tol: float = PARALLEL_TOL) -> bool:
    u0, _ = wall_vector(w0)
    u1, _ = wall_vector(w1)
    return abs(u0[0] * u1[1] - u0[1] * u1[0]) <= math.sin(tol)


def check_openings(scene: Scene) -> list[LineError]:
    """Every opening names walls that exist, lies on them, and overlaps no other opening."""
    walls = scene.wall_by_id()
    errors: list[LineError] = []
    placed: dict[int, list[tuple[Opening, float, float, float, float]]] = {}
    for o in scene.openings:
        kind = "door" if isinstance(o, Door) else "window"
        if o.wall0_id not in walls:
            errors.append(LineError(o.line, f"{kind} {o.id}: wall0_id={o.wall0_id} is no wall of this script"))
            continue
        if o.wall1_id != -1 and o.wall1_id not in walls:
            errors.append(LineError(o.line, f"{kind} {o.id}: wall1_id={o.wall1_id} is no wall of this script"))
            continue
        if o.wall1_id == o.wall0_id:
            errors.append(LineError(o.line, f"{kind} {o.id}: wall0_id and wall1_id are the same wall"))
            continue
        if o.wall1_id != -1 and not are_parallel(walls[o.wall0_id], walls[o.wall1_id]):
            errors.append(LineError(o.line, f"{kind} {o.id}: walls {o.wall0_id} and {o.wall1_id} are not "
                                            "parallel, so no opening passes through both"))
            continue
        why = next((r for r in (_fits_on_wall(o, walls[i]) for i in o.wall_ids) if r), None)
        if why:
            errors.append(LineError(o.line, f"{kind} {o.id} {why}"))
            continue
        clash = None
        for wid in o.wall_ids:
            s, _ = offset_on_wall(o.position, walls[wid])
            lo, hi = s - o.width / 2, s + o.width / 2
            z0, z1 = o.position[2] - o.height / 2, o.position[2] + o.height / 2
            for other, olo, ohi, oz0, oz1 in placed.get(wid, []):
                if min(hi, ohi) - max(lo, olo) > 1e-3 and min(z1, oz1) - max(z0, oz0) > 1e-3:
                    clash = f"{kind} {o.id} overlaps opening {other.id} (line {other.line}) on wall {wid}"
                    break
            if clash:
                break
        if clash:
            errors.append(LineError(o.line, clash))
            continue
        for wid in o.wall_ids:
            s, _ = offset_on_wall(o.position, walls[wid])
            placed.setdefault(wid, []).append(
                (o, s - o.width / 2, s + o.width / 2, o.position[2] - o.height / 2, o.position[2] + o.height / 2))
    return errors


def nearest_walls(opening: Opening, walls: list[Wall], offset: float = MAX_OPENING_OFFSET) -> list[Wall]:
    """Walls the opening fits on, nearest first."""
    fits = [w for w in walls if _fits_on_wall(opening, w, offset) is None]
    return sorted(fits, key=lambda w: abs(plain_offset(opening.position, w)[1]))


def attach_opening(opening: Opening, walls: list[Wall], *, second_wall: bool | None = None) -> Opening | None:
    """The opening with wall ids that are right for where it is; None if no wall fits.

    Ids that already name a wall the opening lies on are kept. Otherwise the nearest
    wall becomes wall0. A door (or, with `second_wall=True`, a window) that has a
    parallel wall close behind its first one passes through both: wall1 is set too.
    """
    by_id = {w.id: w for w in walls}
    if second_wall is None:
        second_wall = isinstance(opening, Door)
    ok = lambda wid: wid in by_id and _fits_on_wall(opening, by_id[wid]) is None  # noqa: E731
    candidates = nearest_walls(opening, walls)
    wall0 = opening.wall0_id if ok(opening.wall0_id) else (candidates[0].id if candidates else None)
    if wall0 is None:
        return None
    if opening.wall1_id != wall0 and ok(opening.wall1_id) and are_parallel(by_id[opening.wall1_id], by_id[wall0]):
        wall1 = opening.wall1_id
    elif opening.wall1_id == -1 and not second_wall:
        wall1 = -1
    else:
        behind = [w for w in candidates if w.id != wall0 and are_parallel(w, by_id[wall0])]
        wall1 = behind[0].id if behind else -1
    return replace(opening, wall0_id=wall0, wall1_id=wall1)


def attach_openings(scene: Scene) -> tuple[Scene, list[Opening]]:
    """Re-attach every opening; returns the new scene and the openings no wall fits."""
    lost: list[Opening] = []
    kept: dict[type, list[Opening]] = {Door: [], Window: []}
    for o in scene.openings:
        attached = attach_opening(o, scene.walls)
        if attached is None:
            lost.append(o)
        else:
            kept[type(o)].append(attached)
    return Scene(walls=list(scene.walls), doors=kept[Door], windows=kept[Window], bboxes=list(scene.bboxes)), lost


# ---------------------------------------------------------------------------------
# Rooms


@dataclass
class Room:
    wall_ids: list[int]  # in walking order: wall_ids[i] runs between polygon[i] and polygon[i + 1]
    polygon: np.ndarray  # (n, 2) corners, counter-clockwise seen from above
    floor: float
    ceiling: float


def _corner_labels(points: np.ndarray, tol: float) -> np.ndarray:
    """One label per point; points closer than `tol` (also through a chain of such
    neighbours) share a label. A grid of `tol`-sized cells keeps this linear: only
    points in neighbouring cells are compared."""
    parent = list(range(len(points)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    cells: dict[tuple[int, int], list[int]] = {}
    keys = np.floor(points / tol).astype(np.int64) if tol > 0 else np.zeros((len(points), 2), np.int64)
    for i, (cx, cy) in enumerate(keys.tolist()):
        cells.setdefault((cx, cy), []).append(i)
    xy = points.tolist()
    for (cx, cy), members in cells.items():
        near = [j for dx in (-1, 0, 1) for dy in (-1, 0, 1) for j in cells.get((cx + dx, cy + dy), ())]
        for i in members:
            for j in near:
                if j > i and math.hypot(xy[i][0] - xy[j][0], xy[i][1] - xy[j][1]) <= tol:
                    parent[root(i)] = root(j)
    return np.array([root(i) for i in range(len(points))])


def find_rooms(walls: list[Wall], tol: float = CORNER_TOL) -> list[Room]:
    """Closed loops of walls whose ends meet: one per room. Open chains are no room.

    A corner is where exactly two walls end; a corner where three or more meet (a T)
    ends the loops through it. Walls may be written in either direction (a→b or b→a)."""
    n = len(walls)
    if n == 0:
        return []
    ends = np.array([[w.a[0], w.a[1]] for w in walls] + [[w.b[0], w.b[1]] for w in walls], float)
    corner = _corner_labels(ends, tol).tolist()  # corner[k]: wall k's a-end; corner[k + n]: its b-end
    sums: dict[int, list[float]] = {}  # a corner's place is the mean of the ends it joins
    for i, c in enumerate(corner):
        acc = sums.setdefault(c, [0.0, 0.0, 0])
        acc[0] += ends[i, 0]
        acc[1] += ends[i, 1]
        acc[2] += 1
    corner_xy = {c: np.array([x / k, y / k]) for c, (x, y, k) in sums.items()}
    edges_at: dict[int, list[int]] = {}
    for k in range(n):
        if corner[k] == corner[k + n]:
            continue  # a zero-length (or shorter than tol) wall joins nothing
        edges_at.setdefault(corner[k], []).append(k)
        edges_at.setdefault(corner[k + n], []).append(k)

    def other_end(k: int, node: int) -> int:
        return corner[k + n] if corner[k] == node else corner[k]

    rooms: list[Room] = []
    used: set[int] = set()
    for start in range(n):
        if start in used or corner[start] == corner[start + n]:
            continue
        # Walk from the wall's a-end through corners of exactly two walls until we are back.
        loop, node, wall, closed = [start], corner[start + n], start, False
        while len(edges_at[node]) == 2:
            wall = edges_at[node][0] if edges_at[node][1] == wall else edges_at[node][1]
            if wall == start:
                closed = True
                break
            loop.append(wall)
            node = other_end(wall, node)
        used.update(loop)
        if not closed or len(loop) < 3:
            continue
        points, node = [], corner[start]
        for k in loop:  # the corner where each wall of the walk begins
            points.append(corner_xy[node])
            node = other_end(k, node)
        polygon = np.array(points)
        area = _signed_area(polygon)
        if abs(area) < tol * tol:
            continue  # walls that go out and come back enclose nothing
        if area < 0:  # walk it the other way round: counter-clockwise, same pairing of walls and corners
            polygon = np.roll(polygon[::-1], 1, axis=0)
            loop = loop[::-1]
        members = [walls[k] for k in loop]
        rooms.append(Room(wall_ids=[w.id for w in members], polygon=polygon,
                          floor=min(wall_base(w) for w in members),
                          ceiling=max(wall_base(w) + w.height for w in members)))
    return rooms


def _signed_area(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def interior_sides(walls: list[Wall], rooms: list[Room]) -> dict[int, int]:
    """For each wall of a room: +1 if its room lies to the left of a→b, -1 if to the right.

    A room's polygon is counter-clockwise, so its inside is left of the walking
    direction; a wall written along the walk has its room on the left. This reads the
    side from the loop itself, never from a probe point that a wall whose ends sit a
    few centimetres off their corners could put on the wrong side."""
    by_id = {w.id: w for w in walls}
    sides: dict[int, int] = {}
    for room in rooms:
        count = len(room.wall_ids)
        for i, wid in enumerate(room.wall_ids):
            w = by_id[wid]
            walk = room.polygon[(i + 1) % count] - room.polygon[i]
            along = (w.b[0] - w.a[0]) * walk[0] + (w.b[1] - w.a[1]) * walk[1]
            sides[wid] = 1 if along > 0 else -1
    return sides


# ---------------------------------------------------------------------------------
# Solids: what the Blender layer turns into meshes (all in the entity's own frame)

BOX_FACES = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]


def box(x0: float, x1: float, y0: float, y1: float, z0: float, z1: float) -> np.ndarray:
    """(8, 3) vertices of an axis-aligned box, in the order BOX_FACES expects (outward normals)."""
    return np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                     [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], float)


def wall_extents(walls: list[Wall], thickness: float) -> dict[int, tuple[float, float]]:
    """For each wall, the (y0, y1) of its slab across its frame.

    A room's wall grows outwards from its line (the line is the room's inner face, as
    in the dataset). Where another room's wall stands closer behind it than twice the
    thickness, each takes half the gap less a millimetre, so neighbours never intersect.
    A wall of no room is centred on its line.
    """
    rooms = find_rooms(walls)
    sides = interior_sides(walls, rooms)
    extents: dict[int, tuple[float, float]] = {}
    inner = [w for w in walls if w.id in sides]
    for w in walls:
        if w.id not in sides:
            extents[w.id] = (-thickness / 2, thickness / 2)
    if not inner:
        return extents
    # Every pair of room walls at once, in numpy, a block of rows at a time (a Python
    # loop over pairs takes seconds for a thousand walls).
    a = np.array([w.a[:2] for w in inner], float)
    b = np.array([w.b[:2] for w in inner], float)
    length = np.hypot(*(b - a).T)
    u = (b - a) / np.maximum(length, 1e-12)[:, None]
    side = np.array([sides[w.id] for w in inner], float)
    depth = np.full(len(inner), float(thickness))
    block = max(1, 1_000_000 // len(inner))
    for i0 in range(0, len(inner), block):
        rows = slice(i0, i0 + block)
        ui, ai = u[rows, None, :], a[rows, None, :]
        pa, pb = a[None] - ai, b[None] - ai  # others' ends, relative to this wall's a
        sa, sb = (pa * ui).sum(-1), (pb * ui).sum(-1)
        da = ui[..., 0] * pa[..., 1] - ui[..., 1] * pa[..., 0]
        db = ui[..., 0] * pb[..., 1] - ui[..., 1] * pb[..., 0]
        parallel = np.abs(ui[..., 0] * u[None, :, 1] - ui[..., 1] * u[None, :, 0]) <= math.sin(PARALLEL_TOL)
        gap = -side[rows, None] * (da + db) / 2  # positive when the other wall lies outside this room
        overlap = np.minimum(np.maximum(sa, sb), length[rows, None]) - np.maximum(np.minimum(sa, sb), 0.0)
        close = parallel & (gap > 0) & (gap < 2 * thickness) & (overlap > 0)
        close[np.arange(close.shape[0]), np.arange(i0, i0 + close.shape[0])] = False  # not itself
        shared = np.where(close, gap / 2 - 0.001, np.inf).min(axis=1)
        depth[rows] = np.minimum(depth[rows], shared)
    for w, d, sd in zip(inner, np.maximum(depth, 0.001).tolist(), side.tolist()):
        extents[w.id] = (0.0, d) if sd < 0 else (-d, 0.0)
    return extents


def _outer_offset(extent: tuple[float, float]) -> float:
    """The y of a room wall's outer face in its frame: the extent's side away from the line."""
    return extent[1] if abs(extent[1]) >= abs(extent[0]) else extent[0]


def wall_joints(walls: list[Wall], extents: dict[int, tuple[float, float]]) -> dict[int, tuple[float, float]]:
    """For each wall of a room, where its slab's outer face ends: (x at the a-end, x at
    the b-end) in the wall's frame, for `wall_solid`'s `outer_ends`.

    Neighbouring walls of a room meet in a mitre: each outer face runs on to where it
    meets the outer face of the wall before or after it in the room's loop, so the two
    slabs share the mitre face from the inner corner to that point. That fills the
    outside corner (no notch) and, at a reflex corner, pulls the outer face back (no
    overlap). Where neighbours are nearly parallel, or the corner is so sharp that the
    mitre would reach far out (MITRE_LIMIT), or the wall is too short for its two
    mitres, the wall keeps its plain end there. Walls of no room are not in the result.
    """
    by_id = {w.id: w for w in walls}
    rooms = find_rooms(walls)
    sides = interior_sides(walls, rooms)

    def outer_line(w: Wall) -> tuple[np.ndarray, np.ndarray, float]:
        u, _ = wall_vector(w)
        offset = _outer_offset(extents[w.id])
        normal = np.array([-u[1], u[0]])
        return np.array(w.a[:2], float) + normal * offset, u, abs(offset)

    def meet(w: Wall, other: Wall, at_b: bool) -> float:
        """x (in w's frame) where w's outer line meets other's; the plain end if it does not."""
        _, length = wall_vector(w)
        plain = length / 2 if at_b else -length / 2
        p, u, depth = outer_line(w)
        q, v, other_depth = outer_line(other)
        cross = u[0] * v[1] - u[1] * v[0]
        if abs(cross) <= math.sin(PARALLEL_TOL):
            return plain
        d = q - p
        t = (d[0] * v[1] - d[1] * v[0]) / cross  # along w from its outer line's a-end
        end = np.array(w.b[:2] if at_b else w.a[:2], float)
        if np.hypot(*(p + t * u - end)) > MITRE_LIMIT * max(depth, other_depth):
            return plain
        return float(t - length / 2)

    joints: dict[int, tuple[float, float]] = {}
    for room in rooms:
        ids, count = room.wall_ids, len(room.wall_ids)
        for i, wid in enumerate(ids):
            w = by_id[wid]
            before, after = by_id[ids[i - 1]], by_id[ids[(i + 1) % count]]
            # The walk meets `before` at the wall's a-end when the wall runs along the walk.
            at_a, at_b = (before, after) if sides[wid] > 0 else (after, before)
            x_a, x_b = meet(w, at_a, False), meet(w, at_b, True)
            if x_a >= x_b:  # too short for both mitres: the outer face would turn inside out
                _, length = wall_vector(w)
                x_a, x_b = -length / 2, length / 2
            joints[wid] = (x_a, x_b)
    return joints


def wall_solid(wall: Wall, extent: tuple[float, float],
               outer_ends: tuple[float, float] | None = None) -> np.ndarray:
    """(8, 3) slab vertices in the wall's frame, in `box`'s order (so BOX_FACES fits).

    The face on the wall's line spans a→b. Without `outer_ends` (a wall of no room)
    the slab is a box; with them (from `wall_joints`) the outer face spans
    outer_ends[0]..outer_ends[1] instead, the mitred prism of a room's wall."""
    _, length = wall_vector(wall)
    solid = box(-length / 2, length / 2, extent[0], extent[1], 0.0, wall.height)
    if outer_ends is not None:
        outer = _outer_offset(extent)
        # box's vertices 0, 1, 4, 5 lie at y0 and 2, 3, 6, 7 at y1 (x0 at 0, 3, 4, 7).
        on_outer = [0, 1, 4, 5] if outer == extent[0] else [2, 3, 6, 7]
        for k in on_outer:
            solid[k, 0] = outer_ends[0] if k in (0, 3, 4, 7) else outer_ends[1]
    return solid


def cutter_solid(opening: Opening, walls: dict[int, Wall], extents: dict[int, tuple[float, float]]) -> np.ndarray:
    """(8, 3) cutter vertices in the opening's frame: the opening's rectangle, deep
    enough to pass through the slabs of all its walls with CUTTER_MARGIN to spare, and
    reaching past a wall's floor or top where the opening touches them, so that no
    cutter face is coplanar with a wall face. The hole it cuts is exactly the opening."""
    hw, hh = opening.width / 2, opening.height / 2
    own = [walls[i] for i in opening.wall_ids if i in walls]
    if not own:
        return box(-hw, hw, -0.1, 0.1, -hh, hh)
    first = own[0]
    u, _ = wall_vector(first)
    _, d_centre = offset_on_wall(opening.position, first)
    ys, z0, z1 = [], -hh, hh
    for w in own:
        y0, y1 = extents.get(w.id, (-0.05, 0.05))
        _, d_line = offset_on_wall(w.a, first) if w is not first else (0.0, 0.0)
        flip = 1.0 if float(np.dot(wall_vector(w)[0], u)) >= 0 else -1.0
        ys += [d_line + flip * y0 - d_centre, d_line + flip * y1 - d_centre]
        base = wall_base(w)
        if opening.position[2] - hh <= base + CUTTER_MARGIN:
            z0 = min(z0, base - opening.position[2] - CUTTER_MARGIN)
        if opening.position[2] + hh >= base + w.height - CUTTER_MARGIN:
            z1 = max(z1, base + w.height - opening.position[2] + CUTTER_MARGIN)
    return box(-hw, hw, min(ys) - CUTTER_MARGIN, max(ys) + CUTTER_MARGIN, z0, z1)


def opening_yaw(opening: Opening, walls: dict[int, Wall]) -> float:
    """The yaw of the opening's frame: its first existing wall's (0 without one)."""
    wall = opening_wall(opening, walls)
    return wall_yaw(wall) if wall is not None else 0.0


def bbox_solid(box_entity: BBox) -> np.ndarray:
    """(8, 3) vertices in the box's frame (origin at its centre, yaw angle_z)."""
    sx, sy, sz = (s / 2 for s in box_entity.scale)
    return box(-sx, sx, -sy, sy, -sz, sz)


# ---------------------------------------------------------------------------------
# Rigid transforms of whole scenes (canonical frame ↔ scan frame)


def yaw_translation(yaw: float, translation=(0.0, 0.0, 0.0)) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    m[:3, 3] = translation
    return m


def transform_scene(scene: Scene, matrix: np.ndarray) -> Scene:
    """Apply a rigid 4×4 transform (rotation about z + translation; z stays up)."""
    m = np.asarray(matrix, float)
    if m.shape != (4, 4):
        raise ValueError(f"a scene transform is a 4×4 matrix, got shape {m.shape}")
    yaw = math.atan2(m[1, 0], m[0, 0])
    # Walls stand upright and boxes turn only about z: any other matrix would bend them.
    if not np.allclose(m[:3, :3], yaw_translation(yaw)[:3, :3], atol=1e-6) or not np.allclose(m[3], [0, 0, 0, 1]):
        raise ValueError("a scene transform may only rotate about z and translate")

    def move(p):
        q = m[:3, :3] @ np.asarray(p, float) + m[:3, 3]
        return (float(q[0]), float(q[1]), float(q[2]))

    return Scene(
        walls=[replace(w, a=move(w.a), b=move(w.b)) for w in scene.walls],
        doors=[replace(d, position=move(d.position)) for d in scene.doors],
        windows=[replace(o, position=move(o.position)) for o in scene.windows],
        bboxes=[replace(b, position=move(b.position), angle_z=b.angle_z + yaw) for b in scene.bboxes],
    )
