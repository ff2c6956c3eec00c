"""Building a script into a room: the issue's two rooms with a door through both walls.

Everything is measured on the evaluated meshes (booleans applied by the depsgraph):
slab bounds against the parameters, rays through the openings, removed volumes,
floors, materials; and a build that replaces its predecessor or fails cleanly.
"""

from __future__ import annotations

import importlib
import math
from pathlib import Path

import bmesh
import bpy
import numpy as np
import pytest
from mathutils import Vector
from mathutils.bvhtree import BVHTree

from raycasting import world_bvh

from model_runtime import geometry, language

# The issue's example, closed into two rooms: wall 1 at x=3.5 and wall 5 at x=3.66
# (the neighbour room's wall), door 1000 through both, a window in wall 0.
ISSUE_ROOMS = (Path(__file__).resolve().parents[1] / "data" / "two_rooms.txt").read_text()
WITH_BOX = ISSUE_ROOMS + ("make_bbox, id=3000, class=sofa, position_x=0.5, position_y=2.0, position_z=0.4, "
                          "angle_z=0.3, scale_x=1.8, scale_y=0.8, scale_z=0.8\n")
THICKNESS = 0.1
MM = 1e-3


# ---------------------------------------------------------------------------------
# Helpers the other test files share


def module(addon, name: str):
    return importlib.import_module(f"{addon.__name__}.{name}")


def objects_of(coll, kind: str) -> dict:
    return {o.scenescript.entity_id: o for o in coll.objects if o.scenescript.kind == kind}


def evaluated_world_verts(obj) -> np.ndarray:
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    matrix = np.array(evaluated.matrix_world)
    evaluated.to_mesh_clear()
    co = co.reshape(-1, 3).astype(float)
    return co @ matrix[:3, :3].T + matrix[:3, 3]


def evaluated_volume(obj) -> float:
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    bm = bmesh.new()
    bm.from_mesh(evaluated.to_mesh())
    evaluated.to_mesh_clear()
    volume = bm.calc_volume(signed=False)
    bm.free()
    return volume


def base_volume(obj) -> float:
    bm = bmesh.new()
    bm.from_mesh(obj.data)
    volume = bm.calc_volume(signed=False)
    bm.free()
    return volume


def ray_hits(tree: BVHTree, start, direction, length: float) -> bool:
    location, *_ = tree.ray_cast(Vector(start), Vector(direction).normalized(), length)
    return location is not None


def wall_normal(wall: language.Wall) -> np.ndarray:
    u, _ = geometry.wall_vector(wall)
    return np.array([-u[1], u[0], 0.0])


def scene_state() -> dict:
    """Everything a failed operation must leave as it was: collections, objects, meshes."""
    meshes = {}
    for mesh in bpy.data.meshes:
        co = np.empty(len(mesh.vertices) * 3, np.float32)
        mesh.vertices.foreach_get("co", co)
        meshes[mesh.name] = (len(mesh.vertices), len(mesh.polygons), co.round(6).tobytes())
    return {
        "collections": sorted((c.name, tuple(sorted(o.name for o in c.objects))) for c in bpy.data.collections),
        "objects": sorted((o.name, o.data.name if o.data else "", tuple(round(v, 6) for r in o.matrix_world for v in r),
                           tuple(m.name for m in o.modifiers)) for o in bpy.data.objects),
        "meshes": meshes,
        "materials": sorted(m.name for m in bpy.data.materials),
    }


# ---------------------------------------------------------------------------------
# Tests


@pytest.fixture
def room(build_room):
    return build_room(ISSUE_ROOMS, name="issue_rooms.txt", thickness=THICKNESS)


def test_one_object_per_entity_and_a_floor_per_room(room):
    kinds = sorted(o.scenescript.kind for o in room.objects)
    assert kinds.count("WALL") == 8 and kinds.count("DOOR") == 1 and kinds.count("WINDOW") == 1
    assert kinds.count("FLOOR") == 2 and "CEILING" not in kinds
    assert {o.name for o in room.objects} >= {f"Wall {i}" for i in range(8)} | {"Door 1000", "Window 2000"}


def wall_local_verts(obj, wall: language.Wall) -> np.ndarray:
    """The evaluated mesh's vertices in the wall's own frame: x along a→b, y across, z up."""
    origin, yaw, _ = geometry.wall_frame(wall)
    c, s = math.cos(yaw), math.sin(yaw)
    return (evaluated_world_verts(obj) - np.array(origin)) @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def loop_neighbours(walls: list[language.Wall]) -> dict[int, tuple[int, int]]:
    """For each wall of a room: the walls that meet it at its a-end and at its b-end."""
    by_id = {w.id: w for w in walls}
    found = {}
    for wall in walls:
        ends = []
        for end in (wall.a, wall.b):
            ends.append(next(o.id for o in walls if o is not wall and end in (o.a, o.b)))
        found[wall.id] = tuple(ends)
    assert set(found) == set(by_id)
    return found


def test_wall_faces_match_parameters_within_a_millimetre(room):
    scene = language.parse(ISSUE_ROOMS)
    extents = geometry.wall_extents(scene.walls, THICKNESS)
    neighbours = loop_neighbours(scene.walls)
    walls = objects_of(room, "WALL")
    for wall in scene.walls:
        local = wall_local_verts(walls[wall.id], wall)
        _, _, length = geometry.wall_frame(wall)
        y0, y1 = extents[wall.id]
        outer_y = y1 if abs(y1) > abs(y0) else y0
        msg = f"wall {wall.id}"
        # Nothing sticks out of the slab's span across the wall, its floor or its top.
        np.testing.assert_allclose([local[:, 1].min(), local[:, 1].max()], [y0, y1], atol=MM, err_msg=msg)
        np.testing.assert_allclose([local[:, 2].min(), local[:, 2].max()], [0.0, wall.height], atol=MM, err_msg=msg)
        # The inner face is the wall line: a to b, from the base to the height.
        inner = local[np.abs(local[:, 1]) < MM]
        np.testing.assert_allclose([inner[:, 0].min(), inner[:, 0].max()], [-length / 2, length / 2],
                                   atol=MM, err_msg=msg)
        # The outer face lies at the extent and runs on over each outside corner by the
        # depth of the wall met there: the mitre that closes the corner.
        outer = local[np.abs(local[:, 1] - outer_y) < MM]
        at_a, at_b = (abs(np.subtract(*extents[n])) for n in neighbours[wall.id])
        np.testing.assert_allclose([outer[:, 0].min(), outer[:, 0].max()], [-length / 2 - at_a, length / 2 + at_b],
                                   atol=MM, err_msg=msg)
    # The two walls between the rooms share the gap and do not intersect.
    assert evaluated_world_verts(walls[1])[:, 0].max() < evaluated_world_verts(walls[5])[:, 0].min()


def test_walls_of_a_room_fill_its_outline_with_no_notch_and_no_overlap(room):
    # Room 1's walls, from outside in: their volumes add up to the ring between the
    # outer outline (grown by each wall's depth) and the floor, times the height.
    scene = language.parse(ISSUE_ROOMS)
    extents = geometry.wall_extents(scene.walls, THICKNESS)
    depth = {i: abs(np.subtract(*extents[i])) for i in range(4)}
    x0, x1, y0, y1 = -2.0 - depth[3], 3.5 + depth[1], 0.1 - depth[2], 4.0 + depth[0]
    ring = (x1 - x0) * (y1 - y0) - 5.5 * 3.9
    walls = objects_of(room, "WALL")
    assert sum(base_volume(walls[i]) for i in range(4)) == pytest.approx(ring * 2.8, rel=1e-5)
    # ... and the corner where walls 0 and 1 meet is filled up to both outer faces.
    corner = np.array([x1, y1, 0.0])
    for wall_id in (0, 1):
        assert np.min(np.linalg.norm(evaluated_world_verts(walls[wall_id]) - corner, axis=1)) < MM


def test_every_built_mesh_is_flat_shaded(build_room):
    coll = build_room(WITH_BOX, name="flat.txt", ceiling=True)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    kinds = set()
    for obj in coll.objects:
        kinds.add(obj.scenescript.kind)
        for mesh in (obj.data, obj.evaluated_get(depsgraph).data):  # also the cut walls
            assert len(mesh.polygons) and not any(p.use_smooth for p in mesh.polygons), obj.name
    assert kinds == {"WALL", "DOOR", "WINDOW", "FLOOR", "CEILING", "BBOX"}


def test_door_passage_is_open_through_both_walls(room):
    walls = objects_of(room, "WALL")
    tree = world_bvh(walls.values())
    # Along the normal of wall 1 (+x), from inside room 1 to inside room 2.
    start, direction = (3.0, 2.2, 1.0), (1.0, 0.0, 0.0)
    assert not ray_hits(tree, start, direction, 1.2), "the door is closed"
    for beside in (2.2 - 0.45 - 0.1, 2.2 + 0.45 + 0.1):
        assert ray_hits(world_bvh([walls[1]]), (3.0, beside, 1.0), direction, 1.2)
        assert ray_hits(world_bvh([walls[5]]), (3.0, beside, 1.0), direction, 1.2)
    assert ray_hits(tree, (3.0, 2.2, 2.2), direction, 1.2), "the wall above the door is gone"


def test_window_is_open_and_the_wall_around_it_closed(room):
    tree = world_bvh([objects_of(room, "WALL")[0]])
    down = (0.0, 1.0, 0.0)
    assert not ray_hits(tree, (1.2, 3.5, 1.5), down, 1.0)
    assert ray_hits(tree, (1.2, 3.5, 0.5), down, 1.0)
    assert ray_hits(tree, (1.2 + 0.8, 3.5, 1.5), down, 1.0)


def test_removed_volume_equals_the_opening(room):
    scene = language.parse(ISSUE_ROOMS)
    extents = geometry.wall_extents(scene.walls, THICKNESS)
    walls = objects_of(room, "WALL")
    cases = [(1, 0.9, 2.0), (5, 0.9, 2.0), (0, 1.4, 1.2)]
    for wall_id, width, height in cases:
        y0, y1 = extents[wall_id]
        expected = width * height * (y1 - y0)
        removed = base_volume(walls[wall_id]) - evaluated_volume(walls[wall_id])
        assert removed == pytest.approx(expected, rel=0.01), f"wall {wall_id}"
    for wall_id in (2, 3, 4, 6, 7):  # no opening: nothing removed
        assert evaluated_volume(walls[wall_id]) == pytest.approx(base_volume(walls[wall_id]), rel=1e-6)


def test_cutters_are_wire_unrendered_locked_children_with_booleans_on_each_wall(room):
    walls, door = objects_of(room, "WALL"), objects_of(room, "DOOR")[1000]
    assert door.parent is walls[1]
    assert door.display_type == "WIRE" and door.hide_render
    assert tuple(door.lock_rotation) == (True, True, True) and tuple(door.lock_scale) == (True, True, True)
    for wall_id in (1, 5):
        mod = walls[wall_id].modifiers["SceneScript cut 1000"]
        assert (mod.type, mod.operation, mod.object, mod.solver) == ("BOOLEAN", "DIFFERENCE", door, "EXACT")
    assert [m.name for m in walls[0].modifiers] == ["SceneScript cut 2000"]
    assert not walls[2].modifiers


def test_materials_walls_floors_and_cut_faces(room):
    wall = objects_of(room, "WALL")[1]
    depsgraph = bpy.context.evaluated_depsgraph_get()
    mesh = wall.evaluated_get(depsgraph).data
    used = {mesh.materials[p.material_index].name for p in mesh.polygons}
    assert used == {"SceneScript Wall", "SceneScript Frame"}  # the passage's faces are the frame
    floor = next(iter(objects_of(room, "FLOOR").values()))
    assert floor.data.materials[0].name == "SceneScript Floor"


def test_floors_follow_the_rooms_and_face_up(room):
    floors = objects_of(room, "FLOOR")
    areas = sorted(sum(p.area for p in f.data.polygons) for f in floors.values())
    assert areas == pytest.approx(sorted([5.5 * 3.9, 3.34 * 3.9]), rel=1e-4)
    for floor in floors.values():
        assert all(p.normal.z > 0.99 for p in floor.data.polygons)
        assert all(abs(v.co.z) < 1e-6 for v in floor.data.vertices)


def test_ceiling_on_request_faces_down(build_room):
    coll = build_room(ISSUE_ROOMS, name="ceiling.txt", ceiling=True)
    ceilings = objects_of(coll, "CEILING")
    assert len(ceilings) == 2
    for ceiling in ceilings.values():
        assert all(p.normal.z < -0.99 for p in ceiling.data.polygons)
        assert all(abs(v.co.z - 2.8) < 1e-6 for v in ceiling.data.vertices)


def test_bbox_is_a_box_of_its_size(build_room):
    coll = build_room(WITH_BOX, name="box.txt")
    box = objects_of(coll, "BBOX")[3000]
    assert box.data.materials[0].name == "SceneScript Furniture"
    local = np.array([v.co[:] for v in box.data.vertices])
    np.testing.assert_allclose(local.max(0) - local.min(0), [1.8, 0.8, 0.8], atol=1e-6)
    assert box.matrix_world.to_euler().z == pytest.approx(0.3, abs=1e-6)
    assert tuple(box.matrix_world.translation) == pytest.approx((0.5, 2.0, 0.4), abs=1e-6)


def test_rebuild_replaces_the_previous_build(build_room):
    build_room(ISSUE_ROOMS, name="issue_rooms.txt")
    first = scene_state()
    coll = build_room(ISSUE_ROOMS, name="issue_rooms.txt")
    assert scene_state() == first  # same names, same meshes: nothing duplicated or left over
    assert not any("." in o.name for o in coll.objects)
    assert len([c for c in bpy.data.collections if c.scenescript_room.is_room]) == 1


def test_rebuild_after_edit_replaces_everything(build_room):
    build_room(ISSUE_ROOMS, name="issue_rooms.txt")
    coll = build_room(ISSUE_ROOMS.replace("make_window", "# make_window"), name="issue_rooms.txt")
    assert not objects_of(coll, "WINDOW")
    assert "Window 2000" not in bpy.data.objects and "Window 2000" not in bpy.data.meshes
    assert not objects_of(coll, "WALL")[0].modifiers


def test_failed_build_leaves_the_scene_exactly_as_it_was(addon, build_room, monkeypatch):
    build_room(ISSUE_ROOMS, name="issue_rooms.txt")
    before = scene_state()
    build = module(addon, "build")

    def broken(*args, **kwargs):
        raise RuntimeError("simulated failure half-way through the build")

    monkeypatch.setattr(build, "place_bbox", broken)  # after walls, cutters, floors are made
    with pytest.raises(RuntimeError, match="simulated failure"):
        build.build_room(bpy.context, language.parse(WITH_BOX), name="issue_rooms")
    assert scene_state() == before
