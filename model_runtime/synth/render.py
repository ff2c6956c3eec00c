"""A top-down picture of a scene: the points as grey dots, the ground-truth walls as
black lines, doors in orange and windows in blue over them, furniture boxes in green.

numpy + zlib only (a tiny rasteriser and PNG writer), so it runs wherever the core does.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from ..geometry import bbox_corners, wall_vector
from ..language import Scene

WALL = (20, 20, 20)
DOOR = (240, 130, 0)
WINDOW = (30, 120, 255)
BOX = (40, 170, 60)
CORNER = (200, 0, 0)


def write_png(path, rgb: np.ndarray) -> Path:
    """(H, W, 3) uint8 → an 8-bit RGB PNG (filter 0 on every row)."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w, _ = rgb.shape
    raw = np.concatenate([np.zeros((h, 1), np.uint8), rgb.reshape(h, w * 3)], axis=1).tobytes()

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)) \
        + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    path = Path(path)
    path.write_bytes(png)
    return path


class _Canvas:
    def __init__(self, lo: np.ndarray, hi: np.ndarray, size: int, margin: int = 16):
        span = float(max(hi[0] - lo[0], hi[1] - lo[1], 1e-3))
        self.scale = (size - 2 * margin) / span
        self.size, self.margin, self.lo = size, margin, lo
        self.img = np.full((size, size, 3), 255, np.uint8)

    def pixels(self, xy: np.ndarray) -> np.ndarray:
        """World (x, y) → integer (column, row), y up in the picture."""
        col = (xy[:, 0] - self.lo[0]) * self.scale + self.margin
        row = self.size - 1 - ((xy[:, 1] - self.lo[1]) * self.scale + self.margin)
        return np.stack([col, row], axis=1)

    def stamp(self, px: np.ndarray, color, radius: int) -> None:
        px = np.rint(px).astype(int)
        for dx in range(-radius, radius + 1):
            for dy in range(-radius, radius + 1):
                if dx * dx + dy * dy > radius * radius + radius:
                    continue
                c, r = px[:, 0] + dx, px[:, 1] + dy
                ok = (c >= 0) & (c < self.size) & (r >= 0) & (r < self.size)
                self.img[r[ok], c[ok]] = color

    def line(self, p, q, color, width: int) -> None:
        a, b = self.pixels(np.array([p[:2], q[:2]], float))
        n = int(np.hypot(*(b - a)) * 2) + 2
        t = np.linspace(0.0, 1.0, n)[:, None]
        self.stamp(a + (b - a) * t, color, width)


def render_topdown(scene: Scene, xyz: np.ndarray, path, size: int = 1024) -> Path:
    """Draw the scene from above into a `size`×`size` PNG at `path`."""
    if size < 64:
        raise ValueError(f"size must be at least 64 pixels, got {size}")
    xyz = np.asarray(xyz, float).reshape(-1, 3)
    xyz = xyz[np.isfinite(xyz).all(axis=1)]
    ends = np.array([p[:2] for w in scene.walls for p in (w.a, w.b)], float).reshape(-1, 2)
    if len(ends):
        lo, hi = ends.min(axis=0) - 0.5, ends.max(axis=0) + 0.5
    elif len(xyz):  # no walls: frame the bulk of the points, not their far outliers
        lo, hi = np.percentile(xyz[:, :2], 0.5, axis=0), np.percentile(xyz[:, :2], 99.5, axis=0)
    else:
        lo, hi = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    canvas = _Canvas(lo, hi, size)

    if len(xyz):  # grey by how many points fall in each pixel (log), so dense edges show
        px = np.rint(canvas.pixels(xyz[:, :2])).astype(int)
        ok = (px >= 0).all(axis=1) & (px < size).all(axis=1)
        counts = np.zeros((size, size))
        np.add.at(counts, (px[ok, 1], px[ok, 0]), 1.0)
        shade = np.log1p(counts) / max(np.log1p(counts.max()), 1e-9)
        grey = (210 - 190 * shade).astype(np.uint8)
        hit = counts > 0
        canvas.img[hit] = grey[hit][:, None]

    width = max(1, size // 512)
    for box in scene.bboxes:
        c = bbox_corners(box)[[0, 1, 3, 2]]
        for k in range(4):
            canvas.line(c[k], c[(k + 1) % 4], BOX, max(1, width - 1))
    for w in scene.walls:
        canvas.line(w.a, w.b, WALL, width)
    walls = scene.wall_by_id()
    for openings, color in ((scene.doors, DOOR), (scene.windows, WINDOW)):
        for o in openings:
            wall = walls.get(o.wall0_id)
            u = wall_vector(wall)[0] if wall is not None else np.array([1.0, 0.0])
            c = np.array(o.position[:2], float)
            canvas.line(c - u * o.width / 2, c + u * o.width / 2, color, width + 2)
    if ends.size:
        canvas.stamp(canvas.pixels(ends), CORNER, width + 1)
    return write_png(path, canvas.img)
