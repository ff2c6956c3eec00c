"""The refinement on its own (issue 5): a layout that is roughly right, fitted to the scan.

    .venv/bin/python benchmarks/bench_refine.py [--n 20] [--sigma 0.05]

What the refinement can do, apart from the network: held-out generated scenes (seeds
2,300,000 up, half of them hard), their ground truth moved off the points — every
room corner by Gaussian noise of --sigma per axis (shared corners move together, so
rooms stay closed), every opening's centre and size likewise, every height by half of
it — then refined against the scene's own scan (the points the dataset's thresholds
keep). Prints F1 at 5 cm, average F1 and the median entity distance per class,
before → after, and the refinement's time per scene. The network's own before/after,
on its predictions, is in bench_model.py.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace

import numpy as np

from model_runtime.language import Door, Scene
from model_runtime.metrics import CLASSES, aggregate, score_scene
from model_runtime.postprocess import clean_scene
from model_runtime.refine import refine_scene
from model_runtime.synth import generate_scene

FIRST_SEED = 2_300_000


def perturbed(scene: Scene, rng: np.random.Generator, sigma: float) -> Scene:
    moves: dict = {}

    def move(p):
        key = (round(p[0], 3), round(p[1], 3))
        if key not in moves:
            moves[key] = rng.normal(0.0, sigma, 2)
        return (p[0] + moves[key][0], p[1] + moves[key][1], p[2])

    walls = [replace(w, a=move(w.a), b=move(w.b), height=w.height + rng.normal(0.0, sigma / 2)) for w in scene.walls]
    openings = [replace(o, position=(o.position[0] + rng.normal(0.0, sigma), o.position[1] + rng.normal(0.0, sigma),
                                     o.position[2] + rng.normal(0.0, sigma / 2)),
                        width=o.width + rng.normal(0.0, sigma), height=o.height + rng.normal(0.0, sigma))
                for o in scene.openings]
    return Scene(walls=walls, doors=[o for o in openings if isinstance(o, Door)],
                 windows=[o for o in openings if not isinstance(o, Door)])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20)
    parser.add_argument("--sigma", type=float, default=0.05, help="m of noise per axis (default 0.05)")
    args = parser.parse_args()
    if args.n < 1 or args.sigma < 0:
        print("error: --n must be at least 1 and --sigma not negative", file=sys.stderr)
        return 2
    rng = np.random.default_rng(0)
    before, after, seconds, points = [], [], [], []
    for i in range(args.n):
        synth = generate_scene(FIRST_SEED + i, difficulty="hard" if i % 2 else "normal")
        xyz = synth.xyz[synth.good]
        start, _ = clean_scene(perturbed(synth.scene, rng, args.sigma))  # as predict hands it over: valid, attached
        started = time.perf_counter()
        refined, _ = refine_scene(start, xyz)
        seconds.append(time.perf_counter() - started)
        points.append(len(xyz))
        before.append(score_scene(start, synth.scene))
        after.append(score_scene(refined, synth.scene))
    a, b = aggregate(before), aggregate(after)
    print(f"refinement of the ground truth moved by σ = {args.sigma * 100:.0f} cm, {args.n} held-out scenes "
          f"(seeds {FIRST_SEED:,}…, half hard; median {int(statistics.median(points)):,} points)")
    print(f"{'class':<8}{'F1@5cm':>18}{'avg F1':>18}{'median cm':>18}")
    for c in CLASSES:
        x, y = a.classes[c], b.classes[c]
        print(f"{c:<8}{x.f1_5cm or 0:>8.3f} → {y.f1_5cm or 0:<7.3f}{x.avg_f1 or 0:>8.3f} → {y.avg_f1 or 0:<7.3f}"
              f"{(x.median_m or 0) * 100:>8.1f} → {(y.median_m or 0) * 100:<7.1f}")
    print(f"{'mean':<8}{a.mean_f1_5cm or 0:>8.3f} → {b.mean_f1_5cm or 0:<7.3f}")
    print(f"refinement time per scene: median {statistics.median(seconds):.3f} s, max {max(seconds):.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
