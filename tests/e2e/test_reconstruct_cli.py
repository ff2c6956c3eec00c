"""`python -m scenescript_addon reconstruct …` end to end, as a user runs it: real scan
files in, a room (+ script, entities, preview) out; a batch goes on past a bad scan.

Random tiny weights (tests/core/tiny_scenescript.py) that always write walls: the
pipeline is under test, not accuracy. Made in a subprocess (torch stays out of here).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from model_runtime import language, predict

ROOT = Path(__file__).resolve().parents[2]

MAKE_FILES = """
import sys
sys.path.insert(0, "tests/core")
from model_runtime.model import codec
from model_runtime.pointcloud import write_ply
from tiny_scenescript import box_room, save_tiny
folder = sys.argv[1]
save_tiny(f"{folder}/walls.npz", seed=5, command_bias={codec.STOP: -20.0, codec.WALL: 20.0})
write_ply(f"{folder}/scans/room.ply", box_room(seed=1))
"""


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("reconstruct_cli")
    (folder / "scans").mkdir()
    done = subprocess.run([sys.executable, "-c", MAKE_FILES, str(folder)], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return folder


def run_cli(*args, timeout=180) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "scenescript_addon", "reconstruct", *map(str, args)],
                          cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def our_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("scenescript")]


def test_one_scan_writes_the_room_script_and_preview(files, tmp_path):
    out, script, png = tmp_path / "out" / "room.glb", tmp_path / "room_script.txt", tmp_path / "room.png"
    result = run_cli(files / "scans" / "room.ply", "-o", out, "--script-out", script, "--preview", png,
                     "--weights", files / "walls.npz")
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:4] == b"glTF" and out.stat().st_size > 1000
    text = (out.parent / "room.txt").read_text()
    scene = language.parse(text)  # strict: every line valid
    assert len(scene.walls) > 0 and script.read_text() == text
    assert all(w.extra.get("confidence") for w in scene.walls)  # refined by default, and scored
    assert len(json.loads((out.parent / "room.json").read_text())) == len(scene)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    timings = next(line for line in result.stdout.splitlines() if line.startswith("timings:"))
    for stage in ("read", "preprocess", "encoder", "decoder", "postprocess", "total"):
        assert stage in timings


def test_the_torch_backend_writes_the_same_room(files, tmp_path):
    pytest.importorskip("torch")
    scan, weights = files / "scans" / "room.ply", files / "walls.npz"
    for backend in ("numpy", "torch"):
        result = run_cli(scan, "-o", tmp_path / f"{backend}.obj", "--backend", backend, "--weights", weights)
        assert result.returncode == 0, result.stderr
    numpy_scene, torch_scene = (language.parse((tmp_path / f"{b}.txt").read_text()) for b in ("numpy", "torch"))
    assert len(torch_scene.walls) == len(numpy_scene.walls) > 0
    for a, b in zip(numpy_scene.walls, torch_scene.walls):
        assert max(abs(x - y) for x, y in zip((*a.a, *a.b), (*b.a, *b.b))) < 1e-3


def _two_scans(files, tmp_path):
    """A folder of two copies of the room scan, for the tests that run --jobs 2."""
    scans = tmp_path / "scans"
    scans.mkdir()
    for name in ("a.ply", "b.ply"):
        (scans / name).write_bytes((files / "scans" / "room.ply").read_bytes())
    return scans


def test_no_refine_writes_the_network_geometry_unscored_in_each_process(files, tmp_path):
    scans = _two_scans(files, tmp_path)
    out = tmp_path / "rooms"
    result = run_cli(scans, "-o", out, "--jobs", "2", "--method", "network", "--no-refine", "--weights", files / "walls.npz")
    assert result.returncode == 0, result.stderr
    assert result.stdout.count("(not refined)") == 2, result.stdout  # passed on to both processes
    for name in ("a", "b"):
        scene = language.parse((out / f"{name}.txt").read_text())
        assert scene.walls and not any("confidence" in e.extra for e in scene.entities)


def test_a_blend_keeps_the_scan_beside_the_room(files, tmp_path):
    out = tmp_path / "room.blend"
    result = run_cli(files / "scans" / "room.ply", "-o", out, "--weights", files / "walls.npz")
    assert result.returncode == 0, result.stderr
    check = subprocess.run(
        [sys.executable, "-c", "import bpy, sys; bpy.ops.wm.open_mainfile(filepath=sys.argv[1]); "
         "print(sorted(o.name for o in bpy.data.objects if o.type == 'MESH' and not o.data.polygons))", str(out)],
        capture_output=True, text=True, timeout=120)
    assert "['room scan']" in check.stdout, check.stderr  # the cloud: vertices only


def test_a_folder_with_a_broken_scan_goes_on_and_ends_with_a_summary(files, tmp_path):
    scans = tmp_path / "scans"
    scans.mkdir()
    (scans / "good.ply").write_bytes((files / "scans" / "room.ply").read_bytes())
    (scans / "broken.ply").write_text("ply\nformat ascii 1.0\nelement vertex 10\nproperty float x\nend_header\n1\n")
    out = tmp_path / "rooms"
    result = run_cli(scans, "-o", out, "--jobs", "2", "--weights", files / "walls.npz")
    assert result.returncode == 1
    assert "1 ok, 1 failed" in result.stdout
    summary = result.stdout[result.stdout.index("1 ok, 1 failed"):]
    assert "broken.ply" in summary and "no x y z" in summary, summary
    assert [line for line in our_lines(result.stderr) if "broken.ply" in line], result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["good.glb", "good.json", "good.txt"]
    assert language.parse((out / "good.txt").read_text()).walls


@pytest.mark.parametrize("args, code, reason", [
    (["{scan}", "-o", "{tmp}/x.glb", "--weights", "{tmp}/missing.npz"], 1, "no weights at"),
    (["{tmp}/nowhere.ply", "-o", "{tmp}/x.glb", "--weights", "{weights}"], 1, "no such file"),
    (["{scan}", "-o", "{tmp}/x.stl", "--weights", "{weights}"], 1, "file type '.stl'"),
    (["{scan}", "{scan}", "-o", "{tmp}/x", "--preview", "{tmp}/x.png", "--weights", "{weights}"], 1,
     "single scan"),
    (["{scan}", "-o", "{tmp}/x.glb", "--jobs", "0"], 2, "--jobs"),
    (["{scan}", "-o", "{tmp}/x.glb", "--method", "magic"], 2, "--method: invalid choice: 'magic'"),
])
def test_failures_exit_non_zero_with_one_line(files, tmp_path, args, code, reason):
    values = dict(scan=files / "scans" / "room.ply", tmp=tmp_path, weights=files / "walls.npz")
    result = run_cli(*(a.format(**values) for a in args))
    assert result.returncode == code
    assert our_lines(result.stderr) == [result.stderr.strip()], result.stderr
    assert reason in result.stderr
    assert not list(tmp_path.glob("x*"))


def test_geometric_writes_the_room_from_the_points_alone_without_weights(files, tmp_path):
    scan, out = files / "scans" / "room.ply", tmp_path / "room.glb"
    result = run_cli(scan, "-o", out, "--method", "geometric", "--weights", tmp_path / "missing.npz")
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:4] == b"glTF" and out.stat().st_size > 1000
    expected, _ = predict.predict_scan(scan, weights=None, method="geometric")
    assert expected.walls and (tmp_path / "room.txt").read_text() == language.format(expected)
    assert "geometric: " in result.stdout and "(from the points alone)" in result.stdout, result.stdout
    timings = next(line for line in result.stdout.splitlines() if line.startswith("timings:"))
    assert "weights" not in timings  # none were loaded


def test_hybrid_says_which_scene_it_took(files, tmp_path):
    scan, weights = files / "scans" / "room.ply", files / "walls.npz"
    result = run_cli(scan, "-o", tmp_path / "room.glb", "--method", "hybrid", "--weights", weights)
    assert result.returncode == 0, result.stderr
    expected, info = predict.predict_scan(scan, weights=weights, method="hybrid")
    assert (tmp_path / "room.txt").read_text() == language.format(expected)
    assert f"hybrid took the {info['hybrid']['chosen']} scene: " in result.stdout, result.stdout
    assert "  hybrid: support network " in result.stdout


def test_the_method_is_passed_on_to_each_process(files, tmp_path):
    scans = _two_scans(files, tmp_path)
    out = tmp_path / "rooms"
    result = run_cli(scans, "-o", out, "--jobs", "2", "--method", "geometric", "--weights", tmp_path / "missing.npz")
    assert result.returncode == 0, result.stderr
    assert result.stdout.count("geometric: ") == 2, result.stdout
    assert sorted(p.name for p in out.glob("*.glb")) == ["a.glb", "b.glb"]
