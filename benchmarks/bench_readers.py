"""Reader speed: a 5-million-point binary PLY (xyz float32 + rgb uchar), its ASCII twin at
1 million points, the real PCD (LZF) and Aria CSV.GZ, and preprocessing. Prints figures.

    .venv/bin/python benchmarks/bench_readers.py [--points 5000000]
    .venv/bin/python benchmarks/bench_readers.py --memory [--memory-points 20000000] [--ascii-points N]

--memory: issue 3's "a 20-million-point file must load without holding more than about
three copies of the array". Writes a 20M-point binary PLY (xyz float32 + rgb uchar,
300 MB) and an ASCII XYZ (x y z r g b) to a temporary folder, reads each in a fresh
process and prints the reader's peak memory (ru_maxrss after, minus the resident size
before, with numpy and the readers already imported) in copies of one float32 xyz array
(N × 12 bytes). The returned cloud itself is xyz (1 copy) + float32 colours (1 copy).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from model_runtime.pointcloud import preprocess, read_cloud, write_ply
from model_runtime.pointcloud.writers import format_rows

SAMPLES = Path(__file__).resolve().parents[1].parent / "shared" / "samples" / "real"


def timed(label, function, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        result = function()
        best = min(best, time.perf_counter() - start)
    print(f"{label:<48} {best:8.3f} s")
    return result


# Run in a fresh interpreter: ru_maxrss is the peak of the whole process.
_MEASURE = """
import json, resource, sys, time
import numpy as np
from model_runtime.pointcloud import read_cloud
def rss_kib():  # the current resident size; ru_maxrss below is the peak
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() // 1024
before = max(rss_kib(), 0)
start = time.perf_counter()
cloud = read_cloud(sys.argv[1])
seconds = time.perf_counter() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"points": len(cloud), "extra_kib": peak - before, "seconds": seconds,
                  "colors": cloud.colors is not None}))
"""


def _write_big_ply(path: Path, n: int, rng, chunk: int = 2_000_000) -> None:
    """A binary little-endian PLY of n random points (x y z float, rgb uchar), written in
    chunks so that this process never holds the whole cloud."""
    dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\n"
              + "".join(f"property {t} {name}\n" for name, t in
                        (("x", "float"), ("y", "float"), ("z", "float"), ("red", "uchar"), ("green", "uchar"),
                         ("blue", "uchar")))
              + "end_header\n")
    with open(path, "wb") as f:
        f.write(header.encode())
        for start in range(0, n, chunk):
            table = np.empty(min(chunk, n - start), dtype)
            for axis in "xyz":
                table[axis] = rng.uniform(-20, 20, len(table))
            for name in ("red", "green", "blue"):
                table[name] = rng.integers(0, 256, len(table))
            table.tofile(f)


def _write_big_xyz(path: Path, n: int, rng, chunk: int = 1_000_000) -> None:
    """An ASCII 'x y z r g b' table (millimetres, integer colours), written in chunks."""
    with open(path, "wb") as f:
        for start in range(0, n, chunk):
            m = min(chunk, n - start)
            columns = [(rng.uniform(-20, 20, m), 3) for _ in range(3)]
            columns += [(rng.integers(0, 256, m), 0) for _ in range(3)]
            f.write(format_rows(columns))


def _measure(path: Path, label: str, n: int) -> float:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", _MEASURE, str(path)], capture_output=True, text=True, env=env)
    if out.returncode:
        print(f"{label}: failed\n{out.stderr.strip()}")
        return float("nan")
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["points"] == n, result
    copies = result["extra_kib"] * 1024 / (n * 12)
    print(f"{label:<44} peak {result['extra_kib'] / 1024:7.0f} MiB above the interpreter = {copies:4.2f} copies "
          f"of xyz float32 ({n * 12 / 2**20:.0f} MiB); read in {result['seconds']:.1f} s")
    return copies


def memory(n: int, n_ascii: int) -> None:
    rng = np.random.default_rng(0)
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    print("target: at most about 3 copies of xyz for the reading, + 1 for the float32 colours it returns")
    with tempfile.TemporaryDirectory() as tmp:
        ply = Path(tmp) / "big.ply"
        _write_big_ply(ply, n, rng)
        _measure(ply, f"binary PLY xyz+rgb ({n:,} pts, {ply.stat().st_size / 1e6:.0f} MB)", n)
        ply.unlink()
        if n_ascii:
            text = Path(tmp) / "big.xyz"
            start = time.perf_counter()
            _write_big_xyz(text, n_ascii, rng)
            written = time.perf_counter() - start
            _measure(text, f"ASCII XYZ x y z r g b ({n_ascii:,} pts, {text.stat().st_size / 1e6:.0f} MB)", n_ascii)
            print(f"(ASCII file written in {written:.1f} s)")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--points", type=int, default=5_000_000)
    parser.add_argument("--memory", action="store_true", help="peak memory of reading 20M-point files instead")
    parser.add_argument("--memory-points", type=int, default=20_000_000)
    parser.add_argument("--ascii-points", type=int, default=20_000_000, help="0 to skip the ASCII file")
    args = parser.parse_args()
    if args.memory:
        memory(args.memory_points, args.ascii_points)
        return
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
