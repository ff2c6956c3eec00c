"""Reconstruct in Blender: an imported cloud → the network (or the points alone, or
both: the Method) → a script Text and a built room.

Random tiny weights (tests/core/tiny_scenescript.py) test the pipeline, not accuracy:
biased so that one set always writes walls, one always stops at once (no walls). The
weights are made in a subprocess, so torch never loads into this Blender process. The
Geometric and Hybrid methods read a synthetic apartment (model_runtime.synth).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest

from model_runtime import language, predict
from model_runtime.pointcloud import write_ply
from model_runtime.synth import generate_scene
from test_build import scene_state
from test_operators import _CheckingLayout

ROOT = Path(__file__).resolve().parents[2]

MAKE_WEIGHTS = """
import sys
sys.path.insert(0, "tests/core")
from model_runtime.model import codec
from tiny_scenescript import box_room, save_tiny
from model_runtime.pointcloud import write_ply
folder = sys.argv[1]
save_tiny(f"{folder}/walls.npz", seed=5, command_bias={codec.STOP: -20.0, codec.WALL: 20.0})
save_tiny(f"{folder}/silent.npz", seed=1, command_bias={codec.STOP: 30.0})
write_ply(f"{folder}/room.ply", box_room(seed=1))
"""


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Path:
    """walls.npz (junk walls, never STOP), silent.npz (STOP at once), room.ply (a scanned box room)."""
    folder = tmp_path_factory.mktemp("reconstruct")
    done = subprocess.run([sys.executable, "-c", MAKE_WEIGHTS, str(folder)], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    (folder / "garbage.npz").write_bytes(bytes(range(256)) * 4)
    return folder


@pytest.fixture
def cloud(empty_scene, files):
    """room.ply imported as a point-cloud object, selected and active."""
    with bpy.context.temp_override(scene=empty_scene, view_layer=bpy.context.view_layer):
        assert bpy.ops.scenescript.import_pointcloud(filepath=str(files / "room.ply")) == {"FINISHED"}
    obj = bpy.context.view_layer.objects.active
    assert obj is not None and obj.name == "room"
    return obj


def reconstruct(weights: Path, mode: str = "EXEC_DEFAULT"):
    bpy.context.scene.scenescript_reconstruct.weights = str(weights)
    with bpy.context.temp_override(scene=bpy.context.scene, view_layer=bpy.context.view_layer):
        return bpy.ops.scenescript.reconstruct(mode)


def room_walls(name: str) -> list:
    coll = bpy.data.collections[name]
    return [o for o in coll.all_objects if o.scenescript.kind == "WALL"]


@pytest.mark.parametrize("mode", ["EXEC_DEFAULT", "INVOKE_DEFAULT"])  # no window: invoke runs it here too
def test_reconstruct_writes_the_script_and_builds_the_room(addon, cloud, files, mode):
    assert reconstruct(files / "walls.npz", mode) == {"FINISHED"}
    text = bpy.data.texts["room.txt"]
    assert bpy.context.scene.scenescript.text == text
    script = language.parse(text.as_string())  # strict: a script the builder can rebuild
    assert len(script.walls) > 0
    coll = bpy.data.collections["room"]
    assert coll.scenescript_room.is_room and coll.scenescript_room.text_name == "room.txt"
    assert sorted(o.scenescript.entity_id for o in room_walls("room")) == sorted(w.id for w in script.walls)
    assert "room" in bpy.data.objects  # the cloud is kept


def test_a_second_reconstruct_replaces_the_first(addon, cloud, files):
    assert reconstruct(files / "walls.npz") == {"FINISHED"}
    first = len(room_walls("room"))
    assert reconstruct(files / "walls.npz") == {"FINISHED"}
    assert len(room_walls("room")) == first
    assert [t.name for t in bpy.data.texts] == ["room.txt"]
    assert len([c for c in bpy.data.collections if c.scenescript_room.is_room]) == 1


def test_the_cloud_is_read_in_world_space(addon, cloud):
    local = addon.reconstruct.cloud_points(cloud)
    cloud.location = (1.0, -2.0, 0.5)
    cloud.rotation_euler = (0.0, 0.0, np.pi / 2)
    bpy.context.view_layer.update()
    world = addon.reconstruct.cloud_points(cloud)
    expected = np.stack([-local[:, 1] + 1.0, local[:, 0] - 2.0, local[:, 2] + 0.5], 1)
    np.testing.assert_allclose(world, expected, atol=1e-4)


@pytest.mark.parametrize("weights, reason", [
    ("silent.npz", "found no walls"),                # the network stops at once
    ("garbage.npz", "not a readable .npz"),          # not weights at all
])
def test_failures_report_one_line_and_leave_the_scene_as_it_was(addon, cloud, files, weights, reason):
    bpy.context.scene.scenescript_reconstruct.method = "network"  # the network's own failures
    before = scene_state()
    texts = [t.name for t in bpy.data.texts]
    with pytest.raises(RuntimeError) as error:  # an operator that reports ERROR raises from Python
        reconstruct(files / weights)
    message = str(error.value).strip()
    assert reason in message and len(message.splitlines()) == 1, message
    assert "Traceback" not in message
    assert scene_state() == before
    assert [t.name for t in bpy.data.texts] == texts
    assert bpy.context.scene.scenescript.text is None


def test_poll_explains_what_is_missing(addon, empty_scene, cloud, files):
    bpy.context.scene.scenescript_reconstruct.weights = str(files / "missing.npz")
    with pytest.raises(RuntimeError, match="No weights at .*missing.npz"):
        bpy.ops.scenescript.reconstruct()
    bpy.context.scene.scenescript_reconstruct.weights = str(files / "walls.npz")
    assert bpy.ops.scenescript.reconstruct.poll()
    bpy.context.view_layer.objects.active = None
    bpy.context.scene.scenescript.point_cloud = None
    with pytest.raises(RuntimeError, match="Select a point cloud"):
        bpy.ops.scenescript.reconstruct()


def test_cancelling_while_decoding_builds_nothing(addon, cloud, files, monkeypatch):
    """Esc sets the job's cancel flag; the worker stops at its next decoded line."""
    seen = []

    class EscWhileDecoding(addon.reconstruct.Job):
        def progress(self, fraction, text):
            going_on = super().progress(fraction, text)  # raises Cancelled once cancelled
            seen.append(text)
            if text == "decoding: line 3":
                self.cancel()  # Esc, between two decoded lines
            return going_on

    monkeypatch.setattr(addon.reconstruct, "Job", EscWhileDecoding)
    before = scene_state()
    assert reconstruct(files / "walls.npz") == {"CANCELLED"}
    assert seen[-1] == "decoding: line 3"  # it stopped at the next line
    assert scene_state() == before
    assert len(bpy.data.texts) == 0 and not any(c.scenescript_room.is_room for c in bpy.data.collections)


def test_the_worker_thread_gives_the_same_script(addon, cloud, files):
    job_class = addon.reconstruct.Job
    points = addon.reconstruct.cloud_points(cloud)
    here = job_class(points, name="a", weights=files / "walls.npz", backend="numpy")
    here.run()
    worker = job_class(points, name="b", weights=files / "walls.npz", backend="numpy")
    worker.start()
    messages = []
    while not messages or messages[-1][0] == "progress":
        messages.append(worker.messages.get(timeout=60))
    progress = [value[0] for kind, value in messages if kind == "progress"]
    assert progress == sorted(progress) and progress[-1] == 1.0
    kind, (scene, info) = messages[-1]
    assert kind == "done"
    assert language.format(scene) == language.format(addon.reconstruct.outcome(here.take())[1][0])


def test_a_job_cancelled_before_it_starts_loads_nothing(addon, files):
    job = addon.reconstruct.Job(np.zeros((10, 3), np.float32), name="x", weights=files / "garbage.npz",
                                backend="numpy")
    job.cancel()
    job.run()
    assert addon.reconstruct.outcome(job.take()) == ("cancelled", None)  # not the garbage weights' error


def test_predict_stops_when_its_progress_callback_says_so(addon, cloud, files):
    """The callback contract the operator relies on: False stops it, with Cancelled."""
    from model_runtime import predict

    points = addon.reconstruct.cloud_points(cloud)
    calls = []

    def stop_at_second_line(fraction, text):
        calls.append((fraction, text))
        return text != "decoding: line 2"

    with pytest.raises(predict.Cancelled):
        predict.predict_scan(points, weights=files / "walls.npz", progress=stop_at_second_line)
    assert [text for _, text in calls][-3:] == ["encoded the scan", "decoding: line 1", "decoding: line 2"]
    fractions = [f for f, _ in calls]
    assert fractions == sorted(fractions) and 0.0 <= fractions[0] and fractions[-1] < 1.0


# ---------------------------------------------------------------------------------
# The Method: Network, Geometric (no weights), Hybrid

SYNTH_SEED = 1  # a small apartment: about 50,000 points


@pytest.fixture(scope="module")
def synth_file(tmp_path_factory) -> Path:
    synth = generate_scene(SYNTH_SEED)
    return write_ply(tmp_path_factory.mktemp("methods") / "flat.ply", synth.xyz[synth.good])


@pytest.fixture
def synth_cloud(empty_scene, synth_file):
    """The synthetic apartment imported as a point-cloud object, selected and active."""
    with bpy.context.temp_override(scene=empty_scene, view_layer=bpy.context.view_layer):
        assert bpy.ops.scenescript.import_pointcloud(filepath=str(synth_file)) == {"FINISHED"}
    obj = bpy.context.view_layer.objects.active
    assert obj is not None and obj.name == "flat"
    return obj


def test_the_methods_are_the_cores_and_the_default_is_theirs(addon, empty_scene):
    settings = bpy.context.scene.scenescript_reconstruct
    assert settings.method == predict.DEFAULT_METHOD
    items = settings.bl_rna.properties["method"].enum_items
    assert tuple(item.identifier for item in items) == predict.METHODS
    assert all(item.description for item in items)


@pytest.mark.parametrize("mode", ["EXEC_DEFAULT", "INVOKE_DEFAULT"])
def test_geometric_builds_the_room_without_any_weights(addon, synth_cloud, files, mode, monkeypatch, capfd):
    def no_weights(*args):
        raise AssertionError("the geometric method loaded weights")

    monkeypatch.setattr(addon.reconstruct, "load_backend", no_weights)
    bpy.context.scene.scenescript_reconstruct.method = "geometric"
    assert reconstruct(files / "missing.npz", mode) == {"FINISHED"}
    script = language.parse(bpy.data.texts["flat.txt"].as_string())
    expected, _ = predict.predict_scan(addon.reconstruct.cloud_points(synth_cloud), weights=None, method="geometric")
    assert script.walls and language.format(script) == language.format(expected)  # the method was passed on
    assert sorted(o.scenescript.entity_id for o in room_walls("flat")) == sorted(w.id for w in script.walls)
    out = capfd.readouterr().out
    assert "Reconstructed 'flat' (Geometric: " in out and "from the points alone" in out, out


def test_the_panels_up_axis_is_passed_on(addon, synth_cloud, files):
    """A cloud that stands on its side in the scene (its y up): with Up: Y the room is
    read standing, as predict_scan reads those points with up="y"."""
    synth_cloud.rotation_euler = (-1.5708, 0.0, 0.0)  # the flat's up (its z) now points along the scene's +y
    bpy.context.view_layer.update()
    settings = bpy.context.scene.scenescript_reconstruct
    settings.method, settings.up = "geometric", "y"
    assert reconstruct(files / "missing.npz") == {"FINISHED"}
    script = language.parse(bpy.data.texts["flat.txt"].as_string())
    expected, _ = predict.predict_scan(addon.reconstruct.cloud_points(synth_cloud), weights=None, method="geometric",
                                       up="y")
    assert script.walls and language.format(script) == language.format(expected)
    upright, _ = predict.predict_scan(addon.reconstruct.cloud_points(synth_cloud), weights=None, method="geometric",
                                      up="z")
    assert language.format(upright) != language.format(expected)  # the choice mattered


def test_hybrid_builds_the_scene_it_chose_and_says_which(addon, synth_cloud, files, capfd):
    bpy.context.scene.scenescript_reconstruct.method = "hybrid"
    assert reconstruct(files / "walls.npz") == {"FINISHED"}
    expected, info = predict.predict_scan(addon.reconstruct.cloud_points(synth_cloud), weights=files / "walls.npz",
                                          method="hybrid")
    chosen = info["hybrid"]["chosen"]
    assert language.format(language.parse(bpy.data.texts["flat.txt"].as_string())) == language.format(expected)
    assert f"Reconstructed 'flat' (Hybrid took the {chosen} scene: {len(expected.walls)} walls" \
        in capfd.readouterr().out


@pytest.mark.parametrize("method, blocked", [("network", True), ("hybrid", True), ("geometric", False)])
def test_a_missing_weights_file_blocks_only_the_methods_that_use_it(addon, cloud, files, method, blocked):
    settings = bpy.context.scene.scenescript_reconstruct
    settings.method, settings.weights = method, str(files / "missing.npz")
    if blocked:
        with pytest.raises(RuntimeError, match="No weights at .*missing.npz.*Geometric method"):
            bpy.ops.scenescript.reconstruct()
    else:
        assert bpy.ops.scenescript.reconstruct.poll()


def test_a_geometric_job_cancelled_before_it_starts_is_cancelled(addon):
    job = addon.reconstruct.Job(np.zeros((10, 3), np.float32), name="x", weights=Path("missing.npz"),
                                backend="numpy", method="geometric")
    job.cancel()
    job.run()
    assert addon.reconstruct.outcome(job.take()) == ("cancelled", None)


class _RowsLayout(_CheckingLayout):
    """A layout whose rows are layouts of their own: records whether each prop is drawn active (not greyed)."""

    active = True

    def row(self, **kwargs):
        child = _RowsLayout(self.drawn)
        child.active = self.active
        return child

    def prop(self, data, name, **kwargs):
        super().prop(data, name, **kwargs)
        self.drawn[-1] = ("prop", name, self.active)


@pytest.mark.parametrize("method, weights_active, refine_active", [
    ("network", True, True), ("hybrid", True, False), ("geometric", False, False)])
def test_the_panel_draws_the_method_and_greys_what_it_does_not_use(addon, cloud, method, weights_active,
                                                                    refine_active):
    bpy.context.scene.scenescript_reconstruct.method = method
    drawn = []
    bpy.types.SCENESCRIPT_PT_pointcloud.draw(type("PanelSelf", (), {"layout": _RowsLayout(drawn)})(), bpy.context)
    assert ("prop", "method", True) in drawn and ("operator", "scenescript.reconstruct") in drawn
    assert ("prop", "weights", weights_active) in drawn and ("prop", "backend", weights_active) in drawn
    assert ("prop", "refine", refine_active) in drawn
    assert ("prop", "up", True) in drawn


def test_the_command_line_takes_a_method(addon):
    parser = addon.cli.build_parser()
    assert parser.parse_args(["reconstruct", "scan.ply", "-o", "room.glb"]).method == predict.DEFAULT_METHOD
    for method in predict.METHODS:
        assert parser.parse_args(["reconstruct", "scan.ply", "-o", "room.glb", "--method", method]).method == method
