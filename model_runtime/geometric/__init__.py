"""The model-free reconstruction (`predict --method geometric`): walls, rooms and
openings from the points alone.

    points (z up, floor at 0, main walls along x and y: the canonical frame; thinned to
    STRUCTURE_POINTS for the rooms and walls, all of them for the openings)
      ──directions──▶ the two wall families (the axes, or one of them slanted)
      ──rooms──▶ in coordinates where both families are axis-aligned: wall faces, the
                cells they cut the plan into, free space, rooms, each room's loop of
                walls (partitions come out as two parallel walls); a scan that closes
                no room gives the stretches of wall it shows, each on its own
      ──partitions──▶ a room standing on its neighbour's face of a partition seen
                from one side moves onto its own face (where its floor begins)
      ──corners──▶ square corners the points show cut by a diagonal wall are cut
      ──refine──▶ the same fitting the network's layout gets (model_runtime.refine):
                exact wall lines, corners, confidences; each room's walls stand on
                its floor and reach its ceiling, read over the whole room
      ──openings──▶ holes in each wall's faces: doors (from the floor) and windows,
                a door through a partition as one door of both walls, fitted by refine's
                hole finding; then a room's walls the points barely cover, holding
                none, go (never seen: their rooms are left open), as do stubs

It is exact where the points are, and knows nothing the points do not show: walls
of two directions, and a third only as a cut corner; a wall seen from neither side
is missing; a window is a hole whose reveal shows, so glass seen as a missing patch
with no reveal is missed.
numpy only: it runs in Blender.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .. import geometry
from ..language import Scene, Wall
from ..refine import RefineOptions, confidence, refine_scene
from ..refine.fitting import histogram_peaks, level_of
from ..refine.grid import thinned, within_extent
from ..refine.walls import floor_and_ceiling_peaks
from .corners import cut_corners
from .directions import from_oblique, to_oblique, wall_normals
from .openings import faces_behind, find_openings
from .partitions import separate_shared_lines
from .rooms import FLOOR_Z, ceiling_map, face_lines, free_walls, room_cells, room_loops, wall_edges, walls_of_rooms

CEILING_ABOVE = 1.8  # m: no ceiling is lower
CEILING_SHARE = 0.3  # of the strongest level above CEILING_ABOVE, for the highest to be the ceiling
FREE_WALL_CONFIDENCE = 0.3  # a wall of no room is kept only if the points cover this much of it
CORNER_BAND = 1.4  # m below the ceiling: the points a cut corner's diagonal is looked for in (a short diagonal
# has few points in a sparse scan's top 0.7 m, and the vote for its line holds against the odd cabinet top)
STRUCTURE_POINTS = 80_000  # a denser scan is thinned to this many (a fixed draw) for its rooms and walls: the
# histograms and votes they are read from need no more (dev scans: the same figures); its openings take every point
STUB_LENGTH = 1.2  # m: a wall shorter than this left with an open end is a stub (`_without_stubs`), as is one
# the points cover less than FREE_WALL_CONFIDENCE
END_TOUCH = 0.02  # m: two walls' ends this close meet
UNSEEN_WALL = 0.1  # a room's wall the points cover less than this much of was never seen (`_unseen_walls`)…
UNSEEN_SHARE = 0.2  # …if that is also less than this share of the median wall's cover
MEASURED_BAND = 0.14  # m: how far from a measured face line the refinement looks for its surface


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
    full, xyz = xyz, thinned(xyz, STRUCTURE_POINTS)
    ceiling, room_ceiling = ceiling_map(xyz)
    normals = wall_normals(xyz[(xyz[:, 2] > 1.0) & (xyz[:, 2] < ceiling - 0.06), :2])  # walls, not the ceiling
    oblique = np.c_[to_oblique(xyz[:, :2], normals), xyz[:, 2]]  # both wall families along the axes here
    xs, ys = face_lines(oblique, ceiling)
    report.lines = len(xs) + len(ys)
    grid = wall_edges(oblique, xs, ys, ceiling, room_ceiling)
    labels = room_cells(grid, oblique[np.abs(xyz[:, 2]) < FLOOR_Z, :2])
    loops = room_loops(grid, labels)
    flat = (xyz[:, 2] < 0.08) | (xyz[:, 2] > ceiling - 0.08)  # floor and ceiling: they run up to each room's own faces
    loops = separate_shared_lines(loops, oblique[flat, :2])
    upper = (xyz[:, 2] > ceiling - CORNER_BAND) & (xyz[:, 2] < ceiling - 0.06)  # walls reach up there; most furniture not
    loops = cut_corners(loops, oblique[upper, :2])
    report.rooms = len(loops)
    levels = _room_levels(oblique, ceiling, grid.xs, grid.ys, labels)
    loops = [[tuple(p) for p in from_oblique(np.array(loop), normals)] for loop in loops]
    if np.linalg.det(normals) < 0:  # a mirroring map reverses the loops: keep them counter-clockwise
        loops = [loop[::-1] for loop in loops]
    walls = walls_of_rooms(loops, levels)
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
    # Walls of rooms keep their room's floor and ceiling (read over its whole area, surer than beside each wall).
    scene, _ = refine_scene(scene, xyz, RefineOptions(band=MEASURED_BAND, measured=True, keep_levels=bool(loops)))
    if not loops:  # walls on their own must stand on their points: noise makes lines too
        scene = Scene(walls=[w for w in scene.walls if (confidence(w) or 0.0) >= FREE_WALL_CONFIDENCE])
        if not scene.walls:
            report.notes.append("no walls found in the points")
            return Scene(), report
    scene = find_openings(scene, full)
    if loops:
        unseen = _unseen_walls(scene)
        scene = _without_stubs(replace(scene, walls=[w for w in scene.walls if w.id not in unseen]))
    return scene, report


def _unseen_walls(scene: Scene) -> set[int]:
    """The ids of the walls of rooms that the scan never saw: the points cover less than
    UNSEEN_WALL of each — and less than UNSEEN_SHARE of the median wall's cover, for a
    sparse scan covers all its walls thinly — and it holds no door or window and is no
    face of a partition whose other face is seen (a wall parallel behind it). The free
    space that closed a room's loop there was a stretch the scan never saw, which
    furniture or a doorway let the room's free space run into, and the wall is a guess.
    Their rooms are left open: a user is shown the walls the scan saw, not a room closed
    by a guess. (Measured on the development scenes: with them and the stubs they left
    open, 46 walls went, 1 of them a wall of the scan's; walls' F1 +0.004 to +0.013 on
    each set, +0.008 to +0.012 with 1 cm more noise or 70 % or 85 % of the points; doors
    and windows unchanged. A partition's barely scanned face kept, the real lidar scan
    keeps the partitions between its rooms; with the median's share, the Aria walk keeps
    its room, whose walls the points all cover under 0.2.)"""
    held = {i for o in scene.doors + scene.windows for i in o.wall_ids}
    cover = {w.id: c for w in scene.walls if (c := confidence(w)) is not None}  # unrefined walls are not judged
    if not cover:
        return set()
    below = min(UNSEEN_WALL, UNSEEN_SHARE * float(np.median(list(cover.values()))))
    return {w.id for w in scene.walls if cover.get(w.id, 1.0) < below and w.id not in held
            and not faces_behind(w, scene.walls)}


def _without_stubs(scene: Scene) -> Scene:
    """The scene without its stubs: walls with an end that meets no other wall's end
    (within END_TOUCH), holding no door or window, that are shorter than STUB_LENGTH or
    that the points cover less than a wall of no room must be (FREE_WALL_CONFIDENCE).
    Every room's loop is closed; the refinement leaves a wall open where the walls it
    joined moved onto other surfaces — the pieces of a strip between two faces, say,
    taken for a room (measured on the development scenes: of the 16 such walls under
    STUB_LENGTH none was a wall of the scan's, nor of the 4 longer ones barely covered,
    while of the 7 others three were exact)."""
    ends = [p[:2] for w in scene.walls for p in (w.a, w.b)]
    held = {i for o in scene.doors + scene.windows for i in o.wall_ids}

    def open_end(p) -> bool:
        return sum(math.dist(p[:2], e) < END_TOUCH for e in ends) < 2  # itself, and another wall's

    stubs = {w.id for w in scene.walls if w.id not in held and (geometry.wall_vector(w)[1] < STUB_LENGTH
             or (confidence(w) or 0.0) < FREE_WALL_CONFIDENCE) and (open_end(w.a) or open_end(w.b))}
    return replace(scene, walls=[w for w in scene.walls if w.id not in stubs]) if stubs else scene


def _room_levels(xyz, ceiling, xs, ys, labels) -> list[tuple[float, float]]:
    """Each room's (floor, ceiling) heights: the strongest horizontal surfaces near the
    canonical floor (z = 0) and near the median of its ceiling map. A room's walls stand
    on its floor and reach its ceiling; read per room over its whole area, the levels
    are surer than beside each wall, where furniture tops and a sparse wall's ragged
    top mislead."""
    if labels.size == 0 or labels.max() < 0:
        return []
    i = np.clip(np.searchsorted(xs, xyz[:, 0]) - 1, 0, len(xs) - 2)
    j = np.clip(np.searchsorted(ys, xyz[:, 1]) - 1, 0, len(ys) - 2)
    room = labels[i, j]
    levels = []
    for r in range(int(labels.max()) + 1):
        z = xyz[room == r, 2]
        top = float(np.median(ceiling[room == r])) if len(z) else 2.5
        floor, _ = floor_and_ceiling_peaks(z, 0.0, top, reach=0.15)
        levels.append((floor if floor is not None else 0.0, _ceiling_level(z, top)))
    return levels


def _ceiling_level(z: np.ndarray, fallback: float) -> float:
    """The highest horizontal surface that is a good share of the strongest one above
    CEILING_ABOVE: a ceiling is a whole surface of points; a wardrobe's top beneath it
    can be as strong where the ceiling was scanned sparsely, but is lower."""
    high = z[z > CEILING_ABOVE]
    peaks = histogram_peaks(high, CEILING_ABOVE, float(high.max()) + 0.05, 0.01, min_count=5) if len(high) else []
    if not peaks:
        return fallback
    return level_of(high, max(p for p, w in peaks if w >= CEILING_SHARE * peaks[0][1]))
