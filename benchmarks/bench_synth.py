"""How long the generator takes: seconds for N scenes (default 1,000) written to disk.

    .venv/bin/python benchmarks/bench_synth.py [--n 1000] [--jobs 2] [--hard] [--random-frame]
    .venv/bin/python benchmarks/bench_synth.py --split 40   # CPU per scene: generating vs writing

Target (issue 3): 1,000 scenes in under 5 minutes on the project's 2-core machine, i.e.
at most 0.15 CPU s a scene (2.5 min on 2 idle cores). The machine is shared, so the
load average is printed with every figure: CPU seconds are the comparable number.
"""

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

from model_runtime.pointcloud import writers
from model_runtime.synth import cli as synth_cli
from model_runtime.synth.generate import generate_scene, write_scene


def _cpu() -> float:
    usage = [resource.getrusage(who) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
    return sum(u.ru_utime + u.ru_stime for u in usage)


def _load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def split(n: int, seed: int, hard: bool) -> None:
    """CPU seconds per scene in one process: generating the scene, and writing its folder."""
    generate_scene(seed + n)  # warm up: imports, first allocations
    gen = write = 0.0
    with tempfile.TemporaryDirectory() as out:
        for s in range(seed, seed + n):
            start = time.process_time()
            synth = generate_scene(s, difficulty="hard" if hard else "normal")
            middle = time.process_time()
            write_scene(synth, Path(out) / str(s))
            gen, write = gen + middle - start, write + time.process_time() - middle
    compressor = writers._gzip.__name__
    print(f"synth split over {n} scenes: generate {gen / n * 1000:.0f} ms + write {write / n * 1000:.0f} ms "
          f"= {(gen + write) / n * 1000:.0f} ms CPU a scene (gzip by {compressor}); {_load()}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=1000)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hard", action="store_true")
    p.add_argument("--random-frame", action="store_true")
    p.add_argument("--split", type=int, metavar="N", help="only time generate vs write on N scenes, in-process")
    args = p.parse_args()
    if args.split:
        split(args.split, args.seed, args.hard)
        return 0
    print(f"before: {_load()}")
    with tempfile.TemporaryDirectory() as out:
        run_args = argparse.Namespace(out=out, n=args.n, seed=args.seed, jobs=args.jobs, hard=args.hard,
                                      random_frame=args.random_frame, boxes=False, preview=False)
        start = time.perf_counter()
        cpu_start = _cpu()
        synth_cli.run(run_args)
        seconds = time.perf_counter() - start
        cpu = _cpu() - cpu_start
    print(f"synth: {args.n} scenes in {seconds:.1f} s with {args.jobs} jobs "
          f"({seconds / args.n * 1000:.0f} ms a scene; {seconds / args.n * 1000 / 60:.1f} min per 1,000)")
    # The machine is shared: CPU seconds say what the generator costs whatever else runs.
    print(f"synth: {cpu:.1f} CPU s ({cpu / args.n * 1000:.0f} ms a scene), i.e. "
          f"{cpu / args.n * 1000 / min(args.jobs, 2) / 60:.1f} min per 1,000 on 2 idle cores")
    print(f"after: {_load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
