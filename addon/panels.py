# SPDX-License-Identifier: GPL-3.0-or-later
"""Where the operator lives: the area light's Object Data properties and a
"Discontinuity Mesh" tab in the 3D View sidebar."""

import math

import bpy

from .operators import OBJECT_OT_discontinuity_mesh


def _draw_common(layout, context):
    scene = context.scene
    obj = context.active_object
    light = obj if obj is not None and obj.type == "LIGHT" else None
    if light is not None and light.data.type == "AREA":
        if light.data.shape in {"DISK", "ELLIPSE"}:
            layout.prop(scene, "dm_disk_segments")
        if light.data.spread < math.pi * (1.0 - 1e-6):
            layout.label(text="Spread must be 180\N{DEGREE SIGN}", icon="ERROR")
    layout.prop(scene, "dm_refine_error")
    layout.prop(scene, "dm_shading")
    receivers = [o for o in context.selected_objects if o.type == "MESH"]
    layout.label(text=f"Receivers: {len(receivers)} selected mesh object{'s' if len(receivers) != 1 else ''}")
    op = layout.operator(OBJECT_OT_discontinuity_mesh.bl_idname, icon="LIGHT_AREA")
    op.disk_segments = scene.dm_disk_segments
    op.refine_error = scene.dm_refine_error
    op.shading = scene.dm_shading


class DATA_PT_discontinuity_mesh(bpy.types.Panel):
    bl_label = "Discontinuity Mesh"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "data"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "LIGHT" and obj.data.type == "AREA"

    def draw(self, context):
        _draw_common(self.layout, context)


class VIEW3D_PT_discontinuity_mesh(bpy.types.Panel):
    bl_label = "Discontinuity Mesh"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Discontinuity Mesh"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        if obj is not None and obj.type == "LIGHT":
            layout.label(text=f"Light: {obj.name}", icon="LIGHT")
        else:
            layout.label(text="Make an area light the active object", icon="INFO")
        if obj is not None and obj.type == "MESH":
            layout.prop(obj, "dm_exclude_occluder")
        _draw_common(layout, context)


classes = (DATA_PT_discontinuity_mesh, VIEW3D_PT_discontinuity_mesh)
