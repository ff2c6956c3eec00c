"""Self-healing links: duplicate, delete, move and undo in the viewport keep a room whole.

The add-on's depsgraph handler re-wires booleans when a room's objects change and
remakes its floors when a wall moves; measured on the evaluated meshes.
"""

from __future__ import annotations

from dataclasses import replace

import bpy
import numpy as np
import pytest
from mathutils import Matrix

from model_runtime import geometry, language
from test_build import ISSUE_ROOMS, THICKNESS, base_volume, evaluated_volume, objects_of

CUT = "SceneScript cut "


@pytest.fixture
def room(build_room):
    return build_room(ISSUE_ROOMS, name="links.txt", thickness=THICKNESS)


def window_volume(wall_id: int, width: float, height: float) -> float:
    extents = geometry.wall_extents(language.parse(ISSUE_ROOMS).walls, THICKNESS)
    y0, y1 = extents[wall_id]
    return width * height * (y1 - y0)


def shift_d(objs, offset) -> list:
    """Duplicate `objs` as Shift+D does, then move the copies by `offset`."""
    view_layer = bpy.context.view_layer
    for obj in view_layer.objects:
        obj.select_set(False)
    for obj in objs:
        obj.hide_viewport = False
        obj.select_set(True)
    view_layer.objects.active = objs[0]
    before = set(bpy.data.objects)
    with bpy.context.temp_override(active_object=objs[0], selected_objects=objs, selected_editable_objects=objs):
        assert bpy.ops.object.duplicate() == {"FINISHED"}
    copies = [o for o in bpy.data.objects if o not in before and o.scenescript.kind in ("WALL", "DOOR", "WINDOW")]
    for copy in copies:
        if copy.parent not in copies:  # a copied wall carries its copied cutters along
            copy.matrix_world = Matrix.Translation(offset) @ copy.matrix_world
    view_layer.update()
    return copies


def cut_modifiers(wall) -> dict:
    return {m.name: m.object for m in wall.modifiers if m.type == "BOOLEAN"}


def test_a_duplicated_window_gets_a_fresh_id_and_cuts_its_wall(room):
    walls, window = objects_of(room, "WALL"), objects_of(room, "WINDOW")[2000]
    wall = walls[window.scenescript.wall0_id]
    cut_before = base_volume(wall) - evaluated_volume(wall)
    (copy,) = shift_d([window], (-2.0, 0.0, 0.0))  # along the wall, clear of the original
    assert copy.scenescript.entity_id == 2001, "the copy takes the next free window id"
    assert cut_modifiers(wall) == {CUT + "2000": window, CUT + "2001": copy}
    removed = base_volume(wall) - evaluated_volume(wall)
    assert removed - cut_before == pytest.approx(window_volume(wall.scenescript.entity_id, 1.4, 1.2), rel=0.01)


def test_deleting_a_cutter_drops_its_modifier_and_closes_the_hole(room):
    walls, window = objects_of(room, "WALL"), objects_of(room, "WINDOW")[2000]
    wall = walls[window.scenescript.wall0_id]
    assert evaluated_volume(wall) < base_volume(wall) - 0.01
    bpy.data.objects.remove(window)
    bpy.context.view_layer.update()
    assert all(m.object is not None for m in wall.modifiers if m.type == "BOOLEAN")
    assert CUT + "2000" not in wall.modifiers
    assert evaluated_volume(wall) == pytest.approx(base_volume(wall), rel=1e-6)


def copy_with_cutters(wall, cutters, offset) -> tuple:
    """What Shift+D of a wall and its cutters makes: copies, the cutters' copies
    parented to the wall's copy, and the wall copy's modifiers still aimed at the
    original cutters (obj.copy() remaps nothing)."""
    collection = wall.users_collection[0]
    wall_copy = wall.copy()
    collection.objects.link(wall_copy)
    cutter_copies = []
    for cutter in cutters:
        copy = cutter.copy()
        collection.objects.link(copy)
        copy.parent = wall_copy
        cutter_copies.append(copy)
    wall_copy.matrix_world = Matrix.Translation(offset) @ wall_copy.matrix_world
    bpy.context.view_layer.update()
    return wall_copy, cutter_copies


def test_a_duplicated_wall_with_its_window_cuts_the_copy(room):
    walls, window = objects_of(room, "WALL"), objects_of(room, "WINDOW")[2000]
    wall = walls[window.scenescript.wall0_id]
    wall_copy, (window_copy,) = copy_with_cutters(wall, [window], (0.0, 3.0, 0.0))
    assert wall_copy.scenescript.entity_id == 8, "the next free wall id"
    assert window_copy.scenescript.entity_id == 2001
    assert window_copy.scenescript.wall0_id == 8, "the copied window pierces the copied wall"
    assert cut_modifiers(wall_copy) == {CUT + "2001": window_copy}
    assert cut_modifiers(wall) == {CUT + "2000": window}
    removed = base_volume(wall_copy) - evaluated_volume(wall_copy)
    assert removed == pytest.approx(window_volume(wall.scenescript.entity_id, 1.4, 1.2), rel=0.01)


def floor_bounds(room) -> np.ndarray:
    co = np.array([v.co[:] for f in objects_of(room, "FLOOR").values() for v in f.data.vertices])
    return np.array([co.min(axis=0), co.max(axis=0)])


def test_moving_a_wall_in_the_viewport_moves_the_floor(room):
    east = objects_of(room, "WALL")[6]  # x = 7.0, the second room's far wall
    before = floor_bounds(room)
    east.location.x += 0.03  # within the corner tolerance: the loop stays closed
    bpy.context.view_layer.update()
    walls = [replace(w, a=(w.a[0] + 0.03, *w.a[1:]), b=(w.b[0] + 0.03, *w.b[1:])) if w.id == 6 else w
             for w in language.parse(ISSUE_ROOMS).walls]
    polygons = np.concatenate([r.polygon for r in geometry.find_rooms(walls)])
    expected = np.array([polygons.min(axis=0), polygons.max(axis=0)])
    after = floor_bounds(room)
    assert after[1, 0] > before[1, 0] + 0.01, "the floor must follow the wall"
    assert after[:, :2] == pytest.approx(expected, abs=1e-5)
    east.location.x += 1.0  # now the corners part: the second room is open, no floor
    bpy.context.view_layer.update()
    assert len(objects_of(room, "FLOOR")) == 1


def test_undo_after_duplicate_restores_the_booleans(room):
    walls, window = objects_of(room, "WALL"), objects_of(room, "WINDOW")[2000]
    wall_name, window_name = walls[window.scenescript.wall0_id].name, window.name
    bpy.ops.ed.undo_push(message="built")
    shift_d([window], (-2.0, 0.0, 0.0))
    bpy.ops.ed.undo_push(message="duplicated")
    assert len(cut_modifiers(bpy.data.objects[wall_name])) == 2
    assert bpy.ops.ed.undo() == {"FINISHED"}
    bpy.context.view_layer.update()
    wall, window = bpy.data.objects[wall_name], bpy.data.objects[window_name]
    assert cut_modifiers(wall) == {CUT + "2000": window}
    assert sorted(objects_of(wall.users_collection[0], "WINDOW")) == [2000]
    removed = base_volume(wall) - evaluated_volume(wall)
    assert removed == pytest.approx(window_volume(wall.scenescript.entity_id, 1.4, 1.2), rel=0.01)
    assert bpy.ops.ed.redo() == {"FINISHED"}
    bpy.context.view_layer.update()
    wall = bpy.data.objects[wall_name]
    assert sorted(m.object.scenescript.entity_id for m in wall.modifiers if m.type == "BOOLEAN") == [2000, 2001]
