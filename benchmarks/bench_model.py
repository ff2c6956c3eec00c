"""The model against issue 4's targets: layout F1 on held-out scenes, numpy vs torch, time per stage.

    .venv/bin/python benchmarks/bench_model.py [--weights W.npz] [--n 20] [--seed 2000000]
        [--hard-fraction 0.5] [--scan-format csv|ply] [--backends numpy,torch] [--torch-threads N]

The scenes: the synthetic generator's seeds from 2,000,000 up (training draws seeds below
1,000,000 and refuses any above), each moved by a random yaw and translation, one in
two of the 'hard' kind (--hard-fraction). Each scan is written as the dataset writes it
(semidense_points.csv.gz with the uncertain points too, so the reader's default
thresholds choose what is kept: the scene's `xyz[good]`) and then predicted from that
file by the numpy backend and by the torch backend with the same weights, one after the
other, so both are timed in the same run on the same scans. The first prediction of
each backend warms it up and is not counted.

Prints (a) F1 at 5 cm, average F1 and the median / 90th-percentile entity distance per
class beside the targets (walls ≥ 0.90, doors ≥ 0.85, windows ≥ 0.80), (b) how far the
two backends' scripts are apart, (c) seconds per stage and end to end (target: median
≤ 1 s with numpy on scans of at most 150,000 points), and one last line of key=value
figures for logs.

torch runs on one thread by default (--torch-threads 0 gives torch's own choice, one
per core): on a shared 2-core machine its OpenMP threads spin against every other
process, and with a training run beside it two threads measured 5–20× slower than one.
numpy's forward pass gets no faster from OpenBLAS's second thread (the same time with
OPENBLAS_NUM_THREADS=1), so one torch thread is the like-for-like comparison. About
3 s a scene on the loaded machine: n=20 takes a minute or two.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from model_runtime import language
from model_runtime.metrics import CLASSES, aggregate, pairwise_distances, scene_corners, score_scene
from model_runtime.model.data import EVAL_SEED_START
from model_runtime.pointcloud import write_ply, write_semidense_csv
from model_runtime.predict import BACKENDS, DEFAULT_WEIGHTS, STAGES, Backend, predict_scan
from model_runtime.synth import generate_scene

TARGETS = {"wall": 0.90, "door": 0.85, "window": 0.80}  # F1 at 5 cm, issue 4 § 5
TARGET_MEDIAN_S = 1.0  # numpy, end to end, per scan of at most…
TARGET_POINTS = 150_000
LARGE_POINTS = 100_000
HELD_OUT_SEED = 2_000_000  # above the evaluation start too: no one tunes on these


def difficulties(n: int, hard_fraction: float) -> list[str]:
    """'hard' for round(n · fraction) of the scenes, spread evenly (not all at the end)."""
    return ["hard" if int((i + 1) * hard_fraction) > int(i * hard_fraction) else "normal" for i in range(n)]


def write_scan(synth, folder: Path, scan_format: str) -> Path:
    if scan_format == "csv":  # the dataset's own file: the reader applies its thresholds
        return write_semidense_csv(folder / f"{synth.seed}.csv.gz", synth.xyz, synth.inv_dist_std, synth.dist_std)
    return write_ply(folder / f"{synth.seed}.ply", synth.xyz[synth.good])  # what that reader would keep


def backend_gap_mm(a: language.Scene, b: language.Scene) -> float:
    """The largest entity distance (mm) between the two backends' entities, taken in
    order; inf when they do not even have the same number of walls, doors or windows."""
    ca, cb = scene_corners(a), scene_corners(b)
    worst = 0.0
    for c in CLASSES:
        if len(ca[c]) != len(cb[c]):
            return float("inf")
        if len(ca[c]):
            worst = max(worst, float(np.diag(pairwise_distances(ca[c], cb[c])).max()))
    return worst * 1000.0


def structure(scene: language.Scene) -> list[tuple]:
    """What a script says apart from its numbers: each entity's kind, id and walls."""
    return [("wall", w.id) for w in scene.walls] + \
        [(kind, o.id, o.wall0_id, o.wall1_id) for kind, group in (("door", scene.doors), ("window", scene.windows))
         for o in group]


def percentile(values, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else float("nan")


def accuracy_table(report) -> list[str]:
    header = f"{'class':<8}{'F1@5cm':>8}{'target':>8}{'':>6}{'avg F1':>8}{'median cm':>11}{'p90 cm':>8}{'gt':>6}{'pred':>6}"
    lines = [header, "-" * len(header)]

    def num(value, scale=1.0, digits=3) -> str:
        return "-" if value is None else f"{value * scale:.{digits}f}"

    for c, s in report.classes.items():
        target = TARGETS[c]
        verdict = "MISS" if s.f1_5cm is None or s.f1_5cm < target else "PASS"
        lines.append(f"{c:<8}{num(s.f1_5cm):>8}{target:>8.2f}{verdict:>6}{num(s.avg_f1):>8}"
                     f"{num(s.median_m, 100, 1):>11}{num(s.p90_m, 100, 1):>8}{s.n_gt:>6}{s.n_pred:>6}")
    lines.append(f"{'mean':<8}{num(report.mean_f1_5cm):>8}{'':>8}{'':>6}{num(report.mean_avg_f1):>8}")
    return lines


REFINED_TARGETS = {"wall": 0.97, "door": 0.93, "window": 0.90}  # F1 at 5 cm, issue 5
TARGET_WALL_MEDIAN_CM = 2.0
TARGET_REFINE_S = 0.2


def refinement_table(before, after) -> list[str]:
    header = (f"{'class':<8}{'F1@5cm':>16}{'target':>8}{'':>6}{'avg F1':>16}{'median cm':>16}")
    lines = [header, f"{'':<8}{'net → refined':>16}{'':>14}{'net → refined':>16}{'net → refined':>16}", "-" * len(header)]

    def pair(a, b, scale=1.0, digits=3) -> str:
        show = lambda v: "-" if v is None else f"{v * scale:.{digits}f}"  # noqa: E731
        return f"{show(a)} → {show(b)}"

    for c, s in after.classes.items():
        b = before.classes[c]
        verdict = "MISS" if s.f1_5cm is None or s.f1_5cm < REFINED_TARGETS[c] else "PASS"
        lines.append(f"{c:<8}{pair(b.f1_5cm, s.f1_5cm):>16}{REFINED_TARGETS[c]:>8.2f}{verdict:>6}"
                     f"{pair(b.avg_f1, s.avg_f1):>16}{pair(b.median_m, s.median_m, 100, 1):>16}")
    lines.append(f"{'mean':<8}{pair(before.mean_f1_5cm, after.mean_f1_5cm):>16}{'':>14}"
                 f"{pair(before.mean_avg_f1, after.mean_avg_f1):>16}")
    wall = after.classes["wall"].median_m
    verdict = "PASS" if wall is not None and wall * 100 <= TARGET_WALL_MEDIAN_CM else "MISS"
    lines.append(f"median wall distance after refinement: {'-' if wall is None else f'{wall * 100:.1f}'} cm "
                 f"(target ≤ {TARGET_WALL_MEDIAN_CM:.0f} cm) {verdict}")
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS, help=f"an .npz (default {DEFAULT_WEIGHTS})")
    parser.add_argument("--n", type=int, default=20, help="held-out scenes (default 20)")
    parser.add_argument("--seed", type=int, default=HELD_OUT_SEED, help=f"first seed (default {HELD_OUT_SEED:,})")
    parser.add_argument("--hard-fraction", type=float, default=0.5, help="share of 'hard' scenes (default 0.5)")
    parser.add_argument("--scan-format", choices=("csv", "ply"), default="csv",
                        help="csv: the dataset's semidense_points.csv.gz (default); ply: binary PLY of the kept points")
    parser.add_argument("--backends", default="numpy,torch", help="comma-separated, numpy first (default numpy,torch)")
    parser.add_argument("--torch-threads", type=int, default=1,
                        help="torch.set_num_threads; 0 keeps torch's own (default 1: see the note above)")
    args = parser.parse_args()
    names = [b for b in args.backends.split(",") if b]
    problems = [f"--n must be at least 1, got {args.n}"] * (args.n < 1) \
        + [f"--torch-threads must be 0 or more, got {args.torch_threads}"] * (args.torch_threads < 0) \
        + [f"--seed must be at least {EVAL_SEED_START:,} (lower seeds are training data), got {args.seed:,}"] \
        * (args.seed < EVAL_SEED_START) \
        + [f"--hard-fraction must be between 0 and 1, got {args.hard_fraction}"] * (not 0 <= args.hard_fraction <= 1) \
        + [f"--backends: unknown {b!r} (choose from {', '.join(BACKENDS)})" for b in names if b not in BACKENDS]
    if not names:
        problems.append("--backends names none")
    if problems:
        print(f"error: {problems[0]}", file=sys.stderr)
        return 2

    try:
        if "torch" in names and args.torch_threads > 0:
            import torch

            torch.set_num_threads(args.torch_threads)
        backends = {name: Backend(args.weights, name) for name in names}
    except (ImportError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    threads = ""
    if "torch" in names:
        import torch

        threads = f"; torch uses {torch.get_num_threads()} thread(s)"
    kinds = difficulties(args.n, args.hard_fraction)
    print(f"weights: {args.weights}")
    print(f"scenes: {args.n} held-out seeds {args.seed:,}…{args.seed + args.n - 1:,}, random yaw and translation, "
          f"{kinds.count('normal')} normal + {kinds.count('hard')} hard; scans as {args.scan_format}{threads}")

    runs = {name: [] for name in names}  # per backend: one timings dict per counted scene
    scores = {name: [] for name in names}
    unrefined_scores = []  # the first backend's scenes before refinement (issue 5: before / after)
    points, gaps, same, identical = [], [], [], []
    at_limit = {name: 0 for name in names}
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_model_") as tmp:
        for i, kind in enumerate(kinds):
            synth = generate_scene(args.seed + i, randomize_frame=True, difficulty=kind)
            scan = write_scan(synth, Path(tmp), args.scan_format)
            scenes = {}
            for name, backend in backends.items():
                if i == 0:  # warm-up: first-call costs (allocation, torch's lazy set-up) are not a scan's
                    predict_scan(scan, weights=backend, method="network")
                timings: dict = {}
                scene, info = predict_scan(scan, weights=backend, timings=timings, method="network")
                runs[name].append(timings)
                scores[name].append(score_scene(scene, synth.scene, name=f"{synth.seed}-{kind}"))
                if name == names[0]:
                    unrefined_scores.append(score_scene(info["unrefined"], synth.scene, name=f"{synth.seed}-{kind}"))
                at_limit[name] += info["hit_length_limit"]
                scenes[name] = scene
            points.append(info["points"])
            if "numpy" in scenes and "torch" in scenes:
                gaps.append(backend_gap_mm(scenes["numpy"], scenes["torch"]))
                same.append(structure(scenes["numpy"]) == structure(scenes["torch"]))
                identical.append(language.format(scenes["numpy"]) == language.format(scenes["torch"]))
            shown = " ".join(f"{name} {sum(runs[name][-1][s] for s in STAGES):.2f} s" for name in names)
            print(f"  [{i + 1}/{args.n}] seed {synth.seed} {kind:<6} {info['points']:>7,} points "
                  f"{len(synth.scene.walls):>3} walls {len(synth.scene.doors):>2} doors "
                  f"{len(synth.scene.windows):>2} windows | {info['lines']:>3} lines | {shown}", flush=True)
    wall_s = time.perf_counter() - started

    # (a) accuracy, the first backend's (numpy: what Blender runs)
    first = names[0]
    report = aggregate(scores[first])
    print(f"\n(a) layout accuracy, {first} backend, {args.n} held-out scenes")
    print("\n".join(accuracy_table(report)))
    for name in names[1:]:
        other = aggregate(scores[name])
        print(f"    {name}: F1@5cm " + ", ".join(f"{c} {other.classes[c].f1_5cm or 0:.3f}" for c in CLASSES)
              + f", mean {other.mean_f1_5cm or 0:.3f}")
    for name in names:
        if at_limit[name]:
            print(f"    {name}: {at_limit[name]} of {args.n} scans hit the decoder's length limit without STOP")

    before = aggregate(unrefined_scores)
    print(f"\n(a2) refinement (issue 5), {first} backend, the same scans: the network's geometry / fitted to the scan")
    print("\n".join(refinement_table(before, report)))

    # (b) the two backends on the same scans
    finite = [g for g in gaps if np.isfinite(g)]
    if gaps:
        agree = sum(s and g <= 1.0 for s, g in zip(same, gaps))
        print(f"\n(b) numpy vs torch on the same {len(gaps)} scans: the same script (every entity, id and wall "
              f"link; values within 1 mm) {agree}/{len(gaps)}; largest entity difference "
              f"{max(finite) if finite else float('nan'):.3g} mm where the entity counts agree "
              f"({len(finite)}/{len(gaps)}); byte-identical text {sum(identical)}/{len(gaps)} "
              "(the backends round differently, far below 1 mm)")

    # (c) time
    median_points = int(statistics.median(points))
    print(f"\n(c) seconds per scan (median points {median_points:,}, max {max(points):,}); wall clock {wall_s:.0f} s")
    print(f"    {'backend':<8}" + "".join(f"{s:>12}" for s in STAGES) + f"{'total med':>11}{'total p90':>11}")
    totals = {}
    for name in names:
        totals[name] = [sum(r[s] for s in STAGES) for r in runs[name]]
        print(f"    {name:<8}" + "".join(f"{statistics.median(r[s] for r in runs[name]):>12.3f}" for s in STAGES)
              + f"{statistics.median(totals[name]):>11.3f}{percentile(totals[name], 90):>11.3f}")
    print("    (stages: median over scans; read is the file's parse, as a user's scan would be)")
    if "numpy" in totals:
        small = [t for t, p in zip(totals["numpy"], points) if p <= TARGET_POINTS]
        median = statistics.median(small) if small else float("nan")
        verdict = "PASS" if median <= TARGET_MEDIAN_S else "MISS"
        print(f"    numpy median end to end on the {len(small)} scan(s) of ≤ {TARGET_POINTS:,} points: "
              f"{median:.3f} s (target ≤ {TARGET_MEDIAN_S:.0f} s) {verdict}")
        large = [t for t, p in zip(totals["numpy"], points) if LARGE_POINTS <= p <= TARGET_POINTS]
        if large:  # the "apartment-sized" end of the range
            print(f"    numpy on the {len(large)} scan(s) of {LARGE_POINTS:,}–{TARGET_POINTS:,} points: "
                  f"median {statistics.median(large):.3f} s, max {max(large):.3f} s")
        # Every backend refines the same layout (within 1 mm, (b)), so each scan's refinement
        # is timed once per backend; the lesser time is the one the machine's noise touched least.
        refine = [min(runs[name][i]["refine"] for name in names) for i, p in enumerate(points) if p <= TARGET_POINTS]
        if refine:
            verdict = "PASS" if max(refine) <= TARGET_REFINE_S else "MISS"
            timed = "the lesser of its two runs, one per backend" if len(names) > 1 else "one run"
            print(f"    refinement on the {len(refine)} scan(s) of ≤ {TARGET_POINTS:,} points ({timed}): median "
                  f"{statistics.median(refine):.3f} s, max {max(refine):.3f} s (target ≤ {TARGET_REFINE_S} s) {verdict}")

    parts = [f"bench_model scenes={args.n} seed={args.seed} weights={args.weights.name} "
             f"median_points={median_points}", *(f"{k}={v}" for k, v in _report_fields(report).items()),
             *(f"unrefined_{k}={v}" for k, v in _report_fields(before).items() if "@5cm" in k or "median" in k)]
    if gaps:
        parts += [f"backend_same_script={agree}/{len(gaps)}",
                  f"backend_max_mm={max(finite) if len(finite) == len(gaps) else float('inf'):.3g}"]
    for name in names:
        parts += [f"{name}_median_s={statistics.median(totals[name]):.3f}",
                  f"{name}_p90_s={percentile(totals[name], 90):.3f}"]
        parts += [f"{name}_{s}_s={statistics.median(r[s] for r in runs[name]):.3f}" for s in STAGES]
    print("\n" + " ".join(parts))
    return 0


def _report_fields(report) -> dict:
    def num(value, digits=4) -> str:
        return "nan" if value is None else f"{value:.{digits}f}"

    fields = {}
    for c, s in report.classes.items():
        fields[f"{c}_f1@5cm"] = num(s.f1_5cm)
        fields[f"{c}_avg_f1"] = num(s.avg_f1)
        fields[f"{c}_median_cm"] = num(None if s.median_m is None else s.median_m * 100, 2)
        fields[f"{c}_pass"] = int(s.f1_5cm is not None and s.f1_5cm >= TARGETS[c])
    fields["mean_f1@5cm"], fields["mean_avg_f1"] = num(report.mean_f1_5cm), num(report.mean_avg_f1)
    return fields


if __name__ == "__main__":
    sys.exit(main())
