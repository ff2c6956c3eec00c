"""`python -m model_runtime synth --out DIR --n N --seed S [--jobs J] [--hard] [--random-frame] [--preview]`

Writes N scene folders DIR/<seed> (seeds S … S+N-1), each with the dataset's
ase_scene_language.txt and semidense_points.csv.gz (+ synth.json, + preview.png).
Scene k depends on its seed only, so any slice of a run can be regenerated alone.
"""

from __future__ import annotations

import multiprocessing
import sys
import time
from pathlib import Path

from .generate import generate_scene, write_scene


def add_arguments(parser) -> None:
    parser.add_argument("--out", required=True, help="folder to write the scene folders into")
    parser.add_argument("--n", type=int, default=10, help="how many scenes (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first scene (default 0)")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--hard", action="store_true", help="harder scans: sparser, noisier, more clutter and holes")
    parser.add_argument("--random-frame", action="store_true", help="random yaw and a translation of tens of metres")
    parser.add_argument("--boxes", action="store_true", help="write the furniture as make_bbox lines too")
    parser.add_argument("--preview", action="store_true", help="also write a top-down preview.png per scene")


def scene_name(seed: int) -> str:
    return f"{seed:06d}"


def _one(job) -> tuple[int, int]:
    seed, out, hard, random_frame, boxes, preview = job
    synth = generate_scene(seed, randomize_frame=random_frame, difficulty="hard" if hard else "normal",
                           with_boxes=boxes)
    write_scene(synth, Path(out) / scene_name(seed), preview=preview)
    return seed, len(synth.xyz)


def run(args) -> int:
    if args.n < 1:
        raise ValueError(f"--n must be at least 1, got {args.n}")
    if args.seed < 0:
        raise ValueError(f"--seed must be non-negative, got {args.seed}")
    if args.jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {args.jobs}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(s, str(out), args.hard, args.random_frame, args.boxes, args.preview)
            for s in range(args.seed, args.seed + args.n)]
    start, done, points = time.perf_counter(), 0, 0
    if args.jobs == 1:
        results = map(_one, jobs)
        pool = None
    else:
        pool = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn").Pool(args.jobs)
        results = pool.imap_unordered(_one, jobs, chunksize=2)
    try:
        for _, n_points in results:
            done += 1
            points += n_points
            if done % 50 == 0 or done == args.n:
                print(f"{done}/{args.n} scenes, {time.perf_counter() - start:.1f} s", file=sys.stderr)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    seconds = time.perf_counter() - start
    print(f"wrote {done} scenes ({points} points) to {out} in {seconds:.1f} s")
    return 0
