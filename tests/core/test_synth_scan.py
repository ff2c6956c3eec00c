"""The simulated scans: where the points are, what the thresholds keep, determinism, frames."""

import numpy as np
import pytest

from model_runtime import geometry, language
from model_runtime.pointcloud import read_cloud
from model_runtime.synth import generate_scene, write_scene
from model_runtime.synth.scan import MAX_POINTS

SEEDS = [1, 3, 5, 8, 13, 21]


@pytest.fixture(scope="module")
def scenes():
    return {seed: generate_scene(seed) for seed in SEEDS}


def _wall_coords(xyz, wall):
    """(s along the wall, signed distance off its line, z) of every point."""
    u, _ = geometry.wall_vector(wall)
    p = xyz[:, :2] - np.array(wall.a[:2])
    return p @ u, u[0] * p[:, 1] - u[1] * p[:, 0], xyz[:, 2]


def test_arrays_and_counts(scenes):
    for s in scenes.values():
        assert s.xyz.dtype == np.float32 and s.xyz.shape[1] == 3
        assert len(s.xyz) == len(s.inv_dist_std) == len(s.dist_std)
        good = s.good
        assert 5_000 < good.sum() <= MAX_POINTS
        assert (~good).sum() > 0  # uncertain points are written too, as in real recordings
        language.parse(s.script())


def test_good_points_lie_on_the_surfaces(scenes):
    for s in scenes.values():
        xyz = s.xyz[s.good].astype(float)
        height = max(w.height for w in s.scene.walls)
        near = (np.abs(xyz[:, 2]) < 0.03) | (np.abs(xyz[:, 2] - height) < 0.03)
        for w in s.scene.walls:
            along, off, z = _wall_coords(xyz, w)
            near |= (np.abs(off) < 0.03) & (along > -0.05) & (along < geometry.wall_vector(w)[1] + 0.05)
        # the rest is furniture, frames, decor, door leaves, scenery and outliers
        assert 0.5 < near.mean() < 0.995


def test_edges_are_denser_than_plain_wall(scenes):
    band_n = face_n = band_area = face_area = 0.0
    for s in scenes.values():
        xyz = s.xyz[s.good].astype(float)
        for w in s.scene.walls:
            length = geometry.wall_vector(w)[1]
            if length < 1.0:
                continue
            along, off, z = _wall_coords(xyz, w)
            on = (np.abs(off) < 0.03) & (along > 0) & (along < length) & (z > 0) & (z < w.height)
            edge = (along < 0.1) | (along > length - 0.1) | (z < 0.1) | (z > w.height - 0.1)
            band_n += np.count_nonzero(on & edge)
            face_n += np.count_nonzero(on & ~edge)
            band_area += length * w.height - (length - 0.2) * (w.height - 0.2)
            face_area += (length - 0.2) * (w.height - 0.2)
    assert band_n / band_area > 2.0 * face_n / face_area


def test_doors_are_holes_with_points_on_their_frames(scenes):
    inside = frame = 0
    for s in scenes.values():
        xyz = s.xyz[s.good].astype(float)
        walls = s.scene.wall_by_id()
        for d in s.scene.doors:
            along, off, z = _wall_coords(xyz, walls[d.wall0_id])
            centre, _ = geometry.offset_on_wall(d.position, walls[d.wall0_id])
            du = np.abs(along - centre)
            plane = np.abs(off) < 0.03
            inside += np.count_nonzero(plane & (du < d.width / 2 - 0.1) & (z > 0.1) & (z < d.height - 0.1))
            ring = (du < d.width / 2 + 0.1) & (z < d.height + 0.1) & ~((du < d.width / 2) & (z < d.height))
            frame += np.count_nonzero(plane & ring)
    assert frame > 200
    assert inside < 0.05 * frame


def test_the_file_holds_what_a_reader_keeps(tmp_path, scenes):
    s = scenes[SEEDS[0]]
    folder = write_scene(s, tmp_path / "scene")
    cloud = read_cloud(folder / "semidense_points.csv.gz")
    assert len(cloud) == int(s.good.sum())
    np.testing.assert_allclose(np.sort(cloud.xyz[:, 2]), np.sort(s.xyz[s.good][:, 2]), atol=2e-6)
    assert language.parse((folder / "ase_scene_language.txt").read_text()) == s.scene


def test_outliers_near_and_far():
    far_good = far_bad = 0
    for s in (generate_scene(seed, difficulty="hard") for seed in (2, 4)):
        lo = np.array([min(w.a[k] for w in s.scene.walls) for k in (0, 1)]) - 1.0
        hi = np.array([max(w.a[k] for w in s.scene.walls) for k in (0, 1)]) + 1.0
        outside = ((s.xyz[:, :2] < lo) | (s.xyz[:, :2] > hi)).any(axis=1)
        far_good += np.count_nonzero(outside & s.good)  # heavy-tailed errors that pass the thresholds
        far_bad += np.count_nonzero(outside & ~s.good)
        assert np.abs(s.xyz[~s.good]).max() > 50  # an inverse depth near zero: very far
    assert far_good > 0 and far_bad > far_good


def test_density_varies_by_an_order_of_magnitude():
    per_m2 = []
    for seed in range(40, 52):
        s = generate_scene(seed)
        area = sum(abs(geometry._signed_area(r.polygon)) for r in geometry.find_rooms(s.scene.walls))
        per_m2.append(s.good.sum() / area)
    assert max(per_m2) / min(per_m2) > 5


def test_deterministic_and_independent_of_order(scenes):
    again = generate_scene(SEEDS[1])
    first = scenes[SEEDS[1]]
    assert again.scene == first.scene
    np.testing.assert_array_equal(again.xyz, first.xyz)
    np.testing.assert_array_equal(again.dist_std, first.dist_std)
    assert generate_scene(SEEDS[0]).scene != first.scene


def test_random_frame_moves_the_same_scene(scenes):
    canonical = scenes[SEEDS[2]]
    moved = generate_scene(SEEDS[2], randomize_frame=True)
    yaw = np.arctan2(moved.to_world[1, 0], moved.to_world[0, 0])
    assert np.linalg.norm(moved.to_world[:2, 3]) > 1.0 and abs(yaw) > 1e-3
    back = geometry.transform_scene(moved.scene, np.linalg.inv(moved.to_world))
    for w0, w1 in zip(canonical.scene.walls, back.walls):
        np.testing.assert_allclose(w0.a, w1.a, atol=1e-6)
    inv = np.linalg.inv(moved.to_world)
    xyz = moved.xyz.astype(float) @ inv[:3, :3].T + inv[:3, 3]
    good = canonical.good
    np.testing.assert_allclose(xyz[good], canonical.xyz[good], atol=1e-4)
    language.parse(moved.script())


def test_hard_scenes_and_boxes():
    s = generate_scene(9, difficulty="hard", with_boxes=True)
    assert s.scene.bboxes and all(b.id >= 3000 for b in s.scene.bboxes)
    assert language.parse(s.script()) == s.scene


@pytest.mark.parametrize("bad", [dict(seed=-1), dict(seed=1.5), dict(seed=1, difficulty="easy")])
def test_bad_arguments_are_clear_errors(bad):
    seed = bad.pop("seed")
    with pytest.raises(ValueError, match="seed|difficulty"):
        generate_scene(seed, **bad)
