"""Geometry of the scene language: corners, attaching openings, rooms, slabs, cutters, transforms."""

from __future__ import annotations

import math
import random
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from model_runtime import geometry as G
from model_runtime import language as L
from model_runtime.language import BBox, Door, Scene, Wall, Window

# Two rooms side by side (the example): wall 1 at x=3.5, wall 5 at x=3.66, the
# door 1000 passes through both; the window 2000 is on wall 0 only. Walls are written
# clockwise, as the dataset writes them.
TWO_ROOMS = (Path(__file__).resolve().parents[1] / "data" / "two_rooms.txt").read_text()


def wall(wid: int, a, b, height: float = 2.8) -> Wall:
    return Wall(id=wid, a=(float(a[0]), float(a[1]), float(a[2]) if len(a) > 2 else 0.0),
                b=(float(b[0]), float(b[1]), float(b[2]) if len(b) > 2 else 0.0), height=height)


def loop_walls(points, first_id: int = 0, flips=()) -> list[Wall]:
    """Walls around a polygon in the order given; indices in `flips` are written b→a."""
    walls = []
    for i, p in enumerate(points):
        q = points[(i + 1) % len(points)]
        walls.append(wall(first_id + i, q, p) if i in flips else wall(first_id + i, p, q))
    return walls


def polygon_area(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def to_world(local: np.ndarray, origin, yaw: float) -> np.ndarray:
    """Vertices in a frame (origin, yaw about z) → world coordinates."""
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ rot.T + np.asarray(origin, float)


@pytest.fixture
def two_rooms() -> Scene:
    return L.parse(TWO_ROOMS)


# ---------------------------------------------------------------------------------
# Frames and corners


def test_wall_corners(two_rooms):
    corners = G.wall_corners(two_rooms.walls[0])
    np.testing.assert_array_equal(corners, [[-2.0, 4.0, 0.0], [3.5, 4.0, 0.0], [3.5, 4.0, 2.8], [-2.0, 4.0, 2.8]])


def test_door_corners_in_a_wall_along_y(two_rooms):
    walls = two_rooms.wall_by_id()
    door = two_rooms.doors[0]  # wall 1 runs from y=4.0 down to y=0.1
    corners = G.entity_corners(door, walls)
    np.testing.assert_allclose(corners, [[3.58, 2.65, 0.0], [3.58, 1.75, 0.0], [3.58, 1.75, 2.0], [3.58, 2.65, 2.0]],
                               atol=1e-12)
    # The bottom edge runs along a→b of the wall, and the door stands on the floor.
    u, _ = G.wall_vector(walls[1])
    np.testing.assert_allclose((corners[1] - corners[0])[:2] / door.width, u, atol=1e-12)


def test_window_corners_on_a_diagonal_wall():
    diagonal = wall(0, (1.0, 1.0), (4.0, 5.0))  # length 5, direction (0.6, 0.8)
    window = Window(id=2000, wall0_id=0, wall1_id=-1, position=(2.5, 3.0, 1.5), width=1.0, height=1.2)
    corners = G.entity_corners(window, {0: diagonal})
    np.testing.assert_allclose(corners, [[2.2, 2.6, 0.9], [2.8, 3.4, 0.9], [2.8, 3.4, 2.1], [2.2, 2.6, 2.1]], atol=1e-12)
    for corner in corners:  # every corner lies in the wall's plane
        assert abs(G.offset_on_wall(corner, diagonal)[1]) < 1e-12
    assert np.linalg.norm(corners[1] - corners[0]) == pytest.approx(1.0)
    assert np.linalg.norm(corners[3] - corners[0]) == pytest.approx(1.2)


def test_opening_corners_follow_wall1_when_wall0_is_missing(two_rooms):
    walls = two_rooms.wall_by_id()
    door = replace(two_rooms.doors[0], wall0_id=42)
    np.testing.assert_allclose(G.entity_corners(door, walls)[:, 0], 3.58)  # still in the plane x = const
    assert G.opening_yaw(door, walls) == pytest.approx(math.pi / 2)  # wall 5 runs +y
    assert G.opening_yaw(two_rooms.doors[0], walls) == pytest.approx(-math.pi / 2)  # wall 1 runs -y
    lone = replace(door, wall0_id=42, wall1_id=-1)
    assert G.opening_yaw(lone, walls) == 0.0
    np.testing.assert_allclose(G.entity_corners(lone, walls)[:2, 0], [3.58 - 0.45, 3.58 + 0.45])


def test_entity_corners_refuses_a_box():
    box = BBox(id=3000, cls="sofa", position=(0.0, 0.0, 0.0), angle_z=0.0, scale=(1.0, 1.0, 1.0))
    with pytest.raises(TypeError):
        G.entity_corners(box, {})


def test_bbox_corners_turn_with_angle_z():
    box = BBox(id=3000, cls="sofa", position=(1.0, 2.0, 0.4), angle_z=math.pi / 2, scale=(2.0, 1.0, 0.8))
    corners = G.bbox_corners(box)
    assert corners.shape == (8, 3)
    np.testing.assert_allclose(corners.min(axis=0), [0.5, 1.0, 0.0], atol=1e-12)  # x and y sizes swapped
    np.testing.assert_allclose(corners.max(axis=0), [1.5, 3.0, 0.8], atol=1e-12)
    np.testing.assert_allclose(G.bbox_solid(box).max(axis=0), [1.0, 0.5, 0.4])


def test_wall_frame_round_trip():
    w = wall(7, (1.0, -2.0, 0.25), (-3.0, 1.0, 0.25), height=2.4)
    origin, yaw, length = G.wall_frame(w)
    assert origin == (-1.0, -0.5, 0.25) and length == pytest.approx(5.0)
    assert yaw == pytest.approx(math.atan2(3.0, -4.0)) == pytest.approx(G.wall_yaw(w))
    back = G.wall_from_frame(w, origin, yaw, length, 2.4)
    np.testing.assert_allclose(back.a, w.a, atol=1e-12)
    np.testing.assert_allclose(back.b, w.b, atol=1e-12)
    assert back.id == 7 and back.height == 2.4


def test_wall_with_different_end_heights_stands_on_its_lower_end():
    w = wall(0, (0.0, 0.0, 0.2), (4.0, 0.0, 0.0), height=2.5)
    assert G.wall_base(w) == 0.0
    corners = G.wall_corners(w)
    np.testing.assert_allclose(corners[:, 2], [0.0, 0.0, 2.5, 2.5])  # flat, like the slab that is built
    assert G.wall_frame(w)[0][2] == 0.0
    assert G.wall_solid(w, (0.0, 0.1))[:, 2].max() == 2.5


def test_zero_length_wall_has_no_direction_but_no_nan():
    w = wall(0, (1.0, 1.0), (1.0, 1.0))
    u, length = G.wall_vector(w)
    assert length == 0.0 and np.isfinite(u).all()
    window = Window(id=2000, wall0_id=0, wall1_id=-1, position=(1.0, 1.0, 1.0), width=0.5, height=0.5)
    assert G.nearest_walls(window, [w]) == []
    assert G.attach_opening(window, [w]) is None
    errors = G.check_openings(Scene(walls=[w], windows=[window]))
    assert len(errors) == 1 and "zero length" in errors[0].message


def test_offset_on_wall_and_parallel():
    w = wall(0, (0.0, 0.0), (4.0, 0.0))
    assert G.offset_on_wall((1.0, 0.5, 9.0), w) == (1.0, 0.5)
    assert G.offset_on_wall((5.0, -0.2), w) == (5.0, -0.2)
    assert G.are_parallel(w, wall(1, (3.0, 1.0), (-1.0, 1.0)))  # anti-parallel counts
    assert G.are_parallel(w, wall(1, (0.0, 1.0), (4.0, 1.0 + 4 * math.tan(math.radians(4)))))
    assert not G.are_parallel(w, wall(1, (0.0, 1.0), (4.0, 1.0 + 4 * math.tan(math.radians(10)))))


# ---------------------------------------------------------------------------------
# Attaching openings to walls


def test_attach_keeps_ids_that_are_right(two_rooms):
    for opening in two_rooms.openings:
        assert G.attach_opening(opening, two_rooms.walls) == opening


@pytest.mark.parametrize("wall0, wall1", [(-1, -1), (3, -1), (99, 77), (5, -1), (1, -1), (4, 6)])
def test_door_between_two_parallel_walls_gets_both_ids(two_rooms, wall0, wall1):
    # Walls 1 (x=3.5) and 5 (x=3.66) are 0.16 m apart; the door stands between them.
    door = replace(two_rooms.doors[0], wall0_id=wall0, wall1_id=wall1, position=(3.55, 2.2, 1.0))
    attached = G.attach_opening(door, two_rooms.walls)
    assert sorted(attached.wall_ids) == [1, 5]
    if wall0 in (1, 5):
        assert attached.wall0_id == wall0  # a right wall0 is kept
    else:
        assert attached.wall0_id == 1  # otherwise the nearest wall (0.05 m against 0.11 m)
    assert attached.position == door.position and attached.id == door.id


def test_window_attached_by_nearest_wall_when_ids_are_missing_or_wrong(two_rooms):
    window = two_rooms.windows[0]
    for ids in [(-1, -1), (2, -1), (2000, -1), (0, 3), (-1, 0)]:
        attached = G.attach_opening(replace(window, wall0_id=ids[0], wall1_id=ids[1]), two_rooms.walls)
        assert (attached.wall0_id, attached.wall1_id) == (0, -1), ids
    # A window with no neighbour behind its wall stays on one wall even when asked for two.
    assert G.attach_opening(window, two_rooms.walls, second_wall=True).wall1_id == -1


def test_opening_far_from_every_wall_is_lost(two_rooms):
    lost = replace(two_rooms.windows[0], id=2001, position=(0.0, 2.0, 1.5))  # the middle of room 1
    assert G.attach_opening(lost, two_rooms.walls) is None
    off_end = replace(two_rooms.windows[0], id=2002, position=(-2.5, 4.0, 1.5))  # past wall 0's end
    assert G.attach_opening(off_end, two_rooms.walls) is None
    scene = replace(two_rooms, windows=[*two_rooms.windows, lost, off_end],
                    doors=[replace(d, wall0_id=-1, wall1_id=-1) for d in two_rooms.doors])
    attached, missing = G.attach_openings(scene)
    assert [o.id for o in missing] == [2001, 2002]
    assert attached.doors[0].wall_ids in ([1, 5], [5, 1])
    assert attached.windows == two_rooms.windows and attached.walls == two_rooms.walls
    assert L.validate(attached) == []


def test_nearest_walls_are_sorted_by_distance(two_rooms):
    door = replace(two_rooms.doors[0], position=(3.64, 2.2, 1.0))
    assert [w.id for w in G.nearest_walls(door, two_rooms.walls)] == [5, 1]


def test_attach_opening_does_not_pair_a_door_with_a_perpendicular_wall():
    walls = [wall(0, (0.0, 0.0), (4.0, 0.0)), wall(1, (4.05, -0.2), (4.05, 3.0))]
    door = Door(id=1000, wall0_id=0, wall1_id=-1, position=(3.5, 0.0, 1.0), width=0.8, height=2.0)
    assert G.attach_opening(door, walls).wall_ids == [0]


# ---------------------------------------------------------------------------------
# Rooms


def check_room_polygon(room: G.Room, walls: list[Wall]) -> None:
    """Counter-clockwise, and wall_ids[i] runs between polygon[i] and polygon[i + 1]."""
    by_id = {w.id: w for w in walls}
    assert polygon_area(room.polygon) > 0
    n = len(room.wall_ids)
    for i, wid in enumerate(room.wall_ids):
        ends = {tuple(np.round(by_id[wid].a[:2], 6)), tuple(np.round(by_id[wid].b[:2], 6))}
        corners = {tuple(np.round(room.polygon[i], 6)), tuple(np.round(room.polygon[(i + 1) % n], 6))}
        assert ends == corners, (wid, ends, corners)


def test_two_adjacent_rooms(two_rooms):
    rooms = G.find_rooms(two_rooms.walls)
    assert sorted(sorted(r.wall_ids) for r in rooms) == [[0, 1, 2, 3], [4, 5, 6, 7]]
    areas = sorted(polygon_area(r.polygon) for r in rooms)
    assert areas == pytest.approx(sorted([5.5 * 3.9, 3.34 * 3.9]))
    for room in rooms:
        check_room_polygon(room, two_rooms.walls)
        assert (room.floor, room.ceiling) == (0.0, 2.8)
    # The dataset writes walls clockwise: every room lies to the right of a→b.
    assert G.interior_sides(two_rooms.walls, rooms) == {i: -1 for i in range(8)}


L_SHAPE = [(0.0, 0.0), (4.0, 0.0), (4.0, 2.0), (2.0, 2.0), (2.0, 5.0), (0.0, 5.0)]  # counter-clockwise


def test_l_shaped_room_is_found_with_its_concave_corner():
    walls = loop_walls(L_SHAPE)
    (room,) = G.find_rooms(walls)
    assert polygon_area(room.polygon) == pytest.approx(4 * 2 + 2 * 3)
    check_room_polygon(room, walls)
    assert G.interior_sides(walls, [room]) == {i: 1 for i in range(6)}  # written CCW: room on the left


def test_clockwise_l_shape_is_returned_counter_clockwise():
    walls = loop_walls(L_SHAPE[::-1], first_id=10)
    (room,) = G.find_rooms(walls)
    check_room_polygon(room, walls)
    assert set(G.interior_sides(walls, [room]).values()) == {-1}


def test_room_with_walls_in_mixed_directions_and_shuffled_order():
    flips = {1, 2, 4}
    walls = loop_walls(L_SHAPE, flips=flips)
    random.Random(3).shuffle(walls)
    (room,) = G.find_rooms(walls)
    assert sorted(room.wall_ids) == list(range(6))
    check_room_polygon(room, walls)
    sides = G.interior_sides(walls, [room])
    assert sides == {i: (-1 if i in flips else 1) for i in range(6)}
    # The side is right: a point just off each wall's middle on that side is inside the L.
    for w in walls:
        u, _ = G.wall_vector(w)
        mid = (np.array(w.a[:2]) + np.array(w.b[:2])) / 2
        probe = mid + sides[w.id] * 0.01 * np.array([-u[1], u[0]])
        assert (0 < probe[0] < 4 and 0 < probe[1] < 2) or (0 < probe[0] < 2 and 0 < probe[1] < 5), w


def test_corners_that_nearly_meet_close_the_room():
    walls = loop_walls([(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (0.0, 3.0)])
    walls[1] = replace(walls[1], a=(3.03, 0.02, 0.0))  # 3.6 cm off its corner: within CORNER_TOL
    (room,) = G.find_rooms(walls)
    assert sorted(room.wall_ids) == [0, 1, 2, 3]
    # A whole wall 4.5 cm outside its corners: still this room's wall, room on its left.
    shifted = [*walls[:1], replace(walls[1], a=(3.045, 0.0, 0.0), b=(3.045, 3.0, 0.0)), *walls[2:]]
    rooms = G.find_rooms(shifted)
    assert G.interior_sides(shifted, rooms) == {0: 1, 1: 1, 2: 1, 3: 1}
    walls[1] = replace(walls[1], a=(3.2, 0.0, 0.0))  # 20 cm off: the loop is open
    assert G.find_rooms(walls) == []


def test_open_chain_is_no_room():
    square = [(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (0.0, 3.0)]
    chain = loop_walls(square)[:3]
    assert G.find_rooms(chain) == []
    assert G.interior_sides(chain, []) == {}
    room_and_chain = loop_walls([(10.0, 0.0), (12.0, 0.0), (12.0, 2.0)], first_id=20) + chain
    assert G.find_rooms(room_and_chain)[0].wall_ids.__len__() == 3  # the triangle only
    assert len(G.find_rooms(room_and_chain)) == 1
    assert G.find_rooms([]) == []


def test_zero_length_wall_in_a_loop_is_ignored():
    walls = loop_walls([(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (0.0, 3.0)]) + [wall(9, (3.0, 3.0), (3.0, 3.0))]
    (room,) = G.find_rooms(walls)
    assert sorted(room.wall_ids) == [0, 1, 2, 3]


def test_t_junction_and_degenerate_loops_make_no_room():
    t = loop_walls([(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (0.0, 3.0)]) + [wall(9, (3.0, 3.0), (5.0, 3.0))]
    assert G.find_rooms(t) == []  # three walls meet at (3, 3): not a simple loop
    there_and_back = [wall(0, (0, 0), (2, 0)), wall(1, (2, 0), (4, 0)), wall(2, (4, 0), (0, 0))]
    assert G.find_rooms(there_and_back) == []  # closed, but encloses nothing


def grid_of_rooms(count: int) -> list[Wall]:
    walls: list[Wall] = []
    for k in range(count):
        x0, y0 = (k % 25) * 6.0, (k // 25) * 5.0  # neighbours 1 m apart; many ends share x or y
        walls += loop_walls([(x0, y0), (x0 + 5, y0), (x0 + 5, y0 + 4), (x0, y0 + 4)], first_id=len(walls),
                            flips={k % 4})
    return walls


def test_find_rooms_on_a_thousand_walls():
    walls = grid_of_rooms(250)
    random.Random(1).shuffle(walls)
    rooms = G.find_rooms(walls)
    assert len(rooms) == 250
    assert all(len(r.wall_ids) == 4 and polygon_area(r.polygon) == pytest.approx(20.0) for r in rooms)
    assert sorted(i for r in rooms for i in r.wall_ids) == list(range(1000))


# ---------------------------------------------------------------------------------
# Slabs and cutters


def world_slab(w: Wall, extent) -> np.ndarray:
    origin, yaw, _ = G.wall_frame(w)
    return to_world(G.wall_solid(w, extent), origin, yaw)


def test_slabs_of_adjacent_rooms_do_not_intersect(two_rooms):
    by_id = two_rooms.wall_by_id()
    extents = G.wall_extents(two_rooms.walls, 0.2)
    slab1, slab5 = world_slab(by_id[1], extents[1]), world_slab(by_id[5], extents[5])
    # Both are vertical slabs in x: wall 1 grows out of room 1 (+x), wall 5 out of room 2 (-x).
    assert slab1[:, 0].min() == pytest.approx(3.5) and slab5[:, 0].max() == pytest.approx(3.66)
    assert slab1[:, 0].max() < slab5[:, 0].min()  # disjoint ...
    assert slab5[:, 0].min() - slab1[:, 0].max() == pytest.approx(0.002)  # ... by 2 mm
    # Walls with no neighbour keep the full thickness, outside their room.
    slab0 = world_slab(by_id[0], extents[0])
    assert (slab0[:, 1].min(), slab0[:, 1].max()) == pytest.approx((4.0, 4.2))
    slab3 = world_slab(by_id[3], extents[3])
    assert (slab3[:, 0].min(), slab3[:, 0].max()) == pytest.approx((-2.2, -2.0))
    # Thin walls fit in the gap and keep their thickness.
    thin = G.wall_extents(two_rooms.walls, 0.05)
    assert thin[1] == pytest.approx((0.0, 0.05)) and thin[5] == pytest.approx((0.0, 0.05))


def test_slabs_of_every_wall_pair_are_disjoint_in_a_grid():
    walls = grid_of_rooms(8)
    walls = [replace(w, a=(w.a[0] * 0.95, w.a[1], 0.0), b=(w.b[0] * 0.95, w.b[1], 0.0)) for w in walls]  # gaps 0.7–1 m
    extents = G.wall_extents(walls, 0.5)
    boxes = [world_slab(w, extents[w.id]) for w in walls]  # all axis-aligned here
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            lo = np.maximum(boxes[i].min(axis=0), boxes[j].min(axis=0))
            hi = np.minimum(boxes[i].max(axis=0), boxes[j].max(axis=0))
            overlap = np.clip(hi - lo, 0, None)
            assert overlap[0] * overlap[1] < 1e-6, (walls[i].id, walls[j].id)  # corners may touch, never overlap


# Mitred slabs: a room's walls join at their corners with no notch and no overlap.


def mitred_footprints(walls: list[Wall], thickness: float) -> dict[int, np.ndarray]:
    """Each wall's slab footprint in world xy (the solid's bottom face, made counter-clockwise)."""
    extents = G.wall_extents(walls, thickness)
    joints = G.wall_joints(walls, extents)
    footprints = {}
    for w in walls:
        origin, yaw, _ = G.wall_frame(w)
        quad = to_world(G.wall_solid(w, extents[w.id], joints.get(w.id)), origin, yaw)[:4, :2]
        footprints[w.id] = quad if polygon_area(quad) > 0 else quad[::-1]
    return footprints


def clip(subject: np.ndarray, window: np.ndarray) -> np.ndarray:
    """Sutherland–Hodgman: the part of convex polygon `subject` inside convex CCW `window`."""
    out = list(subject)
    for i in range(len(window)):
        p, q = window[i], window[(i + 1) % len(window)]
        inside = lambda r: (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]) >= 0  # noqa: E731
        points, out = out, []
        for j, r in enumerate(points):
            s = points[j - 1]
            if inside(r) != inside(s):  # the edge s→r crosses the window's edge p→q
                d, e = r - s, q - p
                t = ((p[0] - s[0]) * e[1] - (p[1] - s[1]) * e[0]) / (d[0] * e[1] - d[1] * e[0])
                out.append(s + t * d)
            if inside(r):
                out.append(r)
        if not out:
            return np.zeros((0, 2))
    return np.array(out)


def overlap_area(a: np.ndarray, b: np.ndarray) -> float:
    common = clip(a, b)
    return abs(polygon_area(common)) if len(common) >= 3 else 0.0


def assert_slabs_fill_the_ring(walls: list[Wall], outer: np.ndarray, inner: np.ndarray, thickness: float):
    """The footprints tile the ring between the outer and inner outlines: areas add up
    to the ring's and no two overlap, so there is no gap either."""
    footprints = mitred_footprints(walls, thickness)
    ring = abs(polygon_area(np.asarray(outer, float))) - abs(polygon_area(np.asarray(inner, float)))
    assert sum(abs(polygon_area(f)) for f in footprints.values()) == pytest.approx(ring, rel=1e-9)
    quads = list(footprints.items())
    for i, (id_a, a) in enumerate(quads):
        for id_b, b in quads[i + 1:]:
            assert overlap_area(a, b) < 1e-9, (id_a, id_b)
    corners = np.concatenate(list(footprints.values()))
    for point in outer:  # every outer corner is filled: two slabs end exactly there
        assert np.sum(np.hypot(*(corners - point).T) < 1e-9) == 2, point


def test_mitred_walls_of_a_rectangle_close_every_outside_corner():
    walls = loop_walls([(0.0, 0.0), (4.0, 0.0), (4.0, 3.0), (0.0, 3.0)], flips={1, 2})  # mixed directions
    t = 0.2
    assert_slabs_fill_the_ring(walls, [(-t, -t), (4 + t, -t), (4 + t, 3 + t), (-t, 3 + t)],
                               [(0, 0), (4, 0), (4, 3), (0, 3)], t)
    # Still an 8-vertex prism standing on the floor, its inner face exactly the wall line.
    extents = G.wall_extents(walls, t)
    joints = G.wall_joints(walls, extents)
    for w in walls:
        solid = G.wall_solid(w, extents[w.id], joints[w.id])
        _, length = G.wall_vector(w)
        on_line = solid[np.abs(solid[:, 1]) < 1e-12]
        assert len(solid) == 8 and len(on_line) == 4
        np.testing.assert_allclose(sorted(on_line[:, 0]), [-length / 2] * 2 + [length / 2] * 2)
        assert sorted(solid[:, 2]) == [0.0] * 4 + [2.8] * 4
        np.testing.assert_allclose(sorted(joints[w.id]), [-length / 2 - t, length / 2 + t])


def test_box_faces_still_point_outwards_on_a_mitred_slab():
    walls = loop_walls([(0.0, 0.0), (4.0, 0.0), (4.0, 3.0), (2.0, 3.0), (2.0, 5.0), (0.0, 5.0)])
    extents = G.wall_extents(walls, 0.3)
    joints = G.wall_joints(walls, extents)
    for w in walls:
        vertices = G.wall_solid(w, extents[w.id], joints[w.id])
        centre = vertices.mean(axis=0)
        for face in G.BOX_FACES:
            p = vertices[list(face)]
            normal = np.cross(p[1] - p[0], p[2] - p[1])
            assert np.dot(normal, p.mean(axis=0) - centre) > 0, (w.id, face)


def test_mitred_walls_of_an_l_shaped_room_neither_overlap_at_the_reflex_corner_nor_gap():
    inner = [(0.0, 0.0), (4.0, 0.0), (4.0, 2.0), (2.0, 2.0), (2.0, 4.0), (0.0, 4.0)]
    t = 0.1
    outer = [(-t, -t), (4 + t, -t), (4 + t, 2 + t), (2 + t, 2 + t), (2 + t, 4 + t), (-t, 4 + t)]
    walls = loop_walls(inner[::-1])  # clockwise, as the dataset writes walls
    assert_slabs_fill_the_ring(walls, outer, inner, t)
    # At the reflex corner (2, 2) the outer faces stop short of the wall's end, at x or y = 2 + t.
    extents = G.wall_extents(walls, t)
    joints = G.wall_joints(walls, extents)
    reflex = [w for w in walls if (2.0, 2.0, 0.0) in (w.a, w.b)]
    for w in reflex:
        _, length = G.wall_vector(w)
        assert min(abs(x) for x in joints[w.id]) == pytest.approx(length / 2 - t)


def test_mitred_walls_of_a_tilted_square():
    walls = loop_walls([(0.0, 0.0), (3.0, 4.0), (-1.0, 7.0), (-4.0, 3.0)])  # side 5, counter-clockwise
    t = 0.15
    footprints = mitred_footprints(walls, t)
    assert sum(abs(polygon_area(f)) for f in footprints.values()) == pytest.approx((5 + 2 * t) ** 2 - 25)
    assert all(overlap_area(footprints[i], footprints[j]) < 1e-9 for i in range(4) for j in range(i + 1, 4))


def test_mitred_slabs_of_two_adjacent_rooms_never_intersect(two_rooms):
    footprints = mitred_footprints(two_rooms.walls, 0.2)
    quads = list(footprints.items())
    for i, (id_a, a) in enumerate(quads):
        for id_b, b in quads[i + 1:]:
            assert overlap_area(a, b) < 1e-9, (id_a, id_b)
    # The corners of the two walls between the rooms stay apart by the 2 mm of wall_extents.
    assert footprints[5][:, 0].min() - footprints[1][:, 0].max() == pytest.approx(0.002)


def test_mitred_slabs_in_a_grid_of_rooms_never_intersect():
    walls = grid_of_rooms(8)
    walls = [replace(w, a=(w.a[0] * 0.95, w.a[1], 0.0), b=(w.b[0] * 0.95, w.b[1], 0.0)) for w in walls]
    footprints = list(mitred_footprints(walls, 0.5).values())
    for i in range(len(footprints)):
        for j in range(i + 1, len(footprints)):
            assert overlap_area(footprints[i], footprints[j]) < 1e-9


def test_collinear_neighbours_and_sharp_corners_keep_plain_ends():
    # The south side is two collinear walls: where they meet, each keeps its plain end.
    walls = loop_walls([(0.0, 0.0), (2.0, 0.0), (4.0, 0.0), (4.0, 3.0), (0.0, 3.0)])
    joints = G.wall_joints(walls, G.wall_extents(walls, 0.2))
    assert joints[0][1] == pytest.approx(1.0) and joints[1][0] == pytest.approx(-1.0)
    assert_slabs_fill_the_ring(walls, [(-0.2, -0.2), (4.2, -0.2), (4.2, 3.2), (-0.2, 3.2)],
                               [(0, 0), (4, 0), (4, 3), (0, 3)], 0.2)
    # A needle of a room (a 6° corner at the origin): no mitre spike reaches far out.
    needle = loop_walls([(0.0, 0.0), (5.0, 0.0), (5.0, 0.5)])
    extents = G.wall_extents(needle, 0.2)
    joints = G.wall_joints(needle, extents)
    for w in needle:
        origin, yaw, length = G.wall_frame(w)
        solid = to_world(G.wall_solid(w, extents[w.id], joints[w.id]), origin, yaw)
        reach = [min(np.hypot(*(p[:2] - np.array(w.a[:2]))), np.hypot(*(p[:2] - np.array(w.b[:2])))) for p in solid]
        assert max(reach) <= G.MITRE_LIMIT * 0.2 + 1e-9


def test_walls_of_no_room_have_no_joints_and_stay_boxes():
    chain = loop_walls([(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (0.0, 3.0)])[:2]
    extents = G.wall_extents(chain, 0.2)
    assert G.wall_joints(chain, extents) == {}
    np.testing.assert_array_equal(G.wall_solid(chain[0], extents[0]), G.box(-1.5, 1.5, -0.1, 0.1, 0.0, 2.8))


def test_wall_of_no_room_is_centred_on_its_line():
    chain = loop_walls([(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (0.0, 3.0)])[:2]
    assert G.wall_extents(chain, 0.2) == {0: (-0.1, 0.1), 1: (-0.1, 0.1)}
    assert G.wall_extents([], 0.2) == {}


def test_door_cutter_passes_through_both_walls_and_below_the_floor(two_rooms):
    walls = two_rooms.wall_by_id()
    extents = G.wall_extents(two_rooms.walls, 0.2)
    door = two_rooms.doors[0]
    local = G.cutter_solid(door, walls, extents)
    # In its own frame the cutter is exactly the door wide: the hole is the opening.
    np.testing.assert_allclose([local[:, 0].min(), local[:, 0].max()], [-0.45, 0.45])
    cutter = to_world(local, door.position, G.opening_yaw(door, walls))
    slabs = [world_slab(walls[i], extents[i]) for i in (1, 5)]
    margin = G.CUTTER_MARGIN
    assert cutter[:, 0].min() <= min(s[:, 0].min() for s in slabs) - margin + 1e-9
    assert cutter[:, 0].max() >= max(s[:, 0].max() for s in slabs) + margin - 1e-9
    assert cutter[:, 2].min() == pytest.approx(-margin)  # reaches below the floor: no coplanar bottom
    assert cutter[:, 2].max() == pytest.approx(2.0)  # the door's top, well under the wall's 2.8
    np.testing.assert_allclose([cutter[:, 1].min(), cutter[:, 1].max()], [1.75, 2.65])
    # No cutter face lies in a face of either slab.
    for slab in slabs:
        for axis in range(3):
            for value in (cutter[:, axis].min(), cutter[:, axis].max()):
                assert np.all(np.abs(slab[:, axis] - value) > 1e-4)


def test_window_cutter_spans_exactly_its_height_unless_it_touches_the_top(two_rooms):
    walls = two_rooms.wall_by_id()
    extents = G.wall_extents(two_rooms.walls, 0.2)
    window = two_rooms.windows[0]
    local = G.cutter_solid(window, walls, extents)
    cutter = to_world(local, window.position, G.opening_yaw(window, walls))
    assert (cutter[:, 2].min(), cutter[:, 2].max()) == pytest.approx((0.9, 2.1))
    assert cutter[:, 1].min() < 4.0 - 0.005 and cutter[:, 1].max() > 4.2 + 0.005
    tall = replace(window, position=(1.2, 4.0, 2.2), height=1.2)  # top at 2.8, the wall's top
    cutter = to_world(G.cutter_solid(tall, walls, extents), tall.position, 0.0)
    assert cutter[:, 2].max() == pytest.approx(2.8 + G.CUTTER_MARGIN)


def test_cutter_of_an_opening_on_a_diagonal_wall_follows_the_wall():
    walls = loop_walls([(0.0, 0.0), (3.0, 4.0), (-1.0, 7.0), (-4.0, 3.0)])  # a tilted square, CCW
    by_id = {w.id: w for w in walls}
    extents = G.wall_extents(walls, 0.15)
    window = Window(id=2000, wall0_id=0, wall1_id=-1, position=(1.5, 2.0, 1.5), width=1.0, height=1.0)
    assert L.validate(Scene(walls=walls, windows=[window])) == []
    cutter = to_world(G.cutter_solid(window, by_id, extents), window.position, G.opening_yaw(window, by_id))
    offsets = [G.offset_on_wall(p, by_id[0])[1] for p in cutter]
    assert min(offsets) == pytest.approx(-0.15 - G.CUTTER_MARGIN) and max(offsets) == pytest.approx(G.CUTTER_MARGIN)


def test_cutter_without_walls_is_a_plain_box():
    door = Door(id=1000, wall0_id=5, wall1_id=-1, position=(0.0, 0.0, 1.0), width=0.8, height=2.0)
    np.testing.assert_allclose(G.cutter_solid(door, {}, {}).max(axis=0), [0.4, 0.1, 1.0])


def test_box_faces_point_outwards():
    vertices = G.box(-1.0, 2.0, -0.5, 0.5, 0.0, 3.0)
    centre = vertices.mean(axis=0)
    assert sorted(i for face in G.BOX_FACES for i in face) == sorted(list(range(8)) * 3)
    for face in G.BOX_FACES:
        p = vertices[list(face)]
        normal = np.cross(p[1] - p[0], p[2] - p[1])
        assert np.dot(normal, p.mean(axis=0) - centre) > 0, face


# ---------------------------------------------------------------------------------
# Transforms


def scene_numbers(scene: Scene) -> np.ndarray:
    rows = [[*w.a, *w.b, w.height, 0.0, 0.0] for w in scene.walls]
    rows += [[*o.position, o.width, o.height, 0.0, 0.0, 0.0, 0.0] for o in scene.openings]
    rows += [[*b.position, b.angle_z, *b.scale, 0.0, 0.0] for b in scene.bboxes]
    return np.array(rows)


def test_transform_scene_round_trip(two_rooms):
    scene = replace(two_rooms, bboxes=[BBox(id=3000, cls="sofa", position=(1.0, 2.0, 0.4), angle_z=0.3,
                                            scale=(2.0, 0.9, 0.8))])
    matrix = G.yaw_translation(2.1, (10.5, -3.25, 0.75))
    moved = G.transform_scene(scene, matrix)
    back = G.transform_scene(moved, np.linalg.inv(matrix))
    np.testing.assert_allclose(scene_numbers(back), scene_numbers(scene), rtol=0, atol=1e-9)
    assert [e.id for e in back.entities] == [e.id for e in scene.entities]
    assert back.doors[0].wall_ids == [1, 5]
    # The move itself is right: a point, the box's yaw, lengths and heights.
    expected = matrix[:3, :3] @ np.array(scene.walls[0].a) + matrix[:3, 3]
    np.testing.assert_allclose(moved.walls[0].a, expected, atol=1e-12)
    assert moved.bboxes[0].angle_z == pytest.approx(0.3 + 2.1)
    assert G.wall_vector(moved.walls[1])[1] == pytest.approx(G.wall_vector(scene.walls[1])[1])
    assert moved.walls[0].a[2] == 0.75 and moved.doors[0].position[2] == pytest.approx(1.75)
    assert L.validate(moved) == []  # openings still sit on their walls


def test_yaw_translation_is_a_rigid_transform():
    m = G.yaw_translation(0.5, (1.0, 2.0, 3.0))
    np.testing.assert_allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(m @ [1.0, 0.0, 0.0, 1.0], [1 + math.cos(0.5), 2 + math.sin(0.5), 3.0, 1.0])


def test_transform_scene_refuses_what_would_tilt_walls(two_rooms):
    tilt = np.eye(4)
    tilt[1:3, 1:3] = [[0.0, -1.0], [1.0, 0.0]]  # a quarter turn about x
    with pytest.raises(ValueError, match="only rotate about z"):
        G.transform_scene(two_rooms, tilt)
    with pytest.raises(ValueError, match="only rotate about z"):
        G.transform_scene(two_rooms, np.diag([2.0, 2.0, 2.0, 1.0]))
    with pytest.raises(ValueError, match="4×4"):
        G.transform_scene(two_rooms, np.eye(3))


def test_attach_opening_drops_a_named_wall1_that_is_not_parallel():
    # A door at an outside corner fits on both walls' ends, but no passage runs through both.
    walls = [wall(0, (0.0, 0.0), (4.0, 0.0)), wall(1, (4.0, 0.0), (4.0, 3.0))]
    door = Door(id=1000, wall0_id=0, wall1_id=1, position=(3.9, 0.05, 1.0), width=0.2, height=2.0)
    assert G.attach_opening(door, walls).wall_ids == [0]
    assert "not parallel" in G.check_openings(Scene(walls=walls, doors=[door]))[0].message
