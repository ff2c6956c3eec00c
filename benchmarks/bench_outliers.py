"""Statistical outlier removal (k = 16, std_ratio = 2): the numpy grid with scipy blocked
(what runs inside Blender), scipy's cKDTree, and open3d where installed; plus readers and
voxelisation, numpy vs open3d. Prints one line per case.

    .venv/bin/python benchmarks/bench_outliers.py [--repeat 3]
"""

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from model_runtime.pointcloud import read_cloud, statistical_inliers, voxelize
from model_runtime.pointcloud.open3d_backend import (
    open3d_available, read_cloud_open3d, statistical_inliers_open3d, voxel_down_sample_open3d,
)

SAMPLES = Path(os.environ.get("SCENESCRIPT_SAMPLES") or Path(__file__).parents[1].parent / "shared" / "samples" / "real")


def best_of(repeat, function, *args):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        result = function(*args)
        times.append(time.perf_counter() - start)
    return min(times), result


def numpy_only(xyz):
    """statistical_inliers as Blender runs it: scipy cannot be imported."""
    saved = sys.modules.get("scipy.spatial")
    sys.modules["scipy.spatial"] = None
    try:
        return statistical_inliers(xyz, 16, 2.0, backend="numpy")
    finally:
        if saved is None:
            del sys.modules["scipy.spatial"]
        else:
            sys.modules["scipy.spatial"] = saved


def synthetic_room(n, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.uniform(size=(n, 2))
    face = rng.integers(0, 6, size=n)
    xyz = np.c_[u[:, 0] * 8, u[:, 1] * 6, rng.uniform(0, 2.7, n)]
    xyz[face == 0, 2], xyz[face == 1, 2] = 0.0, 2.7
    xyz[face == 2, 0], xyz[face == 3, 0], xyz[face == 4, 1], xyz[face == 5, 1] = 0.0, 8.0, 0.0, 6.0
    xyz += rng.normal(scale=0.01, size=xyz.shape)
    return np.concatenate([xyz, rng.uniform(-20, 20, size=(n // 500, 3))]).astype(np.float32)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    clouds = {"synthetic room 150k": synthetic_room(150_000)}
    if (SAMPLES / "pcl_room_scan1.pcd").exists():
        clouds["pcl_room_scan1 (lidar)"] = read_cloud(SAMPLES / "pcl_room_scan1.pcd").xyz
        aria = SAMPLES / "aria_mps_sample_semidense_points.csv.gz"
        clouds["aria raw (km outliers)"] = read_cloud(aria, max_inv_dist_std=np.inf, max_dist_std=np.inf).xyz
    have_open3d = open3d_available()
    print(f"outlier removal, k=16, std_ratio=2, best of {args.repeat}; open3d {'yes' if have_open3d else 'no'}")
    for name, xyz in clouds.items():
        t_numpy, ours = best_of(args.repeat, numpy_only, xyz)
        t_scipy, reference = best_of(args.repeat, statistical_inliers, xyz, 16, 2.0)
        line = f"{name:26s} {len(xyz):>7d} pts  numpy {t_numpy:6.2f} s  scipy {t_scipy:6.2f} s"
        line += f"  same mask {np.array_equal(ours, reference)}"
        if have_open3d:
            t_o3d, theirs = best_of(args.repeat, statistical_inliers_open3d, xyz, 16, 2.0)
            line += f"  open3d {t_o3d:6.2f} s  agreement {100 * np.mean(theirs == ours):.3f} %"
        print(line)
    xyz = clouds.get("pcl_room_scan1 (lidar)")
    if xyz is not None:
        t_voxel, _ = best_of(args.repeat, voxelize, xyz, 0.04)
        line = f"voxelize 0.04 m, lidar scan: numpy {t_voxel:.3f} s"
        pcd = SAMPLES / "pcl_room_scan1.pcd"
        t_read, _ = best_of(args.repeat, read_cloud, pcd)
        read_line = f"read pcl_room_scan1.pcd (binary_compressed): numpy {t_read:.3f} s"
        if have_open3d:
            t_o3d_voxel, _ = best_of(args.repeat, voxel_down_sample_open3d, xyz, 0.04)
            line += f"  open3d (with counts) {t_o3d_voxel:.3f} s"
            t_o3d_read, _ = best_of(args.repeat, read_cloud_open3d, pcd)
            read_line += f"  open3d {t_o3d_read:.3f} s"
        print(line)
        print(read_line)


if __name__ == "__main__":
    main()
