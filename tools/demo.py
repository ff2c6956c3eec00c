"""`make demo`: the product's main job on the bundled example, end to end, into out/.

examples/apartment/ holds a scan made by the project's generator (semidense_points.csv.gz,
the dataset's format) and its ground-truth scene script. The demo builds the script into
an editable Blender room and writes a .blend, a .glb (cut-outs applied) and a preview
picture, through the same command line a user runs.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "apartment"
OUT = ROOT / "out"


def run(*args: str) -> float:
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"demo failed: {' '.join(args)}\n{done.stderr.strip()}")
    return time.perf_counter() - start


def main() -> int:
    OUT.mkdir(exist_ok=True)
    script = EXAMPLE / "ase_scene_language.txt"
    t_glb = run("scenescript_addon", "build", str(script), "-o", str(OUT / "apartment.glb"),
                "--preview", str(OUT / "apartment.png"))
    t_blend = run("scenescript_addon", "build", str(script), "-o", str(OUT / "apartment.blend"))
    for name in ("apartment.glb", "apartment.blend", "apartment.png", "apartment.txt", "apartment.json"):
        path = OUT / name
        print(f"  {path.relative_to(ROOT)}  ({path.stat().st_size / 1024:.0f} KiB)")
    print(f"built {script.relative_to(ROOT)} → glb + preview in {t_glb:.1f} s, .blend in {t_blend:.1f} s "
          "(each including Blender's start-up)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
