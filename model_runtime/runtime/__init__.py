"""The portable forward pass: the network in numpy alone, for Blender's own Python.

    from model_runtime.runtime import load_weights, NumpyModel, greedy_decode
    model = NumpyModel(load_weights("scenescript_small.npz"))
    tokens = model.encode(voxel_input.coords, voxel_input.feats)
    lines = greedy_decode(model, tokens)

Never imports torch: the weights come from an .npz that `model.network.state_to_numpy`
wrote, with the model's config as JSON inside it (or beside it).
"""

from .decode import greedy_decode
from .network import NumpyModel
from .weights import Weights, WeightsError, load_weights, save_weights

__all__ = ["NumpyModel", "Weights", "WeightsError", "greedy_decode", "load_weights", "save_weights"]
