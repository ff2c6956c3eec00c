"""Blender objects → entities: the way back from a built (and perhaps edited) room.

An object's entity is its parameters (`obj.scenescript`), moved by whatever the user
did to the object in the viewport since it was placed (its world matrix against the
`placed_matrix` stored at build time). Values within float32 noise of the line the
object was built from are that line's values, so an untouched room reads back to
exactly its script; a value that really changed is rounded to the micrometre.
"""

from __future__ import annotations

import math
from dataclasses import replace

from mathutils import Matrix, Vector

from model_runtime import language

_KINDS = {"WALL": language.Wall, "DOOR": language.Door, "WINDOW": language.Window, "BBOX": language.BBox}
_ORDER = {"WALL": 0, "DOOR": 1, "WINDOW": 2, "BBOX": 3}


def world_matrix(obj) -> Matrix:
    """The object's world matrix from its loc/rot/scale and parents, fresh even
    before the depsgraph has run (obj.matrix_world lags behind edits from Python)."""
    matrix = obj.matrix_basis.copy()
    if obj.parent is not None:
        matrix = world_matrix(obj.parent) @ obj.matrix_parent_inverse @ matrix
    return matrix


def placed_matrix(obj) -> Matrix:
    flat = list(obj.scenescript.placed_matrix)
    return Matrix([flat[0:4], flat[4:8], flat[8:12], flat[12:16]])


def _source_entity(obj):
    p = obj.scenescript
    if not p.source_line:
        return None
    try:
        entity = language.parse_line(p.source_line)
    except ValueError:
        return None
    return entity if type(entity) is _KINDS[p.kind] and entity.id == p.entity_id else None


def _settle(value: float, original: float | None) -> float:
    """The original value if `value` is float32 noise away from it, else `value` to the µm."""
    if original is not None and math.isclose(value, original, rel_tol=1e-6, abs_tol=1e-5):
        return original
    return round(float(value), 6) + 0.0  # + 0.0 turns -0.0 into 0.0


def _settle3(values, originals) -> tuple[float, float, float]:
    originals = originals if originals is not None else (None, None, None)
    return tuple(_settle(v, o) for v, o in zip(values, originals))


def _axis_scale(world: Matrix, placed: Matrix, axis: int) -> float:
    """How much the user stretched the object along its own `axis` since placing it."""
    before = placed.col[axis].xyz.length
    return world.col[axis].xyz.length / before if before else 1.0


def read_entity(obj):
    """One built object → its entity; None for floors, ceilings and foreign objects."""
    p = obj.scenescript
    if p.kind not in _KINDS:
        return None
    source = _source_entity(obj)
    world, placed = world_matrix(obj), placed_matrix(obj)
    try:
        moved = world @ placed.inverted()
    except ValueError:  # a degenerate stored matrix: trust the parameters alone
        moved, world, placed = Matrix.Identity(4), Matrix.Identity(4), Matrix.Identity(4)
    src = source  # shorter below
    extra = dict(src.extra) if src is not None else {}

    if p.kind == "WALL":
        a, b = moved @ Vector(p.a), moved @ Vector(p.b)
        entity = language.Wall(
            id=p.entity_id,
            a=_settle3(a, src and src.a), b=_settle3(b, src and src.b),
            height=_settle(p.height * _axis_scale(world, placed, 2), src and src.height),
            thickness=src.thickness if src is not None else 0.0, extra=extra)
    elif p.kind in ("DOOR", "WINDOW"):
        entity = _KINDS[p.kind](
            id=p.entity_id, wall0_id=p.wall0_id, wall1_id=p.wall1_id,
            position=_settle3(moved @ Vector(p.position), src and src.position),
            width=_settle(p.width * _axis_scale(world, placed, 0), src and src.width),
            height=_settle(p.height * _axis_scale(world, placed, 2), src and src.height),
            extra=extra)
    else:
        turn = moved.to_euler().z if moved.col[0].xyz.length else 0.0
        scale = [p.scale[i] * _axis_scale(world, placed, i) for i in range(3)]
        entity = language.BBox(
            id=p.entity_id, cls=p.class_name or (src.cls if src else "box"),
            position=_settle3(moved @ Vector(p.position), src and src.position),
            angle_z=_settle(p.angle_z + turn, src and src.angle_z),
            scale=_settle3(scale, src and src.scale), extra=extra)
    if src is not None and replace(entity, line=src.line) == src:
        return src  # untouched: exactly its line
    return entity


def read_scene(collection) -> language.Scene:
    """Every entity of a built room, walls/doors/windows/boxes each in build order.

    An object duplicated in the viewport (Shift+D) carries its original's id; the
    copy becomes a new entity of its kind with the next free id, so the script stays
    valid and the copy is not lost.
    """
    objs = [o for o in collection.all_objects if o.scenescript.kind in _KINDS]
    objs.sort(key=lambda o: (_ORDER[o.scenescript.kind], o.scenescript.order, o.scenescript.entity_id,
                             o.name))  # by name: the original "Window 2000" before "Window 2000.001"
    entities = [e for e in (read_entity(o) for o in objs) if e is not None]
    taken = {e.id for e in entities}
    seen: set[int] = set()
    for i, entity in enumerate(entities):
        if entity.id in seen:
            fresh = max(e.id for e in entities if type(e) is type(entity)) + 1
            while fresh in taken:
                fresh += 1
            entities[i] = entity = replace(entity, id=fresh)
            taken.add(fresh)
        seen.add(entity.id)
    return language.Scene.from_entities(entities)
