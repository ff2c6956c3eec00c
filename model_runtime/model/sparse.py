"""Sparse 3D convolution in plain torch: coordinate hashing, gather, matmul, scatter.

torchsparse, spconv and MinkowskiEngine need CUDA builds, and installing them is the
first thing users of SceneScript fail at. A voxelised room is a few ten thousand
active voxels, so a plain algorithm is fast enough on a CPU. The neighbours are found
as (output, input) pairs per kernel offset, only the pairs that exist (a scan's
surfaces are thin: gathering all 27 neighbours of every site would be three quarters
zero rows), and the convolution is one gather, 27 small matmuls and one scatter:

    for each offset k:  out[dst_k] += feats[src_k] @ W[k]      (dst_k has no repeats)

Finding the pairs, as the numpy runtime (`runtime.sparse`) does, site order included:
- stride 2: an input voxel v lies in the coarse cell v >> 1 at offset v & 1 (no search),
  and, on each axis where it is odd, also at offset -1 of the next coarse cell, which
  is looked up by key (`searchsorted` in the sorted output keys);
- stride 1: only the 13 offsets before the centre are looked up; the other 13 are
  their mirror images (if j is i + k then i is j - k), the centre is each site itself.

Coordinates are (N, 4) [batch, x, y, z]; the batch index sits above x in the key, so
the site order is batch by batch, each in the numpy runtime's order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

KEY_BITS = 16  # per axis: grids up to 65,536 voxels wide; batch index above them
MAX_COORD = (1 << KEY_BITS) - 2  # see neighbour_pairs: a wrapped axis reads 2^16 - 2 or more
OFFSETS = np.array([(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)], np.int64)
CENTRE = 13  # OFFSETS[13] == (0, 0, 0); OFFSETS[26 - k] == -OFFSETS[k]
_SPATIAL = (1 << (3 * KEY_BITS)) - 1  # the x, y, z bits of a key (the batch lies above)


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


def keys_to_coords(keys: torch.Tensor) -> torch.Tensor:
    mask = (1 << KEY_BITS) - 1
    return torch.stack([keys >> (3 * KEY_BITS), (keys >> (2 * KEY_BITS)) & mask,
                        (keys >> KEY_BITS) & mask, keys & mask], 1)


def offset_key(offset) -> int:
    """What moving a voxel by `offset` (x, y, z) adds to its key, while no axis leaves [0, 2^16)."""
    return (int(offset[0]) << (2 * KEY_BITS)) + (int(offset[1]) << KEY_BITS) + int(offset[2])


def offset_index(offsets: np.ndarray) -> np.ndarray:
    """(…, 3) offsets in {-1, 0, 1} → their row in OFFSETS."""
    return (offsets[..., 0] + 1) * 9 + (offsets[..., 1] + 1) * 3 + (offsets[..., 2] + 1)


def _bits(b: int) -> np.ndarray:
    return np.array([(b >> 2) & 1, (b >> 1) & 1, b & 1], np.int64)


# For a stride-2 convolution: the key step to the coarse cell + shift, and the offset
# (row of OFFSETS) at which an input of parity p lies in that cell: p - 2 · shift per axis.
_SHIFT_KEYS = [offset_key(_bits(s)) for s in range(8)]
_PARITY_CODE = torch.tensor([[offset_index(_bits(p) - 2 * _bits(s)) if p & s == s else -1 for p in range(8)]
                             for s in range(8)], dtype=torch.int64)  # -1: that parity never lies in that cell


def coarse_keys(keys: torch.Tensor) -> torch.Tensor:
    """Keys of the stride-2 cells: floor(c / 2) per spatial axis, the batch kept. Shifting
    the spatial bits right by one moves each axis's low bit into the top of the axis
    below: those two bits are cleared."""
    halved = ((keys & _SPATIAL) >> 1) & ~((1 << (2 * KEY_BITS - 1)) | (1 << (KEY_BITS - 1)))
    return (keys & ~_SPATIAL) | halved


def downsample_coords(coords: torch.Tensor) -> torch.Tensor:
    """The output sites of a stride-2 convolution: every voxel of the coarser grid that has
    an input, in key order (unique on 1-D keys is far faster than on rows)."""
    return keys_to_coords(torch.unique(coarse_keys(coord_keys(coords))))


def _lookup(sorted_keys: torch.Tensor, query: torch.Tensor) -> torch.Tensor:
    """Position of each query key in `sorted_keys`, -1 where it is not there."""
    if len(sorted_keys) == 0:
        return torch.full_like(query, -1)
    pos = torch.searchsorted(sorted_keys, query).clamp(max=len(sorted_keys) - 1)
    return torch.where(sorted_keys[pos] == query, pos, -1)


@dataclass
class Pairs:
    """(output, input) pairs of a convolution, grouped by kernel offset: offset k's pairs
    are the k-th piece of dst and src cut into `sizes` (27 Python ints)."""
    dst: torch.Tensor
    src: torch.Tensor
    sizes: list


def _group(codes: torch.Tensor, dst: torch.Tensor, src: torch.Tensor) -> Pairs:
    """Pairs labelled by offset → grouped by offset (a stable sort keeps each group's order)."""
    order = torch.sort(codes, stable=True).indices
    return Pairs(dst[order], src[order], torch.bincount(codes, minlength=len(OFFSETS)).tolist())


def neighbour_pairs(coords: torch.Tensor, stride: int) -> tuple[torch.Tensor, Pairs]:
    """The output sites of a kernel-3 convolution and the (output, input) pairs with
    input == stride · output + OFFSETS[k], grouped by k.

    Coordinates must lie below MAX_COORD: then an offset of -1 at coordinate 0, which
    borrows from the next axis in the key, lands on a key whose lower axis reads
    ≥ 2^16 - 2, where no voxel is."""
    if len(coords) and (coords[:, 1:].min() < 0 or coords[:, 1:].max() > MAX_COORD or coords[:, 0].min() < 0):
        raise ValueError(f"voxel coordinates must lie in [0, {MAX_COORD}]")
    keys = coord_keys(coords)
    n = len(coords)
    device = coords.device
    if stride == 1:
        # Sites keep their order; the look-ups need the keys sorted (voxelize's order already).
        order = None
        if n > 1 and not bool((keys[1:] > keys[:-1]).all()):
            order = torch.argsort(keys)
            keys = keys[order]
        dst, src = [None] * len(OFFSETS), [None] * len(OFFSETS)
        for k in range(CENTRE):
            found = _lookup(keys, keys + offset_key(OFFSETS[k]))
            here = torch.nonzero(found >= 0).flatten()
            there = found[here]
            dst[k], src[k] = here, there  # site `here` sees `there` at offset k …
            dst[26 - k], src[26 - k] = there, here  # … and `there` sees `here` at -k
        dst[CENTRE] = src[CENTRE] = torch.arange(n, device=device)
        sizes = [len(d) for d in dst]
        dst, src = torch.cat(dst), torch.cat(src)  # already grouped by offset: no sort
        if order is not None:  # back from sorted positions to the caller's rows
            dst, src = order[dst], order[src]
        return coords, Pairs(dst, src, sizes)
    if stride != 2:
        raise ValueError(f"stride must be 1 or 2, got {stride}")
    coarse = coarse_keys(keys)
    parity = (((keys >> (2 * KEY_BITS)) & 1) << 2) | (((keys >> KEY_BITS) & 1) << 1) | (keys & 1)  # bits x y z
    out_keys, inverse = torch.unique(coarse, return_inverse=True)
    table = _PARITY_CODE.to(device)
    codes, dst, src = [table[0][parity]], [inverse.reshape(-1)], [torch.arange(n, device=device)]
    for shift in range(1, 8):  # the 7 nonzero shifts in {0,1}^3, as bits x y z
        # Inputs odd on every shifted axis also lie at offset -1 of the coarse cell + shift.
        candidates = torch.nonzero((parity & shift) == shift).flatten()
        found = _lookup(out_keys, coarse[candidates] + _SHIFT_KEYS[shift])
        hit = found >= 0
        codes.append(table[shift][parity[candidates[hit]]])
        dst.append(found[hit])
        src.append(candidates[hit])
    return keys_to_coords(out_keys), _group(torch.cat(codes), torch.cat(dst), torch.cat(src))


def neighbour_index(in_coords: torch.Tensor, out_coords: torch.Tensor, stride: int) -> torch.Tensor:
    """(27, M) index of the input voxel at stride·out + offset for each output voxel, -1 if none
    (the pairs as a table, for tests and comparisons)."""
    sites, pairs = neighbour_pairs(in_coords, stride)
    assert torch.equal(sites, out_coords), "out_coords are not this convolution's output sites"
    result = torch.full((len(OFFSETS), len(out_coords)), -1, dtype=torch.int64, device=out_coords.device)
    for k, (dst, src) in enumerate(zip(pairs.dst.split(pairs.sizes), pairs.src.split(pairs.sizes))):
        result[k, dst] = src
    return result


def sparse_conv(feats: torch.Tensor, weight: torch.Tensor, pairs: Pairs, n_out: int, stride: int) -> torch.Tensor:
    """Σ_k out[dst_k] += feats[src_k] @ W[k]: one gather of all the pairs' inputs, then per
    offset a matmul and an in-place scatter (index_select / index_add_: their backward
    passes are each other, both fast). The gathered rows and the weights are cut with
    split / unbind, not by slicing: a slice's backward fills a whole zero tensor per
    slice, split's is a single concatenation."""
    centre_is_identity = stride == 1  # the centre pairs of a stride-1 convolution: every site with itself
    pieces = feats.index_select(0, pairs.src).split(pairs.sizes)
    dst_pieces = pairs.dst.split(pairs.sizes)
    weights = weight.unbind(0)
    out = feats @ weights[CENTRE] if centre_is_identity else feats.new_zeros(n_out, weight.shape[2])
    for k, (rows, w) in enumerate(zip(pieces, weights)):
        if len(rows) and not (centre_is_identity and k == CENTRE):
            # in place: no copy of `out`, no concatenation (`to`: under autocast the products
            # may be half precision while a fresh float32 `out` is not)
            out.index_add_(0, dst_pieces[k], (rows @ w).to(out.dtype))
    return out


class SparseConv3d(nn.Module):
    """Kernel-3 sparse convolution; stride 1 keeps the sites (submanifold), stride 2 halves the grid."""

    def __init__(self, in_channels: int, out_channels: int, stride: int = 1):
        super().__init__()
        assert stride in (1, 2)
        self.stride = stride
        self.weight = nn.Parameter(torch.empty(len(OFFSETS), in_channels, out_channels))
        nn.init.normal_(self.weight, std=(2.0 / (len(OFFSETS) * in_channels)) ** 0.5)  # He init over the 27·C inputs

    def forward(self, x: SparseTensor) -> SparseTensor:
        out_coords, pairs = neighbour_pairs(x.coords, self.stride)
        return SparseTensor(out_coords, sparse_conv(x.feats, self.weight, pairs, len(out_coords), self.stride))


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
