"""Build the installable extension zip, with the runtime bundled as a wheel.

    .venv/bin/python tools/build_extension.py [--output-dir dist]

1. builds the `scenescript-runtime` wheel (pure Python, py3-none-any) from a clean copy
   of the sources, offline (no build isolation: the venv's setuptools and wheel build it);
2. stages the add-on (scenescript_addon/ becomes the extension's root), the manifest
   and wheels/ under build/extension/; the manifest's `wheels = [...]` line is written
   with the wheel just built, so its name can never drift from pyproject's version;
3. runs Blender's own extension tool (shipped inside the bpy package) to build the zip
   and then to validate it.

Prints the zip's path. On failure: exit status 1 and one line on stderr.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STAGING = ROOT / "build" / "extension"
DIST = ROOT / "dist"

# What a wheel build needs from the source tree (a copy, so that setuptools' build/
# and egg-info never land in the checkout and no stale file slips into the wheel).
RUNTIME_SOURCES = ("pyproject.toml", "README.md", "LICENSE", "model_runtime")


class BuildError(Exception):
    """A step failed; the message is the one line the user sees."""


def blender_ext_tool() -> Path:
    """blender_ext.py from the bpy package: Blender's own `extension build/validate`."""
    import bpy  # only to locate Blender's scripts folder

    tool = Path(bpy.utils.system_resource("SCRIPTS")) / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    if not tool.is_file():
        raise BuildError(f"Blender's extension tool is missing: {tool}")
    return tool


def _run(command: list, what: str) -> str:
    result = subprocess.run([str(c) for c in command], capture_output=True, text=True)
    if result.returncode != 0:
        lines = [line for line in (result.stderr + result.stdout).splitlines() if line.strip()]
        # The last meaningful line of the tool says why; keep the report to one line.
        reason = lines[-1].strip() if lines else f"exit status {result.returncode}"
        raise BuildError(f"{what} failed: {reason}")
    return result.stdout


def check_wheel_backend() -> None:
    """Offline builds use the venv's setuptools; before 70.1 it needs `wheel` beside it."""
    import importlib.util

    import setuptools

    version = tuple(int(part) for part in setuptools.__version__.split(".")[:2] if part.isdigit())
    if version < (70, 1) and importlib.util.find_spec("wheel") is None:
        raise BuildError(f"setuptools {setuptools.__version__} needs the 'wheel' package to build the "
                         "runtime wheel (pip install wheel, or make setup)")


def build_runtime_wheel(wheel_dir: Path) -> Path:
    check_wheel_backend()
    wheel_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="scenescript-wheel-") as tmp:
        source = Path(tmp) / "src"
        source.mkdir()
        for name in RUNTIME_SOURCES:
            path = ROOT / name
            if path.is_dir():
                shutil.copytree(path, source / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
            elif path.is_file():
                shutil.copy2(path, source / name)
        _run([sys.executable, "-m", "pip", "wheel", str(source), "--no-deps", "--no-build-isolation",
              "--no-index", "--quiet", "-w", str(wheel_dir)], "building the runtime wheel")
    wheels = sorted(wheel_dir.glob("scenescript_runtime-*-py3-none-any.whl"))
    if len(wheels) != 1:
        raise BuildError(f"expected one pure-Python runtime wheel in {wheel_dir}, found {len(wheels)}")
    return wheels[0]


def write_manifest(target: Path, wheel: Path) -> None:
    text = (ROOT / "blender_manifest.toml").read_text(encoding="utf-8")
    line = f'wheels = ["./wheels/{wheel.name}"]'
    text, count = re.subn(r"(?m)^wheels\s*=.*$", line, text)
    if count != 1:
        raise BuildError("blender_manifest.toml must have exactly one `wheels = [...]` line")
    target.write_text(text, encoding="utf-8")


def stage(staging: Path) -> Path:
    """build/extension/: the add-on's files at the root, the manifest, wheels/."""
    if staging.exists():
        shutil.rmtree(staging)
    shutil.copytree(ROOT / "scenescript_addon", staging,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    wheel = build_runtime_wheel(staging / "wheels")
    write_manifest(staging / "blender_manifest.toml", wheel)
    return wheel


def build(output_dir: Path = DIST, staging: Path = STAGING) -> Path:
    """Stage, build and validate; returns the zip's path. Raises BuildError."""
    tool = blender_ext_tool()
    stage(staging)
    output_dir.mkdir(parents=True, exist_ok=True)
    manifest = staging / "blender_manifest.toml"
    ext_id = re.search(r'(?m)^id\s*=\s*"([^"]+)"', manifest.read_text()).group(1)
    version = re.search(r'(?m)^version\s*=\s*"([^"]+)"', manifest.read_text()).group(1)
    zip_path = output_dir / f"{ext_id}-{version}.zip"
    if zip_path.exists():
        zip_path.unlink()  # a stale zip must not pass for a fresh one
    _run([sys.executable, tool, "build", "--source-dir", staging, "--output-filepath", zip_path],
         "blender_ext build")
    if not zip_path.is_file():
        raise BuildError(f"blender_ext build wrote no {zip_path}")
    _run([sys.executable, tool, "validate", zip_path], "blender_ext validate")
    return zip_path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output-dir", type=Path, default=DIST, help="where the zip goes (default: dist/)")
    parser.add_argument("--staging-dir", type=Path, default=STAGING,
                        help="where the package is assembled (default: build/extension/)")
    args = parser.parse_args(argv)
    try:
        zip_path = build(args.output_dir.resolve(), args.staging_dir.resolve())
    except (BuildError, OSError) as exc:
        print(f"build_extension: {exc}", file=sys.stderr)
        return 1
    print(zip_path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
