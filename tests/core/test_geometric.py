"""The model-free method: rooms, walls and openings from the points alone; and the hybrid rule."""

import math
from dataclasses import replace

import numpy as np
import pytest

from model_runtime import geometry, language
from model_runtime.geometric import reconstruct
from model_runtime.geometric.rooms import Grid, room_cells, room_loops
from model_runtime.hybrid import _same_lines, choose, support
from model_runtime.language import Scene, Wall
from model_runtime.metrics import score_scene
from model_runtime.synth import generate_scene


def _face(rng, a, b, z0, z1, step=0.02, holes=()):
    a, b = np.array(a, float), np.array(b, float)
    length = np.linalg.norm(b - a)
    s, z = (g.ravel() for g in np.meshgrid(np.arange(0, length, step), np.arange(z0, z1, step)))
    keep = np.ones(len(s), bool)
    for h in holes:
        keep &= ~((s > h[0]) & (s < h[1]) & (z > h[2]) & (z < h[3]))
    xy = a + s[keep, None] * (b - a) / length
    return np.c_[xy, z[keep]] + rng.normal(0, 0.003, (keep.sum(), 3))


def _window_reveal(rng, x0, x1, z0, z1, depth=0.2, step=0.02):
    """The faces of a window's hole through the south wall (y = 0 … -depth): sill, head, jambs."""
    d = np.arange(0.0, depth, step)
    s, dd = (g.ravel() for g in np.meshgrid(np.arange(x0, x1, step), d))
    z, dz = (g.ravel() for g in np.meshgrid(np.arange(z0, z1, step), d))
    parts = [np.c_[s, -dd, np.full(len(s), zz)] for zz in (z0, z1)] + [np.c_[np.full(len(z), xx), -dz, z] for xx in (x0, x1)]
    return np.concatenate(parts) + rng.normal(0, 0.003, (sum(len(p) for p in parts), 3))


def _two_rooms(rng, reveal=True, round_hole=False, window=(1.4, 2.6, 0.9, 1.9), partition_window=None):
    """Rooms 4 × 3 m and 3 × 3 m side by side, a 0.15 m partition at x = 4…4.15 with a
    0.9 m door, a 1.2 × 1.0 m window (x0, x1, z0, z1) in the first room's south wall
    (with its reveal through the wall, unless `reveal` is False); with `round_hole` the
    south wall has no window but misses a round patch of points there (glass, a shiny
    surface); `partition_window` (y0, y1, z0, z1): a hole through both faces of the
    partition; ceiling 2.6 m."""
    h = 2.6
    parts = []
    door = (1.0, 1.9, -1.0, 2.05)
    rooms = [((0, 0), (4, 0), (4, 3), (0, 3)), ((4.15, 0), (7.15, 0), (7.15, 3), (4.15, 3))]
    for r, corners in enumerate(rooms):
        for k in range(4):
            a, b = corners[k], corners[(k + 1) % 4]
            holes = []
            if r == 0 and k == 0:
                holes = [(window[0], window[1], window[2] if window[2] > 0 else -1.0, window[3])]
            if r == 0 and k == 1:
                holes = [door]
            if r == 1 and k == 3:  # the same door from the other side (this face runs from y=3 to 0)
                holes = [(3 - door[1], 3 - door[0], door[2], door[3])]
            if partition_window and k in (1, 3) and r == (0 if k == 1 else 1):  # through both faces
                y0, y1, z0, z1 = partition_window
                holes = holes + [(y0, y1, z0, z1) if k == 1 else (3 - y1, 3 - y0, z0, z1)]
            face = _face(rng, a, b, 0.0, h, holes=[] if round_hole and r == 0 and k == 0 else holes)
            if round_hole and r == 0 and k == 0:
                face = face[np.hypot(face[:, 0] - 2.0, face[:, 2] - 1.4) > 0.55]
            parts.append(face)
        x0, y0 = corners[0]
        x1, y1 = corners[2]
        gx, gy = (g.ravel() for g in np.meshgrid(np.arange(x0 + 0.05, x1 - 0.05, 0.06), np.arange(y0 + 0.05, y1 - 0.05, 0.06)))
        for z in (0.0, h):
            parts.append(np.c_[gx, gy, np.full(len(gx), z)])
    if reveal:
        parts.append(_window_reveal(rng, *window))
    return np.concatenate(parts)


def test_two_rooms_with_a_partition_a_door_through_both_walls_and_a_window():
    xyz = _two_rooms(np.random.default_rng(0))
    scene, report = reconstruct(xyz)
    assert report.rooms == 2 and len(scene.walls) == 8
    assert language.validate(scene) == []
    corners = sorted({(round(w.a[0], 2), round(w.a[1], 2)) for w in scene.walls})
    assert corners == [(0.0, 0.0), (0.0, 3.0), (4.0, 0.0), (4.0, 3.0), (4.15, 0.0), (4.15, 3.0), (7.15, 0.0), (7.15, 3.0)]
    assert all(abs(w.height - 2.6) < 0.02 for w in scene.walls)
    assert len(scene.doors) == 1 and scene.doors[0].wall1_id != -1  # one door, through both faces
    door = scene.doors[0]
    assert door.position[1] == pytest.approx(1.45, abs=0.03) and door.width == pytest.approx(0.9, abs=0.04)
    assert door.position[0] == pytest.approx(4.075, abs=0.02)  # between the partition's faces
    assert len(scene.windows) == 1
    window = scene.windows[0]
    assert window.width == pytest.approx(1.2, abs=0.04) and window.height == pytest.approx(1.0, abs=0.04)


def test_a_doors_head_is_read_from_its_reveal_where_a_patch_above_it_was_missed(monkeypatch):
    # The partition's door (y 1.0…1.9, 2.05 m high) with its reveal through the 0.15 m wall
    # (jambs and head), and a patch of both faces missed over it (up to 2.45 m): the faces
    # read the hole 2.45 m tall — taller than any door — but the reveal shows the head.
    import model_runtime.geometric.openings as geometric_openings
    from model_runtime.refine import openings as refine_openings
    rng = np.random.default_rng(3)
    xyz = _two_rooms(rng)
    patch = (xyz[:, 0] > 3.9) & (xyz[:, 0] < 4.25) & (xyz[:, 1] > 0.95) & (xyz[:, 1] < 1.95) & (xyz[:, 2] > 2.0) & (xyz[:, 2] < 2.45)
    across = np.arange(4.04, 4.115, 0.015)  # clear of both faces (FACE_BAND): the faces do not see the head
    y, x = (g.ravel() for g in np.meshgrid(np.arange(1.0, 1.9, 0.02), across))
    z, xz = (g.ravel() for g in np.meshgrid(np.arange(0.0, 2.05, 0.02), across))
    reveal = np.r_[np.c_[x, y, np.full(len(x), 2.05)], np.c_[xz, np.full(len(z), 1.0), z], np.c_[xz, np.full(len(z), 1.9), z]]
    xyz = np.r_[xyz[~patch], reveal + rng.normal(0, 0.003, reveal.shape)]
    scene, _ = reconstruct(xyz)
    assert len(scene.doors) == 1 and scene.doors[0].height == pytest.approx(2.05, abs=0.03)
    real_fit = refine_openings.fit_opening
    monkeypatch.setattr(geometric_openings, "fit_opening", lambda *a, **k: real_fit(*a, **{**k, "door_head": False}))
    scene, _ = reconstruct(xyz)  # read from the faces alone, the hole is no door
    assert not any(d.height == pytest.approx(2.05, abs=0.03) for d in scene.doors)


def test_a_round_patch_the_scan_missed_is_no_window_and_a_square_hole_is_one_without_its_reveal():
    scene, _ = reconstruct(_two_rooms(np.random.default_rng(0), reveal=False, round_hole=True))
    assert len(scene.walls) == 8 and len(scene.doors) == 1
    assert scene.windows == []  # a patch the scan missed: round-edged, nothing behind it
    scene, _ = reconstruct(_two_rooms(np.random.default_rng(0), reveal=False))
    assert len(scene.windows) == 1  # cut square: a window, though its reveal was not seen
    assert scene.windows[0].width == pytest.approx(1.2, abs=0.04)


def test_a_window_through_a_partition_must_be_fitted_surely(monkeypatch):
    import model_runtime.geometric.openings as openings
    xyz = _two_rooms(np.random.default_rng(0), partition_window=(2.1, 2.7, 1.0, 1.8))
    scene, _ = reconstruct(xyz)
    assert len(scene.doors) == 1 and len(scene.windows) == 2  # cut square through both faces: sure enough
    inner = next(w for w in scene.windows if w.position[0] > 3.9)
    assert float(inner.extra["confidence"]) >= openings.PARTITION_WINDOW
    monkeypatch.setattr(openings, "PARTITION_WINDOW", 1.01)  # a bar no fit reaches (a confidence is at most 1)
    scene, _ = reconstruct(xyz)  # the same fits, short of the bar: the outside wall's window alone stands
    assert len(scene.doors) == 1 and [round(w.position[1], 2) for w in scene.windows] == [0.0]


def _room_beside_half_a_wall(rng, window=(2.0, 2.6, 1.0, 1.8), glazing=False):
    """A 4 × 3 m room and a 3 × 1.5 m one beside it, a 0.15 m partition at x = 4…4.15
    along y = 0…1.5 only: the first room's east wall is that partition's face there and
    an outside wall beyond, where it has a window (y0, y1, z0, z1) with its reveal through
    the wall (x = 4…4.2) — and with `glazing`, a glazing frame's cross of bars set into
    the reveal 0.15 m behind the face; ceiling 2.6 m."""
    h = 2.6
    parts = []
    for corners, window_face in ((((0, 0), (4, 0), (4, 3), (0, 3)), 1), (((4.15, 0), (7.15, 0), (7.15, 1.5), (4.15, 1.5)), None)):
        for k in range(4):
            parts.append(_face(rng, corners[k], corners[(k + 1) % 4], 0.0, h, holes=[window] if k == window_face else []))
        (x0, y0), (x1, y1) = corners[0], corners[2]
        gx, gy = (g.ravel() for g in np.meshgrid(np.arange(x0 + 0.05, x1 - 0.05, 0.06), np.arange(y0 + 0.05, y1 - 0.05, 0.06)))
        parts += [np.c_[gx, gy, np.full(len(gx), z)] for z in (0.0, h)]
    y0, y1, z0, z1 = window
    d = np.arange(0.0, 0.2, 0.02)
    s, dd = (g.ravel() for g in np.meshgrid(np.arange(y0, y1, 0.02), d))
    z, dz = (g.ravel() for g in np.meshgrid(np.arange(z0, z1, 0.02), d))
    reveal = np.concatenate([np.c_[4 + dd, s, np.full(len(s), zz)] for zz in (z0, z1)]
                            + [np.c_[4 + dz, np.full(len(z), yy), z] for yy in (y0, y1)])
    if glazing:
        ys, zs = np.arange(y0, y1, 0.01), np.arange(z0, z1, 0.01)
        bars = [np.c_[np.full(len(zs), 4.15), np.full(len(zs), (y0 + y1) / 2), zs],
                np.c_[np.full(len(ys), 4.15), ys, np.full(len(ys), (z0 + z1) / 2)]]
        reveal = np.concatenate([reveal] + bars)
    return np.concatenate(parts + [reveal + rng.normal(0, 0.003, reveal.shape)])


def test_a_window_beside_a_partition_is_held_to_the_bar_of_a_wall_that_is_partly_one(monkeypatch):
    import model_runtime.geometric.openings as openings
    xyz = _room_beside_half_a_wall(np.random.default_rng(0))
    scene, _ = reconstruct(xyz)
    assert len(scene.windows) == 1
    window = scene.windows[0]
    assert window.position[0] == pytest.approx(4.0, abs=0.02) and window.position[1] == pytest.approx(2.3, abs=0.03)
    assert window.width == pytest.approx(0.6, abs=0.04) and window.height == pytest.approx(0.8, abs=0.04)
    monkeypatch.setattr(openings, "PARTITION_WINDOW", 1.01)  # a bar no fit reaches…
    scene, _ = reconstruct(xyz)
    assert len(scene.windows) == 1  # …but the window is not where its wall is the partition's face
    monkeypatch.setattr(openings, "PARTLY_PARTITION_WINDOW", 1.01)
    scene, _ = reconstruct(xyz)
    assert len(scene.windows) == 1  # its reveal outlines all four sides: a window whatever its wall
    monkeypatch.setattr(openings, "reveal_sides", lambda face, box: (False,) * 4)
    scene, _ = reconstruct(xyz)
    assert scene.windows == []  # else held to the bar of a wall that is a partition elsewhere along it


def test_a_windows_glazing_beyond_a_partitions_end_is_not_its_other_face_closed():
    """Beyond the partition's end the points behind the wall's face at the partition's
    depth are the window's reveal and the glazing frame set into it: the window stands."""
    import model_runtime.geometric.openings as openings
    xyz = _room_beside_half_a_wall(np.random.default_rng(0), glazing=True)
    scene, _ = reconstruct(xyz)
    assert len(scene.windows) == 1 and scene.windows[0].position[1] == pytest.approx(2.3, abs=0.03)
    hole = (2.0, 2.6, 1.0, 1.8)
    assert not openings._covers(0.0, 1.5, hole) and openings._covers(0.0, 2.5, hole)


@pytest.mark.parametrize("x0, x1, z1", [(1.4, 1.9, 2.2), (1.4, 2.4, 2.45)])
def test_a_hole_from_the_floor_too_narrow_or_too_tall_for_a_door_is_a_window(x0, x1, z1):
    scene, _ = reconstruct(_two_rooms(np.random.default_rng(0), window=(x0, x1, 0.0, z1)))
    assert len(scene.doors) == 1 and scene.doors[0].wall1_id != -1  # the partition's door stays a door
    assert len(scene.windows) == 1
    window = scene.windows[0]
    assert window.width == pytest.approx(x1 - x0, abs=0.04) and window.height == pytest.approx(z1, abs=0.04)
    assert window.position[2] - window.height / 2 == pytest.approx(0.0, abs=0.02)  # it reaches the floor


def test_a_synthetic_apartment_gets_most_walls_exactly():
    synth = generate_scene(1_500_310)  # axis-aligned walls (the method reads walls along x and y only)
    scene, report = reconstruct(synth.xyz[synth.good])
    assert report.rooms >= 1 and language.validate(scene) == []
    walls = score_scene(scene, synth.scene).classes["wall"]
    assert walls.f1(0.05) >= 0.8  # measured 0.87 when written: a regression guard


@pytest.mark.parametrize("points", [np.zeros((0, 3)), np.full((500, 3), np.nan), np.random.default_rng(1).normal(0, 1, (50, 3)),
                                    np.random.default_rng(2).uniform(-5, 5, (20_000, 3))])
def test_nothing_room_like_gives_an_empty_scene_and_a_reason(points):
    scene, report = reconstruct(points)
    assert len(scene.walls) == 0 and report.notes


def test_a_wall_gap_does_not_lose_the_room():
    """A room whose grid has one open edge on its north side is still a room (three of
    four directions walled), where a flood from outside would have taken it."""
    xs, ys = np.array([0.0, 2.0, 4.0]), np.array([0.0, 3.0])
    wall_x = np.ones((3, 1), bool)
    wall_x[1] = False  # no wall between the two cells
    wall_y = np.ones((2, 2), bool)
    wall_y[1, 1] = False  # the gap
    labels = room_cells(Grid(xs, ys, wall_x, wall_y))
    assert (labels == 0).all()
    loop = room_loops(Grid(xs, ys, wall_x, wall_y), labels)[0]
    assert sorted(loop) == [(0.0, 0.0), (0.0, 3.0), (4.0, 0.0), (4.0, 3.0)]


def test_a_corridors_width_between_two_walls_of_a_line_is_not_filled_as_a_missed_patch():
    """The line x = 3 is a partition south and north of a 0.9 m corridor (y 0…0.9) whose
    walls run across it: the gap there is the corridor, open. Where no walls cross the
    line at the gap's ends (the lines y = 0 and y = 0.9 are walls only far off, at x < 1),
    the same gap is a stretch of the partition the scan missed, and is walled."""
    from model_runtime.geometric.rooms import wall_edges
    rng = np.random.default_rng(6)

    def wall(a, b):  # points on a vertical face from a to b, floor to ceiling (2.5 m)
        t, z = rng.uniform(0, 1, (4000, 1)), rng.uniform(0.0, 2.5, 4000)
        return np.c_[np.array(a) + t * (np.array(b) - np.array(a)), z]

    partition = [wall((3, -3), (3, 0)), wall((3, 0.9), (3, 3.9))]
    corridor = [wall((0, 0), (6, 0)), wall((0, 0.9), (6, 0.9))]
    elsewhere = [wall((0, 0), (1, 0)), wall((0, 0.9), (1, 0.9))]
    xs, ys = np.array([0.0, 3.0, 6.0]), np.array([-3.0, 0.0, 0.9, 3.9])
    for faces, walled in ((partition + corridor, False), (partition + elsewhere, True)):
        xyz = np.concatenate(faces)
        grid = wall_edges(xyz, xs, ys, np.full(len(xyz), 2.5))
        assert grid.wall_x[1].tolist() == [True, walled, True]


def test_a_partitions_stretch_seen_sparsely_near_the_ceiling_continues_its_wall_and_a_cabinets_front_does_not():
    """The line x = 3 is a wall from y = 0 to 2 (its face seen up to the ceiling, 2.5 m).
    From y = 2 to 4 the scan saw the face below but only a tenth of its top: a wall still,
    continuing the first stretch. A cabinet's front on the line (covered to 0.9 m, nothing
    near the ceiling) does not continue it, nor is a sparsely topped stretch a wall where
    no wall on its line runs into it, or where a line beside it is the wall there."""
    from model_runtime.geometric.rooms import wall_edges
    rng = np.random.default_rng(7)

    def face(y0, y1, z1=2.5, top_every=None):  # points on x = 3 from y0 to y1, floor to z1
        y, z = rng.uniform(y0, y1, 6000), rng.uniform(0.0, z1, 6000)
        if top_every is not None:  # near the ceiling only in every `top_every`-th 5 cm of the stretch
            keep = (z < 2.1) | (np.floor(y / 0.05).astype(int) % top_every == 0)
            y, z = y[keep], z[keep]
        return np.c_[np.full(len(y), 3.0), y, z]

    xs, ys = np.array([0.0, 3.0, 6.0]), np.array([0.0, 2.0, 4.0])
    for stretch, walled in ((face(2, 4, top_every=10), [True, True]), (face(2, 4, z1=0.9), [True, False])):
        xyz = np.concatenate([face(0, 2), stretch])
        assert wall_edges(xyz, xs, ys, np.full(len(xyz), 2.5)).wall_x[1].tolist() == walled
    alone = np.concatenate([face(2, 4, top_every=10), face(0, 4) - [3.0, 0.0, 0.0]])  # and a wall at x = 0
    assert wall_edges(alone, xs, ys, np.full(len(alone), 2.5)).wall_x[1].tolist() == [False, False]
    # Where a line 6 cm off is wall along the stretch (the wall's face, read twice), the
    # stretch is not continued: it would fence off a strip of that face.
    twice = np.concatenate([face(0, 2), face(2, 4, top_every=10), face(2, 4) + [0.06, 0.0, 0.0]])
    xs_twice = np.array([0.0, 3.0, 3.06, 6.0])
    assert wall_edges(twice, xs_twice, ys, np.full(len(twice), 2.5)).wall_x[1].tolist() == [True, False]


def test_a_cells_floor_seen_encloses_it_beside_a_cut_corner():
    """An octagonal room's corner cell: its walls ahead are the straight wall to the east
    and the one to the north; west and south it meets only the diagonal, which no grid
    edge is. Its floor, seen, says it is in the room; unseen, it stays outside (as the
    corner of an L-shaped room's neighbour, where no floor is seen, must)."""
    xs, ys = np.array([0.0, 1.0, 4.0]), np.array([0.0, 1.0, 3.0])
    wall_x = np.zeros((3, 2), bool)
    wall_y = np.zeros((3, 2), bool)
    wall_x[0, 1] = wall_x[2, :] = True  # west (above the corner) and east walls
    wall_y[0, 1] = wall_y[2, :] = True  # south (right of the corner) and north walls
    grid = Grid(xs, ys, wall_x, wall_y)
    assert room_cells(grid)[0, 0] == -1  # walled in two directions only
    rng = np.random.default_rng(0)
    floor = rng.uniform((0.0, 0.0), (1.0, 1.0), (3000, 2))
    floor = floor[floor.sum(1) > 0.4]  # the corner's diagonal cuts off a small triangle: most of the cell is floor
    labels = room_cells(grid, floor)
    assert (labels == 0).all()
    assert room_cells(grid, floor[:3])[0, 0] == -1  # a few stray points are no floor


def _wall(i, a, b, conf):
    return Wall(i, (*a, 0.0), (*b, 0.0), 2.5, extra={"confidence": f"{conf:.2f}"})


def test_hybrid_keeps_the_geometric_scene_unless_the_points_clearly_support_the_network():
    good = Scene(walls=[_wall(0, (0, 0), (4, 0), 0.9), _wall(1, (4, 0), (4, 3), 0.9)])
    invented = Scene(walls=[*good.walls, _wall(2, (9, 9), (15, 9), 0.0)])  # 6 m the scan does not show
    assert support(invented) < support(good)
    chosen, info = choose(invented, good)
    assert chosen is good and info["chosen"] == "geometric"
    nearly = Scene(walls=[_wall(0, (0, 0), (4, 0), 0.88), _wall(1, (4, 0), (4, 3), 0.9)])
    chosen, info = choose(good, nearly)  # within the margin: the geometric scene stands
    assert chosen is nearly and info["chosen"] == "geometric"
    chosen, info = choose(good, invented)  # the network's clearly better
    assert chosen.walls == good.walls and info["chosen"] == "network"
    assert choose(Scene(), Scene())[1]["chosen"] == "network"
    assert choose(invented, Scene())[0] is invented  # nothing found is no better answer


def test_hybrid_takes_the_network_where_both_read_the_same_lines_and_it_needs_fewer_walls():
    def room(north_y, conf, split=False):
        corners = [(0, 0), (2, 0), (4, 0), (4, north_y), (0, north_y)] if split else [(0, 0), (4, 0), (4, north_y), (0, north_y)]
        return [_wall(i, corners[i], corners[(i + 1) % len(corners)], conf) for i in range(len(corners))]

    geometric = Scene(walls=room(3.0, 0.8, split=True))  # its south wall in two pieces
    chosen, info = choose(Scene(walls=room(3.0, 0.8)), geometric)
    assert info["chosen"] == "network" and len(chosen.walls) == 4
    # Less support, or other lines (the north wall 0.3 m off), and the geometric scene stands.
    assert choose(Scene(walls=room(3.0, 0.7)), geometric)[1]["chosen"] == "geometric"
    assert choose(Scene(walls=room(3.3, 0.8)), geometric)[1]["chosen"] == "geometric"
    # Fewer walls alone is no reason: the network missing one is not the simpler reading.
    assert choose(Scene(walls=room(3.0, 0.8)[:3]), Scene(walls=room(3.0, 0.8)))[1]["chosen"] == "geometric"
    # Nor where the geometric scene's extra wall is a diagonal cutting a corner the network squared off.
    corners = [(0, 0), (4, 0), (4, 2.6), (3.6, 3.0), (0, 3.0)]
    cut = [_wall(i, corners[i], corners[(i + 1) % 5], 0.8) for i in range(5)]
    assert _same_lines(Scene(walls=room(3.0, 0.8)), Scene(walls=cut))
    assert choose(Scene(walls=room(3.0, 0.82)), Scene(walls=cut))[1]["chosen"] == "geometric"


def test_a_wall_written_twice_adds_no_support():
    good = Scene(walls=[_wall(0, (0, 0), (4, 0), 0.9), _wall(1, (4, 0), (4, 3), 0.9)])
    twice = Scene(walls=[*good.walls, _wall(2, (3, 0.02), (1, 0.02), 0.9), _wall(3, (2, -0.03), (6, -0.03), 0.9)])
    extra = 2.0 * (0.9 - 0.25)  # only wall 3's 2 m beyond x = 4 is new surface
    assert support(twice) == pytest.approx(support(good) + extra)


def test_rooms_from_the_method_are_closed_loops():
    xyz = _two_rooms(np.random.default_rng(3))
    scene, _ = reconstruct(xyz)
    rooms = geometry.find_rooms(scene.walls)
    assert len(rooms) == 2
    for room in rooms:
        area = abs(0.5 * sum(p[0] * q[1] - q[0] * p[1] for p, q in zip(room.polygon, np.roll(room.polygon, -1, 0))))
        assert area == pytest.approx(12.0, abs=0.2) or area == pytest.approx(9.0, abs=0.2)
        assert math.isfinite(area)


def test_walls_that_bound_no_room_come_out_on_their_own():
    """A partial scan closes no room: its stretches of wall are still walls (free_walls)."""
    from model_runtime.geometric.rooms import free_walls

    xs, ys = np.array([0.0, 2.0, 4.0]), np.array([0.0, 0.5, 3.0])
    wall_x = np.zeros((3, 2), bool)
    wall_x[0] = True  # x = 0, the whole 3 m
    wall_y = np.zeros((3, 2), bool)
    wall_y[2, 1] = True  # y = 3 from x = 2 to 4
    wall_y[1, 0] = True  # y = 0.5 from x = 0 to 2
    grid = Grid(xs, ys, wall_x, wall_y)
    no_rooms = np.full((2, 2), -1)
    segments = sorted(free_walls(grid, no_rooms))
    assert segments == [((0.0, 0.0), (0.0, 3.0)), ((0.0, 0.5), (2.0, 0.5)), ((2.0, 3.0), (4.0, 3.0))]
    in_a_room = np.array([[0, -1], [-1, -1]])  # the cell beside x = 0 (lower part) and y = 0.5 is a room
    assert ((0.0, 0.5), (2.0, 0.5)) not in free_walls(grid, in_a_room)


def test_hybrid_puts_the_geometric_openings_on_the_networks_walls():
    from model_runtime.language import Window

    network = Scene(walls=[_wall(0, (0, 0), (4, 0), 0.9), _wall(1, (4, 0), (4, 3), 0.9)],
                    windows=[Window(2000, 1, -1, (4.0, 2.9, 1.5), 0.3, 0.3)])  # the network's, off the hole
    found = Scene(walls=[_wall(5, (0, 0.01), (4, 0.01), 0.5)],
                  windows=[Window(2000, 5, -1, (2.0, 0.01, 1.4), 1.2, 1.0), Window(2001, 5, -1, (9.0, 9.0, 1.4), 1.0, 1.0)])
    chosen, info = choose(network, found)
    assert info["chosen"] == "network" and [w.id for w in chosen.walls] == [0, 1]
    assert len(chosen.windows) == 1 and chosen.windows[0].wall0_id == 0  # on the network's wall; the stray one is left out
    assert chosen.windows[0].position == (2.0, 0.01, 1.4)
    assert choose(network, Scene(walls=found.walls))[0].windows == network.windows  # none found: the network's stay
    # A window found in a north-south wall (too little seen to be added to the network's scene)
    # goes on no east-west wall of the network, however near: its rectangle would be turned
    # a right angle off its hole.
    across = Scene(walls=[_wall(6, (2.2, -1), (2.2, 1), 0.2)], windows=[Window(2000, 6, -1, (2.2, 0.05, 1.4), 0.8, 1.0)])
    assert choose(network, across)[0].windows == []


def test_hybrid_centres_a_door_between_the_two_network_walls_it_goes_through():
    from model_runtime.language import Door

    # The network reads both faces of a partition, 0.2 m apart; the geometric method read
    # one face only and found the door on it.
    network = Scene(walls=[_wall(0, (0, 0), (4, 0), 0.9), _wall(1, (4, 0.2), (0, 0.2), 0.9), _wall(2, (4, 0), (4, 3), 0.9)])
    found = Scene(walls=[_wall(5, (0, 0.0), (4, 0.0), 0.5)], doors=[Door(1000, 5, -1, (2.0, 0.0, 1.0), 0.9, 2.0)])
    chosen, info = choose(network, found)
    assert info["chosen"] == "network" and len(chosen.doors) == 1
    door = chosen.doors[0]
    assert {door.wall0_id, door.wall1_id} == {0, 1}
    assert door.position == pytest.approx((2.0, 0.1, 1.0))  # on the partition's centre line
    assert (door.width, door.height) == (0.9, 2.0)
    # One the geometric method found through both faces is on their centre line already, read from the points.
    both = Scene(walls=[*found.walls, _wall(6, (4, 0.16), (0, 0.16), 0.5)], doors=[replace(found.doors[0], wall1_id=6, position=(2.0, 0.08, 1.0))])
    chosen, info = choose(network, both)
    assert info["chosen"] == "network" and [d.position for d in chosen.doors] == [(2.0, 0.08, 1.0)]
    # With no second wall near (an outside door, or the network's other face 1 m off), it stays.
    apart = Scene(walls=[network.walls[0], _wall(1, (4, 1.0), (0, 1.0), 0.9), network.walls[2]])
    chosen, _ = choose(apart, found)
    assert [(d.wall1_id, d.position) for d in chosen.doors] == [(-1, (2.0, 0.0, 1.0))]


def test_hybrid_adds_the_walls_the_network_missed_that_the_points_show():
    from model_runtime.language import Window

    network = Scene(walls=[_wall(0, (0, 0), (4, 0), 0.9), _wall(1, (4, 0), (4, 3), 0.9), _wall(2, (4, 3), (0, 3), 0.9)])
    found = Scene(walls=[_wall(0, (0, 0.01), (4, 0.01), 0.5),  # the network has it
                         _wall(1, (0, 3), (0, 0), 0.6),  # the network missed it; the points show it
                         _wall(2, (6, 0), (6, 3), 0.1)],  # barely seen: not taken
                  windows=[Window(2000, 1, -1, (0.0, 1.5, 1.4), 1.0, 1.0)])
    chosen, info = choose(network, found)
    assert info["chosen"] == "network"
    assert [(w.id, w.a[:2], w.b[:2]) for w in chosen.walls] == [(0, (0, 0), (4, 0)), (1, (4, 0), (4, 3)), (2, (4, 3), (0, 3)),
                                                                 (3, (0, 3), (0, 0))]
    assert [(o.wall0_id, o.position) for o in chosen.windows] == [(3, (0.0, 1.5, 1.4))]  # on the wall it was found in


def test_hybrid_moves_a_weak_geometric_wall_onto_the_networks_better_reading_of_it():
    from model_runtime.language import Window

    # The geometric room's north wall is barely seen and read 0.3 m short of the real one,
    # which the network found and the points support; its other walls are better.
    def room(north_y, confs):
        corners = [(0, 0), (4, 0), (4, north_y), (0, north_y)]
        return [_wall(i, corners[i], corners[(i + 1) % 4], c) for i, c in enumerate(confs)]

    geometric = Scene(walls=room(3.0, (0.9, 0.9, 0.2, 0.9)), windows=[Window(2000, 2, -1, (2.0, 3.0, 1.4), 1.0, 1.0)])
    network = Scene(walls=room(3.3, (0.5, 0.5, 0.8, 0.5)))
    chosen, info = choose(network, geometric)
    assert info["chosen"] == "geometric" and info["walls_from_network"] == 1
    assert [(w.a[:2], w.b[:2]) for w in chosen.walls] == [((0, 0), (4, 0)), ((4, 0), (4, 3.3)), ((4, 3.3), (0, 3.3)), ((0, 3.3), (0, 0))]
    assert chosen.walls[2].extra["confidence"] == "0.80"
    assert chosen.windows[0].position == pytest.approx((2.0, 3.3, 1.4))  # it moved with its wall
    assert not language.validate(chosen)

    # Not onto the face of a room beyond (the network's wall has its room to the north),
    # nor onto a line another geometric wall already stands on, nor for a well-seen wall.
    beyond = Scene(walls=[_wall(0, (0, 3.3), (4, 3.3), 0.8), _wall(1, (4, 3.3), (4, 6), 0.3),
                          _wall(2, (4, 6), (0, 6), 0.3), _wall(3, (0, 6), (0, 3.3), 0.3)])
    assert choose(beyond, geometric)[1]["walls_from_network"] == 0
    taken = Scene(walls=[*geometric.walls, _wall(4, (0, 3.32), (4, 3.32), 0.9)], windows=geometric.windows)
    assert choose(network, taken)[1]["walls_from_network"] == 0
    seen = Scene(walls=room(3.0, (0.9, 0.9, 0.7, 0.9)))
    assert choose(network, seen)[1]["walls_from_network"] == 0


def test_a_rooms_boundary_loses_its_few_centimetre_steps():
    from model_runtime.geometric.rooms import _without_steps
    # A 4 × 3 room whose south side steps 5 cm out at a window reveal, and whose east side
    # has a 4 cm wide spike (a door frame's line).
    loop = [(0, 0), (1, 0), (1, -0.05), (2, -0.05), (2, 0), (4, 0), (4, 1), (4.3, 1), (4.3, 1.04), (4, 1.04), (4, 3), (0, 3)]
    assert sorted(_without_steps(loop)) == [(0, 0), (0, 3), (4, 0), (4, 3)]
    assert _without_steps([(0, 0), (4, 0), (4, 0.3), (5, 0.3), (5, 3), (0, 3)]) == [(0, 0), (4, 0), (4, 0.3), (5, 0.3), (5, 3), (0, 3)]
    # A 6 m wall with a 2.2 m wide window whose reveal is 22 cm deep: the notch is longer
    # than the wall on either side of it (1.9 m each), but the wall's line is theirs.
    notch = [(0, 0), (6, 0), (6, 3), (4.1, 3), (4.1, 3.22), (1.9, 3.22), (1.9, 3), (0, 3)]
    assert sorted(_without_steps(notch)) == [(0, 0), (0, 3), (6, 0), (6, 3)]


def test_a_partition_seen_from_one_side_moves_the_other_room_onto_its_own_face():
    from model_runtime.geometric.partitions import separate_shared_lines
    rng = np.random.default_rng(3)
    # Room 0: x 0…4, room 1: x 4.15…7 (its face at 4.15 unseen), so both loops stand on x = 4.
    floor = np.r_[rng.uniform([0, 0], [4, 3], (4000, 2)), rng.uniform([4.15, 0], [7, 3], (3000, 2))]
    loops = [[(0, 0), (4, 0), (4, 3), (0, 3)], [(4, 0), (7, 0), (7, 3), (4, 3)]]
    moved = separate_shared_lines(loops, floor)
    assert moved[0] == [tuple(map(float, p)) for p in loops[0]]
    assert [round(x, 2) for x, _ in moved[1]] == [4.14, 7, 7, 4.14]  # within a 2 cm bin of 4.15
    # Both faces seen: nothing moves.
    both = np.r_[rng.uniform([0, 0], [4, 3], (4000, 2)), rng.uniform([4, 0], [7, 3], (3000, 2))]
    assert separate_shared_lines(loops, both)[1] == [tuple(map(float, p)) for p in loops[1]]


def test_a_partition_seen_from_one_side_on_a_sparse_floor_is_read_from_its_faces_feet():
    """A semi-dense scan sees little floor: a few points per 2 cm bin either side, so where
    the floor begins tells nothing. The faces' own feet and tops (the floor and ceiling
    points on them) still line both faces of the partition: 20 cm apart, on room 1's side."""
    from model_runtime.geometric.partitions import separate_shared_lines
    rng = np.random.default_rng(4)
    sparse = np.r_[rng.uniform([0, 0], [4, 3], (150, 2)), rng.uniform([4.2, 0], [7, 3], (100, 2))]
    feet = np.r_[np.c_[rng.normal(4.0, 0.004, 300), rng.uniform(0, 3, 300)],  # room 0's face: its foot and top
                 np.c_[rng.normal(4.2, 0.004, 300), rng.uniform(0, 3, 300)]]  # room 1's face, unseen above the foot
    loops = [[(0, 0), (4, 0), (4, 3), (0, 3)], [(4, 0), (7, 0), (7, 3), (4, 3)]]
    moved = separate_shared_lines(loops, np.r_[sparse, feet])
    assert moved[0] == [tuple(map(float, p)) for p in loops[0]]
    assert np.allclose([x for x, _ in moved[1]], [4.2, 7, 7, 4.2], atol=0.02)  # within the far face's 2 cm bin
    # The far face's foot missing too (an outside wall, a room beyond not scanned): nothing moves.
    alone = np.r_[sparse, feet[:300]]
    assert separate_shared_lines(loops, alone) == [[tuple(map(float, p)) for p in loop] for loop in loops]


def test_a_partitions_far_face_is_read_where_the_shared_lines_own_row_lies_on_the_other_side():
    """The shared line is room 0's face: its foot and top lie on room 0's side, with only a
    few across it, and noise puts a few stray points in the partition's body. Room 1's
    face, 16 cm on, is a row of its own: room 1 moves onto it."""
    from model_runtime.geometric.partitions import separate_shared_lines
    rng = np.random.default_rng(5)
    sparse = np.r_[rng.uniform([0, 0], [4, 3], (150, 2)), rng.uniform([4.16, 0], [7, 3], (100, 2))]
    along = lambda n: rng.uniform(0, 3, n)  # noqa: E731
    own_row = np.c_[4.0 - np.abs(rng.normal(0, 0.004, 300)), along(300)]
    across = np.c_[rng.uniform(4.0, 4.03, 12), along(12)]  # fewer than FAR_FACE_MIN on room 1's side
    stray = np.c_[rng.uniform(4.05, 4.14, 15), along(15)]
    far_row = np.c_[rng.normal(4.16, 0.004, 60), along(60)]
    loops = [[(0, 0), (4, 0), (4, 3), (0, 3)], [(4, 0), (7, 0), (7, 3), (4, 3)]]
    moved = separate_shared_lines(loops, np.r_[sparse, own_row, across, stray, far_row])
    assert moved[0] == [tuple(map(float, p)) for p in loops[0]]
    assert np.allclose([x for x, _ in moved[1]], [4.16, 7, 7, 4.16], atol=0.02)


def test_a_corner_cut_by_a_diagonal_wall_is_cut(monkeypatch):
    from model_runtime.geometric import corners
    from model_runtime.geometric.corners import cut_corners
    rng = np.random.default_rng(4)
    # A 5 × 4 room whose north-east corner is cut from (4, 4) to (5, 3.2): the walls' points
    # near the ceiling stop there, and the diagonal's points run between.
    def line(p, q, n):
        t = rng.uniform(0, 1, (n, 1))
        return np.array(p) + t * (np.array(q) - np.array(p)) + rng.normal(0, 0.005, (n, 2))
    top = np.r_[line((0, 0), (5, 0), 500), line((5, 0), (5, 3.2), 320), line((5, 3.2), (4, 4), 130),
                line((4, 4), (0, 4), 400), line((0, 4), (0, 0), 400)]
    cut = cut_corners([[(0, 0), (5, 0), (5, 4), (0, 4)]], top)[0]
    assert len(cut) == 5
    assert np.allclose(sorted(cut), [(0, 0), (0, 4), (4, 4), (5, 0), (5, 3.2)], atol=0.03)
    # A square corner (the walls' points run into it) stays square, whatever stands inside it.
    square = np.r_[line((0, 0), (5, 0), 500), line((5, 0), (5, 4), 400), line((5, 4), (0, 4), 500),
                   line((0, 4), (0, 0), 400), line((5, 3.2), (4, 4), 130)]
    assert cut_corners([[(0, 0), (5, 0), (5, 4), (0, 4)]], square)[0] == [(0, 0), (5, 0), (5, 4), (0, 4)]
    # Heavy-tailed noise off both walls fills the corner's box: the diagonal is still found.
    noise = np.r_[rng.uniform((3.3, 2.5), (4.94, 3.94), (150, 2))]
    noisy = cut_corners([[(0, 0), (5, 0), (5, 4), (0, 4)]], np.r_[top, noise])[0]
    assert np.allclose(sorted(noisy), [(0, 0), (0, 4), (4, 4), (5, 0), (5, 3.2)], atol=0.03)
    # A cabinet set square to the cut inside the corner: its top's two long edges run parallel
    # to the diagonal and hold more points than it. The cut is the line nearest the corner.
    cabinet = np.r_[line((4.6, 2.9), (3.9, 3.46), 300), line((4.3, 2.6), (3.6, 3.16), 300)]
    furnished = cut_corners([[(0, 0), (5, 0), (5, 4), (0, 4)]], np.r_[top, cabinet])[0]
    assert np.allclose(sorted(furnished), [(0, 0), (0, 4), (4, 4), (5, 0), (5, 3.2)], atol=0.03)
    # A window in the cut, 0.62 m of its 1.28 m: its face shows only either side, and the
    # glazing frame set 10 cm into the reveal (running 5 cm past each jamb) makes a line
    # as long, and stronger, nearer the corner. The cut is the face.
    diagonal = np.array((4.0, 4.0)) - (5.0, 3.2)
    length = float(np.linalg.norm(diagonal))
    u, out = diagonal / length, np.array((0.625, 0.781))  # along the cut; its normal, toward the corner
    w0, w1 = (length - 0.62) / 2, (length + 0.62) / 2
    t = rng.uniform(0, length, 260)
    t = t[(t < w0) | (t > w1)]
    face = (5.0, 3.2) + np.outer(t, u) + rng.normal(0, 0.005, (len(t), 2))
    frame = (5.0, 3.2) + np.outer(rng.uniform(w0 - 0.05, w1 + 0.05, 120), u) + np.outer(rng.normal(0.1, 0.005, 120), out)
    walls = np.r_[line((0, 0), (5, 0), 500), line((5, 0), (5, 3.2), 320), line((4, 4), (0, 4), 400), line((0, 4), (0, 0), 400)]

    def windowed():
        return sorted(cut_corners([[(0, 0), (5, 0), (5, 4), (0, 4)]], np.r_[walls, face, frame])[0])

    assert np.allclose(windowed(), [(0, 0), (0, 4), (4, 4), (5, 0), (5, 3.2)], atol=0.03)
    monkeypatch.setattr(corners, "REVEAL_BEHIND", 0.0)  # the line nearest the corner: the frame's
    assert not np.allclose(windowed(), [(0, 0), (0, 4), (4, 4), (5, 0), (5, 3.2)], atol=0.03)


def test_a_window_in_a_sparsely_scanned_wall_is_found_from_its_reveal():
    from model_runtime.refine.holes import face_points, image_holes, reveal_windows
    from model_runtime.refine.grid import PointGrid
    rng = np.random.default_rng(5)
    # A 4 m outside wall (y = 0, room at y > 0) scanned sparsely, random points at ~60 per m²,
    # with a 0.5 × 0.5 m window (x 1.5…2.0, z 1.2…1.7) and its reveal through the 0.2 m wall.
    pts = rng.uniform([0, 0, 0], [4, 0, 2.6], (620, 3))
    pts = pts[~((pts[:, 0] > 1.5) & (pts[:, 0] < 2.0) & (pts[:, 2] > 1.2) & (pts[:, 2] < 1.7))]
    xyz = np.r_[pts, _window_reveal(rng, 1.5, 2.0, 1.2, 1.7, step=0.03)]
    wall = Wall(0, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 2.6)
    grid = PointGrid(xyz)
    assert not [h for k, h in image_holes(face_points(grid, wall), wall) if k == "window"]  # the face alone is too sparse to show it
    (s0, s1, z0, z1), = reveal_windows(face_points(grid, wall), wall)
    assert s0 == pytest.approx(1.5, abs=0.06) and s1 == pytest.approx(2.0, abs=0.06)
    assert z0 == pytest.approx(1.2, abs=0.06) and z1 == pytest.approx(1.7, abs=0.06)
    # Behind a partition's face stands its other face, all along: no reveal windows there.
    other = rng.uniform([0, -0.15, 0], [4, -0.15, 2.6], (2000, 3))
    assert reveal_windows(face_points(PointGrid(np.r_[xyz, other]), wall), wall) == []


def test_a_wide_windows_reveal_is_not_taken_for_a_partitions_other_face():
    """A 2.6 m window in a 3.8 m wall: its sill and head run behind the face along two
    thirds of the wall, but they fill only a ring of its area; a partition's other face
    fills all of it."""
    from model_runtime.refine.grid import PointGrid
    from model_runtime.refine.holes import face_points, reveal_windows
    rng = np.random.default_rng(8)
    x0, x1, z0, z1 = 0.2, 2.8, 0.9, 1.8
    face = _face(rng, (0, 0), (3.8, 0), 0.0, 2.4, step=0.04, holes=[(x0, x1, z0, z1)])
    xyz = np.r_[face, _window_reveal(rng, x0, x1, z0, z1, depth=0.24, step=0.02)]
    wall = Wall(0, (0.0, 0.0, 0.0), (3.8, 0.0, 0.0), 2.4)
    (s0, s1, b0, b1), = reveal_windows(face_points(PointGrid(xyz), wall), wall)
    assert (s0, s1, b0, b1) == pytest.approx((x0, x1, z0, z1), abs=0.03)
    other = _face(rng, (0, -0.15), (3.8, -0.15), 0.0, 2.4, step=0.05)
    assert reveal_windows(face_points(PointGrid(np.r_[xyz, other]), wall), wall) == []


def test_a_patch_the_scan_missed_above_part_of_a_window_does_not_raise_its_head(monkeypatch):
    """Over 60 % of a window's width the wall above its head was not scanned either: the
    columns there are open up to the ceiling, but the head is where most columns' gaps
    end, and the hole is still one window with its reveal round it."""
    from model_runtime.refine import holes
    from model_runtime.refine.grid import PointGrid
    rng = np.random.default_rng(9)
    x0, x1, z0, z1 = 1.0, 2.0, 1.0, 1.7
    face = _face(rng, (0, 0), (3.5, 0), 0.0, 2.5, step=0.04, holes=[(x0, x1, z0, z1), (x0 - 0.1, x0 + 0.6, z1, 2.5)])
    reveal = _window_reveal(rng, x0, x1, z0, z1)
    xyz = np.r_[face, reveal[reveal[:, 1] < -0.04]]  # its front edge missed with the patch: the gaps run on
    wall = Wall(0, (0.0, 0.0, 0.0), (3.5, 0.0, 0.0), 2.5)
    face_points = holes.face_points(PointGrid(xyz), wall)
    (kind, (s0, s1, b0, b1)), = holes.image_holes(face_points, wall)
    assert kind == "window" and b1 == pytest.approx(z1, abs=0.1) and b0 == pytest.approx(z0, abs=0.1)
    monkeypatch.setattr(holes, "SPAN_AGREE", 0.5)  # the median column's gap: the head at the ceiling
    (_, (_, _, _, median_head)), = holes.image_holes(face_points, wall)
    assert median_head > 2.3


def test_a_reveal_window_is_as_wide_as_its_reveal_not_its_bins():
    """A few stray points behind the face beside a jamb (noise, a curtain) join the
    reveal's 5 cm bins: the window is still read from the reveal's own extent, so the
    face's dense rim along the jambs does not count as points inside the hole."""
    from model_runtime.refine.holes import face_points, reveal_windows
    from model_runtime.refine.grid import PointGrid
    rng = np.random.default_rng(6)
    x0, x1, z0, z1 = 1.52, 2.03, 1.2, 1.7
    pts = rng.uniform([0, -0.01, 0], [4, 0.01, 2.6], (1500, 3))
    pts = pts[~((pts[:, 0] > x0) & (pts[:, 0] < x1) & (pts[:, 2] > z0) & (pts[:, 2] < z1))]
    rim = np.r_[np.c_[rng.uniform(x0 - 0.012, x0, 60), np.zeros(60), rng.uniform(z0, z1, 60)],
                np.c_[rng.uniform(x1, x1 + 0.012, 60), np.zeros(60), rng.uniform(z0, z1, 60)]]
    strays = np.c_[[1.41, 1.43, 1.44], [-0.1, -0.12, -0.08], [1.3, 1.45, 1.6]]
    xyz = np.r_[pts, rim, strays, _window_reveal(rng, x0, x1, z0, z1, step=0.02)]
    wall = Wall(0, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 2.6)
    (s0, s1, b0, b1), = reveal_windows(face_points(PointGrid(xyz), wall), wall)
    assert s0 == pytest.approx(x0, abs=0.02) and s1 == pytest.approx(x1, abs=0.02)
    assert b0 == pytest.approx(z0, abs=0.02) and b1 == pytest.approx(z1, abs=0.02)


def test_a_rooms_ceiling_is_the_highest_strong_level_not_a_wardrobe_top():
    from model_runtime.geometric import _ceiling_level
    rng = np.random.default_rng(6)
    ceiling = np.full(400, 2.7) + rng.normal(0, 0.003, 400)  # sparsely scanned
    wardrobe = np.full(800, 2.2) + rng.normal(0, 0.003, 800)  # a dense top beneath it
    walls = rng.uniform(0.0, 2.7, 3000)
    assert _ceiling_level(np.r_[ceiling, wardrobe, walls], 2.5) == pytest.approx(2.7, abs=0.01)
    assert _ceiling_level(np.r_[wardrobe, walls], 2.5) == pytest.approx(2.2, abs=0.01)  # no ceiling seen: what is there
    assert _ceiling_level(np.zeros(0), 2.5) == 2.5


def test_a_wardrobe_under_a_barely_scanned_ceiling_is_no_wall(monkeypatch):
    # A wardrobe 2.0 m tall and 0.6 m deep along the first room's north wall (y = 3): its
    # front and top are scanned, the ceiling above it is not, so its cells' ceiling reads
    # as its top and its front reaches "the ceiling"; the wall behind shows above it.
    import model_runtime.geometric as geometric_method
    rng = np.random.default_rng(12)
    xyz = _two_rooms(rng)
    over = (xyz[:, 0] > 0.4) & (xyz[:, 0] < 3.6) & (xyz[:, 1] > 2.35)
    hidden = over & ((xyz[:, 2] > 2.5) & (xyz[:, 1] < 2.97) | (xyz[:, 2] < 2.0))  # the ceiling above it, the wall behind it
    front = _face(rng, (0.5, 2.4), (3.5, 2.4), 0.0, 2.0)
    gx, gy = (g.ravel() for g in np.meshgrid(np.arange(0.5, 3.5, 0.03), np.arange(2.4, 3.0, 0.03)))
    top = np.c_[gx, gy, np.full(len(gx), 2.0)] + rng.normal(0, 0.003, (len(gx), 3))
    xyz = np.concatenate([xyz[~hidden], front, top])

    def north_face(scene):
        return [w for w in scene.walls if abs(w.a[1] - w.b[1]) < 0.01 and min(w.a[0], w.b[0]) < 1.0 and max(w.a[0], w.b[0]) > 3.0
                and 1.5 < w.a[1] < 3.2]

    scene, _ = reconstruct(xyz)
    assert [round(w.a[1], 2) for w in north_face(scene)] == [3.0]
    real_ceiling_map = geometric_method.ceiling_map
    monkeypatch.setattr(geometric_method, "ceiling_map", lambda pts: (real_ceiling_map(pts)[0],) * 2)
    scene, _ = reconstruct(xyz)  # without the room's ceiling the wardrobe's front is the room's wall
    assert [round(w.a[1], 2) for w in north_face(scene)] == [2.4]


def test_a_sheared_plans_walls_keep_their_measured_slant():
    # A generated two-room plan sheared by 4.6° (its furniture stands square to the axes):
    # the refinement must fit the leaning walls along their own direction, not search
    # for them along the axis a few degrees away, where it finds furniture and snaps.
    synth = generate_scene(3_100_023)
    scene, report = reconstruct(synth.xyz[synth.good])
    def leans(walls):
        angles = [math.degrees(math.atan2(w.b[1] - w.a[1], w.b[0] - w.a[0])) % 180 for w in walls]
        return sorted(a for a in angles if 45 < a < 135)
    truth = leans(synth.scene.walls)
    assert truth == pytest.approx([85.4] * 4, abs=0.1)
    assert leans(scene.walls) == pytest.approx(truth, abs=1.0)


def test_a_window_above_a_cabinet_is_found_to_its_full_width():
    from model_runtime.refine.holes import face_points, image_holes
    from model_runtime.refine.grid import PointGrid
    rng = np.random.default_rng(8)
    # A 4 m wall (y = 0) with a 1.6 m window (x 1…2.6, z 1.2…2.2) and its reveal; a cabinet
    # 0.4 m in front hides the wall below the window's right half and its sill (x 1.8…3.2,
    # z 0…1.4), so those columns look empty from the floor up: the window must still span them.
    face = _face(rng, (0, 0), (4, 0), 0.0, 2.6, holes=[(1.0, 2.6, 1.2, 2.2), (1.8, 3.2, 0.0, 1.4)])
    cabinet = _face(rng, (1.8, 0.4), (3.2, 0.4), 0.0, 1.4)
    xyz = np.r_[face, cabinet, _window_reveal(rng, 1.0, 2.6, 1.2, 2.2)]
    wall = Wall(0, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 2.6)
    windows = [box for kind, box in image_holes(face_points(PointGrid(xyz), wall), wall) if kind == "window"]
    assert len(windows) == 1
    s0, s1, z0, z1 = windows[0]
    assert s0 == pytest.approx(1.0, abs=0.1) and s1 == pytest.approx(2.6, abs=0.1)


def test_a_windows_bottom_is_where_a_jamb_reaches_when_something_against_the_wall_hides_its_lower_part(monkeypatch):
    import model_runtime.geometric.openings as openings
    rng = np.random.default_rng(3)
    xyz = _two_rooms(rng)  # the window: x 1.4…2.6, z 0.9…1.9 in the south wall (y = 0), its reveal behind
    # A headboard 2 cm in front of the wall covers the window's lower part (the face reads
    # wall up to 1.3 m there); of the reveal behind it, only the left jamb shows below 1.3 m.
    hidden = (xyz[:, 1] < -0.005) & (xyz[:, 0] > 1.5) & (xyz[:, 0] < 2.7) & (xyz[:, 2] < 1.3)
    xyz = np.r_[xyz[~hidden], _face(rng, (1.2, 0.02), (2.8, 0.02), 0.0, 1.3)]

    def bottoms():
        return [round(w.position[2] - w.height / 2, 2) for w in reconstruct(xyz)[0].windows]

    assert bottoms() == [pytest.approx(0.9, abs=0.02)]
    monkeypatch.setattr(openings, "JAMB_BELOW", 10.0)  # the jambs not read: the fit's bottom, on the headboard's top
    assert bottoms() == [pytest.approx(1.3, abs=0.03)]


def test_a_windows_top_is_where_its_reveal_ends_when_the_sparse_face_above_it_was_missed(monkeypatch):
    import model_runtime.geometric.openings as openings
    rng = np.random.default_rng(4)
    x0, x1, z0, z1 = 1.4, 2.2, 0.9, 2.0
    xyz = _two_rooms(rng, reveal=False, window=(x0, x1, z0, z1))
    # The south wall scanned sparsely (40 points per m², too few for the face image to
    # show the window), and missed above the window up to 2.3 m; the reveal shows the
    # sill and the right jamb only, up to 1.97 m: a cluster of reveal points, no outline.
    south = (np.abs(xyz[:, 1]) < 0.015) & (xyz[:, 0] < 4.0) & (xyz[:, 2] > 0.01) & (xyz[:, 2] < 2.59)
    face = rng.uniform([0, 0, 0], [4, 0, 2.6], (416, 3))
    face = face[~((face[:, 0] > x0) & (face[:, 0] < x1) & (face[:, 2] > z0) & (face[:, 2] < 2.3))]
    reveal = _window_reveal(rng, x0, x1, z0, z1)
    reveal = reveal[(reveal[:, 2] < z1 - 0.03) & (reveal[:, 0] > x0 + 0.03)]
    xyz = np.r_[xyz[~south], face, reveal]

    def tops():
        return [round(w.position[2] + w.height / 2, 2) for w in reconstruct(xyz)[0].windows]

    assert tops() == [pytest.approx(1.95, abs=0.05)]  # the reveal's points' top
    monkeypatch.setattr(openings, "SIDE_GROWTH", 10.0)  # the fit's edges kept: its head where the face begins again
    assert tops() == [pytest.approx(2.3, abs=0.2)]


def _room_with_an_outside_door(rng, hole_top: float, jamb_top: float, door=(1.0, 1.9), in_front=None):
    """A 4 × 3 m room, ceiling 2.6 m, with a door (x0, x1) in its south wall (y = 0): the
    face open from the floor to `hole_top`, the jambs through the wall seen up to
    `jamb_top`, no head; `in_front` (x0, x1, z0, z1): something 1 cm before the face."""
    corners = ((0, 0), (4, 0), (4, 3), (0, 3))
    parts = [_face(rng, corners[k], corners[(k + 1) % 4], 0.0, 2.6, holes=[(door[0], door[1], -1.0, hole_top)] if k == 0 else [])
             for k in range(4)]
    gx, gy = (g.ravel() for g in np.meshgrid(np.arange(0.05, 3.95, 0.06), np.arange(0.05, 2.95, 0.06)))
    parts += [np.c_[gx, gy, np.full(len(gx), z)] for z in (0.0, 2.6)]
    z, depth = (g.ravel() for g in np.meshgrid(np.arange(0.0, jamb_top, 0.02), np.arange(0.0, 0.2, 0.02)))
    parts += [np.c_[np.full(len(z), x), -depth, z] + rng.normal(0, 0.003, (len(z), 3)) for x in door]
    if in_front:
        parts.append(_face(rng, (in_front[0], 0.01), (in_front[1], 0.01), in_front[2], in_front[3]))
    return np.concatenate(parts)


def _door_sizes(xyz):
    scene, _ = reconstruct(xyz)
    return [(round(d.width, 2), round(d.height, 2)) for d in scene.doors], [(round(w.width, 2), round(w.height, 2)) for w in scene.windows]


def test_a_doors_head_is_where_its_jambs_end_when_the_face_above_it_was_missed(monkeypatch):
    import model_runtime.geometric.openings as openings
    # The scan missed the face above a 0.9 × 2.05 m door up to 2.4 m; its jambs show up to 2.05 m.
    xyz = _room_with_an_outside_door(np.random.default_rng(5), hole_top=2.4, jamb_top=2.05)
    assert _door_sizes(xyz) == ([(0.9, 2.05)], [])
    monkeypatch.setattr(openings, "_head_at_its_jambs", lambda fitted, face, wall: fitted)
    assert _door_sizes(xyz) == ([], [(0.9, 2.4)])  # the face's hole alone: too tall for a door, a floor window


def test_a_doors_head_is_where_its_jambs_end_when_something_in_the_doorway_ends_its_hole_low(monkeypatch):
    import model_runtime.geometric.openings as openings
    # A 0.8 × 2.1 m door; an open leaf's edge stands in the doorway's upper left, 1 cm before
    # the face, from 1.6 m up: the face's hole there reads 1.6 m high; the jambs run on to 2.1 m.
    xyz = _room_with_an_outside_door(np.random.default_rng(5), hole_top=2.1, jamb_top=2.1, door=(1.0, 1.8),
                                     in_front=(1.0, 1.35, 1.6, 2.1))
    (width, height), = _door_sizes(xyz)[0]
    assert width == 0.8 and height == pytest.approx(2.1, abs=0.04)
    monkeypatch.setattr(openings, "_head_at_its_jambs", lambda fitted, face, wall: fitted)
    assert _door_sizes(xyz)[0] == [(0.8, 1.6)]


def test_a_narrow_window_on_a_coarse_image_is_found():
    from model_runtime.refine.grid import PointGrid
    from model_runtime.refine.holes import face_points, image_holes
    rng = np.random.default_rng(11)
    # A 0.4 m wide window (s 2.0…2.4, z 1.0…2.2) on a face seen at 6 cm spacing: the image's
    # cells are 12 cm, and the edge cells hold the frame's points, so only two or three
    # columns are empty — narrower than a window may be, though the hole is not.
    face = _face(rng, (0, 0), (4, 0), 0.0, 2.6, holes=[(2.0, 2.4, 1.0, 2.2)], step=0.06)
    xyz = np.r_[face, _window_reveal(rng, 2.0, 2.4, 1.0, 2.2, step=0.06)]
    wall = Wall(0, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 2.6)
    windows = [box for kind, box in image_holes(face_points(PointGrid(xyz), wall), wall) if kind == "window"]
    assert len(windows) == 1 and windows[0][0] == pytest.approx(2.0, abs=0.13) and windows[0][1] == pytest.approx(2.4, abs=0.13)


def test_a_hole_in_one_face_of_a_partition_whose_other_face_is_closed_is_no_opening():
    from model_runtime.geometric.openings import find_openings
    rng = np.random.default_rng(9)
    # A 0.15 m partition (faces y = 0 and y = -0.15): the face at y = 0 misses a patch, with
    # points between the faces at its edges (what a reveal would show), but the other face,
    # seen sparsely (40 points per m²), is seen there as much as beside it: nothing goes through.
    near = _face(rng, (0, 0), (4, 0), 0.0, 2.6, holes=[(1.4, 2.4, 1.0, 1.8)])
    far = np.c_[rng.uniform(0, 4, 416), np.full(416, -0.15), rng.uniform(0, 2.6, 416)]
    edges = _window_reveal(rng, 1.4, 2.4, 1.0, 1.8, depth=0.12)
    walls = [Wall(0, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 2.6), Wall(1, (4.0, -0.15, 0.0), (0.0, -0.15, 0.0), 2.6)]
    assert find_openings(Scene(walls=walls), np.r_[near, far, edges]).windows == []
    # With the other face open there too, the same hole goes through: a window.
    far_open = far[~((far[:, 0] > 1.4) & (far[:, 0] < 2.4) & (far[:, 2] > 1.0) & (far[:, 2] < 1.8))]
    assert len(find_openings(Scene(walls=walls), np.r_[near, far_open, edges]).windows) == 1


def test_a_strip_between_two_faces_is_no_room():
    # A 4 × 3 m room and, beyond its east wall, a 6 m × 0.4 m strip walled on all sides
    # (the faces either side of a door's reveal, seen on and on through the doorway):
    # 2.4 m² of floor, but no room is 0.4 m wide (nor is it a partition: thicker than one).
    xs, ys = np.array([0.0, 4.0, 10.0]), np.array([0.0, 1.0, 1.4, 3.0])
    wall_x = np.zeros((3, 3), bool)
    wall_y = np.zeros((4, 2), bool)
    wall_x[0, :] = wall_x[1, :] = True  # the room's west and east walls
    wall_y[0, 0] = wall_y[3, 0] = True  # its south and north walls
    wall_x[2, 1] = True  # the strip's far end
    wall_y[1, 1] = wall_y[2, 1] = True  # the strip's two faces
    labels = room_cells(Grid(xs, ys, wall_x, wall_y))
    assert labels[0].tolist() == [0, 0, 0]  # the room
    assert labels[1].tolist() == [-1, -1, -1]  # the strip is none


def test_a_fitted_opening_must_keep_an_openings_size_and_a_hole_from_the_floor_is_named_by_it():
    from model_runtime.geometric.openings import _as_sized
    from model_runtime.language import Door, Window
    wall = Wall(0, (0.0, 0.0, 0.0), (6.0, 0.0, 0.0), 6.4)  # a double-height room's wall, as in the Aria walk
    low = Wall(1, (0.0, 0.0, 0.0), (6.0, 0.0, 0.0), 2.9)
    behind = Wall(2, (6.0, -0.15, 0.0), (0.0, -0.15, 0.0), 2.9)  # the other face of a partition
    # The Aria walk's floor-to-ceiling passage, fitted as a 2.2 m × 6.4 m "door": no door, and no window either.
    assert _as_sized(Door(1000, 0, -1, (0.0, 0.0, 3.2), 2.2, 6.4), wall, None) is None
    assert _as_sized(Door(1000, 0, -1, (0.0, 0.0, 2.9), 1.9, 5.8), wall, None) is None  # taller than a storey
    door = Door(1000, 1, -1, (1.0, 0.0, 1.05), 0.9, 2.1)
    assert _as_sized(door, low, None) == door
    # Taller than a door, narrower than one, or wider: a window reaching the floor.
    for width, height in ((0.9, 2.56), (0.5, 2.2), (2.5, 2.2)):
        french = _as_sized(Door(1000, 1, -1, (1.0, 0.0, height / 2), width, height), low, None)
        assert isinstance(french, Window) and (french.width, french.height, french.wall1_id) == (width, height, -1)
    assert _as_sized(Door(1000, 1, -1, (1.0, 0.0, 1.42), 0.9, 2.84), low, None) is None  # to the ceiling: a missed strip
    # Fitted as a door, a French window may have moved onto a partition's centre line (the
    # ground seen beyond it); as a window of an outside wall it goes back onto the face.
    french = _as_sized(Door(1000, 1, -1, (1.0, -0.15, 1.28), 1.9, 2.56), low, None)
    assert isinstance(french, Window) and french.position == pytest.approx((1.0, 0.0, 1.28))
    assert _as_sized(Door(1000, 1, 2, (1.0, -0.075, 1.28), 0.9, 2.56), low, behind) is None  # through a partition
    assert _as_sized(Window(2000, 0, -1, (0.0, 0.0, 1.5), 0.2, 1.0), wall, None) is None  # a slit beside a window
    assert _as_sized(Window(2000, 0, -1, (0.0, 0.0, 1.5), 1.0, 0.2), wall, None) is None
    window = Window(2000, 0, -1, (0.0, 0.0, 1.5), 1.2, 1.0)
    assert _as_sized(window, wall, None) == window


def test_a_wall_behind_a_cabinet_is_fitted_to_its_thin_face_not_the_cabinets_spread(tmp_path, monkeypatch):
    # A generated hard scene (a development seed, not a benchmark's): its wall 7 is seen
    # only beside a 24 cm deep cabinet, whose sides and top spread points over the depth
    # between its front and the wall as densely as the thin face shows. Read from the
    # dataset's file as `predict` reads it.
    import model_runtime.refine.walls as refine_walls
    from model_runtime.pointcloud import read_cloud, write_semidense_csv
    from model_runtime.predict import predict_scan
    synth = generate_scene(3_200_010, randomize_frame=True, difficulty="hard")
    path = tmp_path / "scan.csv.gz"
    write_semidense_csv(path, synth.xyz, synth.inv_dist_std, synth.dist_std)
    cloud = read_cloud(path)
    truth = synth.scene.wall_by_id()[7]

    def offset_of_nearest_parallel_wall() -> float:
        scene, _ = predict_scan(cloud, method="geometric")
        middles = [np.r_[(np.array(w.a[:2]) + np.array(w.b[:2])) / 2, 0.0] for w in scene.walls
                   if geometry.are_parallel(w, truth)]
        return min(abs(geometry.offset_on_wall(m, truth)[1]) for m in middles)

    assert offset_of_nearest_parallel_wall() < 0.03
    monkeypatch.setattr(refine_walls, "THIN", 1e9)  # the tighter fit not preferred: the spread's densest stretch
    assert offset_of_nearest_parallel_wall() > 0.05


def _windows_found(tmp_path, seed: int, hard: bool = False) -> callable:
    """A function giving how many of generated scene `seed`'s windows (a hard one, in a
    random frame, with `hard`) the geometric method finds to within 5 cm, read from the
    dataset's file as `predict` reads it."""
    from model_runtime.pointcloud import write_semidense_csv
    from model_runtime.predict import predict_scan
    synth = generate_scene(seed, randomize_frame=hard, difficulty="hard" if hard else "normal")
    path = write_semidense_csv(tmp_path / f"{seed}.csv.gz", synth.xyz, synth.inv_dist_std, synth.dist_std)

    def found() -> int:
        scene, _ = predict_scan(path, method="geometric")
        return int(np.count_nonzero(score_scene(scene, synth.scene).classes["window"].matched <= 0.05))
    return found


def _window_distance(tmp_path, seed: int, width: float) -> float:
    """The entity distance from generated scene `seed`'s one window `width` wide (to 1 cm)
    to the nearest window the geometric method finds, read from the dataset's file as
    `predict` reads it."""
    from model_runtime.metrics.distance import pairwise_distances, scene_corners
    from model_runtime.pointcloud import write_semidense_csv
    from model_runtime.predict import predict_scan
    synth = generate_scene(seed)
    path = write_semidense_csv(tmp_path / f"{seed}.csv.gz", synth.xyz, synth.inv_dist_std, synth.dist_std)
    scene, _ = predict_scan(path, method="geometric")
    window = [i for i, w in enumerate(synth.scene.windows) if abs(w.width - width) < 0.01]
    assert len(window) == 1
    return float(pairwise_distances(scene_corners(scene)["window"], scene_corners(synth.scene)["window"])[:, window[0]].min())


def test_a_windows_side_fitted_far_outside_its_hole_goes_back_onto_the_holes(tmp_path, monkeypatch):
    # A development scene (hard): beside one of its windows the scan missed the face at the
    # window's height, so the window's empty run reaches on past its jamb; the face image
    # took only the columns with wall below the sill, and has the window's side (its
    # reveal shows too little of it to outline it).
    import model_runtime.geometric.openings as openings
    windows_found = _windows_found(tmp_path, 3_400_014, hard=True)
    assert windows_found() == 4
    monkeypatch.setattr(openings, "SIDE_GROWTH", 1e9)  # the fit's sides as they are
    assert windows_found() == 3


def test_of_two_overlapping_fits_equally_sure_the_larger_stands(tmp_path):
    # A development scene: a 2 m window whose face image is two runs of columns (two parts,
    # each fitted as sure as the whole): the whole stands, to 6 cm; taking the first part
    # fitted, the parts stood, 1.3 m from it.
    assert _window_distance(tmp_path, 3_100_017, 1.98) <= 0.06


def test_a_windows_rows_are_not_lost_to_rounding_its_height_over_the_cell(tmp_path):
    # A development scene: the rows a window's columns agree are open (14 to 27) came out as
    # 26.99999 when taken as a height and divided by the cell again, so its top row was
    # dropped, its sparsely seen jamb column trimmed and the 0.66 m window read 0.27 m wide:
    # too narrow to stand.
    assert _window_distance(tmp_path, 3_300_000, 0.661) <= 0.05


def test_a_low_window_its_reveal_outlines_stands_at_its_outlines_height(tmp_path, monkeypatch):
    # A development scene with a 1.2 × 0.36 m window: the face image shows its hole 0.36 m
    # high, the fit onto its sill and head 0.34 m — under the 0.35 m a window's hole is at
    # least, and it was dropped as no window's size; its reveal outlines it 0.36 m high.
    import model_runtime.geometric.openings as openings
    windows_found = _windows_found(tmp_path, 3_100_002)
    assert windows_found() == 9
    monkeypatch.setattr(openings, "reveal_sides", lambda face, box: (False,) * 4)
    assert windows_found() == 8


def test_a_windows_reveal_is_read_where_its_wall_is_an_outside_wall_beside_a_partition():
    """A 3 m wall is a partition's face along its first 1.5 m (the other face 0.15 m
    behind) and an outside wall beyond, with a window whose reveal shows behind it: the
    partition's stretch, left out, does not make the whole wall read as one."""
    from model_runtime.refine.grid import PointGrid
    from model_runtime.refine.holes import face_points, reveal_windows
    rng = np.random.default_rng(11)
    x0, x1, z0, z1 = 2.1, 2.6, 1.0, 1.6
    face = _face(rng, (0, 0), (3, 0), 0.0, 2.6, step=0.05, holes=[(x0, x1, z0, z1)])
    other = _face(rng, (0, -0.15), (1.5, -0.15), 0.0, 2.6, step=0.04)
    xyz = np.r_[face, other, _window_reveal(rng, x0, x1, z0, z1, depth=0.2, step=0.02)]
    wall = Wall(0, (0.0, 0.0, 0.0), (3.0, 0.0, 0.0), 2.6)
    seen = face_points(PointGrid(xyz), wall)
    assert reveal_windows(seen, wall) == []  # read over the whole wall, the other face fills what is behind it
    (s0, s1, b0, b1), = reveal_windows(seen, wall, [(0.0, 1.5)])
    assert (s0, s1, b0, b1) == pytest.approx((x0, x1, z0, z1), abs=0.03)


def test_a_window_its_reveal_outlines_is_its_outline_not_the_faces_wider_gap(monkeypatch):
    """The face beside a window's left jamb was missed (0.3 m of it, at the window's
    height), and the reveal is shallow (a frame set close behind the face): the face's
    empty run reads the window 0.3 m wider and the fit finds no jamb through the wall to
    correct it. The reveal's points outline all four sides: the window is that outline."""
    from model_runtime.geometric import openings
    rng = np.random.default_rng(12)
    x0, x1, z0, z1 = 1.5, 2.5, 1.0, 1.8
    face = _face(rng, (0, 0), (4, 0), 0.0, 2.6, step=0.03, holes=[(x0 - 0.3, x1, z0, z1)])
    reveal = _window_reveal(rng, x0, x1, z0, z1, depth=0.07, step=0.015)
    reveal = reveal[reveal[:, 1] < -0.035]
    wall = Wall(0, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 2.6)
    scene = Scene(walls=[wall])
    (window,) = openings.find_openings(scene, np.r_[face, reveal]).windows
    assert window.position[0] - window.width / 2 == pytest.approx(x0, abs=0.02)
    assert window.position[0] + window.width / 2 == pytest.approx(x1, abs=0.02)
    assert window.position[2] - window.height / 2 == pytest.approx(z0, abs=0.02)
    assert window.position[2] + window.height / 2 == pytest.approx(z1, abs=0.02)
    # One jamb hidden (a curtain gathered there): its sill, head and the other jamb outline it still.
    (window,) = openings.find_openings(scene, np.r_[face, reveal[reveal[:, 0] < x1 - 0.02]]).windows
    assert window.position[0] - window.width / 2 == pytest.approx(x0, abs=0.02)
    assert window.height == pytest.approx(z1 - z0, abs=0.02)
    monkeypatch.setattr(openings, "reveal_sides", lambda face, box: (False,) * 4)
    (fitted,) = openings.find_openings(scene, np.r_[face, reveal]).windows
    assert fitted.position[0] - fitted.width / 2 < x0 - 0.1  # the fit alone reads the missed stretch as window
    (fitted,) = openings.find_openings(scene, np.r_[face, reveal[reveal[:, 0] < x1 - 0.02]]).windows
    assert fitted.position[0] - fitted.width / 2 < x0 - 0.1


def test_a_short_wall_left_with_an_open_end_is_a_stub_and_goes_unless_it_holds_an_opening():
    from model_runtime.geometric import _without_stubs
    from model_runtime.language import Window
    corners = [(0, 0), (4, 0), (4, 3), (0, 3)]
    room = [Wall(i, (*corners[i], 0.0), (*corners[(i + 1) % 4], 0.0), 2.5) for i in range(4)]
    short_room = [Wall(10 + i, (*c, 0.0), (*d, 0.0), 2.5) for i, (c, d) in
                  enumerate([((5, 0), (5.5, 0)), ((5.5, 0), (5.5, 0.4)), ((5.5, 0.4), (5, 0.4)), ((5, 0.4), (5, 0))])]
    stub = Wall(20, (4.0, 3.0, 0.0), (4.6, 3.3, 0.0), 2.5)  # meets a corner, its other end open
    long_open = Wall(21, (0.0, 3.0, 0.0), (-1.5, 4.0, 0.0), 2.5, extra={"confidence": "0.6"})  # longer than a stub
    holding = Wall(22, (4.0, 0.0, 0.0), (4.0, -0.9, 0.0), 2.5)
    window = Window(2000, wall0_id=22, wall1_id=-1, position=(4.0, -0.45, 1.2), width=0.5, height=0.6)
    scene = Scene(walls=room + short_room + [stub, long_open, holding], windows=[window])
    kept = {w.id for w in _without_stubs(scene).walls}
    assert kept == {w.id for w in scene.walls} - {20}  # a closed loop's short walls stay, as do the others
    assert _without_stubs(Scene(walls=room)).walls == room


def test_a_long_wall_left_open_is_a_stub_only_where_the_points_barely_cover_it():
    from model_runtime.geometric import _without_stubs
    corners = [(0, 0), (4, 0), (4, 3), (0, 3)]
    room = [Wall(i, (*corners[i], 0.0), (*corners[(i + 1) % 4], 0.0), 2.5) for i in range(4)]
    seen = Wall(20, (0.0, 3.0, 0.0), (-1.5, 4.0, 0.0), 2.5, extra={"confidence": "0.62"})
    barely = Wall(21, (4.0, 0.0, 0.0), (5.5, -1.0, 0.0), 2.5, extra={"confidence": "0.12"})
    kept = {w.id for w in _without_stubs(Scene(walls=room + [seen, barely])).walls}
    assert kept == {0, 1, 2, 3, 20}


def test_a_wall_of_a_closed_room_the_points_barely_cover_is_unseen_unless_something_says_it_is_there():
    from model_runtime.geometric import UNSEEN_WALL, _unseen_walls
    from model_runtime.language import Window

    def covered(wall, value):
        return replace(wall, extra={"confidence": f"{value:.2f}"})

    corners = [(0, 0), (4, 0), (4, 3), (0, 3)]
    room = [covered(Wall(i, (*corners[i], 0.0), (*corners[(i + 1) % 4], 0.0), 2.5), 0.55) for i in range(4)]
    room[2] = covered(room[2], UNSEEN_WALL - 0.02)  # (4, 3) → (0, 3): closes the loop, barely seen
    assert _unseen_walls(Scene(walls=room)) == {2}
    window = Window(2000, wall0_id=2, wall1_id=-1, position=(2.0, 3.0, 1.2), width=0.8, height=1.0)
    assert _unseen_walls(Scene(walls=room, windows=[window])) == set()  # its window is seen: so is it
    other_face = covered(Wall(4, (0.0, 3.15, 0.0), (4.0, 3.15, 0.0), 2.5), 0.6)  # behind it: a partition seen from beyond
    assert _unseen_walls(Scene(walls=room + [other_face])) == set()
    assert _unseen_walls(Scene(walls=[covered(w, 0.15) if w.id != 2 else w for w in room])) == set()  # a sparse scan
    assert _unseen_walls(Scene(walls=[room[0], room[1], covered(room[2], UNSEEN_WALL + 0.02), room[3]])) == set()
    assert _unseen_walls(Scene(walls=[room[0], room[1], replace(room[2], extra={}), room[3]])) == set()  # not refined


def test_a_wall_seen_along_just_under_half_of_a_cell_edge_is_still_a_wall():
    """The line x = 3 from y = 0 to 2 is one cell edge. A wall seen from floor to ceiling
    along 47 % of it (the rest behind something the scan did not see past) is a wall; one
    seen along 38 % of it is not (furniture, or a wall's end)."""
    from model_runtime.geometric.rooms import wall_edges
    rng = np.random.default_rng(8)
    xs, ys = np.array([0.0, 3.0, 6.0]), np.array([0.0, 2.0])
    for seen, walled in ((0.94, True), (0.76, False)):
        y, z = rng.uniform(0.0, seen, 6000), rng.uniform(0.0, 2.5, 6000)
        xyz = np.c_[np.full(len(y), 3.0), y, z]
        assert wall_edges(xyz, xs, ys, np.full(len(xyz), 2.5)).wall_x[1].tolist() == [walled]


def test_what_has_the_floor_right_beside_it_on_both_sides_is_no_wall(monkeypatch):
    """The line x = 3 from y = 0 to 2 is one cell edge, covered from the floor to the
    ceiling band (a desk's side whose top reads as the ceiling where the scan missed the
    ceiling above it). With the floor's own points right up to it on both sides it stands
    in the room: no wall. A partition's face, 12 cm from its other face, has no floor on
    the far side: a wall, floor or not on its own side."""
    from model_runtime.geometric import rooms
    from model_runtime.geometric.rooms import wall_edges
    rng = np.random.default_rng(9)
    xs, ys = np.array([0.0, 3.0, 6.0]), np.array([0.0, 2.0])
    face = np.c_[np.full(4000, 3.0), rng.uniform(0.0, 2.0, 4000), rng.uniform(0.0, 2.5, 4000)]

    def floor(x0, x1, n=6000):
        return np.c_[rng.uniform(x0, x1, n), rng.uniform(0.0, 2.0, n), rng.normal(0.0, 0.004, n)]

    def walled(xyz):
        return wall_edges(xyz, xs, ys, np.full(len(xyz), 2.5)).wall_x[1].tolist()

    standing = np.r_[face, floor(0.0, 2.99), floor(3.01, 6.0)]
    assert walled(standing) == [False]
    partition = np.r_[face, floor(0.0, 2.99), floor(3.12, 6.0)]  # the next room's floor begins behind the other face
    assert walled(partition) == [True]
    monkeypatch.setattr(rooms, "FLOOR_RUNS_ON", 1.01)  # never furniture
    assert walled(standing) == [True]


def test_a_window_read_down_to_the_floor_stands_on_the_sill_its_jambs_begin_at():
    from model_runtime.geometric.openings import _up_to_its_jambs
    from model_runtime.language import Wall, Window
    rng = np.random.default_rng(6)
    wall = Wall(id=0, a=(0.0, 0.0, 0.0), b=(4.0, 0.0, 0.0), height=2.6)
    # Fitted from the floor: something before the wall below the window opened its face down to it.
    fitted = Window(id=2000, wall0_id=0, wall1_id=-1, position=(1.8, 0.0, 1.2), width=0.8, height=2.4)

    def reveal(jamb_foot, sill=True):
        """(s, z, d) of the reveal behind the face: both jambs from `jamb_foot` to the top, the sill at it."""
        z, depth = (g.ravel() for g in np.meshgrid(np.arange(jamb_foot, 2.4, 0.03), np.arange(0.05, 0.2, 0.03)))
        parts = [np.c_[np.full(len(z), x), z, -depth] for x in (1.4, 2.2)]
        if sill:
            s, depth = (g.ravel() for g in np.meshgrid(np.arange(1.45, 2.15, 0.03), np.arange(0.05, 0.2, 0.03)))
            parts.append(np.c_[s, np.full(len(s), jamb_foot), -depth])
        p = np.concatenate(parts) + rng.normal(0, 0.003, (sum(len(q) for q in parts), 3))
        return p[:, 0], p[:, 1], p[:, 2], 4.0

    def bottom(face):
        w = _up_to_its_jambs(fitted, face, wall)
        return round(w.position[2] - w.height / 2, 2), round(w.position[2] + w.height / 2, 2)

    assert bottom(reveal(0.9)) == (pytest.approx(0.9, abs=0.02), 2.4)  # on its sill, its head kept
    assert bottom(reveal(0.9, sill=False)) == (0.0, 2.4)  # no sill seen: a floor window whose jambs were hidden low
    assert bottom(reveal(0.1)) == (0.0, 2.4)  # jambs from the floor: a floor window


def _corridor_with_a_wardrobe(rng):
    """A corridor 5 × 1.1 m beside a room 5 × 2.98 m, a 0.12 m partition between them,
    ceiling 2.6 m; a wardrobe 0.6 × 0.7 m, 2.45 m tall, against the corridor's far wall,
    its front 0.4 m short of the partition."""
    h = 2.6
    parts = []
    for corners in (((0, 0), (5, 0), (5, 1.1), (0, 1.1)), ((0, 1.22), (5, 1.22), (5, 4.2), (0, 4.2))):
        for k in range(4):
            holes = [(2.2, 2.8, -1.0, 2.45)] if corners[0] == (0, 0) and k == 0 else []  # behind the wardrobe
            parts.append(_face(rng, corners[k], corners[(k + 1) % 4], 0.0, h, holes=holes))
    gx, gy = (g.ravel() for g in np.meshgrid(np.arange(0.03, 4.97, 0.06), np.arange(0.03, 4.17, 0.06)))
    open_floor = ~(((gx > 2.2) & (gx < 2.8) & (gy < 0.7)) | ((gy > 1.1) & (gy < 1.22)))
    parts += [np.c_[gx[open_floor], gy[open_floor], np.full(open_floor.sum(), z)] for z in (0.0, h)]
    parts += [_face(rng, (2.2, 0.0), (2.2, 0.7), 0.0, 2.45), _face(rng, (2.8, 0.0), (2.8, 0.7), 0.0, 2.45),
              _face(rng, (2.2, 0.7), (2.8, 0.7), 0.0, 2.45)]
    tx, ty = (g.ravel() for g in np.meshgrid(np.arange(2.2, 2.8, 0.03), np.arange(0.0, 0.7, 0.03)))
    parts.append(np.c_[tx, ty, np.full(len(tx), 2.45)])
    return np.concatenate(parts)


def test_a_tall_wardrobe_a_little_off_a_partition_does_not_cut_the_corridor_in_two(monkeypatch):
    import model_runtime.geometric.rooms as rooms
    xyz = _corridor_with_a_wardrobe(np.random.default_rng(7))

    def lengths():
        return sorted(round(geometry.wall_vector(w)[1], 1) for w in reconstruct(xyz)[0].walls)

    # The corridor and the room, one loop each: the wardrobe's sides reach the ceiling
    # band, but a box's sides (0.7 m, 0.6 m apart, joined by its front) are not walled
    # on to the partition.
    assert lengths() == [1.1, 1.1, 3.0, 3.0, 5.0, 5.0, 5.0, 5.0]
    monkeypatch.setattr(rooms, "FURNITURE_SIDE", 0.0)  # no run is a box's side: walled on, two corridors
    assert len(lengths()) > 8
