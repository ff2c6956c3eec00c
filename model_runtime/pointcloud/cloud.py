"""The point-cloud type every reader returns, and the one error every reader raises.

A reader's job ends with `make_cloud`: it casts to float32, drops the rows that are
not finite (counting them in `warnings`) and refuses a cloud of 0 valid points, so
that no caller ever receives a silent empty cloud.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class CloudReadError(ValueError):
    """A scan that cannot be read: the message is one line naming the file and the reason."""

    MAX_REASON = 300  # characters: a library's multi-page diagnostics are not a message

    def __init__(self, source, reason: str):
        self.source = str(source)
        # Libraries (pye57, laspy) put debug dumps with line breaks into their errors;
        # the promise is one line, so keep the first non-empty one, shortened.
        lines = [line.strip() for line in str(reason).splitlines() if line.strip()]
        reason = lines[0] if lines else "unreadable"
        self.reason = reason if len(reason) <= self.MAX_REASON else reason[: self.MAX_REASON - 1] + "…"
        super().__init__(f"{self.source}: {self.reason}")


@dataclass
class PointCloud:
    """xyz (N,3) float32 in metres; colors (N,3) float32 in [0,1] or None;
    confidence (N,) float32 (higher is better) or None; warnings about what was dropped;
    up: the axis the file's format defines as vertical ("z": Aria's gravity-aligned world
    frame, LAS elevations), or "" where the format does not say and the frame is estimated."""

    xyz: np.ndarray
    colors: np.ndarray | None = None
    confidence: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)
    source: str = ""
    up: str = ""

    def __len__(self) -> int:
        return len(self.xyz)

    def subset(self, keep: np.ndarray) -> PointCloud:
        """The points selected by a boolean mask or an index array."""
        return PointCloud(
            xyz=self.xyz[keep],
            colors=None if self.colors is None else self.colors[keep],
            confidence=None if self.confidence is None else self.confidence[keep],
            warnings=list(self.warnings),
            source=self.source,
            up=self.up,
        )

    def transformed(self, matrix: np.ndarray) -> PointCloud:
        """The cloud moved by a rigid 4×4 transform (computed in float64, stored float32)."""
        m = np.asarray(matrix, dtype=np.float64)
        xyz = (self.xyz @ m[:3, :3].T.astype(np.float64) + m[:3, 3]).astype(np.float32)
        return PointCloud(xyz, self.colors, self.confidence, list(self.warnings), self.source)


def normalise_colors(colors: np.ndarray) -> np.ndarray:
    """Colours as float32 in [0,1], whether stored as integers 0..255 or floats.

    Works in place on its one float32 copy: with 20 million points every extra copy of
    the colours is another 240 MB."""
    out = colors.astype(np.float32)
    if colors.dtype.kind in "ui":
        scale = 65535.0 if colors.dtype.itemsize >= 2 and colors.max(initial=0) > 255 else 255.0
        out /= np.float32(scale)
        return out
    out[~np.isfinite(out)] = 0.0
    if out.max(initial=0.0) > 1.0:  # floats holding 0..255
        out /= np.float32(255.0)
    np.clip(out, 0.0, 1.0, out=out)
    return out


def make_cloud(source, xyz, colors=None, confidence=None, warnings=None, up: str = "") -> PointCloud:
    """Finish a reader's arrays into a PointCloud: float32, finite rows only, never empty."""
    warnings = list(warnings or [])
    xyz = np.asarray(xyz)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise CloudReadError(source, f"expected N×3 coordinates, got shape {xyz.shape}")
    if xyz.dtype != np.float32:
        xyz = xyz.astype(np.float32)  # also clips doubles beyond float32 to inf, dropped below
    rows = len(xyz)
    if rows == 0:
        raise CloudReadError(source, "0 points in the file")
    if colors is not None:
        colors = normalise_colors(np.asarray(colors))
    if confidence is not None:
        confidence = np.asarray(confidence, dtype=np.float32)

    valid = np.isfinite(xyz).all(axis=1)
    if confidence is not None:
        valid &= np.isfinite(confidence)
    bad = rows - int(np.count_nonzero(valid))
    if bad == rows:
        raise CloudReadError(source, f"0 valid points ({rows} rows, all with NaN/inf)")
    if bad:  # only copy when something is dropped: big clouds stay one copy
        warnings.append(f"{bad} rows with NaN/inf dropped")
        xyz = xyz[valid]
        colors = None if colors is None else colors[valid]
        confidence = None if confidence is None else confidence[valid]
    return PointCloud(xyz=xyz, colors=colors, confidence=confidence, warnings=warnings, source=str(source), up=up)


def parse_count(source, text: str, what: str, limit: int | None = None) -> int:
    """A count from a header (points, elements, sizes): a non-negative integer, within `limit`."""
    try:
        value = int(text)
    except ValueError:
        raise CloudReadError(source, f"header {what} {text!r} is not an integer") from None
    if value < 0:
        raise CloudReadError(source, f"header {what} {value} is negative")
    if limit is not None and value > limit:
        raise CloudReadError(source, f"header {what} {value} is larger than the file could hold")
    return value
