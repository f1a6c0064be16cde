# SPDX-License-Identifier: GPL-3.0-or-later
"""The one place ``mathutils`` is imported.

Inside Blender ``mathutils`` is always importable. Outside Blender it ships with the
``bpy`` wheel and becomes importable only after ``import bpy``; we import bpy solely for
that side effect and never use its data API here.
"""

try:
    import mathutils  # noqa: F401
except ImportError:  # pragma: no cover - depends on the environment
    import bpy  # noqa: F401  (side effect: makes mathutils importable)
    import mathutils  # noqa: F401

from mathutils import Vector  # noqa: E402,F401
from mathutils import bvhtree, geometry, kdtree  # noqa: E402,F401

__all__ = ["mathutils", "Vector", "bvhtree", "geometry", "kdtree"]
