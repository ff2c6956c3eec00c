"""How long importing a 5-million-point coloured scan takes (target: seconds, not minutes).

    .venv/bin/python benchmarks/bench_import.py [--points 5000000]

Prints the time to read the file (model_runtime) and the whole Import Point Cloud
operator (read + mesh + colour attribute + geometry-nodes modifier), and the first
evaluation of the points by the depsgraph.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import bpy
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from anywhere: the repo's add-on
import scenescript_addon  # noqa: E402
from model_runtime.pointcloud import read_cloud, write_ply  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=5_000_000)
    args = parser.parse_args()

    scenescript_addon.register()
    bpy.ops.wm.read_homefile(use_empty=True)
    rng = np.random.default_rng(0)
    xyz = rng.uniform(-5, 5, (args.points, 3)).astype(np.float32)
    colors = rng.uniform(0, 1, (args.points, 3))
    with tempfile.TemporaryDirectory() as tmp:
        path = write_ply(Path(tmp) / "bench.ply", xyz, colors)
        size_mb = path.stat().st_size / 1e6

        start = time.perf_counter()
        read_cloud(path)
        read_s = time.perf_counter() - start

        start = time.perf_counter()
        with bpy.context.temp_override(scene=bpy.context.scene, view_layer=bpy.context.view_layer):
            result = bpy.ops.scenescript.import_pointcloud(filepath=str(path))
        import_s = time.perf_counter() - start
        assert result == {"FINISHED"}, result

        start = time.perf_counter()
        obj = bpy.context.scene.scenescript.point_cloud
        geometry = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).evaluated_geometry()
        evaluate_s = time.perf_counter() - start
        assert len(geometry.pointcloud.points) == args.points

    print(f"points: {args.points:,} ({size_mb:.0f} MB binary PLY with colours)")
    print(f"read_cloud: {read_s:.2f} s")
    print(f"import operator (read + mesh + attributes + modifier): {import_s:.2f} s")
    print(f"first evaluation as points (geometry nodes): {evaluate_s:.2f} s")


if __name__ == "__main__":
    main()
