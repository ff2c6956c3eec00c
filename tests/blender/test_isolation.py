"""Blender's user folder is a throw-away one, whatever imports bpy first.

tests/conftest.py sets BLENDER_USER_RESOURCES before any test module can import bpy,
so `pytest tests/e2e tests/blender` works in either order. Checked here in this run,
and in a fresh pytest over a copy of the two conftest files with a test directory
that imports bpy at module level and is collected first.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import bpy
import pytest

TESTS = Path(__file__).resolve().parents[1]

IMPORTS_BPY_AT_ONCE = '''\
import os
import bpy

def test_blender_uses_the_throw_away_user_folder():
    folder = os.environ["BLENDER_USER_RESOURCES"]
    assert os.path.basename(folder).startswith("scenescript-blender-user-")
    assert bpy.utils.resource_path("USER") == folder
'''


def test_this_run_uses_a_throw_away_user_folder():
    folder = Path(os.environ["BLENDER_USER_RESOURCES"])
    assert folder.name.startswith("scenescript-blender-user-") and folder.is_dir()
    assert Path(bpy.utils.resource_path("USER")) == folder


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    """tests/conftest.py, tests/blender/conftest.py, and a tests/e2e whose conftest imports bpy."""
    root = tmp_path_factory.mktemp("tree")
    (root / "pytest.ini").write_text("[pytest]\n")
    for sub in ("e2e", "blender"):
        (root / "tests" / sub).mkdir(parents=True)
        (root / "tests" / sub / f"test_{sub}_isolated.py").write_text(IMPORTS_BPY_AT_ONCE)
    (root / "tests" / "e2e" / "conftest.py").write_text("import bpy  # noqa: F401 - as an end-to-end harness may\n")
    shutil.copy(TESTS / "conftest.py", root / "tests" / "conftest.py")
    shutil.copy(TESTS / "blender" / "conftest.py", root / "tests" / "blender" / "conftest.py")
    return root


@pytest.mark.parametrize("order", [("e2e", "blender"), ("blender", "e2e")])
def test_either_order_of_test_directories(tree, order):
    env = {k: v for k, v in os.environ.items() if k != "BLENDER_USER_RESOURCES"}  # as from a shell
    # The copied tree has no shared/ beside it; point it at this run's real samples.
    env["SCENESCRIPT_SAMPLES"] = os.environ.get("SCENESCRIPT_SAMPLES") or str(TESTS.parent.parent / "shared" / "samples" / "real")
    result = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                             *(f"tests/{d}" for d in order)],
                            cwd=tree, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert "2 passed" in result.stdout
