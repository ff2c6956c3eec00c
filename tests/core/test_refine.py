"""Refinement: predicted walls and openings fitted to the scan's points, with a confidence each."""

import math
from dataclasses import replace

import numpy as np
import pytest

from model_runtime import geometry, language
from model_runtime.language import Door, Scene, Wall, Window
from model_runtime.metrics import score_scene
from model_runtime.refine import RefineOptions, confidence, refine_scene
from model_runtime.refine.fitting import clear_surfaces, empty_run, fit_line, histogram_peaks
from model_runtime.refine.grid import PointGrid
from model_runtime.synth import generate_scene


def _plane_points(rng, a, b, z0, z1, step=0.02, noise=0.003, holes=()):
    """Points on the vertical rectangle a→b × [z0, z1], less the holes ((s0, s1, z0, z1) along a→b)."""
    a, b = np.array(a, float), np.array(b, float)
    length = np.linalg.norm(b - a)
    s, z = np.meshgrid(np.arange(0, length, step), np.arange(z0, z1, step))
    s, z = s.ravel(), z.ravel()
    keep = np.ones(len(s), bool)
    for h in holes:
        keep &= ~((s > h[0]) & (s < h[1]) & (z > h[2]) & (z < h[3]))
    u = (b - a) / length
    xy = a + s[keep, None] * u
    pts = np.c_[xy, z[keep]]
    return pts + rng.normal(0, noise, pts.shape)


def _box_room(rng, door=None):
    """A 4 × 3 m room, 2.5 m high, with floor and ceiling points; a door hole in the south wall."""
    corners = [(0, 0), (4, 0), (4, 3), (0, 3)]
    parts = []
    for i in range(4):
        holes = [door] if (door and i == 0) else []
        parts.append(_plane_points(rng, corners[i], corners[(i + 1) % 4], 0.0, 2.5, holes=holes))
    gx, gy = np.meshgrid(np.arange(0.05, 3.95, 0.05), np.arange(0.05, 2.95, 0.05))
    for z in (0.0, 2.5):
        parts.append(np.c_[gx.ravel(), gy.ravel(), np.full(gx.size, z)] + rng.normal(0, 0.003, (gx.size, 3)))
    walls = [Wall(i, (*corners[i], 0.0), (*corners[(i + 1) % 4], 0.0), 2.5) for i in range(4)]
    return np.concatenate(parts), walls


def _shifted(wall: Wall, dx: float, dy: float, dh: float = 0.0) -> Wall:
    return replace(wall, a=(wall.a[0] + dx, wall.a[1] + dy, wall.a[2]), b=(wall.b[0] + dx, wall.b[1] + dy, wall.b[2]),
                   height=wall.height + dh)


def test_walls_snap_to_their_surfaces_and_corners_meet():
    rng = np.random.default_rng(0)
    xyz, truth = _box_room(rng)
    moved = [_shifted(truth[0], 0.03, -0.12, 0.1), _shifted(truth[1], 0.15, 0.05), _shifted(truth[2], -0.06, 0.09, -0.12),
             _shifted(truth[3], -0.1, -0.04)]
    refined, report = refine_scene(Scene(walls=moved), xyz)
    assert report.walls_refined == 4 and not report.kept
    for got, want in zip(refined.walls, truth):
        for p, q in ((got.a, want.a), (got.b, want.b)):
            assert math.dist(p[:2], q[:2]) < 0.01  # corners where the walls' fitted lines cross
        assert abs(got.height - want.height) < 0.02 and abs(geometry.wall_base(got)) < 0.01
        assert 0.5 < confidence(got) <= 1.0
    assert len(geometry.find_rooms(refined.walls)) == 1  # still one closed room


def test_a_door_hole_is_found_and_its_bottom_is_the_floor():
    rng = np.random.default_rng(1)
    xyz, walls = _box_room(rng, door=(1.5, 2.4, -1.0, 2.1))  # 0.9 m wide, 2.1 m high, 1.5 m from the corner
    predicted = Door(1000, 0, -1, (2.05, 0.0, 1.0), 0.7, 1.9)
    refined, report = refine_scene(Scene(walls=walls, doors=[predicted]), xyz)
    door = refined.doors[0]
    assert report.openings_refined == 1
    assert door.position[0] == pytest.approx(1.95, abs=0.02)
    assert door.width == pytest.approx(0.9, abs=0.03) and door.height == pytest.approx(2.1, abs=0.03)
    floor = geometry.wall_base(refined.wall_by_id()[0])
    assert door.position[2] - door.height / 2 == pytest.approx(floor, abs=1e-6) and abs(floor) < 0.01  # on the floor
    assert confidence(door) > 0.5


def test_an_opening_placed_half_a_metre_off_along_its_wall_moves_onto_its_hole():
    # The network finds the right wall more often than the right place on it: the window it
    # writes at s = 2.1 stands for the hole at s 2.6…3.4 (z 1.0…2.0) beside it; a door written
    # 1.2 m from the doorway on the same wall, with only a window's hole near it, stays a door
    # where it was predicted (its hole was not found), and a window further than HOLE_REACH
    # from any hole keeps the model's values.
    rng = np.random.default_rng(2)
    xyz, walls = _box_room(rng, door=(2.6, 3.4, 1.0, 2.0))  # the helper's "door" is any hole in the south wall
    window = Window(2000, 0, -1, (2.1, 0.0, 1.4), 0.6, 0.7)
    far_window = Window(2001, 2, -1, (2.0, 3.0, 1.4), 0.6, 0.7)  # the north wall has no hole
    refined, report = refine_scene(Scene(walls=walls, windows=[window, far_window]), xyz)
    got = {w.id: w for w in refined.windows}
    assert got[2000].position[0] == pytest.approx(3.0, abs=0.02) and got[2000].position[1] == pytest.approx(0.0, abs=0.01)
    assert got[2000].width == pytest.approx(0.8, abs=0.03) and got[2000].height == pytest.approx(1.0, abs=0.03)
    assert got[2000].position[2] == pytest.approx(1.5, abs=0.02) and confidence(got[2000]) > 0.5
    assert got[2001].position[:2] == pytest.approx(far_window.position[:2], abs=1e-3)  # nothing to snap to
    assert got[2001].width == pytest.approx(far_window.width, abs=1e-3) and confidence(got[2001]) < 0.5
    door = Door(1000, 0, -1, (1.6, 0.0, 1.0), 0.8, 2.0)
    refined, _ = refine_scene(Scene(walls=walls, doors=[door]), xyz)
    assert refined.doors[0].position[0] == pytest.approx(1.6, abs=0.05)  # a window's hole is no door's


def test_a_windows_sill_is_read_from_its_reveal_where_the_wall_below_it_was_barely_scanned():
    # A 1.2 × 1.0 m window (s 1.4…2.6, z 0.9…1.9) in a 20 cm deep wall; for half a metre
    # below its sill the face was not scanned, so the face's empty run goes on down past
    # the sill, but the sill's surface through the wall shows where it is.
    from model_runtime.refine.grid import PointGrid
    from model_runtime.refine.holes import face_density, face_points
    from model_runtime.refine.openings import SEARCH, fit_opening
    rng = np.random.default_rng(6)
    xyz, walls = _box_room(rng, door=(1.4, 2.6, 0.9, 1.9))
    below = (xyz[:, 1] < 0.02) & (xyz[:, 0] > 1.3) & (xyz[:, 0] < 2.7) & (xyz[:, 2] > 0.4) & (xyz[:, 2] < 0.92)
    xyz = xyz[~below]
    depth = np.arange(0.05, 0.2, 0.03)  # its front edge unseen: the face shows no sill
    sx, sd = (g.ravel() for g in np.meshgrid(np.arange(1.42, 2.58, 0.03), depth))
    reveal = np.r_[np.c_[sx, -sd, np.full(len(sx), 0.9)], np.c_[sx, -sd, np.full(len(sx), 1.9)]]
    xyz = np.r_[xyz, reveal + rng.normal(0, 0.003, reveal.shape)]
    grid = PointGrid(xyz)
    predicted = Window(2000, 0, -1, (2.0, 0.0, 1.3), 1.1, 1.1)
    # Half a metre from where the face's run ends: as far as the geometric method reads a hole's reveal.
    fit = fit_opening(grid, predicted, walls[0], None, face_density(face_points(grid, walls[0]), walls[0]), level_reach=SEARCH)
    window = fit.opening
    assert window.position[2] - window.height / 2 == pytest.approx(0.9, abs=0.02)  # the sill
    assert window.position[2] + window.height / 2 == pytest.approx(1.9, abs=0.02)
    assert window.width == pytest.approx(1.2, abs=0.03) and fit.edges_found >= 3
    assert fit.sill_seen  # which no door has: of a door's and a window's overlapping holes, this window stands


def _door_with_open_leaf(rng, degrees: float):
    """The box room's south wall with a 0.9 m door (s 1.5…2.4) through it, its jambs through
    the wall (20 cm deep) and its leaf open `degrees` into the room from the hinge at s = 2.4:
    (the point grid, the walls, the south wall's face density)."""
    from model_runtime.refine.grid import PointGrid
    from model_runtime.refine.holes import face_density, face_points
    xyz, walls = _box_room(rng, door=(1.5, 2.4, -1.0, 2.1))
    dz, dd = (g.ravel() for g in np.meshgrid(np.arange(0.0, 2.1, 0.03), np.arange(0.04, 0.2, 0.03)))
    jambs = np.r_[np.c_[np.full(len(dz), 1.5), -dd, dz], np.c_[np.full(len(dz), 2.4), -dd, dz]]
    t, lz = (g.ravel() for g in np.meshgrid(np.arange(0.0, 0.88, 0.02), np.arange(0.0, 2.09, 0.02)))
    angle = math.radians(degrees)
    leaf = np.c_[2.4 - t * math.cos(angle), t * math.sin(angle), lz]
    xyz = np.r_[xyz, jambs, leaf] + rng.normal(0, 0.003, (len(xyz) + len(jambs) + len(leaf), 3))
    grid = PointGrid(xyz)
    return grid, walls, face_density(face_points(grid, walls[0]), walls[0])


def test_a_doors_jambs_are_read_from_its_reveal_where_an_open_leaf_narrows_its_hole():
    # The leaf open 15°: near the face its points fill the doorway's last 10 cm, but the
    # jambs through the wall stand where the hole ends.
    from model_runtime.refine.openings import fit_opening
    grid, walls, density = _door_with_open_leaf(np.random.default_rng(7), 15)
    predicted = Door(1000, 0, -1, (1.95, 0.0, 1.0), 0.8, 2.0)
    fit = fit_opening(grid, predicted, walls[0], None, density)
    door = fit.opening
    assert door.width == pytest.approx(0.9, abs=0.02) and door.position[0] == pytest.approx(1.95, abs=0.01)
    assert door.height == pytest.approx(2.1, abs=0.03) and fit.edges_found >= 3 and not fit.sill_seen


def test_a_holes_jamb_is_read_farther_out_where_a_leaf_nearly_closed_narrows_its_face_by_a_third():
    # The leaf open only 5°: within FACE_BAND of the face it fills the doorway's last 0.35 m.
    # The geometric method's holes (outlined by their reveal) take the jamb that far out; a
    # layout's openings, whose neighbours' jambs can lie as near, keep the short reach and
    # the narrowed reading.
    from model_runtime.refine.openings import HOLE_JAMB_REACH, fit_opening
    grid, walls, density = _door_with_open_leaf(np.random.default_rng(8), 5)
    hole = Door(1000, 0, -1, (1.78, 0.0, 1.0), 0.56, 2.0)  # as the face image reads it
    door = fit_opening(grid, hole, walls[0], None, density, jamb_reach=HOLE_JAMB_REACH).opening
    assert door.width == pytest.approx(0.9, abs=0.02) and door.position[0] == pytest.approx(1.95, abs=0.01)
    narrowed = fit_opening(grid, hole, walls[0], None, density).opening
    assert narrowed.width < 0.7


def test_a_door_whose_far_wall_was_not_found_is_written_on_the_centre_line_where_a_room_lies_beyond():
    """The dataset writes a door between two rooms on its partition's centre line. Where
    the partition's far face is no wall of the scene, the jambs through the wall give its
    depth, and the next room's floor seen through the doorway says it is a partition;
    with nothing beyond (an outside door), the door stays on the room's face."""
    from model_runtime.refine.holes import face_density, face_points
    from model_runtime.refine.openings import fit_opening
    rng = np.random.default_rng(8)
    xyz, walls = _box_room(rng, door=(1.5, 2.4, -1.0, 2.1))
    dz, dd = (g.ravel() for g in np.meshgrid(np.arange(0.0, 2.1, 0.03), np.arange(0.04, 0.2, 0.03)))
    jambs = np.r_[np.c_[np.full(len(dz), 1.5), -dd - 0.01, dz], np.c_[np.full(len(dz), 2.4), -dd - 0.01, dz]]
    gx, gy = (g.ravel() for g in np.meshgrid(np.arange(0.0, 4.0, 0.04), np.arange(-1.5, -0.2, 0.04)))
    next_floor = np.c_[gx, gy, np.zeros(len(gx))]  # the room beyond, from 0.2 m behind the face
    predicted = Door(1000, 0, -1, (1.95, 0.0, 1.0), 0.8, 2.0)
    for extra, depth in ((next_floor, -0.1), (np.zeros((0, 3)), 0.0)):
        grid = PointGrid(np.r_[xyz, jambs, extra] + rng.normal(0, 0.003, (len(xyz) + len(jambs) + len(extra), 3)))
        density = face_density(face_points(grid, walls[0]), walls[0])
        door = fit_opening(grid, predicted, walls[0], None, density, room_on_left=True).opening
        assert door.position[1] == pytest.approx(depth, abs=0.015)
        unsure = fit_opening(grid, predicted, walls[0], None, density).opening  # a network's wall may run either way
        assert unsure.position[1] == pytest.approx(0.0, abs=0.015)
        assert door.width == pytest.approx(0.9, abs=0.02) and door.position[0] == pytest.approx(1.95, abs=0.01)


def test_refinement_brings_perturbed_ground_truth_close_on_a_synthetic_scene():
    synth = generate_scene(1_500_200)
    rng = np.random.default_rng(2)
    moved = Scene(walls=[_shifted(w, *rng.normal(0, 0.04, 2)) for w in synth.scene.walls],
                  doors=synth.scene.doors, windows=synth.scene.windows)
    before = score_scene(moved, synth.scene).classes["wall"]
    refined, _ = refine_scene(moved, synth.xyz[synth.good])
    after = score_scene(refined, synth.scene).classes["wall"]
    assert language.validate(refined) == []
    assert np.median(after.matched) < 0.02 < np.median(before.matched)
    assert after.f1(0.05) >= 0.9 > before.f1(0.05)


def test_a_wall_without_points_keeps_the_models_values():
    rng = np.random.default_rng(3)
    xyz, walls = _box_room(rng)
    far = Wall(9, (10.0, 10.0, 0.0), (12.0, 10.0, 0.0), 2.5)
    refined, report = refine_scene(Scene(walls=[*walls, far]), xyz)
    kept = refined.wall_by_id()[9]
    assert (kept.a, kept.b, kept.height) == (far.a, far.b, far.height)
    assert confidence(kept) == 0.0
    assert any("wall 9" in reason for reason in report.kept)


def test_only_the_chosen_entities_move_and_the_others_stay_byte_identical():
    rng = np.random.default_rng(4)
    xyz, truth = _box_room(rng)
    walls = [replace(w, extra={"confidence": "0.50"}) for w in truth]
    walls[1] = _shifted(walls[1], 0.2, 0.0)  # dragged off its surface
    walls.append(Wall(7, (10.0, 0.0, 0.0), (12.0, 0.0, 0.0), 2.5))  # far away, untouched
    refined, report = refine_scene(Scene(walls=walls), xyz, RefineOptions(band=0.5, only={1}))
    got = refined.wall_by_id()
    assert abs(got[1].a[0] - 4.0) < 0.01 and abs(got[1].b[0] - 4.0) < 0.01
    assert got[7] == walls[4]
    assert got[3] == walls[3]  # shares no corner with wall 1
    assert got[0].b[0] == pytest.approx(4.0, abs=0.01)  # wall 1's neighbours follow its corners
    assert got[0].extra == {"confidence": "0.50"}  # their score was not recomputed


@pytest.mark.parametrize("points", [np.zeros((0, 3)), np.full((50, 3), np.nan), np.array([[1.0, 2.0, np.inf]])])
def test_no_usable_points_changes_nothing(points):
    rng = np.random.default_rng(5)
    _, walls = _box_room(rng)
    refined, report = refine_scene(Scene(walls=walls, windows=[Window(2000, 1, -1, (4.0, 1.5, 1.5), 1.0, 1.0)]), points)
    assert [(w.a, w.b, w.height) for w in refined.walls] == [(w.a, w.b, w.height) for w in walls]
    assert report.walls_refined == 0 and language.validate(refined) == []


def test_a_crowded_cloud_stays_within_time_and_memory():
    rng = np.random.default_rng(6)
    xyz, walls = _box_room(rng)
    many = np.concatenate([xyz, rng.uniform([-50, -50, -5], [50, 50, 5], (2_000_000, 3))])  # far clutter
    refined, _ = refine_scene(Scene(walls=walls), many)
    assert all(math.dist(w.a[:2], v.a[:2]) < 0.02 for w, v in zip(refined.walls, walls))


def test_confidence_is_a_field_plain_readers_keep():
    rng = np.random.default_rng(7)
    xyz, walls = _box_room(rng)
    refined, _ = refine_scene(Scene(walls=walls), xyz)
    text = language.format(refined)
    assert "confidence=" in text
    back = language.parse(text)
    assert [w.extra["confidence"] for w in back.walls] == [w.extra["confidence"] for w in refined.walls]


def test_open3d_proposes_the_same_planes_as_numpy():
    pytest.importorskip("open3d")
    synth = generate_scene(1_500_201)
    rng = np.random.default_rng(8)
    moved = Scene(walls=[_shifted(w, *rng.normal(0, 0.04, 2)) for w in synth.scene.walls],
                  doors=synth.scene.doors, windows=synth.scene.windows)
    a, _ = refine_scene(moved, synth.xyz[synth.good], RefineOptions(use_open3d=False))
    b, _ = refine_scene(moved, synth.xyz[synth.good], RefineOptions(use_open3d=True))
    for w, v in zip(a.walls, b.walls):
        assert math.dist(w.a, v.a) < 0.001 and math.dist(w.b, v.b) < 0.001


def test_fit_line_ignores_clutter_and_empty_run_finds_edges():
    rng = np.random.default_rng(9)
    s = rng.uniform(0, 4, 400)
    xy = np.c_[s, 0.002 * s + rng.normal(0, 0.003, 400)]
    clutter = np.c_[rng.uniform(0, 4, 80), rng.uniform(0.05, 0.3, 80)]
    fit = fit_line(np.concatenate([xy, clutter]), np.array([0.0, 0.05]), np.array([1.0, 0.0]))
    assert abs(fit.offset(np.array([2.0, 0.004]))) < 0.003
    values = np.r_[np.arange(0.0, 1.0, 0.01), np.arange(1.8, 3.0, 0.01)]
    assert empty_run(values, 1.4, 0.0, 3.0, 0.02) == pytest.approx((0.99, 1.8), abs=1e-9)
    assert empty_run(values, 0.5, 0.0, 3.0, 0.02) is None  # the centre sits on points
    assert empty_run(np.zeros(0), 0.5, 0.0, 3.0, 0.02) is None  # no points: no edge seen


def test_values_beyond_a_histograms_range_make_no_peak_at_its_edge():
    # A surface at 0 and, beyond the range asked about, a dense one at 0.5: the dense one
    # is no peak at the range's edge (0.3), and a clear surface is one a tenth as strong
    # as the strongest, not the few points of walls running across the range.
    rng = np.random.default_rng(5)
    d = np.r_[rng.normal(0.0, 0.004, 400), rng.normal(0.5, 0.004, 4000), rng.uniform(-0.3, 0.3, 60)]
    peaks = histogram_peaks(d, -0.3, 0.3, 0.01, min_count=2)
    assert peaks and abs(peaks[0][0]) < 0.01 and all(p < 0.28 for p, _ in peaks)
    assert histogram_peaks(np.array([0.5, 0.7]), -0.3, 0.3, 0.01, min_count=0) == []
    clear = clear_surfaces(d, -0.3, 0.3, 30)
    assert len(clear) == 1 and abs(clear[0]) < 0.01


def test_far_outliers_do_not_size_the_grid():
    """A depth that crossed zero lands kilometres away: the floor-plan grid (and the
    geometric method's histograms) must be sized by the scan, not by it."""
    rng = np.random.default_rng(10)
    xyz, walls = _box_room(rng)
    far = np.array([[3.0e6, -2.0e6, 1.0], [-5.0e5, 4.0e6, 0.5]])
    refined, report = refine_scene(Scene(walls=walls), np.concatenate([xyz, far]))
    assert report.walls_refined == 4
    from model_runtime.geometric import reconstruct

    scene, _ = reconstruct(np.concatenate([xyz, far]))
    assert len(scene.walls) == 4


def test_the_extent_drops_nan_inf_and_far_points_without_warnings():
    import warnings

    from model_runtime.refine.grid import within_extent

    rng = np.random.default_rng(12)
    room = rng.uniform([0, 0, 0], [5, 4, 2.5], (5000, 3))
    bad = np.array([[np.nan, 1.0, 1.0], [1.0, np.inf, 1.0], [np.inf, -np.inf, 0.0], [1e308, 1e308, 1e308],
                    [2.0, 2.0, -np.inf], [9.0e5, 1.0, 1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an inf + -inf or an overflow must not warn
        kept = within_extent(np.concatenate([room[:2500], bad, room[2500:]]))
    assert kept.shape == room.shape and np.array_equal(kept, room)
    assert np.shares_memory(within_extent(room), room)  # nothing to drop: the points themselves, no copy
    assert within_extent(np.zeros((0, 3))).shape == (0, 3)


def test_a_dense_scan_is_thinned_the_same_way_every_run_and_fits_as_well():
    rng = np.random.default_rng(11)
    xyz, truth = _box_room(rng)
    dense = np.concatenate([xyz + rng.normal(0, 0.002, xyz.shape) for _ in range(4)])  # ~4 × the points, over MAX_POINTS
    moved = [_shifted(w, 0.04, -0.05) for w in truth]
    first, _ = refine_scene(Scene(walls=moved), dense)
    again, _ = refine_scene(Scene(walls=moved), dense)
    assert first == again
    for got, want in zip(first.walls, truth):
        assert math.dist(got.a[:2], want.a[:2]) < 0.01 and math.dist(got.b[:2], want.b[:2]) < 0.01


@pytest.mark.parametrize("wall", [Wall(0, (1.0, 1.0, 0.0), (1.0, 1.0, 0.0), 2.5),  # no length
                                  Wall(0, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 0.0),  # no height
                                  Wall(0, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 2.5)])
@pytest.mark.parametrize("points", [np.zeros((0, 3)), np.full((10, 3), np.nan), "room"])
def test_the_holes_of_a_degenerate_wall_or_an_empty_scan_are_none(wall, points):
    from model_runtime.refine.grid import PointGrid
    from model_runtime.refine.holes import wall_holes
    if isinstance(points, str):
        points, _ = _box_room(np.random.default_rng(7))  # a closed room: its south wall has no hole
    assert wall_holes(PointGrid(points), wall) == []


def test_the_point_grid_gives_every_point_of_the_cells_near_a_segment_and_no_other():
    rng = np.random.default_rng(5)
    xyz = np.c_[rng.uniform(-3, 9, (5000, 2)), rng.uniform(0, 2.5, 5000)]
    grid = PointGrid(xyz)
    a, b, reach = np.array([0.3, 1.1]), np.array([4.2, 1.4]), 0.4
    near = grid.points_near(a, b, reach)
    cell = np.floor((xyz[:, :2] - xyz[:, :2].min(0)) / grid.cell)
    lo = np.floor((np.minimum(a, b) - reach - xyz[:, :2].min(0)) / grid.cell)
    hi = np.floor((np.maximum(a, b) + reach - xyz[:, :2].min(0)) / grid.cell)
    expected = xyz[((cell >= lo) & (cell <= hi)).all(1)]
    assert len(near) == len(expected) and sorted(map(tuple, near)) == sorted(map(tuple, expected))
    assert len(grid.points_near(np.array([50.0, 50.0]), np.array([60.0, 50.0]), 0.4)) == 0  # off the grid
    empty = PointGrid(np.zeros((0, 3)))
    assert empty.points_near(a, b, reach).shape == (0, 3)


def test_thinning_is_a_fixed_even_draw_in_the_points_order():
    from model_runtime.refine.grid import thinned

    xyz = np.c_[np.arange(10_000.0), np.zeros(10_000), np.zeros(10_000)]
    few = thinned(xyz, 2_500)
    assert len(few) == 2_500 and (np.diff(few[:, 0]) > 0).all()  # a subset, in order
    assert np.array_equal(few, thinned(xyz, 2_500))  # the same draw every run
    assert abs(np.median(few[:, 0]) - 5_000) < 300  # spread over all of them
    assert thinned(xyz, 10_000) is xyz  # nothing to thin


def test_walls_whose_levels_are_known_keep_them_and_still_snap_to_their_surfaces():
    rng = np.random.default_rng(1)
    xyz, truth = _box_room(rng)
    moved = [_shifted(w, 0.05, -0.04, 0.3) for w in truth]  # 2.8 m high where the points reach 2.5
    read, _ = refine_scene(Scene(walls=moved), xyz)
    kept, _ = refine_scene(Scene(walls=moved), xyz, RefineOptions(keep_levels=True))
    for r, k, want in zip(read.walls, kept.walls, truth):
        assert r.height == pytest.approx(2.5, abs=0.03)  # read from the points
        assert k.height == pytest.approx(2.8) and k.a[2] == 0.0  # kept as given
        assert k.a[:2] == pytest.approx(r.a[:2]) and k.b[:2] == pytest.approx(r.b[:2])  # the same lines and corners
        assert k.a[:2] == pytest.approx(want.a[:2], abs=0.02)


def test_a_barely_seen_wall_fixes_no_corner_of_its_well_seen_neighbours():
    # The east wall (x = 4) was hardly scanned, and predicted 10 cm east of it: its
    # neighbours end at their own last points, not where its line would cut them, and
    # it ends where they do.
    rng = np.random.default_rng(2)
    xyz, truth = _box_room(rng)
    east = (np.abs(xyz[:, 0] - 4.0) < 0.02) & (xyz[:, 2] > 0.05) & (xyz[:, 2] < 2.45)
    xyz = xyz[~east | (rng.random(len(xyz)) < 0.002)]
    predicted = [truth[0], _shifted(truth[1], 0.1, 0.0), truth[2], truth[3]]
    predicted = [replace(predicted[0], b=(4.1, 0.0, 0.0)), predicted[1], replace(predicted[2], a=(4.1, 3.0, 0.0)), predicted[3]]
    refined, _ = refine_scene(Scene(walls=predicted), xyz)
    south, east_wall, north = refined.walls[0], refined.walls[1], refined.walls[2]
    assert south.b[0] == pytest.approx(4.0, abs=0.03) and north.a[0] == pytest.approx(4.0, abs=0.03)
    assert east_wall.a[:2] == pytest.approx(south.b[:2]) and east_wall.b[:2] == pytest.approx(north.a[:2])


def test_a_wall_meeting_a_partition_ends_at_its_own_rooms_face():
    # Room A's north face at y = 0, room B's south face at y = 0.15: one partition. B's west
    # wall (x = 0) was predicted to start at (0, 0), the end of A's wall — the nearest end,
    # but the face of the room beyond. Its points start at y = 0.15: it ends on B's face.
    rng = np.random.default_rng(3)
    xyz = np.concatenate([_plane_points(rng, (4, 0), (0, 0), 0.0, 2.5), _plane_points(rng, (0, 0.15), (4, 0.15), 0.0, 2.5),
                          _plane_points(rng, (0, 0.15), (0, 3), 0.0, 2.5)])
    predicted = [Wall(0, (4.0, 0.0, 0.0), (0.0, 0.0, 0.0), 2.5), Wall(1, (0.0, 0.15, 0.0), (4.0, 0.15, 0.0), 2.5),
                 Wall(2, (0.0, 0.0, 0.0), (0.0, 3.0, 0.0), 2.5)]
    refined, _ = refine_scene(Scene(walls=predicted), xyz)
    assert refined.walls[2].a[:2] == pytest.approx((0.0, 0.15), abs=0.02)
    assert refined.walls[1].a[:2] == pytest.approx((0.0, 0.15), abs=0.02)  # its corner with B's face
    # A wall whose points do reach the nearest end (A's west wall, below) keeps that corner.
    west_a = Wall(3, (0.0, 0.0, 0.0), (0.0, -3.0, 0.0), 2.5)
    refined, _ = refine_scene(Scene(walls=predicted[:2] + [west_a]), np.r_[xyz, _plane_points(rng, (0, 0), (0, -3), 0.0, 2.5)])
    assert refined.walls[2].a[:2] == pytest.approx((0.0, 0.0), abs=0.02)


def test_two_rooms_on_one_line_each_end_on_their_own_face_of_the_partition():
    # The geometric method's loops of two rooms on either side of a partition seen as one
    # line (y = 0) have their corners at the very same points; the partition's faces are
    # at y = 0 and y = 0.12, and the outer walls' faces run on past its ends (their few
    # points across the line are no surface). The north room's wall moves onto its own
    # face, and each room's neighbouring walls follow their own room's wall: ends that
    # coincide pair a wall's end with the next one's start, as a room's walls run round
    # it — not with whichever wall came first.
    rng = np.random.default_rng(4)
    faces = [((4, 0), (0, 0)), ((0, 0.12), (4, 0.12)), ((4, -3), (4, 3)), ((0, 3), (0, -3)), ((0, -3), (4, -3)), ((4, 3), (0, 3))]
    xyz = np.concatenate([_plane_points(rng, a, b, 0.0, 2.5) for a, b in faces])

    def room(first_id, corners):
        return [Wall(first_id + k, (*corners[k], 0.0), (*corners[(k + 1) % 4], 0.0), 2.5) for k in range(4)]

    north, south = room(0, [(0.0, 0.0), (4.0, 0.0), (4.0, 3.0), (0.0, 3.0)]), room(4, [(0.0, -3.0), (4.0, -3.0), (4.0, 0.0), (0.0, 0.0)])
    options = RefineOptions(band=0.14, measured=True, keep_levels=True)  # the geometric method's
    for walls in (north + south, south + north):
        refined = {w.id: w for w in refine_scene(Scene(walls=walls), xyz, options)[0].walls}
        for wall_id, y in ((0, 0.12), (6, 0.0)):  # each room's wall of the partition on its own face
            assert refined[wall_id].a[1] == pytest.approx(y, abs=0.01) and refined[wall_id].b[1] == pytest.approx(y, abs=0.01)
        for first in (0, 4):
            for k in range(4):
                wall, following = refined[first + k], refined[first + (k + 1) % 4]
                assert wall.b[:2] == pytest.approx(following.a[:2], abs=1e-3)


def _sparse_face(rng, length, height, per_m2, hole):
    """A wall's face along x (y = 0) as a sparse scan sees it: points drawn at random,
    `per_m2` of them, none inside `hole` — ("square", s0, s1, z0, z1) or ("round", cx, cz, r)."""
    n = int(per_m2 * length * height)
    s, z = rng.uniform(0, length, n), rng.uniform(0, height, n)
    if hole[0] == "square":
        keep = ~((s > hole[1]) & (s < hole[2]) & (z > hole[3]) & (z < hole[4]))
    else:
        keep = np.hypot(s - hole[1], z - hole[2]) > hole[3]
    return np.c_[s[keep], np.zeros(keep.sum()), z[keep]] + rng.normal(0, 0.003, (keep.sum(), 3))


@pytest.mark.parametrize("seed", range(4))
def test_a_square_hole_in_a_sparse_face_is_a_window_and_a_round_one_is_not(seed):
    # 150 points per m², at random: a band 4 cm either side of a reading's line holds a
    # point every 8 cm, so the nearest to the edge lies anywhere within that — three
    # readings of one edge disagreed by more than the tolerance, and 3 of these 4 scans'
    # windows were lost; a band wide enough for a point every 3 cm reads them.
    from model_runtime.refine.holes import wall_holes
    wall = Wall(0, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 2.6)
    rng = np.random.default_rng(seed)
    square = _sparse_face(rng, 4.0, 2.6, 150, ("square", 1.4, 2.6, 0.9, 1.9))
    found = [box for kind, box in wall_holes(PointGrid(square), wall) if kind == "window"]
    assert len(found) == 1
    assert found[0][0] == pytest.approx(1.4, abs=0.16) and found[0][1] == pytest.approx(2.6, abs=0.16)
    round_ = _sparse_face(rng, 4.0, 2.6, 150, ("round", 2.0, 1.4, 0.6))  # a patch the scan missed
    assert [kind for kind, _ in wall_holes(PointGrid(round_), wall)] == []


@pytest.mark.parametrize("seed", (5, 6, 10))
def test_a_door_whose_jambs_fill_the_image_columns_at_its_edges_is_found(seed):
    # A 240-points-per-m² face (cells of about 14 cm) with a door 1.32–2.455 m: its jambs
    # run through the wall from the floor, and their points at the face fill the image's
    # columns at the hole's edges, each jamb at the far side of its column. The hole's run
    # of empty columns stops about 13 cm short of each jamb, beyond the reveal's reach of
    # its edges, and this face's edges are too ragged for the square test: on these seeds
    # no hole was found. The reveal is now looked for a cell wider as well, where both
    # jambs show down to the floor.
    from model_runtime.refine.holes import wall_holes
    wall = Wall(0, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 2.6)
    rng = np.random.default_rng(seed)
    left, right = 1.32, 2.455
    face = _sparse_face(rng, 4.0, 2.6, 240, ("square", left, right, -1.0, 2.1))
    jambs = [np.c_[np.full(300, x) + rng.normal(0, 0.002, 300), rng.uniform(-0.2, 0.0, 300), rng.uniform(0.0, 2.1, 300)]
             for x in (left, right)]
    doors = [box for kind, box in wall_holes(PointGrid(np.concatenate([face] + jambs)), wall) if kind == "door"]
    assert len(doors) == 1
    s0, s1, z0, z1 = doors[0]
    assert z0 == 0.0 and left < s0 < s1 < right and z1 == pytest.approx(2.1, abs=0.15)


def test_a_windows_end_column_with_its_gap_below_the_sill_is_no_part_of_it():
    # The window's right edge (1.85 m) falls inside the face image's column 1.80–1.95 m,
    # whose longest gap is a stretch the scan missed below the sill: taken into the window,
    # the box read the face beside the hole as the hole's edge, and no window was found.
    from model_runtime.refine.holes import wall_holes
    wall = Wall(0, (0.0, 0.0, 0.0), (2.3, 0.0, 0.0), 3.15)
    face = _plane_points(np.random.default_rng(3), (0, 0), (2.3, 0), 0.0, 3.15, step=0.078,
                         holes=[(1.16, 1.85, 1.05, 2.81), (1.80, 1.96, 0.6, 1.05)])
    found = [box for kind, box in wall_holes(PointGrid(face), wall) if kind == "window"]
    assert len(found) == 1
    s0, s1, z0, z1 = found[0]
    assert s0 == pytest.approx(1.16, abs=0.1) and s1 == pytest.approx(1.85, abs=0.1)
    assert z0 == pytest.approx(1.05, abs=0.1) and z1 == pytest.approx(2.81, abs=0.1)


def test_a_narrow_light_from_the_floor_is_a_hole_though_the_image_shows_it_two_columns_wide():
    # A 0.45 m glazed light from the floor to 2.1 m, its jambs through a 0.2 m wall, in a
    # face of 164 points per m²: the image's cells are 15 cm, and only the two wholly inside
    # the light are empty (0.30 m, narrower than any window) — the slack a window's run
    # of empty columns gets (a cell each side) is a hole's from the floor too.
    from model_runtime.refine.holes import wall_holes
    rng = np.random.default_rng(4)
    wall = Wall(0, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 2.6)
    face = _plane_points(rng, (0, 0), (4, 0), 0.0, 2.6, step=0.078, holes=[(1.26, 1.71, -1.0, 2.1)])
    depth, z = np.meshgrid(np.arange(0.04, 0.2, 0.03), np.arange(0.05, 2.1, 0.03))
    jambs = [np.c_[np.full(depth.size, x), -depth.ravel(), z.ravel()] for x in (1.26, 1.71)]
    holes = wall_holes(PointGrid(np.concatenate([face, *jambs])), wall)
    assert len(holes) == 1
    kind, (s0, s1, z0, z1) = holes[0]
    assert kind == "window" and z0 == pytest.approx(0.0, abs=0.01)
    assert s0 == pytest.approx(1.26, abs=0.16) and s1 == pytest.approx(1.71, abs=0.16)


def test_a_window_over_furniture_that_hides_the_wall_below_it_is_no_door():
    # The box room's south wall with a 0.9 m window (s 1.5…2.4, z 1.0…2.1) and its reveal;
    # a cabinet 1 m high and 0.4 m deep stands against it, so the face below the sill was
    # never seen: the hole looks as if it reached the floor, a door's size. Its lower metre is
    # hidden, its top is not: a window over furniture (found from its reveal). A door's
    # open leaf hides it all.
    from model_runtime.refine.holes import wall_holes
    rng = np.random.default_rng(11)
    xyz, walls = _box_room(rng, door=(1.5, 2.4, -1.0, 2.1))
    front = _plane_points(rng, (1.3, 0.4), (2.6, 0.4), 0.0, 1.0)
    gx, gy = (g.ravel() for g in np.meshgrid(np.arange(1.3, 2.6, 0.02), np.arange(0.06, 0.4, 0.02)))
    top = np.c_[gx, gy, np.full(len(gx), 1.0)]
    dz, dd = (g.ravel() for g in np.meshgrid(np.arange(1.0, 2.1, 0.03), np.arange(0.04, 0.2, 0.03)))
    jambs = np.r_[np.c_[np.full(len(dz), 1.5), -dd, dz], np.c_[np.full(len(dz), 2.4), -dd, dz]]
    ds, dd = (g.ravel() for g in np.meshgrid(np.arange(1.5, 2.4, 0.03), np.arange(0.04, 0.2, 0.03)))
    sill_and_head = np.r_[np.c_[ds, -dd, np.full(len(ds), 1.0)], np.c_[ds, -dd, np.full(len(ds), 2.1)]]
    holes = wall_holes(PointGrid(np.concatenate([xyz, front, top, jambs, sill_and_head])), walls[0])
    assert [kind for kind, _ in holes] == ["window"]  # from its reveal
    grid, walls, _ = _door_with_open_leaf(np.random.default_rng(7), 15)
    assert "door" in [kind for kind, _ in wall_holes(grid, walls[0])]


def test_a_windows_jambs_are_read_through_the_wall_not_on_its_glazing_frame():
    # A 1.2 × 1.0 m window (s 1.5…2.7, z 1.0…2.0) in a 20 cm deep wall, its jambs across
    # the depth and its glazing frame 12 cm in, its bars 6 cm wide (a semi-dense scan sees
    # a frame mostly at its rims: here, the bars' inner rims); a few stray points in the
    # face's band 5 cm inside each jamb end the face's empty run there, and the frame's
    # rims, 6 cm inside, are nearer that than the jambs — but all at one depth.
    from model_runtime.refine.holes import face_density, face_points
    from model_runtime.refine.openings import fit_opening
    rng = np.random.default_rng(12)
    xyz, walls = _box_room(rng, door=(1.5, 2.7, 1.0, 2.0))
    dz, dd = (g.ravel() for g in np.meshgrid(np.arange(1.0, 2.0, 0.03), np.arange(0.04, 0.2, 0.03)))
    jambs = np.r_[np.c_[np.full(len(dz), 1.5), -dd, dz], np.c_[np.full(len(dz), 2.7), -dd, dz]]
    rz = np.arange(1.0, 2.0, 0.01)
    rims = np.r_[np.c_[np.full(len(rz), 1.56), np.full(len(rz), -0.12), rz], np.c_[np.full(len(rz), 2.64), np.full(len(rz), -0.12), rz]]
    stray = np.array([[x, 0.0, z] for x in (1.55, 2.65) for z in (1.3, 1.45, 1.5, 1.55, 1.7)])
    xyz = np.r_[xyz, jambs, rims, stray] + rng.normal(0, 0.003, (len(xyz) + len(jambs) + len(rims) + len(stray), 3))
    grid = PointGrid(xyz)
    predicted = Window(2000, 0, -1, (2.1, 0.0, 1.5), 1.1, 1.0)
    window = fit_opening(grid, predicted, walls[0], None, face_density(face_points(grid, walls[0]), walls[0])).opening
    assert window.width == pytest.approx(1.2, abs=0.02) and window.position[0] == pytest.approx(2.1, abs=0.01)


def test_a_doors_jambs_through_a_thin_partition_are_read_close_to_its_faces():
    """A door through a 12 cm partition: its jambs' points crowd to their edges at the two
    faces (within 2 cm of each), and on both faces something stands in the doorway by the
    left jamb (an open leaf, its frame), so both faces' empty runs start 6 cm inside the
    hole. The jamb still shows the hole's edge: the reveal between the faces is read to
    within 1 cm of each."""
    from model_runtime.refine.openings import HOLE_JAMB_REACH, fit_opening
    rng = np.random.default_rng(21)
    x0, x1, top = 1.0, 1.9, 2.05
    near = _plane_points(rng, (0, 0), (4, 0), 0.0, 2.5, holes=[(x0, x1, -1.0, top)])
    far = _plane_points(rng, (0, -0.12), (4, -0.12), 0.0, 2.5, holes=[(x0, x1, -1.0, top)])
    z = np.arange(0.05, top, 0.02)
    jambs = [np.c_[np.full(len(z), x), np.full(len(z), -dd), z] for x in (x0, x1) for dd in (0.005, 0.015, 0.105, 0.115)]
    in_the_way = [np.c_[np.full(len(z), x), np.full(len(z), y), z] for x in (x0 + 0.03, x0 + 0.05) for y in (0.005, -0.125)]
    xyz = np.concatenate([near, far] + jambs + in_the_way)
    xyz = xyz + rng.normal(0, 0.002, xyz.shape)
    wall, behind = Wall(0, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 2.5), Wall(1, (4.0, -0.12, 0.0), (0.0, -0.12, 0.0), 2.5)
    door = Door(1000, wall0_id=0, wall1_id=1, position=(1.48, -0.06, 1.02), width=0.82, height=2.04)
    grid = PointGrid(xyz)
    fitted = fit_opening(grid, door, wall, behind, 600.0, jamb_reach=HOLE_JAMB_REACH).opening
    assert fitted.position[0] - fitted.width / 2 == pytest.approx(x0, abs=0.015)
    assert fitted.position[0] + fitted.width / 2 == pytest.approx(x1, abs=0.015)
