"""Reconstruct: the selected point cloud → a scene script → a built room; and
Refine Selected: walls and openings an artist dragged near the points, snapped to them.

The Method chooses who writes the script: the network, the geometry of the points
alone (no weights needed), or both with the better supported scene taken (hybrid).

Inference is model_runtime.predict's. What lives here is how Blender waits for it
without freezing: the cloud's vertices are copied in the main thread (bpy is not
thread-safe), `predict_scan` runs on that copy in a worker thread, and a modal
operator polls the worker's queue on a window-manager timer — progress bar, a status
line with the stage, Esc to cancel. Back in the main thread the script goes into a
Text datablock and build.build_room builds it: one undo step, or on any failure an
error in the status bar and the scene as it was.

Without a window (background mode, the bpy module, tests) the same job runs
synchronously: `execute` always does that, `invoke` when there is no event loop.

Fitting is model_runtime.refine's: Reconstruct asks predict_scan for it (the Refine
toggle), Refine Selected calls refine_scene on the room as it reads back now.
"""

from __future__ import annotations

import importlib.util
import queue
import threading
from pathlib import Path

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, PointerProperty, StringProperty
from bpy.types import Operator, PropertyGroup

from model_runtime import language, predict
from model_runtime.refine import RefineOptions, refine_scene

from . import build, io_pointcloud, preferences, readback

TIMER_SECONDS = 0.1
MAX_REPORTED_WARNINGS = 5


# ---------------------------------------------------------------------------------
# Settings: the method, the backend and the weights (stored with the scene, shown in the panel)


def _backend_items(self, context):
    global _HAS_TORCH
    if _HAS_TORCH is None:  # looked up once (a search of sys.path), not on every redraw
        _HAS_TORCH = importlib.util.find_spec("torch") is not None
    return _BACKEND_ITEMS if _HAS_TORCH else _BACKEND_ITEMS[:1]


_HAS_TORCH = None


# Kept at module level: Blender needs the strings of dynamic enum items to stay alive.
_BACKEND_ITEMS = [
    ("numpy", "numpy", "The portable forward pass: needs nothing but numpy"),
    ("torch", "torch", "The same network through PyTorch (installed in Blender's Python)"),
]


# The identifiers are predict.METHODS, passed on as they are.
METHOD_ITEMS = [
    ("network", "Network", "The trained network's layout, fitted to the scan"),
    ("geometric", "Geometric", "Walls, rooms and openings from the points alone, no network"),
    ("hybrid", "Hybrid", "Both; the one the scan supports better"),
]


# The identifiers are predict_scan's `up` values, passed on as they are.
UP_ITEMS = [
    ("auto", "Up: Auto", "The file's own up axis where its format defines one (Aria, LAS: z), "
                         "else the axis whose extent a storey can have"),
    ("z", "Up: Z", "The cloud's z (as it stands in the scene) points up"),
    ("y", "Up: Y", "The cloud's y points up (a y-up export not turned on import)"),
    ("x", "Up: X", "The cloud's x points up"),
    ("-z", "Up: −Z", "The cloud is upside down: its −z points up"),
    ("-y", "Up: −Y", "The cloud's −y points up"),
    ("-x", "Up: −X", "The cloud's −x points up"),
]


class SCENESCRIPT_PG_reconstruct(PropertyGroup):
    method: EnumProperty(name="Method", items=METHOD_ITEMS, default=predict.DEFAULT_METHOD,
                         description="Who writes the scene script: the network, the points alone, or both")
    backend: EnumProperty(name="Backend", items=_backend_items,
                          description="Which implementation of the network runs the scan")
    weights: StringProperty(name="Weights", subtype="FILE_PATH", default="",
                            description="An .npz of trained weights; empty: the add-on's preference, "
                                        "else the weights shipped with the add-on")
    up: EnumProperty(name="Up", items=UP_ITEMS, default="auto",
                     description="Which axis of the cloud points up, for the floor, ceiling and walls")
    refine: BoolProperty(name="Refine", default=True,
                         description="Fit the network's walls, doors and windows to the scan's points "
                                     "and score each one's confidence (Network only: Geometric is made from "
                                     "the points, Hybrid always fits both scenes to compare them)")


def uses_weights(method: str) -> bool:
    """Whether the method runs the network (the geometric one reads the points alone)."""
    return method != "geometric"


def refine_applies(method: str) -> bool:
    """Whether the Refine toggle changes the result: predict_scan always fits both of
    hybrid's scenes (its rule compares fitted scenes) and never the geometric one."""
    return method == "network"


def weights_path(context) -> Path:
    """The weights to use: the scene's choice, else the preference (if it has one), else the shipped ones."""
    chosen = context.scene.scenescript_reconstruct.weights
    if chosen:
        return Path(bpy.path.abspath(chosen))
    preferred = getattr(preferences.get(context), "weights_path", "")
    return Path(bpy.path.abspath(preferred)) if preferred else predict.DEFAULT_WEIGHTS


def backend_name(context) -> str:
    # An enum whose items depend on torch reads as '' when the stored item is gone.
    return context.scene.scenescript_reconstruct.backend or "numpy"


# ---------------------------------------------------------------------------------
# The cloud


def is_cloud(obj) -> bool:
    """A mesh object with vertices that is not part of a built room."""
    return (obj is not None and obj.type == "MESH" and len(obj.data.vertices) > 0
            and obj.scenescript.kind == "NONE")


def find_cloud(context):
    """The active object if it is a cloud, else the scene's point cloud."""
    for obj in (context.active_object, context.scene.scenescript.point_cloud):
        if is_cloud(obj):
            return obj
    return None


def cloud_up(obj, choice: str = "auto") -> str:
    """The up axis to reconstruct with: the artist's `choice` where they made one; else the
    one the file's format defines (recorded on the object at import), while the object
    still stands as imported (its z still points up); else "auto", estimated from the points."""
    if choice != "auto":
        return choice
    up = obj.get(io_pointcloud.UP_PROPERTY)
    z_column = np.array(obj.matrix_world, np.float64)[:3, 2]
    upright = z_column[2] > 0 and np.linalg.norm(z_column[:2]) < 1e-3 * np.linalg.norm(z_column)
    return str(up) if up == "z" and upright else "auto"


def cloud_points(obj) -> np.ndarray:
    """(N, 3) float32 world-space positions of the object's vertices (its transform applied)."""
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    mesh = obj.data
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    matrix = np.array(obj.matrix_world, np.float64)
    return (co.reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]).astype(np.float32)


# ---------------------------------------------------------------------------------
# The job: predict_scan on a copy of the points, in a worker thread or right here


_loaded: dict = {}  # (path, mtime, backend) → predict.Backend: weights load once, not per run
_loading = threading.Lock()


def load_backend(path: Path, backend: str) -> predict.Backend:
    try:
        key = (str(path), path.stat().st_mtime_ns, backend)
    except OSError:
        key = None  # missing: Backend says so in its own words
    with _loading:
        if key is None or key not in _loaded:
            loaded = predict.Backend(path, backend)
            _loaded.clear()
            _loaded[key] = loaded
        return _loaded[key]


def one_line(exc: BaseException) -> str:
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[0] if lines else type(exc).__name__


class Job:
    """One reconstruction. Its messages, in order, on `messages`:
    ("progress", (fraction, text)) any number of times, then exactly one of
    ("done", (scene, info)), ("error", one-line reason) or ("cancelled", None)."""

    def __init__(self, points: np.ndarray, *, name: str, weights: Path, backend: str, refine: bool = True,
                 method: str = predict.DEFAULT_METHOD, up: str = "auto"):
        self.points, self.name, self.weights, self.backend = points, name, Path(weights), backend
        self.refine, self.method, self.up = refine, method, up
        self.messages: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Run in a worker thread; read `messages` (or `take()`) for the outcome."""
        self._thread = threading.Thread(target=self.run, name=f"SceneScript reconstruct {self.name}", daemon=True)
        self._thread.start()

    def cancel(self) -> None:
        """Ask the job to stop: it does at its next progress step (each stage, each decoded line)."""
        self._stop.set()

    def run(self) -> None:
        """The whole job in the calling thread; never raises."""
        try:
            model = None  # the geometric method never loads weights: a missing file must not stop it
            if uses_weights(self.method):
                self.progress(0.0, "loading the weights")
                model = load_backend(self.weights, self.backend)
            scene, info = predict.predict_scan(self.points, weights=model, progress=self.progress,
                                               refine=self.refine, method=self.method, up=self.up)
        except predict.Cancelled:
            self.messages.put(("cancelled", None))
        except (ValueError, OSError, MemoryError) as exc:  # weights or scan the network cannot use
            self.messages.put(("error", one_line(exc)))
        except Exception as exc:  # noqa: BLE001 - a bug is still one line in the status bar
            self.messages.put(("error", f"internal error: {type(exc).__name__}: {one_line(exc)}"))
        else:
            self.messages.put(("done", (scene, info)))

    def take(self) -> list:
        """The messages that have arrived since the last call (never waits)."""
        taken = []
        while True:
            try:
                taken.append(self.messages.get_nowait())
            except queue.Empty:
                return taken

    def progress(self, fraction: float, text: str) -> bool:
        """predict_scan's callback (worker thread): pass the step on, or stop if cancelled."""
        if self._stop.is_set():
            raise predict.Cancelled("cancelled")
        self.messages.put(("progress", (fraction, text)))
        return True


def outcome(messages: list):
    """The final (kind, value) among a job's messages, or None while it still runs."""
    finals = [m for m in messages if m[0] != "progress"]
    return finals[-1] if finals else None


# ---------------------------------------------------------------------------------
# Back in the main thread: the script and the room


def apply_scene(context, scene: language.Scene, *, name: str):
    """Write `scene` into the Text '<name>.txt' and build it with the scene's settings;
    the Text becomes the scene's script. Returns (collection, text). On failure the
    Text is as it was (or gone, if this made it) and build_room has left nothing."""
    settings = context.scene.scenescript
    return write_and_build(context, scene, text_name=f"{name}.txt", thickness=settings.thickness,
                           ceiling=settings.ceiling, solver=settings.solver)


def write_and_build(context, scene: language.Scene, *, text_name: str, room_name: str | None = None,
                    thickness: float, ceiling: bool, solver: str):
    """Write `scene` into the Text `text_name` (made if missing) and build it into the
    room `room_name` (default: the Text's, build.room_name_for); the Text becomes the
    scene's script. Returns (collection, text); on failure the Text is as it was (or
    gone, if this made it) and build_room has left nothing."""
    text = bpy.data.texts.get(text_name)
    previous = text.as_string() if text is not None else None
    if text is None:
        text = bpy.data.texts.new(text_name)
    try:
        text.from_string(language.format(scene))
        collection = build.build_room(context, scene, name=room_name or build.room_name_for(text),
                                      thickness=thickness, ceiling=ceiling, solver=solver, text_name=text.name)
    except BaseException:
        if previous is None:
            bpy.data.texts.remove(text)
        else:
            text.from_string(previous)
        raise
    context.scene.scenescript.text = text
    return collection, text


def taken_scene(info: dict) -> str:
    """Whose scene predict_scan returned: "network" or "geometric" (hybrid says which it took)."""
    if info.get("hybrid"):
        return info["hybrid"]["chosen"]
    return "geometric" if info.get("method") == "geometric" else "network"


def method_summary(info: dict) -> str:
    """'Network', 'Geometric', or 'Hybrid took the geometric scene'."""
    if info.get("method") == "hybrid":
        return f"Hybrid took the {taken_scene(info)} scene"
    return "Geometric" if info.get("method") == "geometric" else "Network"


def fit_summary(info: dict) -> str:
    """How the taken scene met the points: 'fitted to the scan: 4 walls, 1 openings', 'not refined'
    or, for the geometric scene, 'from the points alone'."""
    if taken_scene(info) == "geometric":
        return "from the points alone"
    refined = info.get("refined")
    return (f"fitted to the scan: {refined['walls_refined']} walls, {refined['openings_refined']} openings"
            if refined else "not refined")


def no_walls_reason(info: dict) -> str:
    """Why the scene is empty, in the words of whoever made it."""
    if taken_scene(info) == "geometric":
        return f"no walls found in {info['points']:,} points (is this a scan of rooms, with its walls?)"
    return (f"the network found no walls in {info['points']:,} points "
            "(are these the right weights for this scan?)")


def format_timings(info: dict) -> str:
    """'read 0.01, preprocess 0.05, … | total 0.40 s' (the weights' loading not included)."""
    return predict._format_timings(info["timings"])


# ---------------------------------------------------------------------------------
# The operator


class SCENESCRIPT_OT_reconstruct(Operator):
    """Reconstruct a room from the selected point cloud with the chosen Method, and build its scene script"""

    bl_idname = "scenescript.reconstruct"
    bl_label = "Reconstruct Room"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if find_cloud(context) is None:
            cls.poll_message_set("Select a point cloud (a mesh object with vertices), e.g. File > Import > "
                                 "Point Cloud")
            return False
        path = weights_path(context)
        if uses_weights(context.scene.scenescript_reconstruct.method) and not path.is_file():
            cls.poll_message_set(f"No weights at {path}: train them (python -m model_runtime train), "
                                 "choose a weights file in the Reconstruct panel, or use the Geometric method")
            return False
        return True

    def _new_job(self, context) -> Job:
        cloud, settings = find_cloud(context), context.scene.scenescript_reconstruct
        return Job(cloud_points(cloud), name=cloud.name, weights=weights_path(context), backend=backend_name(context),
                   refine=settings.refine, method=settings.method, up=cloud_up(cloud, settings.up))

    def execute(self, context):
        """The whole reconstruction, synchronously (scripts, background mode)."""
        job = self._new_job(context)
        job.run()
        return self._finish(context, job, outcome(job.take()))

    def invoke(self, context, event):
        if context.window is None or bpy.app.background:  # no event loop to come back to
            return self.execute(context)
        self._job = self._new_job(context)
        self._job.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(TIMER_SECONDS, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 100)
        self._show(context, "starting")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC":
            job.cancel()  # the worker stops at its next step; what it would have made is dropped
            self._end_ui(context)
            self.report({"WARNING"}, f"Reconstruction of '{job.name}' cancelled, nothing was built")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        messages = job.take()
        for kind, value in messages:
            if kind == "progress":
                context.window_manager.progress_update(int(100 * value[0]))
                self._show(context, value[1])
        final = outcome(messages)
        if final is None:
            return {"PASS_THROUGH"}
        self._end_ui(context)
        return self._finish(context, job, final)

    def cancel(self, context):  # Blender ends the modal operator itself (a file is loaded, say)
        self._job.cancel()
        self._end_ui(context)

    def _show(self, context, stage: str) -> None:
        line = f"Reconstructing '{self._job.name}': {stage} (Esc to cancel)"
        context.workspace.status_text_set(line)
        if context.area is not None:
            context.area.header_text_set(line)

    def _end_ui(self, context) -> None:
        wm = context.window_manager
        if getattr(self, "_timer", None) is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        context.workspace.status_text_set(None)
        if context.area is not None:
            context.area.header_text_set(None)

    def _finish(self, context, job: Job, final) -> set:
        kind, value = final
        if kind == "cancelled":
            self.report({"WARNING"}, f"Reconstruction of '{job.name}' cancelled, nothing was built")
            return {"CANCELLED"}
        if kind == "error":
            self.report({"ERROR"}, f"Cannot reconstruct '{job.name}': {value}")
            return {"CANCELLED"}
        scene, info = value
        if not scene.walls:
            self.report({"ERROR"}, f"Cannot reconstruct '{job.name}': {no_walls_reason(info)}")
            return {"CANCELLED"}
        try:
            collection, text = apply_scene(context, scene, name=job.name)
        except Exception as exc:  # noqa: BLE001 - build_room left the scene as it was
            self.report({"ERROR"}, f"Cannot build the room of '{job.name}': {one_line(exc)}")
            return {"CANCELLED"}
        for warning in info["warnings"][:MAX_REPORTED_WARNINGS]:
            self.report({"WARNING"}, f"{job.name}: {warning}")
        self.report({"INFO"}, f"Reconstructed '{collection.name}' ({method_summary(info)}: {len(scene.walls)} "
                              f"walls, {len(scene.doors)} doors, {len(scene.windows)} windows; {fit_summary(info)}; "
                              f"script '{text.name}') | {format_timings(info)}")
        return {"FINISHED"}


# ---------------------------------------------------------------------------------
# Refine Selected: the artist drags a wall near its points, clicks, and it snaps

REFINE_SELECTED_BAND = 0.5  # m: a wall dragged "roughly into place" may be this far from its surface
REFINABLE = ("WALL", "DOOR", "WINDOW")


def refinable_selection(context) -> tuple[list, list]:
    """(the selected walls/doors/windows of built rooms, their distinct rooms)."""
    chosen = [o for o in getattr(context, "selected_objects", None) or ()  # none in some editors
              if o.scenescript.kind in REFINABLE and build.room_collection(o) is not None]
    rooms = []
    for obj in chosen:
        room = build.room_collection(obj)
        if room not in rooms:
            rooms.append(room)
    return chosen, rooms


def refine_summary(report) -> str:
    """'Refined 2 walls, 1 opening; kept 1: wall 3: too few points near it'."""
    def count(n: int, word: str) -> str:
        return f"{n} {word}{'' if n == 1 else 's'}"

    line = f"Refined {count(report.walls_refined, 'wall')}, {count(report.openings_refined, 'opening')}"
    if report.kept:
        line += f"; kept {len(report.kept)}: " + "; ".join(report.kept)
    return line


class SCENESCRIPT_OT_refine_selected(Operator):
    """Fit the selected walls, doors and windows to the scene's point cloud (drag them near their points first)"""

    bl_idname = "scenescript.refine_selected"
    bl_label = "Refine Selected"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not is_cloud(context.scene.scenescript.point_cloud):
            cls.poll_message_set("Set the scene's point cloud first (Point Cloud panel, or File > Import > "
                                 "Point Cloud)")
            return False
        chosen, rooms = refinable_selection(context)
        if not chosen:
            cls.poll_message_set("Select the walls, doors or windows of a built room to refine")
            return False
        if len(rooms) > 1:
            cls.poll_message_set(f"Select walls, doors or windows of one room (the selection spans {len(rooms)})")
            return False
        return True

    def execute(self, context):
        chosen, (collection,) = refinable_selection(context)
        name = collection.name
        ids = {o.scenescript.entity_id for o in chosen}
        active = context.active_object
        active_id = active.scenescript.entity_id if active in chosen else None
        try:
            before = readback.read_scene(collection)
            points = cloud_points(context.scene.scenescript.point_cloud)
            refined, report = refine_scene(before, points, RefineOptions(band=REFINE_SELECTED_BAND, only=ids))
        except Exception as exc:  # noqa: BLE001 - nothing has been changed yet
            self.report({"ERROR"}, f"Cannot refine '{name}': {one_line(exc)}")
            return {"CANCELLED"}
        summary = refine_summary(report)
        if report.walls_refined + report.openings_refined == 0:
            self.report({"WARNING"}, summary)
            return {"CANCELLED"}
        try:
            room = collection.scenescript_room  # the room again: its own name, Text and settings
            collection, _ = write_and_build(context, refined,
                                            text_name=room.text_name or f"{name}.txt",
                                            room_name=name, thickness=room.thickness,
                                            ceiling=room.ceiling, solver=room.solver)
        except Exception as exc:  # noqa: BLE001 - build_room left the room as it was
            self.report({"ERROR"}, f"Cannot rebuild '{name}': {one_line(exc)}")
            return {"CANCELLED"}
        context.view_layer.update()  # its object list still holds the removed room's objects
        for obj in context.view_layer.objects:
            obj.select_set(False)
        for obj in build.room_objects(collection):  # the same entities again: click again to refine again
            if obj.scenescript.kind in REFINABLE and obj.scenescript.entity_id in ids and obj.visible_get():
                obj.select_set(True)
                if obj.scenescript.entity_id == active_id:
                    context.view_layer.objects.active = obj
        self.report({"WARNING"} if report.kept else {"INFO"}, summary)
        return {"FINISHED"}


_CLASSES = (SCENESCRIPT_PG_reconstruct, SCENESCRIPT_OT_reconstruct, SCENESCRIPT_OT_refine_selected)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.scenescript_reconstruct = PointerProperty(type=SCENESCRIPT_PG_reconstruct)


def unregister():
    del bpy.types.Scene.scenescript_reconstruct
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
