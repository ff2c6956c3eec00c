"""Add-on preferences (Edit > Preferences > Add-ons > SceneScript).

`get(context)` also works when the add-on was registered directly (tests, the
command line), where Blender keeps no preferences for this package: defaults then.
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty
from bpy.types import AddonPreferences


class SCENESCRIPT_preferences(AddonPreferences):
    bl_idname = __package__

    show_cutters: BoolProperty(
        name="Show cutters", default=True,
        description="Show the cutters of doors and windows as wireframes in the viewport after a build")

    def draw(self, context):
        self.layout.prop(self, "show_cutters")


class _Defaults:
    show_cutters = True


def get(context=None):
    context = context or bpy.context
    addon = context.preferences.addons.get(__package__)
    return addon.preferences if addon is not None and addon.preferences is not None else _Defaults()


def register():
    bpy.utils.register_class(SCENESCRIPT_preferences)


def unregister():
    bpy.utils.unregister_class(SCENESCRIPT_preferences)
