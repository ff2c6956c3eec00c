"""SceneScript's entity distance: 4 corners each, matched, the worst match counts.

Every wall, door and window is a vertical rectangle with 4 corners in 3D. Two
entities of one class are as far apart as the largest corner distance after their
corners are paired by the Hungarian algorithm (least total distance), so the order
in which a script lists the corners — a wall written b→a, say — never matters.
"""

from __future__ import annotations

import itertools

import numpy as np

from .. import geometry
from ..language import Opening, Scene, Wall

CLASSES = ("wall", "door", "window")

# The 24 ways to pair 4 corners with 4 corners. Trying them all in numpy is the
# Hungarian algorithm's answer for a 4×4 problem, for thousands of pairs at once.
_PERMUTATIONS = np.array(list(itertools.permutations(range(4))))
_ROWS = np.arange(4)
# Pairs evaluated per numpy step: bounds memory at about 8 MB whatever the scene size.
_CHUNK = 10_000


def linear_sum_assignment(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """scipy's Hungarian algorithm, imported only when the metric runs."""
    try:
        from scipy.optimize import linear_sum_assignment as solve
    except ImportError:  # pragma: no cover - scipy is installed where tests run
        raise ImportError("the layout metric needs scipy (pip install scipy)") from None
    return solve(cost)


def entity_distance(c1, c2) -> float:
    """Largest corner distance after Hungarian matching of two (4, 3) corner sets."""
    a, b = np.asarray(c1, float), np.asarray(c2, float)
    if a.shape != (4, 3) or b.shape != (4, 3):
        raise ValueError(f"entity_distance needs two (4, 3) corner arrays, got {a.shape} and {b.shape}")
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


def pairwise_distances(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(P, G) entity distances between (P, 4, 3) and (G, 4, 3) corner sets.

    The same number `entity_distance` gives for every pair, computed by trying all
    24 corner pairings (least total distance wins, the largest of its 4 is kept).
    """
    pred, gt = np.asarray(pred, float).reshape(-1, 4, 3), np.asarray(gt, float).reshape(-1, 4, 3)
    out = np.empty((len(pred), len(gt)))
    if out.size == 0:
        return out
    rows_per_step = max(1, _CHUNK // len(gt))
    for start in range(0, len(pred), rows_per_step):
        p = pred[start:start + rows_per_step]
        with np.errstate(over="ignore", invalid="ignore"):  # absurd coordinates give inf, not a crash
            d = np.linalg.norm(p[:, None, :, None, :] - gt[None, :, None, :, :], axis=-1)  # (p, G, 4, 4)
        paired = d[:, :, _ROWS, _PERMUTATIONS]  # (p, G, 24, 4)
        best = np.argmin(paired.sum(axis=-1), axis=-1)  # (p, G)
        out[start:start + len(p)] = np.take_along_axis(paired.max(axis=-1), best[..., None], axis=-1)[..., 0]
    return out


def opening_wall(opening: Opening, scene: Scene) -> Wall | None:
    """The wall whose plane the opening lies in: its wall0, else the nearest wall it fits.

    A prediction may name a wall id it never wrote; SceneScript still scores its
    rectangle, so we place it on the wall it stands on. None (x-aligned) if none fits.
    """
    walls = scene.wall_by_id()
    if opening.wall0_id in walls:
        return walls[opening.wall0_id]
    attached = geometry.attach_opening(opening, scene.walls)
    return walls[attached.wall0_id] if attached is not None else None


def scene_corners(scene: Scene) -> dict[str, np.ndarray]:
    """Class name → (n, 4, 3) corners of every wall, door and window of the scene."""
    def stack(corners: list[np.ndarray]) -> np.ndarray:
        return np.array(corners, float).reshape(-1, 4, 3)

    return {
        "wall": stack([geometry.wall_corners(w) for w in scene.walls]),
        "door": stack([geometry.opening_corners(d, opening_wall(d, scene)) for d in scene.doors]),
        "window": stack([geometry.opening_corners(o, opening_wall(o, scene)) for o in scene.windows]),
    }
