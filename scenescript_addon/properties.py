"""The add-on's data: parameters on built objects, room info on collections, scene settings.

Editing an object's parameter rebuilds that object at once (build.rebuild_object);
build.updates_suspended() keeps code that writes parameters from triggering it.
"""

from __future__ import annotations

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty,
                       PointerProperty, StringProperty)
from bpy.types import PropertyGroup

from . import build

KINDS = [
    ("NONE", "None", "Not built by SceneScript"),
    ("WALL", "Wall", "A wall slab"),
    ("DOOR", "Door", "A door's cutter"),
    ("WINDOW", "Window", "A window's cutter"),
    ("BBOX", "Box", "An object's bounding box"),
    ("FLOOR", "Floor", "A room's floor"),
    ("CEILING", "Ceiling", "A room's ceiling"),
]

SOLVERS = [
    ("EXACT", "Exact", "Exact boolean: robust, the default"),
    ("FLOAT", "Fast", "Floating-point boolean: faster, less robust"),
    ("MANIFOLD", "Manifold", "Manifold boolean: fast and robust on closed meshes"),
]


def _show_confidence(self, context):
    build.show_confidence(context, self.id_data, self.confidence_colors)


def _rebuild(self, context):
    if build.updates_are_suspended():
        return
    obj = self.id_data
    with build.updates_suspended():  # the rebuild writes parameters back
        build.rebuild_object(obj)


class SCENESCRIPT_PG_object(PropertyGroup):
    kind: EnumProperty(name="Kind", items=KINDS, default="NONE")
    entity_id: IntProperty(name="Id", description="The entity's id in the script")
    order: IntProperty(name="Order", description="Position among entities of its kind in the script")
    # Walls
    a: FloatVectorProperty(name="Start", size=3, subtype="TRANSLATION", unit="LENGTH", update=_rebuild,
                           description="Start point a of the wall (base height in z)")
    b: FloatVectorProperty(name="End", size=3, subtype="TRANSLATION", unit="LENGTH", update=_rebuild,
                           description="End point b of the wall (base height in z)")
    extent: FloatVectorProperty(name="Extent", size=2, description="The slab's span across the wall line")
    # Walls and openings
    height: FloatProperty(name="Height", min=0.001, default=2.5, unit="LENGTH", update=_rebuild)
    # Openings
    wall0_id: IntProperty(name="Wall", default=-1, min=-1, update=_rebuild, description="The wall it pierces")
    wall1_id: IntProperty(name="Second wall", default=-1, min=-1, update=_rebuild,
                          description="The neighbouring room's wall it also pierces (-1: none)")
    width: FloatProperty(name="Width", min=0.001, default=0.9, unit="LENGTH", update=_rebuild)
    # Openings and boxes
    position: FloatVectorProperty(name="Position", size=3, subtype="TRANSLATION", unit="LENGTH",
                                  update=_rebuild, description="Centre of the opening or box")
    # Boxes
    class_name: StringProperty(name="Class", default="box", description="What the box holds (sofa, table…)")
    angle_z: FloatProperty(name="Angle", subtype="ANGLE", update=_rebuild)
    scale: FloatVectorProperty(name="Size", size=3, min=0.001, default=(1.0, 1.0, 1.0), subtype="XYZ",
                               unit="LENGTH", update=_rebuild)
    # Support in the scan (the script's confidence=… field, shown in the Selected panel)
    confidence: FloatProperty(name="Confidence", default=-1.0, min=-1.0, max=1.0,
                              description="How well the scan supports this entity, 0 to 1 (-1: unknown)")
    # Round trip
    source_line: StringProperty(name="Source line", description="The script line this object was built from")
    placed_matrix: FloatVectorProperty(name="Placed matrix", size=16,
                                       default=[1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1])


class SCENESCRIPT_PG_room(PropertyGroup):
    is_room: BoolProperty(name="Built room", default=False)
    text_name: StringProperty(name="Script", description="The Text datablock the room was built from")
    thickness: FloatProperty(name="Wall thickness", default=0.10, unit="LENGTH")
    ceiling: BoolProperty(name="Ceiling", default=False)
    solver: EnumProperty(name="Boolean solver", items=SOLVERS, default="EXACT")
    confidence_colors: BoolProperty(name="Colour by Confidence", default=False, update=_show_confidence,
                                    description="Colour walls, doors and windows by their support in the scan: "
                                                "red (none) through yellow to green (full), grey: unknown")


def _point_size_changed(self, context):
    from . import io_pointcloud  # registered after this module

    if self.point_cloud is not None:
        io_pointcloud.set_point_radius(self.point_cloud, self.point_size)


class SCENESCRIPT_PG_scene(PropertyGroup):
    text: PointerProperty(name="Script", type=bpy.types.Text,
                          description="The Text datablock holding the scene script")
    thickness: FloatProperty(name="Wall thickness", default=0.10, min=0.005, max=1.0, unit="LENGTH",
                             description="Thickness of the wall slabs (walls grow outwards from the room)")
    ceiling: BoolProperty(name="Ceiling", default=False, description="Also give each room a ceiling")
    solver: EnumProperty(name="Boolean solver", items=SOLVERS, default="EXACT")
    skip_bad_lines: BoolProperty(name="Skip bad lines", default=False,
                                 description="Build the good lines of a script and report the bad ones, "
                                             "instead of refusing the whole script")
    point_cloud: PointerProperty(name="Point cloud", type=bpy.types.Object)
    point_size: FloatProperty(name="Point size", default=0.01, min=0.0005, max=1.0, unit="LENGTH",
                              update=_point_size_changed, description="Radius of the points of the cloud")


_CLASSES = (SCENESCRIPT_PG_object, SCENESCRIPT_PG_room, SCENESCRIPT_PG_scene)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.scenescript = PointerProperty(type=SCENESCRIPT_PG_object)
    bpy.types.Collection.scenescript_room = PointerProperty(type=SCENESCRIPT_PG_room)
    bpy.types.Scene.scenescript = PointerProperty(type=SCENESCRIPT_PG_scene)


def unregister():
    del bpy.types.Scene.scenescript
    del bpy.types.Collection.scenescript_room
    del bpy.types.Object.scenescript
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
