"""Exact k-nearest-neighbour distances in numpy alone (Blender's Python has no scipy).

The cloud is hashed into a grid of cubic cells. A point's candidates are the points of
the 3×3×3 cells around its own, and its k-th distance is exact when it is no larger
than the distance from the point to the border of that block (nothing outside can be
nearer). Real scans vary in density by orders of magnitude, so each point starts at
the level of cell size (base × √2^level) at which its own cell holds about k/3 points;
a point that is not settled there (an isolated point, a far outlier) is searched again
at the level that its k-th candidate distance calls for, and the last few against all
points.

The work is vectorised over cells: the query points of one cell share their candidates,
so a chunk of cells becomes one dense (cells × queries × candidates) array, ranked by a
batched matrix product; the few nearest of each row are then measured exactly.
Measured (benchmarks/bench_outliers.py): ~1–2 s for 100–150k points of real scans,
3–7× scipy's cKDTree, with the same distances to the last bit in the tests.
"""

from __future__ import annotations

import numpy as np

_CHUNK = 2_000_000  # distances held at once (16 MB each temporary)
_BRUTE = 20_000_000  # queries × points below which the all-pairs search is cheaper
_FILL = 0.33  # a point starts where its own cell holds this many × k points
_RATIO = 2.0 ** 0.5  # between levels of cell size
_SPARE = 3  # candidates beyond k+1 measured exactly: covers rounding in the ranking
_OFFSETS = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)])
_MIX = np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9], dtype=np.uint64)


def knn_distances(xyz: np.ndarray, k: int, *, method: str = "auto") -> np.ndarray:
    """(N, k) sorted distances from each point to its k nearest other points (exact).

    method: 'auto' (scipy's cKDTree where installed, else the grid), 'grid' or 'scipy'.
    A duplicate point is a neighbour at distance 0, as in scipy, PCL and Open3D.
    """
    if method not in ("auto", "grid", "scipy"):
        raise ValueError(f"method must be 'auto', 'grid' or 'scipy', not {method!r}")
    xyz = np.asarray(xyz, dtype=np.float64)
    k = min(k, len(xyz) - 1)
    if k < 1:
        return np.zeros((len(xyz), 0))
    if method != "grid":
        try:
            from scipy.spatial import cKDTree
        except ImportError:
            if method == "scipy":
                raise
        else:
            return cKDTree(xyz).query(xyz, k + 1)[0][:, 1:]  # [0] is the point itself
    return knn_grid(xyz, k)


def knn_grid(xyz: np.ndarray, k: int) -> np.ndarray:
    """The numpy search: (N, k) exact distances to the k nearest other points."""
    xyz = np.asarray(xyz, dtype=np.float64)
    n = len(xyz)
    if not 1 <= k < n:
        raise ValueError(f"k must be between 1 and {n - 1} for {n} points, got {k}")
    if not np.isfinite(xyz).all():
        raise ValueError("the points must be finite (drop NaN/inf rows first)")
    result = np.full((n, k), np.inf)
    base, levels = _start_levels(xyz, k)
    todo = np.arange(n)
    while len(todo):
        if len(todo) * n <= _BRUTE:
            result[todo] = _brute(xyz[todo], xyz, k)
            break
        level = levels.min()
        now = levels == level  # one pass per level: the grid is built once for all its points
        group = todo[now]
        size = base * _RATIO**level
        group, distances, sure, bound = _grid_pass(xyz, group, k, size)
        result[group[sure]] = distances[sure]
        # an unresolved point's k-th candidate bounds its true k-th distance, so a cell
        # that large settles it in one more pass; too few candidates: four times wider
        bound = bound[~sure]
        needed = np.ceil(np.log(np.maximum(bound, size) * 1.001 / base) / np.log(_RATIO))
        retry = np.where(np.isfinite(bound), needed, level + 4)
        todo = np.concatenate([todo[~now], group[~sure]])
        levels = np.concatenate([levels[~now], np.maximum(retry, level + 1).astype(np.int64)])
    return result


def _start_levels(xyz: np.ndarray, k: int):
    """(base size, per-point starting level, in steps of _RATIO): the first level at which
    the point's own cell holds _FILL × k points. Level 0 is the first at which the densest
    tenth of the points does."""
    lo, hi = np.percentile(xyz, [1, 99], axis=0)
    span = float(np.max(hi - lo)) or 1.0
    size = span / np.sqrt(len(xyz)) / 4  # a fine, surface-like first guess
    level = np.full(len(xyz), -1, dtype=np.int64)
    base = None
    for step in range(128):
        counts = _own_cell_counts(xyz, size * _RATIO**step)
        if base is None:
            if np.percentile(counts, 90) < _FILL * k and step < 127:
                continue  # too fine even for the densest points
            base, first = size * _RATIO**step, step
        level[(level < 0) & (counts >= _FILL * k)] = step - first
        if (level >= 0).all() or counts.min() == len(xyz):
            break
    level[level < 0] = level.max() + 1
    return base, level


def _own_cell_counts(xyz: np.ndarray, size: float) -> np.ndarray:
    cells = np.floor(xyz / size).astype(np.int64)
    low, spans = _packing(cells)
    keys = _cell_keys(cells, low, spans)
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    return counts[inverse]


def _packing(cells: np.ndarray):
    """(low corner, spans) for an exact int64 packing of cell indices, spans None if the
    cloud spans too many cells for one (then `_cell_keys` hashes)."""
    low = cells.min(axis=0) - 1  # one spare cell on each side: neighbour keys never wrap
    spans = cells.max(axis=0) - low + 2
    return (low, spans) if float(np.prod(spans.astype(np.float64))) < 2.0**62 else (low, None)


def _cell_keys(cells: np.ndarray, low: np.ndarray, spans) -> np.ndarray:
    """One int64 per cell: exact packing, or a 64-bit hash. A hash collision only adds
    candidates (their distances are real ones), and `_grid_pass` counts a cell reached
    twice once, so the search stays exact either way."""
    if spans is not None:
        c = cells - low
        return (c[:, 0] * spans[1] + c[:, 1]) * spans[2] + c[:, 2]
    with np.errstate(over="ignore"):
        return (cells.astype(np.uint64) * _MIX).sum(axis=1, dtype=np.uint64).view(np.int64)


def _grid_pass(xyz: np.ndarray, queries: np.ndarray, k: int, size: float):
    """One search on cells of `size`: (queries reordered by cell, their distances, sure,
    bound), where sure says the k distances are exact and bound is the k-th candidate
    distance (or inf: fewer than k candidates)."""
    n = len(xyz)
    cells = np.floor(xyz / size).astype(np.int64)
    low, spans = _packing(cells)
    keys = _cell_keys(cells, low, spans)
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    occupied, counts = sorted_keys[starts], np.diff(np.r_[starts, n])
    points = np.vstack([xyz[order], np.full((1, 3), np.inf)])  # row n: padding, infinitely far

    # the query points grouped by cell: they share the 27 neighbour cells
    if spans is not None:
        by_cell = queries[np.argsort(keys[queries], kind="stable")]
        q_keys = keys[by_cell]
        q_starts = np.flatnonzero(np.r_[True, q_keys[1:] != q_keys[:-1]])
    else:  # hashed: two cells may share a key, so the cell itself splits the groups too
        c = cells[queries]
        by_cell = queries[np.lexsort((c[:, 2], c[:, 1], c[:, 0], keys[queries]))]
        c = cells[by_cell]
        q_starts = np.flatnonzero(np.r_[True, (c[1:] != c[:-1]).any(axis=1)])
    q_counts = np.diff(np.r_[q_starts, len(by_cell)])
    q_cells = cells[by_cell[q_starts]]
    first = np.zeros((len(q_starts), 27), dtype=np.int64)
    length = np.zeros((len(q_starts), 27), dtype=np.int64)
    found = np.full((len(q_starts), 27), -1, dtype=np.int64)
    for j, offset in enumerate(_OFFSETS):
        wanted = _cell_keys(q_cells + offset, low, spans)
        at = np.minimum(np.searchsorted(occupied, wanted), len(occupied) - 1)
        found[:, j] = np.where(occupied[at] == wanted, at, -1)
    if spans is None:  # hashed keys: a cell reached through two offsets counts once
        found.sort(axis=1)
        found[:, 1:][found[:, 1:] == found[:, :-1]] = -1
    present = found >= 0
    first[present], length[present] = starts[found[present]], counts[found[present]]
    total = length.sum(axis=1)

    distances = np.full((len(by_cell), k), np.inf)
    # cells of similar shape (queries × candidates, in steps of 1.25) share a chunk, so
    # that padding costs little
    shape = np.ceil(np.log(np.c_[q_counts, np.maximum(total, 1)]) / np.log(1.25)).astype(np.int64)
    by_shape = np.lexsort((total, shape[:, 1], shape[:, 0]))
    bucket = shape[by_shape, 0] * 1_000_000 + shape[by_shape, 1]
    edges = np.r_[np.flatnonzero(bucket[1:] != bucket[:-1]) + 1, len(by_shape)]
    begin = 0
    for edge in edges:
        while begin < edge:
            rest = by_shape[begin:edge]
            cost = (np.arange(1, len(rest) + 1) * np.maximum.accumulate(np.maximum(total[rest], k + 1))
                    * np.maximum.accumulate(q_counts[rest]))
            end = begin + max(1, int(np.searchsorted(cost, _CHUNK, side="right")))
            _cells_knn(xyz, points, by_cell, by_shape[begin:end], q_starts, q_counts, first, length,
                       k, size, distances)
            begin = end

    # exact when the k-th distance is below the distance to the block's border, or
    # when the block holds the whole cloud
    bound = distances[:, -1]
    within = xyz[by_cell] / size - cells[by_cell]  # position inside the own cell, in [0, 1)
    margin = size * (1.0 + np.minimum(within, 1.0 - within).min(axis=1))
    everything = np.repeat(total == n, q_counts)
    sure = (bound < margin - size * 1e-6) | (everything & np.isfinite(bound))
    return by_cell, distances, sure, bound


def _cells_knn(xyz, points, by_cell, chunk, q_starts, q_counts, first, length, k, size, out):
    """Fill `out` (rows in cell order) for the query cells `chunk`.

    The candidates are ranked by |q|² − 2 q·c + |c|² (one batched matrix product, about
    3× faster than differences), in coordinates relative to the query's cell so that
    rounding stays near 1e-16 of a cell; the few nearest are then measured again as
    differences, in scipy's order of operations, so the distances are the exact ones."""
    rows = len(chunk)
    m = q_counts[chunk]
    lengths = length[chunk]
    totals = lengths.sum(axis=1)
    width = max(int(totals.max()), k + 1)
    # candidate indices (rows × width), padded with the infinitely far point
    flat = lengths.ravel()
    count = int(flat.sum())
    range_of = np.repeat(np.arange(flat.size), flat)
    within = np.arange(count) - np.repeat(np.cumsum(flat) - flat, flat)
    column = np.arange(count) - np.repeat(np.cumsum(totals) - totals, totals)
    candidates = np.full((rows, width), len(points) - 1, dtype=np.int64)
    candidates[range_of // 27, column] = first[chunk].ravel()[range_of] + within
    # query points (rows × height), padded by repeating the cell's first query
    height = int(m.max())
    slot = np.minimum(np.arange(height)[None, :], m[:, None] - 1)
    query_rows = q_starts[chunk][:, None] + slot  # positions in by_cell
    queries = xyz[by_cell[query_rows]]

    origin = np.floor(queries[:, :1] / size) * size  # (rows, 1, 3): the cell's corner
    q = queries - origin
    c = points[candidates] - origin
    c[candidates == len(points) - 1] = 1e150  # padding: far, but finite for the product
    approx = np.matmul(q, c.transpose(0, 2, 1))
    approx *= -2.0
    approx += np.einsum("rhd,rhd->rh", q, q)[:, :, None]
    approx += np.einsum("rwd,rwd->rw", c, c)[:, None, :]
    keep = min(width, k + 1 + _SPARE)
    best = np.argpartition(approx, keep - 1, axis=2)[:, :, :keep] if keep < width else \
        np.broadcast_to(np.arange(width), (rows, height, width))
    nearest = points[np.take_along_axis(np.broadcast_to(candidates[:, None, :], approx.shape), best, axis=2)]
    squared = np.zeros(best.shape)
    for axis in range(3):  # (dx² + dy²) + dz², as scipy computes it
        d = queries[:, :, None, axis] - nearest[..., axis]
        squared += d * d
    squared.sort(axis=2)
    distances = np.sqrt(squared[:, :, 1 : k + 1])  # column 0: the point itself (or a duplicate, also 0)
    real = slot == np.arange(height)[None, :]
    out[query_rows[real]] = distances[real]


def _brute(queries: np.ndarray, xyz: np.ndarray, k: int) -> np.ndarray:
    """All pairs, in bounded chunks, with the same arithmetic as the grid."""
    out = np.empty((len(queries), k))
    chunk = max(1, 4_000_000 // len(xyz))
    for start in range(0, len(queries), chunk):
        q = queries[start : start + chunk]
        squared = np.zeros((len(q), len(xyz)))
        for axis in range(3):
            d = q[:, None, axis] - xyz[None, :, axis]
            squared += d * d
        out[start : start + chunk] = np.sqrt(np.sort(np.partition(squared, k, axis=1)[:, : k + 1], axis=1)[:, 1:])
    return out
