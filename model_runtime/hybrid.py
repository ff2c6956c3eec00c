"""The hybrid method's rule: the geometric reconstruction, exact where the points are,
unless the scan clearly supports the network's refined layout better.

Both scenes have been fitted to the same points, so every wall carries a confidence
(the share of its surface the scan covers, times how tight its fit is). A scene's
*support* is the sum over its walls of length × (confidence − DOUBT): a wall the
points show well adds its length, a wall the points contradict (confidence below
DOUBT: little or nothing of it was scanned) takes length away, so neither inventing
walls nor leaving real ones out pays; a stretch of surface counts once, so writing a
wall twice gains nothing. The network's scene is taken when its support
exceeds the geometric one's by MARGIN (a share of the larger), or when the geometric
method found no walls — a walk that closed no room still gets the network's reading
of it, its confidences telling the user which entities to check — and then takes in
the geometric walls it missed that the points show (confidence at least CLEAR, not
along a wall of its own), and carries the geometric method's doors and windows where
they fit its walls, each on one parallel to the wall it was found in (the network
places few openings yet). Otherwise the geometric scene stands: where both explain
the points equally, the one read from the points is the exact one.
numpy only.
"""

from __future__ import annotations

from dataclasses import replace

from . import geometry
from .geometric.openings import without_overlaps
from .language import Door, Scene
from .refine import confidence

DOUBT = 0.25
MARGIN = 0.20
SAME_SURFACE = 0.1  # m: walls this close along one line stand on one surface
CLEAR = 0.3  # a geometric wall this well supported (a third of it covered, tightly) is added where the network has none


def support(scene: Scene) -> float:
    """Σ over the walls of length × (confidence − DOUBT), each stretch of surface counted
    once: a wall's length that lies along a better-supported wall of the same scene (a
    duplicate, an overlap) does not count again. A wall without a confidence counts as
    doubtful."""
    total = 0.0
    kept: list = []
    for wall in sorted(scene.walls, key=lambda w: -(confidence(w) or 0.0)):
        c = confidence(wall)
        length = geometry.wall_vector(wall)[1]
        total += (length - _overlap(wall, kept)) * ((c if c is not None else 0.0) - DOUBT)
        kept.append(wall)
    return total


def _overlap(wall, others) -> float:
    """How much of `wall`'s length lies along (parallel, within SAME_SURFACE of) the others."""
    length = geometry.wall_vector(wall)[1]
    if length <= 0:
        return 0.0
    spans = []
    for other in others:
        (s0, d0), (s1, d1) = geometry.offset_on_wall(other.a, wall), geometry.offset_on_wall(other.b, wall)
        if not geometry.are_parallel(wall, other) or max(abs(d0), abs(d1)) > SAME_SURFACE:
            continue
        lo, hi = sorted((s0, s1))
        if min(hi, length) > max(lo, 0.0):
            spans.append((max(lo, 0.0), min(hi, length)))
    covered, end = 0.0, 0.0
    for lo, hi in sorted(spans):  # the union of the spans
        lo = max(lo, end)
        if hi > lo:
            covered, end = covered + hi - lo, hi
    return covered


def choose(network: Scene, geometric: Scene) -> tuple[Scene, dict]:
    """(the chosen scene, {"chosen": "network" | "geometric", "support": {...}})."""
    s_net, s_geo = support(network), support(geometric)
    take_network = not geometric.walls or s_net > s_geo + MARGIN * max(abs(s_net), abs(s_geo), 1e-9)
    take_geometric = not take_network
    chosen = geometric if take_geometric else _with_openings_of(_with_walls_it_missed(network, geometric), geometric)
    return chosen, {
        "chosen": "geometric" if take_geometric else "network",
        "support": {"network": round(s_net, 3), "geometric": round(s_geo, 3)}}


def _with_walls_it_missed(network: Scene, geometric: Scene) -> Scene:
    """The network's scene plus the geometric walls it missed that the points show
    clearly: confidence at least CLEAR, and at most half their length along a network
    wall. They get ids after the network's."""
    first = max((w.id for w in network.walls), default=-1) + 1
    missed = [w for w in geometric.walls if (confidence(w) or 0.0) >= CLEAR
              and _overlap(w, network.walls) < 0.5 * geometry.wall_vector(w)[1]]
    if not missed:
        return network
    walls = list(network.walls) + [replace(w, id=first + k) for k, w in enumerate(missed)]
    return replace(network, walls=walls)


def _with_openings_of(network: Scene, geometric: Scene) -> Scene:
    """The network's walls with the geometric method's doors and windows on them, each on
    a network wall parallel to the wall it was found in (an opening's rectangle stands
    along its wall: on a wall at another angle it would be turned off its hole)."""
    if not geometric.openings:
        return network
    walls = geometric.wall_by_id()
    moved = []
    for o in geometric.openings:
        found_in = walls.get(o.wall0_id)
        along = [w for w in network.walls if found_in is None or geometry.are_parallel(w, found_in)]
        moved.append(geometry.attach_opening(replace(o, wall0_id=-1, wall1_id=-1), along))
    moved = [o for o in moved if o is not None]
    return without_overlaps(Scene(walls=list(network.walls), doors=[o for o in moved if isinstance(o, Door)],
                                  windows=[o for o in moved if not isinstance(o, Door)], bboxes=list(network.bboxes)))
