"""Self-healing links: after a viewport edit, booleans and floors follow on their own.

Shift+D of a cutter (or of a wall with its cutters), deleting a cutter, undo, or moving
a wall in the viewport change a room without going through build.py. A
depsgraph_update_post handler notices, per room collection, when the set of its
SceneScript objects changed (ids, not a loop over every object of the file each
frame) or when a wall moved, and lets build.py re-wire the booleans (giving copies
fresh ids first) or remake the floors.
"""

from __future__ import annotations

import bpy
from bpy.app.handlers import persistent

from . import build

# Per room collection (session_uid): the last seen object set and wall placement.
_seen_objects: dict[int, frozenset] = {}
_seen_walls: dict[int, tuple] = {}


def _object_set(coll) -> frozenset:
    return frozenset((o.session_uid, o.scenescript.kind, o.scenescript.entity_id)
                     for o in coll.objects if o.scenescript.kind in ("WALL", "DOOR", "WINDOW", "BBOX"))


def _moved_walls(depsgraph) -> bool:
    return any(u.is_updated_transform and isinstance(u.id, bpy.types.Object)
               and u.id.scenescript.kind == "WALL" for u in depsgraph.updates)


def heal_room(coll, *, walls_moved: bool) -> None:
    """Bring one room's booleans and floors in line with its objects, if they changed."""
    key = coll.session_uid
    objects = _object_set(coll)
    if _seen_objects.get(key) != objects:
        if build.claim_fresh_ids(coll):
            objects = _object_set(coll)
        build.sync_booleans(coll)
        _seen_objects[key] = objects
    if walls_moved or key not in _seen_walls:
        moves = build.wall_moves(coll)
        if key in _seen_walls and _seen_walls[key] != moves:
            build.refresh_floors(coll)
        _seen_walls[key] = moves


@persistent
def heal_links(scene, depsgraph):
    if build.updates_are_suspended():
        return
    # Cheap exit: only object or collection changes can touch a room's links.
    if not (depsgraph.id_type_updated("OBJECT") or depsgraph.id_type_updated("COLLECTION")):
        return
    walls_moved = _moved_walls(depsgraph)
    with build.updates_suspended():
        for coll in [c for c in scene.collection.children_recursive if c.scenescript_room.is_room]:
            heal_room(coll, walls_moved=walls_moved)


def register():
    if heal_links not in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.append(heal_links)


def unregister():
    if heal_links in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(heal_links)
    _seen_objects.clear()
    _seen_walls.clear()
