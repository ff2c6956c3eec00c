"""The scene language of Aria Synthetic Environments: entities, parse and format.

One command per line, fields separated by ", ", each `key=value`, z up, metres:

    make_wall, id=0, a_x=-2.0, a_y=4.0, a_z=0.0, b_x=3.5, b_y=4.0, b_z=0.0, height=2.8, thickness=0.0
    make_door, id=1000, wall0_id=1, wall1_id=5, position_x=3.58, position_y=2.2, position_z=1.0, width=0.9, height=2.0
    make_window, id=2000, wall0_id=0, wall1_id=-1, position_x=1.2, position_y=4.0, position_z=1.5, width=1.4, height=1.2
    make_bbox, id=3000, class=sofa, position_x=..., position_y=..., position_z=..., angle_z=..., scale_x=..., scale_y=..., scale_z=...

Fields the dataset does not define (our `confidence=0.93`, say) are kept as text in
`extra` and written back after the known ones, so our files stay readable by plain
dataset readers and theirs by us.

`format(parse(text)) == text` for canonical text: floats are written with Python's
shortest round-tripping repr, so every float survives a round trip bit for bit.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Iterable, Union

Vec3 = tuple[float, float, float]

# The dataset's id ranges: walls 0…, doors 1000…, windows 2000…, boxes 3000….
DOOR_ID_BASE = 1000
WINDOW_ID_BASE = 2000
BBOX_ID_BASE = 3000


@dataclass
class Wall:
    id: int
    a: Vec3
    b: Vec3
    height: float
    thickness: float = 0.0  # legacy field, always 0 in the dataset
    extra: dict[str, str] = field(default_factory=dict)
    line: int = field(default=0, compare=False)  # 1-based source line, 0 when made in code

    command = "make_wall"


@dataclass
class Opening:
    """A door or a window: a vertical rectangle centred at `position` in its wall's plane."""

    id: int
    wall0_id: int
    wall1_id: int  # -1 when the opening pierces one wall only
    position: Vec3
    width: float
    height: float
    extra: dict[str, str] = field(default_factory=dict)
    line: int = field(default=0, compare=False)

    command = ""  # set by the subclasses

    @property
    def wall_ids(self) -> list[int]:
        return [i for i in (self.wall0_id, self.wall1_id) if i >= 0]


@dataclass
class Door(Opening):
    command = "make_door"


@dataclass
class Window(Opening):
    command = "make_window"


@dataclass
class BBox:
    """SceneScript's object command: an oriented box around a piece of furniture."""

    id: int
    cls: str
    position: Vec3
    angle_z: float
    scale: Vec3
    extra: dict[str, str] = field(default_factory=dict)
    line: int = field(default=0, compare=False)

    command = "make_bbox"


Entity = Union[Wall, Door, Window, BBox]


@dataclass
class Scene:
    """Everything one script says, in file order within each class."""

    walls: list[Wall] = field(default_factory=list)
    doors: list[Door] = field(default_factory=list)
    windows: list[Window] = field(default_factory=list)
    bboxes: list[BBox] = field(default_factory=list)

    @property
    def openings(self) -> list[Opening]:
        return [*self.doors, *self.windows]

    @property
    def entities(self) -> list[Entity]:
        return [*self.walls, *self.doors, *self.windows, *self.bboxes]

    def wall_by_id(self) -> dict[int, Wall]:
        return {w.id: w for w in self.walls}

    def __len__(self) -> int:
        return len(self.walls) + len(self.doors) + len(self.windows) + len(self.bboxes)

    @classmethod
    def from_entities(cls, entities: Iterable[Entity]) -> "Scene":
        scene = cls()
        for e in entities:
            {Wall: scene.walls, Door: scene.doors, Window: scene.windows, BBox: scene.bboxes}[type(e)].append(e)
        return scene


# ---------------------------------------------------------------------------------
# Errors


@dataclass(frozen=True)
class LineError:
    line: int  # 1-based; 0 when the problem is not tied to one line
    message: str

    def __str__(self) -> str:
        return f"line {self.line}: {self.message}" if self.line else self.message


class ScriptError(ValueError):
    """One or more bad lines. `errors` lists them all; the message names the first."""

    def __init__(self, errors: list[LineError]):
        self.errors = list(errors)
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        super().__init__(f"{errors[0]}{more}" if errors else "invalid script")


# ---------------------------------------------------------------------------------
# The schema: for each command, its keys in canonical order and how to read them.

_INT, _FLOAT, _STR = "int", "float", "str"

SCHEMA: dict[str, list[tuple[str, str]]] = {
    "make_wall": [("id", _INT), ("a_x", _FLOAT), ("a_y", _FLOAT), ("a_z", _FLOAT),
                  ("b_x", _FLOAT), ("b_y", _FLOAT), ("b_z", _FLOAT),
                  ("height", _FLOAT), ("thickness", _FLOAT)],
    "make_door": [("id", _INT), ("wall0_id", _INT), ("wall1_id", _INT),
                  ("position_x", _FLOAT), ("position_y", _FLOAT), ("position_z", _FLOAT),
                  ("width", _FLOAT), ("height", _FLOAT)],
    "make_bbox": [("id", _INT), ("class", _STR),
                  ("position_x", _FLOAT), ("position_y", _FLOAT), ("position_z", _FLOAT),
                  ("angle_z", _FLOAT), ("scale_x", _FLOAT), ("scale_y", _FLOAT), ("scale_z", _FLOAT)],
}
SCHEMA["make_window"] = SCHEMA["make_door"]

# Keys a reader may leave out; everything else is required.
_OPTIONAL_DEFAULTS = {("make_wall", "thickness"): 0.0}
# Sizes that must be strictly positive.
_POSITIVE = {"height", "width", "scale_x", "scale_y", "scale_z"}
# Values that may be zero but not negative.
_NON_NEGATIVE = {"id", "thickness"}
# Shorter than this (in the plane) a wall has no direction and builds no slab.
MIN_WALL_LENGTH = 1e-6  # m


def _shown(text: str, limit: int = 40) -> str:
    """A value as an error message quotes it: an absurdly long one is cut, so the message stays one short line."""
    return text if len(text) <= limit else text[:limit] + f"… ({len(text)} characters)"


def _read_value(kind: str, key: str, text: str):
    if kind == _STR:
        if not text:
            raise ValueError(f"'{key}' is empty")
        return text
    if kind == _INT:
        try:
            value = int(text)
        except ValueError:
            # Some writers put ids as 3.0; accept an exact integer in float form.
            try:
                number = float(text)
            except ValueError:
                raise ValueError(f"'{key}' must be an integer, got '{_shown(text)}'") from None
            if not number.is_integer():
                raise ValueError(f"'{key}' must be an integer, got '{_shown(text)}'")
            value = int(number)
        if key in _NON_NEGATIVE and value < 0:
            raise ValueError(f"'{key}' must not be negative, got {value}")
        return value
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"'{key}' must be a number, got '{_shown(text)}'") from None
    if not math.isfinite(value):
        raise ValueError(f"'{key}' must be finite, got '{_shown(text)}'")
    if key in _POSITIVE and value <= 0:
        raise ValueError(f"'{key}' must be positive, got {_shown(text)}")
    if key in _NON_NEGATIVE and value < 0:
        raise ValueError(f"'{key}' must not be negative, got {_shown(text)}")
    return value


def entity_problem(entity: Entity) -> str | None:
    """What is wrong with one entity on its own (None when nothing): the checks that
    `parse_line` makes on text, for entities made in code (read back from Blender, say)."""
    if isinstance(entity, Wall):
        numbers = {"a_x": entity.a[0], "a_y": entity.a[1], "a_z": entity.a[2], "b_x": entity.b[0],
                   "b_y": entity.b[1], "b_z": entity.b[2], "height": entity.height, "thickness": entity.thickness}
    elif isinstance(entity, BBox):
        numbers = {"position_x": entity.position[0], "position_y": entity.position[1],
                   "position_z": entity.position[2], "angle_z": entity.angle_z,
                   "scale_x": entity.scale[0], "scale_y": entity.scale[1], "scale_z": entity.scale[2]}
    else:
        numbers = {"position_x": entity.position[0], "position_y": entity.position[1],
                   "position_z": entity.position[2], "width": entity.width, "height": entity.height}
    if entity.id < 0:
        return f"'id' must not be negative, got {entity.id}"
    for key, value in numbers.items():
        if not math.isfinite(value):
            return f"'{key}' must be finite, got {value}"
        if key in _POSITIVE and value <= 0:
            return f"'{key}' must be positive, got {value}"
        if key in _NON_NEGATIVE and value < 0:
            return f"'{key}' must not be negative, got {value}"
    if isinstance(entity, Wall) and _wall_length(entity) < MIN_WALL_LENGTH:
        return _ZERO_LENGTH
    return None


_ZERO_LENGTH = "wall has zero length: a and b are the same point"


def _wall_length(wall: Wall) -> float:
    return math.hypot(wall.b[0] - wall.a[0], wall.b[1] - wall.a[1])


def parse_line(text: str, line: int = 0) -> Entity | None:
    """One line → one entity; None for a blank line or a `#` comment. Raises ValueError."""
    stripped = text.strip()
    if not stripped or stripped.startswith("#"):
        return None
    command, *fields = [part.strip() for part in stripped.split(",")]
    if command not in SCHEMA:
        raise ValueError(f"unknown command '{_shown(command)}'")
    if fields and not fields[-1]:
        fields.pop()  # tolerate one trailing comma
    values: dict[str, str] = {}
    for item in fields:
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not item:
            raise ValueError("empty field between two commas")
        if not sep or not key:
            raise ValueError(f"field '{_shown(item)}' is not key=value")
        if key in values:
            raise ValueError(f"duplicate key '{_shown(key)}'")
        values[key] = value

    known: dict[str, object] = {}
    for key, kind in SCHEMA[command]:
        if key not in values:
            if (command, key) in _OPTIONAL_DEFAULTS:
                known[key] = _OPTIONAL_DEFAULTS[(command, key)]
                continue
            raise ValueError(f"{command} is missing '{key}'")
        known[key] = _read_value(kind, key, values.pop(key))
    extra = values  # what is left, in file order

    entity = _build(command, known, extra, line)
    # Each value passed its own check above; what is left is a wall of no length.
    if isinstance(entity, Wall) and _wall_length(entity) < MIN_WALL_LENGTH:
        raise ValueError(f"{command} {entity.id}: {_ZERO_LENGTH}")
    return entity


def _build(command: str, known: dict[str, object], extra: dict[str, str], line: int) -> Entity:
    if command == "make_wall":
        return Wall(id=known["id"], a=(known["a_x"], known["a_y"], known["a_z"]),
                    b=(known["b_x"], known["b_y"], known["b_z"]), height=known["height"],
                    thickness=known["thickness"], extra=extra, line=line)
    if command == "make_bbox":
        return BBox(id=known["id"], cls=known["class"],
                    position=(known["position_x"], known["position_y"], known["position_z"]),
                    angle_z=known["angle_z"], scale=(known["scale_x"], known["scale_y"], known["scale_z"]),
                    extra=extra, line=line)
    cls = Door if command == "make_door" else Window
    return cls(id=known["id"], wall0_id=known["wall0_id"], wall1_id=known["wall1_id"],
               position=(known["position_x"], known["position_y"], known["position_z"]),
               width=known["width"], height=known["height"], extra=extra, line=line)


# Line breaks as editors count lines (str.splitlines also breaks at \x0c, \x1c, \u2028
# and more, which would shift every line number after one of them).
_LINE_BREAK = re.compile(r"\r\n|\r|\n")


def parse(text: str, *, lenient: bool = False, check: bool = True) -> Scene | tuple[Scene, list[LineError]]:
    """Parse a whole script.

    Strict (default): returns the Scene, or raises ScriptError listing every bad line.
    Lenient: returns (scene of the good lines, list of errors) and never raises; a
    line that fails a check against the others (an opening on a missing wall, say)
    is reported and left out.
    `check=False` skips the checks between lines (openings against their walls).
    """
    entities: list[Entity] = []
    errors: list[LineError] = []
    seen_ids: dict[int, int] = {}
    if text.startswith("\ufeff"):
        text = text[1:]  # the byte-order mark some Windows editors put first
    for number, raw in enumerate(_LINE_BREAK.split(text), start=1):
        try:
            entity = parse_line(raw, number)
        except ValueError as exc:
            errors.append(LineError(number, str(exc)))
            continue
        if entity is None:
            continue
        if entity.id in seen_ids:
            errors.append(LineError(number, f"id {entity.id} is used already on line {seen_ids[entity.id]}"))
            continue
        seen_ids[entity.id] = number
        entities.append(entity)
    scene = Scene.from_entities(entities)
    if check:
        from . import geometry  # geometry builds on the entities defined here

        # Each entity passed its own checks and duplicate ids were left out above;
        # what remains is between lines: the openings against their walls.
        problems = geometry.check_openings(scene)
        errors.extend(problems)
        bad_lines = {p.line for p in problems}
        if lenient and bad_lines:
            scene = Scene.from_entities(e for e in entities if e.line not in bad_lines)
    errors.sort(key=lambda e: e.line)
    if lenient:
        return scene, errors
    if errors:
        raise ScriptError(errors)
    return scene


def validate(scene: Scene) -> list[LineError]:
    """Checks between lines: ids used once, openings on walls that exist, on their
    wall, not overlapping; and, for entities made in code, each entity's own values
    (text that `parse` read has passed those already)."""
    from . import geometry  # geometry builds on the entities defined here

    errors: list[LineError] = []
    first_use: dict[int, Entity] = {}
    for entity in scene.entities:
        problem = entity_problem(entity)
        if problem:
            errors.append(LineError(entity.line, f"{entity.command} {entity.id}: {problem}"))
        if entity.id in first_use:
            where = f" on line {first_use[entity.id].line}" if first_use[entity.id].line else ""
            errors.append(LineError(entity.line, f"id {entity.id} is used already{where}"))
        else:
            first_use[entity.id] = entity
    return errors + geometry.check_openings(scene)


# ---------------------------------------------------------------------------------
# Writing


def _fmt(value) -> str:
    if isinstance(value, float):
        return repr(value)
    return str(value)


def entity_fields(entity: Entity) -> list[tuple[str, object]]:
    """The entity's fields in canonical order, extras last."""
    if isinstance(entity, Wall):
        known = [("id", entity.id), ("a_x", entity.a[0]), ("a_y", entity.a[1]), ("a_z", entity.a[2]),
                 ("b_x", entity.b[0]), ("b_y", entity.b[1]), ("b_z", entity.b[2]),
                 ("height", entity.height), ("thickness", entity.thickness)]
    elif isinstance(entity, BBox):
        known = [("id", entity.id), ("class", entity.cls),
                 ("position_x", entity.position[0]), ("position_y", entity.position[1]),
                 ("position_z", entity.position[2]), ("angle_z", entity.angle_z),
                 ("scale_x", entity.scale[0]), ("scale_y", entity.scale[1]), ("scale_z", entity.scale[2])]
    else:
        known = [("id", entity.id), ("wall0_id", entity.wall0_id), ("wall1_id", entity.wall1_id),
                 ("position_x", entity.position[0]), ("position_y", entity.position[1]),
                 ("position_z", entity.position[2]), ("width", entity.width), ("height", entity.height)]
    kinds = dict(SCHEMA[entity.command])
    # numpy scalars and ids held as 3.0 are written as the dataset writes them
    known = [(k, float(v) if kinds[k] == _FLOAT else int(v) if kinds[k] == _INT else v) for k, v in known]
    return known + list(entity.extra.items())


def _writable(key: str, value: str) -> bool:
    """True if `key=value` reads back as itself: no comma or line break, a key without '='."""
    text = key + value
    return bool(key) and "=" not in key and "," not in text and not any(c in text for c in "\r\n") \
        and key == key.strip() and value == value.strip()


def format_line(entity: Entity) -> str:
    """One entity → one line. Raises ValueError for a field that could not be read back."""
    fields = entity_fields(entity)
    for key, value in fields:
        if isinstance(value, str) and not _writable(key, value):
            raise ValueError(f"{entity.command} {entity.id}: field {key!r}={value!r} cannot be written "
                             "(no commas, line breaks or surrounding spaces)")
    return ", ".join([entity.command, *(f"{k}={_fmt(v)}" for k, v in fields)])


def format(scene: Scene | Iterable[Entity]) -> str:  # noqa: A001 - the natural name, like json's dumps
    """Scene → script text: walls, doors, windows, boxes, one per line, newline-terminated."""
    entities = scene.entities if isinstance(scene, Scene) else list(scene)
    return "".join(format_line(e) + "\n" for e in entities)


def to_dict(entity: Entity) -> dict:
    """A JSON-ready dict of one entity (the exporters write a list of these)."""
    return {"command": entity.command, **dict(entity_fields(entity))}


# ---------------------------------------------------------------------------------
# Telling a script from a table of numbers

_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|[-+]?(nan|inf)", re.IGNORECASE)
_ROW_SEPARATORS = re.compile(r"[\s,;]+")


def looks_like_script(text: str) -> bool:
    """True if `text` reads as a scene script rather than a point cloud saved as text.

    `.txt` is both: an XYZ cloud (one point per line, numbers only) and our script
    (`make_*` commands). A script has at least one line whose command is `make_…` —
    a known command or a misspelt one, so that a script with typos still opens as a
    script and shows its errors — and no row of numbers only. Headers, comments and
    blank lines decide nothing. Give it the file's first few kilobytes: the answer
    does not need the rest.
    """
    saw_command = False
    for raw in _LINE_BREAK.split(text):
        line = raw.strip()
        if not line or line.startswith(("#", "//")):
            continue
        fields = [f for f in _ROW_SEPARATORS.split(line) if f]
        if fields[0].startswith("make_"):
            saw_command = True
        elif all(_NUMBER.fullmatch(f) for f in fields):
            return False  # a row of a table of points
    return saw_command
