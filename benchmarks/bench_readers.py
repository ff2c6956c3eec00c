"""Reader speed: a 5-million-point binary PLY (xyz float32 + rgb uchar), its ASCII twin at
1 million points, the real PCD (LZF) and Aria CSV.GZ, and preprocessing. Prints figures.

    .venv/bin/python benchmarks/bench_readers.py [--points 5000000]
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from model_runtime.pointcloud import preprocess, read_cloud, write_ply

SAMPLES = Path(__file__).resolve().parents[1].parent / "shared" / "samples" / "real"


def timed(label, function, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        result = function()
        best = min(best, time.perf_counter() - start)
    print(f"{label:<48} {best:8.3f} s")
    return result


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--points", type=int, default=5_000_000)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        xyz = rng.uniform(-10, 10, size=(args.points, 3)).astype(np.float32)
        colors = rng.random((args.points, 3)).astype(np.float32)
        path = write_ply(Path(tmp) / "big.ply", xyz, colors)
        print(f"binary PLY: {args.points:,} points, {path.stat().st_size / 1e6:.0f} MB")
        cloud = timed(f"read_cloud binary PLY ({args.points:,} pts)", lambda: read_cloud(path))
        assert len(cloud) == args.points
        timed("preprocess (frame + 4 cm voxels)", lambda: preprocess(cloud), repeat=1)
        n_ascii = min(args.points, 1_000_000)
        text = write_ply(Path(tmp) / "big_ascii.ply", xyz[:n_ascii], colors[:n_ascii], binary=False)
        timed(f"read_cloud ASCII PLY ({n_ascii:,} pts)", lambda: read_cloud(text), repeat=1)
    if (SAMPLES / "pcl_room_scan1.pcd").exists():
        timed("read_cloud PCL binary_compressed PCD (112k)", lambda: read_cloud(SAMPLES / "pcl_room_scan1.pcd"))
        timed("read_cloud Aria semidense CSV.GZ (99k rows)",
              lambda: read_cloud(SAMPLES / "aria_mps_sample_semidense_points.csv.gz"))


if __name__ == "__main__":
    main()
