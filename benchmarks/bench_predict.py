"""End-to-end `predict` time per stage, numpy backend beside torch, on an apartment scan.

    .venv/bin/python benchmarks/bench_predict.py [--weights W.npz] [--repeats 5] [--points 150000]

The scan: the synthetic generator's scene (seed 0 by default: a ~150,000-point
apartment) in a random frame, written to a PLY so that reading is timed too. Without
shipped weights the 'small' config is randomly initialised: fine for timing, except
that random weights decide the number of decoder steps by chance; so the decoder is
also timed at the scene's true length (its ground-truth lines fed step by step, as
greedy decoding feeds its own). Target: median ≤ 1 s end to end with numpy on this
2-core machine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from model_runtime.model import codec
from model_runtime.pointcloud import preprocess, write_ply
from model_runtime.predict import DEFAULT_WEIGHTS, STAGES, Backend, predict_scan
from model_runtime.synth import generate_scene


def random_small_weights(path: Path) -> Path:
    import torch

    from model_runtime.model.network import CONFIGS, SceneScriptModel, state_to_numpy
    from model_runtime.runtime import save_weights

    torch.manual_seed(0)
    model = SceneScriptModel(CONFIGS["small"]).eval()
    return save_weights(path, state_to_numpy(model), model.cfg.to_dict())


def decoder_at_length(backend: Backend, cloud: np.ndarray, lines: list[codec.Line]) -> float:
    """Seconds to run the decoder over `lines` one step at a time, as greedy decoding does."""
    from model_runtime.model.features import voxel_input
    from model_runtime.runtime.decode import line_values, next_line

    prepared = preprocess(cloud, voxel_size=backend.voxel_size)
    memory = backend.encode(voxel_input(prepared.cloud.xyz, backend.voxel_size))
    started = time.perf_counter()
    if backend.name == "numpy":
        model = backend._model
        state = model.start(memory)
        for line in lines:
            hidden = model.step(state, line.command, line_values(line))
            next_line(model.command_logits(hidden), lambda c, j, cell: model.head(c, j, cell, hidden))
    else:
        import torch

        dec = backend._model.decoder
        with torch.no_grad():
            values = np.stack([line_values(line) for line in lines])
            commands = [line.command for line in lines]
            for t in range(1, len(lines) + 1):
                hidden = dec(torch.tensor([commands[:t]]), torch.from_numpy(values[:t])[None], *memory)[0, -1]
                dec.command_head(hidden)
    return time.perf_counter() - started


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", type=Path, default=None, help="default: the shipped weights, else random 'small'")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--points", type=int, default=150_000)
    parser.add_argument("--backends", default="numpy,torch")
    parser.add_argument("--torch-threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    args = parser.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="bench_predict_"))
    weights = args.weights or (DEFAULT_WEIGHTS if DEFAULT_WEIGHTS.exists() else None)
    if weights is None:
        weights = random_small_weights(tmp / "random_small.npz")
        print("weights: RANDOMLY INITIALISED 'small' config (timing only; the script is junk)")
    else:
        print(f"weights: {weights}")
    synth = generate_scene(args.seed, randomize_frame=True)
    # The confident points first (what the dataset's reader keeps), topped up with the
    # uncertain ones where the scene has fewer than --points: more noise, never less work.
    xyz = np.concatenate([synth.xyz[synth.good], synth.xyz[~synth.good]])[: args.points]
    if len(xyz) > args.points:
        xyz = xyz[np.random.default_rng(0).choice(len(xyz), args.points, replace=False)]
    scan = write_ply(tmp / "apartment.ply", xyz)
    truth = codec.scene_to_lines(synth.scene)
    print(f"scan: synthetic seed {args.seed}, {len(xyz):,} points, {len(synth.scene.walls)} walls, "
          f"{len(synth.scene.doors)} doors, {len(synth.scene.windows)} windows ({len(truth) - 1} decoder steps to STOP)")

    for name in args.backends.split(","):
        try:
            if name == "torch" and args.torch_threads:
                import torch

                torch.set_num_threads(args.torch_threads)
            started = time.perf_counter()
            backend = Backend(weights, name)
            load = time.perf_counter() - started
        except (ImportError, ValueError) as exc:
            print(f"{name}: skipped ({exc})")
            continue
        runs, info = [], {}
        for _ in range(args.repeats + 1):  # the first run warms caches and is not counted
            timings: dict = {}
            _, info = predict_scan(scan, weights=backend, timings=timings, method="network")
            runs.append(timings)
        runs = runs[1:]
        totals = [sum(r[s] for s in STAGES) for r in runs]
        stages = "  ".join(f"{s} {statistics.median(r[s] for r in runs):.3f}" for s in STAGES)
        print(f"\n{name}: load {load:.2f} s; {info['voxels']:,} voxels → {info['tokens']} tokens; "
              f"greedy decoding wrote {info['lines']} lines{' (hit the length limit)' if info['hit_length_limit'] else ''}")
        print(f"  median per stage (s): {stages}")
        print(f"  end to end: median {statistics.median(totals):.3f} s, min {min(totals):.3f}, max {max(totals):.3f} "
              f"over {len(runs)} runs")
        steps = truth[:-1][: backend.max_len]  # START and the entities: the inputs before STOP
        at_length = statistics.median(decoder_at_length(backend, xyz, steps) for _ in range(3))
        others = statistics.median(sum(r[s] for s in STAGES if s != "decoder") for r in runs)
        print(f"  decoder at the scene's length ({len(steps)} steps): {at_length:.3f} s "
              f"({1000 * at_length / len(steps):.1f} ms/step) → end to end ≈ {others + at_length:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
