"""The generated floor plans: valid scripts, closed rooms, real sizes, doors on two walls."""

import math

import numpy as np
import pytest

from model_runtime import geometry, language
from model_runtime.synth.layout import generate_layout

SEEDS = range(150)


@pytest.fixture(scope="module")
def layouts():
    return [generate_layout(np.random.default_rng(seed)) for seed in SEEDS] + \
           [generate_layout(np.random.default_rng(seed), "hard") for seed in range(40)]


def test_every_script_parses_with_the_default_checks(layouts):
    for layout in layouts:
        text = language.format(layout.scene)
        scene = language.parse(text)  # raises on an opening off its wall or an overlap
        assert language.format(scene) == text


def test_each_room_is_one_closed_counter_clockwise_loop(layouts):
    for layout in layouts:
        walls = layout.scene.wall_by_id()
        assert len(geometry.find_rooms(layout.scene.walls)) == len(layout.rooms)
        for room in layout.rooms:
            loop = [walls[i] for i in room.wall_ids]
            for w, nxt in zip(loop, loop[1:] + loop[:1]):
                assert w.b == nxt.a  # shared exactly, not merely close
            assert geometry._signed_area(room.polygon) > 0
            assert 2.3 <= loop[0].height <= 3.5


def test_ids_ranges_and_legacy_thickness(layouts):
    for layout in layouts:
        s = layout.scene
        assert [w.id for w in s.walls] == list(range(len(s.walls)))
        assert all(w.thickness == 0.0 and w.a[2] == 0.0 for w in s.walls)
        assert [d.id for d in s.doors] == list(range(1000, 1000 + len(s.doors)))
        assert [o.id for o in s.windows] == list(range(2000, 2000 + len(s.windows)))


def test_doors_between_rooms_sit_midway_between_their_two_walls(layouts):
    seen_inner = 0
    for layout in layouts:
        walls = layout.scene.wall_by_id()
        for d in layout.scene.doors:
            assert d.position[2] == pytest.approx(d.height / 2, abs=1e-3)
            if d.wall1_id < 0:
                continue
            seen_inner += 1
            w0, w1 = walls[d.wall0_id], walls[d.wall1_id]
            assert layout.room_of_wall[w0.id] != layout.room_of_wall[w1.id]
            assert geometry.are_parallel(w0, w1)
            d0, d1 = abs(geometry.offset_on_wall(d.position, w0)[1]), abs(geometry.offset_on_wall(d.position, w1)[1])
            assert d0 == pytest.approx(d1, abs=1e-3)
            assert 0.1 - 1e-3 <= d0 + d1 <= 0.25 + 1e-3  # the wall thickness between the rooms
    assert seen_inner > 100


def test_windows_are_on_exterior_walls_only(layouts):
    for layout in layouts:
        for o in layout.scene.windows:
            assert o.wall1_id == -1
            assert o.position[2] - o.height / 2 >= 0.0
        # no window looks into a neighbouring room: none lies within a wall thickness of another room's wall
        walls = layout.scene.walls
        for o in layout.scene.windows:
            mine = layout.room_of_wall[o.wall0_id]
            for w in walls:
                if layout.room_of_wall[w.id] == mine or not geometry.are_parallel(w, walls[o.wall0_id]):
                    continue
                s, off = geometry.offset_on_wall(o.position, w)
                length = geometry.wall_vector(w)[1]
                assert not (abs(off) < 0.26 and 0 < s < length), (o, w)


def test_the_distribution_is_wide(layouts):
    rooms = {len(layout.rooms) for layout in layouts}
    assert rooms == set(range(1, 9))
    corners = []
    shapes = set()
    for layout in layouts:
        for room in layout.rooms:
            shapes.add(len(room.polygon))
            p = room.polygon
            d = np.roll(p, -1, axis=0) - p
            for k in range(len(d)):
                a, b = d[k - 1], d[k]
                corners.append(math.degrees(math.acos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))
    corners = np.array(corners)
    off_square = np.mean(np.abs(corners - 90) > 2)
    assert 0.01 < off_square < 0.3  # some corners are not 90°, most are
    assert {4, 6}.issubset(shapes) and max(shapes) >= 8  # rectangles, L rooms, and more
    heights = [layout.rooms[0].height for layout in layouts]
    assert min(heights) < 2.5 and max(heights) > 3.3
    areas = [abs(geometry._signed_area(room.polygon)) for layout in layouts for room in layout.rooms]
    assert min(areas) > 1.0 and np.median(areas) > 8 and max(areas) > 30


def test_layout_is_deterministic_by_seed():
    a = generate_layout(np.random.default_rng(5))
    b = generate_layout(np.random.default_rng(5))
    assert language.format(a.scene) == language.format(b.scene)
    assert a.boxes == b.boxes
