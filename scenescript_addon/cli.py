"""Headless use: `blender -c scenescript build room.txt -o room.glb`, and
`blender -c scenescript reconstruct scan.ply -o room.glb [--method network|geometric|hybrid]`
(the network, the points alone or both write the script).

The same handler serves `python -m scenescript_addon build …` (the bpy module), so
both take the same arguments and give the same exit codes:
0 success; 1 the user's input or output is wrong (one line on stderr says why);
2 bad command-line usage; 3 an internal error (a bug: one line too, no traceback).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import importlib.util
import math
import subprocess
import sys
import time
from pathlib import Path

import bpy
from mathutils import Vector

from model_runtime import language, predict
from model_runtime.pointcloud.readers import add_reader_arguments, reader_flags, reader_options

from . import build, export
from .reconstruct import fit_summary, method_summary, no_walls_reason, uses_weights

COMMAND_ID = "scenescript"
PREVIEW_SIZE = (800, 600)
MAX_SCRIPT_BYTES = 64 * 2**20  # far beyond any room (the Build operator's limit too)

_cli_handle = None


class UserError(Exception):
    """Something the user can fix; the message is the one line they see."""


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (and an exit code we return, not raise)."""

    def error(self, message):
        raise _UsageError(f"{self.prog}: {message} (see --help)")


class _UsageError(Exception):
    pass


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=COMMAND_ID, description="SceneScript rooms without the user interface.")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    commands.required = True
    build_command = commands.add_parser(
        "build", help="build a scene script into a room and write it out",
        description="Build SCRIPT into a room and write it to OUT; the type follows OUT's extension "
                    f"({', '.join(_output_extensions())}). The script (.txt) and its entities (.json) "
                    "are written beside it.")
    build_command.add_argument("script", metavar="SCRIPT", help="the scene script (.txt)")
    build_command.add_argument("-o", "--output", metavar="OUT", required=True, help="the file to write")
    _add_room_arguments(build_command)
    build_command.add_argument("--skip-bad-lines", action="store_true",
                       help="leave out bad lines (reported on stderr) instead of failing")
    reconstruct_command = commands.add_parser(
        "reconstruct", help="reconstruct scans into rooms (the network, the points alone or both) and write them out",
        description="Reconstruct SCAN (--method: the network, the points alone, or both), build its script "
                    "into a room and write it to OUT "
                    f"({', '.join(_output_extensions())}), with the script (.txt) and entities (.json) beside it. "
                    "Several scans or a folder: OUT is a folder, and each scan gets <name>.<format> there.")
    reconstruct_command.add_argument("scans", metavar="SCAN", nargs="+",
                                     help="scan files, folders of scans, or scene folders (semidense_points.csv.gz)")
    reconstruct_command.add_argument("-o", "--output", metavar="OUT", required=True,
                                     help="the file to write (one scan), or the folder (several)")
    reconstruct_command.add_argument("--script-out", metavar="TXT", help="also write the script here (one scan)")
    _add_room_arguments(reconstruct_command)
    reconstruct_command.add_argument("--format", default=".glb", metavar="EXT",
                                     help="file type for each scan when OUT is a folder (default: .glb)")
    reconstruct_command.add_argument("--method", choices=predict.METHODS, default=predict.DEFAULT_METHOD,
                                     help="network (default): the trained network's layout, fitted to the scan; "
                                          "geometric: from the points alone, no weights needed; "
                                          "hybrid: both, the one the scan supports better")
    reconstruct_command.add_argument("--backend", choices=predict.BACKENDS, default="numpy",
                                     help="the network's implementation (default: numpy)")
    reconstruct_command.add_argument("--weights", metavar="W.npz",
                                     help=f"trained weights (default: {predict.DEFAULT_WEIGHTS.name}, shipped)")
    reconstruct_command.add_argument("--up", default="auto", help="the scans' up axis: auto (the format's own where it "
                                     "defines one — Aria, LAS: z — else guessed from the extents), z, y, x, -z, -y, -x")
    reconstruct_command.add_argument("--no-refine", dest="refine", action="store_false",
                                     help="keep the network's geometry as it is, not fitted to the scan's points")
    add_reader_arguments(reconstruct_command)
    reconstruct_command.add_argument("--jobs", type=_at_least_one, default=1, metavar="N",
                                     help="reconstruct N scans at once, each in its own process (default: 1)")
    return parser


def _add_room_arguments(command) -> None:
    """The options every command that builds a room takes."""
    command.add_argument("--thickness", type=float, default=0.10, metavar="T",
                         help="wall thickness in metres (default: 0.10)")
    command.add_argument("--ceiling", action="store_true", help="give each room a ceiling too")
    command.add_argument("--preview", metavar="PNG", help="also render a picture of the room (Workbench)")


def _at_least_one(value: str) -> int:
    try:
        number = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid number: {value!r}") from None
    if number < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {number}")
    return number


def _output_extensions():
    return list(export.FORMAT_OF_EXTENSION)


def main(argv: list[str]) -> int:
    """The command's handler: parse `argv`, run, return the exit code (never raises)."""
    try:
        args = build_parser().parse_args(list(argv))
    except _UsageError as exc:
        print(exc, file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help: argparse has printed it
        return exc.code if isinstance(exc.code, int) else 0
    try:
        if args.command == "build":
            run_build(args)
        elif args.command == "reconstruct":
            return run_reconstruct(args)
    except UserError as exc:
        print(f"{COMMAND_ID}: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - a bug must still be one line, not a traceback
        print(f"{COMMAND_ID}: internal error: {type(exc).__name__}: {exc}".splitlines()[0], file=sys.stderr)
        return 3
    return 0


# ---------------------------------------------------------------------------------
# build


def read_script(path: Path, *, lenient: bool) -> language.Scene:
    try:
        if path.is_file() and path.stat().st_size > MAX_SCRIPT_BYTES:
            raise UserError(f"{path}: {path.stat().st_size // 2**20} MiB is too large for a scene script")
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise UserError(f"{path}: is a folder, not a script") from None
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text file (not UTF-8)") from None
    except OSError as exc:
        raise UserError(f"{path}: {exc.strerror or exc}") from None
    if lenient:
        scene, errors = language.parse(text, lenient=True)
        for error in errors:
            print(f"{COMMAND_ID}: {path.name}: skipped {error}", file=sys.stderr)
    else:
        try:
            scene = language.parse(text)
        except language.ScriptError as exc:
            raise UserError(f"{path.name}: {exc}") from None
    if len(scene) == 0:
        raise UserError(f"{path.name}: the script has no entities")
    return scene


def check_output(path: Path, what: str, allowed: list[str], made_folders: list[Path] | None = None) -> Path:
    """The output path, resolved; its missing parent folders are made (and listed in
    `made_folders`, so that a failed run can remove them again)."""
    path = path.expanduser().resolve()
    if path.suffix.lower() not in allowed:
        shown = f"file type '{path.suffix}'" if path.suffix else "a file name without an extension"
        raise UserError(f"{what} {path.name}: cannot write {shown}, use one of {', '.join(allowed)}")
    made = make_folders(path.parent)
    if made_folders is not None:
        made_folders.extend(made)
    try:
        export.check_writable(path)
    except ValueError as exc:
        remove_folders(made)
        raise UserError(str(exc)) from None
    return path


def make_folders(folder: Path) -> list[Path]:
    """Make `folder` and any missing parents; returns those made, outermost first.
    A file in the way or a folder that cannot be made is a UserError."""
    missing = []
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    if not folder.is_dir():
        if not missing:  # the output's own folder is a file: check_writable says so
            return []
        raise UserError(f"cannot make the folder {missing[-1]}: {folder} is not a folder")
    made = []
    for new in reversed(missing):
        try:
            new.mkdir()
        except OSError as exc:
            remove_folders(made)
            raise UserError(f"cannot make the folder {new}: {exc.strerror or exc}") from None
        made.append(new)
    return made


def remove_folders(folders: list[Path]) -> None:
    """Remove folders this run made, innermost first, where they are still empty."""
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except OSError:
            pass  # not empty (or gone): leave it


def run_build(args) -> None:
    """Build and write; folders made for the outputs are removed again if it fails."""
    made_folders: list[Path] = []
    try:
        _run_build(args, made_folders)
    except BaseException:
        remove_folders(made_folders)
        raise


def _run_build(args, made_folders: list[Path]) -> None:
    script = Path(args.script).expanduser()
    output = check_output(Path(args.output), "output", _output_extensions(), made_folders)
    preview = check_output(Path(args.preview), "preview", [".png"], made_folders) if args.preview else None
    if not (math.isfinite(args.thickness) and 0.005 <= args.thickness <= 1.0):
        raise UserError(f"--thickness must be between 0.005 and 1 m, got {args.thickness}")
    scene = read_script(script, lenient=args.skip_bad_lines)
    script_text = language.format(scene)
    # The script goes beside the output as <stem>.txt: never let that replace the
    # user's own file with something else (a lenient parse drops lines, say).
    beside = output.with_name(output.stem + ".txt")
    if beside == script.resolve() and script.read_text(encoding="utf-8") != script_text:
        raise UserError(f"writing {output.name} would overwrite {script.name} with a different script: "
                        "choose another output name")

    written = write_room(scene, name=script.stem or "Room", source=script.name, output=output, preview=preview,
                         thickness=args.thickness, ceiling=args.ceiling, script_text=script_text)
    for path in written:
        print(path)


def write_room(scene: language.Scene, *, name: str, source: str, output: Path, preview: Path | None,
               thickness: float, ceiling: bool, script_text: str, add_extras=None) -> list[str]:
    """In a fresh empty file: the script as the Text '<name>.txt', the room built from
    `scene`, written to `output` (+ .txt, .json) and, if asked, the preview picture.
    `add_extras(context)` may add objects first (they are saved in a .blend, never
    exported or rendered). Returns the written files; UserError names `source` on failure."""
    # Start from an empty file: `blender -c` opens the startup file (cube, camera, light).
    bpy.ops.wm.read_homefile(use_empty=True)
    context = bpy.context
    extras = add_extras(context) if add_extras is not None else []
    for obj in extras:
        obj.hide_render = True  # the preview shows the room
    text = bpy.data.texts.new(f"{name}.txt")
    text.from_string(script_text)
    _set_scene_settings(context.scene, text=text, thickness=thickness, ceiling=ceiling)
    try:
        collection = build.build_room(context, scene, name=name, thickness=thickness,
                                      ceiling=ceiling, text_name=text.name)
    except (ValueError, RuntimeError) as exc:
        raise UserError(f"{source}: cannot build the room: {exc}") from None
    try:
        written = export.export_room(context, collection, output, script_text=script_text)
    except (ValueError, RuntimeError, OSError) as exc:
        raise UserError(str(exc)) from None
    if preview is not None:
        render_preview(context, collection, preview)
        written.append(str(preview))
    return written


def _set_scene_settings(scene, *, text, thickness: float, ceiling: bool) -> None:
    """Record the build's settings on the scene, so that a saved .blend rebuilds the same way."""
    settings = scene.scenescript
    settings.text, settings.thickness, settings.ceiling = text, thickness, ceiling


# ---------------------------------------------------------------------------------
# reconstruct


def run_reconstruct(args) -> int:
    """One scan → OUT is a file; several scans or a folder → OUT is a folder with
    <name>.<format> per scan, going on past bad scans, a summary at the end."""
    if not (math.isfinite(args.thickness) and 0.005 <= args.thickness <= 1.0):
        raise UserError(f"--thickness must be between 0.005 and 1 m, got {args.thickness}")
    paths = [Path(scan).expanduser() for scan in args.scans]
    if len(paths) == 1 and not paths[0].is_dir():
        scan, name = predict.find_scans(paths)[0]
        made_folders: list[Path] = []
        try:
            reconstruct_one(args, scan, name, Path(args.output), made_folders)
        except BaseException:
            remove_folders(made_folders)
            raise
        return 0
    if args.script_out or args.preview:
        raise UserError("--script-out and --preview name one file: use them with a single scan "
                        "(each scan's script is written beside its output anyway)")
    return reconstruct_many(args, paths)


def reconstruct_one(args, scan: Path, name: str, output: Path, made_folders: list[Path], backend=None) -> None:
    """Reconstruct one scan and write its room, script and (if asked) preview; prints the
    written files and the timings. `backend`: a loaded predict.Backend to reuse."""
    from model_runtime.pointcloud import read_cloud

    from . import io_pointcloud

    output = check_output(output, "output", _output_extensions(), made_folders)
    preview = check_output(Path(args.preview), "preview", [".png"], made_folders) if args.preview else None
    script_out = check_output(Path(args.script_out), "--script-out", [".txt"], made_folders) \
        if args.script_out else None
    written_paths = {output, export.beside(output, ".txt"), export.beside(output, ".json"), preview, script_out}
    if scan.resolve() in written_paths:
        raise UserError(f"{scan.name}: the outputs would overwrite the scan itself: choose another output name")

    timings: dict = {}
    started = time.perf_counter()
    if uses_weights(args.method):  # the geometric method never loads them: no weights file needed
        backend = backend or load_backend(args)
    load_s = time.perf_counter() - started
    try:
        started = time.perf_counter()
        cloud = read_cloud(scan, **reader_options(args))
        read_s = time.perf_counter() - started
        scene, info = predict.predict_scan(cloud, weights=backend, up=args.up, timings=timings, refine=args.refine,
                                           method=args.method)
    except predict.CloudReadError as exc:  # names the file already
        raise UserError(str(exc)) from None
    except (ValueError, OSError, MemoryError) as exc:
        raise UserError(f"{scan.name}: {getattr(exc, 'strerror', None) or exc}") from None
    timings["read"] = read_s  # the cloud was read here (it also goes into the .blend)
    if not scene.walls:
        raise UserError(f"{scan.name}: {no_walls_reason(info)}")
    script_text = language.format(scene)
    started = time.perf_counter()
    written = write_room(scene, name=name, source=scan.name, output=output, preview=preview,
                         thickness=args.thickness, ceiling=args.ceiling, script_text=script_text,
                         add_extras=lambda context: [io_pointcloud.cloud_object(context, cloud, f"{name} scan", 0.01)])
    write_s = time.perf_counter() - started
    if script_out is not None and script_out != export.beside(output, ".txt"):
        script_out.write_text(script_text, encoding="utf-8")
        written.append(str(script_out))
    for path in written:
        print(path)
    for warning in info["warnings"]:
        print(f"  note: {warning}")
    print(f"{scan} → {output.name}: {method_summary(info).lower()}: {len(scene.walls)} walls, "
          f"{len(scene.doors)} doors, {len(scene.windows)} windows ({fit_summary(info)})")
    if info["hybrid"]:
        support = info["hybrid"]["support"]
        print(f"  hybrid: support network {support['network']:.1f}, geometric {support['geometric']:.1f}")
    weights = f"weights {load_s:.2f} s, " if backend is not None else ""
    print(f"timings: {predict._format_timings(timings)} | {weights}build + write {write_s:.2f} s")


def load_backend(args) -> predict.Backend:
    try:
        return predict.Backend(args.weights, args.backend)
    except ValueError as exc:  # no weights, bad weights, no torch: not the scan's fault
        raise UserError(str(exc)) from None


def reconstruct_many(args, paths: list[Path]) -> int:
    scans = predict.find_scans(paths)
    if not scans:
        raise UserError("no scans found in " + ", ".join(map(str, paths)))
    extension = args.format if args.format.startswith(".") else f".{args.format}"
    if extension.lower() not in _output_extensions():
        raise UserError(f"--format {args.format}: use one of {', '.join(_output_extensions())}")
    folder = Path(args.output).expanduser().resolve()
    if folder.suffix.lower() in _output_extensions():
        raise UserError(f"{folder.name}: with several scans OUT is a folder (each scan gets <name>{extension})")
    made = make_folders(folder)
    if not folder.is_dir():
        raise UserError(f"{folder}: is not a folder")
    targets = [(scan, name, folder / f"{name}{extension}") for scan, name in scans]
    command = _own_command()
    if args.jobs > 1 and len(targets) > 1 and command is not None:
        failures = _reconstruct_in_processes(args, targets, command)
    else:
        failures = _reconstruct_here(args, targets)
    done = len(targets) - len(failures)
    if not done:
        remove_folders(made)  # nothing was written: leave no empty folder behind
    print(f"{done} ok, {len(failures)} failed" + (":" if failures else ""))
    for scan, reason in failures:
        print(f"  {reason}" if scan.name in reason else f"  {scan}: {reason}")
    return 1 if failures else 0


def _reconstruct_here(args, targets) -> list[tuple[Path, str]]:
    """One scan after another in this process (the weights loaded once, if the method uses them)."""
    backend = load_backend(args) if uses_weights(args.method) else None  # a failure: no scan could be done
    failures = []
    for scan, name, output in targets:
        try:
            reconstruct_one(args, scan, name, output, [], backend=backend)
        except UserError as exc:
            print(f"{COMMAND_ID}: {exc}", file=sys.stderr)
            failures.append((scan, str(exc)))
        except Exception as exc:  # noqa: BLE001 - one scan's bug must not stop the others
            reason = f"internal error: {type(exc).__name__}: {exc}".splitlines()[0]
            print(f"{COMMAND_ID}: {scan.name}: {reason}", file=sys.stderr)
            failures.append((scan, reason))
    return failures


def _own_command() -> list[str] | None:
    """How to start this same command afresh: Blender's `-c scenescript`, or the bpy module's
    `python -m scenescript_addon`; None if neither can be started (then scans run here)."""
    if bpy.app.binary_path:  # inside Blender
        return [bpy.app.binary_path, "--command", COMMAND_ID]
    if importlib.util.find_spec("scenescript_addon") is not None:
        return [sys.executable, "-m", "scenescript_addon"]
    return None


def _reconstruct_in_processes(args, targets, command: list[str]) -> list[tuple[Path, str]]:
    """Each scan in its own process (a fresh Blender each), at most --jobs at once."""
    options = ["--method", args.method, "--backend", args.backend, "--up", args.up,
               "--thickness", repr(args.thickness), *reader_flags(args)]
    if args.ceiling:
        options.append("--ceiling")
    if not args.refine:
        options.append("--no-refine")
    if args.weights:
        options += ["--weights", str(Path(args.weights).expanduser().resolve())]

    def one(target):
        scan, _, output = target
        done = subprocess.run([*command, "reconstruct", str(scan.resolve()), "-o", str(output), *options],
                              capture_output=True, text=True)
        return target, done

    failures = []
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for (scan, _, output), done in pool.map(one, targets):
            if done.returncode == 0:  # pass on its report, not Blender's exporter chatter
                ours = (str(output.parent), str(scan.resolve()), "  note:", "  hybrid:", "timings:")
                print("\n".join(line for line in done.stdout.splitlines() if line.startswith(ours)))
                continue
            ours = [line for line in done.stderr.splitlines() if line.startswith(COMMAND_ID + ":")]
            others = [line for line in done.stderr.splitlines() if line.strip()]
            reason = (ours or others or [f"exit status {done.returncode}"])[-1]
            reason = reason.removeprefix(COMMAND_ID + ":").strip()
            print(f"{COMMAND_ID}: {reason}", file=sys.stderr)
            failures.append((scan, reason))
    return failures


# ---------------------------------------------------------------------------------
# --preview


def room_bounds(objects) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """World-space (min, max) corners of the objects' bounding boxes."""
    corners = [obj.matrix_world @ Vector(c) for obj in objects for c in obj.bound_box]
    lo = tuple(min(c[i] for c in corners) for i in range(3))
    hi = tuple(max(c[i] for c in corners) for i in range(3))
    return lo, hi


def place_camera(camera_obj, lo, hi, aspect: float) -> None:
    """A 3/4 view from above (from the south-west, 45° down) that fits the bounds."""
    centre = Vector([(a + b) / 2 for a, b in zip(lo, hi)])
    radius = max((Vector(hi) - Vector(lo)).length / 2, 0.5)
    data = camera_obj.data
    data.lens, data.sensor_width, data.sensor_fit = 35.0, 36.0, "AUTO"
    half_fov = math.atan(data.sensor_width / 2 / data.lens)  # along the longer side
    if aspect > 1:  # the shorter, vertical side limits the fit
        half_fov = math.atan(math.tan(half_fov) / aspect)
    distance = radius / math.sin(half_fov) * 1.02
    direction = Vector((-1.0, -1.0, 1.4)).normalized()
    camera_obj.location = centre + direction * distance
    camera_obj.rotation_euler = (-direction).to_track_quat("-Z", "Y").to_euler()
    data.clip_start, data.clip_end = 0.05, distance + 4 * radius


def render_preview(context, collection, path: Path) -> None:
    """Render the room with Workbench to a PNG (ceilings hidden so the rooms show)."""
    scene = context.scene
    objects = [o for o in export.exported_objects(collection) if o.type == "MESH"]
    if not objects:
        raise UserError("nothing to render in the preview")
    camera = bpy.data.objects.new("SceneScript Preview Camera", bpy.data.cameras.new("SceneScript Preview Camera"))
    scene.collection.objects.link(camera)
    width, height = PREVIEW_SIZE
    place_camera(camera, *room_bounds(objects), aspect=width / height)

    ceilings = [o for o in objects if o.scenescript.kind == "CEILING" and not o.hide_render]
    render = scene.render
    saved = (scene.camera, render.engine, render.filepath)
    try:
        for obj in ceilings:
            obj.hide_render = True
        scene.camera = camera
        render.engine = "BLENDER_WORKBENCH"
        render.resolution_x, render.resolution_y, render.resolution_percentage = width, height, 100
        render.image_settings.file_format = "PNG"
        render.filepath = str(path)
        shading = scene.display.shading
        # Studio lighting fixed in the world (not to the camera) on flat-shaded walls:
        # each face one even tone, told apart by the way it faces, and no wall facing the
        # camera left in the dark. Cavity shading would smudge every edge and corner.
        shading.light, shading.color_type = "STUDIO", "MATERIAL"
        shading.studio_light, shading.use_world_space_lighting = "studio.sl", True
        shading.show_cavity = False
        bpy.ops.render.render(write_still=True)
    except RuntimeError as exc:
        raise UserError(f"cannot render the preview: {str(exc).strip().splitlines()[-1]}") from None
    finally:
        for obj in ceilings:
            obj.hide_render = False
        scene.camera, render.engine, render.filepath = saved
        camera_data = camera.data
        bpy.data.objects.remove(camera)
        bpy.data.cameras.remove(camera_data)
    if not path.is_file():
        raise UserError(f"the preview renderer wrote no {path}")


# ---------------------------------------------------------------------------------


def register():
    global _cli_handle
    _cli_handle = bpy.utils.register_cli_command(COMMAND_ID, main)


def unregister():
    global _cli_handle
    if _cli_handle is not None:
        bpy.utils.unregister_cli_command(_cli_handle)
        _cli_handle = None
