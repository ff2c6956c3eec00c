"""The extension zip: built by tools/build_extension.py, valid for Blender, installable.

The session fixture `addon` has installed and enabled it (conftest.py); these tests
check the package itself and what enabling it registers.
"""

from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import addon_utils  # Blender's; importable once bpy is
import bpy
import pytest

ROOT = Path(__file__).resolve().parents[2]
EXTENSION_MODULE = "bl_ext.user_default.scenescript"

BLENDER_EXT = Path(bpy.utils.system_resource("SCRIPTS")) / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"

OPERATORS = ["build_room", "update_script", "new_script", "load_script", "save_script", "export_room"]


def manifest_in(zip_path: Path) -> dict:
    with zipfile.ZipFile(zip_path) as archive:
        return tomllib.loads(archive.read("blender_manifest.toml").decode())


def test_zip_passes_blenders_validation(extension_zip):
    result = subprocess.run([sys.executable, str(BLENDER_EXT), "validate", str(extension_zip)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_zip_holds_the_addon_and_the_runtime_wheel(extension_zip):
    with zipfile.ZipFile(extension_zip) as archive:
        names = set(archive.namelist())
    manifest = manifest_in(extension_zip)
    assert {"__init__.py", "blender_manifest.toml", "build.py", "export.py", "cli.py"} <= names
    assert not any("__pycache__" in n or n.endswith(".pyc") for n in names)
    wheels = manifest["wheels"]
    assert len(wheels) == 1 and wheels[0].endswith("-py3-none-any.whl")
    assert wheels[0].removeprefix("./") in names  # the manifest names the wheel that is there
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert Path(wheels[0]).name.startswith(f"scenescript_runtime-{pyproject['version']}-")


def test_manifest_declares_what_the_platform_asks(extension_zip):
    manifest = manifest_in(extension_zip)
    assert manifest["id"] == "scenescript" and manifest["type"] == "add-on"
    assert tuple(int(x) for x in manifest["blender_version_min"].split(".")) >= (4, 2, 0)
    assert manifest["license"] == ["SPDX:GPL-3.0-or-later"]
    assert set(manifest["permissions"]) == {"files"}
    reason = manifest["permissions"]["files"]
    assert 0 < len(reason) <= 64 and not reason.endswith(".")


def test_source_manifest_names_the_current_wheel():
    """The checked-in manifest agrees with pyproject too (the build rewrites it anyway)."""
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert manifest["wheels"] == [f"./wheels/scenescript_runtime-{version}-py3-none-any.whl"]


def test_installed_and_enabled(addon):
    assert addon.__name__ == EXTENSION_MODULE
    assert Path(addon.__file__).is_relative_to(Path(bpy.utils.user_resource("EXTENSIONS")))
    assert EXTENSION_MODULE in bpy.context.preferences.addons
    # The bundled wheel was installed where Blender keeps extension dependencies.
    site = Path(bpy.utils.user_resource("EXTENSIONS")) / ".local"
    assert list(site.glob("lib/python*/site-packages/model_runtime/language.py"))


def test_operators_and_settings_registered(addon):
    for name in OPERATORS:
        assert hasattr(bpy.types, f"SCENESCRIPT_OT_{name}"), name
        assert getattr(bpy.ops.scenescript, name).idname() == f"SCENESCRIPT_OT_{name}"
    assert hasattr(bpy.types.Scene, "scenescript")
    assert hasattr(bpy.types.Object, "scenescript")
    assert hasattr(bpy.types.Collection, "scenescript_room")


def test_disable_and_enable_again(addon):
    """Unregistering removes everything it registered; enabling again restores it."""
    try:
        addon_utils.disable(EXTENSION_MODULE, default_set=True)
        assert EXTENSION_MODULE not in bpy.context.preferences.addons
        assert not hasattr(bpy.types, "SCENESCRIPT_OT_export_room")
        assert not hasattr(bpy.types.Scene, "scenescript")
    finally:
        addon_utils.enable(EXTENSION_MODULE, default_set=True)
    assert EXTENSION_MODULE in bpy.context.preferences.addons
    assert hasattr(bpy.types, "SCENESCRIPT_OT_export_room")


def test_build_tool_fails_in_one_line_on_a_bad_manifest(tmp_path, monkeypatch):
    """tools/build_extension.py: a manifest without its wheels line stops the build."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("build_extension", ROOT / "tools" / "build_extension.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    fake_root = tmp_path / "root"
    fake_root.mkdir()
    (fake_root / "blender_manifest.toml").write_text('schema_version = "1.0.0"\nid = "scenescript"\n')
    monkeypatch.setattr(tool, "ROOT", fake_root)
    with pytest.raises(tool.BuildError, match="wheels"):
        tool.write_manifest(tmp_path / "out.toml", tmp_path / "x.whl")


def test_headless_command_registered(addon, capsys):
    """`blender -c scenescript …` finds the handler: enabling registered the command."""
    assert addon.cli._cli_handle is not None
    assert addon.cli.main(["build", "--help"]) == 0
