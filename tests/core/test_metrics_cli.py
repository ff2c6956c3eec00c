"""`python -m model_runtime evaluate` on real folders: layouts, bad lines, missing files."""

import json
import subprocess
import sys

import pytest

from model_runtime import language
from model_runtime.cli import main
from model_runtime.metrics.oracle import row_of_rooms

GT_NAME = "ase_scene_language.txt"


@pytest.fixture
def folders(tmp_path):
    """Three ground-truth scenes; predictions: a exact plus one bad line, b flat file, c missing."""
    gt_dir, pred_dir = tmp_path / "gt", tmp_path / "pred"
    texts = {name: language.format(row_of_rooms(widths, depth=3.5))
             for name, widths in (("scene_a", [3.0, 4.0]), ("scene_b", [5.0]), ("scene_c", [3.0, 3.0, 3.0]))}
    for name, text in texts.items():
        (gt_dir / name).mkdir(parents=True)
        (gt_dir / name / GT_NAME).write_text(text)
    (gt_dir / "not_a_scene").mkdir()  # a folder without a script is no scene
    (pred_dir / "scene_a").mkdir(parents=True)
    (pred_dir / "scene_a" / "prediction.txt").write_text(texts["scene_a"] + "make_wall, id=oops, a_x=1\n")
    (pred_dir / "scene_b.txt").write_text(texts["scene_b"])
    return gt_dir, pred_dir


def run_cli(capsys, *args):
    rc = main(["evaluate", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, out, err


def test_json_counts_bad_lines_and_missing_predictions(folders, capsys):
    gt_dir, pred_dir = folders
    rc, out, _ = run_cli(capsys, "--gt", gt_dir, "--pred", pred_dir, "--json")
    assert rc == 0
    result = json.loads(out)
    assert result["scenes"] == 3
    assert result["malformed_lines"] == 1 and result["scenes_with_malformed_lines"] == ["scene_a"]
    assert result["missing_predictions"] == ["scene_c"]
    # a and b perfect, c empty: every class averages (1 + 1 + 0) / 3.
    for c in ("wall", "door", "window"):
        assert result["classes"][c]["f1_5cm"] == pytest.approx(2 / 3)
        assert result["classes"][c]["scenes"] == 3
    assert result["mean"]["avg_f1"] == pytest.approx(2 / 3)
    assert [s["avg_f1"] for s in result["per_scene"]] == [1.0, 1.0, 0.0]


def test_human_table_and_a_last_line_with_every_figure(folders, capsys):
    gt_dir, pred_dir = folders
    (pred_dir / "scene_typo.txt").write_text("")
    rc, out, err = run_cli(capsys, "--gt", gt_dir, "--pred", pred_dir)
    assert rc == 0
    assert "1 prediction(s) with no ground-truth scene, ignored: scene_typo" in err
    assert "malformed prediction lines: 1 in 1 scene(s): scene_a" in out
    assert "missing predictions (scored as empty): 1: scene_c" in out
    assert "scene_a: line 13:" in err  # which line was bad, and why
    figures = dict(item.split("=") for item in out.strip().splitlines()[-1].split())
    assert figures["scenes"] == "3" and figures["malformed_lines"] == "1" and figures["missing_predictions"] == "1"
    assert float(figures["wall_f1@5cm"]) == pytest.approx(2 / 3, abs=1e-4)
    assert {"door_median_cm", "window_p90_cm", "mean_avg_f1"} <= figures.keys()


def test_junk_prediction_is_counted_not_fatal(folders, capsys):
    gt_dir, pred_dir = folders
    (pred_dir / "scene_b.txt").write_bytes(b"\xff\xfe\x00garbage\nmake_door, id=1\n" + b"\x00" * 100)
    rc, out, _ = run_cli(capsys, "--gt", gt_dir, "--pred", pred_dir, "--json")
    result = json.loads(out)
    assert rc == 0 and result["malformed_lines"] == 1 + 3
    assert result["per_scene"][1]["avg_f1"] == 0.0


def test_users_mistakes_are_one_line_errors(folders, tmp_path, capsys):
    gt_dir, pred_dir = folders
    rc, _, err = run_cli(capsys, "--gt", tmp_path / "nowhere", "--pred", pred_dir)
    assert rc == 1 and err.strip().count("\n") == 0 and "is not a folder" in err
    rc, _, err = run_cli(capsys, "--gt", pred_dir, "--pred", pred_dir)
    assert rc == 1 and "no scene folders with ase_scene_language.txt" in err
    rc, _, err = run_cli(capsys, "--gt", gt_dir, "--pred", tmp_path / "nothing")
    assert rc == 1 and "--pred" in err

    (pred_dir / "scene_a" / "other.txt").write_text("")
    rc, _, err = run_cli(capsys, "--gt", gt_dir, "--pred", pred_dir)
    assert rc == 1 and "2 .txt files" in err
    (pred_dir / "scene_a" / "other.txt").unlink()

    with open(gt_dir / "scene_b" / GT_NAME, "a") as f:
        f.write("make_window, id=2999, wall0_id=0\n")
    rc, _, err = run_cli(capsys, "--gt", gt_dir, "--pred", pred_dir)
    assert rc == 1 and "ground truth" in err and "scene_b" in err and "line" in err
    assert err.strip().count("\n") == 0


def test_the_module_entry_point(folders):
    gt_dir, pred_dir = folders
    done = subprocess.run([sys.executable, "-m", "model_runtime", "evaluate", "--gt", str(gt_dir),
                           "--pred", str(pred_dir), "--json"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["missing_predictions"] == ["scene_c"]
