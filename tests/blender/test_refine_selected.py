"""Refinement in Blender: Refine Selected snaps a wall the artist moved back onto the
scan's points; confidence shows on the objects and can colour them; the Refine toggle
of Reconstruct.

The scan is a synthetic apartment (model_runtime.synth, seed 5) whose ground-truth
script and points share one z-up frame, imported as a PLY like an artist's scan. One
outer wall (id 5, at x = 3.5871) is put 0.2 m off its true place, either in the script
(its neighbours' corners moved with it) or dragged in the viewport.
"""

from __future__ import annotations

import math
from dataclasses import replace

import bpy
import numpy as np
import pytest
from mathutils import Vector

from model_runtime import language
from model_runtime.pointcloud import write_ply
from model_runtime.synth import generate_scene
from test_build import scene_state
from test_operators import _CheckingLayout
from test_reconstruct import cloud, files, reconstruct  # noqa: F401 - fixtures

SEED, MOVED, OFFSET = 5, 5, 0.2
CM = 0.01


@pytest.fixture(scope="module")
def synth():
    return generate_scene(SEED)


@pytest.fixture(scope="module")
def scan_file(synth, tmp_path_factory):
    return write_ply(tmp_path_factory.mktemp("refine") / "flat.ply", synth.xyz[synth.good])


@pytest.fixture
def scan(empty_scene, scan_file):
    """The synthetic scan imported as the scene's point cloud."""
    with bpy.context.temp_override(scene=empty_scene, view_layer=bpy.context.view_layer):
        assert bpy.ops.scenescript.import_pointcloud(filepath=str(scan_file)) == {"FINISHED"}
    assert bpy.context.scene.scenescript.point_cloud is not None
    return bpy.context.scene.scenescript.point_cloud


def normal(wall: language.Wall) -> np.ndarray:
    a, b = np.array(wall.a[:2]), np.array(wall.b[:2])
    u = (b - a) / np.linalg.norm(b - a)
    return np.array([-u[1], u[0]])


def moved_script(scene: language.Scene, wall_id: int, offset: float) -> str:
    """The script with one wall `offset` m off along its normal, its corners (and so its
    neighbours' ends) moved with it: a room that is closed, but wrong."""
    wall = scene.wall_by_id()[wall_id]
    shift = normal(wall) * offset
    corners = {wall.a[:2], wall.b[:2]}

    def move(p):
        return (round(p[0] + shift[0], 4), round(p[1] + shift[1], 4), p[2]) if p[:2] in corners else p

    walls = [replace(w, a=move(w.a), b=move(w.b)) for w in scene.walls]
    return language.format(replace(scene, walls=walls))


def build_moved(build_room, synth, offset: float = OFFSET) -> bpy.types.Collection:
    return build_room(moved_script(synth.scene, MOVED, offset), name="flat.txt")


def objects(coll, kind: str) -> dict:
    return {o.scenescript.entity_id: o for o in coll.all_objects if o.scenescript.kind == kind}


def select(*objs) -> None:
    for obj in bpy.context.view_layer.objects:
        obj.select_set(False)
    for obj in objs:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = objs[0] if objs else None


def refine_selected(undo: bool = False):
    with bpy.context.temp_override(scene=bpy.context.scene, view_layer=bpy.context.view_layer):
        return bpy.ops.scenescript.refine_selected("EXEC_DEFAULT", undo)


def read_back(addon, name: str = "flat") -> language.Scene:
    """The room as the add-on reads it back (parameters and viewport moves)."""
    return addon.readback.read_scene(bpy.data.collections[name])


def off_line(wall: language.Wall, true: language.Wall) -> float:
    """How far the true wall's ends are from `wall`'s line (m)."""
    a = np.array(wall.a[:2])
    return max(abs(float((np.array(p[:2]) - a) @ normal(wall))) for p in (true.a, true.b))


def neighbours(scene: language.Scene, wall_id: int) -> set:
    wall = scene.wall_by_id()[wall_id]
    corners = {wall.a[:2], wall.b[:2]}
    return {w.id for w in scene.walls if w.id != wall_id and {w.a[:2], w.b[:2]} & corners}


# ---------------------------------------------------------------------------------
# Refine Selected


@pytest.mark.parametrize("how", ["script", "viewport drag"])
def test_refine_selected_snaps_a_moved_wall_onto_its_points(addon, build_room, synth, scan, how, capfd):
    true = synth.scene.wall_by_id()[MOVED]
    if how == "script":
        coll = build_moved(build_room, synth)
    else:
        coll = build_room(language.format(synth.scene), name="flat.txt")
        objects(coll, "WALL")[MOVED].location.xy += Vector(normal(true) * OFFSET)  # G, X, 0.2
    before = read_back(addon)
    assert off_line(before.wall_by_id()[MOVED], true) == pytest.approx(OFFSET, abs=1e-4)
    select(objects(coll, "WALL")[MOVED])

    assert refine_selected() == {"FINISHED"}
    assert "Refined 1 wall, 0 openings" in capfd.readouterr().out

    after = read_back(addon)
    wall = after.wall_by_id()[MOVED]
    assert off_line(wall, true) < 2 * CM
    assert math.dist(wall.a[:2], true.a[:2]) < 2 * CM and math.dist(wall.b[:2], true.b[:2]) < 2 * CM
    untouched = set(before.wall_by_id()) - neighbours(synth.scene, MOVED) - {MOVED}
    assert len(untouched) >= 8
    for wid in untouched:  # exactly as they were: same line in the script
        assert after.wall_by_id()[wid] == replace(before.wall_by_id()[wid], line=after.wall_by_id()[wid].line)
    for wid in neighbours(synth.scene, MOVED):  # their shared corner followed: the room stays closed
        other = after.wall_by_id()[wid]
        assert min(math.dist(p[:2], q[:2]) for p in (other.a, other.b) for q in (wall.a, wall.b)) < 1e-3
    # The room's Text holds what was built, and the same wall is selected for another click.
    assert language.parse(bpy.data.texts["flat.txt"].as_string()) == after
    coll = bpy.data.collections["flat"]
    new_wall = objects(coll, "WALL")[MOVED]
    assert bpy.context.view_layer.objects.active == new_wall and new_wall.select_get()
    assert [o.name for o in bpy.context.selected_objects] == [new_wall.name]
    # Its confidence comes from the fit; the walls it did not look at stay unknown.
    assert 0.5 < new_wall.scenescript.confidence <= 1.0
    assert all(objects(coll, "WALL")[wid].scenescript.confidence == -1.0 for wid in untouched)


def test_refining_again_keeps_the_wall_where_it_is(addon, build_room, synth, scan):
    coll = build_moved(build_room, synth)
    select(objects(coll, "WALL")[MOVED])
    assert refine_selected() == {"FINISHED"}
    first = read_back(addon).wall_by_id()[MOVED]
    assert refine_selected() == {"FINISHED"}  # the selection was restored: click again
    second = read_back(addon).wall_by_id()[MOVED]
    assert math.dist(first.a[:2], second.a[:2]) < 2 * 1e-3 and math.dist(first.b[:2], second.b[:2]) < 2 * 1e-3


def test_poll_says_what_is_missing(addon, build_room, synth, empty_scene, scan_file):
    coll = build_moved(build_room, synth)
    select(objects(coll, "WALL")[MOVED])
    assert not bpy.ops.scenescript.refine_selected.poll()
    with pytest.raises(RuntimeError, match="Set the scene's point cloud first"):
        refine_selected()
    with bpy.context.temp_override(scene=empty_scene, view_layer=bpy.context.view_layer):
        assert bpy.ops.scenescript.import_pointcloud(filepath=str(scan_file)) == {"FINISHED"}
    select()  # nothing
    with pytest.raises(RuntimeError, match="Select the walls, doors or windows of a built room"):
        refine_selected()
    select(objects(coll, "FLOOR")[0], bpy.context.scene.scenescript.point_cloud)  # not walls or openings
    with pytest.raises(RuntimeError, match="Select the walls, doors or windows of a built room"):
        refine_selected()
    other = build_room(language.format(synth.scene), name="other.txt")
    select(objects(coll, "WALL")[MOVED], objects(other, "WALL")[0])
    with pytest.raises(RuntimeError, match="of one room"):
        refine_selected()
    select(objects(coll, "WALL")[MOVED])
    assert bpy.ops.scenescript.refine_selected.poll()


def test_a_wall_without_points_near_it_is_kept_and_nothing_changes(addon, build_room, synth, scan, capfd):
    coll = build_room(language.format(synth.scene), name="flat.txt")
    wall = objects(coll, "WALL")[MOVED]
    wall.location.xy -= Vector(normal(synth.scene.wall_by_id()[MOVED]) * 3.0)  # out of the flat (normal: in)
    bpy.context.view_layer.update()
    select(wall)
    before, text = scene_state(), bpy.data.texts["flat.txt"].as_string()
    assert refine_selected() == {"CANCELLED"}
    out = capfd.readouterr().out
    assert "Refined 0 walls, 0 openings; kept " in out and f"wall {MOVED}: too few points near it" in out
    assert scene_state() == before and bpy.data.texts["flat.txt"].as_string() == text


def test_a_failed_rebuild_leaves_the_room_and_its_script_as_they_were(addon, build_room, synth, scan, monkeypatch):
    coll = build_moved(build_room, synth)
    select(objects(coll, "WALL")[MOVED])
    before, text = scene_state(), bpy.data.texts["flat.txt"].as_string()

    def broken(*args, **kwargs):
        raise ValueError("the builder broke")

    monkeypatch.setattr(addon.build, "build_room", broken)
    with pytest.raises(RuntimeError) as error:
        refine_selected()
    message = str(error.value).strip()
    assert "Cannot rebuild 'flat': the builder broke" in message and "Traceback" not in message
    assert scene_state() == before and bpy.data.texts["flat.txt"].as_string() == text


def test_refine_selected_is_one_undo_step(addon, build_room, synth, scan):
    coll = build_moved(build_room, synth)
    select(objects(coll, "WALL")[MOVED])
    bpy.ops.ed.undo_push(message="before refining")
    before, text = scene_state(), bpy.data.texts["flat.txt"].as_string()
    moved = tuple(objects(coll, "WALL")[MOVED].scenescript.a)
    assert refine_selected(undo=True) == {"FINISHED"}
    assert scene_state() != before
    assert bpy.ops.ed.undo() == {"FINISHED"}
    assert scene_state() == before and bpy.data.texts["flat.txt"].as_string() == text
    assert tuple(objects(bpy.data.collections["flat"], "WALL")[MOVED].scenescript.a) == pytest.approx(moved)


# ---------------------------------------------------------------------------------
# Confidence on the objects


def with_confidence(synth, values: dict) -> str:
    entities = [replace(e, extra={**e.extra, "confidence": values[e.id]}) if e.id in values else e
                for e in synth.scene.entities]
    return language.format(entities)


def test_confidence_shows_on_the_objects_and_survives_the_round_trip(addon, build_room, synth, empty_scene):
    source = with_confidence(synth, {0: "0.87", 1: "0.2", 1000: "0.5"})
    coll = build_room(source, name="flat.txt")
    walls = objects(coll, "WALL")
    assert walls[0].scenescript.confidence == pytest.approx(0.87)
    assert walls[1].scenescript.confidence == pytest.approx(0.2)
    assert walls[2].scenescript.confidence == -1.0  # the script says nothing
    assert objects(coll, "DOOR")[1000].scenescript.confidence == pytest.approx(0.5)

    drawn = []
    select(walls[0])
    bpy.types.SCENESCRIPT_PT_selected.draw(type("PanelSelf", (), {"layout": _CheckingLayout(drawn)})(), bpy.context)
    assert ("label", "Confidence 0.87") in drawn and ("operator", "scenescript.refine_selected") in drawn
    drawn.clear()
    select(walls[2])
    bpy.types.SCENESCRIPT_PT_selected.draw(type("PanelSelf", (), {"layout": _CheckingLayout(drawn)})(), bpy.context)
    assert not [d for d in drawn if d[1].startswith("Confidence")]

    with bpy.context.temp_override(scene=bpy.context.scene, view_layer=bpy.context.view_layer):
        assert bpy.ops.scenescript.update_script() == {"FINISHED"}
    assert bpy.data.texts["flat.txt"].as_string() == source
    walls[0].scenescript.height = 2.9  # an edit: the line is rewritten, its confidence kept
    with bpy.context.temp_override(scene=bpy.context.scene, view_layer=bpy.context.view_layer):
        assert bpy.ops.scenescript.update_script() == {"FINISHED"}
    line = bpy.data.texts["flat.txt"].as_string().splitlines()[0]
    assert "height=2.9" in line and line.endswith("confidence=0.87")


def test_colour_by_confidence_colours_walls_and_openings(addon, build_room, synth, empty_scene):
    colour = addon.build.confidence_color
    assert colour(0.0) == (1.0, 0.0, 0.0, 1.0) and colour(0.5) == (1.0, 1.0, 0.0, 1.0)
    assert colour(1.0) == (0.0, 1.0, 0.0, 1.0) and colour(-1.0) == addon.build.NO_CONFIDENCE_COLOR

    coll = build_room(with_confidence(synth, {0: "0.87", 1: "0.2", 1000: "0.5"}), name="flat.txt")
    walls, door = objects(coll, "WALL"), objects(coll, "DOOR")[1000]
    assert tuple(walls[0].color) == pytest.approx((1.0, 1.0, 1.0, 1.0))
    coll.scenescript_room.confidence_colors = True
    assert tuple(walls[0].color) == pytest.approx((0.26, 1.0, 0.0, 1.0))  # mostly green
    assert tuple(walls[1].color) == pytest.approx((1.0, 0.4, 0.0, 1.0))  # mostly red
    assert tuple(walls[2].color) == pytest.approx(addon.build.NO_CONFIDENCE_COLOR)  # grey: unknown
    assert tuple(door.color) == pytest.approx((1.0, 1.0, 0.0, 1.0))
    assert tuple(objects(coll, "FLOOR")[0].color) == pytest.approx((1.0, 1.0, 1.0, 1.0))  # no confidence of its own

    build_room(with_confidence(synth, {0: "0.1"}), name="flat.txt")  # a rebuild keeps the colours on
    coll = bpy.data.collections["flat"]
    assert coll.scenescript_room.confidence_colors
    assert tuple(objects(coll, "WALL")[0].color) == pytest.approx((1.0, 0.2, 0.0, 1.0))
    coll.scenescript_room.confidence_colors = False
    assert all(tuple(o.color) == pytest.approx((1.0, 1.0, 1.0, 1.0)) for o in objects(coll, "WALL").values())


def test_the_panels_draw_the_refine_toggle_and_the_colour_toggle(addon, build_room, synth, scan):
    build_room(language.format(synth.scene), name="flat.txt")
    drawn = []
    for panel in ("pointcloud", "room"):
        getattr(bpy.types, f"SCENESCRIPT_PT_{panel}").draw(
            type("PanelSelf", (), {"layout": _CheckingLayout(drawn)})(), bpy.context)
    assert ("prop", "refine") in drawn and ("prop", "confidence_colors") in drawn
    assert ("operator", "scenescript.reconstruct") in drawn


# ---------------------------------------------------------------------------------
# Reconstruct with and without refinement


@pytest.mark.parametrize("refine", [False, True])
def test_reconstruct_builds_with_refine_off_and_on(addon, cloud, files, refine):  # noqa: F811 - fixtures
    settings = bpy.context.scene.scenescript_reconstruct
    assert settings.refine  # on by default
    settings.refine, settings.method = refine, "network"  # the toggle applies to the network's scene
    assert reconstruct(files / "walls.npz") == {"FINISHED"}
    script = language.parse(bpy.data.texts["room.txt"].as_string())
    assert len(script.walls) > 0
    scored = [e.extra.get("confidence") is not None for e in script.entities]
    assert all(scored) if refine else not any(scored)
    values = [o.scenescript.confidence for o in bpy.data.collections["room"].all_objects
              if o.scenescript.kind in ("WALL", "DOOR", "WINDOW")]
    assert values and all((0.0 <= v <= 1.0) if refine else v == -1.0 for v in values)


def test_the_command_line_takes_no_refine(addon):
    parser = addon.cli.build_parser()
    assert parser.parse_args(["reconstruct", "scan.ply", "-o", "room.glb"]).refine
    assert not parser.parse_args(["reconstruct", "scan.ply", "-o", "room.glb", "--no-refine"]).refine


@pytest.mark.parametrize("window_id", [2002, 2003])
def test_refine_selected_snaps_a_window_dragged_along_its_wall_back_onto_its_hole(addon, build_room, synth,
                                                                                 scan, window_id, capfd):
    # The artist drags a window 0.7 m along its wall (as the network often places one): the
    # fit around that place finds the wall's edge of the hole, not the hole; the refinement
    # looks along the wall for the nearest window hole and takes it.
    true = {w.id: w for w in synth.scene.windows}[window_id]
    wall = synth.scene.wall_by_id()[true.wall0_id]
    a, b = np.array(wall.a[:2]), np.array(wall.b[:2])
    along = (b - a) / np.linalg.norm(b - a)
    coll = build_room(language.format(synth.scene), name="flat.txt")
    objects(coll, "WINDOW")[window_id].location.xy += Vector(along * 0.7)
    moved = {w.id: w for w in read_back(addon).windows}[window_id]
    assert math.dist(moved.position[:2], true.position[:2]) == pytest.approx(0.7, abs=1e-3)
    select(objects(coll, "WINDOW")[window_id])

    assert refine_selected() == {"FINISHED"}
    assert "Refined 0 walls, 1 opening" in capfd.readouterr().out
    got = {w.id: w for w in read_back(addon).windows}[window_id]
    assert math.dist(got.position[:2], true.position[:2]) < 3 * CM
    assert got.width == pytest.approx(true.width, abs=3 * CM) and got.height == pytest.approx(true.height, abs=3 * CM)
