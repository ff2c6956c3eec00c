"""Run by tests/core/test_train.py under torchrun: train a few steps in this process of a
DistributedDataParallel group, then save this rank's parameters for the test to compare.

    torchrun --standalone --nproc_per_node 2 tests/core/ddp_train_worker.py CONFIG DATA OUT
"""

import os
import sys
from pathlib import Path

import torch

from model_runtime.model import train


def main() -> int:
    config, data_dir, out = sys.argv[1:4]
    model_cfg, recipe = train.load_config(config)
    summary = train.train(model_cfg, recipe, out=out, data_dirs=[data_dir], augment=True, workers=0, threads=1)
    rank = int(os.environ["RANK"])
    params = {k: v.detach().clone() for k, v in summary["model"].named_parameters()}
    torch.save({"params": params, "world": int(os.environ["WORLD_SIZE"])}, Path(out) / f"rank{rank}.pt")
    return 0


if __name__ == "__main__":
    sys.exit(main())
