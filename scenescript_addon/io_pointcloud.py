"""Import a scan as a point-cloud object: File > Import, drag and drop, the sidebar.

Reading is model_runtime.pointcloud's (numpy); here the arrays become a mesh of bare
vertices in one vectorised foreach_set, with colours as a FLOAT_COLOR point attribute,
and a geometry-nodes modifier (Mesh to Points, Set Material) so that the cloud shows
as points in the viewport and in renders.

A `.txt` is also the scene script's own format: one that reads as a script
(model_runtime.language.looks_like_script) becomes the scene's script and is built,
through the Load Script and Build Room operators, instead of failing as a cloud.
"""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np
from bpy.props import CollectionProperty, StringProperty
from bpy.types import FileHandler, Operator, OperatorFileListElement
from bpy_extras.io_utils import ImportHelper

from model_runtime import language

NODE_GROUP = "SceneScript Points"
MODIFIER = "SceneScript Points"
UP_PROPERTY = "scenescript_up"  # custom property: the axis the file's format defines as up ("z"), where it does
COLOR_ATTRIBUTE = "Col"
MATERIAL_COLOURED = "SceneScript Points"
MATERIAL_PLAIN = "SceneScript Points (no colour)"
EXTENSIONS = ".ply;.pcd;.xyz;.txt;.csv;.gz;.pts"
SCRIPT_SNIFF_BYTES = 64 * 1024  # enough lines to tell a script from a cloud; never the whole scan


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """Scan colours are sRGB; Blender's FLOAT_COLOR attributes hold linear values."""
    return np.where(c <= 0.04045, c / np.float32(12.92), ((c + np.float32(0.055)) / np.float32(1.055)) ** 2.4
                    ).astype(np.float32)


def cloud_mesh(name: str, cloud):
    """A mesh of `cloud`'s points only (no edges or faces), with its colours and confidence."""
    n = len(cloud.xyz)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(n)
    mesh.attributes["position"].data.foreach_set("vector", np.ascontiguousarray(cloud.xyz, np.float32).ravel())
    if cloud.colors is not None:
        rgba = np.ones((n, 4), np.float32)
        rgba[:, :3] = srgb_to_linear(cloud.colors)
        attr = mesh.color_attributes.new(COLOR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
        attr.data.foreach_set("color", rgba.ravel())
        mesh.color_attributes.active_color = attr
        mesh.color_attributes.render_color_index = mesh.color_attributes.active_color_index
    if cloud.confidence is not None:
        conf = mesh.attributes.new("confidence", "FLOAT", "POINT")
        conf.data.foreach_set("value", np.ascontiguousarray(cloud.confidence, np.float32))
    mesh.update()
    return mesh


def points_material(coloured: bool):
    """A material reading the colour attribute (or a plain grey for clouds without colour)."""
    name = MATERIAL_COLOURED if coloured else MATERIAL_PLAIN
    mat = bpy.data.materials.get(name)
    if mat is not None:
        return mat
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:  # Blender < 5 makes materials without nodes
        mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    bsdf = nodes.get("Principled BSDF")
    bsdf.inputs["Roughness"].default_value = 1.0
    if coloured:
        attr = nodes.new("ShaderNodeAttribute")
        attr.attribute_type = "GEOMETRY"
        attr.attribute_name = COLOR_ATTRIBUTE
        attr.location = (-300, 200)
        links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
    else:
        bsdf.inputs["Base Color"].default_value = (0.6, 0.6, 0.6, 1.0)
    mat.diffuse_color = (0.6, 0.6, 0.6, 1.0)
    return mat


def points_node_group():
    """Geometry nodes: Mesh to Points (radius from the modifier) → Set Material."""
    group = bpy.data.node_groups.get(NODE_GROUP)
    if group is not None and group.bl_idname == "GeometryNodeTree":
        return group
    group = bpy.data.node_groups.new(NODE_GROUP, "GeometryNodeTree")
    iface = group.interface
    iface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    radius = iface.new_socket("Radius", in_out="INPUT", socket_type="NodeSocketFloat")
    radius.default_value, radius.min_value = 0.01, 0.0
    iface.new_socket("Material", in_out="INPUT", socket_type="NodeSocketMaterial")
    iface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    nodes, links = group.nodes, group.links
    inp, out = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    to_points, set_mat = nodes.new("GeometryNodeMeshToPoints"), nodes.new("GeometryNodeSetMaterial")
    to_points.mode = "VERTICES"
    inp.location, to_points.location, set_mat.location, out.location = (-400, 0), (-150, 0), (100, 0), (350, 0)
    links.new(inp.outputs["Geometry"], to_points.inputs["Mesh"])
    links.new(inp.outputs["Radius"], to_points.inputs["Radius"])
    links.new(to_points.outputs["Points"], set_mat.inputs["Geometry"])
    links.new(inp.outputs["Material"], set_mat.inputs["Material"])
    links.new(set_mat.outputs["Geometry"], out.inputs["Geometry"])
    return group


def _input_id(group, name: str) -> str:
    return next(item.identifier for item in group.interface.items_tree
                if item.item_type == "SOCKET" and item.in_out == "INPUT" and item.name == name)


def set_point_radius(obj, radius: float) -> None:
    mod = obj.modifiers.get(MODIFIER)
    if mod is not None and mod.node_group is not None:
        mod[_input_id(mod.node_group, "Radius")] = float(radius)
        obj.update_tag()


def cloud_object(context, cloud, name: str, radius: float):
    """The cloud as a new object in the active collection, shown as points."""
    mesh = cloud_mesh(name, cloud)
    obj = bpy.data.objects.new(name, mesh)
    mod = obj.modifiers.new(MODIFIER, "NODES")
    mod.node_group = points_node_group()
    mod[_input_id(mod.node_group, "Material")] = points_material(cloud.colors is not None)
    set_point_radius(obj, radius)
    if cloud.up:  # the file's format says which axis is vertical; Reconstruct reads it from here
        obj[UP_PROPERTY] = cloud.up
    (context.collection or context.scene.collection).objects.link(obj)
    return obj


def is_script_file(path: Path) -> bool:
    """True for a .txt whose first lines read as a scene script (a cloud's are numbers)."""
    if path.suffix.lower() != ".txt":
        return False
    try:
        with open(path, "rb") as f:
            head = f.read(SCRIPT_SNIFF_BYTES)
    except OSError:
        return False  # the cloud reader says what is wrong with the file
    if b"\0" in head:
        return False
    return language.looks_like_script(head.decode("utf-8-sig", errors="replace"))


def _stem(path: Path) -> str:
    name = path.name
    for ext in (".gz", ".csv", ".ply", ".pcd", ".xyz", ".txt", ".pts"):
        name = name.removesuffix(ext)
    return name or path.name


class SCENESCRIPT_OT_import_pointcloud(Operator, ImportHelper):
    """Import a scan (PLY, PCD, XYZ/TXT/CSV, Aria semidense_points.csv.gz) as a point cloud;
    a .txt scene script becomes the scene's script and is built"""

    bl_idname = "scenescript.import_pointcloud"
    bl_label = "Import Point Cloud"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.ply;*.pcd;*.xyz;*.txt;*.csv;*.csv.gz;*.pts;*.gz", options={"HIDDEN"})
    files: CollectionProperty(type=OperatorFileListElement, options={"HIDDEN", "SKIP_SAVE"})
    directory: StringProperty(subtype="DIR_PATH", options={"HIDDEN", "SKIP_SAVE"})

    def invoke(self, context, event):
        if self.directory and self.files:  # dropped on the viewport: no file browser
            return self.execute(context)
        return ImportHelper.invoke(self, context, event)

    def _paths(self) -> list[Path]:
        if self.directory and len(self.files) and self.files[0].name:
            return [Path(self.directory) / f.name for f in self.files]
        return [Path(self.filepath)]

    def execute(self, context):
        from model_runtime.pointcloud import CloudReadError, read_cloud

        settings = context.scene.scenescript
        paths = self._paths()
        wm = context.window_manager
        wm.progress_begin(0, 2 * len(paths))
        imported, scripts = [], 0
        try:
            for step, path in enumerate(paths):
                if is_script_file(path):
                    scripts += self._load_and_build(context, path)
                    wm.progress_update(2 * step + 2)
                    continue
                try:
                    cloud = read_cloud(path)
                except CloudReadError as exc:  # nothing created for this file
                    self.report({"ERROR"}, str(exc))
                    continue
                wm.progress_update(2 * step + 1)
                for warning in cloud.warnings:
                    self.report({"WARNING"}, f"{path.name}: {warning}")
                obj = cloud_object(context, cloud, _stem(path), settings.point_size)
                imported.append((obj, len(cloud.xyz)))
                wm.progress_update(2 * step + 2)
        finally:
            wm.progress_end()
        if not imported:
            return {"FINISHED"} if scripts else {"CANCELLED"}
        for obj in context.view_layer.objects:
            obj.select_set(False)
        for obj, _ in imported:
            obj.select_set(True)
        context.view_layer.objects.active = imported[-1][0]
        settings.point_cloud = imported[-1][0]
        for obj, count in imported:
            self.report({"INFO"}, f"Imported {count:,} points as '{obj.name}'")
        return {"FINISHED"}

    def _load_and_build(self, context, path: Path) -> int:
        """Load `path` as the scene's script and build it; 1 if it was loaded, else 0.
        A script that does not build (a bad line, say) stays loaded, for the Text Editor."""
        # An operator called from Python raises RuntimeError with the errors it reported.
        try:
            loaded = bpy.ops.scenescript.load_script(filepath=str(path))
        except RuntimeError as exc:
            self.report({"ERROR"}, _first_error(exc))
            return 0
        if "FINISHED" not in loaded:
            return 0
        text = context.scene.scenescript.text
        try:
            built, why = "FINISHED" in bpy.ops.scenescript.build_room(), ""
        except RuntimeError as exc:
            built, why = False, f": {_first_error(exc)}"
        if built:
            self.report({"INFO"}, f"{path.name} is a scene script: loaded as '{text.name}' and built")
        else:
            self.report({"WARNING"}, f"{path.name} is a scene script, loaded as '{text.name}' but not built{why}")
        return 1


def _first_error(exc: RuntimeError) -> str:
    """The first message of an operator's RuntimeError ("Error: …" lines, one per report)."""
    lines = str(exc).strip().splitlines() or ["failed"]
    return lines[0].removeprefix("Error: ").strip()


class SCENESCRIPT_FH_pointcloud(FileHandler):
    bl_idname = "SCENESCRIPT_FH_pointcloud"
    bl_label = "SceneScript point cloud or script"
    bl_import_operator = "scenescript.import_pointcloud"
    bl_file_extensions = EXTENSIONS

    @classmethod
    def poll_drop(cls, context):
        return context.area is not None and context.area.type == "VIEW_3D"


def menu_import(self, context):
    self.layout.operator(SCENESCRIPT_OT_import_pointcloud.bl_idname, text="Point Cloud (SceneScript)")


_CLASSES = (SCENESCRIPT_OT_import_pointcloud, SCENESCRIPT_FH_pointcloud)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_import.append(menu_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
