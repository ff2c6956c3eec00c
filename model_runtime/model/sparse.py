"""Sparse 3D convolution in plain torch: coordinate hashing, gather, matmul, scatter.

torchsparse, spconv and MinkowskiEngine need CUDA builds, and installing them is the
first thing users of SceneScript fail at. A voxelised room is a few ten thousand
active voxels, so the straightforward algorithm is fast enough on a CPU:

    for each of the 27 kernel offsets k:
        find, by hash look-up, the input voxel at (stride · out + k) for every output voxel
        out[found] += in[match] @ W[k]

Each output voxel meets at most one input voxel per offset, so the scatter has no
collisions; in practice the 27 gathers are stacked into one matrix and the sum over
offsets is a single matmul. The numpy runtime repeats exactly this.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

KEY_BITS = 16  # per axis: grids up to 65,536 voxels wide; batch index above them
OFFSETS = np.array([(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)], np.int64)


def coord_keys(coords: torch.Tensor) -> torch.Tensor:
    """(N, 4) [batch, x, y, z] non-negative integer coordinates → (N,) unique int64 keys."""
    b, x, y, z = coords.unbind(1)
    return (((b << KEY_BITS) | x) << KEY_BITS | y) << KEY_BITS | z


@dataclass
class SparseTensor:
    coords: torch.Tensor  # (N, 4) int64: batch, x, y, z on this level's grid
    feats: torch.Tensor  # (N, C)

    def replace(self, feats: torch.Tensor) -> "SparseTensor":
        return SparseTensor(self.coords, feats)


def neighbour_index(in_coords: torch.Tensor, out_coords: torch.Tensor, stride: int) -> torch.Tensor:
    """(27, M) index of the input voxel at stride·out + offset for each output voxel, -1 if none."""
    keys = coord_keys(in_coords)
    order = torch.argsort(keys)
    sorted_keys = keys[order]
    result = torch.full((len(OFFSETS), len(out_coords)), -1, dtype=torch.int64, device=out_coords.device)
    base = out_coords.clone()
    base[:, 1:] *= stride
    for k, offset in enumerate(OFFSETS):
        query = base.clone()
        query[:, 1:] += torch.from_numpy(offset).to(query.device)
        valid = (query[:, 1:] >= 0).all(1)
        qkeys = coord_keys(query.clamp(min=0))
        pos = torch.searchsorted(sorted_keys, qkeys).clamp(max=len(sorted_keys) - 1)
        hit = valid & (sorted_keys[pos] == qkeys)
        result[k, hit] = order[pos[hit]]
    return result


def keys_to_coords(keys: torch.Tensor) -> torch.Tensor:
    mask = (1 << KEY_BITS) - 1
    return torch.stack([keys >> (3 * KEY_BITS), (keys >> (2 * KEY_BITS)) & mask,
                        (keys >> KEY_BITS) & mask, keys & mask], 1)


def downsample_coords(coords: torch.Tensor) -> torch.Tensor:
    """The output sites of a stride-2 convolution: every voxel of the coarser grid that has
    an input, in key order (unique on 1-D keys is far faster than on rows)."""
    coarse = coords.clone()
    coarse[:, 1:] = torch.div(coarse[:, 1:], 2, rounding_mode="floor")
    return keys_to_coords(torch.unique(coord_keys(coarse)))


class SparseConv3d(nn.Module):
    """Kernel-3 sparse convolution; stride 1 keeps the sites (submanifold), stride 2 halves the grid."""

    def __init__(self, in_channels: int, out_channels: int, stride: int = 1):
        super().__init__()
        assert stride in (1, 2)
        self.stride = stride
        self.weight = nn.Parameter(torch.empty(len(OFFSETS), in_channels, out_channels))
        nn.init.normal_(self.weight, std=(2.0 / (len(OFFSETS) * in_channels)) ** 0.5)  # He init over the 27·C inputs

    def forward(self, x: SparseTensor) -> SparseTensor:
        out_coords = x.coords if self.stride == 1 else downsample_coords(x.coords)
        index = neighbour_index(x.coords, out_coords, self.stride)  # (27, M)
        # Gather each output's 27 neighbours (a zero row where there is none) into one
        # (M, 27·C_in) matrix, so the whole convolution is a single matmul.
        padded = torch.cat([x.feats, x.feats.new_zeros(1, x.feats.shape[1])])
        index = torch.where(index >= 0, index, len(x.feats))
        # index_select rather than fancy indexing: same values, a much faster backward.
        columns = padded.index_select(0, index.T.reshape(-1)).view(len(out_coords), -1)
        return SparseTensor(out_coords, columns @ self.weight.reshape(-1, self.weight.shape[2]))


class SparseBlock(nn.Module):
    """A level of the encoder: stride-2 convolution, then a stride-1 one, each normalised and activated."""

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__()
        self.down = SparseConv3d(in_channels, out_channels, stride=2)
        self.norm1 = nn.BatchNorm1d(out_channels)
        self.conv = SparseConv3d(out_channels, out_channels, stride=1)
        self.norm2 = nn.BatchNorm1d(out_channels)

    def forward(self, x: SparseTensor) -> SparseTensor:
        x = self.down(x)
        x = x.replace(torch.relu(self.norm1(x.feats)))
        y = self.conv(x)
        return x.replace(torch.relu(x.feats + self.norm2(y.feats)))
