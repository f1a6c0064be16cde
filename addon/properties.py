# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender properties the add-on adds: a per-object occluder opt-out, the disk
polygonisation setting, the optional in-cell refinement target and the shading method."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty

#: Default number of sides of the regular polygon standing in for DISK/ELLIPSE lights.
DEFAULT_DISK_SEGMENTS = 32

#: The in-cell refinement target (core/refine.py), shared by the scene setting and the operator.
REFINE_ERROR = dict(
    name="Refine Error",
    description=(
        "Also refine inside the shadow cells until linear interpolation is within this fraction "
        "of the brightest value (0 = off: vertices only on discontinuity curves)"
    ),
    default=0.0,
    min=0.0,
    max=1.0,
    precision=4,
    step=0.1,
)


#: How output corners are shaded (addon/job.py), shared by the scene setting and the operator.
SHADING = dict(
    name="Shading",
    description="How the output corners are shaded (the same values either way)",
    items=[
        ("EVALUATE", "Per Vertex", "The exact evaluator at every output corner (default; usually faster)"),
        ("PROPAGATE", "Propagated",
         "Backprojections propagated from cell to cell (Ghali & Stewart 1996, sections 2.2 and 4); "
         "corners where a check fails are evaluated exactly"),
    ],
    default="EVALUATE",
)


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
    bpy.types.Scene.dm_refine_error = FloatProperty(**REFINE_ERROR)
    bpy.types.Scene.dm_shading = EnumProperty(**SHADING)


def unregister():
    for owner, name in ((bpy.types.Scene, "dm_disk_segments"), (bpy.types.Scene, "dm_refine_error"),
                        (bpy.types.Scene, "dm_shading"),
                        (bpy.types.Object, "dm_exclude_occluder")):
        if hasattr(owner, name):
            delattr(owner, name)
