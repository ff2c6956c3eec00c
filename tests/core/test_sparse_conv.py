"""The plain-torch sparse convolution equals a dense 3D convolution at the active sites."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from model_runtime.model.sparse import OFFSETS, SparseConv3d, SparseTensor, downsample_coords  # noqa: E402


def _random_sparse(rng, n=300, size=12, channels=3, batches=2):
    coords = []
    for b in range(batches):
        c = np.unique(rng.integers(0, size, size=(n, 3)), axis=0)
        coords.append(np.c_[np.full(len(c), b), c])
    coords = torch.from_numpy(np.concatenate(coords)).long()
    return SparseTensor(coords, torch.from_numpy(rng.normal(size=(len(coords), channels))).float())


def _dense(x: SparseTensor, batches: int, size: int) -> torch.Tensor:
    grid = torch.zeros(batches, x.feats.shape[1], size, size, size)
    b, i, j, k = x.coords.T
    grid[b, :, i, j, k] = x.feats
    return grid


def _dense_weight(conv: SparseConv3d) -> torch.Tensor:
    w = torch.zeros(conv.weight.shape[2], conv.weight.shape[1], 3, 3, 3)
    for k, (dx, dy, dz) in enumerate(OFFSETS):
        w[:, :, dx + 1, dy + 1, dz + 1] = conv.weight[k].T
    return w


@pytest.mark.parametrize("stride", [1, 2])
def test_matches_dense_convolution(stride):
    rng = np.random.default_rng(stride)
    x = _random_sparse(rng)
    conv = SparseConv3d(3, 5, stride=stride)
    out = conv(x)
    dense = torch.nn.functional.conv3d(_dense(x, 2, 12), _dense_weight(conv), stride=stride, padding=1)
    b, i, j, k = out.coords.T
    expected = dense[b, :, i, j, k]
    assert torch.allclose(out.feats, expected, atol=1e-5)


def test_stride_two_sites_are_the_occupied_coarse_cells():
    coords = torch.tensor([[0, 0, 0, 0], [0, 1, 1, 1], [0, 2, 0, 0], [1, 0, 0, 0]])
    sites = downsample_coords(coords)
    assert sites.tolist() == [[0, 0, 0, 0], [0, 1, 0, 0], [1, 0, 0, 0]]


def test_gradients_flow_to_weights_and_inputs():
    rng = np.random.default_rng(0)
    x = _random_sparse(rng)
    x.feats.requires_grad_(True)
    conv = SparseConv3d(3, 4, stride=2)
    conv(x).feats.square().sum().backward()
    assert conv.weight.grad is not None and conv.weight.grad.abs().sum() > 0
    assert x.feats.grad.abs().sum() > 0
