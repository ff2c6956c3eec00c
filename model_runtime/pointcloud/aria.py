"""Project Aria / Aria Synthetic Environments semi-dense points (`semidense_points.csv.gz`,
MPS `global_points.csv.gz`): uid, graph_uid, px_world, py_world, pz_world,
inv_dist_std, dist_std — metres, z up.

SceneScript keeps points with inv_dist_std <= 0.001 and dist_std <= 0.01; both are
options. Confidence is 1 / (1 + dist_std / 1 cm): 1 for an exact point, 0.5 at 1 cm.
"""

from __future__ import annotations

import numpy as np

from .cloud import CloudReadError, PointCloud, make_cloud
from .text import cloud_from_table, open_bytes, read_table

ARIA_COLUMNS = ("px_world", "py_world", "pz_world", "inv_dist_std", "dist_std")
MAX_INV_DIST_STD = 0.001
MAX_DIST_STD = 0.01


def is_aria_header(names) -> bool:
    return bool(names) and all(c in names for c in ARIA_COLUMNS)


def cloud_from_aria_table(source, names, rows, notes, *, max_inv_dist_std=MAX_INV_DIST_STD,
                          max_dist_std=MAX_DIST_STD) -> PointCloud:
    x, y, z, inv_std, std = (rows[:, names.index(c)] for c in ARIA_COLUMNS)
    finite = np.isfinite(x) & np.isfinite(y) & np.isfinite(z) & np.isfinite(inv_std) & np.isfinite(std)
    notes = list(notes)
    if not finite.all():
        notes.append(f"{int(np.count_nonzero(~finite))} rows with NaN/inf dropped")
    keep = finite & (inv_std <= max_inv_dist_std) & (std <= max_dist_std)
    uncertain = int(np.count_nonzero(finite & ~keep))
    if not keep.any():
        raise CloudReadError(source, f"0 valid points: all {int(np.count_nonzero(finite))} finite points exceed "
                             f"inv_dist_std <= {max_inv_dist_std} and dist_std <= {max_dist_std}")
    if uncertain:
        notes.append(f"{uncertain} points above inv_dist_std {max_inv_dist_std} or dist_std {max_dist_std} dropped")
    xyz = np.stack([x[keep], y[keep], z[keep]], axis=1)
    confidence = 1.0 / (1.0 + std[keep] / 0.01)
    return make_cloud(source, xyz, None, confidence, notes, up="z")  # MPS's world frame is gravity-aligned


def read_csv(path, *, max_inv_dist_std=MAX_INV_DIST_STD, max_dist_std=MAX_DIST_STD, **options) -> PointCloud:
    """A .csv or .csv.gz: the Aria semi-dense format when its header says so, else a plain table."""
    names, rows, notes = read_table(path, open_bytes(path))
    if is_aria_header(names):
        return cloud_from_aria_table(path, names, rows, notes, max_inv_dist_std=max_inv_dist_std,
                                     max_dist_std=max_dist_std)
    return cloud_from_table(path, names, rows, notes)
