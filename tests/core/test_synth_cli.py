"""`python -m model_runtime synth` and the top-down preview."""

import json
import struct
import subprocess
import sys
import zlib

import numpy as np
import pytest

from model_runtime import cli, language
from model_runtime.synth import generate_scene
from model_runtime.synth.render import DOOR, WALL, WINDOW, render_topdown, write_png


def read_png(path) -> np.ndarray:
    """Decode the PNGs our writer makes (8-bit RGB, filter 0) — enough to check pixels."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, size = 8, b"", None
    while pos < len(data):
        length, tag = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        assert zlib.crc32(tag + body) & 0xFFFFFFFF == struct.unpack(">I", data[pos + 8 + length:pos + 12 + length])[0]
        if tag == b"IHDR":
            size = struct.unpack(">II", body[:8])
        elif tag == b"IDAT":
            idat += body
        pos += 12 + length
    w, h = size
    rows = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, 1 + 3 * w)
    assert (rows[:, 0] == 0).all()
    return rows[:, 1:].reshape(h, w, 3)


def test_cli_writes_scene_folders(tmp_path, capsys):
    out = tmp_path / "scenes"
    assert cli.main(["synth", "--out", str(out), "--n", "3", "--seed", "40", "--jobs", "2", "--preview",
                     "--random-frame"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["000040", "000041", "000042"]
    for folder in out.iterdir():
        scene = language.parse((folder / "ase_scene_language.txt").read_text())
        assert scene.walls
        meta = json.loads((folder / "synth.json").read_text())
        assert meta["seed"] == int(folder.name) and meta["points"] > meta["points_kept_by_default_thresholds"]
        assert read_png(folder / "preview.png").shape == (1024, 1024, 3)
    # the same seed makes the same scene, alone or in a batch
    again = generate_scene(41, randomize_frame=True)
    assert (out / "000041" / "ase_scene_language.txt").read_text() == again.script()
    assert "wrote 3 scenes" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["--n", "0"], "--n must be at least 1"),
    (["--seed", "-3"], "--seed must be non-negative"),
    (["--jobs", "0"], "--jobs must be at least 1"),
])
def test_cli_bad_values_are_one_line_errors(tmp_path, capsys, argv, message):
    assert cli.main(["synth", "--out", str(tmp_path / "x"), *argv]) == 1
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1


def test_cli_out_that_is_a_file(tmp_path):
    target = tmp_path / "file.txt"
    target.write_text("x")
    proc = subprocess.run([sys.executable, "-m", "model_runtime", "synth", "--out", str(target), "--n", "1"],
                          capture_output=True, text=True)
    assert proc.returncode == 1 and "is not a folder" in proc.stderr and "Traceback" not in proc.stderr


def test_render_draws_points_walls_doors_and_windows(tmp_path):
    s = generate_scene(6)
    img = read_png(render_topdown(s.scene, s.xyz[s.good], tmp_path / "top.png", size=512))
    colours = {tuple(c) for c in img.reshape(-1, 3)[::7]}
    assert tuple(WALL) in colours and tuple(DOOR) in colours
    assert tuple(WINDOW) in colours or not s.scene.windows
    grey = (img[..., 0] == img[..., 1]) & (img[..., 1] == img[..., 2]) & (img[..., 0] < 230) & (img[..., 0] > 30)
    assert grey.mean() > 0.05  # the points
    # a picture of points only (no walls) frames the points and ignores far outliers
    only = read_png(render_topdown(language.Scene(), s.xyz, tmp_path / "pts.png", size=128))
    assert (only < 230).any()
    with pytest.raises(ValueError, match="size"):
        render_topdown(s.scene, s.xyz, tmp_path / "tiny.png", size=8)


def test_png_writer_round_trips_pixels(tmp_path):
    rgb = np.random.default_rng(0).integers(0, 256, (17, 23, 3), dtype=np.uint8)
    np.testing.assert_array_equal(read_png(write_png(tmp_path / "a.png", rgb)), rgb)
