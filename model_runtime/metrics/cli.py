"""`python -m model_runtime evaluate --gt DIR --pred DIR [--json]`.

Ground truth: one folder per scene, `<gt>/<scene>/ase_scene_language.txt` (the
dataset's layout). Predictions: `<pred>/<scene>/*.txt` or `<pred>/<scene>.txt`. A scene
without a prediction is scored as an empty script; malformed prediction lines are
left out, counted and reported, never fatal. Ground truth must parse: a bad line
there is an error, since skipping it would change the numbers silently.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .. import language
from ..language import LineError, Scene
from .score import Report, aggregate, score_scene

GT_FILE = "ase_scene_language.txt"


def add_arguments(parser) -> None:
    parser.add_argument("--gt", required=True, type=Path, help=f"folder of scene folders, each with {GT_FILE}")
    parser.add_argument("--pred", required=True, type=Path, help="folder of predictions: <scene>/*.txt or <scene>.txt")
    parser.add_argument("--json", action="store_true", help="print every figure as JSON instead of a table")


def find_scenes(gt_dir: Path) -> list[Path]:
    if not gt_dir.is_dir():
        raise ValueError(f"--gt {gt_dir} is not a folder")
    scenes = sorted(p for p in gt_dir.iterdir() if (p / GT_FILE).is_file())
    if not scenes:
        raise ValueError(f"no scene folders with {GT_FILE} under {gt_dir}")
    return scenes


def prediction_file(pred_dir: Path, scene: str) -> Path | None:
    """`<pred>/<scene>/*.txt` (the one there, or the one named like the ground truth), else `<pred>/<scene>.txt`."""
    folder = pred_dir / scene
    if folder.is_dir():
        texts = sorted(p for p in folder.glob("*.txt") if p.is_file())
        if len(texts) == 1:
            return texts[0]
        if (folder / GT_FILE) in texts:
            return folder / GT_FILE
        if texts:
            raise ValueError(f"{folder} holds {len(texts)} .txt files; keep one prediction per scene")
    flat = pred_dir / f"{scene}.txt"
    return flat if flat.is_file() else None


def load_ground_truth(path: Path) -> Scene:
    try:
        # The checks between lines (openings on their walls…) are for editing, not
        # scoring: the dataset's own files are scored as they are.
        return language.parse(path.read_text(encoding="utf-8"), check=False)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"ground truth {path}: {exc}") from None


def load_prediction(path: Path | None) -> tuple[Scene, list[LineError]]:
    """The prediction's good lines and the bad ones; an absent file is an empty script."""
    if path is None:
        return Scene(), []
    text = path.read_bytes().decode("utf-8", errors="replace")  # junk bytes make bad lines, not a crash
    return language.parse(text, lenient=True, check=False)


def evaluate_folders(gt_dir: Path, pred_dir: Path) -> Report:
    if not pred_dir.is_dir():
        raise ValueError(f"--pred {pred_dir} is not a folder")
    scores = []
    for folder in find_scenes(gt_dir):
        gt = load_ground_truth(folder / GT_FILE)
        path = prediction_file(pred_dir, folder.name)
        pred, errors = load_prediction(path)
        scores.append(score_scene(pred, gt, name=folder.name, malformed=errors, missing=path is None))
    return aggregate(scores)


def run(args) -> int:
    try:
        import scipy.optimize  # noqa: F401 - fail here with one line rather than mid-way
    except ImportError:
        print("error: the layout metric needs scipy (pip install scipy)", file=sys.stderr)
        return 2
    report = evaluate_folders(args.gt, args.pred)
    # A prediction no ground truth asks for is most often a naming mistake: say so.
    known = {s.name for s in report.scenes}
    strays = sorted(p.stem if p.is_file() else p.name for p in args.pred.iterdir()
                    if (p.is_dir() or p.suffix == ".txt") and (p.stem if p.is_file() else p.name) not in known)
    if strays:
        print(f"note: {len(strays)} prediction(s) with no ground-truth scene, ignored: {', '.join(strays[:5])}"
              + (" …" if len(strays) > 5 else ""), file=sys.stderr)
    if args.json:
        print(json.dumps(report.as_dict(), indent=2))
        return 0
    print(report.table())
    for score in report.scenes:
        for error in score.malformed[:5]:
            print(f"  {score.name}: {error}", file=sys.stderr)
        if len(score.malformed) > 5:
            print(f"  {score.name}: … and {len(score.malformed) - 5} more malformed lines", file=sys.stderr)
    print(report.summary_line())
    return 0
