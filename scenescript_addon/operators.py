"""Operators for the script and the room: build, update the script, load, save, new.

The script lives in a Text datablock (scene.scenescript.text), so the Text Editor is
its editor. Parsing is model_runtime.language's; building is build.py's.
"""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import StringProperty
from bpy.types import Operator
from bpy_extras.io_utils import ExportHelper, ImportHelper

from model_runtime import language

from . import build, readback

MAX_SCRIPT_BYTES = 64 * 1024 * 1024  # far beyond any room; stops a wrong file early

NEW_SCRIPT = "# SceneScript: one command per line, e.g.\n" \
             "# make_wall, id=0, a_x=0.0, a_y=0.0, a_z=0.0, b_x=4.0, b_y=0.0, b_z=0.0, height=2.5, thickness=0.0\n"




MAX_REPORTED_LINES = 25  # a pasted wrong file must not flood the info log


def _bad_lines(errors) -> int:
    return len({e.line for e in errors}) or len(errors)


def _report_lines(operator, level: str, name: str, errors) -> None:
    for error in errors[:MAX_REPORTED_LINES]:
        operator.report({level}, f"{name}: {error}")
    if len(errors) > MAX_REPORTED_LINES:
        operator.report({level}, f"{name}: … and {len(errors) - MAX_REPORTED_LINES} more")


class SCENESCRIPT_OT_build_room(Operator):
    """Build the current script into a room: walls, doors and windows as cutters, floors"""

    bl_idname = "scenescript.build_room"
    bl_label = "Build Room"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if context.scene.scenescript.text is None:
            cls.poll_message_set("Choose, load or create a script first")
            return False
        return True

    def execute(self, context):
        settings = context.scene.scenescript
        text = settings.text
        source = text.as_string()
        errors = []
        if settings.skip_bad_lines:
            scene, errors = language.parse(source, lenient=True)
        else:
            try:
                scene = language.parse(source)
            except language.ScriptError as exc:
                _report_lines(self, "ERROR", text.name, exc.errors)
                self.report({"ERROR"}, f"{text.name}: {_bad_lines(exc.errors)} bad line(s), nothing built "
                                       "(fix them, or turn on 'Skip bad lines')")
                return {"CANCELLED"}
        if len(scene) == 0:
            self.report({"ERROR"}, f"{text.name}: no entities to build")
            return {"CANCELLED"}
        _report_lines(self, "WARNING", text.name, errors)
        try:
            coll = build.build_room(context, scene, name=build.room_name_for(text), thickness=settings.thickness,
                                    ceiling=settings.ceiling, solver=settings.solver, text_name=text.name)
        except Exception as exc:  # build left the scene as it was; say why instead of a traceback
            self.report({"ERROR"}, f"Could not build '{text.name}': {exc}")
            return {"CANCELLED"}
        summary = f"Built {len(scene)} entities into '{coll.name}'"
        if errors:
            self.report({"WARNING"}, f"{summary}, skipped {_bad_lines(errors)} bad line(s)")
        else:
            self.report({"INFO"}, summary)
        return {"FINISHED"}


class SCENESCRIPT_OT_update_script(Operator):
    """Write the script from the room's objects (picks up parameter edits and viewport moves)"""

    bl_idname = "scenescript.update_script"
    bl_label = "Update Script from Scene"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if build.find_room(context) is None:
            cls.poll_message_set("Build a room first (or select one of its objects)")
            return False
        return True

    def execute(self, context):
        coll = build.find_room(context)
        scene = readback.read_scene(coll)
        settings = context.scene.scenescript
        text = bpy.data.texts.get(coll.scenescript_room.text_name) or settings.text
        if text is None:
            text = bpy.data.texts.new(f"{coll.name}.txt")
            coll.scenescript_room.text_name = text.name
        settings.text = text
        if self._same_entities(text.as_string(), scene):
            # Keeps comments and the user's own number spelling when nothing changed.
            self.report({"INFO"}, f"'{text.name}' already matches the scene")
            return {"FINISHED"}
        text.from_string(language.format(scene))
        self.report({"INFO"}, f"Wrote {len(scene)} entities to '{text.name}'")
        return {"FINISHED"}

    @staticmethod
    def _same_entities(source: str, scene: language.Scene) -> bool:
        try:
            return language.parse(source, check=False) == scene
        except language.ScriptError:
            return False


class SCENESCRIPT_OT_new_script(Operator):
    """Create an empty scene script and make it the current one"""

    bl_idname = "scenescript.new_script"
    bl_label = "New Script"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        text = bpy.data.texts.new("room.txt")
        text.from_string(NEW_SCRIPT)
        context.scene.scenescript.text = text
        return {"FINISHED"}


class SCENESCRIPT_OT_load_script(Operator, ImportHelper):
    """Load a scene script (.txt) into a Text datablock"""

    bl_idname = "scenescript.load_script"
    bl_label = "Load Script"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".txt"
    filter_glob: StringProperty(default="*.txt", options={"HIDDEN"})

    def execute(self, context):
        path = Path(self.filepath)
        try:
            if path.stat().st_size > MAX_SCRIPT_BYTES:
                raise ValueError(f"larger than {MAX_SCRIPT_BYTES // 2**20} MiB, not a scene script")
            data = path.read_bytes()
            if b"\0" in data:
                raise ValueError("a binary file, not a scene script")
            source = data.decode("utf-8-sig")
        except UnicodeDecodeError:
            self.report({"ERROR"}, f"{path.name}: not UTF-8 text")
            return {"CANCELLED"}
        except (OSError, ValueError) as exc:
            self.report({"ERROR"}, f"{path.name}: {getattr(exc, 'strerror', None) or exc}")
            return {"CANCELLED"}
        text = bpy.data.texts.get(path.name) or bpy.data.texts.new(path.name)
        text.from_string(source)
        context.scene.scenescript.text = text
        lines = source.count("\n") + (0 if source.endswith("\n") or not source else 1)
        self.report({"INFO"}, f"Loaded {lines} lines into '{text.name}' (edit it in the Text Editor)")
        return {"FINISHED"}


class SCENESCRIPT_OT_save_script(Operator, ExportHelper):
    """Save the current scene script to a .txt file"""

    bl_idname = "scenescript.save_script"
    bl_label = "Save Script"
    bl_options = {"REGISTER"}

    filename_ext = ".txt"
    filter_glob: StringProperty(default="*.txt", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        if context.scene.scenescript.text is None:
            cls.poll_message_set("There is no current script to save")
            return False
        return True

    def invoke(self, context, event):
        self.filepath = build.room_name_for(context.scene.scenescript.text) + ".txt"
        return ExportHelper.invoke(self, context, event)

    def execute(self, context):
        text = context.scene.scenescript.text
        path = Path(self.filepath)
        try:
            path.write_text(text.as_string(), encoding="utf-8")
        except OSError as exc:
            self.report({"ERROR"}, f"{path}: {exc.strerror or exc}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"Saved '{text.name}' to {path}")
        return {"FINISHED"}


_CLASSES = (SCENESCRIPT_OT_build_room, SCENESCRIPT_OT_update_script, SCENESCRIPT_OT_new_script,
            SCENESCRIPT_OT_load_script, SCENESCRIPT_OT_save_script)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
