"""Set-up for every test run, before any test module or conftest can import bpy.

Blender reads BLENDER_USER_RESOURCES once, when bpy is first imported: it must point
at a throw-away folder by then, so that the user's own Blender configuration is
neither read nor touched. This file is the first conftest pytest loads for anything
under tests/, so `pytest tests/e2e tests/blender` works in either order, whichever
directory imports bpy first (tests/blender/conftest.py only uses the folder).
"""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile

if "bpy" in sys.modules:
    raise RuntimeError("bpy was imported before tests/conftest.py could isolate BLENDER_USER_RESOURCES")

USER_RESOURCES = tempfile.mkdtemp(prefix="scenescript-blender-user-")
os.environ["BLENDER_USER_RESOURCES"] = USER_RESOURCES
atexit.register(shutil.rmtree, USER_RESOURCES, ignore_errors=True)

# The real scans live in shared/ beside the repository (SCENESCRIPT_SAMPLES overrides).
# Their tests skip on a machine without them, but CI always has them: there a missing
# folder is a broken set-up, not a reason to skip.
_SAMPLES = os.environ.get("SCENESCRIPT_SAMPLES") or os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "samples", "real")
if os.environ.get("CI") and not os.path.isdir(_SAMPLES):
    raise RuntimeError(f"CI: the real sample scans are missing ({os.path.normpath(_SAMPLES)})")
