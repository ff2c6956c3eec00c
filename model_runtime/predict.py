"""Scan in, scene script out: `predict_scan` and `python -m model_runtime predict`.

    reader → canonical frame → voxels → encoder → greedy decoding to STOP
           → post-processing → the scan's own coordinates → a script

    scene, info = predict_scan("room.ply")                  # numpy backend, shipped weights
    scene, info = predict_scan(xyz, backend="torch", weights="runs/a/weights.npz")

The numpy backend needs nothing but numpy (it is what Blender uses); the torch backend
runs the same weights through `model.network` and gives the same script.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from . import language
from .pointcloud import CloudReadError, PointCloud, cloud_extension, preprocess, read_cloud
from .pointcloud.preprocess import VOXEL_SIZE
from .pointcloud.readers import add_reader_arguments, reader_options

DEFAULT_WEIGHTS = Path(__file__).parent / "weights" / "scenescript_small.npz"
BACKENDS = ("numpy", "torch")
STAGES = ("read", "preprocess", "encoder", "decoder", "postprocess", "refine", "geometric", "hybrid")
METHODS = ("network", "geometric", "hybrid")  # see model_runtime.geometric and model_runtime.hybrid
DEFAULT_METHOD = "hybrid"  # the best of the three on average in bench_methods (README)
SCENE_POINTS = "semidense_points.csv.gz"  # the dataset's scan inside a scene folder
SCENE_SCRIPT = "ase_scene_language.txt"  # its ground truth: never a scan


class Cancelled(Exception):
    """Prediction stopped because its `progress` callback asked it to (returned False or raised this)."""


class Backend:
    """Loaded weights on one backend: `encode(voxels) → memory`, `decode(memory, max_len) → lines`."""

    def __init__(self, weights=None, backend: str = "numpy"):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, not {backend!r}")
        path = Path(weights) if weights is not None else DEFAULT_WEIGHTS
        if not path.exists():
            raise ValueError(f"no weights at {path}; train with python -m model_runtime train … or pass --weights")
        self.name, self.path = backend, path
        if backend == "numpy":
            from .runtime import NumpyModel, greedy_decode, load_weights

            self._model = NumpyModel(load_weights(path))
            self._decode = greedy_decode
            self.voxel_size, self.max_len = self._model.voxel_size, self._model.max_len
        else:
            try:
                from .model import decode as torch_decode
            except ImportError as exc:
                raise ValueError(f"the torch backend needs torch ({exc}); use --backend numpy") from None
            self._torch = torch_decode
            self._model = torch_decode.model_from_npz(path)
            self.voxel_size, self.max_len = self._model.cfg.voxel_size, self._model.cfg.max_len

    def encode(self, voxels):
        if self.name == "numpy":
            return self._model.encode(voxels.coords, voxels.feats)
        return self._torch.encode(self._model, voxels)

    def decode(self, memory, max_len: int | None = None, on_line=None):
        """`on_line(step, steps)` is called after each decoded line (an exception it raises stops decoding)."""
        if self.name == "numpy":
            return self._decode(self._model, memory, max_len, on_line)
        return self._torch.greedy_decode(self._model, *memory, max_len, on_line)


def predict_scan(path_or_cloud, *, weights=None, backend: str = "numpy", max_len: int | None = None,
                 timings: dict | None = None, up: str = "auto", progress=None,
                 reader_options: dict | None = None, refine: bool = True, method: str = DEFAULT_METHOD):
    """A scan (a file path, a PointCloud or an (N, 3) array) → (Scene in the scan's frame, info).

    `weights`: an .npz path (the shipped one when None) or a loaded `Backend` (reused
    across scans; `backend` is then ignored). `timings` (a dict) receives the seconds
    per stage; `reader_options` go to `read_cloud` (e.g. the Aria thresholds). `refine`
    fits the predicted geometry to the scan's points and scores each entity's
    confidence (`model_runtime.refine`). `method`: "network" (the network's layout),
    "geometric" (from the points alone, no weights needed: `model_runtime.geometric`)
    or "hybrid" (both, and the better supported: `model_runtime.hybrid`).
    `progress(fraction, message)`, if given, is called after each stage and each decoded line; returning False (or raising Cancelled) stops the prediction with
    Cancelled. Raises ValueError (CloudReadError for unreadable scans) with a one-line message."""
    from .model.features import voxel_input
    from .model import codec
    from .model.features import SHIFT
    from .postprocess import CleanReport, clean_scene, network_scene_to_scan
    from .refine import refine_scene

    timings = {} if timings is None else timings
    clock = time.perf_counter()

    def lap(stage: str, fraction: float, message: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timings[stage] = now - clock
        tell(fraction, message)
        clock = time.perf_counter()  # the callback's own time is not the stage's

    def tell(fraction: float, message: str) -> None:
        if progress is not None and progress(fraction, message) is False:
            raise Cancelled("cancelled")

    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, not {method!r}")
    uses_network = method != "geometric"
    tell(0.0, "loading the weights" if uses_network else "reading the scan")
    model = None
    if uses_network:
        model = weights if isinstance(weights, Backend) else Backend(weights, backend)
    clock = time.perf_counter()  # loading the weights is not the scan's time
    timings.update({stage: 0.0 for stage in STAGES})
    if isinstance(path_or_cloud, (str, Path)):
        cloud = read_cloud(path_or_cloud, **(reader_options or {}))
    elif isinstance(path_or_cloud, PointCloud):
        cloud = path_or_cloud
    else:
        cloud = np.asarray(path_or_cloud, np.float32)
    lap("read", 0.05, "read the scan")
    prepared = preprocess(cloud, voxel_size=model.voxel_size if model else VOXEL_SIZE, up=up)
    points = prepared.cloud.xyz.astype(np.float64) + SHIFT  # the network frame, where both methods work
    report, lines, steps, memory, refined, choice = CleanReport(), [], 0, None, None, None
    if uses_network:
        voxels = voxel_input(prepared.cloud.xyz, model.voxel_size)
        if len(voxels.coords) == 0:
            raise ValueError("no points within the network's frame (a storey of at most 25.6 m × 25.6 m)")
        lap("preprocess", 0.15, f"{len(voxels.coords):,} voxels")
        memory = model.encode(voxels)
        lap("encoder", 0.30, "encoded the scan")
        steps = min(max_len or model.max_len, model.max_len)
        # Decoding is most of the time: its share of the bar moves one line at a time.
        lines = model.decode(memory, steps,
                             lambda step, total: tell(0.30 + 0.6 * step / total, f"decoding: line {step}"))
        lap("decoder", 0.90, f"decoded {len(lines)} lines")
        scene, report = clean_scene(codec.lines_to_scene(lines))
        lap("postprocess", 0.91, "cleaned the scene")
        unrefined = scene
        if refine or method == "hybrid":  # the hybrid rule compares fitted scenes
            scene, refined = refine_scene(scene, points)
        lap("refine", 0.95, "fitted to the scan" if refined else "not refined")
    else:
        lap("preprocess", 0.15, f"{len(prepared.cloud):,} points")
    if method != "network":
        from . import geometric, hybrid

        found, _ = geometric.reconstruct(points)
        lap("geometric", 0.98, f"{len(found.walls)} walls from the points alone")
        if method == "geometric":
            scene = unrefined = found
        else:
            network_scene = scene
            scene, choice = hybrid.choose(network_scene, found)
            lap("hybrid", 0.99, f"took the {choice['chosen']} scene")
    up_axis = prepared.frame.up if prepared.frame is not None else "z"
    if choice is not None:  # both candidates, for comparisons (benchmarks), in the scan's frame
        choice["scenes"] = {"network": network_scene_to_scan(network_scene, CleanReport(), prepared.to_scan, up_axis),
                            "geometric": network_scene_to_scan(found, CleanReport(), prepared.to_scan, up_axis)}
    scene = network_scene_to_scan(scene, report, prepared.to_scan, up_axis)
    tell(1.0, "done")
    info = {
        "method": method, "hybrid": choice,
        "backend": model.name if model else None, "weights": str(model.path) if model else None,
        "points": len(prepared.cloud),
        "voxels": len(voxels.coords) if model else 0,
        "tokens": 0 if memory is None else int(len(memory) if model.name == "numpy" else memory[0].shape[1]),
        "lines": len(lines), "hit_length_limit": bool(steps) and len(lines) >= steps, "removed": report.as_dict(),
        "refined": refined.as_dict() if refined is not None else None,
        # the network's own geometry, for comparisons (benchmarks): the scene before refinement
        "unrefined": network_scene_to_scan(unrefined, CleanReport(), prepared.to_scan, up_axis),
        "warnings": list(prepared.warnings) + report.notes, "timings": dict(timings),
    }
    if info["hit_length_limit"]:
        info["warnings"].append(f"decoding stopped at the length limit ({steps} steps) without STOP")
    return scene, info


# ---------------------------------------------------------------------------------
# Command line


def add_arguments(parser) -> None:
    parser.add_argument("scans", nargs="+", type=Path,
                        help="scan files, folders of scans, or scene folders (with semidense_points.csv.gz)")
    parser.add_argument("-o", "--out", required=True, type=Path,
                        help="output folder (one <scan>.txt each); a .txt name for a single scan")
    parser.add_argument("--backend", choices=BACKENDS, default="numpy")
    parser.add_argument("--weights", type=Path, default=None, help=f"an .npz of weights (default {DEFAULT_WEIGHTS})")
    parser.add_argument("--max-len", type=int, default=None, help="most decoder steps (default: the model's)")
    parser.add_argument("--up", default="auto", help="the scan's up axis: auto (the format's own where it defines one — Aria, LAS: z — else guessed "
                        "from the extents), z, y, x, -z, -y, -x")
    parser.add_argument("--method", choices=METHODS, default=DEFAULT_METHOD,
                        help=f"network, geometric (from the points alone, no weights) or hybrid (default {DEFAULT_METHOD})")
    parser.add_argument("--no-refine", dest="refine", action="store_false",
                        help="write the network's geometry as it is, not fitted to the scan's points")
    add_reader_arguments(parser)


def find_scans(paths: list[Path]) -> list[tuple[Path, str]]:
    """(scan file, output name) for every scan named or inside the folders named."""
    found: list[tuple[Path, str]] = []

    def add(path: Path) -> None:
        name = path.parent.name if path.name == SCENE_POINTS else path.name[: -len(cloud_extension(path) or "")]
        found.append((path, name))

    for path in paths:
        if not path.is_dir():
            add(path)  # a missing or unreadable file is reported when it is read
        elif (path / SCENE_POINTS).is_file():
            add(path / SCENE_POINTS)
        else:
            for child in sorted(path.iterdir()):
                if child.is_file() and cloud_extension(child) and child.name != SCENE_SCRIPT:
                    add(child)
                elif child.is_dir() and (child / SCENE_POINTS).is_file():
                    add(child / SCENE_POINTS)
    names: dict[str, int] = {}
    unique = []
    for path, name in found:  # two scans of one name must not overwrite each other's script
        names[name] = names.get(name, 0) + 1
        unique.append((path, name if names[name] == 1 else f"{name}_{names[name]}"))
    return unique


def _format_timings(timings: dict) -> str:
    return ", ".join(f"{stage} {timings.get(stage, 0.0):.2f}" for stage in STAGES) + \
        f" | total {sum(timings.get(s, 0.0) for s in STAGES):.2f} s"


def run(args) -> int:
    scans = find_scans(args.scans)
    if not scans:
        print("error: no scans found in " + ", ".join(map(str, args.scans)), file=sys.stderr)
        return 1
    if args.max_len is not None and args.max_len < 1:
        print(f"error: --max-len must be at least 1, got {args.max_len}", file=sys.stderr)
        return 2
    single_file = len(scans) == 1 and args.out.suffix == ".txt"
    try:
        started = time.perf_counter()
        backend = None
        if args.method != "geometric":  # the geometric method needs no weights
            backend = Backend(args.weights, args.backend)
            print(f"weights {backend.path} on {backend.name} ({time.perf_counter() - started:.2f} s to load)")
        (args.out.parent if single_file else args.out).mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    failed = 0
    for path, name in scans:
        try:
            scene, info = predict_scan(path, weights=backend, max_len=args.max_len, up=args.up,
                                       reader_options=reader_options(args), refine=args.refine, method=args.method)
            target = args.out if single_file else args.out / f"{name}.txt"
            target.write_text(language.format(scene), encoding="utf-8")
        except (OSError, ValueError, MemoryError) as exc:  # CloudReadError is a ValueError
            failed += 1
            message = str(exc) if isinstance(exc, CloudReadError) else f"{path}: {exc}"
            print(f"error: {message}", file=sys.stderr)
            continue
        print(f"{path} → {target}: {len(scene.walls)} walls, {len(scene.doors)} doors, "
              f"{len(scene.windows)} windows | {_format_timings(info['timings'])}")
        if info["hybrid"]:
            support = info["hybrid"]["support"]
            print(f"  hybrid: took the {info['hybrid']['chosen']} scene (support network {support['network']:.1f}, "
                  f"geometric {support['geometric']:.1f})")
        for warning in info["warnings"]:
            print(f"  note: {warning}")
    print(f"{len(scans) - failed} of {len(scans)} scans reconstructed" + (f", {failed} failed" if failed else ""))
    return 1 if failed else 0
