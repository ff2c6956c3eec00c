"""The line codec: every entity survives encode → decode, and the order is canonical."""


import numpy as np
import pytest

from model_runtime.language import Door, Scene, Wall, Window
from model_runtime.model import codec


def _scene():
    walls = [Wall(0, (14.0, 13.0, 0.0), (10.0, 13.0, 0.0), 2.7),  # written b→a on purpose
             Wall(1, (10.0, 13.0, 0.0), (10.0, 16.2, 0.0), 2.7),
             Wall(2, (10.0, 16.2, 0.0), (14.0, 16.2, 0.0), 2.7),
             Wall(3, (14.0, 16.2, 0.0), (14.0, 13.0, 0.0), 2.7)]
    return Scene(walls=walls, doors=[Door(1000, 0, -1, (12.0, 13.0, 1.0), 0.9, 2.0)],
                 windows=[Window(2000, 2, -1, (11.1, 16.2, 1.5), 1.2, 1.1)])


def test_param_encode_decode_is_exact_inside_the_range():
    p = codec.Param("x", 0.0, 25.6, 0.025)
    for value in np.random.default_rng(0).uniform(0, 25.59, 200):
        k, f = p.encode(value)
        assert 0 <= k < p.bins and 0 <= f < 1
        assert p.decode(k, f) == pytest.approx(value, abs=1e-9)


def test_param_clamps_values_outside_its_range():
    p = codec.Param("x", 0.0, 1.0, 0.25)
    assert p.encode(-3.0) == (0, 0.0)
    k, f = p.encode(7.0)
    assert k == p.bins - 1 and p.decode(k, f) == pytest.approx(1.0, abs=1e-5)


def test_scene_round_trips_through_lines_and_targets():
    scene = _scene()
    lines = codec.scene_to_lines(scene)
    assert [line.command for line in lines] == [codec.START] + [codec.WALL] * 4 + [codec.DOOR, codec.WINDOW, codec.STOP]
    t = codec.encode_targets(lines, max_len=64)
    decoded = [codec.decode_step(int(c), b, f) for c, b, f in zip(t["commands"], t["bins"], t["fracs"])]
    back = codec.lines_to_scene(decoded)
    assert len(back.walls) == 4 and len(back.doors) == 1 and len(back.windows) == 1
    # Walls compare as undirected segments.
    for w in scene.walls:
        ends = {tuple(np.round(w.a[:2], 6)), tuple(np.round(w.b[:2], 6))}
        assert any({tuple(np.round(v.a[:2], 6)), tuple(np.round(v.b[:2], 6))} == ends for v in back.walls)
    assert back.doors[0].position == pytest.approx(scene.doors[0].position, abs=1e-6)
    assert back.windows[0].width == pytest.approx(1.2, abs=1e-6)
    assert 0.0 <= t["values"].min() and t["values"].max() <= 1.0
    assert not t["mask"][0].any() and not t["mask"][-1].any()  # START and STOP carry no parameters


def test_a_wall_is_written_the_same_whichever_way_its_file_line_runs():
    a = codec.entity_to_line(Wall(0, (0.0, 0.0, 0.0), (1.0, 0.2, 0.0), 2.5))
    b = codec.entity_to_line(Wall(0, (1.0, 0.2, 0.0), (0.0, 0.0, 0.0), 2.5))
    assert a.values == pytest.approx(b.values)
    assert a.values[:4] == pytest.approx((0.0, 0.0, 1.0, 0.2))  # first corner: smaller along the main axis
    up = codec.entity_to_line(Wall(0, (3.0, 5.0, 0.0), (3.01, 1.0, 0.0), 2.5))
    assert up.values[:4] == pytest.approx((3.01, 1.0, 3.0, 5.0))


def test_two_stage_positions_split_into_cell_and_bin_inside_it():
    p = codec.PARAMS[codec.WALL][0]
    assert p.cell == codec.CELL and p.cells * p.fine == p.bins and p.fine == 64
    for value in np.random.default_rng(1).uniform(0, codec.EXTENT - 1e-3, 100):
        k, f = p.encode(value)
        cell, inside = p.split(k)
        assert cell == int(value // codec.CELL)  # the cell is the encoder token's cell
        assert p.decode(cell * p.fine + inside, f) == pytest.approx(value, abs=1e-9)


def test_canonical_order_does_not_depend_on_file_order():
    scene = _scene()
    shuffled = Scene(walls=scene.walls[::-1], doors=scene.doors, windows=scene.windows)
    assert [e.id for e in codec.canonical_order(scene)] == [e.id for e in codec.canonical_order(shuffled)]


def test_targets_are_cut_at_max_len():
    lines = codec.scene_to_lines(_scene())
    assert len(codec.encode_targets(lines, max_len=3)["commands"]) == 3
