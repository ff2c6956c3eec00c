"""Objects → script: an untouched room reads back byte for byte; edits and viewport moves show."""

from __future__ import annotations

import math

import bpy
import pytest

from model_runtime import language
from test_build import ISSUE_ROOMS, WITH_BOX, module, objects_of


@pytest.fixture
def readback(addon):
    return module(addon, "readback")


def script_of(readback, coll) -> str:
    return language.format(readback.read_scene(coll))


def lines(text: str) -> list[str]:
    return text.splitlines()


@pytest.mark.parametrize("script", [ISSUE_ROOMS, WITH_BOX])
def test_round_trip_is_byte_identical(build_room, readback, script):
    coll = build_room(script, name="round.txt")
    assert script_of(readback, coll) == script


def test_awkward_floats_and_extra_fields_survive(build_room, readback):
    script = ISSUE_ROOMS.replace("height=2.8, thickness=0.0\n", "height=2.8000000000000003, thickness=0.0, "
                                 "confidence=0.93\n", 1).replace("position_x=3.58", "position_x=3.5799999999999996")
    assert language.format(language.parse(script)) == script  # canonical, as the dataset's files are
    coll = build_room(script, name="awkward.txt")
    assert script_of(readback, coll) == script


def test_moving_a_wall_in_the_viewport_is_read_back(build_room, readback):
    coll = build_room(ISSUE_ROOMS, name="move.txt")
    objects_of(coll, "WALL")[1].location.x += 0.5
    expected = lines(ISSUE_ROOMS)
    expected[1] = expected[1].replace("a_x=3.5", "a_x=4.0").replace("b_x=3.5", "b_x=4.0")
    expected[8] = expected[8].replace("position_x=3.58", "position_x=4.08")  # the door hangs on wall 1
    assert lines(script_of(readback, coll)) == expected


def test_rotating_and_scaling_a_wall_are_read_back(build_room, readback):
    coll = build_room(ISSUE_ROOMS, name="turn.txt")
    wall = objects_of(coll, "WALL")[2]  # from (3.5, 0.1) to (-2.0, 0.1): midpoint (0.75, 0.1), length 5.5
    wall.rotation_euler.z += math.pi / 2
    wall.scale = (0.5, 1.0, 1.5)
    read = readback.read_scene(coll).wall_by_id()[2]
    assert read.a == pytest.approx((0.75, 0.1 + 5.5 / 4, 0.0), abs=1e-5)
    assert read.b == pytest.approx((0.75, 0.1 - 5.5 / 4, 0.0), abs=1e-5)
    assert read.height == pytest.approx(2.8 * 1.5, abs=1e-5)


def test_moving_and_turning_a_box_is_read_back(build_room, readback):
    coll = build_room(WITH_BOX, name="box.txt")
    box = objects_of(coll, "BBOX")[3000]
    box.location = (1.0, 1.5, 0.4)
    box.rotation_euler.z = 0.8
    read = readback.read_scene(coll).bboxes[0]
    assert read.position == (1.0, 1.5, 0.4)
    assert read.angle_z == pytest.approx(0.8, abs=1e-6)
    assert (read.cls, read.scale) == ("sofa", (1.8, 0.8, 0.8))


def test_a_parameter_edit_reads_back_as_the_typed_value_and_undoing_it_restores_the_line(build_room, readback):
    coll = build_room(ISSUE_ROOMS, name="edit.txt")
    wall = objects_of(coll, "WALL")[1]
    wall.scenescript.height = 3.1
    assert lines(script_of(readback, coll))[1].endswith("height=3.1, thickness=0.0")
    wall.scenescript.height = 2.8
    assert script_of(readback, coll) == ISSUE_ROOMS


def test_update_script_operator_writes_moves_into_the_text(build_room):
    coll = build_room(ISSUE_ROOMS, name="op.txt")
    objects_of(coll, "WALL")[1].location.x += 0.5
    with bpy.context.temp_override(scene=bpy.context.scene):
        assert bpy.ops.scenescript.update_script() == {"FINISHED"}
    text = bpy.data.texts["op.txt"].as_string()
    assert "a_x=4.0, a_y=4.0" in lines(text)[1] and text != ISSUE_ROOMS
    assert lines(text)[0] == lines(ISSUE_ROOMS)[0]


def test_update_script_without_edits_keeps_the_text_as_typed(build_room):
    typed = "# two rooms\n\n" + ISSUE_ROOMS.replace("a_x=-2.0", "a_x=-2.00", 1)
    build_room(typed, name="typed.txt")
    with bpy.context.temp_override(scene=bpy.context.scene):
        assert bpy.ops.scenescript.update_script() == {"FINISHED"}
    assert bpy.data.texts["typed.txt"].as_string() == typed


def test_floors_and_foreign_objects_are_not_entities(build_room, readback):
    coll = build_room(ISSUE_ROOMS, name="plain.txt")
    mesh = bpy.data.meshes.new("stray")
    coll.objects.link(bpy.data.objects.new("stray", mesh))
    assert script_of(readback, coll) == ISSUE_ROOMS


def test_a_duplicated_window_becomes_a_new_window(build_room, readback):
    coll = build_room(ISSUE_ROOMS, name="dup.txt")
    window = objects_of(coll, "WINDOW")[2000]
    copy = window.copy()  # what Shift+D makes: same parameters, same id
    coll.objects.link(copy)
    copy.location.x += 2.0
    windows = readback.read_scene(coll).windows
    assert [w.id for w in windows] == [2000, 2001]
    assert windows[0].position == (1.2, 4.0, 1.5)
    assert windows[1].position == pytest.approx((3.2, 4.0, 1.5), abs=1e-6)
    assert language.parse(language.format(readback.read_scene(coll)), check=False).windows[1].id == 2001

