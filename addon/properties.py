# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender properties the add-on adds: a per-object occluder opt-out and the disk
polygonisation setting."""

import bpy
from bpy.props import BoolProperty, IntProperty

#: Default number of sides of the regular polygon standing in for DISK/ELLIPSE lights.
DEFAULT_DISK_SEGMENTS = 32


def is_excluded(obj) -> bool:
    """True when the user excluded ``obj`` from the occluders."""
    return bool(getattr(obj, "dm_exclude_occluder", False))


def register():
    bpy.types.Object.dm_exclude_occluder = BoolProperty(
        name="Exclude from Occluders",
        description="Discontinuity Mesh: this object casts no shadow (it may still receive light)",
        default=False,
    )
    bpy.types.Scene.dm_disk_segments = IntProperty(
        name="Disk Segments",
        description=(
            "Disk and ellipse area lights are replaced by a regular polygon of this many sides "
            "with the same area"
        ),
        default=DEFAULT_DISK_SEGMENTS,
        min=3,
        max=4096,
    )


def unregister():
    for owner, name in ((bpy.types.Scene, "dm_disk_segments"), (bpy.types.Object, "dm_exclude_occluder")):
        if hasattr(owner, name):
            delattr(owner, name)
