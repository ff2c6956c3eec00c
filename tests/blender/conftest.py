"""Real Blender for the Blender-layer tests: the built zip, installed like a user would.

Once per session the extension zip is built with tools/build_extension.py (the same
path as `make extension`), installed with `bpy.ops.extensions.package_install_files`
into a throw-away BLENDER_USER_RESOURCES (tests/conftest.py sets it), and enabled.
Tests then talk to the installed add-on (`bl_ext.user_default.scenescript`), never
to the source tree, so what is tested is what ships. If building or installing
fails, every test that needs the add-on fails with the reason: nothing is skipped.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

# tests/conftest.py has pointed BLENDER_USER_RESOURCES at a throw-away folder before
# anything could import bpy; without it, Blender would install into the user's own.
if not Path(os.environ.get("BLENDER_USER_RESOURCES", "")).name.startswith("scenescript-blender-user-"):
    raise RuntimeError("BLENDER_USER_RESOURCES is not isolated: run the tests through tests/conftest.py")

import bpy  # noqa: E402
import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
EXTENSION_MODULE = "bl_ext.user_default.scenescript"

# Two rooms side by side with a door through both walls between them (x = 3.5 and
# x = 3.7), and a window in the first room's north wall: the example, closed.
TWO_ROOMS = """\
make_wall, id=0, a_x=0.0, a_y=0.0, a_z=0.0, b_x=3.5, b_y=0.0, b_z=0.0, height=2.6, thickness=0.0
make_wall, id=1, a_x=3.5, a_y=0.0, a_z=0.0, b_x=3.5, b_y=4.0, b_z=0.0, height=2.6, thickness=0.0
make_wall, id=2, a_x=3.5, a_y=4.0, a_z=0.0, b_x=0.0, b_y=4.0, b_z=0.0, height=2.6, thickness=0.0
make_wall, id=3, a_x=0.0, a_y=4.0, a_z=0.0, b_x=0.0, b_y=0.0, b_z=0.0, height=2.6, thickness=0.0
make_wall, id=4, a_x=3.7, a_y=0.0, a_z=0.0, b_x=7.0, b_y=0.0, b_z=0.0, height=2.6, thickness=0.0
make_wall, id=5, a_x=7.0, a_y=0.0, a_z=0.0, b_x=7.0, b_y=4.0, b_z=0.0, height=2.6, thickness=0.0
make_wall, id=6, a_x=7.0, a_y=4.0, a_z=0.0, b_x=3.7, b_y=4.0, b_z=0.0, height=2.6, thickness=0.0
make_wall, id=7, a_x=3.7, a_y=4.0, a_z=0.0, b_x=3.7, b_y=0.0, b_z=0.0, height=2.6, thickness=0.0
make_door, id=1000, wall0_id=1, wall1_id=7, position_x=3.6, position_y=2.0, position_z=1.0, width=0.9, height=2.0
make_window, id=2000, wall0_id=2, wall1_id=-1, position_x=1.5, position_y=4.0, position_z=1.5, width=1.2, height=1.0
"""


def build_extension_zip(output_dir: Path) -> Path:
    """Run tools/build_extension.py as `make extension` does; returns the zip's path."""
    result = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "build_extension.py"),
         "--output-dir", str(output_dir), "--staging-dir", str(output_dir / "staging")],
        capture_output=True, text=True, cwd=ROOT)
    if result.returncode != 0:
        pytest.fail(f"building the extension failed: {result.stderr.strip()}", pytrace=False)
    return Path(result.stdout.strip().splitlines()[-1])


@pytest.fixture
def two_rooms() -> str:
    """TWO_ROOMS: two rooms, a door through both walls between them, a window."""
    return TWO_ROOMS


@pytest.fixture(scope="session")
def extension_zip(tmp_path_factory) -> Path:
    return build_extension_zip(tmp_path_factory.mktemp("extension"))


@pytest.fixture(scope="session")
def addon(extension_zip):
    """The installed, enabled add-on module (bl_ext.user_default.scenescript)."""
    result = bpy.ops.extensions.package_install_files(
        filepath=str(extension_zip), repo="user_default", enable_on_install=True)
    if result != {"FINISHED"}:
        pytest.fail(f"installing {extension_zip.name} returned {result}", pytrace=False)
    if EXTENSION_MODULE not in bpy.context.preferences.addons:
        pytest.fail(f"{EXTENSION_MODULE} was installed but is not enabled", pytrace=False)
    return importlib.import_module(EXTENSION_MODULE)


@pytest.fixture
def empty_scene(addon):
    """An empty scene for each test; the add-on stays installed and enabled."""
    bpy.ops.wm.read_homefile(use_empty=True)
    yield bpy.context.scene
    bpy.ops.wm.read_homefile(use_empty=True)


def build_from_text(text: str, *, name: str = "Room", thickness: float | None = None,
                    ceiling: bool | None = None) -> bpy.types.Collection:
    """Build `text` the way an artist does: a Text datablock, the scene settings, the
    Build operator. Returns the room's collection; fails the test if the build fails."""
    scene = bpy.context.scene
    datablock = bpy.data.texts.get(name) or bpy.data.texts.new(name)
    datablock.from_string(text)
    settings = scene.scenescript
    settings.text = datablock
    if thickness is not None:
        settings.thickness = thickness
    if ceiling is not None:
        settings.ceiling = ceiling
    with bpy.context.temp_override(scene=scene):
        result = bpy.ops.scenescript.build_room()
    assert result == {"FINISHED"}, f"scenescript.build_room returned {result}"
    return room_collection(name)


def room_collection(name: str) -> bpy.types.Collection:
    """The collection a build of the Text datablock `name` made."""
    for coll in bpy.data.collections:
        if coll.name == name or coll.scenescript_room.text_name == name:
            return coll
    raise AssertionError(f"no room collection for '{name}' among {[c.name for c in bpy.data.collections]}")


@pytest.fixture
def build_room(empty_scene):
    """`build_room(text, **settings)` → collection: build_from_text on a clean scene."""
    return build_from_text
