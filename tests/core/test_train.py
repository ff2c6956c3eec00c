"""Training: examples in the scan's frame, a loss that falls, checkpoints that resume
exactly, curves on disk, export for the numpy runtime, and two DDP processes in step."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from model_runtime.geometry import yaw_translation  # noqa: E402
from model_runtime.language import parse  # noqa: E402
from model_runtime.model import codec, data, train  # noqa: E402
from model_runtime.model.network import SceneScriptModel, state_to_numpy  # noqa: E402
from model_runtime.pointcloud import write_semidense_csv  # noqa: E402
from model_runtime.synth import generate_scene, write_scene  # noqa: E402

TINY = {"model": {"channels": [4, 8, 8, 16, 16], "d_model": 32, "n_layers": 2, "n_heads": 4, "d_ff": 64,
                  "dropout": 0.1, "max_len": 80},
        "train": {"lr": 0.003, "schedule": "constant", "warmup_steps": 0, "batch_size": 2, "epochs": 1,
                  "steps_per_epoch": 2}}
POINTS = 6000  # per test scan: enough for the canonical frame, few enough for fast steps


@pytest.fixture(scope="module")
def scenes(tmp_path_factory) -> Path:
    """Three generated scenes in the dataset's folder layout, their scans thinned to POINTS."""
    root = tmp_path_factory.mktemp("scenes")
    rng = np.random.default_rng(0)
    for seed in range(3):
        synth = generate_scene(seed)
        folder = write_scene(synth, root / f"{seed:06d}")
        good = np.flatnonzero(synth.good)
        keep = rng.choice(good, min(POINTS, len(good)), replace=False)
        write_semidense_csv(folder / "semidense_points.csv.gz", synth.xyz[keep], synth.inv_dist_std[keep],
                            synth.dist_std[keep])
    return root


def tiny_config(tmp_path: Path, **train_part) -> Path:
    config = {"model": TINY["model"], "train": {**TINY["train"], **train_part}}
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(config))
    return path


def run_train(config: Path, scenes: Path, out: Path, *extra: str) -> int:
    from model_runtime.cli import main

    return main(["train", "--data", str(scenes), "--out", str(out), "--config", str(config), "--workers", "0",
                 "--threads", "1", *extra])


# ---------------------------------------------------------------------------------
# Examples


def test_example_targets_lie_in_the_same_frame_as_the_voxels(scenes):
    """Wherever augmentation moves the scan, the target walls sit on the wall voxels."""
    folder = next(p for p in sorted(scenes.iterdir()))
    scene = parse((folder / "ase_scene_language.txt").read_text())
    synth = generate_scene(int(folder.name))
    xyz = synth.xyz[synth.good]
    for k in range(3):
        ex = data.make_example("s", scene, xyz, np.random.default_rng(k), augment=data.Augment(), voxel_size=0.04,
                               max_len=160)
        lines = [codec.decode_step(int(c), b, f) for c, b, f in
                 zip(ex.targets["commands"], ex.targets["bins"], ex.targets["fracs"])]
        walls = [codec.line_to_entity(line, i) for i, line in enumerate(lines) if line.command == codec.WALL]
        assert len(walls) == len(scene.walls)
        centres = (ex.voxels.coords[:, :2] + 0.5) * 0.04  # network-frame x, y of the voxels
        for wall in walls:  # the voxel nearest each wall's midpoint is within a few cm of it
            mid = (np.array(wall.a[:2]) + wall.b[:2]) / 2
            assert np.min(np.linalg.norm(centres - mid, axis=1)) < 0.15
        assert (ex.voxels.coords >= 0).all()
        assert ex.targets["commands"][0] == codec.START and ex.targets["commands"][-1] == codec.STOP


def test_upright_part_keeps_yaw_and_translation_and_refuses_a_scan_on_its_side():
    m = yaw_translation(0.7, (1.0, -2.0, 0.3))
    tilt = np.eye(4)
    tilt[:3, :3] = [[1, 0, 0], [0, math.cos(0.01), -math.sin(0.01)], [0, math.sin(0.01), math.cos(0.01)]]
    assert np.allclose(data.upright_part(m), m)
    tilted = m.copy()
    tilted[:3, :3] = m[:3, :3] @ tilt[:3, :3]  # as the data layer builds it: level first, then turn
    assert np.allclose(data.upright_part(tilted), m)
    side = np.eye(4)
    side[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    with pytest.raises(ValueError, match="side"):
        data.upright_part(side)


def test_sampler_gives_disjoint_examples_to_ranks_and_resumes_the_same_stream():
    r0 = list(data.StepSampler(0, 4, 3, rank=0, world=2))
    r1 = list(data.StepSampler(0, 4, 3, rank=1, world=2))
    assert not set(r0) & set(r1) and sorted(r0 + r1) == list(range(24))
    assert list(data.StepSampler(2, 4, 3, rank=1, world=2)) == r1[6:]


def test_collate_shifts_targets_one_line_and_pads(scenes):
    source = data.FolderScenes([scenes])
    examples = data.Examples(source, run_seed=0, voxel_size=0.04, max_len=160, augment=None)
    a, b = examples[0], examples[1]
    batch = data.collate([a, b])
    n = len(a.targets["commands"]) - 1
    assert batch.coords[:, 0].tolist().count(0) == len(a.voxels.coords)
    assert torch.equal(batch.commands[0, :n], torch.from_numpy(a.targets["commands"][:-1]))
    assert torch.equal(batch.targets["commands"][0, :n], torch.from_numpy(a.targets["commands"][1:]))
    assert batch.targets["valid"][0].sum() == n and batch.targets["valid"].shape == batch.commands.shape


def test_folder_source_refuses_an_empty_folder_and_synthetic_refuses_held_out_seeds(tmp_path):
    with pytest.raises(ValueError, match="no scenes"):
        data.FolderScenes([tmp_path])
    with pytest.raises(ValueError, match="held out"):
        data.SyntheticScenes(0, data.EVAL_SEED_START + 1)


# ---------------------------------------------------------------------------------
# Training runs


def test_a_few_steps_on_three_scenes_reduce_the_loss(scenes, tmp_path):
    config = tiny_config(tmp_path, steps_per_epoch=12, batch_size=2)
    assert run_train(config, scenes, tmp_path / "run", "--no-augment") == 0
    rows = train.curves.read_rows(tmp_path / "run" / "loss.csv")
    assert len(rows) == 12
    first, last = np.mean([r["loss"] for r in rows[:3]]), np.mean([r["loss"] for r in rows[-3:]])
    assert last < 0.85 * first, (first, last)
    png = (tmp_path / "run" / "loss.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 1000


def test_resume_continues_from_the_saved_epoch_with_identical_state(scenes, tmp_path):
    config = tiny_config(tmp_path, epochs=2)
    assert run_train(config, scenes, tmp_path / "straight") == 0
    assert run_train(config, scenes, tmp_path / "resumed", "--epochs", "1") == 0
    first = torch.load(tmp_path / "resumed" / "last.pt", weights_only=False)
    assert first["epoch"] == 1 and first["step"] == 2
    assert run_train(config, scenes, tmp_path / "resumed", "--resume") == 0
    a = torch.load(tmp_path / "straight" / "last.pt", weights_only=False)
    b = torch.load(tmp_path / "resumed" / "last.pt", weights_only=False)
    assert a["epoch"] == b["epoch"] == 2
    for key in a["model"]:
        assert torch.equal(a["model"][key], b["model"][key]), key
    assert not torch.equal(a["model"]["decoder.norm.weight"], first["model"]["decoder.norm.weight"])
    rows_a = train.curves.read_rows(tmp_path / "straight" / "loss.csv")
    rows_b = train.curves.read_rows(tmp_path / "resumed" / "loss.csv")
    assert [r["loss"] for r in rows_a] == [r["loss"] for r in rows_b] and len(rows_a) == 4


def test_a_run_folder_is_not_overwritten_and_bad_options_are_one_line_errors(scenes, tmp_path, capsys):
    config = tiny_config(tmp_path, steps_per_epoch=1)
    assert run_train(config, scenes, tmp_path / "run") == 0
    assert run_train(config, scenes, tmp_path / "run") == 1
    assert "--resume" in capsys.readouterr().err
    assert run_train(config, scenes, tmp_path / "other", "--resume") == 1
    assert "no " in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text('{"model": {"d_model": 30, "n_heads": 4}}')
    assert run_train(bad, scenes, tmp_path / "x") == 1
    assert "n_heads" in capsys.readouterr().err
    bad.write_text('{"train": {"learning_rate": 1}}')
    assert run_train(bad, scenes, tmp_path / "x") == 1
    assert "unknown 'train' keys learning_rate" in capsys.readouterr().err
    assert run_train(tmp_path / "missing.json", scenes, tmp_path / "x") == 1
    from model_runtime.cli import main

    assert main(["train", "--out", str(tmp_path / "y")]) == 1
    assert "--synthetic" in capsys.readouterr().err


def test_shipped_configs_build_their_models():
    from model_runtime.model.network import CONFIGS

    for name in ("small", "thesis"):
        model_cfg, recipe = train.load_config(name)
        assert model_cfg == CONFIGS[name]
        assert recipe.lr_at(0) > 0


def test_schedules():
    cosine = train.Recipe(lr=1e-3, warmup_steps=10, epochs=2, steps_per_epoch=50, min_lr_ratio=0.1)
    assert cosine.lr_at(0) == pytest.approx(1e-4) and cosine.lr_at(9) == pytest.approx(1e-3)
    assert cosine.lr_at(99) == pytest.approx(1e-4) and cosine.lr_at(500) == pytest.approx(1e-4)
    step = train.Recipe(lr=1e-4, schedule="step", warmup_steps=0, steps_per_epoch=5, step_epochs=10)
    assert step.lr_at(49) == 1e-4 and step.lr_at(50) == 5e-5 and step.lr_at(100) == 2.5e-5


# ---------------------------------------------------------------------------------
# Export


def test_export_writes_the_runtime_format_with_the_same_keys(scenes, tmp_path):
    from model_runtime.runtime import load_weights

    config = tiny_config(tmp_path, steps_per_epoch=1)
    assert run_train(config, scenes, tmp_path / "run") == 0
    checkpoint = tmp_path / "run" / "last.pt"
    state = torch.load(checkpoint, weights_only=False)
    model = SceneScriptModel(train.ModelConfig(**state["model_config"]))
    model.load_state_dict(state["model"])
    expected = state_to_numpy(model)
    for dtype, tol in (("float32", 0.0), ("float16", 1e-3)):
        out = train.export(checkpoint, tmp_path / f"w_{dtype}.npz", dtype=dtype)
        weights = load_weights(out)
        assert set(weights.arrays) == set(expected)
        for key, value in expected.items():
            np.testing.assert_allclose(weights[key], value, rtol=tol, atol=tol)
        assert weights.config["d_model"] == 32 and weights.config["training"]["epoch"] == 1
        assert json.loads(out.with_suffix(".json").read_text())["channels"] == [4, 8, 8, 16, 16]
    with pytest.raises(ValueError, match="no such checkpoint"):
        train.export(tmp_path / "none.pt", tmp_path / "x.npz")


# ---------------------------------------------------------------------------------
# Several processes


def test_two_gloo_processes_under_torchrun_end_with_identical_weights(scenes, tmp_path):
    config = tiny_config(tmp_path, steps_per_epoch=2)
    worker = Path(__file__).with_name("ddp_train_worker.py")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
                             str(worker), str(config), str(scenes), str(tmp_path / "run")],
                            capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    r0 = torch.load(tmp_path / "run" / "rank0.pt")
    r1 = torch.load(tmp_path / "run" / "rank1.pt")
    assert r0["world"] == r1["world"] == 2
    for key in r0["params"]:
        assert torch.equal(r0["params"][key], r1["params"][key]), key
    saved = torch.load(tmp_path / "run" / "last.pt", weights_only=False)
    initial = SceneScriptModel(train.ModelConfig(**saved["model_config"]))
    assert saved["step"] == 2 and not torch.equal(saved["model"]["decoder.norm.weight"], initial.decoder.norm.weight)
    assert len(train.curves.read_rows(tmp_path / "run" / "loss.csv")) == 2  # one writer: rank 0
