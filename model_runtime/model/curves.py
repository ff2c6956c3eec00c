"""Loss curves of a training run: a CSV row per step and a PNG picture of it.

numpy + zlib only (the PNG writer of the synth preview): no plotting library needed.
The picture shows each loss per step (thin) and its running mean (thick), on a log
scale, total in black, command in orange, bins in blue, fractions in green.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

FIELDS = ("epoch", "step", "lr", "loss", "command", "bins", "fracs", "grad_norm", "seconds")
COLOURS = {"loss": (20, 20, 20), "command": (240, 130, 0), "bins": (30, 120, 255), "fracs": (40, 170, 60)}


def append_rows(path, rows: list[dict]) -> None:
    """Add rows to the CSV, writing the header when the file is new."""
    path = Path(path)
    new = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        if new:
            writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{row[k]:.6g}" if isinstance(row[k], float) else row[k]) for k in FIELDS})


def read_rows(path) -> list[dict]:
    with Path(path).open(newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def truncate_after(path, step: int) -> None:
    """Drop the rows after `step` (a resumed run repeats the steps after its checkpoint)."""
    path = Path(path)
    if not path.exists():
        return
    rows = [r for r in read_rows(path) if r["step"] <= step]
    path.unlink()
    if rows:
        append_rows(path, [{**r, "epoch": int(r["epoch"]), "step": int(r["step"])} for r in rows])


def _running_mean(values: np.ndarray, window: int) -> np.ndarray:
    cumulative = np.cumsum(np.r_[0.0, values])
    lo = np.maximum(np.arange(1, len(values) + 1) - window, 0)
    return (cumulative[1:] - cumulative[lo]) / (np.arange(1, len(values) + 1) - lo)


def plot(csv_path, png_path, size: tuple[int, int] = (800, 480)) -> Path:
    """Draw the CSV's curves into a PNG (log-scale y, step on x)."""
    from ..synth.render import write_png

    rows = read_rows(csv_path)
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    margin = 30
    img[margin:h - margin, margin] = img[h - margin, margin:w - margin] = (120, 120, 120)  # axes
    if rows:
        steps = np.array([r["step"] for r in rows])
        series = {k: np.maximum(np.array([r[k] for r in rows]), 1e-4) for k in COLOURS}
        logs = np.log10(np.concatenate(list(series.values())))
        lo, hi = float(logs.min()), float(logs.max()) + 1e-6
        x0, x1 = steps.min(), max(steps.max(), steps.min() + 1)
        for decade in range(int(np.floor(lo)), int(np.ceil(hi)) + 1):  # a faint line per power of ten
            row = int(round((h - margin) - (decade - lo) / (hi - lo) * (h - 2 * margin)))
            if margin <= row < h - margin:
                img[row, margin + 1:w - margin:4] = (200, 200, 200)
        window = max(1, len(rows) // 50)
        for name, colour in COLOURS.items():
            for values, thick in ((np.log10(series[name]), 0), (np.log10(_running_mean(series[name], window)), 1)):
                cols = margin + (steps - x0) / (x1 - x0) * (w - 2 * margin)
                rows_px = (h - margin) - (values - lo) / (hi - lo) * (h - 2 * margin)
                _polyline(img, cols, rows_px, colour if thick else tuple(min(255, c + 150) for c in colour), thick)
    return write_png(png_path, img)


def _polyline(img: np.ndarray, cols: np.ndarray, rows: np.ndarray, colour, thick: int) -> None:
    """Straight segments between consecutive points, all rasterised at once."""
    h, w, _ = img.shape
    if len(cols) == 1:
        cols, rows = np.r_[cols, cols], np.r_[rows, rows]
    n = (np.maximum(np.abs(np.diff(cols)), np.abs(np.diff(rows))) + 2).astype(int)  # samples per segment
    seg = np.repeat(np.arange(len(n)), n)
    t = (np.arange(len(seg)) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n - 1, n)
    c = np.rint(cols[seg] + (cols[seg + 1] - cols[seg]) * t).astype(int)
    r = np.rint(rows[seg] + (rows[seg + 1] - rows[seg]) * t).astype(int)
    for dc in range(-thick, thick + 1):
        for dr in range(-thick, thick + 1):
            ok = (c + dc >= 0) & (c + dc < w) & (r + dr >= 0) & (r + dr < h)
            img[r[ok] + dr, c[ok] + dc] = colour
