"""The scene language: round trips, every error the issue names, lenient mode, odd input."""

from __future__ import annotations

import json
import math
import random
import struct
from pathlib import Path

import numpy as np
import pytest

from model_runtime import language as L
from model_runtime.language import BBox, Door, LineError, Scene, ScriptError, Wall, Window

# Two rooms side by side (the example): wall 1 at x=3.5, wall 5 at x=3.66, the
# door 1000 passes through both; the window 2000 is on wall 0 only. Walls are written
# clockwise, as the dataset writes them.
TWO_ROOMS = (Path(__file__).resolve().parents[1] / "data" / "two_rooms.txt").read_text()

WALL0 = TWO_ROOMS.splitlines()[0]
WALL1 = TWO_ROOMS.splitlines()[1]
DOOR = "make_door, id=1000, wall0_id=1, wall1_id=-1, position_x=3.5, position_y=2.2, position_z=1.0, width=0.9, height=2.0"


def wall_line(**changes) -> str:
    """Wall 0's line with some fields replaced (value None: field removed)."""
    fields = dict(item.split("=", 1) for item in WALL0.split(", ")[1:])
    for key, value in changes.items():
        if value is None:
            fields.pop(key)
        else:
            fields[key] = value
    return ", ".join(["make_wall", *(f"{k}={v}" for k, v in fields.items())])


def only_error(text: str) -> LineError:
    scene, errors = L.parse(text, lenient=True)
    assert len(errors) == 1, errors
    return errors[0]


# ---------------------------------------------------------------------------------
# Round trips


def test_two_rooms_parse_into_typed_entities():
    scene = L.parse(TWO_ROOMS)
    assert [w.id for w in scene.walls] == list(range(8))
    assert scene.walls[1] == Wall(id=1, a=(3.5, 4.0, 0.0), b=(3.5, 0.1, 0.0), height=2.8, thickness=0.0)
    (door,) = scene.doors
    assert isinstance(door, Door) and door.wall_ids == [1, 5]
    assert door.position == (3.58, 2.2, 1.0) and (door.width, door.height) == (0.9, 2.0)
    (window,) = scene.windows
    assert isinstance(window, Window) and window.wall_ids == [0]
    assert [e.line for e in scene.entities] == list(range(1, 11))
    assert len(scene) == 10 and scene.openings == [door, window]


def test_format_parse_is_identity_on_canonical_text():
    assert L.format(L.parse(TWO_ROOMS)) == TWO_ROOMS


def test_identity_with_awkward_floats_extras_and_a_bbox():
    text = (
        "make_wall, id=0, a_x=-2.3540573120117188, a_y=1e-05, a_z=0.0, b_x=3.5, b_y=-0.0, b_z=0.0, "
        "height=2.8, thickness=0.0, confidence=0.93, source=model-v2\n"
        "make_wall, id=1, a_x=3.5, a_y=-0.0, a_z=0.0, b_x=3.5, b_y=4.0, b_z=0.0, height=1e+16, "
        "thickness=0.0, zeta=1, alpha=2\n"
        "make_door, id=1000, wall0_id=1, wall1_id=-1, position_x=3.5, position_y=2.0, position_z=1.0, "
        "width=0.9, height=2.0, confidence=0.5\n"
        "make_bbox, id=3000, class=sofa, position_x=1.0, position_y=2.0, position_z=0.4, "
        "angle_z=-1.5707963267948966, scale_x=2.1, scale_y=0.9, scale_z=0.8, confidence=0.93\n"
    )
    scene = L.parse(text)
    assert L.format(scene) == text
    assert scene.walls[0].a[0] == -2.3540573120117188 and scene.walls[0].a[1] == 1e-05
    assert list(scene.walls[0].extra.items()) == [("confidence", "0.93"), ("source", "model-v2")]
    assert list(scene.walls[1].extra) == ["zeta", "alpha"]  # file order, not sorted
    assert math.copysign(1.0, scene.walls[0].b[1]) == -1.0  # -0.0 keeps its sign
    (box,) = scene.bboxes
    assert box == BBox(id=3000, cls="sofa", position=(1.0, 2.0, 0.4), angle_z=-1.5707963267948966,
                       scale=(2.1, 0.9, 0.8), extra={"confidence": "0.93"})


def _random_finite_floats(rng: random.Random, count: int) -> list[float]:
    """Floats from random bit patterns (every exponent, subnormals, -0.0), finite only."""
    out = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 0.1, 1 / 3]
    while len(out) < count:
        value = struct.unpack("<d", rng.getrandbits(64).to_bytes(8, "little"))[0]
        if math.isfinite(value):
            out.append(value)
    return out


def test_floats_round_trip_bit_exactly():
    rng = random.Random(20240601)
    values = _random_finite_floats(rng, 3000)
    sizes = [abs(v) for v in values if v != 0.0]
    walls = [Wall(id=i, a=(values[i], values[-i - 1], values[(7 * i) % len(values)]),
                  b=(values[(13 * i + 1) % len(values)], values[(3 * i) % len(values)], values[(5 * i) % len(values)]),
                  height=sizes[i % len(sizes)], thickness=abs(values[(11 * i) % len(values)]))
             for i in range(1000)]
    walls = [w for w in walls if L.entity_problem(w) is None]  # a few random walls have no length
    assert len(walls) > 900
    text = L.format(walls)
    back = L.parse(text, check=False)
    bits = lambda ws: [struct.pack("<8d", *w.a, *w.b, w.height, w.thickness) for w in ws]  # noqa: E731
    assert bits(back.walls) == bits(walls)
    assert L.format(back) == text


def test_numpy_values_and_integral_float_ids_are_written_like_the_dataset():
    wall = Wall(id=np.int64(3), a=(np.float64(1.5), np.float32(0.5), 0), b=(2, 0.5, 0.0), height=np.float64(2.5))
    line = L.format_line(wall)
    assert line == "make_wall, id=3, a_x=1.5, a_y=0.5, a_z=0.0, b_x=2.0, b_y=0.5, b_z=0.0, height=2.5, thickness=0.0"
    door = Door(id=1000.0, wall0_id=3.0, wall1_id=-1.0, position=(1.75, 0.5, 1.0), width=0.5, height=2.0)
    assert L.format_line(door).startswith("make_door, id=1000, wall0_id=3, wall1_id=-1, ")


def test_ids_written_as_floats_are_read_as_integers():
    line = WALL0.replace("id=0,", "id=3.0,")
    wall = L.parse_line(line)
    assert wall.id == 3 and type(wall.id) is int
    with pytest.raises(ValueError, match="'id' must be an integer, got '3.5'"):
        L.parse_line(WALL0.replace("id=0,", "id=3.5,"))


def test_optional_thickness_and_spaces_around_fields():
    wall = L.parse_line(wall_line(thickness=None))
    assert wall.thickness == 0.0
    loose = "  make_wall ,id = 0,a_x=-2.0 ,  a_y=4.0, a_z=0.0, b_x=3.5, b_y=4.0, b_z=0.0, height=2.8\t"
    assert L.format_line(L.parse_line(loose)) == WALL0


def test_parse_line_skips_blank_and_comment_lines():
    assert L.parse_line("") is None
    assert L.parse_line("   \t ") is None
    assert L.parse_line("# make_wall, id=0") is None
    assert L.parse_line("   # indented comment") is None


def test_to_dict_is_json_ready_and_ordered():
    scene = L.parse(TWO_ROOMS)
    d = L.to_dict(scene.doors[0])
    assert list(d) == ["command", "id", "wall0_id", "wall1_id", "position_x", "position_y", "position_z",
                       "width", "height"]
    assert d["command"] == "make_door" and d["wall1_id"] == 5
    assert json.loads(json.dumps([L.to_dict(e) for e in scene.entities]))[0]["a_x"] == -2.0


def test_entity_fields_puts_extras_last():
    wall = L.parse_line(WALL0 + ", confidence=0.93")
    assert L.entity_fields(wall)[-1] == ("confidence", "0.93")
    assert [k for k, _ in L.entity_fields(wall)][:2] == ["id", "a_x"]


def test_format_refuses_extras_that_would_not_read_back():
    for extra in ({"note": "a, b"}, {"note": "two\nlines"}, {"bad key": " padded "}, {"k=v": "1"}, {"": "1"}):
        wall = Wall(id=0, a=(0.0, 0.0, 0.0), b=(1.0, 0.0, 0.0), height=2.0, extra=extra)
        with pytest.raises(ValueError, match="cannot be written"):
            L.format_line(wall)
    with pytest.raises(ValueError, match="cannot be written"):
        L.format_line(BBox(id=3000, cls="sofa, big", position=(0.0, 0.0, 0.0), angle_z=0.0, scale=(1.0, 1.0, 1.0)))


def test_format_of_an_empty_scene_is_empty_text():
    assert L.format(Scene()) == ""
    assert L.format([]) == ""


# ---------------------------------------------------------------------------------
# Errors: each names its line and the reason

BAD_LINES = [
    ("make_walll, id=0", "unknown command 'make_walll'"),
    ("make_cylinder, id=0, r=1", "unknown command 'make_cylinder'"),
    (wall_line(height=None), "make_wall is missing 'height'"),
    (wall_line(a_x=None), "make_wall is missing 'a_x'"),
    (WALL0 + ", a_x=1.0", "duplicate key 'a_x'"),
    (WALL0 + ", note=1, note=2", "duplicate key 'note'"),
    (wall_line(a_y="four"), "'a_y' must be a number, got 'four'"),
    (wall_line(a_y=""), "'a_y' must be a number, got ''"),
    (wall_line(id="zero"), "'id' must be an integer, got 'zero'"),
    (wall_line(a_x="nan"), "'a_x' must be finite, got 'nan'"),
    (wall_line(b_y="inf"), "'b_y' must be finite, got 'inf'"),
    (wall_line(b_y="-Infinity"), "'b_y' must be finite, got '-Infinity'"),
    (wall_line(b_y="1e400"), "'b_y' must be finite, got '1e400'"),  # overflows to inf
    (wall_line(height="0.0"), "'height' must be positive, got 0.0"),
    (wall_line(height="-2.8"), "'height' must be positive, got -2.8"),
    (wall_line(height="-0.0"), "'height' must be positive, got -0.0"),
    (wall_line(thickness="-0.1"), "'thickness' must not be negative, got -0.1"),
    (wall_line(id="-3"), "'id' must not be negative, got -3"),
    (wall_line(b_x="-2.0", b_y="4.0"), "make_wall 0: wall has zero length"),
    (DOOR.replace("width=0.9", "width=0"), "'width' must be positive, got 0"),
    (DOOR.replace("height=2.0", "height=-1"), "'height' must be positive, got -1"),
    ("make_bbox, id=3000, class=sofa, position_x=1.0, position_y=2.0, position_z=0.4, angle_z=0.0, "
     "scale_x=0.0, scale_y=0.9, scale_z=0.8", "'scale_x' must be positive"),
    ("make_bbox, id=3000, class=, position_x=1.0, position_y=2.0, position_z=0.4, angle_z=0.0, "
     "scale_x=1.0, scale_y=0.9, scale_z=0.8", "'class' is empty"),
    (WALL0.replace(", a_y=4.0", ", a_y"), "field 'a_y' is not key=value"),
    (WALL0.replace(", a_y=4.0", ", =4.0"), "field '=4.0' is not key=value"),
    (WALL0.replace(", a_y=4.0", ", , a_y=4.0"), "empty field between two commas"),
    (WALL0 + ",,", "empty field between two commas"),
]


@pytest.mark.parametrize("bad, reason", BAD_LINES, ids=[r for _, r in BAD_LINES])
def test_bad_line_is_reported_with_its_number_and_reason(bad, reason):
    # A good wall first, so the bad line is line 2 (line 1 for an opening is fine too).
    text = WALL1 + "\n" + bad + "\n"
    error = only_error(text)
    assert error.line == 2
    assert reason in error.message, error.message
    assert str(error).startswith("line 2: ")
    with pytest.raises(ScriptError) as caught:
        L.parse(text)
    assert caught.value.errors == [error]
    assert str(caught.value) == str(error)
    assert "\n" not in str(caught.value)


def test_parse_line_raises_value_error():
    with pytest.raises(ValueError, match="unknown command 'make_room'"):
        L.parse_line("make_room, id=0")


OPENING_ERRORS = [
    # an opening whose wall does not exist
    (DOOR.replace("wall0_id=1", "wall0_id=9"), "door 1000: wall0_id=9 is no wall of this script"),
    (DOOR.replace("wall1_id=-1", "wall1_id=42"), "door 1000: wall1_id=42 is no wall of this script"),
    (DOOR.replace("wall0_id=1", "wall0_id=-1"), "door 1000: wall0_id=-1 is no wall of this script"),
    (DOOR.replace("wall1_id=-1", "wall1_id=1"), "wall0_id and wall1_id are the same wall"),
    (DOOR.replace("wall1_id=-1", "wall1_id=0"), "walls 1 and 0 are not parallel"),
    # an opening off its wall: across, along and up
    (DOOR.replace("position_x=3.5", "position_x=2.5"), "door 1000 lies 1.00 m off wall 1"),
    (DOOR.replace("position_y=2.2", "position_y=3.9"), "door 1000 runs past the ends of wall 1"),
    (DOOR.replace("position_z=1.0", "position_z=2.0"), "door 1000 runs past the floor or top of wall 1"),
    (DOOR.replace("position_z=1.0", "position_z=0.5"), "door 1000 runs past the floor or top of wall 1"),
]


@pytest.mark.parametrize("bad, reason", OPENING_ERRORS, ids=[r for _, r in OPENING_ERRORS])
def test_opening_errors_name_their_line(bad, reason):
    text = TWO_ROOMS.splitlines(keepends=True)
    text.insert(8, bad + "\n")  # line 9, before the two-room door, which is fine
    error = only_error("".join(text).replace("id=1000, wall0_id=1, wall1_id=5", "id=1001, wall0_id=1, wall1_id=5"))
    assert error.line == 9
    assert reason in error.message, error.message


def test_overlapping_openings_are_reported_on_the_later_line():
    window = "make_window, id=2001, wall0_id=0, wall1_id=-1, position_x=1.9, position_y=4.0, position_z=1.5, width=1.0, height=1.0"
    scene, errors = L.parse(TWO_ROOMS + window + "\n", lenient=True)
    assert errors == [LineError(11, "window 2001 overlaps opening 2000 (line 10) on wall 0")]
    assert [o.id for o in scene.windows] == [2000]
    # Side by side without overlap, or one above the other, is fine.
    beside = window.replace("position_x=1.9", "position_x=2.5")
    above = window.replace("position_z=1.5", "position_z=0.3").replace("height=1.0", "height=0.5")
    assert L.parse(TWO_ROOMS + beside + "\n" + above.replace("2001", "2002") + "\n").windows[-1].id == 2002


def test_duplicate_ids_are_reported_with_both_lines():
    text = TWO_ROOMS + WALL1.replace("a_y=4.0", "a_y=3.0") + "\n"
    scene, errors = L.parse(text, lenient=True)
    assert errors == [LineError(11, "id 1 is used already on line 2")]
    assert scene.walls[1].a == (3.5, 4.0, 0.0)  # the first one stays
    # ids are one space: a door may not reuse a wall's id either
    door_as_wall_id = TWO_ROOMS.replace("make_door, id=1000", "make_door, id=3")
    assert only_error(door_as_wall_id) == LineError(9, "id 3 is used already on line 4")


# ---------------------------------------------------------------------------------
# Strict and lenient mode

TYPO_SCRIPT = TWO_ROOMS.replace("a_x=3.5, a_y=0.1", "a_x=3.5, a_y=0.1x").replace(
    "make_window", "make_windo").replace("id=6, a_x=7.0", "id=6, a_x=nan")


def test_strict_mode_raises_listing_every_bad_line():
    with pytest.raises(ScriptError) as caught:
        L.parse(TYPO_SCRIPT)
    lines = [e.line for e in caught.value.errors]
    assert lines == [3, 7, 10]
    assert str(caught.value) == "line 3: 'a_y' must be a number, got '0.1x' (and 2 more)"
    assert isinstance(caught.value, ValueError)  # callers may catch ValueError


def test_lenient_mode_keeps_good_entities_and_returns_all_errors():
    scene, errors = L.parse(TYPO_SCRIPT, lenient=True)
    assert [(e.line, e.message) for e in errors] == [
        (3, "'a_y' must be a number, got '0.1x'"),
        (7, "'a_x' must be finite, got 'nan'"),
        (10, "unknown command 'make_windo'"),
    ]
    assert [w.id for w in scene.walls] == [0, 1, 3, 4, 5, 7]
    assert [d.id for d in scene.doors] == [1000]
    assert scene.windows == []


def test_lenient_mode_drops_an_opening_whose_wall_line_was_bad():
    text = TWO_ROOMS.replace("id=5, a_x=3.66", "id=5, a_x=oops")
    scene, errors = L.parse(text, lenient=True)
    assert [e.line for e in errors] == [6, 9]
    assert "wall1_id=5 is no wall" in errors[1].message
    assert scene.doors == [] and len(scene.walls) == 7 and len(scene.windows) == 1


def test_check_false_skips_checks_between_lines():
    text = TWO_ROOMS + DOOR.replace("id=1000", "id=1001").replace("wall0_id=1", "wall0_id=99") + "\n"
    with pytest.raises(ScriptError, match="wall0_id=99"):
        L.parse(text)
    assert L.parse(text, check=False).doors[-1].wall0_id == 99


def test_validate_checks_scenes_made_in_code():
    scene = L.parse(TWO_ROOMS)
    assert L.validate(scene) == []
    scene.walls.append(Wall(id=1, a=(0.0, 0.0, 0.0), b=(0.0, 0.0, 0.0), height=float("nan")))
    scene.doors.append(Door(id=1001, wall0_id=77, wall1_id=-1, position=(0.0, 0.0, 1.0), width=-1.0, height=2.0))
    messages = [e.message for e in L.validate(scene)]
    assert "make_wall 1: 'height' must be finite, got nan" in messages
    assert "id 1 is used already on line 2" in messages
    assert "make_door 1001: 'width' must be positive, got -1.0" in messages
    assert "door 1001: wall0_id=77 is no wall of this script" in messages


# ---------------------------------------------------------------------------------
# Odd input


def test_empty_and_comment_only_text():
    for text in ("", "\n", "   \n\t\n", "# a comment\n\n   # another\n", "\r\n\r\n"):
        scene = L.parse(text)
        assert len(scene) == 0 and L.format(scene) == ""
        assert L.parse(text, lenient=True) == (Scene(), [])


def test_comments_and_blank_lines_keep_line_numbers():
    text = "# header\n\n" + WALL1 + "\n   \n" + wall_line(height="x") + "\n"
    assert only_error(text).line == 5


def test_truncated_last_line():
    full = TWO_ROOMS.rstrip("\n")
    no_newline = L.parse(full)  # a last line without its newline is fine
    assert L.format(no_newline) == TWO_ROOMS
    cuts = {
        full[: full.rindex("height=1.2") + len("height=1")]: None,  # cut in a number: still valid
        full[: full.rindex("height=1.2") + len("height=")]: "'height' must be a number, got ''",
        full[: full.rindex("height=1.2") + len("hei")]: "field 'hei' is not key=value",
        full[: full.rindex(", height=1.2")]: "make_window is missing 'height'",
        full[: full.rindex("position_x=1.2") + 4]: "field 'posi' is not key=value",
        full[: full.rindex("make_window") + 6]: "unknown command 'make_w'",
    }
    for text, reason in cuts.items():
        scene, errors = L.parse(text, lenient=True)
        if reason is None:
            assert errors == [] and scene.windows[0].height == 1.0
            continue
        assert [(e.line, e.message) for e in errors] == [(10, reason)]
        assert len(scene.walls) == 8 and len(scene.doors) == 1  # the rest survives


def test_windows_line_endings_and_byte_order_mark():
    crlf = TWO_ROOMS.replace("\n", "\r\n")
    assert L.format(L.parse(crlf)) == TWO_ROOMS
    assert L.format(L.parse("\ufeff" + crlf)) == TWO_ROOMS
    assert L.format(L.parse(TWO_ROOMS.replace("\n", "\r"))) == TWO_ROOMS  # old Mac line ends
    bad = crlf.replace("height=1.2", "height=x")
    assert only_error(bad).line == 10
    assert "\r" not in only_error(bad).message


def test_line_numbers_follow_editors_not_unicode_line_breaks():
    # str.splitlines would split inside this line at the form feed and shift numbering.
    text = WALL1 + ", note=a\x0cb\n" + wall_line(height="x") + "\n"
    error = only_error(text)
    assert error.line == 2


def test_trailing_comma_is_tolerated():
    assert L.parse_line(WALL0 + ",") == L.parse_line(WALL0)
    assert L.parse_line(WALL0 + ", ") == L.parse_line(WALL0)
    assert L.format(L.parse(TWO_ROOMS.replace("\n", ",\n"))) == TWO_ROOMS


def test_enormous_script_parses_correctly():
    count = 100_000
    lines = [f"make_wall, id={i}, a_x={i * 0.5}, a_y=0.0, a_z=0.0, b_x={i * 0.5 + 0.25}, b_y=1e-05, b_z=0.0, "
             f"height=2.5, thickness=0.0" for i in range(count)]
    text = "\n".join(lines) + "\n"
    scene = L.parse(text)
    assert len(scene.walls) == count
    assert scene.walls[-1].id == count - 1 and scene.walls[-1].a[0] == (count - 1) * 0.5
    assert scene.walls[-1].line == count
    assert L.format(scene) == text
    # One bad line among them is found by its number.
    broken = text.replace(f"id={count - 7}, a_x=", f"id={count - 7}, a_x=x")
    scene, errors = L.parse(broken, lenient=True)
    assert [e.line for e in errors] == [count - 6] and len(scene.walls) == count - 1


def test_absurdly_long_line_gives_a_short_message():
    junk = "9" * 2_000_000
    error = only_error(WALL1 + "\n" + wall_line(a_x=junk + "x"))
    assert error.line == 2
    assert error.message.startswith("'a_x' must be a number, got '9999") and "2000001 characters" in error.message
    assert len(error.message) < 120
    # A long but valid line (a huge extra field) is read and written back whole.
    long_ok = WALL0 + ", blob=" + "z" * 1_000_000 + "\n"
    assert L.format(L.parse(long_ok)) == long_ok
    unknown = only_error("x" * 500_000)
    assert unknown.message.startswith("unknown command 'xxx") and len(unknown.message) < 120


def test_script_error_message_without_errors():
    assert str(ScriptError([])) == "invalid script"
    assert str(LineError(0, "no line")) == "no line"


# ---------------------------------------------------------------------------------
# A .txt is a script or a point cloud (XYZ): telling them apart


def test_a_script_looks_like_a_script():
    assert L.looks_like_script(TWO_ROOMS)
    assert L.looks_like_script("\ufeff# my flat\n\n" + TWO_ROOMS.replace("\n", "\r\n"))
    # Typos still make a script (its errors are what the user needs to see), as does
    # the first few kilobytes of a long one, cut in the middle of a line.
    assert L.looks_like_script(TWO_ROOMS.replace("make_window", "make_windw"))
    assert L.looks_like_script(TWO_ROOMS[: len(TWO_ROOMS) - 40])


def test_a_point_cloud_does_not(tmp_path):
    xyz = np.random.default_rng(0).uniform(-5, 5, (200, 6))
    for header, delimiter in (("", " "), ("x y z r g b", " "), ("X,Y,Z,R,G,B", ","), ("//X Y Z", "\t")):
        path = tmp_path / "scan.txt"
        np.savetxt(path, xyz, delimiter=delimiter, header=header, comments="", fmt="%.5g")
        assert not L.looks_like_script(path.read_text()), header
    assert not L.looks_like_script("1 2 3\n-4.5e-3 +5 nan\n")


@pytest.mark.parametrize("text", ["", "\n\n", "# just a comment\n", "hello world\n", "x y z\n"])
def test_text_with_no_command_is_no_script(text):
    assert not L.looks_like_script(text)


def test_a_script_with_rows_of_numbers_is_no_script():
    # A table of points that happens to start with a stray command line stays a cloud.
    assert not L.looks_like_script(TWO_ROOMS.splitlines()[0] + "\n0.1 0.2 0.3\n0.4 0.5 0.6\n")
