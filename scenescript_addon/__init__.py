"""SceneScript for Blender: point-cloud scans in, editable parametric rooms out.

The Blender layer only: it turns what `model_runtime` computes into Blender data and
back. No parsing, geometry or inference lives here.
"""

from __future__ import annotations

import importlib

# Registered in this order, unregistered in reverse. Each module has register()/unregister().
_MODULE_NAMES = (
    "preferences",
    "properties",
    "handlers",
    "operators",
    "io_pointcloud",
    "export",
    "reconstruct",
    "panels",
    "cli",
)


def _modules():
    return [importlib.import_module(f".{name}", __package__) for name in _MODULE_NAMES]


def register():
    for module in _modules():
        module.register()


def unregister():
    for module in reversed(_modules()):
        module.unregister()
