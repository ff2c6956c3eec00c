"""The network's forward pass in numpy: the encoder (sparse convolutions with their
BatchNorm folded in) and the decoder one step at a time with a KV cache.

It mirrors `model.network` (read that file for the why of the architecture); the only
differences are the ones inference allows: BatchNorm in eval mode is folded into the
convolution before it, the decoder computes the keys and values of the encoder tokens
once per scan and keeps those of earlier steps in a cache, and only the heads of the
chosen command are evaluated.
"""

from __future__ import annotations

import math

import numpy as np

from ..model import codec
from .sparse import sparse_conv
from .weights import Weights

N_FREQ = 6  # as model.network
BN_EPS = 1e-5  # torch's BatchNorm1d and LayerNorm defaults
LN_EPS = 1e-5
FREQS = ((2.0 ** np.arange(N_FREQ, dtype=np.float32)) * np.float32(math.pi)).astype(np.float32)


def layer_norm(x: np.ndarray, weight: np.ndarray, bias: np.ndarray) -> np.ndarray:
    mean = x.mean(-1, keepdims=True)
    centred = x - mean
    var = (centred * centred).mean(-1, keepdims=True)
    return centred / np.sqrt(var + LN_EPS) * weight + bias


def fourier(values: np.ndarray) -> np.ndarray:
    """(P,) values in [0, 1] → (P · 2 · N_FREQ,): per value its sines, then its cosines."""
    angles = values.astype(np.float32)[:, None] * FREQS
    return np.concatenate([np.sin(angles), np.cos(angles)], -1).reshape(-1)


def _fold_batchnorm(w: Weights, conv: str, norm: str) -> tuple[np.ndarray, np.ndarray]:
    """conv then BatchNorm (eval) == one conv with scaled weights and a bias."""
    scale = w[norm + ".weight"] / np.sqrt(w[norm + ".running_var"] + BN_EPS)
    weight = (w[conv + ".weight"] * scale).astype(np.float32)
    bias = (w[norm + ".bias"] - w[norm + ".running_mean"] * scale).astype(np.float32)
    return weight, bias


class _Layer:
    """One decoder layer's weights, transposed for x @ W."""

    def __init__(self, w: Weights, p: str, d: int):
        lin = lambda name: (np.ascontiguousarray(w[f"{p}{name}.weight"].T), w[f"{p}{name}.bias"])  # noqa: E731
        self.norms = [(w[f"{p}norm{i}.weight"], w[f"{p}norm{i}.bias"]) for i in (1, 2, 3)]
        q, k, v = (lin(f"self_attn.{n}") for n in "qkv")
        self.self_qkv = (np.concatenate([q[0], k[0], v[0]], 1), np.concatenate([q[1], k[1], v[1]]))
        self.self_o = lin("self_attn.o")
        self.cross_q, self.cross_k, self.cross_v, self.cross_o = (lin(f"cross_attn.{n}") for n in "qkvo")
        self.ff1, self.ff2 = lin("ff.0"), lin("ff.2")


class DecoderState:
    """What greedy decoding carries from step to step: the memory's keys and values per
    layer (computed once) and the cache of the earlier steps' keys and values."""

    def __init__(self, model: "NumpyModel", tokens: np.ndarray, max_len: int):
        h, dh = model.n_heads, model.d_model // model.n_heads
        self.step = 0
        self.memory = []
        for layer in model.layers:
            k = (tokens @ layer.cross_k[0] + layer.cross_k[1]).reshape(-1, h, dh).transpose(1, 0, 2)
            v = (tokens @ layer.cross_v[0] + layer.cross_v[1]).reshape(-1, h, dh).transpose(1, 0, 2)
            self.memory.append((np.ascontiguousarray(k), np.ascontiguousarray(v)))
        self.keys = [np.zeros((h, max_len, dh), np.float32) for _ in model.layers]
        self.values = [np.zeros((h, max_len, dh), np.float32) for _ in model.layers]


def _attend(q: np.ndarray, k: np.ndarray, v: np.ndarray) -> np.ndarray:
    """q (h, dh) over k, v (h, T, dh) → (h · dh,)."""
    scores = (k @ q[:, :, None])[:, :, 0] / np.float32(math.sqrt(q.shape[1]))  # (h, T)
    scores -= scores.max(1, keepdims=True)
    p = np.exp(scores)
    p /= p.sum(1, keepdims=True)
    return (p[:, None, :] @ v)[:, 0, :].reshape(-1)


class NumpyModel:
    """The network with numpy weights: `encode` a scan's voxels, then `step` the decoder."""

    def __init__(self, weights: Weights):
        cfg = weights.config
        self.config = cfg
        self.d_model, self.n_heads = int(cfg["d_model"]), int(cfg["n_heads"])
        self.max_len, self.grid = int(cfg["max_len"]), tuple(int(g) for g in cfg["grid"])
        self.voxel_size = float(cfg["voxel_size"])
        w = weights
        self.levels = []
        for i in range(len(cfg["channels"])):
            p = f"encoder.levels.{i}."
            self.levels.append((_fold_batchnorm(w, p + "down", p + "norm1"), _fold_batchnorm(w, p + "conv", p + "norm2")))
        self.project = (np.ascontiguousarray(w["encoder.project.weight"].T), w["encoder.project.bias"])
        self.pos = [w[f"encoder.pos.{axis}.weight"] for axis in range(3)]
        d = self.d_model
        self.command_embedding = w["decoder.command.weight"]
        self.values_embedding = (np.ascontiguousarray(w["decoder.values.weight"].T), w["decoder.values.bias"])
        self.step_embedding = w["decoder.step.weight"]
        self.layers = [_Layer(w, f"decoder.layers.{i}.", d) for i in range(int(cfg["n_layers"]))]
        self.final_norm = (w["decoder.norm.weight"], w["decoder.norm.bias"])
        self.command_head = (np.ascontiguousarray(w["decoder.command_head.weight"].T), w["decoder.command_head.bias"])
        self.heads = {command: [self._head(w, command, p) for p in params] for command, params in codec.PARAMS.items()}

    @staticmethod
    def _head(w: Weights, command: int, param: codec.Param) -> dict:
        """One parameter's head, matrices transposed for x @ W (see model.network's heads)."""
        p = f"decoder.heads.{codec.COMMAND_NAMES[command]}_{param.name}."
        lin = lambda name: (np.ascontiguousarray(w[p + name + ".weight"].T), w[p + name + ".bias"])  # noqa: E731
        first = lin("cells" if param.cell else "bins")
        if first[0].shape[1] != param.cells:
            raise ValueError(f"{w.source}: head {p[:-1]} has {first[0].shape[1]} classes, the codec {param.cells}")
        head = {"first": first, "frac": lin("frac")}
        if param.cell:
            head.update(embed=w[p + "embed.weight"], trunk=lin("trunk"), fine=lin("fine"))
        return head

    # -- encoder ---------------------------------------------------------------------

    def encode(self, coords: np.ndarray, feats: np.ndarray) -> np.ndarray:
        """(M, 3) voxel indices + (M, 5) features → (K, d_model) encoder tokens, in key order."""
        coords = np.asarray(coords, np.int64)
        x = np.asarray(feats, np.float32)
        if len(coords) == 0:
            raise ValueError("no voxels to encode: the scan has no points inside the network's frame")
        for (down_w, down_b), (conv_w, conv_b) in self.levels:
            coords, x = sparse_conv(coords, x, down_w, down_b, stride=2)
            np.maximum(x, 0, out=x)
            _, y = sparse_conv(coords, x, conv_w, conv_b, stride=1)
            x = np.maximum(x + y, 0)
        tokens = x @ self.project[0] + self.project[1]
        for axis, table in enumerate(self.pos):
            tokens += table[np.minimum(coords[:, axis], self.grid[axis] - 1)]
        return tokens.astype(np.float32, copy=False)

    # -- decoder ---------------------------------------------------------------------

    def start(self, tokens: np.ndarray, max_len: int | None = None) -> DecoderState:
        return DecoderState(self, np.asarray(tokens, np.float32), min(max_len or self.max_len, self.max_len))

    def embed(self, command: int, values: np.ndarray, step: int) -> np.ndarray:
        """A line fed back as input: command embedding + Fourier features of its normalised values + step."""
        wv, bv = self.values_embedding
        return self.command_embedding[command] + fourier(values) @ wv + bv + self.step_embedding[step]

    def step(self, state: DecoderState, command: int, values: np.ndarray) -> np.ndarray:
        """Feed one line (command, normalised values (MAX_PARAMS,)) → the final hidden state (d,)."""
        t = state.step
        if t >= state.keys[0].shape[1]:
            raise ValueError(f"the decoder holds at most {state.keys[0].shape[1]} steps")
        h, d = self.n_heads, self.d_model
        dh = d // h
        x = self.embed(command, values, t)
        for i, layer in enumerate(self.layers):
            hx = layer_norm(x, *layer.norms[0])
            qkv = hx @ layer.self_qkv[0] + layer.self_qkv[1]
            q, k, v = (qkv[j * d:(j + 1) * d].reshape(h, dh) for j in range(3))
            state.keys[i][:, t] = k
            state.values[i][:, t] = v
            attended = _attend(q, state.keys[i][:, :t + 1], state.values[i][:, :t + 1])
            x = x + attended @ layer.self_o[0] + layer.self_o[1]
            hx = layer_norm(x, *layer.norms[1])
            q = (hx @ layer.cross_q[0] + layer.cross_q[1]).reshape(h, dh)
            attended = _attend(q, *state.memory[i])
            x = x + attended @ layer.cross_o[0] + layer.cross_o[1]
            hx = layer_norm(x, *layer.norms[2])
            x = x + np.maximum(hx @ layer.ff1[0] + layer.ff1[1], 0) @ layer.ff2[0] + layer.ff2[1]
        state.step = t + 1
        return layer_norm(x, *self.final_norm)

    def command_logits(self, hidden: np.ndarray) -> np.ndarray:
        return hidden @ self.command_head[0] + self.command_head[1]

    def head(self, command: int, j: int, cell: int | None, hidden: np.ndarray):
        """Parameter j of `command`, as `decode.next_line` asks for it: (bin logits, fraction)
        for a one-stage parameter; (cell logits, None), or with a cell (bin logits inside it, fraction)."""
        param, head = codec.PARAMS[command][j], self.heads[command][j]
        sigmoid = lambda x: float(1.0 / (1.0 + np.exp(-np.float64(x))))  # noqa: E731
        if not param.cell:
            (w, b), (fw, fb) = head["first"], head["frac"]
            return hidden @ w + b, sigmoid((hidden @ fw + fb)[0])
        if cell is None:
            w, b = head["first"]
            return hidden @ w + b, None
        (tw, tb), (w, b), (fw, fb) = head["trunk"], head["fine"], head["frac"]
        z = np.maximum((hidden + head["embed"][cell]) @ tw + tb, 0)
        return z @ w + b, sigmoid((z @ fw + fb)[0])
