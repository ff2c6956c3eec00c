"""The model-free reconstruction (`predict --method geometric`): walls, rooms and
openings from the points alone.

    points (z up, floor at 0, main walls along x and y: the canonical frame)
      ──directions──▶ the two wall families (the axes, or one of them slanted)
      ──rooms──▶ in coordinates where both families are axis-aligned: wall faces, the
                cells they cut the plan into, free space, rooms, each room's loop of
                walls (partitions come out as two parallel walls); a scan that closes
                no room gives the stretches of wall it shows, each on its own
      ──refine──▶ the same fitting the network's layout gets (model_runtime.refine):
                exact wall lines, corners, base and top, confidences
      ──openings──▶ holes in each wall's faces: doors (from the floor) and windows,
                a door through a partition as one door of both walls, fitted by refine's
                hole finding

It is exact where the points are, and knows nothing the points do not show: walls
of two directions only (a third direction is missed), a wall seen from neither side
is missing, and a hole in the points (glass, a missing patch) can read as a window.
numpy only: it runs in Blender.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..language import Scene, Wall

FREE_WALL_CONFIDENCE = 0.3  # a wall of no room is kept only if the points cover this much of it
from ..refine import RefineOptions, confidence, refine_scene
from ..refine.grid import within_extent
from .directions import from_oblique, to_oblique, wall_normals
from .corners import cut_corners
from .openings import find_openings
from .partitions import separate_shared_lines
from .rooms import ceiling_map, face_lines, free_walls, room_cells, room_loops, wall_edges, walls_of_rooms


@dataclass
class GeometricReport:
    lines: int = 0
    rooms: int = 0
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"lines": self.lines, "rooms": self.rooms}


def reconstruct(xyz: np.ndarray) -> tuple[Scene, GeometricReport]:
    """A scene (in the points' frame) from the points alone."""
    report = GeometricReport()
    xyz = within_extent(xyz)
    if len(xyz) < 100:
        report.notes.append("too few points for a geometric reconstruction")
        return Scene(), report
    ceiling = ceiling_map(xyz)
    normals = wall_normals(xyz[(xyz[:, 2] > 1.0) & (xyz[:, 2] < ceiling - 0.06), :2])  # walls, not the ceiling
    oblique = np.c_[to_oblique(xyz[:, :2], normals), xyz[:, 2]]  # both wall families along the axes here
    xs, ys = face_lines(oblique, ceiling)
    report.lines = len(xs) + len(ys)
    grid = wall_edges(oblique, xs, ys, ceiling)
    labels = room_cells(grid)
    loops = room_loops(grid, labels)
    flat = (xyz[:, 2] < 0.08) | (xyz[:, 2] > ceiling - 0.08)  # floor and ceiling: they run up to each room's own faces
    loops = separate_shared_lines(loops, oblique[flat, :2])
    top = (xyz[:, 2] > ceiling - 0.7) & (xyz[:, 2] < ceiling - 0.06)  # walls reach up there; furniture rarely
    loops = cut_corners(loops, oblique[top, :2])
    report.rooms = len(loops)
    heights = _room_heights(oblique, ceiling, grid.xs, grid.ys, labels)
    loops = [[tuple(p) for p in from_oblique(np.array(loop), normals)] for loop in loops]
    if np.linalg.det(normals) < 0:  # a mirroring map reverses the loops: keep them counter-clockwise
        loops = [loop[::-1] for loop in loops]
    walls = walls_of_rooms(loops, heights)
    if not walls:  # a partial scan (a walk that closed no room): the walls it shows, each on its own
        top = float(np.median(ceiling))
        for a, b in free_walls(grid, labels):
            (ax, ay), (bx, by) = from_oblique(np.array([a, b]), normals)
            walls.append(Wall(id=len(walls), a=(float(ax), float(ay), 0.0), b=(float(bx), float(by), 0.0), height=top))
    if not walls:
        report.notes.append("no walls found in the points")
        return Scene(), report
    if not loops:
        report.notes.append("no closed room found in the points: walls only")
    scene = Scene(walls=walls)
    scene, _ = refine_scene(scene, xyz, RefineOptions(band=0.08))
    if not loops:  # walls on their own must stand on their points: noise makes lines too
        scene = Scene(walls=[w for w in scene.walls if (confidence(w) or 0.0) >= FREE_WALL_CONFIDENCE])
        if not scene.walls:
            report.notes.append("no walls found in the points")
            return Scene(), report
    scene = find_openings(scene, xyz)
    return scene, report


def _room_heights(xyz, ceiling, xs, ys, labels) -> list[float]:
    """Each room's ceiling: the median ceiling height over its points."""
    if labels.size == 0 or labels.max() < 0:
        return []
    i = np.clip(np.searchsorted(xs, xyz[:, 0]) - 1, 0, len(xs) - 2)
    j = np.clip(np.searchsorted(ys, xyz[:, 1]) - 1, 0, len(ys) - 2)
    room = labels[i, j]
    heights = []
    for r in range(int(labels.max()) + 1 if labels.size else 0):
        values = ceiling[room == r]
        heights.append(float(np.median(values)) if len(values) else 2.5)
    return heights
