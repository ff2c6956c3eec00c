"""How fast training goes here: seconds per optimizer step, split into data and compute.

    .venv/bin/python benchmarks/bench_train.py [--config small] [--batch-size 4] [--steps 6] [--threads 2]

Examples are generated synthetic apartments (as `train --synthetic` makes them), built in
this process first (data time: generate + augment + canonical frame + voxelise), then
trained on (compute time: forward + loss + backward + AdamW). The first step is left out
of the compute figure (allocator warm-up). With `--workers 1` in `train`, data is made
in a second process while the first trains, so a step costs about the larger of the two
on two free cores, and more when they share them.
"""

import argparse
import sys
import time

import numpy as np
import torch

from model_runtime.model import data, train
from model_runtime.model.network import SceneScriptModel, count_parameters


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="small")
    p.add_argument("--batch-size", type=int, default=4)
    p.add_argument("--steps", type=int, default=6)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    model_cfg, recipe = train.load_config(args.config)
    examples = data.Examples(data.SyntheticScenes(hard_fraction=recipe.hard_fraction), run_seed=args.seed,
                             voxel_size=model_cfg.voxel_size, max_len=model_cfg.max_len)
    n = args.batch_size * (args.steps + 1)
    start = time.perf_counter()
    items = [examples[i] for i in range(n)]
    data_s = (time.perf_counter() - start) / n
    voxels = np.mean([len(e.voxels.coords) for e in items])
    lines = np.mean([len(e.targets["commands"]) for e in items])

    model = SceneScriptModel(model_cfg)
    step = train.TrainStep(model)
    optimizer = torch.optim.AdamW(model.parameters(), lr=recipe.lr, weight_decay=recipe.weight_decay)
    times = []
    for k in range(args.steps + 1):
        batch = data.collate(items[k * args.batch_size:(k + 1) * args.batch_size])
        t = time.perf_counter()
        train._one_step(step, optimizer, None, None, batch, recipe, k, train.Dist())
        times.append(time.perf_counter() - t)
    compute = float(np.median(times[1:]))
    per_step_data = data_s * args.batch_size
    print(f"train[{args.config}]: {count_parameters(model):,} parameters, batch {args.batch_size}, "
          f"{args.threads} threads; scenes of {voxels:,.0f} voxels and {lines:.0f} lines on average")
    print(f"  data    {data_s:.2f} s a scene ({per_step_data:.1f} s a step)")
    print(f"  compute {compute:.2f} s a step (median of {args.steps}; first step {times[0]:.1f} s)")
    print(f"  => {compute:.1f}-{compute + per_step_data:.1f} s a step, "
          f"{3600 / (compute + per_step_data) * args.batch_size:.0f}-{3600 / compute * args.batch_size:.0f} scenes/h "
          f"(data in a worker on free cores … data in line)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
