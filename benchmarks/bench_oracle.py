"""Print the perturbed-oracle table (markdown) of the layout metric, for the README.

    .venv/bin/python benchmarks/bench_oracle.py [--scenes 50] [--seed 0]

Ground truth plus Gaussian noise of 1, 3 and 10 cm on every coordinate, scored
against the clean truth: what F1@5cm and the average F1 mean in centimetres.
"""

from __future__ import annotations

import argparse
import time

from model_runtime.language import parse, format
from model_runtime.metrics.oracle import markdown_table, oracle_reports, oracle_scenes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=50, help="synthetic scenes to use (when the generator exists)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    scenes, source = oracle_scenes(args.scenes, args.seed)
    # Score what a file would hold: the text round trip, as the evaluate command sees it.
    scenes = [parse(format(s), check=False) for s in scenes]
    counts = {c: sum(len(getattr(s, c)) for s in scenes) for c in ("walls", "doors", "windows")}
    start = time.perf_counter()
    reports = oracle_reports(scenes, seed=args.seed)
    seconds = time.perf_counter() - start
    print(f"Perturbed oracle over {source}: "
          f"{counts['walls']} walls, {counts['doors']} doors, {counts['windows']} windows.\n")
    print(markdown_table(reports))
    n_scored = len(scenes) * len(reports)
    print(f"\n(scored {n_scored} scenes in {seconds:.2f} s, {1000 * seconds / n_scored:.1f} ms per scene)")


if __name__ == "__main__":
    main()
