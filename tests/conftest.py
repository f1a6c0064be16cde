# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared test helpers.

* :func:`load_package` imports the repository root as the package ``discontinuity_mesh``
  (how Blender sees the extension, so the add-on's relative imports work); the
  ``dm`` fixture returns it with the add-on registered.
* ``empty_scene`` resets bpy to an empty factory scene.
* :func:`add_area_light`, :func:`add_mesh`, :func:`add_plane` build scenes with bpy.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = "discontinuity_mesh"


def load_package():
    """Import the repo root as package ``discontinuity_mesh`` (idempotent)."""
    if PACKAGE in sys.modules:
        return sys.modules[PACKAGE]
    spec = importlib.util.spec_from_file_location(
        PACKAGE, os.path.join(ROOT, "__init__.py"), submodule_search_locations=[ROOT]
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[PACKAGE]
        raise
    return module


def _registered() -> bool:
    import bpy

    return hasattr(bpy.types, "OBJECT_OT_discontinuity_mesh")


@pytest.fixture
def dm():
    """The package, registered in bpy (properties, operator, panels)."""
    pkg = load_package()
    if not _registered():
        pkg.register()
    return pkg


@pytest.fixture
def empty_scene(dm):
    """A fresh, empty factory scene (the add-on stays registered)."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    if not _registered():  # factory settings may unregister add-ons
        dm.register()
    return bpy.context.scene


def add_area_light(name="Light", *, location=(0, 0, 2), rotation=(0, 0, 0), scale=(1, 1, 1), shape="SQUARE",
                   size=1.0, size_y=None, energy=100.0, color=(1, 1, 1), exposure=0.0, normalize=True,
                   spread=None, light_type="AREA"):
    """An area light object linked to the scene collection (emits along its local -Z)."""
    import bpy

    data = bpy.data.lights.new(name, light_type)
    if light_type == "AREA":
        data.shape = shape
        data.size = size
        if size_y is not None:
            data.size_y = size_y
        data.normalize = normalize
        if spread is not None:
            data.spread = spread
    data.energy = energy
    data.color = color
    data.exposure = exposure
    obj = bpy.data.objects.new(name, data)
    obj.location, obj.rotation_euler, obj.scale = location, rotation, scale
    bpy.context.scene.collection.objects.link(obj)
    return obj


def add_mesh(name, vertices, faces, *, location=(0, 0, 0), rotation=(0, 0, 0), scale=(1, 1, 1), smooth=False,
             collection=None):
    import bpy

    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(map(float, v)) for v in vertices], [], [tuple(f) for f in faces])
    me.update()
    if smooth:
        me.shade_smooth()
    obj = bpy.data.objects.new(name, me)
    obj.location, obj.rotation_euler, obj.scale = location, rotation, scale
    (collection or bpy.context.scene.collection).objects.link(obj)
    return obj


def add_plane(name="Floor", half=1.0, z=0.0, **kw):
    """A square quad in the plane z (local), facing +Z."""
    h = half
    return add_mesh(name, [(-h, -h, z), (h, -h, z), (h, h, z), (-h, h, z)], [(0, 1, 2, 3)], **kw)


def add_box(name="Box", lo=(-0.25, -0.25, 0.0), hi=(0.25, 0.25, 0.5), **kw):
    """An axis-aligned box with outward-facing quads."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    v = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0), (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    f = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    return add_mesh(name, v, f, **kw)


def select(objects, active=None):
    import bpy

    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    for o in objects:
        o.select_set(True)
    bpy.context.view_layer.objects.active = active


def corner_colors(obj, name="DirectLight"):
    attr = obj.data.color_attributes[name]
    buf = np.zeros(len(attr.data) * 4, dtype=np.float32)
    attr.data.foreach_get("color", buf)
    return buf.reshape(-1, 4)


def scene_fingerprint():
    """Names and datablock counts that any change by the operator would alter."""
    import bpy

    return {
        "objects": sorted(o.name for o in bpy.data.objects),
        "meshes": sorted(m.name for m in bpy.data.meshes),
        "collections": {c.name: sorted(o.name for o in c.objects) for c in bpy.data.collections},
        "scene_objects": sorted(o.name for o in bpy.context.scene.collection.objects),
        "attributes": {m.name: sorted(a.name for a in m.attributes) for m in bpy.data.meshes},
        "vertices": {m.name: [tuple(v.co) for v in m.vertices] for m in bpy.data.meshes},
    }
