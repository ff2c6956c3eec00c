"""SceneScript's layout metric: entity distance on 4 corners, Hungarian-matched F1.

    from model_runtime.metrics import score_scene, aggregate
    report = aggregate([score_scene(pred, gt) for pred, gt in pairs])
    print(report.table())

Needs scipy (for the Hungarian algorithm); the rest of the runtime does not.
"""

from .distance import CLASSES, entity_distance, pairwise_distances, scene_corners
from .score import THRESHOLDS_CM, ClassScore, Report, SceneScore, aggregate, score_scene

__all__ = ["CLASSES", "THRESHOLDS_CM", "ClassScore", "Report", "SceneScore", "aggregate",
           "entity_distance", "pairwise_distances", "scene_corners", "score_scene"]
