"""Reconstruct the two real scans (no ground truth) and write the README's pictures to docs/real/.

    .venv/bin/python tools/real_scans.py [--weights W.npz] [--out docs/real] [--aria-thresholds loose|default]
        [--methods network,geometric,hybrid]

The scans, in ../shared/samples/real/ (see SOURCES.md there for origin and licence):
  pcl_room_scan1.pcd                       a 360° lidar scan of a room, z up
  aria_mps_sample_semidense_points.csv.gz  a 12 s Aria walk, semi-dense SLAM points, z up

Both are z up (SOURCES.md), so `--up z` is passed rather than guessed. Each goes
through the command a user runs, `python -m scenescript_addon reconstruct SCAN
-o ROOM.glb --method METHOD --preview PNG --script-out TXT`, once per method, and this
writes, per scan NAME and METHOD:
  NAME_METHOD.png          the Blender preview of the reconstructed room
  NAME_METHOD.txt          the predicted scene script
  NAME_METHOD_topdown.png  the scan seen from above with the predicted walls (black), doors
                    (orange) and windows (blue) drawn over it: how the prediction sits
                    on the points. Floors and ceilings would hide the walls from above,
                    so only points from 0.25 m to 2.0 m above the detected floor are
                    drawn (in the levelled frame, where the floor is at 0).

The Aria sample's thresholds: SceneScript's defaults (inv_dist_std ≤ 0.001, dist_std ≤
0.01) keep 15,400 of its 99,472 points, scattered over a 14 × 14 m walk — far sparser
than the scans the model was trained on, and the long walls are barely outlined. The
looser thresholds of SOURCES.md (< 0.005 and < 0.05) keep ~51,000 points that outline
the same walls much more densely, at 5 cm noise (about one voxel). 'loose' is the
default here, passed to the reconstruct command as --max-inv-dist-std/--max-dist-std.
`--aria-thresholds default` gives the reader's own.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT.parent / "shared" / "samples" / "real"
PCL, ARIA = "pcl_room_scan1.pcd", "aria_mps_sample_semidense_points.csv.gz"
LOOSE = {"max_inv_dist_std": 0.005, "max_dist_std": 0.05}  # SOURCES.md's (≤ instead of <: no point sits on them)
BAND_M = (0.25, 2.0)  # the heights above the floor drawn in the top-down picture
TOPDOWN_SIZE = 800


def read_scan(path: Path, aria_thresholds: str):
    from model_runtime.pointcloud import read_cloud

    return read_cloud(path, **LOOSE) if path.name == ARIA and aria_thresholds == "loose" else read_cloud(path)


def reconstruct(scan: Path, out: Path, name: str, weights: Path | None, work: Path,
                thresholds: dict | None, method: str) -> tuple[float, str]:
    """Run the Blender command line on `scan`; (seconds, its 'timings:' line). RuntimeError
    with the command's own last line on failure."""
    command = [sys.executable, "-m", "scenescript_addon", "reconstruct", str(scan), "-o", str(work / f"{name}.glb"),
               "--method", method,
               "--preview", str(out / f"{name}.png"), "--script-out", str(out / f"{name}.txt"), "--up", "z"]
    if thresholds:
        command += ["--max-inv-dist-std", repr(thresholds["max_inv_dist_std"]),
                    "--max-dist-std", repr(thresholds["max_dist_std"])]
    if weights is not None:
        command += ["--weights", str(weights)]
    started = time.perf_counter()
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        reason = (done.stderr.strip().splitlines() or [f"exit status {done.returncode}"])[-1]
        raise RuntimeError(f"reconstruct failed: {reason}")
    timings = re.search(r"^timings: (.*)$", done.stdout, re.M)
    return seconds, timings.group(1) if timings else ""


def draw_topdown(cloud, script: Path, path: Path) -> int:
    """The scan's wall-height points from above with the predicted scene over them; the points drawn."""
    import numpy as np

    from model_runtime import language
    from model_runtime.geometry import transform_scene
    from model_runtime.pointcloud import invert_rigid, preprocess
    from model_runtime.postprocess import network_to_canonical_matrix, network_to_scan
    from model_runtime.synth.render import render_topdown

    prepared = preprocess(cloud, up="z")  # the canonical frame the network saw: floor at z = 0
    xyz = prepared.cloud.xyz
    band = xyz[(xyz[:, 2] >= BAND_M[0]) & (xyz[:, 2] <= BAND_M[1])]
    # The script is in the scan's frame less any tilt (its walls stand upright); this
    # undoes exactly the move the prediction made, network → script, into canonical.
    network_to_script, _ = network_to_scan(prepared.to_scan, "z")
    script_to_canonical = network_to_canonical_matrix() @ invert_rigid(network_to_script)
    scene = transform_scene(language.parse(script.read_text(encoding="utf-8")), script_to_canonical)
    render_topdown(scene, np.asarray(band), path, size=TOPDOWN_SIZE)
    return len(band)


def main(argv=None) -> int:
    from model_runtime.predict import DEFAULT_WEIGHTS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", type=Path, default=None, help=f"an .npz (default {DEFAULT_WEIGHTS})")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "real", help="where the pictures go (docs/real)")
    parser.add_argument("--samples", type=Path, default=SAMPLES, help="the folder of the real scans")
    parser.add_argument("--aria-thresholds", choices=("loose", "default"), default="loose",
                        help="the Aria reader's thresholds: SOURCES.md's looser ones (default) or SceneScript's")
    parser.add_argument("--methods", default="network,geometric,hybrid", help="comma-separated (default: all three)")
    args = parser.parse_args(argv)
    methods = [m for m in args.methods.split(",") if m]
    unknown = [m for m in methods if m not in ("network", "geometric", "hybrid")]
    if unknown or not methods:
        print(f"error: --methods: unknown {', '.join(unknown) or 'none given'}", file=sys.stderr)
        return 2
    weights = args.weights.resolve() if args.weights else None
    if not (weights or DEFAULT_WEIGHTS).is_file():
        print(f"error: no weights at {weights or DEFAULT_WEIGHTS}; pass --weights W.npz", file=sys.stderr)
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"weights: {weights or DEFAULT_WEIGHTS}; Aria thresholds: {args.aria_thresholds}")
    failed = 0
    with tempfile.TemporaryDirectory(prefix="real_scans_") as tmp:
        work = Path(tmp)
        for file_name in (PCL, ARIA):
            for method in methods:
                failed += not _one(args, file_name, method, weights, work)
    return 1 if failed else 0


def _one(args, file_name: str, method: str, weights, work: Path) -> bool:
    """One scan by one method: the pictures and script, and a summary printed. False on failure."""
    from model_runtime import language
    from model_runtime.pointcloud import CloudReadError

    path = args.samples / file_name
    name = f"{file_name.split('.')[0]}_{method}"
    try:
        started = time.perf_counter()
        cloud = read_scan(path, args.aria_thresholds)
        read_s = time.perf_counter() - started
        loose = file_name == ARIA and args.aria_thresholds == "loose"
        seconds, timings = reconstruct(path, args.out, name, weights, work, LOOSE if loose else None, method)
        drawn = draw_topdown(cloud, args.out / f"{name}.txt", args.out / f"{name}_topdown.png")
    except CloudReadError as exc:  # names the file already
        print(f"error: {exc}", file=sys.stderr)
        return False
    except (RuntimeError, ValueError, OSError) as exc:
        print(f"error: {file_name} ({method}): {exc}", file=sys.stderr)
        return False
    scene = language.parse((args.out / f"{name}.txt").read_text(encoding="utf-8"))
    print(f"{file_name} [{method}]: {len(cloud):,} points read in {read_s:.2f} s ({drawn:,} at wall height drawn) → "
          f"{len(scene.walls)} walls, {len(scene.doors)} doors, {len(scene.windows)} windows "
          f"in {seconds:.1f} s (whole command, Blender included)")
    print(f"  {timings}")
    return True


if __name__ == "__main__":
    sys.exit(main())
