# SPDX-License-Identifier: GPL-3.0-or-later
"""One run of the add-on as a resumable job: prepare -> evaluate in chunks -> write.

Two ways to shade the output corners (``shading``), with the same values:

* ``"evaluate"``: the exact evaluator (``core/visibility.py``) at every corner, in chunks;
* ``"propagate"``: the paper's way (§2.2, §4): every cell's backprojection is propagated
  from its neighbour's (``core/propagate.py``) and Lambert's integral is taken over it at
  the cell's corners; corners that need the evaluator's conventions (one-sided values
  beside contact curves, smooth normals, cells whose update was rejected) are evaluated
  exactly. One receiver per step. ``--stats`` then reports, per receiver,
  ``"fallbacks"`` (cells whose propagated backprojection was rejected and recomputed by
  brute force) and a ``"propagation"`` block (cells, seeds, re-seeds, updates per kind,
  corners evaluated exactly).

The modal operator calls :meth:`BakeJob.step` from a timer, the command line and
background mode call :meth:`BakeJob.run`; both end with :meth:`BakeJob.finish`, the only
step that changes Blender data. Until then the scene is untouched, so cancelling is just
dropping the job. If writing fails half-way, everything already made is removed.
"""

from __future__ import annotations

import time

import bpy
import numpy as np
from mathutils import Matrix

from ..core import subdivision
from ..core.curves import CurveKind
from ..core.shading import corner_sample_points
from .errors import DMError
from .read_scene import Prepared, prepare
from .write_mesh import build_mesh, output_corner_normals, output_world_positions

OUTPUT_SUFFIX = " DM"
SHADING = ("evaluate", "propagate")


class BakeJob:
    """Evaluate direct light at every output corner of every receiver."""

    def __init__(self, prepared: Prepared, *, chunk_size: int = 1024, write_curves: bool = False,
                 refine: float | None = None, shading: str = "evaluate"):
        from ..core import pipeline, visibility  # curves, and the exact evaluator

        if shading not in SHADING:
            raise DMError(f"shading must be one of {', '.join(SHADING)}, not {shading!r}")
        self.shading = shading
        self.prepared = prepared
        self.chunk_size = int(chunk_size)
        self.write_curves = bool(write_curves)
        t0 = time.perf_counter()
        self.evaluator = visibility.Evaluator(prepared.scene)
        self.setup_seconds = time.perf_counter() - t0
        self.mesh = pipeline.build_mesh(prepared.scene, refine=refine or None, evaluator=self.evaluator)
        self.curves = self.mesh.curves
        scene = prepared.scene
        radius = max(scene.scale, float(max(np.abs(m.vertices).max() for m in scene.meshes if len(m.vertices))))
        self.items = []
        for r in prepared.receivers:
            sub = self.mesh.subdivisions.get(r.mesh_id)
            if sub is None:
                sub = subdivision.identity(r.snapshot)
            corners = sub.face_indices
            d0 = [c.points[[i, i + 1]] for c in self.curves.for_mesh(r.mesh_id)
                  if c.kind == CurveKind.D0 for i in range(len(c.points) - 1)]
            split = self.mesh.split_stats.get(r.mesh_id)
            points = corner_sample_points(output_world_positions(r.snapshot, sub), sub, np.array(d0).reshape(-1, 2, 3),
                                          radius=radius, snap=split.tol if split is not None else 1e-7 * scene.scale)
            normals = r.snapshot.world_normals(output_corner_normals(r.snapshot, sub))
            # one evaluation per distinct (point, normal): the corners around a vertex share both
            group, first = visibility.distinct_rows(points, normals)
            self.items.append(
                {
                    "input": r,
                    "sub": sub,
                    "points": points,
                    "normals": normals,
                    "group": group,
                    "first": first,
                    "distinct_values": np.zeros((len(first), 3)),
                    "values": np.zeros((len(corners), 3)),
                    "evaluate": 0.0,
                    "propagation": None,
                }
            )
        self.total = sum(len(it["first"]) for it in self.items)  # distinct shading points
        self.done = 0
        self._item = 0
        self._pos = 0
        self.started = time.perf_counter()
        self._feature_table = None  # core.backprojection3d.FeatureTable, built by the first propagation
        self.prepare_seconds = 0.0

    @property
    def finished(self) -> bool:
        return self._item >= len(self.items)

    def _skip_done_items(self) -> None:
        while not self.finished and self._pos >= len(self.items[self._item]["first"]):
            it = self.items[self._item]
            if it["propagation"] is None and len(it["first"]):
                it["values"][:] = it["distinct_values"][it["group"]]
            self._item += 1
            self._pos = 0

    def step(self) -> bool:
        """Evaluate one chunk of corners; True when every corner is done."""
        self._skip_done_items()
        if self.finished:
            return True
        it = self.items[self._item]
        if self.shading == "propagate" and it["input"].mesh_id in self.mesh.subdivisions:
            return self._step_propagate(it)
        a, b = self._pos, min(self._pos + self.chunk_size, len(it["first"]))
        rows = it["first"][a:b]
        t0 = time.perf_counter()
        ev = self.evaluator.evaluate(it["points"][rows], it["normals"][rows])
        it["distinct_values"][a:b] = ev.bake_value
        it["evaluate"] += time.perf_counter() - t0
        self._pos = b
        self.done += b - a
        self._skip_done_items()
        return self.finished

    def _step_propagate(self, it) -> bool:
        """Shade one whole receiver from propagated backprojections (module docstring)."""
        from ..core import propagate as prop

        t0 = time.perf_counter()
        mid, sub = it["input"].mesh_id, it["sub"]
        scene = self.prepared.scene
        pr = prop.propagate(scene, self.mesh, evaluator=self.evaluator, receivers={mid},
                            table=self._feature_table)
        self._feature_table = pr.table
        # at the same shading points as "evaluate" (corners beside contact curves moved into
        # their own face, core/shading.py), with the output's own normals
        it["values"][:] = prop.shade(scene, pr, {mid: sub}, normals={mid: it["normals"]},
                                     points={mid: it["points"]},
                                     curve_ends=self.curves.snapped)[mid]
        st = pr.receivers[mid].stats
        it["propagation"] = {
            "fallbacks": int(st.get("fallbacks", 0)),
            "cells": int(st.get("cells", 0)),
            "seeds": int(st.get("seeds", 0)),
            "reseeds": int(st.get("reseeds", 0)),
            "updates": {str(k): int(v) for k, v in st.get("updates", {}).items()},
            "corners_evaluated": int(st.get("corner_fallbacks", 0)),
        }
        it["evaluate"] += time.perf_counter() - t0
        n = len(it["first"]) - self._pos
        self._pos = len(it["first"])
        self.done += n
        self._skip_done_items()
        return self.finished

    def run(self, progress=None) -> None:
        """Evaluate everything; ``progress(done, total)`` after each chunk."""
        while not self.step():
            if progress is not None:
                progress(self.done, self.total)
        if progress is not None:
            progress(self.done, self.total)

    def finish(self, bpy_scene):
        """Create the output objects. Returns (objects, stats, warnings)."""
        if not self.finished:
            raise RuntimeError("finish() before every corner was evaluated")
        made_objects, made_meshes, warnings = [], [], []
        self.curve_objects = curve_objects = []
        stats = {"receivers": {}, "seconds": 0.0}
        try:
            for it in self.items:
                r, sub = it["input"], it["sub"]
                t0 = time.perf_counter()
                name = r.obj_name + OUTPUT_SUFFIX
                me, warn = build_mesh(r.snapshot, sub, it["values"], name)
                made_meshes.append(me)
                warnings += [f"{r.obj_name}: {w}" for w in warn]
                obj = bpy.data.objects.new(name, me)
                made_objects.append(obj)
                place(obj, r.snapshot)
                for i, (link, mat) in enumerate(r.snapshot.slot_links):
                    if i < len(obj.material_slots) and link == "OBJECT":
                        obj.material_slots[i].link = "OBJECT"
                        obj.material_slots[i].material = mat
                obj.dm_exclude_occluder = True  # an output never shadows a later run
                obj["dm_source"] = r.obj_name
                linked = False
                for key in r.snapshot.collections:
                    coll = bpy_scene.collection if key is None else bpy.data.collections.get(key)
                    if coll is not None and obj.name not in coll.objects:
                        coll.objects.link(obj)
                        linked = True
                if not linked:
                    bpy_scene.collection.objects.link(obj)
                if self.write_curves:
                    from .write_curves import CURVES_SUFFIX, build_curves_object

                    cobj = build_curves_object(r.obj_name + CURVES_SUFFIX, self.curves.for_mesh(r.mesh_id))
                    made_meshes.append(cobj.data)
                    curve_objects.append(cobj)
                    cobj["dm_source"] = r.obj_name
                    cobj.dm_exclude_occluder = True
                    for key in r.snapshot.collections or [None]:
                        coll = bpy_scene.collection if key is None else bpy.data.collections.get(key)
                        if coll is not None and cobj.name not in coll.objects:
                            coll.objects.link(cobj)
                    if not cobj.users_collection:
                        bpy_scene.collection.objects.link(cobj)
                entry = stats["receivers"][r.obj_name] = {
                    **self.curves.receiver_stats(r.mesh_id),
                    "shading": self.shading,
                    "output_object": obj.name,
                    "input_faces": r.snapshot.face_count,
                    "output_faces": sub.face_count,
                    "output_vertices": len(sub.vertex_origin),
                    "output_triangles": sub.triangle_count,
                    "seconds": {
                        "read": r.read_seconds,
                        **self.mesh.seconds,
                        "shading": it["evaluate"],
                        "write": time.perf_counter() - t0,
                    },
                }
                if it["propagation"] is not None:
                    entry["fallbacks"] = it["propagation"]["fallbacks"]
                    entry["propagation"] = it["propagation"]
        except BaseException as e:
            for obj in made_objects + curve_objects:
                bpy.data.objects.remove(obj)
            for me in made_meshes:
                if me.users == 0:
                    bpy.data.meshes.remove(me)
            if isinstance(e, DMError):
                raise
            raise DMError(f"Writing the result failed ({e}); nothing was changed") from e
        ref = self.mesh.refinement
        if ref is not None:
            stats["refinement"] = {"max_error": ref.max_error, "rounds": ref.rounds, "lines": ref.lines,
                                   "worst_error": ref.worst[-1] if ref.worst else None, "stopped": ref.stopped,
                                   "seconds": ref.seconds}
        stats["seconds"] = time.perf_counter() - self.started + self.prepare_seconds
        return made_objects, stats, warnings



def place(obj, snap) -> None:
    """Give ``obj`` the receiver's world transform: the same parent relation when it has
    a parent (so a sheared parent space is reproduced exactly), else its world matrix."""
    parent = bpy.data.objects.get(snap.parent[0]) if snap.parent else None
    if parent is not None:
        _, ptype, bone, parent_inverse, basis = snap.parent
        obj.parent = parent
        obj.parent_type = ptype
        if bone:
            obj.parent_bone = bone
        obj.matrix_parent_inverse = parent_inverse
        obj.matrix_basis = basis
    else:
        # A nested sequence assigned to a matrix property is read column-major; a
        # mathutils.Matrix built from the rows is unambiguous.
        obj.matrix_world = Matrix(np.asarray(snap.matrix, dtype=np.float64).tolist())


def start(bpy_scene, view_layer, depsgraph, light_obj, receivers, segments: int, *, chunk_size: int = 1024,
          write_curves: bool = False, refine: float | None = None, shading: str = "evaluate") -> BakeJob:
    """Read everything and build the evaluator (may raise DMError)."""
    t0 = time.perf_counter()
    prepared = prepare(bpy_scene, view_layer, depsgraph, light_obj, receivers, segments)
    job = BakeJob(prepared, chunk_size=chunk_size, write_curves=write_curves, refine=refine, shading=shading)
    job.prepare_seconds = job.started - t0
    return job


def summary(objects, stats) -> str:
    recv = stats["receivers"].values()
    faces = sum(r["output_faces"] for r in recv)
    verts = sum(r["output_vertices"] for r in recv)
    return (
        f"Discontinuity Mesh: {len(objects)} object{'s' if len(objects) != 1 else ''}, "
        f"{faces} faces, {verts} vertices in {stats['seconds']:.2f} s"
    )
