"""Entities → Blender objects: one collection per script, one object per entity.

Geometry (slabs, cutters, rooms, frames) comes from `model_runtime.geometry`; this
module only turns its arrays into meshes, objects, modifiers and materials.

Each built object carries its parameters in `obj.scenescript` (see properties.py) and
the matrix it was placed with (`placed_matrix`), so that readback.py can tell a
viewport move from an untouched object. `rebuild_object` is what the parameters'
update callbacks call: it rebuilds one object (and what hangs on it) in place.
"""

from __future__ import annotations

import contextlib
from dataclasses import replace
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix, Vector

from model_runtime import geometry, language
from model_runtime.refine import confidence

from . import preferences, readback

CUT_PREFIX = "SceneScript cut "

# Plain, distinct defaults: (name, base colour).
MATERIALS = {
    "wall": ("SceneScript Wall", (0.82, 0.80, 0.76, 1.0)),
    "floor": ("SceneScript Floor", (0.45, 0.33, 0.22, 1.0)),
    "frame": ("SceneScript Frame", (0.20, 0.35, 0.60, 1.0)),
    "furniture": ("SceneScript Furniture", (0.75, 0.45, 0.20, 1.0)),
}

# ---------------------------------------------------------------------------------
# Guard: writing parameters from code must not fire the rebuild callbacks.

_suspended = 0


@contextlib.contextmanager
def updates_suspended():
    global _suspended
    _suspended += 1
    try:
        yield
    finally:
        _suspended -= 1


def updates_are_suspended() -> bool:
    return _suspended > 0


# ---------------------------------------------------------------------------------
# Small helpers


class _Created:
    """Everything a build makes, so that a failed build can remove it all again."""

    def __init__(self):
        self.ids: list = []

    def add(self, datablock):
        self.ids.append(datablock)
        return datablock

    def remove_all(self):
        alive = [d for d in self.ids if _is_alive(d)]
        if alive:
            bpy.data.batch_remove(alive)


def _is_alive(datablock) -> bool:
    try:
        datablock.name  # noqa: B018 - raises ReferenceError once removed
    except ReferenceError:
        return False
    return True


def frame_matrix(origin, yaw: float) -> Matrix:
    return Matrix.Translation(Vector(origin)) @ Matrix.Rotation(yaw, 4, "Z")


def _store_matrix(obj, matrix: Matrix):
    obj.scenescript.placed_matrix = [v for row in matrix for v in row]


def set_mesh(mesh, verts: np.ndarray, faces: list) -> None:
    """Replace the mesh's geometry with `verts` (n,3) and `faces` (lists of indices), flat-shaded."""
    mesh.clear_geometry()  # keeps the material slots
    verts = np.asarray(verts, np.float32).reshape(-1, 3)
    sizes = np.fromiter((len(f) for f in faces), np.int32, len(faces))
    loops = np.fromiter((i for f in faces for i in f), np.int32, int(sizes.sum()))
    mesh.vertices.add(len(verts))
    mesh.vertices.foreach_set("co", verts.ravel())
    mesh.loops.add(len(loops))
    mesh.loops.foreach_set("vertex_index", loops)
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int32))
    # Walls, floors and boxes are planar faces meeting at hard edges. A new mesh is
    # smooth-shaded (no sharp_face attribute): its normals would be averaged across the
    # 90° edges of an 8-vertex slab and show as gradients.
    mesh.update(calc_edges=True)
    mesh.shade_flat()


def get_material(key: str, created: _Created | None = None):
    name, colour = MATERIALS[key]
    mat = bpy.data.materials.get(name)
    if mat is None:
        mat = bpy.data.materials.new(name)
        if created is not None:
            created.add(mat)
        mat.diffuse_color = colour  # Workbench / solid view
        if mat.node_tree is None:  # Blender < 5 makes materials without nodes
            mat.use_nodes = True
        bsdf = mat.node_tree.nodes.get("Principled BSDF")
        if bsdf is not None:
            bsdf.inputs["Base Color"].default_value = colour
            bsdf.inputs["Roughness"].default_value = 0.8
    return mat


def _new_object(name: str, collection, created: _Created, materials=()):
    mesh = created.add(bpy.data.meshes.new(name))
    for mat in materials:
        mesh.materials.append(mat)
    obj = created.add(bpy.data.objects.new(name, mesh))
    collection.objects.link(obj)
    return obj


def object_name(entity) -> str:
    if isinstance(entity, language.Wall):
        return f"Wall {entity.id}"
    if isinstance(entity, language.Door):
        return f"Door {entity.id}"
    if isinstance(entity, language.Window):
        return f"Window {entity.id}"
    return f"Box {entity.id} {entity.cls}"


def _wanted_name(obj) -> str:
    p = obj.scenescript
    if p.kind in ("FLOOR", "CEILING"):
        return f"{p.kind.title()} {p.entity_id}"
    return object_name(language.parse_line(p.source_line))


def room_collection(obj):
    """The room collection an object was built into, or None."""
    for coll in obj.users_collection:
        if coll.scenescript_room.is_room:
            return coll
    return None


def room_collections(context) -> list:
    return [c for c in context.scene.collection.children_recursive if c.scenescript_room.is_room]


def find_room(context):
    """The room the user means: the active object's, else the current script's, else the only one."""
    obj = context.active_object
    if obj is not None:
        coll = room_collection(obj)
        if coll is not None:
            return coll
    rooms = room_collections(context)
    text = context.scene.scenescript.text
    if text is not None:
        for coll in rooms:
            if coll.scenescript_room.text_name == text.name:
                return coll
    return rooms[0] if len(rooms) == 1 else None


def room_objects(collection, kind: str | None = None) -> list:
    objs = [o for o in collection.objects if o.scenescript.kind != "NONE"]
    return [o for o in objs if kind is None or o.scenescript.kind == kind]


# ---------------------------------------------------------------------------------
# Writing parameters (never fires the update callbacks)


def write_params(obj, entity, order: int | None = None, source: bool = False) -> None:
    """Store `entity` in obj.scenescript; with `source`, it also becomes the source line."""
    p = obj.scenescript
    with updates_suspended():
        p.entity_id = entity.id
        if order is not None:
            p.order = order
        if isinstance(entity, language.Wall):
            p.kind = "WALL"
            p.a, p.b, p.height = entity.a, entity.b, entity.height
        elif isinstance(entity, language.Opening):
            p.kind = "DOOR" if isinstance(entity, language.Door) else "WINDOW"
            p.wall0_id, p.wall1_id = entity.wall0_id, entity.wall1_id
            p.position, p.width, p.height = entity.position, entity.width, entity.height
        else:
            p.kind = "BBOX"
            p.class_name = entity.cls
            p.position, p.angle_z, p.scale = entity.position, entity.angle_z, entity.scale
        value = confidence(entity)
        p.confidence = -1.0 if value is None else min(1.0, max(0.0, value))
        if source:
            p.source_line = language.format_line(entity)


# ---------------------------------------------------------------------------------
# Placing one object: mesh, transform, parameters


def place_wall(obj, wall: language.Wall, extent, outer_ends=None) -> None:
    """The wall's slab in its frame; `outer_ends` (geometry.wall_joints) mitres a room's wall."""
    origin, yaw, _ = geometry.wall_frame(wall)
    set_mesh(obj.data, geometry.wall_solid(wall, extent, outer_ends), geometry.BOX_FACES)
    matrix = frame_matrix(origin, yaw)
    obj.matrix_world = matrix
    _store_matrix(obj, matrix)
    with updates_suspended():
        obj.scenescript.extent = extent


def place_cutter(obj, opening, walls: dict, extents: dict, wall_objects: dict) -> None:
    """The opening's cutter: its mesh in the opening frame, a locked child of wall0."""
    set_mesh(obj.data, geometry.cutter_solid(opening, walls, extents), geometry.BOX_FACES)
    matrix = frame_matrix(opening.position, geometry.opening_yaw(opening, walls))
    parent = wall_objects.get(opening.wall0_id)
    obj.parent = parent
    obj.matrix_parent_inverse = Matrix.Identity(4)
    if parent is not None:
        # The parent's own world matrix, fresh even before the depsgraph has run.
        obj.matrix_basis = readback.world_matrix(parent).inverted() @ matrix
    else:
        obj.matrix_basis = matrix
    _store_matrix(obj, matrix)
    obj.display_type = "WIRE"
    obj.hide_render = True
    obj.lock_rotation = (True, True, True)
    obj.lock_scale = (True, True, True)
    obj.visible_shadow = False


def place_bbox(obj, box: language.BBox) -> None:
    set_mesh(obj.data, geometry.bbox_solid(box), geometry.BOX_FACES)
    matrix = frame_matrix(box.position, box.angle_z)
    obj.matrix_world = matrix
    _store_matrix(obj, matrix)


def sync_booleans(collection) -> None:
    """Give every wall exactly one Boolean DIFFERENCE per opening that pierces it."""
    solver = collection.scenescript_room.solver
    walls = {o.scenescript.entity_id: o for o in room_objects(collection, "WALL")}
    wanted: dict = {w: [] for w in walls.values()}
    for cutter in room_objects(collection, "DOOR") + room_objects(collection, "WINDOW"):
        p = cutter.scenescript
        for wid in {p.wall0_id, p.wall1_id}:
            if wid >= 0 and wid in walls:
                wanted[walls[wid]].append(cutter)
    for wall_obj, cutters in wanted.items():
        want = {CUT_PREFIX + str(c.scenescript.entity_id): c for c in cutters}
        for mod in list(wall_obj.modifiers):
            # A deleted cutter leaves its modifier pointing at nothing: drop it too.
            dangling = mod.type == "BOOLEAN" and mod.operand_type == "OBJECT" and mod.object is None
            if (mod.name.startswith(CUT_PREFIX) and mod.name not in want) or dangling:
                wall_obj.modifiers.remove(mod)
        for name, cutter in sorted(want.items()):
            mod = wall_obj.modifiers.get(name) or wall_obj.modifiers.new(name, "BOOLEAN")
            mod.operation = "DIFFERENCE"
            mod.operand_type = "OBJECT"
            mod.object = cutter
            mod.solver = solver
            if solver == "EXACT":
                mod.material_mode = "TRANSFER"  # the cut faces take the frame material
            mod.show_in_editmode = False


def _room_meshes(room: geometry.Room, ceiling: bool):
    n = len(room.polygon)
    floor = np.column_stack([room.polygon, np.full(n, room.floor)])
    yield "FLOOR", floor, [list(range(n))]  # counter-clockwise: faces up
    if ceiling:
        top = np.column_stack([room.polygon, np.full(n, room.ceiling)])
        yield "CEILING", top, [list(range(n))[::-1]]  # reversed: faces down


def build_floors(collection, walls: list, created: _Created | None = None) -> None:
    """(Re)make the floor and ceiling of every closed loop of walls."""
    created = created or _Created()
    old = room_objects(collection, "FLOOR") + room_objects(collection, "CEILING")
    if old:
        meshes = [o.data for o in old]
        bpy.data.batch_remove(old)
        bpy.data.batch_remove([m for m in meshes if m.users == 0])
    ceiling = collection.scenescript_room.ceiling
    floor_mat = get_material("floor", created)
    wall_mat = get_material("wall", created)
    for index, room in enumerate(geometry.find_rooms(walls)):
        for kind, verts, faces in _room_meshes(room, ceiling):
            name = f"{kind.title()} {index}"
            obj = _new_object(name, collection, created, [floor_mat if kind == "FLOOR" else wall_mat])
            set_mesh(obj.data, verts, faces)
            with updates_suspended():
                obj.scenescript.kind = kind
                obj.scenescript.entity_id = index
                obj.scenescript.order = index


# ---------------------------------------------------------------------------------
# The whole room


def build_room(context, scene: language.Scene, *, name: str, thickness: float = 0.1, ceiling: bool = False,
               solver: str = "EXACT", text_name: str = "") -> bpy.types.Collection:
    """Build `scene` into a collection called `name`, replacing an earlier build of that name.

    Everything is built into new datablocks first; the old build is removed only once
    the new one is complete, and on any error everything new is removed again, so the
    scene is either the new room or exactly what it was.
    """
    created = _Created()
    try:
        coll = created.add(bpy.data.collections.new(name + " (building)"))
        room = coll.scenescript_room
        room.is_room = True
        room.text_name = text_name
        room.thickness = thickness
        room.ceiling = ceiling
        room.solver = solver

        walls = scene.wall_by_id()
        extents = geometry.wall_extents(scene.walls, thickness)
        joints = geometry.wall_joints(scene.walls, extents)
        wall_mat, frame_mat = get_material("wall", created), get_material("frame", created)
        wall_objects = {}
        for order, wall in enumerate(scene.walls):
            obj = _new_object(object_name(wall), coll, created, [wall_mat, frame_mat])
            write_params(obj, wall, order, source=True)
            place_wall(obj, wall, extents[wall.id], joints.get(wall.id))
            wall_objects[wall.id] = obj
        for order, opening in enumerate(scene.openings):
            obj = _new_object(object_name(opening), coll, created, [frame_mat])
            write_params(obj, opening, order, source=True)
            place_cutter(obj, opening, walls, extents, wall_objects)
        sync_booleans(coll)
        if not preferences.get(context).show_cutters:
            for obj in room_objects(coll, "DOOR") + room_objects(coll, "WINDOW"):
                obj.hide_viewport = True
        build_floors(coll, scene.walls, created)
        furniture = get_material("furniture", created)
        for order, box in enumerate(scene.bboxes):
            obj = _new_object(object_name(box), coll, created, [furniture])
            write_params(obj, box, order, source=True)
            place_bbox(obj, box)
        _swap_in(context, coll, name)
    except BaseException:
        created.remove_all()
        raise
    return coll


def _swap_in(context, coll, name: str) -> None:
    """Remove the previous build called `name`, then give the new one its names and place."""
    old = bpy.data.collections.get(name)
    parents = []
    old_colors = False
    if old is not None and old.scenescript_room.is_room:
        old_colors = old.scenescript_room.confidence_colors
        parents = [c for c in bpy.data.collections if old.name in c.children]
        for scene in bpy.data.scenes:
            if old.name in scene.collection.children:
                parents.append(scene.collection)
        remove_room(old)
    coll.name = name
    for obj in coll.objects:  # the old objects held these names until now
        obj.name = obj.data.name = _wanted_name(obj)
    if old_colors:  # a rebuilt room keeps showing what the artist chose to see
        coll.scenescript_room.confidence_colors = True  # its update colours the new objects
    for parent in parents or [context.scene.collection]:
        parent.children.link(coll)


def remove_room(collection) -> None:
    """Delete a built room: its objects, their meshes, the collection."""
    objs = list(collection.all_objects)
    meshes = {o.data for o in objs if o.type == "MESH"}
    bpy.data.batch_remove(objs)
    bpy.data.batch_remove([m for m in meshes if m.users == 0])
    bpy.data.collections.remove(collection)


def room_name_for(text) -> str:
    """The collection name of a script's room: the Text's name without its extension."""
    return Path(text.name).stem or text.name


# ---------------------------------------------------------------------------------
# Confidence colours: which walls and openings the scan supports, at a glance

NO_CONFIDENCE_COLOR = (0.5, 0.5, 0.5, 1.0)  # grey: the script says nothing
PLAIN_COLOR = (1.0, 1.0, 1.0, 1.0)  # Blender's default object colour


def confidence_color(value: float) -> tuple[float, float, float, float]:
    """Red at 0, yellow at 0.5, green at 1; grey for unknown (a negative value)."""
    if value < 0:
        return NO_CONFIDENCE_COLOR
    value = min(1.0, value)
    return (min(1.0, 2.0 * (1.0 - value)), min(1.0, 2.0 * value), 0.0, 1.0)


def show_confidence(context, collection, on: bool) -> None:
    """Colour (or un-colour) the room's walls and openings by confidence; with a 3D
    viewport, its solid shading shows object colours while any room is coloured."""
    for obj in room_objects(collection):
        if obj.scenescript.kind in ("WALL", "DOOR", "WINDOW"):
            obj.color = confidence_color(obj.scenescript.confidence) if on else PLAIN_COLOR
    window_manager = getattr(context, "window_manager", None)
    for window in (window_manager.windows if window_manager is not None else ()):  # none headless
        for area in window.screen.areas:
            if area.type != "VIEW_3D":
                continue
            shading = area.spaces.active.shading
            if on:
                shading.color_type = "OBJECT"
            elif shading.color_type == "OBJECT" and not any(
                    c.scenescript_room.confidence_colors for c in room_collections(context)):
                shading.color_type = "MATERIAL"
            area.tag_redraw()


# ---------------------------------------------------------------------------------
# Rebuilding one object after a parameter edit


def _mesh_is(mesh, verts: np.ndarray) -> bool:
    """True if the mesh already holds these vertices (to float32 precision)."""
    if len(mesh.vertices) != len(verts):
        return False
    co = np.empty(len(verts) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    return bool(np.allclose(co.reshape(-1, 3), verts, rtol=0, atol=1e-5))


def rebuild_object(obj) -> None:
    """Rebuild `obj` from its parameters (plus any viewport move since it was placed).

    A wall also re-places the cutters that hang on it, refreshes the slabs of walls
    whose shape changed (their share of a gap, or a mitre at a corner with it), the
    booleans and the floors; an opening refreshes its cutter and the booleans of its
    walls; a box its mesh.
    """
    coll = room_collection(obj)
    if coll is None:
        return
    kind = obj.scenescript.kind
    scene = readback.read_scene(coll)
    walls = scene.wall_by_id()
    by_id = {o.scenescript.entity_id: o for o in room_objects(coll) if o.scenescript.kind in
             ("WALL", "DOOR", "WINDOW", "BBOX")}
    entity = next((e for e in scene.entities if e.id == obj.scenescript.entity_id), None)
    if entity is None:
        return
    wall_objects = {wid: by_id[wid] for wid in walls if wid in by_id}
    extents = geometry.wall_extents(scene.walls, coll.scenescript_room.thickness)

    if kind == "WALL":
        joints = geometry.wall_joints(scene.walls, extents)
        for wall in scene.walls:
            other = wall_objects[wall.id]
            solid = geometry.wall_solid(wall, extents[wall.id], joints.get(wall.id))
            if other is obj or not _mesh_is(other.data, solid):
                write_params(other, wall)
                place_wall(other, wall, extents[wall.id], joints.get(wall.id))
        for opening in scene.openings:  # cutters: world placement kept, parent re-placed
            write_params(by_id[opening.id], opening)
            place_cutter(by_id[opening.id], opening, walls, extents, wall_objects)
        sync_booleans(coll)
        build_floors(coll, scene.walls)
    elif kind in ("DOOR", "WINDOW"):
        write_params(obj, entity)
        place_cutter(obj, entity, walls, extents, wall_objects)
        sync_booleans(coll)
    elif kind == "BBOX":
        write_params(obj, entity)
        place_bbox(obj, entity)


# ---------------------------------------------------------------------------------
# Healing links after viewport edits (duplicate, delete, move): see handlers.py


def claim_fresh_ids(collection) -> bool:
    """Give each viewport copy (Shift+D: same id as its original) the id readback gives it.

    readback.read_scene decides the fresh ids; here each copy is matched to the fresh
    entity that is its own read-back with that id, so the rule lives in one place.
    A copied opening whose parent wall was copied with it moves onto that copy.
    Returns True if anything was renumbered.
    """
    objs = [o for o in collection.all_objects if o.scenescript.kind in ("WALL", "DOOR", "WINDOW", "BBOX")]
    ids = [o.scenescript.entity_id for o in objs]
    if len(set(ids)) == len(ids):
        return False
    scene = readback.read_scene(collection)
    fresh = [e for e in scene.entities if e.id not in set(ids)]
    originals: dict = {}  # id → the object keeping it: the first by name, as readback does
    for obj in sorted(objs, key=lambda o: o.name):
        originals.setdefault(obj.scenescript.entity_id, obj)
    copies = [o for o in objs if originals[o.scenescript.entity_id] is not o]
    copies.sort(key=lambda o: (o.scenescript.kind != "WALL", o.name))  # walls first: openings follow them
    for obj in copies:
        mine = readback.read_entity(obj)
        match = next((e for e in fresh if type(e) is type(mine) and replace(mine, id=e.id) == e), None)
        if match is None:
            continue
        fresh.remove(match)
        p = obj.scenescript
        with updates_suspended():
            p.entity_id = match.id
            if p.kind in ("DOOR", "WINDOW") and obj.parent is not None and obj.parent.scenescript.kind == "WALL":
                p.wall0_id = obj.parent.scenescript.entity_id
        _renumber_source(obj, match.id)
        if bpy.data.objects.get(_wanted_name(obj)) is None:
            obj.name = _wanted_name(obj)
    return True


def _renumber_source(obj, new_id: int) -> None:
    """The copy's source line: its original's line with the new id (and wall), so that an
    untouched copy still reads back through readback's placed-matrix rule."""
    p = obj.scenescript
    try:
        entity = language.parse_line(p.source_line) if p.source_line else None
    except ValueError:
        entity = None
    if entity is None:
        return
    changes = {"id": new_id}
    if isinstance(entity, language.Opening):
        changes["wall0_id"] = p.wall0_id
    with updates_suspended():
        p.source_line = language.format_line(replace(entity, **changes))


def wall_moves(collection) -> tuple:
    """Where each wall stands against where it was placed: a key that changes when one moves."""
    key = []
    for obj in room_objects(collection, "WALL"):
        moved = readback.world_matrix(obj) @ readback.placed_matrix(obj).inverted_safe()
        key.append((obj.scenescript.entity_id, tuple(round(v, 5) for row in moved for v in row)))
    return tuple(sorted(key))


def refresh_floors(collection) -> None:
    """Floors (and ceilings) from the walls as they stand now, moved ones included."""
    build_floors(collection, readback.read_scene(collection).walls)
