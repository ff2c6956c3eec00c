"""Shared by test_runtime.py and test_predict.py: a tiny, randomly initialised
SceneScriptModel saved as runtime weights, and a box room to scan."""

from __future__ import annotations

import math

import numpy as np

TINY = dict(channels=(4, 8, 8, 16, 16), d_model=32, n_layers=2, n_heads=4, d_ff=64, max_len=24)


def tiny_model(seed: int = 0, command_bias: dict[int, float] | None = None):
    """The tiny model in eval mode, its BatchNorm statistics and affine set to non-trivial
    values (fresh ones are 0/1, under which folding errors would not show).
    `command_bias` sets biases of the command head, e.g. {STOP: -20}: it never stops."""
    import torch

    from model_runtime.model.network import ModelConfig, SceneScriptModel

    torch.manual_seed(seed)
    model = SceneScriptModel(ModelConfig(**TINY))
    g = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        for module in model.modules():
            if isinstance(module, torch.nn.BatchNorm1d):
                n = module.num_features
                module.running_mean.copy_(torch.randn(n, generator=g) * 0.3)
                module.running_var.copy_(torch.rand(n, generator=g) + 0.5)
                module.weight.copy_(torch.rand(n, generator=g) + 0.5)
                module.bias.copy_(torch.randn(n, generator=g) * 0.2)
        for command, bias in (command_bias or {}).items():
            model.decoder.command_head.bias[command] = bias
    return model.eval()


def save_tiny(path, **kwargs):
    from model_runtime.model.network import state_to_numpy
    from model_runtime.runtime import save_weights

    model = tiny_model(**kwargs)
    save_weights(path, state_to_numpy(model), model.cfg.to_dict())
    return model


def box_room(seed: int = 0, size=(5.0, 4.0), height: float = 2.6, spacing: float = 0.03,
             yaw: float = 0.3, shift=(12.0, -7.0, 1.5)) -> np.ndarray:
    """(N, 3) float32 points on the floor and four walls of a box room, with noise, turned
    by `yaw` and moved by `shift` (so the canonical frame has work to do)."""
    rng = np.random.default_rng(seed)
    w, d = size
    parts = []
    for length, place in ((w, lambda s, z: (s, 0 * s, z)), (w, lambda s, z: (s, 0 * s + d, z)),
                          (d, lambda s, z: (0 * s, s, z)), (d, lambda s, z: (0 * s + w, s, z))):
        n = int(length * height / spacing**2)
        parts.append(np.stack(place(rng.uniform(0, length, n), rng.uniform(0, height, n)), 1))
    n = int(w * d / spacing**2 / 4)
    parts.append(np.stack([rng.uniform(0, w, n), rng.uniform(0, d, n), np.zeros(n)], 1))
    xyz = np.concatenate(parts) + rng.normal(0, 0.005, (sum(map(len, parts)), 3))
    c, s = math.cos(yaw), math.sin(yaw)
    xyz = xyz @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + np.asarray(shift)
    return xyz.astype(np.float32)
