"""Ray casting over evaluated meshes, shared by the build and export tests."""

import bpy
from mathutils.bvhtree import BVHTree


def world_bvh(objects) -> BVHTree:
    """One ray-casting tree over the evaluated meshes of `objects` (modifiers applied), in world space."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    verts, polys = [], []
    for obj in objects:
        evaluated = obj.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        offset = len(verts)
        verts += [evaluated.matrix_world @ v.co for v in mesh.vertices]
        polys += [[offset + i for i in p.vertices] for p in mesh.polygons]
        evaluated.to_mesh_clear()
    return BVHTree.FromPolygons(verts, polys)
