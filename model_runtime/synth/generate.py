"""One training scene from one seed: the layout, its scan, and (optionally) a random frame."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import language
from ..geometry import transform_scene, yaw_translation
from ..language import Scene
from .layout import generate_layout
from .scan import MAX_DIST_STD, MAX_INV_DIST_STD, simulate_scan

DIFFICULTIES = ("normal", "hard")
SCRIPT_NAME = "ase_scene_language.txt"  # the dataset's file names
POINTS_NAME = "semidense_points.csv.gz"


@dataclass
class SynthScene:
    """A generated scene. Unpacks as `scene, xyz, inv_dist_std, dist_std = generate_scene(…)`.

    `xyz` holds every point the file holds, the uncertain ones too; `good` marks those
    the dataset's default thresholds keep. `to_world` is the 4×4 rigid transform from
    the canonical frame (z up, floor at 0, walls on x/y) to the frame the scene is in.
    """

    seed: int
    scene: Scene
    xyz: np.ndarray  # (N, 3) float32
    inv_dist_std: np.ndarray  # (N,) float32, 1/m
    dist_std: np.ndarray  # (N,) float32, m
    difficulty: str = "normal"
    to_world: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __iter__(self):
        return iter((self.scene, self.xyz, self.inv_dist_std, self.dist_std))

    @property
    def good(self) -> np.ndarray:
        return (self.inv_dist_std <= MAX_INV_DIST_STD) & (self.dist_std <= MAX_DIST_STD)

    def script(self) -> str:
        return language.format(self.scene)


def generate_scene(seed: int, *, randomize_frame: bool = False, difficulty: str = "normal",
                   with_boxes: bool = False) -> SynthScene:
    """The scene of `seed`: same seed, same scene, whatever else was generated before.

    randomize_frame: move it by a random yaw and a translation of tens of metres (the
    layout and the scan are the same as without; only the frame differs).
    with_boxes: write the furniture into the script as make_bbox lines (it is in the scan
    either way).
    """
    if difficulty not in DIFFICULTIES:
        raise ValueError(f"difficulty must be one of {', '.join(DIFFICULTIES)}, got {difficulty!r}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    layout_rng, scan_rng, frame_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(3))
    hard = difficulty == "hard"
    layout = generate_layout(layout_rng, difficulty)
    xyz, inv, dist_std = simulate_scan(layout, scan_rng, hard=hard)
    scene = layout.scene
    if with_boxes:
        scene = Scene(walls=scene.walls, doors=scene.doors, windows=scene.windows, bboxes=list(layout.boxes))
    to_world = np.eye(4)
    if randomize_frame:
        to_world = yaw_translation(frame_rng.uniform(-math.pi, math.pi),
                                   (frame_rng.uniform(-60, 60), frame_rng.uniform(-60, 60), frame_rng.uniform(-2, 2)))
        scene = transform_scene(scene, to_world)
        xyz = xyz @ to_world[:3, :3].T + to_world[:3, 3]
    return SynthScene(seed=int(seed), scene=scene, xyz=xyz.astype(np.float32), inv_dist_std=inv.astype(np.float32),
                      dist_std=dist_std.astype(np.float32), difficulty=difficulty, to_world=to_world)


def write_scene(synth: SynthScene, folder, *, preview: bool = False) -> Path:
    """The dataset's folder layout: ase_scene_language.txt + semidense_points.csv.gz
    (+ synth.json describing how it was made, + preview.png when asked)."""
    from ..pointcloud import write_semidense_csv

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / SCRIPT_NAME).write_text(synth.script())
    write_semidense_csv(folder / POINTS_NAME, synth.xyz, synth.inv_dist_std, synth.dist_std)
    good = synth.good
    meta = {"seed": synth.seed, "difficulty": synth.difficulty, "to_world": synth.to_world.round(12).tolist(),
            "points": int(len(synth.xyz)), "points_kept_by_default_thresholds": int(good.sum()),
            "walls": len(synth.scene.walls), "doors": len(synth.scene.doors), "windows": len(synth.scene.windows)}
    (folder / "synth.json").write_text(json.dumps(meta, indent=1) + "\n")
    if preview:
        from .render import render_topdown

        render_topdown(synth.scene, synth.xyz[good], folder / "preview.png")
    return folder
