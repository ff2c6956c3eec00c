"""Parametric editing: changing a parameter rebuilds that object's geometry at once."""

from __future__ import annotations

import numpy as np
import pytest

from model_runtime import geometry, language
from test_build import (ISSUE_ROOMS, THICKNESS, WITH_BOX, base_volume, evaluated_volume, evaluated_world_verts,
                        module, objects_of, ray_hits, world_bvh)

EAST = (1.0, 0.0, 0.0)


@pytest.fixture
def room(build_room):
    return build_room(WITH_BOX, name="edit.txt", thickness=THICKNESS)


def door_open(walls, y: float, z: float = 1.0) -> bool:
    return not ray_hits(world_bvh(walls), (3.0, y, z), EAST, 1.2)


def test_wall_height_rebuilds_the_slab_at_once(room):
    walls = objects_of(room, "WALL")
    walls[1].scenescript.height = 3.1
    assert evaluated_world_verts(walls[1])[:, 2].max() == pytest.approx(3.1, abs=1e-5)
    assert evaluated_world_verts(walls[2])[:, 2].max() == pytest.approx(2.8, abs=1e-5)
    assert door_open([walls[1], walls[5]], 2.2), "the door must still be cut after the wall's rebuild"


def test_door_width_widens_the_passage_through_both_walls(room):
    walls, door = objects_of(room, "WALL"), objects_of(room, "DOOR")[1000]
    assert not door_open([walls[1]], 2.2 + 0.55) and not door_open([walls[5]], 2.2 + 0.55)
    door.scenescript.width = 1.2
    assert door_open([walls[1], walls[5]], 2.2 + 0.55)
    assert not door_open([walls[1]], 2.2 + 0.65)
    extents = geometry.wall_extents(language.parse(ISSUE_ROOMS).walls, THICKNESS)
    for wall_id in (1, 5):
        depth = extents[wall_id][1] - extents[wall_id][0]
        removed = base_volume(walls[wall_id]) - evaluated_volume(walls[wall_id])
        assert removed == pytest.approx(1.2 * 2.0 * depth, rel=0.01)


def test_door_position_moves_the_passage(room):
    walls, door = objects_of(room, "WALL"), objects_of(room, "DOOR")[1000]
    door.scenescript.position = (3.58, 1.0, 1.0)
    assert door_open([walls[1], walls[5]], 1.0)
    assert not door_open([walls[1]], 2.2) and not door_open([walls[5]], 2.2)


def test_door_on_one_wall_only_closes_the_other(room):
    walls, door = objects_of(room, "WALL"), objects_of(room, "DOOR")[1000]
    door.scenescript.wall1_id = -1
    assert "SceneScript cut 1000" not in walls[5].modifiers
    assert door_open([walls[1]], 2.2) and not door_open([walls[5]], 2.2)


def test_moving_a_wall_by_its_parameters_keeps_neighbours_apart(room):
    walls, door = objects_of(room, "WALL"), objects_of(room, "DOOR")[1000]
    door_before = door.matrix_world.copy()
    p = walls[1].scenescript
    p.a = (3.53, 4.0, 0.0)
    p.b = (3.53, 0.1, 0.0)
    x1, x5 = evaluated_world_verts(walls[1])[:, 0], evaluated_world_verts(walls[5])[:, 0]
    assert x1.min() == pytest.approx(3.53, abs=1e-5)
    assert x1.max() < x5.min(), "the slabs of walls 1 and 5 intersect"
    assert x5.max() == pytest.approx(3.66, abs=1e-5)
    # The door stays where it was in the world and still passes through both walls.
    assert np.allclose(np.array(door.matrix_world), np.array(door_before), atol=1e-5)
    assert door_open([walls[1], walls[5]], 2.2)
    # The neighbours' mitres follow: walls 0 and 2 still reach wall 1's new outer face.
    for neighbour in (0, 2):
        assert evaluated_world_verts(walls[neighbour])[:, 0].max() == pytest.approx(x1.max(), abs=1e-5)


def test_wall_edit_updates_the_floor(room):
    floors_before = sorted(sum(p.area for p in f.data.polygons) for f in objects_of(room, "FLOOR").values())
    p = objects_of(room, "WALL")[3].scenescript  # the west wall of room 1, at x=-2
    walls = objects_of(room, "WALL")
    walls[0].scenescript.a = (-2.5, 4.0, 0.0)
    walls[2].scenescript.b = (-2.5, 0.1, 0.0)
    p.a, p.b = (-2.5, 0.1, 0.0), (-2.5, 4.0, 0.0)
    floors = sorted(sum(q.area for q in f.data.polygons) for f in objects_of(room, "FLOOR").values())
    assert floors != floors_before
    assert floors == pytest.approx(sorted([6.0 * 3.9, 3.34 * 3.9]), rel=1e-4)


def test_box_parameters_rebuild_the_box(room):
    box = objects_of(room, "BBOX")[3000]
    box.scenescript.scale = (2.0, 1.0, 0.5)
    box.scenescript.angle_z = 1.0
    local = np.array([v.co[:] for v in box.data.vertices])
    np.testing.assert_allclose(local.max(0) - local.min(0), [2.0, 1.0, 0.5], atol=1e-6)
    assert box.matrix_world.to_euler().z == pytest.approx(1.0, abs=1e-6)


def test_one_edit_is_one_rebuild(addon, room, monkeypatch):
    build = module(addon, "build")
    calls = []
    original = build.rebuild_object
    monkeypatch.setattr(build, "rebuild_object", lambda obj: (calls.append(obj.name), original(obj)))
    objects_of(room, "WALL")[1].scenescript.height = 3.0
    objects_of(room, "DOOR")[1000].scenescript.width = 1.0
    assert calls == ["Wall 1", "Door 1000"]  # writing the parameters back fired nothing more
    assert objects_of(room, "WALL")[1].scenescript.height == pytest.approx(3.0)
