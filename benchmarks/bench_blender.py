"""How long building and exporting (glb) a room takes, at 50 and 1,000 entities.

    .venv/bin/python benchmarks/bench_blender.py

The scenes are a grid of rectangular rooms, each with 4 walls, a door and a window
(6 entities), topped up with furniture boxes to the exact count. Build = script
entities → Blender objects (build.build_room); export = Boolean cut-outs evaluated
and applied, glb written, plus the .txt and .json (export.export_room). Each figure
is the best of a few runs, on a fresh empty file each time.
Target (issue 2): 50 entities built and exported in under 0.5 s; cost linear.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from anywhere: the repo's add-on
import scenescript_addon  # noqa: E402
from model_runtime import language  # noqa: E402
from scenescript_addon import build, export  # noqa: E402

ROOM_W, ROOM_D, HEIGHT, GAP = 4.0, 3.0, 2.6, 0.5  # m; GAP keeps neighbouring rooms apart
TARGET_50 = 0.5  # s


def grid_script(n_entities: int) -> str:
    """A script of exactly `n_entities`: rooms of 6 entities in a grid, boxes for the rest."""
    rooms, boxes = divmod(n_entities, 6)
    columns = max(1, round(rooms ** 0.5))
    lines, wall_id = [], 0
    doors, windows = [], []
    for r in range(rooms):
        x0, y0 = (r % columns) * (ROOM_W + GAP), (r // columns) * (ROOM_D + GAP)
        corners = [(x0, y0), (x0 + ROOM_W, y0), (x0 + ROOM_W, y0 + ROOM_D), (x0, y0 + ROOM_D)]
        first = wall_id
        for (ax, ay), (bx, by) in zip(corners, corners[1:] + corners[:1]):
            lines.append(f"make_wall, id={wall_id}, a_x={ax}, a_y={ay}, a_z=0.0, b_x={bx}, b_y={by}, b_z=0.0, "
                         f"height={HEIGHT}, thickness=0.0")
            wall_id += 1
        doors.append(f"make_door, id={1000 + r}, wall0_id={first}, wall1_id=-1, position_x={x0 + 1.0}, "
                     f"position_y={y0}, position_z=1.0, width=0.9, height=2.0")
        windows.append(f"make_window, id={2000 + r}, wall0_id={first + 2}, wall1_id=-1, "
                       f"position_x={x0 + ROOM_W / 2}, position_y={y0 + ROOM_D}, position_z=1.5, "
                       f"width=1.2, height=1.0")
    furniture = [f"make_bbox, id={3000 + i}, class=table, position_x={1.0 + (i % columns) * (ROOM_W + GAP) + 1.5}, "
                 f"position_y={1.5 + (i // columns) * (ROOM_D + GAP)}, position_z=0.4, angle_z=0.0, "
                 f"scale_x=1.2, scale_y=0.8, scale_z=0.8" for i in range(boxes)]
    return "\n".join(lines + doors + windows + furniture) + "\n"


@contextlib.contextmanager
def quiet():
    """Silence stdout at the file-descriptor level: the glTF exporter logs two lines per
    object (its log level cannot be set from the operator), which would bury the figures."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), 1)
        try:
            yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)


def measure(scene: language.Scene, out: Path, repeats: int) -> tuple[float, float]:
    """Best (build, export) seconds over `repeats` runs, each on a fresh empty file."""
    best_build = best_export = float("inf")
    for _ in range(repeats):
        bpy.ops.wm.read_homefile(use_empty=True)
        context = bpy.context
        t0 = time.perf_counter()
        room = build.build_room(context, scene, name="Bench")
        t1 = time.perf_counter()
        export.export_room(context, room, out, script_text=language.format(scene))
        t2 = time.perf_counter()
        best_build, best_export = min(best_build, t1 - t0), min(best_export, t2 - t1)
    return best_build, best_export


def main() -> int:
    scenescript_addon.register()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for n, repeats in ((50, 5), (1000, 2)):
            scene = language.parse(grid_script(n))
            assert len(scene) == n, len(scene)
            with quiet():
                results[n] = measure(scene, Path(tmp) / f"bench_{n}.glb", repeats)
    print(f"{'entities':>9} {'build s':>9} {'export s':>9} {'total s':>9} {'ms/entity':>10}")
    for n, (b, e) in results.items():
        print(f"{n:>9} {b:>9.3f} {e:>9.3f} {b + e:>9.3f} {1000 * (b + e) / n:>10.2f}")
    small, large = (sum(results[n]) for n in (50, 1000))
    ratio = (large / 1000) / (small / 50)
    shape = "about linear" if ratio < 2.0 else "worse than linear"
    print(f"cost per entity at 1,000 vs 50: x{ratio:.2f} ({shape})")
    verdict = "meets" if small < TARGET_50 else "MISSES"
    print(f"50 entities built + exported in {small:.3f} s: {verdict} the {TARGET_50} s target")
    return 0


if __name__ == "__main__":
    sys.exit(main())
