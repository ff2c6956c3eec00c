"""Walking a folder of scenes: generated ones, a real Aria recording, and broken folders."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from model_runtime.dataset import SceneError, SceneFolder, iter_scenes
from model_runtime.synth import generate_scene, write_scene

REAL_ARIA = Path(__file__).resolve().parents[2] / ".." / "shared" / "samples" / "real" / \
    "aria_mps_sample_semidense_points.csv.gz"
WALL_LINE = "make_wall, id=0, a_x=0.0, a_y=0.0, a_z=0.0, b_x=4.0, b_y=0.0, b_z=0.0, height=2.5, thickness=0.0\n"


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("scenes")
    for seed in (2, 10, 9):
        write_scene(generate_scene(seed), root / str(seed))
    (root / "notes").mkdir()  # not a scene: no files
    (root / "half").mkdir()
    (root / "half" / "ase_scene_language.txt").write_text(WALL_LINE)  # no points: not a scene
    (root / "README.txt").write_text("a file among the scenes")
    return root


def test_walks_scenes_in_natural_order(root):
    samples = list(iter_scenes(root))
    assert [s.name for s in samples] == ["2", "9", "10"]
    for name, cloud, scene in samples:
        truth = generate_scene(int(name))
        assert scene == truth.scene
        assert len(cloud) == int(truth.good.sum())
        assert cloud.xyz.dtype == np.float32


def test_indexable_like_a_dataset_and_thresholds_pass_through(root):
    folder = SceneFolder(root, max_inv_dist_std=0.01, max_dist_std=0.1)
    assert len(folder) == 3
    loose = folder[0].cloud
    strict = SceneFolder(root)[0].cloud
    assert len(loose) > len(strict)


def test_a_real_aria_recording_reads_as_a_scene(tmp_path):
    if not REAL_ARIA.exists():
        pytest.skip("the shared real samples are not here")
    scene_dir = tmp_path / "real" / "0"
    scene_dir.mkdir(parents=True)
    shutil.copy(REAL_ARIA, scene_dir / "semidense_points.csv.gz")
    (scene_dir / "ase_scene_language.txt").write_text(WALL_LINE)
    (sample,) = list(iter_scenes(tmp_path / "real"))
    assert len(sample.cloud) == 15400  # the default thresholds, counted in the file by hand
    assert len(sample.scene.walls) == 1


def test_broken_scenes_raise_or_are_skipped(tmp_path, root):
    bad = tmp_path / "bad"
    shutil.copytree(root / "2", bad / "a")
    shutil.copytree(root / "9", bad / "b")
    (bad / "b" / "ase_scene_language.txt").write_text("make_wall, id=0, a_x=oops\n")
    shutil.copytree(root / "10", bad / "c")
    (bad / "c" / "semidense_points.csv.gz").write_bytes(b"\x1f\x8b truncated")
    with pytest.raises(SceneError, match=r"b[/\\]ase_scene_language.txt: line 1"):
        list(iter_scenes(bad))
    folder = SceneFolder(bad, skip_bad=True)
    assert [s.name for s in folder] == ["a"]
    assert len(folder.skipped) == 2 and "semidense_points.csv.gz" in folder.skipped[1]


def test_unchecked_scripts_for_datasets_with_overlapping_openings(tmp_path, root):
    folder = tmp_path / "loose" / "x"
    shutil.copytree(root / "2", folder)
    door = "make_door, id=1000, wall0_id=0, wall1_id=-1, position_x=9.0, position_y=9.0, position_z=1.0, width=0.9, height=2.0\n"
    (folder / "ase_scene_language.txt").write_text(WALL_LINE + door)
    with pytest.raises(SceneError, match="door 1000"):
        list(iter_scenes(tmp_path / "loose"))
    (sample,) = list(iter_scenes(tmp_path / "loose", check=False))
    assert len(sample.scene.doors) == 1


def test_empty_and_missing_roots(tmp_path):
    assert list(iter_scenes(tmp_path)) == []
    with pytest.raises(SceneError, match="no such folder"):
        SceneFolder(tmp_path / "nowhere")
