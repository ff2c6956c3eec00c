"""The layout metric on hand-made cases whose answers are worked out on paper."""

import math

import numpy as np
import pytest

from model_runtime import geometry
from model_runtime.language import Door, Scene, Wall, Window
from model_runtime.metrics import THRESHOLDS_CM, aggregate, entity_distance, pairwise_distances, scene_corners, score_scene
from model_runtime.metrics.distance import linear_sum_assignment
from model_runtime.metrics.oracle import hand_built_scenes, markdown_table, oracle_reports, perturb, row_of_rooms


def wall(i, a, b, height=2.5):
    return Wall(id=i, a=(a[0], a[1], 0.0), b=(b[0], b[1], 0.0), height=height)


def shifted(w, dx=0.0, dy=0.0):
    return Wall(id=w.id, a=(w.a[0] + dx, w.a[1] + dy, w.a[2]), b=(w.b[0] + dx, w.b[1] + dy, w.b[2]), height=w.height)


def room(x0=0.0, y0=0.0, w=4.0, d=3.0, first_id=0):
    pts = [(x0, y0), (x0 + w, y0), (x0 + w, y0 + d), (x0, y0 + d)]
    return [wall(first_id + k, pts[k], pts[(k + 1) % 4]) for k in range(4)]


def parallel_walls(n=4, spacing=3.0):
    """Walls along x, `spacing` apart: each prediction can only match its own truth."""
    return [wall(k, (0.0, spacing * k), (4.0, spacing * k)) for k in range(n)]


# ---------------------------------------------------------------------------------
# Entity distance


def test_distance_of_an_entity_to_itself_is_zero():
    c = geometry.wall_corners(wall(0, (1.0, 2.0), (4.0, 6.0)))
    assert entity_distance(c, c) == 0.0


def test_reversed_endpoints_are_the_same_wall():
    forward = geometry.wall_corners(wall(0, (0.0, 0.0), (4.0, 0.0)))
    backward = geometry.wall_corners(wall(0, (4.0, 0.0), (0.0, 0.0)))
    assert entity_distance(forward, backward) == 0.0
    # Compared corner by corner in written order they would be a whole length apart.
    assert np.linalg.norm(forward - backward, axis=1).max() == pytest.approx(4.0)


def test_distance_is_the_worst_corner():
    # Same base, 0.3 m taller: the two top corners move 0.3 m, the bottom ones not at all.
    low = geometry.wall_corners(wall(0, (0.0, 0.0), (4.0, 0.0), height=2.5))
    high = geometry.wall_corners(wall(0, (0.0, 0.0), (4.0, 0.0), height=2.8))
    assert entity_distance(low, high) == pytest.approx(0.3)
    # Shifted 3 cm along x and 4 cm along y: every corner is 5 cm away.
    moved = geometry.wall_corners(shifted(wall(0, (0.0, 0.0), (4.0, 0.0)), 0.03, 0.04))
    assert entity_distance(low, moved) == pytest.approx(0.05)


def test_a_door_lies_in_its_walls_plane():
    # A 1 m wide door centred at the origin, on a wall along x vs a wall along y:
    # its corners are (±0.5, 0, ±1) vs (0, ±0.5, ±1); the best pairing leaves each
    # corner √(0.5² + 0.5²) from its partner.
    along_x = Scene(walls=[wall(0, (-2.0, 0.0), (2.0, 0.0))],
                    doors=[Door(id=1000, wall0_id=0, wall1_id=-1, position=(0.0, 0.0, 1.0), width=1.0, height=2.0)])
    along_y = Scene(walls=[wall(0, (0.0, -2.0), (0.0, 2.0))], doors=along_x.doors)
    d = entity_distance(scene_corners(along_x)["door"][0], scene_corners(along_y)["door"][0])
    assert d == pytest.approx(math.sqrt(0.5))


def test_an_opening_naming_no_wall_goes_on_the_nearest_wall_or_stays_x_aligned():
    y_wall = wall(0, (0.0, -2.0), (0.0, 2.0))
    window = Window(id=2000, wall0_id=0, wall1_id=-1, position=(0.02, 0.0, 1.5), width=1.0, height=1.0)
    named = scene_corners(Scene(walls=[y_wall], windows=[window]))["window"][0]
    unnamed = scene_corners(Scene(walls=[y_wall], windows=[Window(**{**window.__dict__, "wall0_id": 99})]))["window"][0]
    np.testing.assert_allclose(unnamed, named)
    assert np.ptp(named[:, 0]) == 0.0 and np.ptp(named[:, 1]) == pytest.approx(1.0)  # along y
    alone = scene_corners(Scene(windows=[Window(**{**window.__dict__, "wall0_id": 99})]))["window"][0]
    assert np.ptp(alone[:, 0]) == pytest.approx(1.0) and np.ptp(alone[:, 1]) == 0.0  # along x


def test_pairwise_distances_agree_with_the_hungarian_reference():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(30, 4, 3)), rng.normal(size=(20, 4, 3))
    reference = np.array([[entity_distance(x, y) for y in b] for x in a])
    np.testing.assert_allclose(pairwise_distances(a, b), reference, rtol=0, atol=1e-12)
    assert pairwise_distances(a[:0], b).shape == (0, 20)


def test_entity_distance_rejects_wrong_shapes():
    with pytest.raises(ValueError, match=r"\(4, 3\)"):
        entity_distance(np.zeros((3, 3)), np.zeros((4, 3)))


# ---------------------------------------------------------------------------------
# One scene


def test_identity_scores_one():
    gt = row_of_rooms([3.0, 4.0, 2.5], depth=3.5)
    score = score_scene(gt, gt)
    for c in ("wall", "door", "window"):
        assert score.classes[c].f1_curve().tolist() == [1.0] * len(THRESHOLDS_CM)
    report = aggregate([score])
    assert report.mean_f1_5cm == 1.0 and report.mean_avg_f1 == 1.0


def test_a_wall_shifted_3cm_hits_at_5cm_and_misses_at_2cm():
    gt = Scene(walls=[wall(0, (0.0, 0.0), (4.0, 0.0))])
    pred = Scene(walls=[shifted(gt.walls[0], dx=0.03)])
    walls = score_scene(pred, gt).classes["wall"]
    assert walls.f1(0.05) == 1.0
    assert walls.f1(0.02) == 0.0
    assert walls.f1(0.03) == 1.0  # "at most t"
    # Misses at 1 and 2 cm, hits at the 14 other thresholds.
    report = aggregate([score_scene(pred, gt)])
    assert report.classes["wall"].f1_5cm == 1.0
    assert report.classes["wall"].avg_f1 == pytest.approx(14 / 16)
    assert report.classes["wall"].median_m == pytest.approx(0.03)


def test_reversed_walls_score_one():
    gt = Scene(walls=room())
    pred = Scene(walls=[Wall(id=w.id, a=w.b, b=w.a, height=w.height) for w in reversed(gt.walls)])
    assert aggregate([score_scene(pred, gt)]).mean_avg_f1 == 1.0


def test_extra_and_missing_walls():
    gt = Scene(walls=room())
    # 3 of the 4 walls right, plus 2 walls 20 m away: TP 3 of 5 predicted and 4 true.
    extra = [wall(10, (20.0, 20.0), (24.0, 20.0)), wall(11, (20.0, 25.0), (24.0, 25.0))]
    pred = Scene(walls=gt.walls[:3] + extra)
    walls = score_scene(pred, gt).classes["wall"]
    assert (walls.n_pred, walls.n_gt, len(walls.matched)) == (5, 4, 4)
    assert walls.f1_curve() == pytest.approx([2 * 3 / (5 + 4)] * 16)  # P=3/5, R=3/4: F1=2/3
    # Only 1 of 4 predicted: TP 1, F1 = 2·1/(1+4) = 0.4.
    assert score_scene(Scene(walls=gt.walls[:1]), gt).classes["wall"].f1(0.05) == pytest.approx(0.4)
    # Hungarian, not greedy: the far walls must not steal the true walls' matches.
    assert sorted(walls.matched)[:3] == [0.0, 0.0, 0.0]


def test_a_class_absent_from_both_is_skipped_and_one_absent_from_truth_scores_zero():
    gt = Scene(walls=room())
    score = score_scene(gt, gt)
    assert score.scored_classes() == ["wall"]
    assert aggregate([score]).mean_f1_5cm == 1.0  # not 1/3: doors and windows are skipped
    door = Door(id=1000, wall0_id=0, wall1_id=-1, position=(2.0, 0.0, 1.0), width=0.9, height=2.0)
    extra = score_scene(Scene(walls=gt.walls, doors=[door]), gt)
    assert extra.classes["door"].f1(0.05) == 0.0
    assert aggregate([extra]).mean_f1_5cm == pytest.approx(0.5)  # walls 1, doors 0, windows skipped


def test_empty_prediction_scores_zero():
    gt = row_of_rooms([3.0, 3.0], depth=3.0)
    report = aggregate([score_scene(Scene(), gt)])
    for c in ("wall", "door", "window"):
        assert report.classes[c].f1_5cm == 0.0 and report.classes[c].avg_f1 == 0.0
        assert report.classes[c].median_m is None  # nothing was matched
    assert report.mean_avg_f1 == 0.0


def test_both_empty_is_no_score_not_a_crash():
    report = aggregate([score_scene(Scene(), Scene())])
    assert report.mean_f1_5cm is None and report.n_mean_scenes == 0
    assert "-" in report.table() and "mean_f1@5cm=nan" in report.summary_line()


def test_absurd_coordinates_are_a_miss_not_a_crash():
    gt = Scene(walls=room())
    far = Wall(id=9, a=(1e200, 0.0, 0.0), b=(-1e200, 1e200, 0.0), height=1e200)
    walls = score_scene(Scene(walls=gt.walls[:3] + [far]), gt).classes["wall"]
    assert walls.f1(1.0) == pytest.approx(2 * 3 / 8)


def test_many_entities_stay_fast_enough_to_run_in_a_test():
    rng = np.random.default_rng(0)
    gt = Scene(walls=[wall(i, tuple(rng.uniform(0, 30, 2)), tuple(rng.uniform(0, 30, 2))) for i in range(300)])
    pred = Scene(walls=[shifted(w, 0.01) for w in gt.walls])
    assert score_scene(pred, gt).classes["wall"].f1(0.05) == 1.0


# ---------------------------------------------------------------------------------
# Over scenes


def test_aggregate_averages_per_scene_then_over_scenes():
    walls = parallel_walls()
    a = Scene(walls=walls)
    door = Door(id=1000, wall0_id=0, wall1_id=-1, position=(2.0, 0.0, 1.0), width=0.9, height=2.0)
    window = Window(id=2000, wall0_id=1, wall1_id=-1, position=(2.0, 3.0, 1.5), width=1.0, height=1.0)
    b_gt = Scene(walls=walls, doors=[door], windows=[window])
    moved_door = Door(**{**door.__dict__, "position": (2.03, 0.0, 1.0)})
    b_pred = Scene(walls=[shifted(w, d) for w, d in zip(walls, (0.01, 0.02, 0.04, 0.10))], doors=[moved_door])
    report = aggregate([score_scene(a, a), score_scene(b_pred, b_gt)])

    # Walls, scored in both scenes: scene a all 1; scene b hits at 5 cm 3 of 4 → 2·3/8.
    assert report.classes["wall"].n_scenes == 2
    assert report.classes["wall"].f1_5cm == pytest.approx((1 + 0.75) / 2)
    # Doors only in scene b: 3 cm off → 1 at 5 cm, 14/16 on average; windows missed → 0.
    assert report.classes["door"].n_scenes == 1
    assert (report.classes["door"].f1_5cm, report.classes["door"].avg_f1) == (1.0, pytest.approx(14 / 16))
    assert report.classes["window"].avg_f1 == 0.0
    # Mean: scene a (walls only) 1; scene b (0.75 + 1 + 0) / 3 at 5 cm.
    assert report.mean_f1_5cm == pytest.approx((1 + 1.75 / 3) / 2)
    # Pooled wall distances: four zeros from a, 1/2/4/10 cm from b.
    d = np.array([0, 0, 0, 0, 0.01, 0.02, 0.04, 0.10])
    assert report.classes["wall"].median_m == pytest.approx(np.median(d)) == pytest.approx(0.005)
    assert report.classes["wall"].p90_m == pytest.approx(0.04 + 0.3 * 0.06)  # 90 % of the way: index 6.3

    as_dict = report.as_dict()
    assert as_dict["scenes"] == 2 and as_dict["thresholds_cm"] == list(THRESHOLDS_CM)
    assert as_dict["classes"]["door"]["f1_by_threshold"][:2] == [0.0, 0.0]
    assert as_dict["mean"]["f1_5cm"] == pytest.approx(report.mean_f1_5cm)
    table = report.table()
    assert table.splitlines()[1].split()[:3] == ["class", "F1@5cm", "avg"]
    assert any(line.startswith("door") and "0.875" in line for line in table.splitlines())


# ---------------------------------------------------------------------------------
# The perturbed oracle


def test_perturb_moves_every_coordinate_by_about_sigma():
    gt = hand_built_scenes()[2]
    noisy = perturb(gt, 0.03, np.random.default_rng(0))
    before = np.array([[*w.a, *w.b, w.height] for w in gt.walls] + [[*o.position, o.width, o.height, 0, 0] for o in gt.openings])
    after = np.array([[*w.a, *w.b, w.height] for w in noisy.walls] + [[*o.position, o.width, o.height, 0, 0] for o in noisy.openings])
    delta = (after - before)[:len(gt.walls)]
    assert np.all(delta != 0)
    assert 0.02 < delta.std() < 0.04
    assert [o.wall0_id for o in noisy.openings] == [o.wall0_id for o in gt.openings]
    assert perturb(gt, 0.0, np.random.default_rng(0)).walls == gt.walls


def test_the_oracle_gets_worse_with_more_noise():
    reports = oracle_reports(hand_built_scenes()[:3], noise_cm=(0.1, 3, 10))
    avg = [r.mean_avg_f1 for r in reports.values()]
    assert reports[0.1].mean_f1_5cm == 1.0
    assert avg[0] > avg[1] > avg[2] > 0
    table = markdown_table(reports)
    assert table.count("**mean**") == 3 and len(table.splitlines()) == 2 + 3 * 4


def test_hand_built_scenes_are_valid_ground_truth():
    for scene in hand_built_scenes():
        assert geometry.check_openings(scene) == []
        assert len(geometry.find_rooms(scene.walls)) == len(scene.windows)  # one window per room


def test_linear_sum_assignment_is_scipys():
    rows, cols = linear_sum_assignment(np.array([[1.0, 0.0], [0.0, 1.0]]))
    assert cols.tolist() == [1, 0]


def test_the_oracle_runs_on_the_synthetic_generator_when_it_is_there():
    pytest.importorskip("model_runtime.synth")
    from model_runtime.metrics.oracle import oracle_scenes

    scenes, source = oracle_scenes(2, seed=5)
    assert "generate_scene" in source and len(scenes) == 2
    assert all(isinstance(s, Scene) and s.walls for s in scenes)
    assert oracle_reports(scenes, noise_cm=(0.1,))[0.1].mean_f1_5cm == 1.0
