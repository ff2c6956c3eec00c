"""Weights for the numpy runtime: one .npz of float32 arrays named as in the torch
model's state_dict, plus the model config as JSON.

The config travels inside the .npz under the key `config.json` (a 0-d string array, so
`np.load` needs no pickle), or beside it as `<name>.json`. Only what the forward pass
needs is read from it; unknown keys are kept for the model card.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CONFIG_KEY = "config.json"
REQUIRED = ("channels", "d_model", "n_layers", "n_heads", "max_len", "grid", "voxel_size")


class WeightsError(ValueError):
    """Weights that cannot be used: the message is one line naming the file and the reason."""


@dataclass
class Weights:
    arrays: dict[str, np.ndarray]  # float32, state_dict names
    config: dict
    source: str = ""

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.arrays[name]
        except KeyError:
            raise WeightsError(f"{self.source or 'weights'}: no array '{name}' (weights of another model?)") from None


def save_weights(path, arrays: dict[str, np.ndarray], config: dict) -> Path:
    """Write arrays (e.g. `state_to_numpy(model)`) and the config (`cfg.to_dict()`) into one .npz."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {k: np.asarray(v, np.float32) for k, v in arrays.items()}
    payload[CONFIG_KEY] = np.array(json.dumps(config))
    with open(path, "wb") as f:  # an open file: np.savez would otherwise append ".npz" to other names
        np.savez(f, **payload)
    return path


def load_weights(path) -> Weights:
    """Read an .npz of weights and its config; any problem is a one-line WeightsError."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: no such weights file" if not path.exists() else f"{path}: not a file")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise WeightsError(f"{path}: not a readable .npz of weights ({type(exc).__name__}: {exc})") from None
    config_text = arrays.pop(CONFIG_KEY, None)
    if config_text is not None:
        config_text = str(config_text)
    else:
        beside = path.with_suffix(".json")
        if not beside.is_file():
            raise WeightsError(f"{path}: no '{CONFIG_KEY}' inside and no {beside.name} beside it")
        config_text = beside.read_text(encoding="utf-8")
    try:
        config = json.loads(config_text)
    except json.JSONDecodeError as exc:
        raise WeightsError(f"{path}: the model config is not valid JSON ({exc})") from None
    if not isinstance(config, dict):
        raise WeightsError(f"{path}: the model config is not a JSON object")
    missing = [k for k in REQUIRED if k not in config]
    if missing:
        raise WeightsError(f"{path}: the model config lacks {', '.join(missing)}")
    for name, array in arrays.items():
        if array.dtype.kind != "f":
            raise WeightsError(f"{path}: array '{name}' is {array.dtype}, not floating point")
        arrays[name] = array.astype(np.float32, copy=False)
    return Weights(arrays, config, str(path))
