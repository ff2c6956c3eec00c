"""`predict_scan`, `python -m model_runtime predict` and the post-processing between the
decoder and the script: real files, random weights (the pipeline, not accuracy)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from model_runtime import geometry, language
from model_runtime.cli import main
from model_runtime.language import Door, Scene, Wall, Window
from model_runtime.model import codec
from model_runtime.model.features import network_to_canonical_matrix
from model_runtime.pointcloud import write_ply
from model_runtime.postprocess import clean_scene, lines_to_scan_scene, network_to_scan
from model_runtime.predict import DEFAULT_WEIGHTS, find_scans, predict_scan

from tiny_scenescript import box_room, save_tiny


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    pytest.importorskip("torch")  # only to make the random weights
    folder = tmp_path_factory.mktemp("weights")
    save_tiny(folder / "busy.npz", seed=5, command_bias={codec.STOP: -20.0})  # never stops: max_len junk lines
    save_tiny(folder / "walls.npz", seed=5, command_bias={codec.STOP: -20.0, codec.WALL: 20.0})  # junk walls
    save_tiny(folder / "plain.npz", seed=1)
    return folder


@pytest.fixture(scope="module")
def scans(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scans")
    write_ply(folder / "room.ply", box_room(seed=1))
    write_ply(folder / "other.ply", box_room(seed=2, size=(3.5, 6.0), yaw=-1.0))
    return folder


# ---------------------------------------------------------------------------------
# The command line


def test_predict_cli_writes_parseable_scripts(weights, scans, tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["predict", str(scans), "-o", str(out), "--weights", str(weights / "busy.npz")])
    printed = capsys.readouterr()
    assert rc == 0, printed.err
    assert sorted(p.name for p in out.iterdir()) == ["other.txt", "room.txt"]
    for stage in ("read", "preprocess", "encoder", "decoder", "postprocess", "total"):
        assert stage in printed.out
    assert "2 of 2 scans reconstructed" in printed.out
    for script in out.iterdir():
        language.parse(script.read_text())  # strict: every opening on its walls, nothing overlapping
    rc = main(["predict", str(scans / "room.ply"), "-o", str(out), "--weights", str(weights / "walls.npz")])
    assert rc == 0 and len(language.parse((out / "room.txt").read_text()).walls) >= 3


def test_predict_cli_torch_backend_writes_the_same_script(weights, scans, tmp_path):
    pytest.importorskip("torch")
    for backend in ("numpy", "torch"):
        assert main(["predict", str(scans / "room.ply"), "-o", str(tmp_path / f"{backend}.txt"), "--backend", backend,
                     "--weights", str(weights / "walls.npz")]) == 0
    a, b = (language.parse((tmp_path / f"{x}.txt").read_text()) for x in ("numpy", "torch"))
    assert len(a) == len(b) >= 3
    for x, y in zip(a.entities, b.entities):
        assert type(x) is type(y)
        corners = lambda e, s: geometry.entity_corners(e, s.wall_by_id())  # noqa: E731
        assert np.abs(corners(x, a) - corners(y, b)).max() < 1e-3


def test_predict_cli_goes_on_past_bad_files(weights, scans, tmp_path, capsys):
    empty = tmp_path / "empty.xyz"
    empty.write_text("")
    no_points = tmp_path / "header_only.ply"
    no_points.write_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
                         "property float z\nend_header\n")
    missing = tmp_path / "missing.ply"
    out = tmp_path / "out"
    rc = main(["predict", str(missing), str(empty), str(no_points), str(scans / "room.ply"), "-o", str(out),
               "--weights", str(weights / "plain.npz")])
    printed = capsys.readouterr()
    assert rc == 1
    errors = printed.err.strip().splitlines()
    assert len(errors) == 3 and all(line.startswith("error: ") for line in errors)
    assert "missing.ply" in errors[0] and "empty.xyz" in errors[1] and "header_only.ply" in errors[2]
    assert "Traceback" not in printed.err
    assert [p.name for p in out.iterdir()] == ["room.txt"]
    assert "1 of 4 scans reconstructed, 3 failed" in printed.out


def test_predict_cli_without_weights_says_how_to_get_them(scans, tmp_path, capsys):
    rc = main(["predict", str(scans / "room.ply"), "-o", str(tmp_path), "--weights", str(tmp_path / "none.npz")])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and "\n" not in err
    assert err.startswith(f"error: no weights at {tmp_path / 'none.npz'}") and "--weights" in err
    if not DEFAULT_WEIGHTS.exists():
        assert main(["predict", str(scans / "room.ply"), "-o", str(tmp_path)]) == 1
        assert "no weights at" in capsys.readouterr().err


def test_find_scans_names_scene_folders_and_skips_scripts(tmp_path):
    scene = tmp_path / "data" / "000007"
    scene.mkdir(parents=True)
    (scene / "semidense_points.csv.gz").write_bytes(b"")
    (scene / "ase_scene_language.txt").write_text("")
    (tmp_path / "data" / "a.ply").write_bytes(b"")
    (tmp_path / "data" / "notes.md").write_text("")
    found = find_scans([tmp_path / "data", tmp_path / "data" / "a.ply"])
    assert [name for _, name in found] == ["000007", "a", "a_2"]


def test_predict_scan_on_an_array_with_random_weights(weights):
    timings = {}
    scene, info = predict_scan(box_room(seed=3), weights=weights / "busy.npz", timings=timings)
    assert set(timings) == {"read", "preprocess", "encoder", "decoder", "postprocess", "refine", "geometric", "hybrid"}
    assert timings["geometric"] > 0 and timings["hybrid"] > 0  # the rule's time is its own, not the geometric method's
    assert info["lines"] == 24 and info["hit_length_limit"]
    assert info["refined"] is not None and "unrefined" in info
    assert sum(info["removed"].values()) + len(scene) >= 1
    assert language.validate(scene) == []
    with pytest.raises(ValueError, match="backend must be one of"):
        predict_scan(box_room(), weights=weights / "busy.npz", backend="jax")


# ---------------------------------------------------------------------------------
# Post-processing


def _wall(a, b, height=2.5) -> codec.Line:
    return codec.entity_to_line(Wall(0, (*a, 0.0), (*b, 0.0), height))


def _opening(cls, x, y, z=1.0, width=0.9, height=2.0) -> codec.Line:
    return codec.entity_to_line(cls(0, -1, -1, (x, y, z), width, height))


def test_clean_scene_closes_rooms_attaches_openings_and_drops_junk():
    lines = [
        _wall((10, 10), (14.06, 10)), _wall((14, 10.05), (14, 13)),  # corners 6 cm and 5 cm apart
        _wall((13.95, 13), (10, 13)), _wall((10, 13), (10, 10.08)),
        _wall((10.02, 10.01), (14.03, 10.02)),  # the first wall written twice
        _wall((12, 12), (12.1, 12)),  # 10 cm: noise
        _wall((14.1, 11), (14.1, 12.5)), _wall((14.1, 12.5), (16, 12.5)),  # a second room, 10 cm behind
        _wall((16, 12.5), (16, 11)), _wall((16, 11), (14.1, 11)),
        _opening(Door, 14.05, 11.75, width=0.8),  # between the two rooms: through both walls
        _opening(Door, 14.06, 11.76, width=0.8),  # the same door again
        _opening(Window, 12.0, 13.0, z=1.5, height=1.0),
        _opening(Window, 12.0, 20.0, z=1.5, height=1.0),  # on no wall
        _opening(Window, 11.0, 10.0, z=1.5, width=0.02),  # no size
    ]
    scene, report = clean_scene(codec.lines_to_scene(lines))
    assert language.validate(scene) == []
    assert len(scene.walls) == 8 and report.duplicates == 2 and report.degenerate == 2 and report.unattached == 1
    rooms = geometry.find_rooms(scene.walls, tol=1e-9)  # the corners are exact now
    assert sorted(len(room.wall_ids) for room in rooms) == [4, 4]
    (door,), (window,) = scene.doors, scene.windows
    walls = scene.wall_by_id()
    assert door.wall1_id != -1  # through both walls: x = 14 and x = 14.1
    assert sorted(round((walls[i].a[0] + walls[i].b[0]) / 2, 2) for i in door.wall_ids) == [14.0, 14.1]
    assert window.wall1_id == -1 and abs(walls[window.wall0_id].a[1] - 13) < 1e-9
    assert [w.id for w in scene.walls] == list(range(8)) and door.id == 1000 and window.id == 2000


def test_clean_scene_drops_an_opening_that_overlaps_an_earlier_one():
    lines = [_wall((10, 10), (14, 10)), _opening(Window, 11.0, 10.0, z=1.5, width=1.2, height=1.0),
             _opening(Window, 11.5, 10.0, z=1.4, width=1.2, height=1.0)]
    scene, report = clean_scene(codec.lines_to_scene(lines))
    assert len(scene.windows) == 1 and scene.windows[0].position[0] == pytest.approx(11.0, abs=0.03)
    assert report.invalid == 1


def test_clean_scene_of_nothing_is_empty():
    scene, report = clean_scene(Scene())
    assert len(scene) == 0 and report.as_dict() == dict.fromkeys(report.as_dict(), 0)


def _point_through(matrix, p):
    return (np.asarray(matrix) @ np.append(p, 1.0))[:3]


def test_network_to_scan_is_exact_without_tilt():
    to_scan = geometry.yaw_translation(0.7, (30.0, -4.0, 1.2))
    matrix, tilt = network_to_scan(to_scan)
    assert tilt == pytest.approx(0.0, abs=1e-9)
    p = np.array([15.0, 11.0, 2.0])  # network frame
    expected = _point_through(to_scan @ network_to_canonical_matrix(), p)
    assert np.allclose(_point_through(matrix, p), expected)
    scene, _ = lines_to_scan_scene([_wall((10, 10), (14, 10))], to_scan)
    assert np.allclose(scene.walls[0].a, _point_through(to_scan @ network_to_canonical_matrix(), [10, 10, 0]))


def test_network_to_scan_drops_a_tilt_and_turns_y_up_scans_z_up():
    tilt = np.eye(4)
    angle = math.radians(2.0)
    tilt[1:3, 1:3] = [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]]
    to_scan = geometry.yaw_translation(-0.4, (5.0, 6.0, 0.3)) @ tilt
    matrix, dropped = network_to_scan(to_scan)
    assert dropped == pytest.approx(2.0, abs=1e-6)
    assert geometry.transform_scene(Scene(), matrix) == Scene()  # a z-rotation + translation: accepted
    assert math.atan2(matrix[1, 0], matrix[0, 0]) == pytest.approx(-0.4, abs=1e-3)
    origin = -network_to_canonical_matrix()[:3, 3]  # the canonical origin, in the network frame
    assert np.allclose(_point_through(matrix, origin), [5.0, 6.0, 0.3])  # exact there
    scene, report = lines_to_scan_scene([_wall((10, 10), (14, 10))], to_scan)
    assert any("tilted 2.0°" in note for note in report.notes)
    y_up = np.eye(4)
    y_up[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # canonical → a y-up scan
    matrix, dropped = network_to_scan(y_up, up="y")
    assert dropped == pytest.approx(0.0, abs=1e-9) and np.allclose(matrix, network_to_canonical_matrix())


def test_clean_scene_merges_walls_on_one_footprint_whatever_their_heights():
    from model_runtime.language import Scene, Wall
    from model_runtime.postprocess import clean_scene

    walls = [Wall(0, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 2.99), Wall(1, (4.0, 0.0, 0.0), (4.0, 3.0, 0.0), 2.7),
             Wall(2, (0.03, 0.02, 0.0), (4.0, 0.05, 0.0), 2.74),  # the same wall, written again lower
             Wall(3, (4.06, 3.0, 0.0), (4.04, 0.0, 0.0), 2.7)]  # wall 1 again, reversed, apart by 5 cm
    cleaned, report = clean_scene(Scene(walls=walls))
    assert len(cleaned.walls) == 2 and report.duplicates == 2
    assert cleaned.walls[0].height == 2.99  # the network's first writing wins


def test_predict_scan_geometric_needs_no_weights_and_hybrid_reports_its_choice(weights):
    points = box_room(seed=4)
    scene, info = predict_scan(points, weights=Path("/nonexistent.npz"), method="geometric")
    assert info["method"] == "geometric" and info["backend"] is None and language.validate(scene) == []
    scene, info = predict_scan(points, weights=weights / "busy.npz", method="hybrid")
    assert info["hybrid"]["chosen"] in ("network", "geometric")
    assert set(info["hybrid"]["scenes"]) == {"network", "geometric"}
    with pytest.raises(ValueError, match="method must be one of"):
        predict_scan(points, weights=weights / "busy.npz", method="magic")
