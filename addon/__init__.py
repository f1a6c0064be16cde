# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender-facing layer: read Blender data -> call ``core`` -> write results -> report.

Holds no geometry algorithms. :func:`register` / :func:`unregister` are called from the
extension's top-level ``__init__.py``.
"""

import bpy

from . import operators, panels, properties

classes = operators.classes + panels.classes


def register():
    properties.register()
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
    properties.unregister()
