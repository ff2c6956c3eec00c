"""The headless command: `python -m scenescript_addon build …` (and its handler, which
`blender -c scenescript build …` calls with the same arguments).

Exit status 0 and the files on success; otherwise non-zero and exactly one line on
stderr that says why (for a bad script: which line).
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys

import bpy
import numpy as np
import pytest

from pathlib import Path

from model_runtime import language

ROOT = Path(__file__).resolve().parents[2]


def run_cli(*args, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "scenescript_addon", *map(str, args)],
                          cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def our_lines(stderr: str) -> list[str]:
    """Lines the command itself wrote to stderr (Blender may add its own chatter)."""
    return [line for line in stderr.splitlines() if line.startswith("scenescript")]


def png_size(path) -> tuple[int, int]:
    header = path.read_bytes()[:24]
    assert header[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    return struct.unpack(">II", header[16:24])


@pytest.fixture
def script(tmp_path, two_rooms):
    path = tmp_path / "rooms.txt"
    path.write_text(two_rooms)
    return path


def seen_luminance(path) -> np.ndarray:
    """Luminance of the rendered (opaque) pixels of a PNG, 0..1."""
    image = bpy.data.images.load(str(path))
    try:
        pixels = np.array(image.pixels[:], np.float32).reshape(-1, 4)
    finally:
        bpy.data.images.remove(image)
    seen = pixels[pixels[:, 3] > 0.5]
    return seen[:, :3] @ np.array([0.2126, 0.7152, 0.0722], np.float32)


def test_build_glb_with_preview_into_new_folders(script, tmp_path, two_rooms):
    # Neither folder exists yet: the command makes them.
    out, png = tmp_path / "out" / "deeper" / "rooms.glb", tmp_path / "pictures" / "preview.png"
    result = run_cli("build", script, "-o", out, "--preview", png, "--ceiling", "--thickness", "0.12")
    assert result.returncode == 0, result.stderr
    assert out.stat().st_size > 1000
    assert (out.parent / "rooms.txt").read_text() == two_rooms
    assert len(json.loads((out.parent / "rooms.json").read_text())) == len(language.parse(two_rooms))
    assert png_size(png) == (800, 600)
    assert png.stat().st_size > 10_000  # a picture, not a blank frame
    assert str(out) in result.stdout.splitlines()
    # Lit walls, not walls in shadow: the light-grey walls make up most of the picture,
    # and no part of the room is near black.
    luminance = seen_luminance(png)
    assert len(luminance) > 0.1 * 800 * 600
    assert np.median(luminance) > 0.45 and (luminance < 0.15).mean() < 0.01


def test_a_failed_build_leaves_no_new_folder(tmp_path):
    result = run_cli("build", tmp_path / "nowhere.txt", "-o", tmp_path / "new" / "folder" / "x.glb")
    assert result.returncode == 1 and "no such file" in result.stderr
    assert not (tmp_path / "new").exists()


def test_bad_script_names_the_line(tmp_path, two_rooms):
    lines = two_rooms.splitlines(keepends=True)
    lines[2] = lines[2].replace("make_wall", "make_wal")
    bad = tmp_path / "bad.txt"
    bad.write_text("".join(lines))
    result = run_cli("build", bad, "-o", tmp_path / "bad.glb")
    assert result.returncode == 1
    assert our_lines(result.stderr) == [result.stderr.strip()]  # one line, nothing else
    assert "line 3" in result.stderr and "make_wal" in result.stderr
    assert not (tmp_path / "bad.glb").exists()


def test_skip_bad_lines_builds_the_rest(tmp_path, two_rooms):
    bad = tmp_path / "typo.txt"
    bad.write_text(two_rooms + "make_window, id=2001, wall0_id=0, oops\n")
    out = tmp_path / "typo_room.obj"
    result = run_cli("build", bad, "-o", out, "--skip-bad-lines")
    assert result.returncode == 0, result.stderr
    assert "line 11" in result.stderr
    assert language.parse((tmp_path / "typo_room.txt").read_text()) == language.parse(two_rooms)


@pytest.mark.parametrize("args, reason", [
    (["build", "{tmp}/nowhere.txt", "-o", "{tmp}/x.glb"], "no such file"),
    (["build", "{script}", "-o", "{tmp}/x.stl"], "file type '.stl'"),
])
def test_failures_exit_non_zero_with_one_line(script, tmp_path, args, reason):
    result = run_cli(*(a.format(tmp=tmp_path, script=script) for a in args))
    assert result.returncode == 1
    assert our_lines(result.stderr) == [result.stderr.strip()], result.stderr
    assert reason in result.stderr
    assert not list(tmp_path.glob("x.*"))


# The handler itself, in this process: what `blender -c scenescript …` runs.

@pytest.mark.parametrize("args, code, reason", [
    (["build", "{script}", "-o", "/proc/x.glb"], 1, "cannot write /proc/x.glb"),  # even for root
    (["build", "{script}", "-o", "/proc/new/x.glb"], 1, "cannot make the folder /proc/new"),
    (["build", "{script}", "-o", "{tmp}/x.glb", "--preview", "/proc/new/x.png"], 1, "cannot make the folder"),
    (["build", "{script}", "-o", "{script}/x.glb"], 1, "is not a folder"),
    (["build", "{script}", "-o", "{script}/new/x.glb"], 1, "is not a folder"),
    (["build", "{script}", "-o", "{tmp}/x"], 1, "without an extension"),
    (["build", "{script}", "-o", "{tmp}/x.glb", "--preview", "{tmp}/x.jpg"], 1, "file type '.jpg'"),
    (["build", "{script}", "-o", "{tmp}/x.glb", "--thickness", "-1"], 1, "--thickness"),
    (["build", "{script}", "-o", "{tmp}/x.glb", "--thickness", "nan"], 1, "--thickness"),
    (["build", "{tmp}/empty.txt", "-o", "{tmp}/x.glb"], 1, "no entities"),
    (["build", "{tmp}/binary.txt", "-o", "{tmp}/x.glb"], 1, "not a text file"),
    (["build", "{tmp}", "-o", "{tmp}/x.glb"], 1, "is a folder"),
    (["build", "{tmp}/huge.txt", "-o", "{tmp}/x.glb"], 1, "too large"),
    (["build", "{script}"], 2, "-o/--output"),
    (["build", "{script}", "-o", "{tmp}/x.glb", "--thickness", "thick"], 2, "invalid float"),
    (["rebuild", "{script}"], 2, "invalid choice"),
    ([], 2, "required"),
])
def test_handler_failures(addon, script, tmp_path, capsys, args, code, reason):
    (tmp_path / "empty.txt").write_text("# nothing here\n\n")
    (tmp_path / "binary.txt").write_bytes(b"\xff\xfe\x00make_wall")
    with open(tmp_path / "huge.txt", "wb") as huge:  # sparse: 65 MiB without writing them
        huge.truncate(65 * 2**20)
    objects_before = len(bpy.data.objects)
    assert addon.cli.main([a.format(tmp=tmp_path, script=script) for a in args]) == code
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("scenescript"), err
    assert reason in err
    assert not list(tmp_path.glob("x.*"))
    assert len(bpy.data.objects) == objects_before  # a failure touches nothing


def test_output_never_overwrites_the_script_with_another(tmp_path, two_rooms):
    source = tmp_path / "room.txt"
    original = two_rooms + "make_wall, id=99, broken\n"
    source.write_text(original)
    result = run_cli("build", source, "-o", tmp_path / "room.glb", "--skip-bad-lines")
    assert result.returncode == 1 and "overwrite" in our_lines(result.stderr)[-1]
    assert source.read_text() == original


@pytest.mark.parametrize("ext", [".blend", ".obj", ".fbx", ".usdc"])
def test_handler_writes_every_output_type(addon, empty_scene, script, tmp_path, ext, capsys, two_rooms):
    out = tmp_path / f"room{ext}"
    assert addon.cli.main(["build", str(script), "-o", str(out)]) == 0
    assert out.stat().st_size > 0
    assert (tmp_path / "room.txt").read_text() == two_rooms
    assert bpy.data.collections.get("rooms") is not None  # the room is in the file


def test_handler_help_exits_zero(addon, capsys):
    assert addon.cli.main(["build", "--help"]) == 0
    assert "--preview" in capsys.readouterr().out
