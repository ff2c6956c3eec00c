"""`make demo`: the product's main job on the bundled example, end to end, into out/.

examples/apartment/ holds a scan made by the project's generator (semidense_points.csv.gz,
the dataset's format) and its ground-truth scene script. The demo reconstructs the scan
with the shipped weights through the same command line a user runs — by the default
method (hybrid: the network's layout or the geometric one, whichever the scan supports
better; --method picks another), the script is written and built into an editable
Blender room — and writes the script, a
.blend (room and scan), a .glb (cut-outs applied) and a preview picture. It prints the
time of each stage and the layout F1 of the reconstruction against the ground truth.

Without the shipped weights it stops with the command's one-line 'no weights' message:
it never falls back to the ground truth.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "apartment"
OUT = ROOT / "out"


def run(*args: str) -> tuple[float, str]:
    """Run `python -m ARGS`; (seconds, stdout). On failure exit with the command's own one line."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        ours = [line for line in done.stderr.splitlines() if line.startswith("scenescript")]
        reason = (ours or done.stderr.strip().splitlines() or [f"exit status {done.returncode}"])[-1]
        sys.exit(f"demo failed: {reason}")
    return time.perf_counter() - start, done.stdout


def f1_table(predicted: Path, truth: Path) -> str:
    from model_runtime import language
    from model_runtime.metrics import aggregate, score_scene

    pred, malformed = language.parse(predicted.read_text(encoding="utf-8"), lenient=True, check=False)
    gt = language.parse(truth.read_text(encoding="utf-8"))
    return aggregate([score_scene(pred, gt, name="apartment", malformed=malformed)]).table()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Reconstruct the bundled example scan into out/.")
    parser.add_argument("--weights", help="other trained weights (default: the shipped ones)")
    parser.add_argument("--method", default=None, help="network, geometric or hybrid (default: the product's default)")
    args = parser.parse_args(argv)
    OUT.mkdir(exist_ok=True)
    scan, truth = EXAMPLE / "semidense_points.csv.gz", EXAMPLE / "ase_scene_language.txt"
    script = OUT / "apartment.txt"
    weights = ["--weights", str(Path(args.weights).resolve())] if args.weights else []
    # The network's script, the editable .blend (room + scan) and the preview ...
    method = ["--method", args.method] if args.method else []
    t_reconstruct, printed = run("scenescript_addon", "reconstruct", str(scan), "-o", str(OUT / "apartment.blend"),
                                 "--preview", str(OUT / "apartment.png"), *weights, *method)
    # ... and the .glb, built from that same script (no second inference)
    t_glb, _ = run("scenescript_addon", "build", str(script), "-o", str(OUT / "apartment.glb"))
    for name in ("apartment.glb", "apartment.blend", "apartment.png", "apartment.txt", "apartment.json"):
        path = OUT / name
        print(f"  {path.relative_to(ROOT)}  ({path.stat().st_size / 1024:.0f} KiB)")
    for line in printed.splitlines():
        if line.startswith(("timings:", "  note:", str(scan))):
            print(line)
    print(f"reconstructed {scan.relative_to(ROOT)} → script + .blend + preview in {t_reconstruct:.1f} s, "
          f".glb in {t_glb:.1f} s (each including Blender's start-up)")
    print(f1_table(script, truth))
    return 0


if __name__ == "__main__":
    sys.exit(main())
