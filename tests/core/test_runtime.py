"""The numpy runtime against the torch model it mirrors: same tokens, same logits, same
decoded lines, on a voxelised scan; and it runs where torch cannot be imported."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from model_runtime.model import codec  # noqa: E402
from model_runtime.model import decode as torch_decode  # noqa: E402
from model_runtime.model import sparse as torch_sparse  # noqa: E402
from model_runtime.model.features import voxel_input  # noqa: E402
from model_runtime.model.network import fourier as torch_fourier  # noqa: E402
from model_runtime.pointcloud import preprocess  # noqa: E402
from model_runtime.runtime import NumpyModel, WeightsError, greedy_decode, load_weights, save_weights  # noqa: E402
from model_runtime.runtime import network as np_network  # noqa: E402
from model_runtime.runtime import sparse as np_sparse  # noqa: E402
from model_runtime.runtime.decode import line_values  # noqa: E402
from model_runtime.synth import generate_scene  # noqa: E402

from tiny_scenescript import box_room, save_tiny  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("weights") / "tiny.npz"
    model = save_tiny(path)
    return model, path, NumpyModel(load_weights(path))


@pytest.fixture(scope="module")
def voxels():
    return voxel_input(preprocess(box_room()).cloud.xyz)


def test_neighbour_pairs_equal_torch_tables():
    rng = np.random.default_rng(3)
    coords = np.unique(rng.integers(0, 10, (700, 3)), axis=0)  # dense, with many voxels on 0 (the borrow case)
    coords = coords[np.argsort(np_sparse.coord_keys(coords))]
    batched = torch.from_numpy(np.c_[np.zeros(len(coords), np.int64), coords])
    for stride in (1, 2):
        out, pairs = np_sparse.neighbour_pairs(coords, stride)
        torch_out = batched if stride == 1 else torch_sparse.downsample_coords(batched)
        assert np.array_equal(out, torch_out[:, 1:].numpy())
        expected = torch_sparse.neighbour_index(batched, torch_out, stride).numpy()
        assert np.array_equal(np_sparse.dense_index(pairs, len(out)), expected)
        assert (expected >= 0).sum() > 3 * len(out)  # the scene really has neighbours


def test_fourier_features_equal_torch():
    values = np.random.default_rng(0).uniform(0, 1, codec.MAX_PARAMS).astype(np.float32)
    assert np.allclose(np_network.fourier(values), torch_fourier(torch.from_numpy(values)).numpy(), atol=1e-5)


def test_encoder_tokens_equal_torch(tiny, voxels):
    model, _, numpy_model = tiny
    tokens = numpy_model.encode(voxels.coords, voxels.feats)
    memory, padding = torch_decode.encode(model, voxels)
    assert tokens.dtype == np.float32
    assert tokens.shape == tuple(memory.shape[1:]) and not padding.any()
    assert len(tokens) > 10
    np.testing.assert_allclose(tokens, memory[0].numpy(), atol=1e-4, rtol=1e-4)


def test_decoder_logits_equal_torch_step_by_step(tiny, voxels):
    """Teacher-forced on a real scene's lines: the cached steps of numpy give the
    hidden states, command logits and parameter logits of torch's whole-sequence pass."""
    model, _, numpy_model = tiny
    scene = generate_scene(2).scene
    lines = codec.scene_to_lines(scene)[: model.cfg.max_len]
    targets = codec.encode_targets(lines, model.cfg.max_len)
    memory, padding = torch_decode.encode(model, voxels)
    with torch.no_grad():
        hidden = model.decoder(torch.from_numpy(targets["commands"])[None],
                               torch.from_numpy(targets["values"])[None], memory, padding)[0]
        torch_commands = model.decoder.command_head(hidden).numpy()
    state = numpy_model.start(memory[0].numpy())
    for t, line in enumerate(lines):
        h = numpy_model.step(state, line.command, line_values(line))
        np.testing.assert_allclose(h, hidden[t].numpy(), atol=1e-4, rtol=1e-4)
        np.testing.assert_allclose(numpy_model.command_logits(h), torch_commands[t], atol=1e-4, rtol=1e-4)
        for command in codec.ENTITY_COMMANDS:
            for j, p in enumerate(codec.PARAMS[command]):
                module = model.decoder.heads[f"{codec.COMMAND_NAMES[command]}_{p.name}"]
                with torch.no_grad():
                    if p.cell:  # both stages: the cells, and the bins inside one cell
                        cell = 3
                        first, _ = numpy_model.head(command, j, None, h)
                        np.testing.assert_allclose(first, module.cells(hidden[t]).numpy(), atol=1e-4, rtol=1e-4)
                        inside, frac = numpy_model.head(command, j, cell, h)
                        expected, expected_frac = module.inside(hidden[t], torch.tensor(cell))
                        np.testing.assert_allclose(inside, expected.numpy(), atol=1e-4, rtol=1e-4)
                        assert abs(frac - torch.sigmoid(expected_frac).item()) < 1e-5
                    else:
                        first, frac = numpy_model.head(command, j, None, h)
                        np.testing.assert_allclose(first, module.bins(hidden[t]).numpy(), atol=1e-4, rtol=1e-4)
                        assert abs(frac - torch.sigmoid(module.frac(hidden[t])).item()) < 1e-5


def _same_lines(a: list[codec.Line], b: list[codec.Line]) -> None:
    assert [line.command for line in a] == [line.command for line in b]
    for x, y in zip(a, b):
        assert np.abs(np.subtract(x.values, y.values)).max(initial=0.0) < 1e-3  # every value within 1 mm (1 mrad)


@pytest.mark.parametrize("bias, expect", [({codec.STOP: -20.0}, "limit"), ({codec.STOP: 20.0}, "empty"), (None, "any")])
def test_greedy_decoding_same_lines_on_both_backends(tmp_path, voxels, bias, expect):
    model = save_tiny(tmp_path / "w.npz", seed=5, command_bias=bias)
    numpy_model = NumpyModel(load_weights(tmp_path / "w.npz"))
    memory, padding = torch_decode.encode(model, voxels)
    from_torch = torch_decode.greedy_decode(model, memory, padding)
    from_numpy = greedy_decode(numpy_model, numpy_model.encode(voxels.coords, voxels.feats))
    _same_lines(from_numpy, from_torch)
    if expect == "limit":  # never STOP: the length limit ends it, with every line an entity
        assert len(from_numpy) == model.cfg.max_len
        assert {line.command for line in from_numpy} <= set(codec.ENTITY_COMMANDS)
        assert len(greedy_decode(numpy_model, numpy_model.encode(voxels.coords, voxels.feats), 5)) == 5
    elif expect == "empty":
        assert from_numpy == []
    for line in from_numpy:  # decoded values stay in their parameters' ranges
        for p, value in zip(codec.PARAMS[line.command], line.values):
            assert p.low <= value <= p.high


def test_runtime_runs_with_torch_blocked(tiny, tmp_path):
    _, path, _ = tiny
    script = textwrap.dedent(f"""
        import sys
        sys.modules["torch"] = None  # any `import torch` now fails
        import numpy as np
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from tiny_scenescript import box_room
        from model_runtime.predict import predict_scan
        from model_runtime import language
        scene, info = predict_scan(box_room(), weights={str(path)!r}, backend="numpy")
        language.parse(language.format(scene))
        assert sys.modules["torch"] is None
        print("ok", info["tokens"], info["lines"])
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("ok ")


def test_weights_errors_are_one_line(tiny, tmp_path):
    _, path, _ = tiny
    cases = {"missing.npz": None, "garbage.npz": b"not a zip at all", "empty.npz": b""}
    for name, content in cases.items():
        target = tmp_path / name
        if content is not None:
            target.write_bytes(content)
        with pytest.raises(WeightsError) as error:
            load_weights(target)
        assert "\n" not in str(error.value) and name in str(error.value)
    arrays = dict(np.load(path))
    config = json.loads(str(arrays.pop("config.json")))
    np.savez(tmp_path / "bare.npz", **arrays)
    with pytest.raises(WeightsError, match="no 'config.json' inside"):
        load_weights(tmp_path / "bare.npz")
    (tmp_path / "bare.json").write_text(json.dumps(config))  # the config beside the weights works too
    assert load_weights(tmp_path / "bare.npz").config == config
    broken = {k: v for k, v in config.items() if k != "d_model"}
    save_weights(tmp_path / "broken.npz", arrays, broken)
    with pytest.raises(WeightsError, match="lacks d_model"):
        load_weights(tmp_path / "broken.npz")
    del arrays["decoder.norm.weight"]
    save_weights(tmp_path / "partial.npz", arrays, config)
    with pytest.raises(WeightsError, match="no array 'decoder.norm.weight'"):
        NumpyModel(load_weights(tmp_path / "partial.npz"))


def test_next_line_survives_broken_outputs():
    from model_runtime.runtime.decode import next_line

    def nan_heads(command, j, cell):
        p = codec.PARAMS[command][j]
        return np.full(p.fine if cell is not None else p.cells, np.nan), np.nan
    assert next_line(np.full(5, np.nan), nan_heads).command == codec.STOP
    start_wins = np.array([9.0, 0.0, 1.0, 0.0, 0.0])  # START is never a target: the best other command is taken
    line = next_line(start_wins, nan_heads)
    assert line.command == codec.WALL and np.isfinite(line.values).all()
