"""The operators as an artist meets them: build (strict and lenient), update, load, save, undo, UI."""

from __future__ import annotations

import bpy
import pytest

from test_build import ISSUE_ROOMS, objects_of, scene_state

BAD = ISSUE_ROOMS.replace("height=2.8", "height=abc", 1) + "make_sofa, id=3000\n"  # lines 1 and 11 are bad


def use_text(name: str, source: str):
    text = bpy.data.texts.get(name) or bpy.data.texts.new(name)
    text.from_string(source)
    bpy.context.scene.scenescript.text = text
    return text


def run(op, *args, **kwargs):
    with bpy.context.temp_override(scene=bpy.context.scene, view_layer=bpy.context.view_layer):
        return op(*args, **kwargs)


def rooms() -> list:
    return [c for c in bpy.data.collections if c.scenescript_room.is_room]


def test_bad_script_reports_every_bad_line_and_leaves_the_scene_untouched(build_room):
    build_room(ISSUE_ROOMS, name="bad.txt")  # a room already there, from the good version
    before = scene_state()
    use_text("bad.txt", BAD)
    with pytest.raises(RuntimeError) as failure:
        run(bpy.ops.scenescript.build_room)
    message = str(failure.value)
    assert "line 1: 'height' must be a number, got 'abc'" in message
    assert "line 11: unknown command 'make_sofa'" in message
    assert "line 10" in message  # the window's wall 0 is gone with line 1
    assert "Traceback" not in message
    assert scene_state() == before


def test_skip_bad_lines_builds_the_good_ones_and_says_how_many_were_skipped(empty_scene, capfd):
    use_text("bad.txt", BAD)
    bpy.context.scene.scenescript.skip_bad_lines = True
    assert run(bpy.ops.scenescript.build_room) == {"FINISHED"}
    (coll,) = rooms()
    assert sorted(objects_of(coll, "WALL")) == [1, 2, 3, 4, 5, 6, 7]
    assert list(objects_of(coll, "DOOR")) == [1000] and not objects_of(coll, "WINDOW")
    assert "skipped 3 bad line(s)" in capfd.readouterr().out


def test_a_long_bad_script_reports_a_bounded_number_of_lines(empty_scene):
    text = bpy.data.texts.new("junk.txt")
    text.from_string("".join(f"junk line {i}\n" for i in range(500)))
    bpy.context.scene.scenescript.text = text
    with pytest.raises(RuntimeError) as failure:
        run(bpy.ops.scenescript.build_room)
    message = str(failure.value)
    assert "line 1: unknown command 'junk line 0'" in message and "and 475 more" in message
    assert "line 500:" not in message and "500 bad line(s)" in message


@pytest.mark.parametrize("source", ["", "\n\n# only a comment\n"])
def test_a_script_without_entities_builds_nothing(empty_scene, source):
    use_text("empty.txt", source)
    before = scene_state()
    with pytest.raises(RuntimeError, match="no entities to build"):
        run(bpy.ops.scenescript.build_room)
    assert scene_state() == before


def test_build_needs_a_script(empty_scene):
    assert not bpy.ops.scenescript.build_room.poll()
    assert not bpy.ops.scenescript.update_script.poll()


def test_build_operator_replaces_its_room(empty_scene):
    use_text("twice.txt", ISSUE_ROOMS)
    run(bpy.ops.scenescript.build_room)
    first = scene_state()
    run(bpy.ops.scenescript.build_room)
    assert scene_state() == first and len(rooms()) == 1


def test_build_is_one_undo_step(empty_scene):
    use_text("undo.txt", ISSUE_ROOMS)
    bpy.ops.ed.undo_push(message="before the build")
    before = scene_state()
    assert run(bpy.ops.scenescript.build_room, "EXEC_DEFAULT", True) == {"FINISHED"}  # True: push an undo step
    built = scene_state()
    assert len(rooms()) == 1
    assert bpy.ops.ed.undo() == {"FINISHED"}
    assert scene_state() == before and not rooms()
    assert bpy.ops.ed.redo() == {"FINISHED"}
    assert scene_state() == built
    # After undo/redo the cutters still drive their walls' booleans.
    walls = objects_of(rooms()[0], "WALL")
    assert walls[5].modifiers["SceneScript cut 1000"].object == bpy.data.objects["Door 1000"]


def test_load_and_save_a_script(empty_scene, tmp_path):
    source = tmp_path / "my_room.txt"
    source.write_text(ISSUE_ROOMS, encoding="utf-8")
    assert run(bpy.ops.scenescript.load_script, filepath=str(source)) == {"FINISHED"}
    text = bpy.context.scene.scenescript.text
    assert (text.name, text.as_string()) == ("my_room.txt", ISSUE_ROOMS)
    assert run(bpy.ops.scenescript.build_room) == {"FINISHED"}
    assert rooms()[0].name == "my_room"
    target = tmp_path / "saved.txt"
    assert run(bpy.ops.scenescript.save_script, filepath=str(target)) == {"FINISHED"}
    assert target.read_bytes() == ISSUE_ROOMS.encode()


@pytest.mark.parametrize("content, reason", [
    (b"\x00\x01PK binary", "binary"),
    (b"make_wall, id=0 \xff\xfe", "not UTF-8"),
    (None, "No such file"),
])
def test_loading_a_bad_file_is_an_error_and_changes_nothing(empty_scene, tmp_path, content, reason):
    path = tmp_path / "bad.txt"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(RuntimeError, match=reason):
        run(bpy.ops.scenescript.load_script, filepath=str(path))
    assert len(bpy.data.texts) == 0 and bpy.context.scene.scenescript.text is None


def test_saving_into_a_missing_folder_is_an_error(empty_scene, tmp_path):
    use_text("s.txt", ISSUE_ROOMS)
    with pytest.raises(RuntimeError, match="s.txt|No such file"):
        run(bpy.ops.scenescript.save_script, filepath=str(tmp_path / "nope" / "s.txt"))


def test_new_script_becomes_the_current_script(empty_scene):
    assert run(bpy.ops.scenescript.new_script) == {"FINISHED"}
    text = bpy.context.scene.scenescript.text
    assert text is not None and text.as_string().startswith("#")


def test_sidebar_tab_menu_entry_and_file_handler_are_registered(addon):
    main = bpy.types.SCENESCRIPT_PT_main
    assert (main.bl_space_type, main.bl_region_type, main.bl_category) == ("VIEW_3D", "UI", "SceneScript")
    for child in ("pointcloud", "script", "room", "selected", "export"):
        assert getattr(bpy.types, f"SCENESCRIPT_PT_{child}").bl_parent_id == "SCENESCRIPT_PT_main"
    handler = bpy.types.SCENESCRIPT_FH_pointcloud
    assert handler.bl_import_operator == "scenescript.import_pointcloud"
    assert {".ply", ".pcd", ".xyz", ".csv", ".gz"} <= set(handler.bl_file_extensions.split(";"))
    import_menu = [f.__name__ for f in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()]
    assert "menu_import" in import_menu


def test_edit_update_rebuild_keeps_the_edit(build_room):
    coll = build_room(ISSUE_ROOMS, name="loop.txt")
    objects_of(coll, "DOOR")[1000].scenescript.width = 1.2
    objects_of(coll, "WALL")[4].location.y += 0.25  # moved in the viewport
    run(bpy.ops.scenescript.update_script)
    script = bpy.data.texts["loop.txt"].as_string()
    assert "width=1.2, height=2.0" in script and "a_y=4.25" in script
    assert run(bpy.ops.scenescript.build_room) == {"FINISHED"}
    (coll,) = rooms()
    assert objects_of(coll, "DOOR")[1000].scenescript.width == pytest.approx(1.2)
    assert tuple(objects_of(coll, "WALL")[4].scenescript.a) == pytest.approx((3.66, 4.25, 0.0))
    run(bpy.ops.scenescript.update_script)
    assert bpy.data.texts["loop.txt"].as_string() == script  # stable: a second round trip changes nothing


class _CheckingLayout:
    """Stands in for a UI layout (there is none headless): checks each property and operator drawn."""

    def __init__(self, drawn):
        self.drawn = drawn

    def _same(self, *args, **kwargs):
        return self

    row = column = box = split = _same

    def label(self, **kwargs):
        self.drawn.append(("label", kwargs.get("text", "")))

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, f"no property {name!r} on {data}"
        self.drawn.append(("prop", name))

    def template_ID(self, data, name, new="", **kwargs):
        assert name in data.bl_rna.properties and (not new or hasattr(bpy.ops.scenescript, new.split(".")[1]))
        self.drawn.append(("template_ID", name))

    def operator(self, idname, **kwargs):
        module, name = idname.split(".")
        assert module == "scenescript" and name in dir(bpy.ops.scenescript), f"no operator {idname}"
        self.drawn.append(("operator", idname))


def test_every_panel_draws_real_properties_and_operators(build_room):
    coll = build_room(ISSUE_ROOMS, name="ui.txt")
    drawn = []
    for obj in (objects_of(coll, "WALL")[1], objects_of(coll, "DOOR")[1000], objects_of(coll, "FLOOR")[0]):
        bpy.context.view_layer.objects.active = obj
        for panel in ("main", "pointcloud", "script", "room", "selected", "export"):
            cls = getattr(bpy.types, f"SCENESCRIPT_PT_{panel}")
            if hasattr(cls, "poll") and not cls.poll(bpy.context):
                continue
            cls.draw(type("PanelSelf", (), {"layout": _CheckingLayout(drawn)})(), bpy.context)
    ops = {d[1] for d in drawn if d[0] == "operator"}
    assert ops >= {"scenescript.import_pointcloud", "scenescript.load_script", "scenescript.save_script",
                   "scenescript.build_room", "scenescript.update_script", "scenescript.export_room"}
    props = {d[1] for d in drawn if d[0] == "prop"}
    assert props >= {"thickness", "ceiling", "solver", "skip_bad_lines", "point_size", "a", "b", "height",
                     "wall0_id", "wall1_id", "position", "width"}
    assert ("label", "Room: ui") in drawn
