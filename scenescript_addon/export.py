"""Export a built room through Blender's own exporters, plus its script and JSON.

What other tools read must look like the room: the Boolean cut-outs applied, the
cutter objects left out, and every face triangulated here — a wall face around a
hole is a concave n-gon that many importers fan-triangulate wrongly, closing the
opening again, while Blender's own triangulation is right. Beside the model go
`<stem>.txt` (the scene script) and `<stem>.json` (its entities).

A `.blend` is different: it is the editable file, so it keeps the cutters and the
live modifiers (a copy of the current file; the open file is not renamed).
"""

from __future__ import annotations

import contextlib
import json
import re
from pathlib import Path

import bpy
from bpy.props import EnumProperty, StringProperty
from bpy.types import Operator
from bpy_extras.io_utils import ExportHelper

from model_runtime import language

from . import build

# Extension → format id. Output type follows the file name, as on the command line.
FORMAT_OF_EXTENSION = {
    ".glb": "GLB", ".gltf": "GLTF",
    ".obj": "OBJ",
    ".fbx": "FBX",
    ".usd": "USD", ".usdc": "USD", ".usda": "USD",
    ".blend": "BLEND",
}
SUPPORTED = ", ".join(FORMAT_OF_EXTENSION)

# Entity kinds whose objects are tools, not part of the room.
CUTTER_KINDS = {"DOOR", "WINDOW"}


class ExportError(RuntimeError):
    """An export failed; the message is one line for the user."""


def format_of(path) -> str:
    """The format id for a file name; ValueError with the supported list otherwise."""
    ext = Path(path).suffix.lower()
    if ext not in FORMAT_OF_EXTENSION:
        shown = f"'{ext}'" if ext else "no extension"
        raise ValueError(f"cannot export to {shown}: use one of {SUPPORTED}")
    return FORMAT_OF_EXTENSION[ext]


def is_cutter(obj) -> bool:
    props = getattr(obj, "scenescript", None)
    return props is not None and props.kind in CUTTER_KINDS


def exported_objects(collection) -> list:
    """Every object of the room (nested collections too) except the cutters."""
    return [obj for obj in collection.all_objects if not is_cutter(obj)]


def _run_exporter(fmt: str, path: Path) -> None:
    """Blender's exporter for `fmt` on the selected objects, modifiers applied, triangulated."""
    filepath = str(path)
    if fmt in ("GLB", "GLTF"):
        # glTF always triangulates; export_apply applies the Boolean modifiers.
        result = bpy.ops.export_scene.gltf(
            filepath=filepath, check_existing=False, export_format="GLB" if fmt == "GLB" else "GLTF_SEPARATE",
            use_selection=True, export_apply=True, export_cameras=False, export_lights=False,
            export_animations=False)
    elif fmt == "OBJ":
        result = bpy.ops.wm.obj_export(
            filepath=filepath, check_existing=False, export_selected_objects=True, apply_modifiers=True,
            export_triangulated_mesh=True, export_materials=True, export_animation=False)
    elif fmt == "FBX":
        result = bpy.ops.export_scene.fbx(
            filepath=filepath, check_existing=False, use_selection=True, use_mesh_modifiers=True,
            use_triangles=True, object_types={"MESH", "EMPTY"}, bake_anim=False)
    elif fmt == "USD":
        result = bpy.ops.wm.usd_export(
            filepath=filepath, check_existing=False, selected_objects_only=True, triangulate_meshes=True,
            evaluation_mode="VIEWPORT", export_animation=False, export_cameras=False, export_lights=False)
    else:  # BLEND: the editable scene itself
        result = bpy.ops.wm.save_as_mainfile(filepath=filepath, check_existing=False, copy=True)
    if "FINISHED" not in result:
        raise ExportError(f"Blender's {fmt} exporter did not finish ({', '.join(result)})")


def _reason(exc: Exception) -> str:
    """One line from an operator's RuntimeError (Blender puts a traceback in it)."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    errors = [line for line in lines if re.match(r"^[A-Za-z_.]*(Error|Exception): ", line)]
    return (errors or lines or [type(exc).__name__])[-1].removeprefix("Error: ")


class _SelectionKept:
    """Select exactly `objects` for an exporter; give the user back their selection after."""

    def __init__(self, view_layer, objects):
        self.view_layer = view_layer
        self.objects = objects

    def __enter__(self):
        self.selected = [o for o in self.view_layer.objects if o.select_get(view_layer=self.view_layer)]
        self.active = self.view_layer.objects.active
        in_layer = set(self.view_layer.objects)
        missing = [o.name for o in self.objects if o not in in_layer]
        if missing:
            raise ExportError(f"'{missing[0]}' is not in the view layer '{self.view_layer.name}' "
                              f"(is its collection excluded?)")
        for obj in self.selected:
            obj.select_set(False, view_layer=self.view_layer)
        for obj in self.objects:
            obj.select_set(True, view_layer=self.view_layer)
        if self.objects:
            self.view_layer.objects.active = self.objects[0]
        return self

    def __exit__(self, *exc):
        for obj in self.view_layer.objects:
            obj.select_set(False, view_layer=self.view_layer)
        for obj in self.selected:
            try:
                obj.select_set(True, view_layer=self.view_layer)
            except ReferenceError:  # removed meanwhile; nothing to give back
                pass
        self.view_layer.objects.active = self.active
        return False


def check_writable(path: Path) -> None:
    """ValueError with one line unless `path` can be written (tried, not guessed: the
    exporters would otherwise fail with a traceback of their own)."""
    if not path.parent.is_dir():
        what = "is not a folder" if path.parent.exists() else "does not exist"
        raise ValueError(f"cannot write {path.name}: {path.parent} {what}")
    if path.is_dir():
        raise ValueError(f"cannot write {path}: it is a folder")
    existed = path.exists()
    try:
        with open(path, "ab"):
            pass
    except OSError as exc:
        raise ValueError(f"cannot write {path}: {exc.strerror or exc}") from None
    if not existed:
        path.unlink()


def beside(path: Path, suffix: str) -> Path:
    return path.with_name(path.stem + suffix)


def export_room(context, collection, path, *, script_text: str | None = None) -> list[str]:
    """Write the room in `collection` to `path` (format from its extension) plus
    `<stem>.txt` and `<stem>.json`; returns the written files.

    `script_text` is the script to write beside the model; by default it is read back
    from the objects. Raises ValueError (unknown extension, no such folder) or
    ExportError (the exporter failed), each with a one-line message.
    """
    from . import readback  # the objects → entities half of the round trip

    path = Path(bpy.path.abspath(str(path))).resolve()
    fmt = format_of(path)
    check_writable(path)
    objects = exported_objects(collection)
    if not objects:
        raise ExportError(f"collection '{collection.name}' has nothing to export")

    if script_text is None:
        scene = readback.read_scene(collection)
        script_text = language.format(scene)
    else:
        scene, _ = language.parse(script_text, lenient=True, check=False)

    view_layer = context.view_layer
    wm = context.window_manager
    wm.progress_begin(0, 3)
    try:
        # The exporters take the selection; a .blend is the whole file, selection and all.
        selecting = (_SelectionKept(view_layer, objects) if fmt != "BLEND" else contextlib.nullcontext())
        with selecting, context.temp_override(view_layer=view_layer):
            try:
                _run_exporter(fmt, path)
            except RuntimeError as exc:  # Blender reports exporter errors as RuntimeError
                raise ExportError(f"{fmt} export of {path.name} failed: {_reason(exc)}") from None
        wm.progress_update(1)
        written = [path]
        if fmt == "OBJ" and beside(path, ".mtl").exists():
            written.append(beside(path, ".mtl"))
        if fmt == "GLTF" and beside(path, ".bin").exists():
            written.append(beside(path, ".bin"))

        text_path = beside(path, ".txt")
        text_path.write_text(script_text, encoding="utf-8")
        wm.progress_update(2)
        json_path = beside(path, ".json")
        json_path.write_text(json.dumps([language.to_dict(e) for e in scene.entities], indent=1) + "\n",
                             encoding="utf-8")
        wm.progress_update(3)
    finally:
        wm.progress_end()
    return [str(p) for p in (*written, text_path, json_path)]


# ---------------------------------------------------------------------------------
# Finding the room to export


def is_room_collection(collection) -> bool:
    return collection.scenescript_room.is_room


def room_collection(context, name: str = ""):
    """The room to export: the one named, else the one the user means (build.find_room)."""
    if name:
        coll = bpy.data.collections.get(name)
        return coll if coll is not None and is_room_collection(coll) else None
    return build.find_room(context)


# ---------------------------------------------------------------------------------
# The operator and its menu entry

_FORMAT_ITEMS = [
    ("GLB", "glTF Binary (.glb)", "One file with meshes and materials; for the web and game engines"),
    ("OBJ", "Wavefront (.obj)", "Meshes and a .mtl of materials"),
    ("FBX", "FBX (.fbx)", "For DCC tools and game engines"),
    ("USDC", "Universal Scene Description (.usdc)", "For USD pipelines"),
    ("BLEND", "Blender (.blend)", "A copy of this file with the room still parametric"),
]
_EXTENSION_OF_FORMAT = {"GLB": ".glb", "OBJ": ".obj", "FBX": ".fbx", "USDC": ".usdc", "BLEND": ".blend"}


class SCENESCRIPT_OT_export_room(Operator, ExportHelper):
    """Export the room with its openings cut, plus its script (.txt) and entities (.json)"""

    bl_idname = "scenescript.export_room"
    bl_label = "Export Room"
    bl_options = {"REGISTER"}  # writes files, changes no data: nothing to undo

    filter_glob: StringProperty(default="*.glb;*.obj;*.fbx;*.usdc;*.blend", options={"HIDDEN"})
    format: EnumProperty(name="Format", items=_FORMAT_ITEMS, default="GLB")
    collection: StringProperty(
        name="Collection", description="The room collection to export (default: the active room)",
        default="", options={"SKIP_SAVE"})

    @property
    def filename_ext(self) -> str:  # ExportHelper keeps the file name's extension on this
        return _EXTENSION_OF_FORMAT[self.format]

    @classmethod
    def poll(cls, context):
        if not any(is_room_collection(c) for c in bpy.data.collections):
            cls.poll_message_set("Build a room first")
            return False
        return True

    def execute(self, context):
        collection = room_collection(context, self.collection)
        if collection is None:
            self.report({"ERROR"}, "Select an object of the room to export (more than one room in this file)")
            return {"CANCELLED"}
        filepath = self.filepath
        if Path(filepath).suffix.lower() not in FORMAT_OF_EXTENSION:
            filepath = bpy.path.ensure_ext(filepath, self.filename_ext)
        try:
            written = export_room(context, collection, filepath)
        except (ValueError, RuntimeError, OSError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Exported '{collection.name}' to {', '.join(Path(p).name for p in written)}")
        return {"FINISHED"}


def menu_func_export(self, context):
    self.layout.operator(SCENESCRIPT_OT_export_room.bl_idname, text="SceneScript Room (.glb, .obj, .fbx, .usdc)")


def register():
    bpy.utils.register_class(SCENESCRIPT_OT_export_room)
    bpy.types.TOPBAR_MT_file_export.append(menu_func_export)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(menu_func_export)
    bpy.utils.unregister_class(SCENESCRIPT_OT_export_room)
