# SPDX-License-Identifier: GPL-3.0-or-later
"""A quick PNG preview of the output objects: Workbench, flat lighting, the
``DirectLight`` attribute as colour, exposure set so the brightest corner is white.

Every setting it touches (engine, shading, colour management, camera, render visibility
of the originals) is restored afterwards; a camera it had to create is removed.
"""

from __future__ import annotations

import math

import bpy
import numpy as np
from mathutils import Vector


def _bounds(objects):
    pts = []
    for obj in objects:
        for corner in obj.bound_box:
            pts.append(obj.matrix_world @ Vector(corner))
    a = np.array([tuple(p) for p in pts])
    return a.min(axis=0), a.max(axis=0)


def _framing_camera(scene, objects, aspect):
    lo, hi = _bounds(objects)
    center = Vector(((lo + hi) / 2).tolist())
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-3)
    cam_data = bpy.data.cameras.new("DM Preview Camera")
    cam = bpy.data.objects.new("DM Preview Camera", cam_data)
    scene.collection.objects.link(cam)
    fov = cam_data.angle  # the larger of the two angles
    half = 0.5 * (fov if aspect <= 1 else 2 * math.atan(math.tan(fov / 2) / aspect))
    dist = 1.15 * radius / math.sin(half)
    direction = Vector((0.9, -1.4, 1.1)).normalized()
    cam.location = center + dist * direction
    cam.rotation_euler = (-direction).to_track_quat("-Z", "Y").to_euler()
    cam_data.clip_start = max(dist - 2 * radius, 1e-3) * 0.5
    cam_data.clip_end = (dist + 2 * radius) * 2
    return cam


def render_preview(scene, outputs, hide, filepath: str, *, resolution=(800, 600)) -> None:
    """Render ``outputs`` (objects with a ``DirectLight`` attribute) to ``filepath``,
    hiding the objects in ``hide`` (the originals) from the render."""
    values = []
    for obj in outputs:
        attr = obj.data.color_attributes.get("DirectLight")
        if attr is not None and len(attr.data):
            buf = np.zeros(len(attr.data) * 4, dtype=np.float32)
            attr.data.foreach_get("color", buf)
            values.append(buf.reshape(-1, 4)[:, :3])
    peak = float(np.max(np.concatenate(values))) if values else 1.0
    exposure = -math.log2(peak) if peak > 0 else 0.0

    r, sh, vs = scene.render, scene.display.shading, scene.view_settings
    saved = {
        "engine": r.engine, "rx": r.resolution_x, "ry": r.resolution_y, "pct": r.resolution_percentage,
        "path": r.filepath, "fmt": r.image_settings.file_format, "camera": scene.camera,
        "light": sh.light, "color_type": sh.color_type, "vt": vs.view_transform, "look": vs.look,
        "exposure": vs.exposure, "gamma": vs.gamma,
    }
    hidden = [(o, o.hide_render) for o in hide]
    cam = None
    try:
        r.engine = "BLENDER_WORKBENCH"
        r.resolution_x, r.resolution_y = resolution
        r.resolution_percentage = 100
        r.image_settings.file_format = "PNG"
        r.filepath = filepath
        sh.light = "FLAT"
        sh.color_type = "VERTEX"  # shows the active colour attribute
        vs.view_transform = "Standard"
        vs.look = "None"
        vs.exposure = exposure
        vs.gamma = 1.0
        for o, _ in hidden:
            o.hide_render = True
        if scene.camera is None:
            cam = _framing_camera(scene, outputs, resolution[0] / resolution[1])
            scene.camera = cam
        bpy.ops.render.render(write_still=True, scene=scene.name)
    finally:
        for o, flag in hidden:
            o.hide_render = flag
        scene.camera = saved["camera"]
        if cam is not None:
            data = cam.data
            bpy.data.objects.remove(cam)
            bpy.data.cameras.remove(data)
        r.engine = saved["engine"]
        r.resolution_x, r.resolution_y, r.resolution_percentage = saved["rx"], saved["ry"], saved["pct"]
        r.filepath = saved["path"]
        r.image_settings.file_format = saved["fmt"]
        sh.light, sh.color_type = saved["light"], saved["color_type"]
        vs.view_transform, vs.look = saved["vt"], saved["look"]
        vs.exposure, vs.gamma = saved["exposure"], saved["gamma"]
