"""A simulated semi-dense SLAM scan of a layout: what Aria's point tracker would keep.

The model of a scan, in the order the code follows it:
- Surfaces are planar patches: each wall's inner face with its openings cut out,
  floors, ceilings, the reveals of every opening (its jambs, head and sill through
  the wall's depth), window frames, open door leaves, furniture faces and things
  hanging on walls (pictures, screens). Each patch gets its own texture weight.
- Semi-dense SLAM tracks image gradients, so most points lie in a band along the
  edges of patches (corners, skirting lines, frames) and few on plain faces; the
  band's width and the edge/face balance vary per scene.
- A walk visits the rooms: a handful of head-height camera positions per room, plus
  the doorways. A point exists only if some camera of its room sees it: in range,
  facing it, and not hidden behind furniture (or the room's own walls in an L).
- Depth is estimated in inverse depth: each point gets `inv_dist_std` (1/m) and
  `dist_std = inv_dist_std · d²` (m) for its camera distance d, and is displaced
  along its ray by exactly that noise. The dataset's thresholds (inv ≤ 0.001,
  dist ≤ 0.01) therefore keep near, well-seen points and drop the rest, as for a real
  recording; a failing point whose inverse depth crosses zero lands kilometres away.
- Then: a little isotropic noise, a few heavy-tailed outliers that pass the
  thresholds anyway, missing patches (glass, black or shiny surfaces), and points
  seen outside through the windows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..geometry import offset_on_wall
from ..language import Door, Window
from .layout import Layout, _inside, footprint

MAX_INV_DIST_STD = 0.001  # the dataset's (and SceneScript's) thresholds
MAX_DIST_STD = 0.01


@dataclass
class Patch:
    origin: np.ndarray  # (3,) world position of (s, t) = (0, 0)
    u: np.ndarray  # (3,) unit axis of s
    v: np.ndarray  # (3,) unit axis of t
    outline: np.ndarray  # (n, 2) counter-clockwise polygon in (s, t)
    holes: list  # [(s0, s1, t0, t1)] cut out of the outline
    normal: np.ndarray  # (3,) the side cameras see
    rooms: tuple  # rooms whose cameras can see it
    weight: float  # texture: how many points per m² (relative)
    is_rect: bool = True

    # A patch is sampled once per batch, so its geometry is computed once (patches are
    # not changed after they are made).
    @cached_property
    def area(self) -> float:
        x, y = self.outline[:, 0], self.outline[:, 1]
        full = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
        return max(full - sum((s1 - s0) * (t1 - t0) for s0, s1, t0, t1 in self.holes), 0.0)

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.outline.min(axis=0), self.outline.max(axis=0)

    def edges(self) -> np.ndarray:
        """(E, 4) edges p0→p1 with the patch on their left: the outline and the holes' rims."""
        return self._edge_table[0]

    @cached_property
    def _edge_table(self):
        """edges (E, 4), their vectors (E, 2), lengths (E,), unit normals into the patch
        (E, 2) and the cumulative distribution of picking an edge by length (what
        `rng.choice(E, p=lengths / total)` uses)."""
        ring = [np.concatenate([self.outline, np.roll(self.outline, -1, axis=0)], axis=1)]
        for s0, s1, t0, t1 in self.holes:  # clockwise, so that the wall is on the left
            c = np.array([[s0, t0], [s0, t1], [s1, t1], [s1, t0]])
            ring.append(np.concatenate([c, np.roll(c, -1, axis=0)], axis=1))
        edges = np.concatenate(ring)
        d = edges[:, 2:] - edges[:, :2]
        lengths = np.hypot(d[:, 0], d[:, 1])
        inward = np.stack([-d[:, 1], d[:, 0]], axis=1) / lengths[:, None]
        cdf = (lengths / lengths.sum()).cumsum()
        cdf /= cdf[-1]
        return edges, d, lengths, inward, cdf

    @property
    def perimeter(self) -> float:
        return float(self._edge_table[2].sum())

    def contains(self, st: np.ndarray) -> np.ndarray:
        s, t = st[:, 0], st[:, 1]
        if self.is_rect:
            lo, hi = self.bounds
            ok = (s >= lo[0]) & (s <= hi[0]) & (t >= lo[1]) & (t <= hi[1])
        else:
            ok = _inside(self.outline, st)
        for s0, s1, t0, t1 in self.holes:
            ok &= ~((s > s0) & (s < s1) & (t > t0) & (t < t1))
        return ok

    def to_world(self, st: np.ndarray) -> np.ndarray:
        return self.origin + st[:, :1] * self.u + st[:, 1:2] * self.v


def _rect(origin, u, v, su, sv, normal, rooms, weight, holes=()):
    outline = np.array([[0.0, 0.0], [su, 0.0], [su, sv], [0.0, sv]])
    return Patch(np.asarray(origin, float), np.asarray(u, float), np.asarray(v, float), outline,
                 list(holes), np.asarray(normal, float), tuple(rooms), weight)


# ---------------------------------------------------------------------------------
# The surfaces of a layout

Z = np.array([0.0, 0.0, 1.0])


def _wall_axes(wall):
    d = np.array([wall.b[0] - wall.a[0], wall.b[1] - wall.a[1], 0.0])
    length = float(np.hypot(d[0], d[1]))
    u = d / length
    return u, np.array([-u[1], u[0], 0.0]), length  # along, into the room, length


def surfaces(layout: Layout, rng, texture_spread: float) -> list[Patch]:
    scene = layout.scene
    walls = scene.wall_by_id()
    tex = lambda base: base * float(np.exp(rng.normal(0.0, texture_spread)))  # noqa: E731
    patches: list[Patch] = []
    on_wall: dict[int, list] = {}
    for o in scene.openings:
        for wid in o.wall_ids:
            on_wall.setdefault(wid, []).append(o)

    for r, room in enumerate(layout.rooms):
        for wid in room.wall_ids:
            w = walls[wid]
            u, n, length = _wall_axes(w)
            holes = []
            for o in on_wall.get(wid, []):
                s, _ = offset_on_wall(o.position, w)
                z0, z1 = o.position[2] - o.height / 2, o.position[2] + o.height / 2
                holes.append((s - o.width / 2, s + o.width / 2, z0 - 1e-3 if z0 < 0.01 else z0, z1))
            patches.append(_rect(w.a, u, Z, length, w.height, n, [r], tex(1.0), holes))
        floor_poly = room.polygon
        patches.append(Patch(np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), floor_poly, [],
                             Z.copy(), (r,), tex(0.8), is_rect=False))
        patches.append(Patch(np.array([0, 0, room.height]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]),
                             floor_poly, [], -Z, (r,), tex(0.35), is_rect=False))

    # Reveals: the faces of the hole through the wall's depth, seen from both sides.
    for o in scene.openings:
        w = walls[o.wall0_id]
        u, n, _ = _wall_axes(w)
        c = np.array([o.position[0], o.position[1], 0.0])
        rooms = [layout.room_of_wall[i] for i in o.wall_ids]
        if o.wall1_id >= 0:
            depth, back = layout.thickness, c - n * layout.thickness / 2  # centred on the two walls
        else:
            depth, back = layout.outer_depth, c - n * layout.outer_depth  # outwards from the inner face
        z0, z1 = o.position[2] - o.height / 2, o.position[2] + o.height / 2
        left, right = back - u * o.width / 2, back + u * o.width / 2
        weight = tex(2.0)
        patches.append(_rect(left + Z * z0, n, Z, depth, o.height, u, rooms, weight))
        patches.append(_rect(right + Z * z0, n, Z, depth, o.height, -u, rooms, weight))
        patches.append(_rect(left + Z * z1, u, n, o.width, depth, -Z, rooms, weight))
        if z0 > 0.02:  # a window's sill
            patches.append(_rect(left + Z * z0, u, n, o.width, depth, Z, rooms, weight))
        if isinstance(o, Window) or rng.random() < 0.3:
            # the frame of the glazing (or of a door), set into the reveal
            f = min(0.06, o.width / 4, o.height / 4)
            at = c - n * depth * rng.uniform(0.3, 0.8) - u * o.width / 2 + Z * z0
            patches.append(_rect(at, u, Z, o.width, o.height, n, rooms[:1], tex(2.0),
                                 [(f, o.width - f, f, o.height - f)]))
        if isinstance(o, Door) and rng.random() < 0.5:
            patches += _door_leaf(o, w, layout, rng, tex(1.2))

    for box, r in zip(layout.boxes, layout.room_of_box):
        patches += _box_faces(box, r, tex(1.6))
    patches += _wall_decor(layout, on_wall, rng, tex)
    return patches


def _door_leaf(door, wall, layout, rng, weight) -> list[Patch]:
    """An open door leaf standing into one of the rooms, hinged at a jamb."""
    u, n, _ = _wall_axes(wall)
    side = 1.0 if door.wall1_id < 0 or rng.random() < 0.5 else -1.0  # into wall0's room or the other
    room = layout.room_of_wall[door.wall0_id] if side > 0 or door.wall1_id < 0 else layout.room_of_wall[door.wall1_id]
    c = np.array([door.position[0], door.position[1], 0.0])
    face = c + n * side * (layout.thickness / 2 if door.wall1_id >= 0 else 0.0)
    hinge_sign = rng.choice([-1.0, 1.0])
    hinge = face + u * hinge_sign * door.width / 2
    angle = rng.uniform(math.radians(15), math.radians(105))
    # the leaf points from the hinge back across the doorway, swung into the room
    along = -hinge_sign * u * math.cos(angle) + n * side * math.sin(angle)
    nrm = np.cross(Z, along)
    h = door.height - 0.01
    leaf = door.width - 0.02
    return [_rect(hinge, along, Z, leaf, h, nrm, [room], weight), _rect(hinge, along, Z, leaf, h, -nrm, [room], weight)]


def _box_faces(box, room, weight) -> list[Patch]:
    quad = footprint(box)
    height = box.scale[2]
    z0 = box.position[2] - height / 2
    out = [Patch(np.array([0, 0, z0 + height]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), quad, [],
                 Z.copy(), (room,), weight, is_rect=False)]
    for k in range(4):
        p, q = quad[k], quad[(k + 1) % 4]
        d = np.array([q[0] - p[0], q[1] - p[1], 0.0])
        length = float(np.hypot(d[0], d[1]))
        u = d / length
        out.append(_rect([p[0], p[1], z0], u, Z, length, height, [u[1], -u[0], 0.0], [room], weight))
    return out


def _wall_decor(layout, on_wall, rng, tex) -> list[Patch]:
    """Pictures, screens and cupboards on walls: texture with strong edges, not walls."""
    out = []
    walls = layout.scene.wall_by_id()
    for r, room in enumerate(layout.rooms):
        for wid in room.wall_ids:
            if rng.random() > 0.35:
                continue
            w = walls[wid]
            u, n, length = _wall_axes(w)
            width, height = rng.uniform(0.25, 1.6), rng.uniform(0.2, 1.0)
            if length < width + 0.4:
                continue
            s = rng.uniform(0.2, length - width - 0.2)
            z = rng.uniform(0.6, max(0.61, w.height - height - 0.2))
            busy = [(offset_on_wall(o.position, w)[0], o.width) for o in on_wall.get(wid, [])]
            if any(abs(c - (s + width / 2)) < (wo + width) / 2 + 0.1 for c, wo in busy):
                continue
            origin = np.array([w.a[0], w.a[1], 0.0]) + u * s + Z * z + n * rng.uniform(0.005, 0.05)
            out.append(_rect(origin, u, Z, width, height, n, [r], tex(2.5)))
    return out


# ---------------------------------------------------------------------------------
# Sampling


def sample_patch(patch: Patch, n_face: int, n_edge: int, band: float, rng) -> np.ndarray:
    """Points on a patch: `n_face` uniform, `n_edge` in a band along its edges."""
    out = []
    if n_face > 0:
        lo, hi = patch.bounds
        box_area = float(np.prod(hi - lo))
        tries = int(n_face * box_area / max(patch.area, 1e-6) * 1.2) + 8
        st = rng.uniform(lo, hi, (min(tries, 20 * n_face + 8), 2))
        out.append(st[patch.contains(st)][:n_face])
    if n_edge > 0:
        edges, d, _, inward, cdf = patch._edge_table
        # = rng.choice(len(edges), size, p=lengths / lengths.sum()): the same draws and
        # picks, without choice's checks of p on every call
        pick = cdf.searchsorted(rng.random(int(n_edge * 1.3) + 4), side="right")
        st = edges[pick, :2] + d[pick] * rng.random((len(pick), 1)) + inward[pick] * rng.exponential(band, (len(pick), 1))
        out.append(st[patch.contains(st)][:n_edge])
    st = np.concatenate(out) if out else np.zeros((0, 2))
    return patch.to_world(st)


# ---------------------------------------------------------------------------------
# The walk and what it sees


def _cameras(layout: Layout, rng, partial_rate: float) -> list[np.ndarray]:
    walls = layout.scene.wall_by_id()
    doorways: dict[int, list] = {}
    for d in layout.scene.doors:
        for wid in d.wall_ids:
            doorways.setdefault(layout.room_of_wall[wid], []).append(
                np.array([d.position[0], d.position[1], rng.uniform(1.4, 1.8)]))
    boxes = [footprint(b) for b in layout.boxes]
    cams = []
    for r, room in enumerate(layout.rooms):
        here = list(doorways.get(r, []))
        if here and rng.random() < partial_rate:
            cams.append(np.array(here))  # the walker only looked in from the door
            continue
        poly = room.polygon
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        area = 0.5 * abs(float(np.dot(poly[:, 0], np.roll(poly[:, 1], -1)) - np.dot(poly[:, 1], np.roll(poly[:, 0], -1))))
        want = int(np.clip(round(area / rng.uniform(2.5, 6.0)), 2, 12))
        xy = rng.uniform(lo, hi, (want * 30, 2))
        ok = _inside(poly, xy)
        for q in boxes:
            ok &= ~_inside(q, xy)
        for wid in room.wall_ids:  # keep a step away from the walls
            w = walls[wid]
            a, b = np.array(w.a[:2]), np.array(w.b[:2])
            t = np.clip(((xy - a) @ (b - a)) / float((b - a) @ (b - a)), 0, 1)
            ok &= np.hypot(*(xy - (a + t[:, None] * (b - a))).T) > 0.3
        xy = xy[ok][:want]
        if len(xy) == 0:
            xy = poly.mean(axis=0, keepdims=True)
        z = rng.uniform(1.3, 1.85, (len(xy), 1))
        cams.append(np.concatenate([np.concatenate([xy, z], axis=1), *([np.array(here)] if here else [])]))
    return cams


def _hidden_by_box(cam: np.ndarray, pts: np.ndarray, box) -> np.ndarray:
    """Whether the segment camera→point passes through the (slightly shrunk) box."""
    centre = np.array(box.position)
    half = np.array(box.scale) / 2 - 0.01
    hidden = np.zeros(len(pts), bool)
    top, bottom = centre[2] + half[2], centre[2] - half[2]
    # A segment with both ends above the box (the usual case: the camera is at head
    # height) cannot pass through it, nor one with both ends beyond one side of the
    # square around the box's footprint circle, widened by 1 cm so that rounding cannot
    # matter (the test below says no for all of them); test only the rest.
    could = pts[:, 2] < top if cam[2] >= top else pts[:, 2] > bottom if cam[2] <= bottom else np.ones(len(pts), bool)
    reach = math.hypot(half[0], half[1]) + 0.01
    for k in range(2):
        if cam[k] < centre[k] - reach:
            could &= pts[:, k] >= centre[k] - reach
        elif cam[k] > centre[k] + reach:
            could &= pts[:, k] <= centre[k] + reach
    near = np.nonzero(could)[0]
    if len(near) == 0:
        return hidden
    c, s = math.cos(box.angle_z), math.sin(box.angle_z)
    rot = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])  # world → box frame
    o = rot @ (cam - centre)
    d = (pts[near] - centre) @ rot.T - o
    d[d == 0] = 1e-12
    t_near, t_far = np.full(len(near), -np.inf), np.full(len(near), np.inf)
    for k in range(3):
        t1 = (-half[k] - o[k]) / d[:, k]
        t2 = (half[k] - o[k]) / d[:, k]
        t_near = np.maximum(t_near, np.minimum(t1, t2))
        t_far = np.minimum(t_far, np.maximum(t1, t2))
    hidden[near] = (t_near <= t_far) & (t_far > 0) & (t_near < 1)
    return hidden


def _hidden_by_walls(cam: np.ndarray, pts: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """For rooms that are not convex: does camera→point cross one of the room's walls?"""
    hidden = np.zeros(len(pts), bool)
    p, r = cam[:2], pts[:, :2] - cam[:2]
    for k in range(len(polygon)):
        a, b = polygon[k], polygon[(k + 1) % len(polygon)]
        e = b - a
        den = r[:, 0] * e[1] - r[:, 1] * e[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((a[0] - p[0]) * e[1] - (a[1] - p[1]) * e[0]) / den
            w = ((a[0] - p[0]) * r[:, 1] - (a[1] - p[1]) * r[:, 0]) / den
        hidden |= (t > 1e-3) & (t < 1 - 1e-3) & (w > 1e-3) & (w < 1 - 1e-3)
    return hidden


def _norm(v: np.ndarray) -> np.ndarray:
    """Row lengths of (N, 3): the very numbers np.linalg.norm(v, axis=1) gives, 2-3× faster."""
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    return np.sqrt(x * x + y * y + z * z)


def _convex(poly: np.ndarray) -> bool:
    d = np.roll(poly, -1, axis=0) - poly
    cross = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
    return bool((cross >= -1e-9).all())


def observe(points: np.ndarray, normals: np.ndarray, rooms: np.ndarray, layout: Layout, cams: list, max_range: float,
            rng) -> tuple[np.ndarray, np.ndarray]:
    """For each point, the camera that sees it (or -1) → (visible mask, camera xyz (N,3))."""
    seen = np.zeros(len(points), bool)
    cam_of = np.zeros((len(points), 3))
    boxes_in = [[b for b, rb in zip(layout.boxes, layout.room_of_box) if rb == r] for r in range(len(layout.rooms))]
    for r, room in enumerate(layout.rooms):
        mine = np.nonzero((rooms == r).any(axis=1))[0]
        concave = not _convex(room.polygon)
        unseen = mine[~seen[mine]]  # a reveal belongs to two rooms: the first may have seen it
        unseen_points = points[unseen]
        for cam in rng.permutation(cams[r]):
            if len(unseen) == 0:
                break
            ray = unseen_points - cam
            dist = _norm(ray)
            ok = (np.einsum("ij,ij->i", ray, normals[unseen]) < 0) & (dist < max_range) & (dist > 0.2)
            candidates = np.nonzero(ok)[0]
            pts = unseen_points[candidates]
            hidden = np.zeros(len(candidates), bool)
            for box in boxes_in[r]:
                hidden |= _hidden_by_box(cam, pts, box)
            if concave:
                hidden |= _hidden_by_walls(cam, pts, room.polygon)
            now = candidates[~hidden]  # positions in `unseen` that this camera sees
            seen[unseen[now]] = True
            cam_of[unseen[now]] = cam
            left = np.ones(len(unseen), bool)
            left[now] = False
            unseen, unseen_points = unseen[left], unseen_points[left]
    return seen, cam_of


# ---------------------------------------------------------------------------------
# The whole scan


@dataclass
class ScanStyle:
    """The knobs of one scan, drawn per scene so that scans differ widely."""

    density: float  # good points per m² of surface, before the cap
    edge_width: float  # m: edge band's share, as a width of face-equivalent
    band: float  # m: how far edge points spread from the edge
    texture_spread: float  # log-std of the per-patch texture weight
    inv_median: float  # median inv_dist_std (1/m)
    bad_ratio: float  # failing points written per good point
    iso_noise: float  # m
    heavy_rate: float  # share of good points with heavy-tailed depth error
    holes: int  # missing patches
    partial_rate: float  # share of rooms only looked into from the door
    max_range: float  # m
    outside_rate: float  # share of windows with scenery seen through them

    @classmethod
    def draw(cls, rng, hard: bool) -> "ScanStyle":
        logu = lambda lo, hi: float(np.exp(rng.uniform(math.log(lo), math.log(hi))))  # noqa: E731
        return cls(
            density=logu(25, 300) if hard else logu(40, 450),
            edge_width=logu(0.1, 0.8),
            band=logu(0.01, 0.05),
            texture_spread=rng.uniform(0.2, 1.0),
            inv_median=logu(0.00015, 0.0009),
            bad_ratio=logu(0.1, 1.5),
            iso_noise=logu(0.002, 0.015) if hard else logu(0.001, 0.008),
            heavy_rate=logu(5e-4, 1e-2) if hard else logu(2e-4, 3e-3),
            holes=int(rng.integers(2, 12)) if hard else int(rng.integers(0, 5)),
            partial_rate=0.15 if hard else 0.03,
            max_range=rng.uniform(4.5, 9.0),
            outside_rate=rng.uniform(0.0, 0.7),
        )


MAX_POINTS = 150_000  # good points per scene at most
MIN_POINTS = 8_000
MAX_ROWS = 240_000  # rows per file at most, good and uncertain together


def simulate_scan(layout: Layout, rng, *, hard: bool = False):
    """(xyz float64 (N,3), inv_dist_std (N,), dist_std (N,)) of every point the file holds."""
    style = ScanStyle.draw(rng, hard)
    patches = surfaces(layout, rng, style.texture_spread)
    areas = np.array([p.area for p in patches])
    perims = np.array([p.perimeter for p in patches])
    weights = np.array([p.weight for p in patches])
    n_good = int(np.clip(style.density * areas.sum(), MIN_POINTS, MAX_POINTS))
    bad_ratio = min(style.bad_ratio, MAX_ROWS / n_good - 1.0)
    mass = np.concatenate([areas * weights, perims * weights * style.edge_width])
    cams = _cameras(layout, rng, style.partial_rate)
    poor_rate = rng.uniform(0.1, 0.5)
    holes = []  # surfaces the tracker found nothing on: (centre, radius)

    def batch(n_cand):
        counts = rng.multinomial(n_cand, mass / mass.sum())
        parts, normals, rooms = [], [], []
        for k, patch in enumerate(patches):
            pts = sample_patch(patch, counts[k], counts[k + len(patches)], style.band, rng)
            parts.append(pts)
            normals.append(np.broadcast_to(patch.normal, pts.shape))
            rr = list(patch.rooms) + [-1] * (2 - len(patch.rooms))
            rooms.append(np.broadcast_to(np.array(rr[:2]), (len(pts), 2)))
        points, normals, rooms = np.concatenate(parts), np.concatenate(normals), np.concatenate(rooms)
        seen, cam = observe(points, normals, rooms, layout, cams, style.max_range, rng)
        points, cam = _add_outside(layout, cams, points[seen], cam[seen], style, rng, n_cand / n_good)
        while len(holes) < style.holes and len(points):
            holes.append((points[rng.integers(len(points))], rng.uniform(0.2, 1.2)))
        if holes:  # each point is tested on its own, so one mask for all holes does
            keep = np.ones(len(points), bool)
            for centre, radius in holes:
                keep &= _norm(points - centre) > radius
            points, cam = points[keep], cam[keep]
        # Depth uncertainty in inverse depth; the noise it stands for is added below.
        dist = _norm(points - cam)
        inv = style.inv_median * np.exp(rng.normal(0.0, 0.9, len(points)))
        # Poorly tracked points (little parallax, few observations): a long tail of
        # uncertainty, up to inverse depths that cross zero and land kilometres away.
        poor = rng.random(len(points)) < poor_rate
        inv[poor] = np.exp(rng.uniform(math.log(0.0015), math.log(0.6), int(poor.sum())))
        dist_std = inv * dist**2 * np.exp(rng.normal(0.0, 0.25, len(points)))
        return points, cam, inv, dist_std

    # Sample, and sample again while too few points pass (the yield varies a lot).
    got = [batch(int(n_good * (1 + bad_ratio) * 1.2))]
    for _ in range(3):
        inv, dist_std = np.concatenate([g[2] for g in got]), np.concatenate([g[3] for g in got])
        n_pass = int(np.count_nonzero((inv <= MAX_INV_DIST_STD) & (dist_std <= MAX_DIST_STD)))
        if n_pass >= 0.95 * n_good:
            break
        rate = max(n_pass / len(inv), 0.05)
        got.append(batch(int((n_good - n_pass) / rate * 1.15)))
    points, cam, inv, dist_std = (np.concatenate([g[k] for g in got]) for k in range(4))
    ray = points - cam
    dist = _norm(ray)
    ray /= dist[:, None]
    good = (inv <= MAX_INV_DIST_STD) & (dist_std <= MAX_DIST_STD)
    good_idx, bad_idx = np.nonzero(good)[0], np.nonzero(~good)[0]
    good_idx = rng.permutation(good_idx)[:n_good]
    bad_idx = rng.permutation(bad_idx)[: int(len(good_idx) * bad_ratio)]
    take = np.concatenate([good_idx, bad_idx])
    points, ray, dist, inv, dist_std = points[take], ray[take], dist[take], inv[take], dist_std[take]
    # Keep a margin from the thresholds, so that the 6 decimals of the file cannot turn
    # a good point into a bad one or back.
    g = slice(0, len(good_idx))
    inv[g], dist_std[g] = np.minimum(inv[g], 0.99 * MAX_INV_DIST_STD), np.minimum(dist_std[g], 0.99 * MAX_DIST_STD)
    b = slice(len(good_idx), None)
    inv[b] = np.where(inv[b] > MAX_INV_DIST_STD, np.maximum(inv[b], 1.01 * MAX_INV_DIST_STD), inv[b])
    dist_std[b] = np.where(dist_std[b] > MAX_DIST_STD, np.maximum(dist_std[b], 1.01 * MAX_DIST_STD), dist_std[b])

    inverse = 1.0 / dist + rng.normal(0.0, 1.0, len(take)) * inv
    inverse = np.where(inverse > 1e-4, inverse, rng.uniform(5e-4, 5e-3, len(take)))  # crossed zero: far away
    depth = 1.0 / inverse
    heavy = np.zeros(len(take), bool)
    heavy[: len(good_idx)] = rng.random(len(good_idx)) < style.heavy_rate
    depth[heavy] = np.clip(dist[heavy] * np.exp(0.5 * np.clip(rng.standard_cauchy(int(heavy.sum())), -10, 10)), 0.2, 30.0)
    xyz = points + ray * (depth - dist)[:, None] + rng.normal(0.0, style.iso_noise, points.shape)
    order = rng.permutation(len(xyz))  # files list points in no spatial order
    return xyz[order], inv[order], dist_std[order]


def _add_outside(layout, cams, points, cam, style, rng, scale):
    """Trees and buildings seen through windows: real points, mostly too far to pass."""
    extra_p, extra_c = [points], [cam]
    for o in layout.scene.windows:
        if rng.random() > style.outside_rate:
            continue
        r = layout.room_of_wall[o.wall0_id]
        wall = layout.scene.wall_by_id()[o.wall0_id]
        u, n, _ = _wall_axes(wall)
        count = int(o.width * o.height * style.density * 0.5 * scale)
        if count == 0 or len(cams[r]) == 0:
            continue
        c = cams[r][rng.integers(len(cams[r]), size=count)]
        through = (np.array([o.position[0], o.position[1], o.position[2]])
                   + u * rng.uniform(-0.5, 0.5, (count, 1)) * o.width
                   + Z * rng.uniform(-0.5, 0.5, (count, 1)) * o.height)
        ray = through - c
        ray /= np.linalg.norm(ray, axis=1, keepdims=True)
        toward_window = ray @ (-n) > 0.05
        depth = np.linalg.norm(through - c, axis=1) + rng.exponential(6.0, count) + 1.0
        extra_p.append((c + ray * depth[:, None])[toward_window])
        extra_c.append(c[toward_window])
    if len(extra_p) == 1:  # no scenery: spare copying every point
        return points, cam
    return np.concatenate(extra_p), np.concatenate(extra_c)
