"""Export: every format written by Blender's exporters and read back by its importers.

What matters is what another tool sees: the openings must be holes (a ray through the
centre of every door and window passes, a ray through the wall beside it does not),
the cutters must be gone, and every face must already be a triangle.
"""

from __future__ import annotations

import json

import bpy
import pytest
from mathutils import Vector
from mathutils.bvhtree import BVHTree

from raycasting import world_bvh

from model_runtime import geometry, language

SOFA = ("make_bbox, id=3000, class=sofa, position_x=1.5, position_y=1.0, position_z=0.4, "
        "angle_z=0.3, scale_x=1.8, scale_y=0.8, scale_z=0.8\n")


@pytest.fixture
def script(two_rooms) -> str:
    """Two rooms with a shared door, a window, and a sofa."""
    return two_rooms + SOFA

IMPORTERS = {
    ".glb": lambda path: bpy.ops.import_scene.gltf(filepath=path),
    ".obj": lambda path: bpy.ops.wm.obj_import(filepath=path),
    ".fbx": lambda path: bpy.ops.import_scene.fbx(filepath=path),
    ".usdc": lambda path: bpy.ops.wm.usd_import(filepath=path),
}


def import_back(path: str) -> list:
    """A fresh, empty file with `path` imported into it; returns the mesh objects."""
    bpy.ops.wm.read_homefile(use_empty=True)
    ext = path[path.rindex("."):]
    assert IMPORTERS[ext](str(path)) == {"FINISHED"}
    return [o for o in bpy.context.scene.objects if o.type == "MESH"]


def opening_rays(scene: language.Scene):
    """For each opening: (opening, ray through its centre, ray through the wall beside it).

    A ray runs along the wall's normal from 0.5 m in front of the wall to 0.5 m behind
    (the door's second wall stands 0.2 m behind the first)."""
    walls = scene.wall_by_id()
    for opening in scene.openings:
        wall = walls[opening.wall0_id]
        u, _ = geometry.wall_vector(wall)
        along = Vector((u[0], u[1], 0.0))
        normal = Vector((-u[1], u[0], 0.0))
        centre = Vector(opening.position)
        beside = centre + along * (opening.width / 2 + 0.25)
        yield opening, (centre - normal * 0.5, normal), (beside - normal * 0.5, normal)


def hits(tree: BVHTree, ray) -> bool:
    origin, direction = ray
    location, *_ = tree.ray_cast(origin, direction, 1.0)
    return location is not None


@pytest.mark.parametrize("ext", list(IMPORTERS))
def test_export_reimports_with_open_openings(build_room, script, addon, tmp_path, ext):
    scene = language.parse(script)
    room = build_room(script)
    kept = {o.name for o in room.all_objects}
    cutters = {o.name for o in room.all_objects if o.scenescript.kind in ("DOOR", "WINDOW")}
    assert len(cutters) == len(scene.openings)
    expected_meshes = len(kept) - len(cutters)

    written = addon.export.export_room(bpy.context, room, tmp_path / f"room{ext}")
    model = str(tmp_path / f"room{ext}")
    assert written[0] == model
    assert all((tmp_path / name).stat().st_size > 0 for name in (f"room{ext}", "room.txt", "room.json"))
    assert {o.name for o in room.all_objects} == kept  # the user's scene keeps its cutters

    imported = import_back(model)
    names = [o.name for o in imported]
    assert len(imported) == expected_meshes, names
    assert not any("Door" in n or "Window" in n for n in names), names  # cutters left out
    assert all(len(p.vertices) == 3 for o in imported for p in o.data.polygons), "not triangulated"

    tree = world_bvh(imported)
    for opening, through, solid in opening_rays(scene):
        assert not hits(tree, through), f"{ext}: opening {opening.id} is closed"
        assert hits(tree, solid), f"{ext}: no wall beside opening {opening.id}"


def test_script_and_json_written_beside(build_room, script, addon, tmp_path):
    room = build_room(script)
    written = addon.export.export_room(bpy.context, room, tmp_path / "out.glb")
    assert written == [str(tmp_path / n) for n in ("out.glb", "out.txt", "out.json")]
    original = language.parse(script)
    text = (tmp_path / "out.txt").read_text()
    assert language.parse(text) == original
    assert text == script  # an untouched room writes back its script exactly
    entities = json.loads((tmp_path / "out.json").read_text())
    assert entities == [language.to_dict(e) for e in original.entities]
    assert {e["command"] for e in entities} == {"make_wall", "make_door", "make_window", "make_bbox"}


def test_script_text_given_is_written_as_is(build_room, script, two_rooms, addon, tmp_path):
    room = build_room(script)
    custom = language.format(language.parse(two_rooms))
    addon.export.export_room(bpy.context, room, tmp_path / "out.obj", script_text=custom)
    assert (tmp_path / "out.txt").read_text() == custom
    assert len(json.loads((tmp_path / "out.json").read_text())) == len(language.parse(two_rooms))
    assert (tmp_path / "out.mtl").is_file()


def test_export_keeps_selection_and_active(build_room, script, addon, tmp_path):
    room = build_room(script)
    view_layer = bpy.context.view_layer
    for obj in view_layer.objects:
        obj.select_set(False)
    chosen = room.objects["Wall 3"]
    chosen.select_set(True)
    view_layer.objects.active = chosen
    addon.export.export_room(bpy.context, room, tmp_path / "room.fbx")
    assert [o.name for o in view_layer.objects if o.select_get()] == ["Wall 3"]
    assert view_layer.objects.active == chosen


def test_blend_keeps_the_room_editable(build_room, script, addon, tmp_path):
    room = build_room(script)
    path = tmp_path / "room.blend"
    addon.export.export_room(bpy.context, room, path)
    with bpy.data.libraries.load(str(path)) as (source, _):
        objects = set(source.objects)
    assert {"Door 1000", "Window 2000", "Wall 0"} <= objects
    assert bpy.data.filepath == ""  # a copy: the open file is not renamed


@pytest.mark.parametrize("name, message", [
    ("room.xyz", "cannot export to '.xyz'"),
    ("room", "cannot export to no extension"),
    ("missing/room.glb", "does not exist"),
])
def test_bad_output_paths_raise_one_line(build_room, script, addon, tmp_path, name, message):
    room = build_room(script)
    with pytest.raises(ValueError) as info:
        addon.export.export_room(bpy.context, room, tmp_path / name)
    assert message in str(info.value) and "\n" not in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_export_operator_writes_the_files(build_room, script, tmp_path):
    build_room(script)
    path = tmp_path / "via_operator.usdc"
    result = bpy.ops.scenescript.export_room(filepath=str(path), format="USDC")
    assert result == {"FINISHED"}
    assert path.is_file() and (tmp_path / "via_operator.txt").is_file()


def test_export_operator_needs_a_room(empty_scene):
    assert not bpy.ops.scenescript.export_room.poll()


def test_export_menu_entry(addon):
    draw_functions = bpy.types.TOPBAR_MT_file_export._dyn_ui_initialize()
    assert addon.export.menu_func_export in draw_functions


def test_ray_helper_sees_a_closed_wall(build_room, script, addon, tmp_path):
    """The ray test can fail: with the cut-outs not applied, the openings are closed."""
    room = build_room(script)
    for obj in room.all_objects:
        for mod in obj.modifiers:
            if mod.type == "BOOLEAN":
                mod.show_viewport = mod.show_render = False
    walls = [o for o in room.all_objects if o.scenescript.kind == "WALL"]
    tree = world_bvh(walls)
    results = [hits(tree, through) for _, through, _ in opening_rays(language.parse(script))]
    assert results and all(results)
