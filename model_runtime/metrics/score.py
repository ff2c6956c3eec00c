"""SceneScript's layout F1: per scene and class, Hungarian matching on entity distance.

For one scene and one class (walls, doors or windows), predictions are matched to
ground truth by the Hungarian algorithm on the entity distance. A matched pair is
a true positive at threshold t when its distance is at most t, so

    F1(t) = 2·TP(t) / (#predicted + #ground truth)

(the same as 2PR/(P+R)). A class absent from both prediction and truth is skipped in
that scene; predicted but absent, or absent but present, scores 0. We report F1 at
5 cm and the average F1 over THRESHOLDS_CM, per class and their mean: each figure is
computed per scene first and then averaged over the scenes where it is defined. The
class mean of a scene is the mean over its non-skipped classes. Median and 90th
percentile entity distances pool the matched pairs of all scenes (the paper's Table 5).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..language import LineError, Scene
from .distance import CLASSES, linear_sum_assignment, pairwise_distances, scene_corners

THRESHOLDS_CM = (1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 15, 25, 30, 50, 75, 100)
THRESHOLDS_M = np.array(THRESHOLDS_CM, float) / 100
HEADLINE_CM = 5
_HEADLINE = THRESHOLDS_CM.index(HEADLINE_CM)
# A nanometre of slack so that a distance of exactly t (3 cm shifted, computed as
# 0.030000000000000027 m) counts as "at most t", as it does on paper.
_TOLERANCE_M = 1e-9
# Stands in for inf/NaN distances (absurd coordinates) so the matching stays solvable.
_FAR_M = 1e12


@dataclass
class ClassScore:
    """One class in one scene: how many on each side, and the matched pairs' distances."""

    n_pred: int
    n_gt: int
    matched: np.ndarray  # metres, one per Hungarian-matched pair (min(n_pred, n_gt) of them)

    @property
    def skipped(self) -> bool:
        return self.n_pred == 0 and self.n_gt == 0

    def f1_curve(self) -> np.ndarray:
        """F1 at every threshold of THRESHOLDS_CM."""
        tp = (self.matched[None, :] <= THRESHOLDS_M[:, None] + _TOLERANCE_M).sum(axis=1)
        return 2.0 * tp / (self.n_pred + self.n_gt)

    def f1(self, threshold_m: float) -> float:
        tp = int(np.count_nonzero(self.matched <= threshold_m + _TOLERANCE_M))
        return 2.0 * tp / (self.n_pred + self.n_gt)


@dataclass
class SceneScore:
    name: str
    classes: dict[str, ClassScore]
    malformed: list[LineError] = field(default_factory=list)  # prediction lines left out
    missing: bool = False  # no prediction file: scored as an empty script

    def scored_classes(self) -> list[str]:
        return [c for c in CLASSES if not self.classes[c].skipped]

    def mean_curve(self) -> np.ndarray | None:
        """Mean F1 curve over the classes present in prediction or truth; None if none is."""
        curves = [self.classes[c].f1_curve() for c in self.scored_classes()]
        return np.mean(curves, axis=0) if curves else None


def match_class(pred_corners: np.ndarray, gt_corners: np.ndarray) -> np.ndarray:
    """Distances of the Hungarian matching of (P, 4, 3) predictions to (G, 4, 3) truths."""
    if len(pred_corners) == 0 or len(gt_corners) == 0:
        return np.empty(0)
    distances = pairwise_distances(pred_corners, gt_corners)
    cost = np.where(np.isfinite(distances), np.minimum(distances, _FAR_M), _FAR_M)
    rows, cols = linear_sum_assignment(cost)
    return distances[rows, cols]


def score_scene(pred: Scene, gt: Scene, *, name: str = "",
                malformed: list[LineError] | None = None, missing: bool = False) -> SceneScore:
    """Score one predicted scene against its ground truth (boxes are not part of the layout)."""
    pc, gc = scene_corners(pred), scene_corners(gt)
    classes = {c: ClassScore(n_pred=len(pc[c]), n_gt=len(gc[c]), matched=match_class(pc[c], gc[c]))
               for c in CLASSES}
    return SceneScore(name=name, classes=classes, malformed=list(malformed or []), missing=missing)


# ---------------------------------------------------------------------------------
# Over many scenes


@dataclass
class ClassSummary:
    f1_curve: list[float] | None  # mean over the scenes where the class is scored
    n_scenes: int  # scenes where the class is scored (present in prediction or truth)
    n_pred: int
    n_gt: int
    distances: np.ndarray  # every matched pair's distance, all scenes pooled (metres)

    @property
    def f1_5cm(self) -> float | None:
        return None if self.f1_curve is None else self.f1_curve[_HEADLINE]

    @property
    def avg_f1(self) -> float | None:
        return None if self.f1_curve is None else float(np.mean(self.f1_curve))

    @property
    def median_m(self) -> float | None:
        return float(np.median(self.distances)) if len(self.distances) else None

    @property
    def p90_m(self) -> float | None:
        return float(np.percentile(self.distances, 90)) if len(self.distances) else None


@dataclass
class Report:
    scenes: list[SceneScore]
    classes: dict[str, ClassSummary]
    mean_f1_curve: list[float] | None  # per scene the mean over its classes, then over scenes
    n_mean_scenes: int

    @property
    def mean_f1_5cm(self) -> float | None:
        return None if self.mean_f1_curve is None else self.mean_f1_curve[_HEADLINE]

    @property
    def mean_avg_f1(self) -> float | None:
        return None if self.mean_f1_curve is None else float(np.mean(self.mean_f1_curve))

    @property
    def malformed_lines(self) -> int:
        return sum(len(s.malformed) for s in self.scenes)

    @property
    def missing_predictions(self) -> list[str]:
        return [s.name for s in self.scenes if s.missing]

    def as_dict(self) -> dict:
        """Every figure, JSON-ready (None where a figure is undefined: no scene scored it)."""
        def row(summary: ClassSummary) -> dict:
            return {"f1_5cm": summary.f1_5cm, "avg_f1": summary.avg_f1,
                    "f1_by_threshold": summary.f1_curve,
                    "median_distance_m": summary.median_m, "p90_distance_m": summary.p90_m,
                    "scenes": summary.n_scenes, "predicted": summary.n_pred, "ground_truth": summary.n_gt}

        return {
            "scenes": len(self.scenes),
            "thresholds_cm": list(THRESHOLDS_CM),
            "classes": {c: row(s) for c, s in self.classes.items()},
            "mean": {"f1_5cm": self.mean_f1_5cm, "avg_f1": self.mean_avg_f1,
                     "f1_by_threshold": self.mean_f1_curve, "scenes": self.n_mean_scenes},
            "malformed_lines": self.malformed_lines,
            "scenes_with_malformed_lines": sorted(s.name for s in self.scenes if s.malformed),
            "missing_predictions": self.missing_predictions,
            "per_scene": [self._scene_row(s) for s in self.scenes],
        }

    @staticmethod
    def _scene_row(score: SceneScore) -> dict:
        curve = score.mean_curve()
        return {"name": score.name,
                "f1_5cm": None if curve is None else float(curve[_HEADLINE]),
                "avg_f1": None if curve is None else float(np.mean(curve)),
                "malformed_lines": len(score.malformed), "missing": score.missing}

    def table(self) -> str:
        """A human table: one row per class and their mean, then what went wrong."""
        def num(value, scale=1.0, digits=3) -> str:
            return "-" if value is None else f"{value * scale:.{digits}f}"

        header = f"{'class':<8}{'F1@5cm':>8}{'avg F1':>8}{'median cm':>11}{'p90 cm':>8}{'scenes':>8}{'gt':>7}{'pred':>7}"
        lines = [f"layout F1 over {len(self.scenes)} scene(s), thresholds {', '.join(map(str, THRESHOLDS_CM))} cm",
                 header, "-" * len(header)]
        for c, s in self.classes.items():
            lines.append(f"{c:<8}{num(s.f1_5cm):>8}{num(s.avg_f1):>8}{num(s.median_m, 100, 1):>11}"
                         f"{num(s.p90_m, 100, 1):>8}{s.n_scenes:>8}{s.n_gt:>7}{s.n_pred:>7}")
        lines.append(f"{'mean':<8}{num(self.mean_f1_5cm):>8}{num(self.mean_avg_f1):>8}{'':>11}{'':>8}"
                     f"{self.n_mean_scenes:>8}")
        bad = [s for s in self.scenes if s.malformed]
        lines.append(f"malformed prediction lines: {self.malformed_lines}"
                     + (f" in {len(bad)} scene(s): {', '.join(s.name for s in bad)}" if bad else ""))
        missing = self.missing_predictions
        lines.append(f"missing predictions (scored as empty): {len(missing)}"
                     + (f": {', '.join(missing)}" if missing else ""))
        return "\n".join(lines)

    def summary_line(self) -> str:
        """One line with every figure, for logs and grep."""
        def num(value, digits=4) -> str:
            return "nan" if value is None else f"{value:.{digits}f}"

        parts = [f"scenes={len(self.scenes)}"]
        for c, s in self.classes.items():
            parts += [f"{c}_f1@5cm={num(s.f1_5cm)}", f"{c}_avg_f1={num(s.avg_f1)}",
                      f"{c}_median_cm={num(None if s.median_m is None else s.median_m * 100, 2)}",
                      f"{c}_p90_cm={num(None if s.p90_m is None else s.p90_m * 100, 2)}"]
        parts += [f"mean_f1@5cm={num(self.mean_f1_5cm)}", f"mean_avg_f1={num(self.mean_avg_f1)}",
                  f"malformed_lines={self.malformed_lines}", f"missing_predictions={len(self.missing_predictions)}"]
        return " ".join(parts)


def _mean_curve(curves: list[np.ndarray]) -> list[float] | None:
    return [float(v) for v in np.mean(curves, axis=0)] if curves else None


def aggregate(scores: list[SceneScore]) -> Report:
    """Average the per-scene figures over scenes (each over the scenes where it is defined)."""
    classes = {}
    for c in CLASSES:
        scored = [s.classes[c] for s in scores if not s.classes[c].skipped]
        classes[c] = ClassSummary(
            f1_curve=_mean_curve([cs.f1_curve() for cs in scored]),
            n_scenes=len(scored),
            n_pred=sum(cs.n_pred for cs in scored),
            n_gt=sum(cs.n_gt for cs in scored),
            distances=np.concatenate([cs.matched for cs in scored]) if scored else np.empty(0),
        )
    means = [m for m in (s.mean_curve() for s in scores) if m is not None]
    return Report(scenes=list(scores), classes=classes, mean_f1_curve=_mean_curve(means),
                  n_mean_scenes=len(means))
