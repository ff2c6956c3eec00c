"""The perturbed oracle: ground truth with Gaussian noise, scored against itself.

It tells a reader what the metric's numbers mean in centimetres: F1@5cm of a
"prediction" that is the truth plus 1, 3 or 10 cm of noise on every coordinate
(walls' endpoints and heights, openings' positions and sizes).

Scenes come from the synthetic generator (`model_runtime.synth.generate_scene`)
when it is installed, otherwise from a few hand-built apartments below.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .. import geometry
from ..language import Door, Scene, Wall, Window
from .score import Report, aggregate, score_scene

NOISE_CM = (1, 3, 10)
_MIN_SIZE = 0.01  # m: noise must not make a size zero or negative


def perturb(scene: Scene, sigma_m: float, rng: np.random.Generator) -> Scene:
    """The scene with N(0, sigma) added to every coordinate and size (boxes are kept)."""
    def jitter(p) -> tuple[float, float, float]:
        q = np.asarray(p, float) + rng.normal(0.0, sigma_m, 3)
        return (float(q[0]), float(q[1]), float(q[2]))

    def size(s: float) -> float:
        return max(_MIN_SIZE, float(s + rng.normal(0.0, sigma_m)))

    return Scene(
        walls=[replace(w, a=jitter(w.a), b=jitter(w.b), height=size(w.height)) for w in scene.walls],
        doors=[replace(d, position=jitter(d.position), width=size(d.width), height=size(d.height))
               for d in scene.doors],
        windows=[replace(o, position=jitter(o.position), width=size(o.width), height=size(o.height))
                 for o in scene.windows],
        bboxes=list(scene.bboxes),
    )


def oracle_reports(scenes: list[Scene], noise_cm=NOISE_CM, seed: int = 0) -> dict[float, Report]:
    """Noise level (cm) → the metric's report of the perturbed truth against the truth."""
    reports = {}
    for sigma in noise_cm:
        rng = np.random.default_rng([seed, int(round(sigma * 1000))])
        reports[sigma] = aggregate([score_scene(perturb(gt, sigma / 100, rng), gt, name=str(i))
                                    for i, gt in enumerate(scenes)])
    return reports


def markdown_table(reports: dict[float, Report]) -> str:
    """One row per noise level and class (and their mean), ready for the README."""
    def num(value, scale=1.0, digits=3) -> str:
        return "–" if value is None else f"{value * scale:.{digits}f}"

    lines = ["| noise σ | class | F1@5cm | avg F1 | median dist. (cm) | p90 dist. (cm) |",
             "|---:|:---|---:|---:|---:|---:|"]
    for sigma, report in reports.items():
        for name, c in report.classes.items():
            lines.append(f"| {sigma:g} cm | {name} | {num(c.f1_5cm)} | {num(c.avg_f1)} | "
                         f"{num(c.median_m, 100, 1)} | {num(c.p90_m, 100, 1)} |")
        lines.append(f"| {sigma:g} cm | **mean** | **{num(report.mean_f1_5cm)}** | **{num(report.mean_avg_f1)}** | | |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------
# Where the scenes come from


def synthetic_scenes(n: int, seed: int = 0) -> list[Scene] | None:
    """n scenes of the synthetic generator, or None where it is not there (yet)."""
    try:
        from ..synth import generate_scene
    except ImportError:
        return None
    return [_layout_of(generate_scene(seed + i)) for i in range(n)]


def _layout_of(generated) -> Scene:
    """The Scene in whatever the generator returns (a Scene, or something holding one)."""
    if isinstance(generated, Scene):
        return generated
    for name in ("scene", "layout", "entities"):
        value = getattr(generated, name, None)
        if isinstance(value, Scene):
            return value
    if isinstance(generated, (tuple, list)):
        for value in generated:
            if isinstance(value, Scene):
                return value
    raise TypeError(f"generate_scene returned {type(generated).__name__}, which holds no Scene")


def row_of_rooms(widths: list[float], depth: float, height: float = 2.7, gap: float = 0.1) -> Scene:
    """Rectangular rooms side by side along x, each its own wall loop, `gap` apart.

    A door joins each pair of neighbours (naming both walls), the first room has an
    exterior door, and every room a window on its back wall.
    """
    walls, doors, windows = [], [], []
    x0 = 0.0
    right_wall_of_previous = None
    for i, width in enumerate(widths):
        x1 = x0 + width
        loop = [((x0, 0.0), (x1, 0.0)), ((x1, 0.0), (x1, depth)), ((x1, depth), (x0, depth)), ((x0, depth), (x0, 0.0))]
        ids = [len(walls) + k for k in range(4)]
        walls += [Wall(id=wid, a=(a[0], a[1], 0.0), b=(b[0], b[1], 0.0), height=height)
                  for wid, (a, b) in zip(ids, loop)]
        front, right, back, left = ids
        if right_wall_of_previous is not None:
            doors.append(Door(id=1000 + len(doors), wall0_id=right_wall_of_previous, wall1_id=left,
                              position=(x0 - gap / 2, depth / 2, 1.0), width=0.9, height=2.0))
        if i == 0:
            doors.append(Door(id=1000 + len(doors), wall0_id=front, wall1_id=-1,
                              position=(x0 + min(1.0, width / 2), 0.0, 1.0), width=0.9, height=2.0))
        windows.append(Window(id=2000 + len(windows), wall0_id=back, wall1_id=-1,
                              position=((x0 + x1) / 2, depth, 1.5), width=min(1.4, width - 0.4), height=1.2))
        right_wall_of_previous = right
        x0 = x1 + gap
    return Scene(walls=walls, doors=doors, windows=windows)


def hand_built_scenes() -> list[Scene]:
    """A few small apartments, some turned off the axes so nothing relies on x/y walls."""
    plans = [([4.0], 3.5), ([3.2, 4.5], 4.0), ([3.0, 2.5, 4.0], 3.6), ([5.0, 3.0, 3.0, 2.8], 4.2),
             ([3.6, 3.6], 5.0), ([2.8, 4.4, 3.1], 3.3)]
    scenes = []
    for k, (widths, depth) in enumerate(plans):
        scene = row_of_rooms(widths, depth, height=2.4 + 0.2 * k)
        yaw = math.radians(17.0 * k)
        scenes.append(geometry.transform_scene(scene, geometry.yaw_translation(yaw, (10.0 * k, -3.0 * k, 0.0))))
    return scenes


def oracle_scenes(n: int = 50, seed: int = 0) -> tuple[list[Scene], str]:
    """The scenes the oracle is run on, and where they came from (for the table's caption)."""
    scenes = synthetic_scenes(n, seed)
    if scenes is not None:
        return scenes, f"{n} scenes of model_runtime.synth.generate_scene (seeds {seed}…{seed + n - 1})"
    scenes = hand_built_scenes()
    return scenes, f"{len(scenes)} hand-built apartments (model_runtime.metrics.oracle.hand_built_scenes)"
