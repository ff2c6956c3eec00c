"""How long the generator takes: seconds for N scenes (default 1,000) written to disk.

    .venv/bin/python benchmarks/bench_synth.py [--n 1000] [--jobs 2] [--hard] [--random-frame]

Target (issue 3): 1,000 scenes in under 5 minutes on the project's 2-core machine.
"""

import argparse
import resource
import sys
import tempfile
import time

from model_runtime.synth import cli as synth_cli


def _cpu() -> float:
    usage = [resource.getrusage(who) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
    return sum(u.ru_utime + u.ru_stime for u in usage)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=1000)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hard", action="store_true")
    p.add_argument("--random-frame", action="store_true")
    args = p.parse_args()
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
