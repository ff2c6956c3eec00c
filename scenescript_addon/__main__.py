"""`python -m scenescript_addon build room.txt -o room.glb`: the add-on with the bpy module.

The same arguments and exit codes as `blender -c scenescript build …`: the add-on is
registered directly (not installed as an extension) and the command's own handler runs.
"""

import sys

import bpy  # noqa: F401 - Blender as a module; importing it starts Blender

from . import cli, register


def main() -> int:
    register()
    return cli.main(sys.argv[1:])


if __name__ == "__main__":
    sys.exit(main())
