"""From the decoder's lines to a clean scene in the scan's own coordinates.

The network writes entities one at a time and knows nothing of the rules between
them, so this is where a scene becomes valid:
1. drop degenerate entities (walls shorter than MIN_WALL, openings of no size);
2. drop near-duplicate walls, snap wall ends that nearly meet into shared corners
   (so rooms close), and drop walls the snapping shrank to nothing;
3. drop near-duplicate openings, attach each to its wall(s) by geometry
   (`attach_opening`: a door between two parallel walls gets both), drop openings no
   wall fits, and any the validator still refuses (overlaps);
4. (in `predict`, by default: fit the geometry to the scan, `model_runtime.refine`;)
5. move it from the network frame to the scan's frame.

numpy only (it runs in Blender).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from . import geometry
from .language import DOOR_ID_BASE, WINDOW_ID_BASE, Door, Scene, Wall, Window, validate
from .model import codec
from .model.features import network_to_canonical_matrix

MIN_WALL = 0.2  # m: a shorter wall is noise, not a wall
MIN_OPENING = 0.1  # m: narrower or lower than this is no door or window
CORNER_SNAP = 0.10  # m: wall ends closer than this become one corner
DUPLICATE_TOL = 0.10  # m: walls whose ends (or openings whose centres) are this close are one entity
DUPLICATE_SIZE_TOL = 0.20  # m: openings this close in width and height (and in place) are one


@dataclass
class CleanReport:
    """What post-processing removed, for the user and the logs."""

    degenerate: int = 0
    duplicates: int = 0
    unattached: int = 0
    invalid: int = 0
    snapped_corners: int = 0
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"degenerate": self.degenerate, "duplicates": self.duplicates, "unattached": self.unattached,
                "invalid": self.invalid, "snapped_corners": self.snapped_corners}


def _wall_length(w: Wall) -> float:
    return math.hypot(w.b[0] - w.a[0], w.b[1] - w.a[1])


def _same_wall(w: Wall, v: Wall) -> bool:
    a, b, c, d = (np.array(p[:2]) for p in (w.a, w.b, v.a, v.b))
    ends = min(max(np.hypot(*(a - c)), np.hypot(*(b - d))), max(np.hypot(*(a - d)), np.hypot(*(b - c))))
    # Two walls on one footprint are one wall whatever their heights: a room has no
    # stacked walls, and keeping both would give one wall two slabs in one place.
    return ends <= DUPLICATE_TOL and abs(geometry.wall_base(w) - geometry.wall_base(v)) <= DUPLICATE_TOL


def _same_opening(o, p) -> bool:
    return (type(o) is type(p) and math.dist(o.position, p.position) <= DUPLICATE_TOL
            and abs(o.width - p.width) <= DUPLICATE_SIZE_TOL and abs(o.height - p.height) <= DUPLICATE_SIZE_TOL)


def _without_duplicates(items: list, same) -> list:
    kept: list = []
    for item in items:  # the network's first writing of an entity wins
        if not any(same(item, k) for k in kept):
            kept.append(item)
    return kept


def snap_corners(walls: list[Wall], tol: float = CORNER_SNAP) -> tuple[list[Wall], int]:
    """Wall ends closer than `tol` (also through a chain of such ends) moved to their
    mean, so that they are one corner; → (walls, number of corners made)."""
    if not walls:
        return [], 0
    ends = np.array([w.a[:2] for w in walls] + [w.b[:2] for w in walls], float)
    labels = geometry._corner_labels(ends, tol)  # the grid + union-find that find_rooms uses
    unique, inverse, counts = np.unique(labels, return_inverse=True, return_counts=True)
    means = np.stack([np.bincount(inverse, weights=ends[:, i]) / counts for i in range(2)], 1)
    snapped = means[inverse]
    n = len(walls)
    out = [replace(w, a=(float(snapped[i, 0]), float(snapped[i, 1]), w.a[2]),
                   b=(float(snapped[i + n, 0]), float(snapped[i + n, 1]), w.b[2])) for i, w in enumerate(walls)]
    return out, int(np.count_nonzero(counts > 1))


def clean_scene(scene: Scene) -> tuple[Scene, CleanReport]:
    """A decoded scene → a valid one (see the module's steps 1–3); coordinates unchanged."""
    report = CleanReport()
    walls = [w for w in scene.walls if _wall_length(w) >= MIN_WALL and w.height > 0]
    openings = [o for o in scene.openings if o.width >= MIN_OPENING and o.height >= MIN_OPENING]
    report.degenerate += len(scene.walls) - len(walls) + len(scene.openings) - len(openings)

    unique_walls = _without_duplicates(walls, _same_wall)
    report.duplicates += len(walls) - len(unique_walls)
    walls, report.snapped_corners = snap_corners(unique_walls)
    snapped = _without_duplicates(walls, _same_wall)  # snapping can make two walls one
    report.duplicates += len(walls) - len(snapped)
    kept = [w for w in snapped if _wall_length(w) >= MIN_WALL]
    report.degenerate += len(snapped) - len(kept)
    walls = [replace(w, id=i) for i, w in enumerate(kept)]  # ids 0… without gaps, before openings name them

    unique_openings = _without_duplicates(openings, _same_opening)
    report.duplicates += len(openings) - len(unique_openings)
    attached = [geometry.attach_opening(o, walls) for o in unique_openings]
    report.unattached += sum(a is None for a in attached)
    openings = [a for a in attached if a is not None]

    # What the validator still refuses (an opening overlapping an earlier one on its wall)
    # goes: number the entities by line so that its errors name them.
    entities = [replace(e, line=i + 1) for i, e in enumerate([*walls, *openings])]
    for _ in range(len(entities) + 1):
        bad = {error.line for error in validate(Scene.from_entities(entities))}
        if not bad:
            break
        report.invalid += len(bad)
        entities = [e for e in entities if e.line not in bad]
        ids = {e.id for e in entities if isinstance(e, Wall)}
        entities = [e for e in entities if isinstance(e, Wall) or all(i in ids for i in e.wall_ids)]
    result = Scene.from_entities(replace(e, line=0) for e in entities)
    result.doors = [replace(d, id=DOOR_ID_BASE + i) for i, d in enumerate(result.doors)]
    result.windows = [replace(o, id=WINDOW_ID_BASE + i) for i, o in enumerate(result.windows)]
    return result, report


def network_to_scan(to_scan: np.ndarray, up: str = "z") -> tuple[np.ndarray, float]:
    """The transform (rotation about z + translation) from the network frame to the scan's
    frame, and the tilt (degrees) it leaves out.

    `to_scan` (canonical → scan) may hold a small tilt correction that a scene script
    cannot express (its walls stand upright): the result keeps its yaw and its
    translation, exact at the canonical origin (the scan's centre on the floor), so a
    point r metres away is off by about r·sin(tilt). For a scan whose up axis is not z
    the scene is written in the scan's frame turned z-up (`up` as the frame estimated it)."""
    from .pointcloud.frame import _UP_ROTATIONS

    m = np.asarray(to_scan, float)
    if up != "z":
        turn = np.eye(4)
        turn[:3, :3] = _UP_ROTATIONS[up]
        m = turn @ m
    tilt = math.degrees(math.acos(min(1.0, max(-1.0, float(m[2, 2])))))
    # Yaw and translation of canonical → scan (exact at the canonical origin), after the
    # network → canonical shift (a pure translation).
    yaw_only = geometry.yaw_translation(math.atan2(m[1, 0], m[0, 0]), m[:3, 3])
    return yaw_only @ network_to_canonical_matrix(), tilt


def lines_to_scan_scene(lines: list[codec.Line], to_scan: np.ndarray | None = None,
                        up: str = "z") -> tuple[Scene, CleanReport]:
    """Decoded lines (network frame) → a clean scene in the scan's frame (canonical when
    `to_scan` is None)."""
    scene, report = clean_scene(codec.lines_to_scene(lines))
    return network_scene_to_scan(scene, report, to_scan, up), report


def network_scene_to_scan(scene: Scene, report: CleanReport, to_scan: np.ndarray | None = None,
                          up: str = "z") -> Scene:
    """A scene in the network frame → the scan's frame (a note in `report` if the scan is tilted)."""
    matrix, tilt = network_to_scan(np.eye(4) if to_scan is None else to_scan, up)
    if tilt > 0.5:
        report.notes.append(f"the scan is tilted {tilt:.1f}°; the script is in its levelled frame")
    return round_values(geometry.transform_scene(scene, matrix))


DECIMALS = 6  # the scripts' numbers, to the micrometre: far finer than any scan, and short lines


def round_values(scene: Scene) -> Scene:
    """Every coordinate and size of the scene rounded to DECIMALS."""
    r = lambda v: round(float(v), DECIMALS)  # noqa: E731
    walls = [replace(w, a=tuple(map(r, w.a)), b=tuple(map(r, w.b)), height=r(w.height)) for w in scene.walls]
    openings = [replace(o, position=tuple(map(r, o.position)), width=r(o.width), height=r(o.height))
                for o in scene.openings]
    return Scene(walls=walls, doors=[o for o in openings if isinstance(o, Door)],
                 windows=[o for o in openings if isinstance(o, Window)], bboxes=list(scene.bboxes))
