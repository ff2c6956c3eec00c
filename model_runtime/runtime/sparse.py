"""Sparse 3D convolution in numpy: the same convolution as `model.sparse`, with the same
choices where they show (key layout, site order, offset order), so the backends agree.

Gathering all 27 neighbours of every output site into one matrix would be mostly zero
rows on a scan (surfaces are thin), and filling it costs more than the arithmetic; so
the neighbours are found as (output, input) pairs per kernel offset, and the
convolution is 27 small matmuls over the pairs that exist (model.sparse does the same
in torch):

    for each offset k:  out[dst_k] += feats[src_k] @ W[k]      (dst_k has no repeats)

Finding the pairs:
- stride 2: an input voxel v lies in the coarse cell v >> 1 at offset v & 1 (no search),
  and, on each axis where it is odd, also at offset -1 of the next coarse cell, which
  is looked up by key (`np.searchsorted` in the sorted output keys);
- stride 1: only the 13 offsets before the centre are looked up; the other 13 are
  their mirror images (if j is i + k then i is j - k), the centre is each site itself.

Coordinates are (N, 3) non-negative int64 voxel indices of one scan (the torch code's
batch column is always 0 here, so it is left out of the keys; the order is the same).
"""

from __future__ import annotations

import numpy as np

KEY_BITS = 16  # per axis, as in model.sparse
MAX_COORD = (1 << KEY_BITS) - 2  # see neighbour_pairs: a wrapped axis reads 2^16 - 2 or more
OFFSETS = np.array([(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)], np.int64)
CENTRE = 13  # OFFSETS[13] == (0, 0, 0); OFFSETS[26 - k] == -OFFSETS[k]


def coord_keys(coords: np.ndarray) -> np.ndarray:
    return (coords[:, 0] << (2 * KEY_BITS)) | (coords[:, 1] << KEY_BITS) | coords[:, 2]


def keys_to_coords(keys: np.ndarray) -> np.ndarray:
    mask = (1 << KEY_BITS) - 1
    return np.stack([keys >> (2 * KEY_BITS), (keys >> KEY_BITS) & mask, keys & mask], 1)


def offset_key(offset) -> int:
    """What moving a voxel by `offset` adds to its key, while no axis leaves [0, 2^16)."""
    return (int(offset[0]) << (2 * KEY_BITS)) + (int(offset[1]) << KEY_BITS) + int(offset[2])


def offset_index(offsets: np.ndarray) -> np.ndarray:
    """(…, 3) offsets in {-1, 0, 1} → their row in OFFSETS."""
    return (offsets[..., 0] + 1) * 9 + (offsets[..., 1] + 1) * 3 + (offsets[..., 2] + 1)


def _lookup(sorted_keys: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Position of each query key in `sorted_keys`, -1 where it is not there."""
    if len(sorted_keys) == 0:
        return np.full(len(query), -1, np.int64)
    pos = np.searchsorted(sorted_keys, query).clip(max=len(sorted_keys) - 1)
    return np.where(sorted_keys[pos] == query, pos, -1)


Pairs = list  # 27 entries, one per offset: (dst, src) int64 arrays of equal length


def _group(codes: np.ndarray, dst: np.ndarray, src: np.ndarray) -> Pairs:
    """Pairs labelled by offset → 27 groups (a stable radix sort: codes fit in a byte)."""
    order = np.argsort(codes, kind="stable")  # uint8 codes: a radix sort
    codes, dst, src = codes[order], dst[order], src[order]
    bounds = np.searchsorted(codes, np.arange(len(OFFSETS) + 1))
    return [(dst[bounds[k]:bounds[k + 1]], src[bounds[k]:bounds[k + 1]]) for k in range(len(OFFSETS))]


def neighbour_pairs(coords: np.ndarray, stride: int) -> tuple[np.ndarray, Pairs]:
    """The output sites of a kernel-3 convolution and, per offset k, the (output, input)
    pairs with input == stride · output + OFFSETS[k].

    `coords` must be sorted by key (voxelize's and downsampling's order) and below
    MAX_COORD: then an offset of -1 at coordinate 0, which borrows from the next axis
    in the key, lands on a key whose lower axis reads ≥ 2^16 - 2, where no voxel is."""
    coords = np.asarray(coords, np.int64)
    if len(coords) and (coords.min() < 0 or coords.max() > MAX_COORD):
        raise ValueError(f"voxel coordinates must lie in [0, {MAX_COORD}]")
    keys = coord_keys(coords)
    n = len(coords)
    if stride == 1:
        pairs: Pairs = [None] * len(OFFSETS)
        pairs[CENTRE] = (np.arange(n), np.arange(n))
        for k in range(CENTRE):
            found = _lookup(keys, keys + offset_key(OFFSETS[k]))
            here = np.flatnonzero(found >= 0)
            there = found[here]
            pairs[k] = (here, there)  # site `here` sees `there` at offset k …
            pairs[26 - k] = (there, here)  # … and `there` sees `here` at -k
        return coords, pairs
    if stride != 2:
        raise ValueError(f"stride must be 1 or 2, got {stride}")
    # On keys directly: per axis, floor(c / 2) is c >> 1, and shifting the whole key
    # right by one moves each axis's low bit into the top of the axis below: clear those.
    coarse_keys = (keys >> 1) & ~((1 << (2 * KEY_BITS - 1)) | (1 << (KEY_BITS - 1)))
    parity = (((keys >> (2 * KEY_BITS)) & 1) << 2) | (((keys >> KEY_BITS) & 1) << 1) | (keys & 1)  # bits x y z
    out_keys, inverse = np.unique(coarse_keys, return_inverse=True)
    codes, dst, src = [_PARITY_CODE[0][parity]], [inverse.reshape(-1)], [np.arange(n)]
    for shift in range(1, 8):  # the 7 nonzero shifts in {0,1}^3, as bits x y z
        # Inputs odd on every shifted axis also lie at offset -1 of the coarse cell + shift.
        candidates = np.flatnonzero((parity & shift) == shift)
        found = _lookup(out_keys, coarse_keys[candidates] + _SHIFT_KEYS[shift])
        hit = found >= 0
        codes.append(_PARITY_CODE[shift][parity[candidates[hit]]])
        dst.append(found[hit])
        src.append(candidates[hit])
    return keys_to_coords(out_keys), _group(np.concatenate(codes), np.concatenate(dst), np.concatenate(src))


def _bits(b: int) -> np.ndarray:
    return np.array([(b >> 2) & 1, (b >> 1) & 1, b & 1], np.int64)


# For a stride-2 convolution: the key step to the coarse cell + shift, and the offset
# (row of OFFSETS) at which an input of parity p lies in that cell: p - 2 · shift per axis.
_SHIFT_KEYS = [offset_key(_bits(s)) for s in range(8)]
_PARITY_CODE = np.array([[offset_index(_bits(p) - 2 * _bits(s)) if p & s == s else 255 for p in range(8)]
                         for s in range(8)], np.uint8)  # 255: that parity never lies in that cell


def dense_index(pairs: Pairs, n_out: int) -> np.ndarray:
    """The pairs as torch's (27, M) table: the input at each offset of each output site, -1 if none."""
    table = np.full((len(OFFSETS), n_out), -1, np.int64)
    for k, (dst, src) in enumerate(pairs):
        table[k, dst] = src
    return table


def sparse_conv(coords: np.ndarray, feats: np.ndarray, weight: np.ndarray, bias: np.ndarray | None,
                stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Kernel-3 convolution (weight (27, C_in, C_out), float32) → (out_coords, out_feats)."""
    out_coords, pairs = neighbour_pairs(coords, stride)
    out = np.zeros((len(out_coords), weight.shape[2]), np.float32)
    if bias is not None:
        out += bias
    for k, (dst, src) in enumerate(pairs):
        if len(dst) == len(out_coords) and stride == 1:  # the centre: every site, in order
            out += feats @ weight[k]
        elif len(dst):
            out[dst] += feats[src] @ weight[k]
    return out_coords, out
