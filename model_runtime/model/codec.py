"""The line codec: one scene-script line ↔ one decoder step.

The decoder predicts a whole line per step: a command (START, STOP, wall, door,
window) and that command's parameters. Each parameter is a value on a fixed range,
split into fine bins; the network classifies the bin and regresses where inside the
bin the value lies (a fraction in [0, 1)), which keeps the sharpness of SceneScript's
quantised tokens without their 5 cm floor.

Positions on the floor plan are classified in two stages that match the encoder's
tokens: first the 1.28 m cell (the coarsest voxel level, one token each), then the
2 cm bin inside that cell. The second stage is the same task in every cell — "where
in my cell is the corner?" — so it is learnt from every wall of every scene at once,
instead of separately for each of 1,280 absolute bins.

Walls are written by their two corners (SceneScript's own parameters, and what the
metric compares), the first corner the one with the smaller coordinate along the
wall's main axis; corners are what the scan shows locally, a wall's centre is not.

Numbers live in the *network frame*: the data layer's canonical frame (z up, floor at
0, walls along x and y) shifted so that the scan's lowest x and y are 0. This module
is numpy only: the torch model and the numpy runtime share it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..language import Door, Scene, Wall, Window

START, STOP, WALL, DOOR, WINDOW = range(5)
COMMAND_NAMES = ("START", "STOP", "wall", "door", "window")
ENTITY_COMMANDS = (WALL, DOOR, WINDOW)


@dataclass(frozen=True)
class Param:
    name: str
    low: float
    high: float
    step: float
    cell: float = 0.0  # > 0: the bin is classified as (cell, bin inside the cell), see the module doc

    @property
    def bins(self) -> int:
        return int(round((self.high - self.low) / self.step))

    @property
    def cells(self) -> int:
        """Classes of the first stage: cells of a two-stage parameter, else its bins."""
        return int(round((self.high - self.low) / self.cell)) if self.cell else self.bins

    @property
    def fine(self) -> int:
        """Bins inside one cell (1 for a one-stage parameter)."""
        return self.bins // self.cells

    def split(self, k):
        """bin index → (cell, bin inside the cell); works on numpy arrays too."""
        return k // self.fine, k % self.fine

    def encode(self, value: float) -> tuple[int, float]:
        """(bin, fraction inside it); values outside the range are clamped to it."""
        t = (value - self.low) / self.step
        t = min(max(t, 0.0), self.bins - 1e-6)
        k = int(math.floor(t))
        return k, t - k

    def decode(self, k: int, frac: float) -> float:
        return self.low + (k + min(max(frac, 0.0), 1.0)) * self.step


EXTENT = 25.6  # m: the largest scan footprint the network frame holds
CELL = 1.28  # m: the encoder's coarsest voxel (0.04 m · 2⁵), the first stage of a position
_POS = 0.02  # m: bin width of floor-plan positions (64 bins in a cell)
_XY = 0.025  # m: bin width of heights and sizes


def _position(name: str) -> Param:
    return Param(name, 0.0, EXTENT, _POS, CELL)


PARAMS: dict[int, tuple[Param, ...]] = {
    WALL: (_position("ax"), _position("ay"), _position("bx"), _position("by"),
           Param("height", 1.5, 4.7, _XY), Param("base", -0.8, 0.8, _XY)),
    DOOR: (_position("cx"), _position("cy"), Param("cz", 0.0, 3.2, _XY),
           Param("width", 0.0, 4.0, _XY), Param("height", 0.0, 3.2, _XY)),
}
PARAMS[WINDOW] = PARAMS[DOOR]
MAX_PARAMS = max(len(p) for p in PARAMS.values())


@dataclass
class Line:
    """One decoder step: a command and its parameter values (empty for START/STOP)."""

    command: int
    values: tuple[float, ...] = ()


def entity_to_line(entity) -> Line:
    if isinstance(entity, Wall):
        a, b = entity.a, entity.b
        axis = 0 if abs(b[0] - a[0]) >= abs(b[1] - a[1]) else 1
        if b[axis] < a[axis]:  # a wall has no direction: a→b equals b→a
            a, b = b, a
        base = min(a[2], b[2])
        return Line(WALL, (a[0], a[1], b[0], b[1], entity.height, base))
    command = DOOR if isinstance(entity, Door) else WINDOW
    x, y, z = entity.position
    return Line(command, (x, y, z, entity.width, entity.height))


def line_to_entity(line: Line, entity_id: int):
    """A decoded line → an entity (openings get wall ids later, by geometry.attach_opening)."""
    v = line.values
    if line.command == WALL:
        ax, ay, bx, by, height, base = v
        return Wall(id=entity_id, a=(ax, ay, base), b=(bx, by, base), height=height)
    cls = Door if line.command == DOOR else Window
    return cls(id=entity_id, wall0_id=-1, wall1_id=-1, position=(v[0], v[1], v[2]), width=v[3], height=v[4])


def canonical_order(scene: Scene) -> list:
    """The order the network learns to write a scene in: walls, then doors, then windows,
    each swept along x then y by their first corner or centre (rounded to 5 cm so that near-ties are
    broken by y the same way every time)."""
    def key(line: Line):  # walls that share a first corner go by their second one
        return tuple(round(v / 0.05) for v in line.values[:4])

    ordered = []
    for group in (scene.walls, scene.doors, scene.windows):
        ordered += sorted(group, key=lambda e: key(entity_to_line(e)))
    return ordered


def scene_to_lines(scene: Scene) -> list[Line]:
    """START, the entities in canonical order, STOP."""
    return [Line(START), *(entity_to_line(e) for e in canonical_order(scene)), Line(STOP)]


def lines_to_scene(lines: list[Line]) -> Scene:
    """Entities of the decoded lines, ids in the dataset's ranges (walls 0…, doors 1000…, windows 2000…)."""
    from ..language import DOOR_ID_BASE, WINDOW_ID_BASE

    counters = {WALL: 0, DOOR: DOOR_ID_BASE, WINDOW: WINDOW_ID_BASE}
    entities = []
    for line in lines:
        if line.command not in counters:
            continue
        entities.append(line_to_entity(line, counters[line.command]))
        counters[line.command] += 1
    return Scene.from_entities(entities)


def encode_targets(lines: list[Line], max_len: int) -> dict[str, np.ndarray]:
    """Arrays for training: commands (T,), bins (T, MAX_PARAMS), fractions (T, MAX_PARAMS),
    mask (T, MAX_PARAMS) — parameter slots a command does not use are masked out.
    `values` (T, MAX_PARAMS) normalised to [0, 1] feed the decoder's input embedding."""
    T = min(len(lines), max_len)
    commands = np.full(T, STOP, np.int64)
    bins = np.zeros((T, MAX_PARAMS), np.int64)
    fracs = np.zeros((T, MAX_PARAMS), np.float32)
    mask = np.zeros((T, MAX_PARAMS), bool)
    for t, line in enumerate(lines[:T]):
        commands[t] = line.command
        for j, (param, value) in enumerate(zip(PARAMS.get(line.command, ()), line.values)):
            bins[t, j], fracs[t, j] = param.encode(value)
            mask[t, j] = True
    return {"commands": commands, "bins": bins, "fracs": fracs, "mask": mask,
            "values": normalised_values(commands, bins, fracs)}


def normalised_values(commands: np.ndarray, bins: np.ndarray, fracs: np.ndarray) -> np.ndarray:
    """(T, MAX_PARAMS) each used parameter as a position in [0, 1] of its range; 0 elsewhere."""
    out = np.zeros(bins.shape, np.float32)
    for command, params in PARAMS.items():
        rows = commands == command
        for j, param in enumerate(params):
            out[rows, j] = (bins[rows, j] + fracs[rows, j]) / param.bins
    return out


def decode_step(command: int, bins: np.ndarray, fracs: np.ndarray) -> Line:
    """The chosen command with its parameters' (bin, fraction) → a Line of values."""
    params = PARAMS.get(command, ())
    return Line(command, tuple(p.decode(int(bins[j]), float(fracs[j])) for j, p in enumerate(params)))
