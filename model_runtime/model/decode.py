"""Greedy decoding with the torch network: the same algorithm as the numpy runtime
(`runtime.decode`), whose step rule (`next_line`, `line_values`) it shares, so the two
backends can differ only by floating-point rounding.

Each step runs the decoder over the whole prefix (no cache): simple, and an independent
check of the numpy runtime's KV cache. Eval mode, no gradients.
"""

from __future__ import annotations

import numpy as np
import torch

from ..runtime.decode import line_values, next_line
from ..runtime.weights import load_weights
from . import codec
from .features import VoxelInput
from .network import ModelConfig, SceneScriptModel, head_name
from .sparse import SparseTensor


def model_from_npz(path) -> SceneScriptModel:
    """A SceneScriptModel in eval mode with the weights of a runtime .npz (see runtime.weights)."""
    weights = load_weights(path)
    known = set(ModelConfig.__dataclass_fields__)
    model = SceneScriptModel(ModelConfig(**{k: v for k, v in weights.config.items() if k in known}))
    state = model.state_dict()
    missing = [k for k in state if k not in weights.arrays and not k.endswith("num_batches_tracked")]
    if missing:
        raise ValueError(f"{path}: no array '{missing[0]}' (weights of another model?)")
    for name, tensor in state.items():
        if name in weights.arrays:
            if tuple(tensor.shape) != weights.arrays[name].shape:
                raise ValueError(f"{path}: '{name}' has shape {weights.arrays[name].shape}, "
                                 f"the config makes {tuple(tensor.shape)}")
            state[name] = torch.from_numpy(weights.arrays[name]).to(tensor.dtype)
    model.load_state_dict(state)
    return model.eval()


def sparse_input(voxels: VoxelInput) -> SparseTensor:
    """One scan's voxels as the encoder's input (batch index 0)."""
    coords = torch.from_numpy(np.asarray(voxels.coords, np.int64))
    coords = torch.cat([torch.zeros(len(coords), 1, dtype=torch.int64), coords], 1)
    return SparseTensor(coords, torch.from_numpy(np.asarray(voxels.feats, np.float32)))


@torch.no_grad()
def encode(model: SceneScriptModel, voxels: VoxelInput) -> tuple[torch.Tensor, torch.Tensor]:
    """→ encoder tokens (1, K, d) and their padding mask (1, K)."""
    if len(voxels.coords) == 0:
        raise ValueError("no voxels to encode: the scan has no points inside the network's frame")
    model.eval()
    return model.encoder(sparse_input(voxels), 1)


@torch.no_grad()
def greedy_decode(model: SceneScriptModel, memory: torch.Tensor, padding: torch.Tensor,
                  max_len: int | None = None, on_line=None) -> list[codec.Line]:
    """The entity lines the network writes (START and STOP left out), at most `max_len` steps;
    `on_line(lines so far, steps)` after each line, as in `runtime.decode.greedy_decode`."""
    model.eval()
    dec = model.decoder
    steps = min(max_len or model.cfg.max_len, model.cfg.max_len)
    commands = [codec.START]
    values = [np.zeros(codec.MAX_PARAMS, np.float32)]
    lines: list[codec.Line] = []
    for _ in range(steps):
        hidden = dec(torch.tensor([commands]), torch.from_numpy(np.stack(values))[None], memory, padding)[0, -1]

        def head(command: int, j: int, cell):
            param = codec.PARAMS[command][j]
            module = dec.heads[head_name(command, param)]
            if not param.cell:
                return module.bins(hidden).numpy(), float(torch.sigmoid(module.frac(hidden))[0])
            if cell is None:
                return module.cells(hidden).numpy(), None
            inside, frac = module.inside(hidden, torch.tensor(cell))
            return inside.numpy(), float(torch.sigmoid(frac))

        line = next_line(dec.command_head(hidden).numpy(), head)
        if line.command == codec.STOP:
            break
        lines.append(line)
        commands.append(line.command)
        values.append(line_values(line))
        if on_line is not None:
            on_line(len(lines), steps)
    return lines
