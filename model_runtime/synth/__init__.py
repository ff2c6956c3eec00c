"""Procedural training scenes in the Aria Synthetic Environments format.

    from model_runtime.synth import generate_scene, write_scene
    s = generate_scene(7, randomize_frame=True, difficulty="hard")
    scene, xyz, inv_dist_std, dist_std = s
    write_scene(s, "out/000007", preview=True)

layout: rooms, walls, doors, windows, furniture · scan: the simulated semi-dense SLAM
points · render: a top-down PNG · cli: `python -m model_runtime synth`.
"""

from .generate import DIFFICULTIES, POINTS_NAME, SCRIPT_NAME, SynthScene, generate_scene, write_scene

__all__ = ["DIFFICULTIES", "POINTS_NAME", "SCRIPT_NAME", "SynthScene", "generate_scene", "write_scene"]
