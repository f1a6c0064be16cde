# SPDX-License-Identifier: GPL-3.0-or-later
"""The operator: bake exact direct light from the active area light onto copies of the
selected meshes.

Inputs: the active (or only selected) AREA light; the selected mesh objects receive;
every visible mesh object occludes unless its ``dm_exclude_occluder`` is set. Output: per
receiver a new object "<name> DM" (same collections, materials, UV maps and transform)
whose corner colour attribute ``DirectLight`` holds E/pi, what a Cycles DIFFUSE bake with
only the DIRECT pass writes. The originals are not modified.

In the UI it runs modally with a timer (progress bar, status text, Esc cancels and leaves
the scene as it was); in background mode or with EXEC it runs straight through. One undo
step removes everything it made.
"""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty

from . import job as jobmod
from .errors import DMError
from .properties import DEFAULT_DISK_SEGMENTS, REFINE_ERROR, SHADING
from .read_scene import pick_light, pick_receivers

#: Seconds of evaluation per timer tick in modal mode.
TICK_BUDGET = 0.1
_NAVIGATION = {"MIDDLEMOUSE", "WHEELUPMOUSE", "WHEELDOWNMOUSE", "TRACKPADPAN", "TRACKPADZOOM", "MOUSEMOVE"}


def start_from_context(context, segments: int, refine: float = 0.0, shading: str = "EVALUATE") -> jobmod.BakeJob:
    if context.mode != "OBJECT":
        raise DMError("Switch to Object Mode first")
    selected = list(context.selected_objects)
    light = pick_light(context.active_object, selected)
    from .read_scene import check_light_object

    check_light_object(light)
    receivers = pick_receivers(selected)
    return jobmod.start(
        context.scene, context.view_layer, context.evaluated_depsgraph_get(), light, receivers, segments,
        refine=refine if refine > 0 else None, shading=shading.lower(),
    )


class OBJECT_OT_discontinuity_mesh(bpy.types.Operator):
    """Bake exact soft shadows from the active area light into a 'DirectLight' colour
    attribute on copies of the selected meshes"""

    bl_idname = "object.discontinuity_mesh"
    bl_label = "Compute Direct Light"
    bl_options = {"REGISTER", "UNDO"}

    disk_segments: IntProperty(
        name="Disk Segments",
        description="Sides of the same-area regular polygon that replaces a disk or ellipse light",
        default=DEFAULT_DISK_SEGMENTS,
        min=3,
        max=4096,
    )

    refine_error: FloatProperty(**REFINE_ERROR)

    shading: EnumProperty(**SHADING)

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def _start(self, context):
        try:
            return start_from_context(context, self.disk_segments, self.refine_error, self.shading)
        except DMError as e:
            self.report({"ERROR"}, str(e))
            return None

    def _finish(self, context, job):
        try:
            objects, stats, warnings = job.finish(context.scene)
        except DMError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        for w in warnings:
            self.report({"WARNING"}, w)
        # Select the outputs so the result is visible at once; the originals stay as they are.
        for obj in objects:
            try:
                obj.select_set(True)
            except RuntimeError:
                pass
        self.report({"INFO"}, jobmod.summary(objects, stats))
        return {"FINISHED"}

    def execute(self, context):
        job = self._start(context)
        if job is None:
            return {"CANCELLED"}
        job.run()
        return self._finish(context, job)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        job = self._start(context)
        if job is None:
            return {"CANCELLED"}
        self._job = job
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.progress_begin(0, max(job.total, 1))
        wm.modal_handler_add(self)
        self._status(context)
        return {"RUNNING_MODAL"}

    def _status(self, context):
        job = self._job
        pct = 100.0 * job.done / max(job.total, 1)
        if context.workspace is not None:
            context.workspace.status_text_set(
                f"Discontinuity Mesh: {pct:.0f}% ({job.done}/{job.total} points)  \N{EM DASH}  Esc to cancel"
            )

    def _end(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)

    def modal(self, context, event):
        import time

        if event.type == "ESC":
            self._end(context)
            self._job = None
            self.report({"WARNING"}, "Discontinuity Mesh cancelled; nothing was changed")
            return {"CANCELLED"}
        if event.type == "TIMER":
            job = self._job
            deadline = time.perf_counter() + TICK_BUDGET
            try:
                while not job.step() and time.perf_counter() < deadline:
                    pass
            except Exception as e:  # never leave the modal handler in a broken state
                self._end(context)
                self.report({"ERROR"}, f"Discontinuity Mesh failed: {e}")
                return {"CANCELLED"}
            context.window_manager.progress_update(job.done)
            self._status(context)
            if job.finished:
                self._end(context)
                return self._finish(context, job)
            return {"RUNNING_MODAL"}
        if event.type in _NAVIGATION:
            return {"PASS_THROUGH"}
        return {"RUNNING_MODAL"}


classes = (OBJECT_OT_discontinuity_mesh,)
