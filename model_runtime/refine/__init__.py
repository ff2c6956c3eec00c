"""Refinement: the network proposes the layout, the scan fixes the geometry.

    scene (walls, attached doors and windows) + the points, both in one z-up frame
      (far outliers dropped; a scan denser than MAX_POINTS thinned to it by a fixed draw)
      ──fit_wall──▶ each wall's line, fitted robustly to the surface nearest it
      ──separate_partition_faces──▶ the two walls of a partition on its two faces, not one
      ──consistent_directions──▶ right angles and parallels kept where the points allow
      ──refine_walls──▶ corners where adjacent walls' lines cross, base and top from floor and ceiling
      ──fit_opening──▶ each door's and window's rectangle from the hole in its wall's points
                       (where it is not found all round: the nearest hole through the wall, within HOLE_REACH)
      ──confidence──▶ every entity's support in the scan, written as `confidence=…`

Any entity the points do not support, or whose refined form the validator refuses,
keeps its predicted values (with a low confidence). numpy only: it runs in Blender;
with `use_open3d`, open3d's RANSAC proposes the wall planes (fitting.propose_offset),
and the answers are the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .. import geometry
from ..language import Door, Scene, Wall, validate
from .grid import PointGrid
from .holes import box_shape, wall_holes
from .openings import OpeningFit, fit_opening, wall_axes
from .walls import (NO_SUPPORT, WallSupport, consistent_directions, fit_wall, main_axis, refine_walls,
                    separate_partition_faces, surface_coverage)

CONFIDENCE_KEY = "confidence"
RESIDUAL_SCALE = 0.02  # m: a wall's confidence is its coverage × exp(-½ (fit RMS / this)²): 0.61 at 2 cm
MAX_MOVE = 0.6  # m: a refined corner further than this from the prediction is not trusted
MAX_POINTS = 60_000  # a denser scan is thinned to this many, evenly: a wall's fit needs no more
HOLE_REACH = 1.5  # m along the wall: how far from a predicted opening the hole it stands for is looked for


@dataclass
class RefineOptions:
    band: float = 0.3  # m: how far from a predicted wall its surface is looked for
    min_points: int = 30  # fewer points near a wall than this: the wall keeps the model's values
    use_open3d: bool = False  # let open3d's RANSAC propose each wall's plane
    only: set[int] | None = None  # refine just these entity ids (walls and openings); the others stay
    keep_levels: bool = False  # the walls' base and height are known (the geometric method's rooms): keep them
    measured: bool = False  # the walls were measured from the points (the geometric method): search along
    # their own directions, not the main axes a few degrees away (a sheared plan's walls), and prefer thin surfaces


@dataclass
class RefineReport:
    walls_refined: int = 0
    openings_refined: int = 0
    kept: list[str] = field(default_factory=list)  # entities left as predicted, with why

    def as_dict(self) -> dict:
        return {"walls_refined": self.walls_refined, "openings_refined": self.openings_refined, "kept": len(self.kept)}


def refine_scene(scene: Scene, xyz: np.ndarray, options: RefineOptions | None = None) -> tuple[Scene, RefineReport]:
    """The scene with its geometry fitted to the points `xyz` (same frame, z up) and a
    confidence on every entity."""
    opts = options or RefineOptions()
    report = RefineReport()
    chosen = (lambda e: True) if opts.only is None else (lambda e: e.id in opts.only)  # noqa: E731

    grid = PointGrid(xyz, max_points=MAX_POINTS)
    axis = main_axis(scene.walls)
    sides = geometry.interior_sides(scene.walls, geometry.find_rooms(scene.walls))
    search_axis = None if opts.measured else axis
    supports = [fit_wall(grid, w, band=opts.band, min_points=opts.min_points, axis=search_axis, interior=sides.get(w.id, 0),
                         use_open3d=opts.use_open3d, prefer_thin=opts.measured) if chosen(w) else NO_SUPPORT
                for w in scene.walls]
    separate_partition_faces(grid, scene.walls, supports, min_points=opts.min_points)
    consistent_directions(supports, axis)
    held = {i for i, w in enumerate(scene.walls) if not chosen(w)}
    walls = refine_walls(grid, scene.walls, supports, held, keep_levels=opts.keep_levels, weak_ends=not opts.measured)
    walls = [_trusted(old, new, sup, chosen(old), report) for old, new, sup in zip(scene.walls, walls, supports)]
    by_id = {w.id: w for w in walls}
    sup_by_id = {w.id: s for w, s in zip(walls, supports)}

    openings = []
    holes: dict[int, list] = {}  # each wall's holes, found once for all its openings
    for o in scene.openings:
        wall = by_id.get(o.wall0_id)
        if wall is None or not chosen(o) and not _moved(scene.wall_by_id().get(o.wall0_id), wall):
            openings.append(o)
            continue
        if not chosen(o):  # carried along by its refined wall; its own confidence still holds
            openings.append(follow_wall(o, scene.wall_by_id()[o.wall0_id], wall))
            continue
        behind = by_id.get(o.wall1_id) if isinstance(o, Door) else None
        fit = _fit_near(grid, o, wall, behind, _density(wall, sup_by_id[wall.id]), holes)
        if fit.edges_found < 2:
            fit_o = follow_wall(o, scene.wall_by_id()[o.wall0_id], wall)  # moved with its wall, shape kept
            openings.append(with_confidence(fit_o, 0.25 * fit.edges_found * fit.emptiness))
            report.kept.append(f"{type(o).__name__.lower()} {o.id}: its hole was not found in the points")
            continue
        report.openings_refined += 1
        openings.append(with_confidence(fit.opening, 0.25 * fit.edges_found * fit.emptiness))

    openings = [_inside_walls(o, by_id) for o in openings]
    walls = [with_confidence(w, _wall_confidence(w, s, [o for o in openings if w.id in o.wall_ids])) if chosen(w)
             else w for w, s in zip(walls, supports)]
    before = {e.id: e for e in scene.entities}
    walls = [_rounded(w, before[w.id]) for w in walls]
    openings = [_rounded(o, before[o.id]) for o in openings]
    refined = Scene(walls=walls, doors=[o for o in openings if isinstance(o, Door)],
                    windows=[o for o in openings if not isinstance(o, Door)], bboxes=list(scene.bboxes))
    return _valid_or_original(refined, scene, report), report


def _fit_near(grid: PointGrid, opening, wall: Wall, behind: Wall | None, density: float,
              holes: dict[int, list]) -> OpeningFit:
    """The opening fitted to its hole. The network places an opening on the right wall
    more often than at the right place along it (half a metre off is common), and a
    fit reads the hole's edges only around the prediction; so where they are not all
    found, the holes through the wall (`holes.wall_holes`, as the geometric method finds
    them) of the opening's kind within HOLE_REACH are tried, nearest first, and the
    first whose edges are found all but one takes the opening's place — if it finds
    more of them than the fit at the prediction did."""
    fit = fit_opening(grid, opening, wall, behind, density)
    if fit.edges_found == 4:
        return fit
    if wall.id not in holes:
        holes[wall.id] = wall_holes(grid, wall)
    kind = "door" if isinstance(opening, Door) else "window"
    a, u, _ = wall_axes(wall)
    predicted = float((np.array(opening.position[:2]) - a) @ u)
    near = sorted((abs((box[0] + box[1]) / 2 - predicted), box) for k, box in holes[wall.id]
                  if k == kind and abs((box[0] + box[1]) / 2 - predicted) <= HOLE_REACH)
    for _, box in near:
        moved = fit_opening(grid, replace(opening, **box_shape(wall, box)), wall, behind, density)
        if moved.edges_found >= 3:
            return moved if moved.edges_found > fit.edges_found else fit
    return fit


def _trusted(old: Wall, new: Wall, support: WallSupport, chosen: bool, report: RefineReport) -> Wall:
    moved = max(math.dist(old.a[:2], new.a[:2]), math.dist(old.b[:2], new.b[:2]))
    if moved > MAX_MOVE or geometry.wall_vector(new)[1] < 0.05:
        if chosen:
            report.kept.append(f"wall {old.id}: the points would move it {moved:.2f} m; kept as predicted")
        return old
    if support.fit is not None:
        report.walls_refined += 1
    elif chosen:
        report.kept.append(f"wall {old.id}: too few points near it")
    return new


DECIMALS = 6  # refined values are written to the micrometre: exact enough, and short lines


def _rounded(entity, before):
    """The entity with its refined numbers rounded to DECIMALS; unchanged if refinement left it alone."""
    if entity == before:
        return before
    r = lambda v: round(float(v), DECIMALS)  # noqa: E731
    if isinstance(entity, Wall):
        return replace(entity, a=tuple(map(r, entity.a)), b=tuple(map(r, entity.b)), height=r(entity.height))
    return replace(entity, position=tuple(map(r, entity.position)), width=r(entity.width), height=r(entity.height))


def _inside_walls(opening, walls: dict[int, Wall]):
    """The opening trimmed to the walls it pierces (a refined wall can end lower, or
    shorter, than the hole the points showed)."""
    for wid in opening.wall_ids:
        wall = walls.get(wid)
        if wall is None:
            continue
        s, _ = geometry.offset_on_wall(opening.position, wall)
        length, base = geometry.wall_vector(wall)[1], geometry.wall_base(wall)
        left, right = max(s - opening.width / 2, 0.0), min(s + opening.width / 2, length)
        bottom = max(opening.position[2] - opening.height / 2, base)
        top = min(opening.position[2] + opening.height / 2, base + wall.height)
        if right - left <= 0.05 or top - bottom <= 0.05:
            return opening  # nothing sensible left: the validator decides
        if (left, right, bottom, top) == (s - opening.width / 2, s + opening.width / 2,
                                          opening.position[2] - opening.height / 2, opening.position[2] + opening.height / 2):
            continue  # inside already
        u, _ = geometry.wall_vector(wall)
        shift = (left + right) / 2 - s
        opening = replace(opening, position=(opening.position[0] + u[0] * shift, opening.position[1] + u[1] * shift,
                                             (bottom + top) / 2), width=right - left, height=top - bottom)
    return opening


def _moved(old: Wall | None, new: Wall) -> bool:
    return old is not None and (old.a != new.a or old.b != new.b)


def follow_wall(opening, old: Wall, new: Wall):
    """An opening carried along when its wall moved: same place along the wall, on its new line."""
    a0, u0, n0 = wall_axes(old)
    a1, u1, n1 = wall_axes(new)
    rel = np.array(opening.position[:2]) - a0
    xy = a1 + (rel @ u0) * u1 + (rel @ n0) * n1
    return replace(opening, position=(float(xy[0]), float(xy[1]), opening.position[2]))


def _density(wall: Wall, support: WallSupport) -> float:
    """Points per square metre on the wall's surface."""
    length = geometry.wall_vector(wall)[1]
    return len(support.xy) / max(length * wall.height, 1e-6)


def _wall_confidence(wall: Wall, support: WallSupport, openings) -> float:
    """Share of the wall's surface (less its openings) with points on it, times how tight the fit is."""
    if support.fit is None:
        return 0.0
    a, u, _ = wall_axes(wall)
    holes = [(float((np.array(o.position[:2]) - a) @ u), o.position[2], o.width, o.height) for o in openings]
    coverage = surface_coverage(support, a, geometry.wall_vector(wall)[1], geometry.wall_base(wall), wall.height, holes)
    return float(coverage * math.exp(-0.5 * (support.fit.rms / RESIDUAL_SCALE) ** 2))


def with_confidence(entity, value: float):
    """The entity with its confidence field set (two decimals, clamped to 0…1)."""
    extra = dict(entity.extra)
    extra[CONFIDENCE_KEY] = f"{min(1.0, max(0.0, value)):.2f}"
    return replace(entity, extra=extra)


def confidence(entity) -> float | None:
    """An entity's confidence field, if it has a readable one."""
    try:
        return float(entity.extra[CONFIDENCE_KEY])
    except (KeyError, ValueError):
        return None


def _valid_or_original(refined: Scene, original: Scene, report: RefineReport) -> Scene:
    """Entities the validator refuses after refinement go back to their predicted form;
    an opening still refused then is left out (reported); if walls themselves are
    refused, the whole prediction is kept."""
    def refused(scene: Scene) -> set[int]:
        numbered = [replace(e, line=i + 1) for i, e in enumerate(scene.entities)]
        return {numbered[error.line - 1].id for error in validate(Scene.from_entities(numbered)) if error.line}

    bad = refused(refined)
    if not bad:
        return refined
    before = {e.id: e for e in original.entities}
    mended = Scene.from_entities(with_confidence(before[e.id], 0.0) if e.id in bad and e.id in before else e
                                 for e in refined.entities)
    still = refused(mended)
    report.kept += [f"entity {i}: its refined form is not valid; kept as predicted" for i in sorted(bad - still)]
    if any(isinstance(e, Wall) and e.id in still for e in mended.entities):
        report.kept.append("the refined walls did not validate; the whole prediction is kept")
        return Scene.from_entities(with_confidence(e, 0.0) for e in original.entities)
    if still:
        report.kept += [f"opening {i}: no valid place on its refined wall; left out" for i in sorted(still)]
        mended = Scene.from_entities(e for e in mended.entities if e.id not in still)
    return mended
