"""The three methods side by side (issue 6): network, geometric, hybrid, on clean and on
hard held-out scenes.

    .venv/bin/python benchmarks/bench_methods.py [--weights W.npz] [--n 24]

Clean: the generator's normal scenes (seeds 2,100,000 up), in their own frame. Hard:
its hard scenes (seeds 2,200,000 up: heavy clutter, missing patches, heavy-tailed
noise, sparse far walls) moved by a random yaw and translation. Training never sees
seeds above 1,000,000, and no one tunes on these. Each scan is written as the
dataset's semidense_points.csv.gz and predicted once with method="hybrid", which runs
the network (refined) and the geometric method on the same read and preprocessing and
keeps both scenes: so the three columns come from one run on the same points. Times
per method are the stages it needs (network: read, preprocess, encoder, decoder,
postprocess, refine; geometric: read, preprocess, geometric; hybrid: all); the
geometric target is checked on its own stage, after the read and preprocessing every
method shares.

24 scenes a set, as many as each development set has: with 10, one set's figures moved
by 0.05-0.15 against the development sets' (the network's clean walls 0.898 on 10, 0.849
on 24). Prints per set a table (F1 at 5 cm and average F1 per class, median entity distance,
seconds per scene) and the targets: hybrid ≥ each other method on every class and
both sets; hybrid's mean F1 at 5 cm on the hard set ≥ 0.90; geometric ≤ 0.3 s per
apartment-sized scan (≤ 150,000 points).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

from model_runtime.metrics import CLASSES, aggregate, score_scene
from model_runtime.pointcloud import write_semidense_csv
from model_runtime.predict import DEFAULT_WEIGHTS, Backend, predict_scan
from model_runtime.synth import generate_scene

METHODS = ("network", "geometric", "hybrid")
STAGES = {"network": ("read", "preprocess", "encoder", "decoder", "postprocess", "refine"),
          "geometric": ("read", "preprocess", "geometric"),
          "hybrid": ("read", "preprocess", "encoder", "decoder", "postprocess", "refine", "geometric", "hybrid")}
SETS = {"clean": (2_100_000, "normal", False), "hard": (2_200_000, "hard", True)}
TARGET_HARD_MEAN = 0.90
TARGET_GEOMETRIC_S = 0.3
APARTMENT_POINTS = 150_000


def run_set(name: str, n: int, backend: Backend, folder: Path) -> tuple[dict, dict, list[int]]:
    first, difficulty, random_frame = SETS[name]
    scores = {m: [] for m in METHODS}
    seconds = {m: [] for m in METHODS}
    seconds["geometric stage"] = []
    points, chosen = [], []
    for i in range(n):
        synth = generate_scene(first + i, randomize_frame=random_frame, difficulty=difficulty)
        scan = write_semidense_csv(folder / f"{synth.seed}.csv.gz", synth.xyz, synth.inv_dist_std, synth.dist_std)
        if i == 0:
            predict_scan(scan, weights=backend, method="hybrid")  # warm-up, not counted
        timings: dict = {}
        scene, info = predict_scan(scan, weights=backend, method="hybrid", timings=timings)
        both = info["hybrid"]["scenes"]
        for method, result in (("network", both["network"]), ("geometric", both["geometric"]), ("hybrid", scene)):
            scores[method].append(score_scene(result, synth.scene, name=str(synth.seed)))
            seconds[method].append(sum(timings[s] for s in STAGES[method]))
        seconds["geometric stage"].append(timings["geometric"])
        points.append(info["points"])
        chosen.append(info["hybrid"]["chosen"])
        print(f"  {name} [{i + 1}/{n}] seed {synth.seed} {info['points']:>7,} points: hybrid took "
              f"{info['hybrid']['chosen']:<9} | " + " ".join(
                  f"{m} F1@5cm {scores[m][-1].classes['wall'].f1(0.05):.2f}" for m in METHODS), flush=True)
    print(f"  hybrid took the geometric scene on {chosen.count('geometric')} of {n}")
    return ({m: aggregate(scores[m]) for m in METHODS}, seconds, points)


def table(reports: dict, seconds: dict) -> list[str]:
    header = f"{'method':<10}" + "".join(f"{c + ' F1@5':>13}{'avg':>7}{'med cm':>8}" for c in CLASSES) \
        + f"{'mean F1@5':>11}{'s/scene':>9}"
    lines = [header, "-" * len(header)]

    def num(v, scale=1.0, digits=3):
        return "-" if v is None else f"{v * scale:.{digits}f}"

    for m in METHODS:
        r = reports[m]
        row = f"{m:<10}"
        for c in CLASSES:
            s = r.classes[c]
            row += f"{num(s.f1_5cm):>13}{num(s.avg_f1):>7}{num(s.median_m, 100, 1):>8}"
        lines.append(row + f"{num(r.mean_f1_5cm):>11}{statistics.median(seconds[m]):>9.2f}")
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS)
    parser.add_argument("--n", type=int, default=24, help="scenes per set (default 24)")
    args = parser.parse_args()
    if args.n < 1:
        print(f"error: --n must be at least 1, got {args.n}", file=sys.stderr)
        return 2
    try:
        backend = Backend(args.weights, "numpy")
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    verdicts, fields = [], []
    with tempfile.TemporaryDirectory(prefix="bench_methods_") as tmp:
        results = {name: run_set(name, args.n, backend, Path(tmp)) for name in SETS}
    for name, (reports, seconds, points) in results.items():
        first, difficulty, random_frame = SETS[name]
        print(f"\n{name}: {args.n} held-out scenes (seeds {first:,}…, {difficulty}"
              f"{', random yaw and translation' if random_frame else ''}; median {int(statistics.median(points)):,} points)")
        print("\n".join(table(reports, seconds)))
        for c in CLASSES:
            h = reports["hybrid"].classes[c].f1_5cm or 0.0
            others = max(reports[m].classes[c].f1_5cm or 0.0 for m in ("network", "geometric"))
            verdicts.append((f"{name} {c}: hybrid {h:.3f} ≥ the others' best {others:.3f}", h >= others))
        fields += [f"{name}_{m}_mean_f1@5cm={reports[m].mean_f1_5cm or 0:.4f}" for m in METHODS]
    hard_mean = results["hard"][0]["hybrid"].mean_f1_5cm or 0.0
    verdicts.append((f"hard set: hybrid mean F1@5cm {hard_mean:.3f} ≥ {TARGET_HARD_MEAN}", hard_mean >= TARGET_HARD_MEAN))
    geo = [t for name in SETS for t, p in zip(results[name][1]["geometric stage"], results[name][2])
           if p <= APARTMENT_POINTS]
    verdicts.append((f"geometric method itself (after read and preprocess): median {statistics.median(geo):.3f} s, "
                     f"max {max(geo):.3f} s per scan of ≤ {APARTMENT_POINTS:,} points (target ≤ {TARGET_GEOMETRIC_S} s)",
                     statistics.median(geo) <= TARGET_GEOMETRIC_S))
    print("\ntargets (issue 6):")
    for text, ok in verdicts:
        print(f"  {'PASS' if ok else 'MISS'}  {text}")
    print("\nbench_methods " + " ".join(fields))
    return 0


if __name__ == "__main__":
    sys.exit(main())
