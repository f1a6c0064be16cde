# SPDX-License-Identifier: GPL-3.0-or-later
"""Discontinuity Mesh: exact soft shadows from an area light (Blender extension entry point).

Blender requires this file beside ``blender_manifest.toml``. It only registers the
Blender-facing layer in ``addon/``; all geometry lives in the Blender-free ``core/``.
"""

from . import addon


def register():
    addon.register()


def unregister():
    addon.unregister()
