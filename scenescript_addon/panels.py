"""The "SceneScript" tab of the 3D viewport's sidebar (N): scan → script → room → export."""

from __future__ import annotations

import bpy
from bpy.types import Panel

from . import build
from .build import find_room
from .reconstruct import refine_applies, uses_weights


class _SceneScriptPanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "SceneScript"


class SCENESCRIPT_PT_main(_SceneScriptPanel, Panel):
    bl_idname = "SCENESCRIPT_PT_main"
    bl_label = "SceneScript"

    def draw(self, context):
        room = find_room(context)
        self.layout.label(text=f"Room: {room.name}" if room else "No room built yet", icon="HOME")


class SCENESCRIPT_PT_pointcloud(_SceneScriptPanel, Panel):
    bl_idname = "SCENESCRIPT_PT_pointcloud"
    bl_label = "Point Cloud"
    bl_parent_id = "SCENESCRIPT_PT_main"

    def draw(self, context):
        layout, settings = self.layout, context.scene.scenescript
        layout.operator("scenescript.import_pointcloud", icon="IMPORT")
        layout.prop(settings, "point_cloud")
        layout.prop(settings, "point_size")
        # Reconstruct: the network, the points alone or both read the selected cloud (see reconstruct.py)
        reconstruct = context.scene.scenescript_reconstruct
        row = layout.row(align=True)
        row.active = uses_weights(reconstruct.method)  # greyed: Geometric needs no network
        row.prop(reconstruct, "backend", text="")
        row.prop(reconstruct, "weights", text="")
        row = layout.row(align=True)
        row.operator("scenescript.reconstruct", icon="MOD_BUILD")
        row.prop(reconstruct, "method", text="")
        toggle = row.row(align=True)
        toggle.active = refine_applies(reconstruct.method)  # greyed where it changes nothing
        toggle.prop(reconstruct, "refine", toggle=True)  # fit the prediction to the points
        layout.prop(reconstruct, "up", text="")  # Auto reads the file's own axis, else guesses it


class SCENESCRIPT_PT_script(_SceneScriptPanel, Panel):
    bl_idname = "SCENESCRIPT_PT_script"
    bl_label = "Script"
    bl_parent_id = "SCENESCRIPT_PT_main"

    def draw(self, context):
        layout, settings = self.layout, context.scene.scenescript
        layout.template_ID(settings, "text", new="scenescript.new_script")
        row = layout.row(align=True)
        row.operator("scenescript.load_script", icon="FILE_FOLDER", text="Load…")
        row.operator("scenescript.save_script", icon="FILE_TICK", text="Save…")
        if settings.text is not None:
            layout.label(text="Edit it in a Text Editor area", icon="TEXT")


class SCENESCRIPT_PT_room(_SceneScriptPanel, Panel):
    bl_idname = "SCENESCRIPT_PT_room"
    bl_label = "Room"
    bl_parent_id = "SCENESCRIPT_PT_main"

    def draw(self, context):
        layout, settings = self.layout, context.scene.scenescript
        col = layout.column(align=True)
        col.prop(settings, "thickness")
        col.prop(settings, "ceiling")
        col.prop(settings, "solver")
        col.prop(settings, "skip_bad_lines")
        built = find_room(context) is not None
        layout.operator("scenescript.build_room", text="Rebuild Room" if built else "Build Room",
                        icon="FILE_REFRESH" if built else "MOD_BUILD")
        layout.operator("scenescript.update_script", icon="TEXT")
        room = find_room(context)
        if room is not None:
            layout.prop(room.scenescript_room, "confidence_colors", toggle=True, icon="COLOR")


class SCENESCRIPT_PT_selected(_SceneScriptPanel, Panel):
    bl_idname = "SCENESCRIPT_PT_selected"
    bl_label = "Selected"
    bl_parent_id = "SCENESCRIPT_PT_main"

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.scenescript.kind != "NONE"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        p = obj.scenescript
        kind = p.kind
        layout.label(text=f"{kind.title()} {p.entity_id}" if kind != "BBOX" else f"Box {p.entity_id}")
        col = layout.column()
        if kind == "WALL":
            col.prop(p, "a")
            col.prop(p, "b")
            col.prop(p, "height")
        elif kind in ("DOOR", "WINDOW"):
            col.prop(p, "wall0_id")
            col.prop(p, "wall1_id")
            col.prop(p, "position")
            col.prop(p, "width")
            col.prop(p, "height")
        elif kind == "BBOX":
            col.prop(p, "class_name")
            col.prop(p, "position")
            col.prop(p, "angle_z")
            col.prop(p, "scale")
        else:
            layout.label(text="Made from the walls of its room; edit those")
        if p.confidence >= 0 and kind in ("WALL", "DOOR", "WINDOW"):
            layout.label(text=f"Confidence {p.confidence:.2f}", icon="CHECKMARK" if p.confidence >= 0.5 else "ERROR")
        if build.room_collection(obj) is not None and kind in ("WALL", "DOOR", "WINDOW", "BBOX"):
            layout.label(text="Edits rebuild at once; moves are read back", icon="INFO")
        if kind in ("WALL", "DOOR", "WINDOW"):
            layout.operator("scenescript.refine_selected", icon="SNAP_ON")


class SCENESCRIPT_PT_export(_SceneScriptPanel, Panel):
    bl_idname = "SCENESCRIPT_PT_export"
    bl_label = "Export"
    bl_parent_id = "SCENESCRIPT_PT_main"

    def draw(self, context):
        if hasattr(bpy.types, "SCENESCRIPT_OT_export_room"):
            self.layout.operator("scenescript.export_room", icon="EXPORT")
        else:
            self.layout.label(text="Export is not available")


_CLASSES = (SCENESCRIPT_PT_main, SCENESCRIPT_PT_pointcloud, SCENESCRIPT_PT_script, SCENESCRIPT_PT_room,
            SCENESCRIPT_PT_selected, SCENESCRIPT_PT_export)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
