# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender-free core of Discontinuity Mesh.

Geometry is world-space float64 numpy arrays and plain dataclasses. Nothing here may
touch Blender data (``bpy.data``, ``bpy.types``, ``bpy.ops``, ``bpy.context``); the only
Blender library allowed is ``mathutils``, imported in one place: ``core/_mathutils.py``.
Imports inside the package are relative, so it works both as top-level ``core`` (tests,
``python -m core.flatland``) and vendored inside the installed extension.
"""
