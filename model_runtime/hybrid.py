"""The hybrid method's rule: the network's layout, refined, unless the scan clearly
supports the geometric reconstruction better.

Both scenes have been fitted to the same points, so every wall carries a confidence
(the share of its surface the scan covers, times how tight its fit is). A scene's
*support* is the sum over its walls of length × (confidence − DOUBT): a wall the
points show well adds its length, a wall the points contradict (confidence below
DOUBT: little or nothing of it was scanned) takes length away, so neither inventing
walls nor leaving real ones out pays. The geometric scene is taken when it has walls
and its support exceeds the network's by MARGIN (a share of the larger); otherwise
the network's scene stands, with its own confidences telling the user which entities
to check (an empty answer is no answer: a walk that closed no room still gets the
network's reading of it, marked as doubtful).
numpy only.
"""

from __future__ import annotations

from . import geometry
from .language import Scene
from .refine import confidence

DOUBT = 0.25
MARGIN = 0.10


def support(scene: Scene) -> float:
    """Σ over the walls of length × (confidence − DOUBT); a wall without a confidence counts as doubtful."""
    total = 0.0
    for wall in scene.walls:
        c = confidence(wall)
        total += geometry.wall_vector(wall)[1] * ((c if c is not None else 0.0) - DOUBT)
    return total


def choose(network: Scene, geometric: Scene) -> tuple[Scene, dict]:
    """(the chosen scene, {"chosen": "network" | "geometric", "support": {...}})."""
    s_net, s_geo = support(network), support(geometric)
    take_geometric = bool(geometric.walls) and s_geo > s_net + MARGIN * max(abs(s_net), abs(s_geo), 1e-9)
    return (geometric if take_geometric else network), {
        "chosen": "geometric" if take_geometric else "network",
        "support": {"network": round(s_net, 3), "geometric": round(s_geo, 3)}}
