"""Procedural floor plans: rooms, their walls, doors, windows and furniture.

How a plan is made, in the canonical frame (z up, floor at z = 0, main walls on x/y):
1. A footprint of one rectangle, or two for an L or a T, is cut into rooms by
   guillotine splits (sometimes leaving a corridor strip); two neighbours may merge
   into one L/T-shaped room. These rectangles live on the walls' *centre lines*.
2. Some exterior corners are chamfered, and now and then the whole plan is sheared,
   so that not every corner is 90°.
3. Each room's centre-line polygon is moved inwards by half the wall thickness: the
   result is the room's inner face, which is what the dataset's walls describe. Two
   neighbouring rooms therefore have two parallel walls one thickness apart.
4. Doors go where two rooms share enough wall (a spanning tree, so every room can be
   reached, plus a few more), one or two to the outside; windows on exterior walls.

Every wall is written a→b in walking order (counter-clockwise seen from above) and
consecutive walls of a room share their endpoint tuple exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..geometry import offset_on_wall
from ..language import BBOX_ID_BASE, DOOR_ID_BASE, WINDOW_ID_BASE, BBox, Door, Scene, Wall, Window

MIN_ROOM_SIDE = 1.6  # m: narrower than this is a cupboard, not a room
CORRIDOR_WIDTH = (1.0, 1.6)
CORNER_CLEARANCE = 0.15  # m: openings keep this far from a wall's ends
OPENING_GAP = 0.12  # m: and this far from each other

# class → (width range, depth range, height range): sizes of real furniture, metres
FURNITURE = {
    "bed": ((1.4, 2.0), (1.9, 2.2), (0.4, 0.65)),
    "sofa": ((1.6, 2.6), (0.8, 1.0), (0.7, 0.95)),
    "table": ((0.8, 1.8), (0.7, 1.0), (0.7, 0.78)),
    "chair": ((0.4, 0.55), (0.4, 0.55), (0.8, 1.0)),
    "wardrobe": ((0.8, 2.4), (0.55, 0.65), (1.8, 2.4)),
    "shelf": ((0.6, 1.8), (0.25, 0.45), (0.8, 2.2)),
    "desk": ((1.0, 1.6), (0.55, 0.8), (0.72, 0.78)),
    "cabinet": ((0.4, 1.2), (0.4, 0.6), (0.5, 1.2)),
    "counter": ((1.5, 3.5), (0.6, 0.65), (0.85, 0.95)),
    "fridge": ((0.6, 0.75), (0.6, 0.75), (1.5, 2.0)),
    "tv_stand": ((1.0, 2.0), (0.35, 0.5), (0.4, 0.6)),
    "plant": ((0.3, 0.6), (0.3, 0.6), (0.5, 1.8)),
}
AGAINST_WALL = {"bed", "sofa", "wardrobe", "shelf", "desk", "cabinet", "counter", "fridge", "tv_stand"}


@dataclass
class RoomPlan:
    polygon: np.ndarray  # (n, 2) inner-face corners, counter-clockwise
    height: float
    wall_ids: list[int]  # wall k runs from polygon[k] to polygon[k+1]


@dataclass
class Layout:
    """What a scan needs beyond the script: rooms, wall depths and the furniture."""

    scene: Scene  # walls, doors, windows (and the boxes when asked for)
    rooms: list[RoomPlan]
    thickness: float  # m between neighbouring rooms' walls
    outer_depth: float  # m: how deep the exterior walls are, for window reveals
    boxes: list[BBox] = field(default_factory=list)  # furniture, in the script or not
    room_of_wall: dict[int, int] = field(default_factory=dict)
    room_of_box: list[int] = field(default_factory=list)


class _Retry(Exception):
    """This draw of the plan came out degenerate; draw again."""


# ---------------------------------------------------------------------------------
# 1. Rectangles → room polygons on the centre lines


def _split(rects: list[tuple], rng, target: int) -> list[tuple]:
    """Guillotine-split rectangles (x0, y0, x1, y1) until there are `target` of them."""
    rects = list(rects)
    failures = 0
    while len(rects) < target and failures < 20:
        areas = np.array([(r[2] - r[0]) * (r[3] - r[1]) for r in rects])
        i = int(rng.choice(len(rects), p=areas**2 / (areas**2).sum()))  # big rooms split first
        x0, y0, x1, y1 = rects[i]
        along_x = (x1 - x0) > (y1 - y0) if rng.random() < 0.85 else (x1 - x0) <= (y1 - y0)
        lo, hi = (x0, x1) if along_x else (y0, y1)
        span = hi - lo
        corridor = target - len(rects) >= 2 and span > 3 * MIN_ROOM_SIDE + 1.2 and rng.random() < 0.25
        width = rng.uniform(*CORRIDOR_WIDTH) if corridor else 0.0
        cut = lo + rng.uniform(0.3, 0.7) * (span - width)
        parts = [(lo, cut), (cut, cut + width), (cut + width, hi)] if corridor else [(lo, cut), (cut, hi)]
        if any(b - a < MIN_ROOM_SIDE for k, (a, b) in enumerate(parts) if not (corridor and k == 1)):
            failures += 1
            continue
        new = [(a, y0, b, y1) if along_x else (x0, a, x1, b) for a, b in parts]
        rects[i:i + 1] = new
    return rects


def _footprint(rng, n_rooms: int) -> list[tuple]:
    """One or two rectangles: a plain, an L-shaped or a T-shaped home."""
    area = sum(float(np.exp(rng.uniform(np.log(6.0), np.log(28.0)))) for _ in range(n_rooms))
    if n_rooms == 1:
        area = float(rng.uniform(9.0, 40.0))
    shape = rng.choice(["rect", "L", "T"], p=[0.45, 0.35, 0.2] if n_rooms > 1 else [0.7, 0.25, 0.05])
    main = area if shape == "rect" else area * rng.uniform(0.55, 0.8)
    aspect = rng.uniform(1.0, 2.2)
    w = math.sqrt(main * aspect)
    h = main / w
    rects = [(0.0, 0.0, w, h)]
    if shape != "rect":
        bw = w * rng.uniform(0.35, 0.7)
        bh = max((area - main) / bw, 2.0)
        x0 = rng.choice([0.0, w - bw]) if shape == "L" else (w - bw) * rng.uniform(0.25, 0.75)
        rects.append((x0, h, x0 + bw, h + bh))
    return rects


def _cells_polygon(rects: list[tuple]) -> np.ndarray:
    """The outline (counter-clockwise, collinear points removed) of a union of
    rectangles that is simply connected, traced along the grid of their edges."""
    xs = sorted({v for r in rects for v in (r[0], r[2])})
    ys = sorted({v for r in rects for v in (r[1], r[3])})
    ix, iy = {v: k for k, v in enumerate(xs)}, {v: k for k, v in enumerate(ys)}
    filled = np.zeros((len(xs) + 1, len(ys) + 1), bool)  # padded by one empty cell on the high side
    for x0, y0, x1, y1 in rects:
        filled[ix[x0]:ix[x1], iy[y0]:iy[y1]] = True
    nxt = {}  # directed boundary edges, interior on the left
    for i, j in zip(*np.nonzero(filled)):
        if j == 0 or not filled[i, j - 1]:
            nxt[(i, j)] = (i + 1, j)
        if not filled[i + 1, j]:
            nxt[(i + 1, j)] = (i + 1, j + 1)
        if not filled[i, j + 1]:
            nxt[(i + 1, j + 1)] = (i, j + 1)
        if i == 0 or not filled[i - 1, j]:
            nxt[(i, j + 1)] = (i, j)
    start = min(nxt)
    loop, node = [start], nxt[start]
    while node != start:
        loop.append(node)
        node = nxt[node]
    if len(loop) != len(nxt):
        raise _Retry()  # the union was not one simple outline
    pts = np.array([(xs[i], ys[j]) for i, j in loop], float)
    return _drop_collinear(pts)


def _drop_collinear(pts: np.ndarray) -> np.ndarray:
    prev, nxt = np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0)
    cross = (pts[:, 0] - prev[:, 0]) * (nxt[:, 1] - pts[:, 1]) - (pts[:, 1] - prev[:, 1]) * (nxt[:, 0] - pts[:, 0])
    return pts[np.abs(cross) > 1e-9]


def _merge_one_pair(rooms: list[list[tuple]], rng) -> list[list[tuple]]:
    """Join two rooms that share a stretch of wall into one L- or T-shaped room."""
    pairs = []
    for i in range(len(rooms)):
        for j in range(i + 1, len(rooms)):
            a, b = rooms[i][0], rooms[j][0]
            touch_x = (abs(a[2] - b[0]) < 1e-9 or abs(b[2] - a[0]) < 1e-9) and min(a[3], b[3]) - max(a[1], b[1]) > 1.0
            touch_y = (abs(a[3] - b[1]) < 1e-9 or abs(b[3] - a[1]) < 1e-9) and min(a[2], b[2]) - max(a[0], b[0]) > 1.0
            same = (touch_x and abs(a[1] - b[1]) < 1e-9 and abs(a[3] - b[3]) < 1e-9) or \
                   (touch_y and abs(a[0] - b[0]) < 1e-9 and abs(a[2] - b[2]) < 1e-9)
            if (touch_x or touch_y) and not same:  # an equal side would give a plain rectangle
                pairs.append((i, j))
    if not pairs:
        return rooms
    i, j = pairs[int(rng.integers(len(pairs)))]
    merged = rooms[i] + rooms[j]
    return [r for k, r in enumerate(rooms) if k not in (i, j)] + [merged]


# ---------------------------------------------------------------------------------
# 2. Shared stretches of wall between the rooms' centre-line polygons


def _edges(poly: np.ndarray):
    for k in range(len(poly)):
        p, q = poly[k], poly[(k + 1) % len(poly)]
        d = q - p
        length = float(np.hypot(*d))
        yield k, p, d / length, length


def shared_stretches(polys: list[np.ndarray]) -> dict[tuple[int, int], list[tuple[float, float, int, int]]]:
    """(room, edge) → [(s0, s1, other room, other edge)]: where the edge runs along
    another room's edge (s measured from the edge's start)."""
    out: dict[tuple[int, int], list] = {}
    edges = [(r, k, p, u, length) for r, poly in enumerate(polys) for k, p, u, length in _edges(poly)]
    for r, k, p, u, length in edges:
        for r2, k2, p2, u2, length2 in edges:
            if r2 == r or float(u @ u2) > -0.999999:
                continue
            off = p2 - p
            if abs(u[0] * off[1] - u[1] * off[0]) > 1e-6:
                continue  # parallel but not on one line
            s_a, s_b = float(off @ u), float((p2 + u2 * length2 - p) @ u)
            s0, s1 = max(0.0, min(s_a, s_b)), min(length, max(s_a, s_b))
            if s1 - s0 > 1e-6:
                out.setdefault((r, k), []).append((s0, s1, r2, k2))
    return out


def exterior_stretches(length: float, shared: list[tuple]) -> list[tuple[float, float]]:
    """The parts of [0, length] that no shared stretch covers."""
    free, at = [], 0.0
    for s0, s1, *_ in sorted(shared):
        if s0 > at + 1e-6:
            free.append((at, s0))
        at = max(at, s1)
    if length > at + 1e-6:
        free.append((at, length))
    return free


def _chamfer(polys: list[np.ndarray], rng, chance: float) -> list[np.ndarray]:
    """Cut some convex exterior corners diagonally (non-90° corners, bay walls)."""
    shared = shared_stretches(polys)
    out = []
    for r, poly in enumerate(polys):
        pts = [poly[k] for k in range(len(poly))]
        n = len(poly)
        new = []
        for k in range(n):
            prev_k = (k - 1) % n
            a, v, b = poly[prev_k], poly[k], poly[(k + 1) % n]
            d_in, d_out = v - a, b - v
            len_in, len_out = float(np.hypot(*d_in)), float(np.hypot(*d_out))
            convex = d_in[0] * d_out[1] - d_in[1] * d_out[0] > 0
            c_in, c_out = rng.uniform(0.4, 1.6), rng.uniform(0.4, 1.6)
            free_in = all(s1 < len_in - c_in - 0.3 for s0, s1, *_ in shared.get((r, prev_k), []))
            free_out = all(s0 > c_out + 0.3 for s0, s1, *_ in shared.get((r, k), []))
            if (convex and free_in and free_out and c_in < 0.4 * len_in and c_out < 0.4 * len_out
                    and rng.random() < chance):
                new += [v - d_in / len_in * c_in, v + d_out / len_out * c_out]
            else:
                new.append(v)
        out.append(np.array(new) if len(new) != len(pts) else poly)
    return out


def _inset(poly: np.ndarray, delta: float) -> np.ndarray:
    """Move every edge of a counter-clockwise polygon inwards by `delta`."""
    n = len(poly)
    normals, offsets = [], []
    for _, p, u, length in _edges(poly):
        nrm = np.array([-u[1], u[0]])
        normals.append(nrm)
        offsets.append(float(nrm @ p) + delta)
    out = []
    for k in range(n):
        m = np.array([normals[k - 1], normals[k]])
        out.append(np.linalg.solve(m, [offsets[k - 1], offsets[k]]))
    out = np.array(out)
    for (_, _, u, _), (_, _, u2, length2) in zip(_edges(poly), _edges(out)):
        if length2 < 0.3 or float(u @ u2) < 0.99:
            raise _Retry()  # an edge collapsed or flipped
    return out


# ---------------------------------------------------------------------------------
# 3. Openings on walls


class _WallSlots:
    """The stretches of each wall already taken by an opening (in the wall's own s)."""

    def __init__(self, walls: dict[int, Wall]):
        self.walls = walls
        self.taken: dict[int, list[tuple[float, float]]] = {}

    def free(self, wall_ids, centre, width) -> bool:
        for wid in wall_ids:
            s, _ = offset_on_wall(centre, self.walls[wid])
            length = float(np.hypot(self.walls[wid].b[0] - self.walls[wid].a[0], self.walls[wid].b[1] - self.walls[wid].a[1]))
            lo, hi = s - width / 2, s + width / 2
            if lo < CORNER_CLEARANCE or hi > length - CORNER_CLEARANCE:
                return False
            if any(min(hi, b) - max(lo, a) > -OPENING_GAP for a, b in self.taken.get(wid, [])):
                return False
        return True

    def take(self, wall_ids, centre, width):
        for wid in wall_ids:
            s, _ = offset_on_wall(centre, self.walls[wid])
            self.taken.setdefault(wid, []).append((s - width / 2, s + width / 2))


def _rounded(p) -> tuple[float, float, float]:
    return (round(float(p[0]), 4), round(float(p[1]), 4), round(float(p[2]), 4))


def _try_layout(rng, difficulty: str) -> Layout:
    hard = difficulty == "hard"
    n_rooms = int(rng.choice(np.arange(1, 9), p=np.array([1.0, 1.4, 1.6, 1.6, 1.4, 1.1, 0.9, 0.8]) / 9.8))
    rects = _footprint(rng, n_rooms)
    merge = n_rooms >= 3 and rng.random() < 0.3
    target = n_rooms + (1 if merge else 0)
    # Share the rooms between the footprint's rectangles by area.
    if len(rects) == 1 or target == 1:
        rooms = [[r] for r in _split(rects[:1], rng, target)] if len(rects) == 1 else [rects]
    else:
        areas = [(r[2] - r[0]) * (r[3] - r[1]) for r in rects]
        k_second = int(np.clip(round(target * areas[1] / sum(areas)), 1, target - 1))
        rooms = [[r] for r in _split(rects[:1], rng, target - k_second) + _split(rects[1:], rng, k_second)]
    if merge:
        rooms = _merge_one_pair(rooms, rng)
    polys = [_cells_polygon(r) for r in rooms]

    # Not every corner is square: chamfers on some outside corners, and sometimes a shear.
    polys = _chamfer(polys, rng, chance=rng.choice([0.0, 0.15, 0.4], p=[0.6, 0.3, 0.1] if not hard else [0.3, 0.4, 0.3]))
    if rng.random() < (0.25 if hard else 0.08):
        k = rng.uniform(0.05, 0.35) * rng.choice([-1, 1])
        shear = np.array([[1.0, 0.0], [k, 1.0]]) if rng.random() < 0.5 else np.array([[1.0, k], [0.0, 1.0]])
        polys = [p @ shear for p in polys]
    # Random quarter turn / mirror, so that L and T wings point anywhere.
    turn = int(rng.integers(4))
    rot = np.linalg.matrix_power(np.array([[0.0, -1.0], [1.0, 0.0]]), turn)
    polys = [p @ rot.T for p in polys]
    centre = np.concatenate(polys).mean(axis=0)
    polys = [p - centre for p in polys]

    thickness = round(float(rng.uniform(0.1, 0.25)), 3)
    inner = [np.round(_inset(p, thickness / 2), 4) for p in polys]
    base_height = float(rng.uniform(2.3, 3.5))
    heights = [round(float(np.clip(base_height + (rng.uniform(-0.3, 0.3) if rng.random() < 0.15 else 0.0), 2.3, 3.5)), 3)
               for _ in inner]

    walls: list[Wall] = []
    plans: list[RoomPlan] = []
    room_of_wall: dict[int, int] = {}
    for r, (poly, h) in enumerate(zip(inner, heights)):
        corners = [(float(x), float(y), 0.0) for x, y in poly]
        ids = []
        for k in range(len(corners)):
            wid = len(walls)
            walls.append(Wall(id=wid, a=corners[k], b=corners[(k + 1) % len(corners)], height=h, thickness=0.0))
            ids.append(wid)
            room_of_wall[wid] = r
        plans.append(RoomPlan(polygon=poly, height=h, wall_ids=ids))
    by_id = {w.id: w for w in walls}
    slots = _WallSlots(by_id)
    shared = shared_stretches(polys)

    doors: list[Door] = []

    def add_door(wall_ids, point_at, lo, hi, height_cap):
        for _ in range(8):
            width = rng.uniform(1.2, 1.8) if rng.random() < 0.1 else rng.uniform(0.7, 1.0)
            if hi - lo < width:
                continue
            s = rng.uniform(lo + width / 2, hi - width / 2)
            centre = point_at(s)
            if not slots.free(wall_ids, centre, width):
                continue
            h = round(float(min(rng.uniform(1.95, 2.25), height_cap - 0.08)), 3)
            slots.take(wall_ids, centre, width)
            doors.append(Door(id=DOOR_ID_BASE + len(doors), wall0_id=wall_ids[0],
                              wall1_id=wall_ids[1] if len(wall_ids) > 1 else -1,
                              position=_rounded((centre[0], centre[1], h / 2)), width=round(float(width), 3), height=h))
            return True
        return False

    # Doors between rooms: a random spanning tree of the neighbour graph, plus extras.
    links = {}
    for (r, k), stretches in shared.items():
        for s0, s1, r2, k2 in stretches:
            if r < r2 and s1 - s0 > 0.9 + 2 * CORNER_CLEARANCE + thickness:
                links.setdefault((r, r2), []).append((k, s0, s1, k2))
    order = list(links)
    rng.shuffle(order)
    reached = {0}
    tree, extra = [], []
    for _ in range(len(plans)):
        for pair in order:
            if (pair[0] in reached) != (pair[1] in reached) and pair not in tree:
                tree.append(pair)
                reached.update(pair)
    extra = [p for p in order if p not in tree and rng.random() < 0.25]
    for r, r2 in tree + extra:
        k, s0, s1, k2 = links[(r, r2)][int(rng.integers(len(links[(r, r2)])))]
        _, p, u, _ = list(_edges(polys[r]))[k]
        wa, wb = by_id[plans[r].wall_ids[k]], by_id[plans[r2].wall_ids[k2]]
        add_door([wa.id, wb.id], lambda s, p=p, u=u: p + u * s, s0, s1, min(wa.height, wb.height))

    # Exterior stretches take the front door(s) and the windows.
    outside = []
    for r, poly in enumerate(polys):
        for k, p, u, length in _edges(poly):
            for s0, s1 in exterior_stretches(length, shared.get((r, k), [])):
                nrm = np.array([-u[1], u[0]])
                outside.append((r, k, s0, s1, lambda s, p=p, u=u, nrm=nrm: p + u * s + nrm * thickness / 2))
    n_front = int(rng.choice([0, 1, 2], p=[0.1, 0.8, 0.1]))
    for idx in rng.permutation(len(outside))[:n_front * 3]:
        if n_front <= 0:
            break
        r, k, s0, s1, at = outside[idx]
        wall = by_id[plans[r].wall_ids[k]]
        n_front -= add_door([wall.id], at, s0, s1, wall.height)

    windows: list[Window] = []
    window_rate = rng.uniform(0.3, 1.0)
    for r, k, s0, s1, at in outside:
        wall = by_id[plans[r].wall_ids[k]]
        for _ in range(int(rng.integers(1, 4))):
            if rng.random() > window_rate:
                continue
            width = float(np.exp(rng.uniform(np.log(0.4), np.log(2.8))))
            if s1 - s0 < width + 0.2:
                continue
            s = rng.uniform(s0 + width / 2, s1 - width / 2)
            centre = at(s)
            if not slots.free([wall.id], centre, width):
                continue
            sill = 0.0 if rng.random() < 0.08 else rng.uniform(0.2, 1.5)
            top = wall.height - rng.uniform(0.05, 0.6)
            if top - sill < 0.3:
                continue
            height = round(float(rng.uniform(0.3, top - sill) if rng.random() < 0.3 else top - sill), 3)
            sill = round(float(sill), 3)
            slots.take([wall.id], centre, width)
            windows.append(Window(id=WINDOW_ID_BASE + len(windows), wall0_id=wall.id, wall1_id=-1,
                                  position=_rounded((centre[0], centre[1], sill + height / 2)),
                                  width=round(width, 3), height=height))

    layout = Layout(scene=Scene(walls=walls, doors=doors, windows=windows), rooms=plans, thickness=thickness,
                    outer_depth=float(rng.uniform(0.12, 0.4)), room_of_wall=room_of_wall)
    _furnish(layout, rng, hard)
    return layout


# ---------------------------------------------------------------------------------
# 4. Furniture


def _inside(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Point-in-polygon (even-odd) for many points."""
    x, y = poly[:, 0], poly[:, 1]
    x2, y2 = np.concatenate((x[1:], x[:1])), np.concatenate((y[1:], y[:1]))  # np.roll(·, -1), cheaper
    px, py = pts[:, :1], pts[:, 1:2]
    crosses = (y > py) != (y2 > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = x + (py - y) * (x2 - x) / (y2 - y)
    return (np.count_nonzero(crosses & (px < xs), axis=1) % 2).astype(bool)


def footprint(box: BBox) -> np.ndarray:
    """(4, 2) corners of a box seen from above."""
    c, s = math.cos(box.angle_z), math.sin(box.angle_z)
    hx, hy = box.scale[0] / 2, box.scale[1] / 2
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return local @ np.array([[c, s], [-s, c]]) + np.array(box.position[:2])


def _overlap(p: np.ndarray, q: np.ndarray) -> bool:
    """Separating-axis test of two convex quads."""
    for poly in (p, q):
        for k in range(4):
            e = poly[(k + 1) % 4] - poly[k]
            axis = np.array([-e[1], e[0]])
            a, b = p @ axis, q @ axis
            if a.max() < b.min() or b.max() < a.min():
                return False
    return True


def _furnish(layout: Layout, rng, hard: bool) -> None:
    scene = layout.scene
    by_id = scene.wall_by_id()
    keep_clear = []  # door swing areas as quads
    for d in scene.doors:
        for wid in d.wall_ids:
            w = by_id[wid]
            u = np.array([w.b[0] - w.a[0], w.b[1] - w.a[1]]) / math.dist(w.a[:2], w.b[:2])
            n = np.array([-u[1], u[0]])
            c = np.array(d.position[:2])
            half = d.width / 2 + 0.1
            keep_clear.append(np.array([c - u * half - n * 1.1, c + u * half - n * 1.1,
                                        c + u * half + n * 1.1, c - u * half + n * 1.1]))
    classes = list(FURNITURE)
    for r, room in enumerate(layout.rooms):
        area = abs(0.5 * float(np.dot(room.polygon[:, 0], np.roll(room.polygon[:, 1], -1))
                               - np.dot(room.polygon[:, 1], np.roll(room.polygon[:, 0], -1))))
        want = int(rng.poisson(area / (3.0 if hard else 6.0)))
        placed: list[np.ndarray] = []
        for _ in range(want * 4):
            if sum(1 for k in layout.room_of_box if k == r) >= want:
                break
            cls = classes[int(rng.integers(len(classes)))]
            (w0, w1), (d0, d1), (h0, h1) = FURNITURE[cls]
            sx, sy, sz = rng.uniform(w0, w1), rng.uniform(d0, d1), rng.uniform(h0, h1)
            sz = min(sz, room.height - 0.1)
            if cls in AGAINST_WALL or rng.random() < 0.3:
                wid = room.wall_ids[int(rng.integers(len(room.wall_ids)))]
                w = by_id[wid]
                length = math.dist(w.a[:2], w.b[:2])
                if length < sx + 0.1:
                    continue
                u = np.array([w.b[0] - w.a[0], w.b[1] - w.a[1]]) / length
                n = np.array([-u[1], u[0]])  # into the room (walls run counter-clockwise)
                s = rng.uniform(sx / 2 + 0.02, length - sx / 2 - 0.02)
                gap = rng.uniform(0.01, 0.08)
                xy = np.array(w.a[:2]) + u * s + n * (gap + sy / 2)
                yaw = math.atan2(u[1], u[0])
            else:
                lo, hi = room.polygon.min(axis=0), room.polygon.max(axis=0)
                xy = rng.uniform(lo, hi)
                first = by_id[room.wall_ids[0]]
                yaw = math.atan2(first.b[1] - first.a[1], first.b[0] - first.a[0]) + rng.choice([0.0, math.pi / 2])
                yaw += rng.normal(0, 0.3) if rng.random() < 0.4 else 0.0
            box = BBox(id=0, cls=cls, position=(round(float(xy[0]), 4), round(float(xy[1]), 4), round(sz / 2, 4)),
                       angle_z=round(float(math.remainder(yaw, 2 * math.pi)), 4),
                       scale=(round(sx, 4), round(sy, 4), round(sz, 4)))
            quad = footprint(box)
            grown = footprint(BBox(0, cls, box.position, box.angle_z, (sx - 0.01, sy - 0.01, sz)))
            if not _inside(room.polygon, grown).all():
                continue
            if any(_overlap(quad, q) for q in placed) or any(_overlap(quad, q) for q in keep_clear):
                continue
            placed.append(quad)
            layout.boxes.append(BBox(id=BBOX_ID_BASE + len(layout.boxes), cls=cls, position=box.position,
                                     angle_z=box.angle_z, scale=box.scale))
            layout.room_of_box.append(r)


def generate_layout(rng: np.random.Generator, difficulty: str = "normal") -> Layout:
    """A home's plan drawn from `rng`; draws again (from the same stream) when a draw degenerates."""
    for _ in range(50):
        try:
            return _try_layout(rng, difficulty)
        except (_Retry, np.linalg.LinAlgError):
            continue
    raise RuntimeError("no valid layout after 50 draws")  # never seen; a guard against an endless loop
