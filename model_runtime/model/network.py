"""The network: a sparse-convolution encoder over the voxelised scan and a transformer
decoder that writes one whole scene-script line per step.

Read top to bottom: config, encoder, decoder, the model that joins them, the loss.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from . import codec
from .sparse import SparseBlock, SparseTensor

N_FREQ = 6  # Fourier frequencies per parameter value in the decoder's input embedding
IN_FEATURES = 5  # per voxel: mean point offset inside the voxel (3), log point count, height


@dataclass
class ModelConfig:
    voxel_size: float = 0.04
    channels: tuple[int, ...] = (16, 32, 64, 128, 256)  # five stride-2 levels; the thesis: 16…512
    d_model: int = 256
    n_layers: int = 4
    n_heads: int = 8
    d_ff: int = 1024
    dropout: float = 0.1
    max_len: int = 160  # decoder steps: START + entities + STOP
    grid: tuple[int, int, int] = (32, 32, 8)  # positional-encoding table sizes on the coarsest grid

    def __post_init__(self):
        self.channels = tuple(self.channels)
        self.grid = tuple(self.grid)
        if self.d_model % self.n_heads:
            raise ValueError(f"n_heads ({self.n_heads}) must divide d_model ({self.d_model})")

    def to_dict(self) -> dict:
        return asdict(self)


CONFIGS = {
    "small": ModelConfig(dropout=0.0),  # trains on a 2-core CPU in an hour or two, on endless fresh data
    "thesis": ModelConfig(channels=(16, 32, 64, 128, 512), d_model=512, n_layers=6, n_heads=8, d_ff=2048),
}


# ---------------------------------------------------------------------------------
# Encoder


class Encoder(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        widths = (IN_FEATURES, *cfg.channels)
        self.levels = nn.ModuleList(SparseBlock(a, b) for a, b in zip(widths[:-1], widths[1:]))
        self.project = nn.Linear(cfg.channels[-1], cfg.d_model)
        self.pos = nn.ModuleList(nn.Embedding(n, cfg.d_model) for n in cfg.grid)
        self.grid = cfg.grid

    def forward(self, voxels: SparseTensor, batch_size: int) -> tuple[torch.Tensor, torch.Tensor]:
        """→ tokens (B, K, d_model) and their padding mask (B, K), True where padded."""
        x = voxels
        for level in self.levels:
            x = level(x)
        feats = self.project(x.feats)
        for axis, table in enumerate(self.pos):
            feats = feats + table(x.coords[:, 1 + axis].clamp(max=self.grid[axis] - 1))
        return pad_by_batch(feats, x.coords[:, 0], batch_size)


def pad_by_batch(feats: torch.Tensor, batch: torch.Tensor, batch_size: int):
    counts = torch.bincount(batch, minlength=batch_size)
    K = max(int(counts.max()), 1)
    tokens = feats.new_zeros(batch_size, K, feats.shape[1])
    padding = torch.ones(batch_size, K, dtype=torch.bool, device=feats.device)
    order = torch.argsort(batch, stable=True)
    slot = torch.arange(len(batch), device=batch.device) - torch.repeat_interleave(torch.cumsum(counts, 0) - counts, counts)
    tokens[batch[order], slot] = feats[order]
    padding[batch[order], slot] = False
    return tokens, padding


# ---------------------------------------------------------------------------------
# Decoder


class Attention(nn.Module):
    def __init__(self, d: int, heads: int, dropout: float):
        super().__init__()
        self.heads, self.dropout = heads, dropout
        self.q, self.k, self.v, self.o = (nn.Linear(d, d) for _ in range(4))

    def forward(self, x, memory, mask):
        B, T, d = x.shape
        split = lambda t: t.view(B, -1, self.heads, d // self.heads).transpose(1, 2)  # noqa: E731
        out = F.scaled_dot_product_attention(split(self.q(x)), split(self.k(memory)), split(self.v(memory)),
                                             attn_mask=mask, dropout_p=self.dropout if self.training else 0.0)
        return self.o(out.transpose(1, 2).reshape(B, T, d))


class DecoderLayer(nn.Module):
    """Pre-norm: causal self-attention over the lines so far, cross-attention to the scan, feed-forward."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        d = cfg.d_model
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)
        self.self_attn = Attention(d, cfg.n_heads, cfg.dropout)
        self.cross_attn = Attention(d, cfg.n_heads, cfg.dropout)
        self.ff = nn.Sequential(nn.Linear(d, cfg.d_ff), nn.ReLU(), nn.Linear(cfg.d_ff, d))
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x, memory, causal_mask, memory_mask):
        h = self.norm1(x)
        x = x + self.drop(self.self_attn(h, h, causal_mask))
        x = x + self.drop(self.cross_attn(self.norm2(x), memory, memory_mask))
        return x + self.drop(self.ff(self.norm3(x)))


def fourier(values: torch.Tensor) -> torch.Tensor:
    """(…, P) values in [0, 1] → (…, P · 2 · N_FREQ) sines and cosines."""
    freqs = (2.0 ** torch.arange(N_FREQ, dtype=values.dtype, device=values.device)) * math.pi
    angles = values.unsqueeze(-1) * freqs
    return torch.cat([angles.sin(), angles.cos()], -1).flatten(-2)


class Decoder(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        d = cfg.d_model
        self.command = nn.Embedding(len(codec.COMMAND_NAMES), d)
        self.values = nn.Linear(codec.MAX_PARAMS * 2 * N_FREQ, d)
        self.step = nn.Embedding(cfg.max_len, d)
        self.layers = nn.ModuleList(DecoderLayer(cfg) for _ in range(cfg.n_layers))
        self.norm = nn.LayerNorm(d)
        self.command_head = nn.Linear(d, len(codec.COMMAND_NAMES))
        self.heads = nn.ModuleDict()  # one per (command, parameter)
        for command, params in codec.PARAMS.items():
            for p in params:
                self.heads[head_name(command, p)] = TwoStageHead(d, p) if p.cell else OneStageHead(d, p)

    def embed(self, commands, values):
        T = commands.shape[1]
        return self.command(commands) + self.values(fourier(values)) + self.step(torch.arange(T, device=commands.device))

    def forward(self, commands, values, memory, memory_padding):
        """Previous lines (B, T) + (B, T, P) → hidden states (B, T, d)."""
        x = self.embed(commands, values)
        T = x.shape[1]
        causal = torch.ones(T, T, dtype=torch.bool, device=x.device).tril()
        memory_mask = ~memory_padding[:, None, None, :]
        for layer in self.layers:
            x = layer(x, memory, causal, memory_mask)
        return self.norm(x)


def head_name(command: int, param: codec.Param) -> str:
    return f"{codec.COMMAND_NAMES[command]}_{param.name}"


class OneStageHead(nn.Module):
    """A parameter's bin (classes over all its bins) and the fraction inside the bin."""

    def __init__(self, d: int, param: codec.Param):
        super().__init__()
        self.bins = nn.Linear(d, param.bins)
        self.frac = nn.Linear(d, 1)

    def loss(self, h, bins, fracs):
        """Summed cross-entropy of the bins and L1 of the fractions."""
        frac = torch.sigmoid(self.frac(h)).squeeze(1)
        return F.cross_entropy(self.bins(h), bins, reduction="sum"), (frac - fracs).abs().sum()


class TwoStageHead(nn.Module):
    """A floor-plan position: the cell, then — knowing the cell — the bin inside it and
    the fraction inside that bin. Training conditions the second stage on the true
    cell, decoding on the chosen one."""

    def __init__(self, d: int, param: codec.Param):
        super().__init__()
        self.param = param
        self.cells = nn.Linear(d, param.cells)
        self.embed = nn.Embedding(param.cells, d)
        self.trunk = nn.Linear(d, d)
        self.fine = nn.Linear(d, param.fine)
        self.frac = nn.Linear(d, 1)

    def inside(self, h, cell):
        """→ (logits of the bins inside `cell`, fraction logit)."""
        z = torch.relu(self.trunk(h + self.embed(cell)))
        return self.fine(z), self.frac(z).squeeze(-1)

    def loss(self, h, bins, fracs):
        cell, fine = self.param.split(bins)
        fine_logits, frac_logit = self.inside(h, cell)
        ce = F.cross_entropy(self.cells(h), cell, reduction="sum") + F.cross_entropy(fine_logits, fine, reduction="sum")
        return ce, (torch.sigmoid(frac_logit) - fracs).abs().sum()


# ---------------------------------------------------------------------------------
# The model and its loss


class SceneScriptModel(nn.Module):
    def __init__(self, cfg: ModelConfig | None = None):
        super().__init__()
        self.cfg = cfg or ModelConfig()
        self.encoder = Encoder(self.cfg)
        self.decoder = Decoder(self.cfg)

    def forward(self, voxels: SparseTensor, batch_size: int, commands, values):
        memory, padding = self.encoder(voxels, batch_size)
        return self.decoder(commands, values, memory, padding)

    def loss(self, hidden, targets) -> tuple[torch.Tensor, dict[str, float]]:
        """Cross-entropy on the next command and on each used parameter's bin (both stages
        of a two-stage one), L1 on the fraction inside the true bin. `targets` are shifted one step: hidden state t
        predicts line t + 1."""
        dec = self.decoder
        valid = targets["valid"]  # (B, T) steps that exist
        cmd_loss = F.cross_entropy(dec.command_head(hidden)[valid], targets["commands"][valid])
        bin_loss, frac_loss, n = hidden.new_zeros(()), hidden.new_zeros(()), 0
        for command, params in codec.PARAMS.items():
            rows = valid & (targets["commands"] == command)
            if not rows.any():
                continue
            h = hidden[rows]
            for j, p in enumerate(params):
                ce, l1 = dec.heads[head_name(command, p)].loss(h, targets["bins"][rows][:, j], targets["fracs"][rows][:, j])
                bin_loss, frac_loss = bin_loss + ce, frac_loss + l1
                n += len(h)
        n = max(n, 1)
        total = cmd_loss + bin_loss / n + 4.0 * frac_loss / n
        return total, {"command": cmd_loss.item(), "bins": bin_loss.item() / n, "fracs": frac_loss.item() / n}


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def state_to_numpy(model: SceneScriptModel) -> dict[str, np.ndarray]:
    """Every weight and buffer as float32 numpy, for the numpy runtime's .npz."""
    return {k: v.detach().cpu().float().numpy() for k, v in model.state_dict().items()
            if not k.endswith("num_batches_tracked")}
