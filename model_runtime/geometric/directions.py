"""The two directions the walls follow. The canonical frame has turned the main walls
onto x or y; a plan with slanted walls (a parallelogram room, a bent corridor) has a
second family at another angle. The rooms are then found in the oblique coordinates
in which both families are axis-aligned (see `to_oblique`), and mapped back. numpy only.
"""

from __future__ import annotations

import math

import numpy as np

SEARCH = math.radians(40.0)  # how far from its axis a family's direction is looked for
COARSE, FINE = math.radians(0.5), math.radians(0.05)
COARSE_POINTS = 20_000  # at most this many points (evenly spread) take part in the coarse search
BIN = 0.02  # m
CLEARLY = 1.3  # a turned family must be this much sharper than the axis itself to be taken
MIN_APART = math.radians(20.0)  # the two families' normals must differ at least this much


def _sharpness(xy: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """For each angle, the sum of squared bin counts of the points projected on that normal."""
    out = np.empty(len(angles))
    for k, a in enumerate(angles):
        v = xy @ np.array([math.cos(a), math.sin(a)])
        v -= v.min()  # in place: this runs some 400 times per scan
        v /= BIN
        counts = np.bincount(v.astype(np.int64))
        out[k] = float(counts @ counts)
    return out


def _best_normal(xy: np.ndarray, axis_angle: float) -> float:
    coarse = axis_angle + np.arange(-SEARCH, SEARCH + COARSE / 2, COARSE)
    scores = _sharpness(xy[::-(-len(xy) // COARSE_POINTS)], coarse)  # the coarse peak needs no dense scan's every point
    best = float(coarse[int(np.argmax(scores))])
    fine = best + np.arange(-COARSE, COARSE + FINE / 2, FINE)
    best = float(fine[int(np.argmax(_sharpness(xy, fine)))])
    axis_score = _sharpness(xy, np.array([axis_angle]))[0]
    return best if _sharpness(xy, np.array([best]))[0] > CLEARLY * axis_score else axis_angle


def wall_normals(xy: np.ndarray) -> np.ndarray:
    """(2, 2): the unit normals of the two wall families (rows), near x and near y."""
    if len(xy) < 50:
        return np.eye(2)
    angles = [_best_normal(xy, 0.0), _best_normal(xy, math.pi / 2)]
    if abs(angles[1] - angles[0]) < MIN_APART or abs(angles[1] - angles[0]) > math.pi - MIN_APART:
        angles = [0.0, math.pi / 2]  # one family found twice: keep the axes
    return np.array([[math.cos(a), math.sin(a)] for a in angles])


def to_oblique(xy: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(p, q): each point's offsets along the two normals (metres across each family)."""
    return np.asarray(xy, float) @ normals.T


def from_oblique(pq: np.ndarray, normals: np.ndarray) -> np.ndarray:
    return np.linalg.solve(normals, np.asarray(pq, float).T).T
