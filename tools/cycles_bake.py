# SPDX-License-Identifier: GPL-3.0-or-later
"""Cycles bake oracle: per-corner DIFFUSE / DIRECT bake values of one mesh object.

This is the independent reference that the exact evaluator (``core.visibility``) is
checked against. It bakes with Cycles on the CPU into a FLOAT_COLOR, CORNER colour
attribute (bake target ``VERTEX_COLORS``), with the pass filter ``{'DIRECT'}`` only (no
``COLOR``), so each corner receives ``E / pi = L * F`` where ``E`` is the direct irradiance
from the area light (see the units note in README / ``core.visibility``).

Settings that would bias or blur the reference are switched off (:func:`configure`):
adaptive sampling, denoising, direct/indirect clamping, the light sampling threshold.
The scene's world should be black (the sample scenes are), so only the area light counts.

Where Cycles evaluates a corner. Blender hands Cycles one "pixel" per corner, on the
first loop triangle that contains it, exactly at the vertex. Cycles then nudges such
points towards that triangle's centroid by ``min(|c - P|, max(max_k |P_k|, 1) * 1e-4)``
"to avoid ray-tracing precision issues" (``bake_offset_towards_center`` in Cycles'
``kernel/integrator/init_from_bake.h``; barycentrics also clamped to ``[1e-5, 1 - 1e-5]``),
and shades there with the corner's normal (face normal if flat, smooth normal otherwise).
:func:`bake_sample_points` reproduces those points; comparing an exact evaluator at the
vertex itself instead leaves errors of ``|grad| * 1e-4 * max(|P|, 1)`` in penumbrae
(measured: up to ~1e-3 of the maximum on ``box_on_floor``, many standard errors).

Use from Python (``bpy`` module) or the command line::

    python tools/cycles_bake.py sample_scenes/box_on_floor.blend Floor --samples 1024 --seed 1 --out floor.npy
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

import bpy

__all__ = ["BakeResult", "configure", "corner_geometry", "bake_object", "bake_file", "bake_seeds", "noise_sigma"]

ATTRIBUTE = "CyclesBakeDirect"


@dataclass
class BakeResult:
    """Per-corner bake of one object (corner order = ``mesh.loops``)."""

    values: np.ndarray  # (n, 3) linear RGB bake values (E/pi)
    positions: np.ndarray  # (n, 3) world-space corner positions, float64
    normals: np.ndarray  # (n, 3) world-space unit corner normals, float64
    sample_points: np.ndarray  # (n, 3) where Cycles actually shades each corner (see module doc)
    samples: int
    seed: int
    seconds: float  # wall time of the bake operator alone


def configure(scene, *, samples: int = 1024, seed: int = 0, threads: int | None = None) -> None:
    """Set Cycles up for an unbiased, un-denoised, CPU direct-light bake."""
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    scene.render.engine = "CYCLES"
    cy = scene.cycles
    cy.device = "CPU"
    cy.samples = int(samples)
    cy.seed = int(seed)
    cy.use_animated_seed = False
    cy.use_adaptive_sampling = False
    cy.use_denoising = False
    cy.sample_clamp_direct = 0.0
    cy.sample_clamp_indirect = 0.0
    cy.light_sampling_threshold = 0.0
    cy.time_limit = 0.0
    cy.use_guiding = False
    cy.direct_light_sampling_type = "MULTIPLE_IMPORTANCE_SAMPLING"
    cy.caustics_reflective = False
    cy.caustics_refractive = False
    # The DIRECT pass only needs the first hit; no indirect bounces saves time and
    # cannot change it (indirect light goes to the INDIRECT pass).
    cy.max_bounces = 12
    cy.diffuse_bounces = 0
    cy.glossy_bounces = 0
    cy.transmission_bounces = 0
    cy.transparent_max_bounces = 0
    cy.volume_bounces = 0
    if threads:
        scene.render.threads_mode = "FIXED"
        scene.render.threads = int(threads)
    else:
        scene.render.threads_mode = "AUTO"
    bake = scene.render.bake
    bake.target = "VERTEX_COLORS"
    bake.use_selected_to_active = False
    bake.use_clear = True
    bake.margin = 0


def corner_geometry(obj) -> tuple[np.ndarray, np.ndarray]:
    """World-space corner positions and unit corner normals of a mesh object (float64).

    Uses the evaluated mesh (modifiers applied, as the bake does); the object must have no
    modifiers that change topology, otherwise corners would not match the original mesh.
    """
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        nl = len(me.loops)
        if nl != len(obj.data.loops):
            raise ValueError(f"object '{obj.name}': modifiers change its topology; apply them before baking")
        co = np.empty(len(me.vertices) * 3, dtype=np.float32)
        me.vertices.foreach_get("co", co)
        vidx = np.empty(nl, dtype=np.int32)
        me.loops.foreach_get("vertex_index", vidx)
        nrm = np.empty(nl * 3, dtype=np.float32)
        me.corner_normals.foreach_get("vector", nrm)
    finally:
        ev.to_mesh_clear()
    mw = np.array(obj.matrix_world, dtype=np.float64)
    local = co.reshape(-1, 3).astype(np.float64)[vidx]
    pos = local @ mw[:3, :3].T + mw[:3, 3]
    nmat = np.linalg.inv(mw[:3, :3]).T
    n = nrm.reshape(-1, 3).astype(np.float64) @ nmat.T
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return pos, n


def bake_sample_points(obj) -> np.ndarray:
    """World-space points where a vertex-colour bake shades each corner: the vertex moved
    towards the centroid of the first loop triangle containing the corner by
    ``min(|c - P|, max(max_k |P_k|, 1) * 1e-4)`` (Cycles' ``bake_offset_towards_center``;
    ``P`` taken in world space, which is what Cycles uses for objects whose transform it
    applies -- identical for the sample scenes, whose receivers have identity transforms)."""
    pos, _ = corner_geometry(obj)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        me.calc_loop_triangles()
        nt = len(me.loop_triangles)
        tl = np.empty(nt * 3, dtype=np.int32)
        me.loop_triangles.foreach_get("loops", tl)
    finally:
        ev.to_mesh_clear()
    tl = tl.reshape(-1, 3)
    centroid = pos[tl].mean(axis=1)  # (nt, 3) triangle centroids, world space
    first = np.full(len(pos), -1, dtype=np.int64)
    flat = tl.ravel()
    tri_of = np.repeat(np.arange(nt), 3)
    # first triangle (lowest index) containing each corner
    order = np.lexsort((tri_of, flat))
    fl, tr = flat[order], tri_of[order]
    keep = np.ones(len(fl), dtype=bool)
    keep[1:] = fl[1:] != fl[:-1]
    first[fl[keep]] = tr[keep]
    if np.any(first < 0):
        raise ValueError(f"object '{obj.name}' has corners in no triangle")
    to_c = centroid[first] - pos
    dist = np.linalg.norm(to_c, axis=1)
    step = np.minimum(dist, np.maximum(np.max(np.abs(pos), axis=1), 1.0) * 1e-4)
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(dist[:, None] > 0, to_c / dist[:, None], 0.0)
    return pos + unit * step[:, None]


def _select_only(obj):
    view_layer = bpy.context.view_layer
    for o in view_layer.objects:
        if o.select_get():
            o.select_set(False)
    obj.select_set(True)
    view_layer.objects.active = obj


def bake_object(obj, *, samples: int = 1024, seed: int = 0, threads: int | None = None, keep: bool = False) -> BakeResult:
    """Bake DIFFUSE / DIRECT (no colour) for ``obj`` into a FLOAT_COLOR CORNER attribute.

    Returns per-corner RGB. The temporary attribute is removed again unless ``keep``; the
    previously active colour attribute is restored.
    """
    if isinstance(obj, str):
        name = obj
        obj = bpy.data.objects.get(name)
        if obj is None:
            raise KeyError(f"no object named '{name}'")
    if obj.type != "MESH":
        raise ValueError(f"object '{obj.name}' is a {obj.type}, not a mesh")
    scene = bpy.context.scene
    lights = [o for o in scene.objects if o.type == "LIGHT" and not o.hide_render]
    if not any(o.data.type == "AREA" for o in lights):
        raise ValueError("the scene has no area light to bake")
    configure(scene, samples=samples, seed=seed, threads=threads)
    me = obj.data
    prev_active = me.color_attributes.active_color_name if me.color_attributes.active_color else None
    old = me.color_attributes.get(ATTRIBUTE)
    if old is not None:
        me.color_attributes.remove(old)
    attr = me.color_attributes.new(ATTRIBUTE, "FLOAT_COLOR", "CORNER")
    me.color_attributes.active_color = attr
    _select_only(obj)
    t0 = time.perf_counter()
    res = bpy.ops.object.bake(type="DIFFUSE", pass_filter={"DIRECT"}, target="VERTEX_COLORS", margin=0, use_clear=True)
    seconds = time.perf_counter() - t0
    if "FINISHED" not in res:
        raise RuntimeError(f"Cycles bake of '{obj.name}' did not finish: {res}")
    attr = me.color_attributes[ATTRIBUTE]
    buf = np.empty(len(attr.data) * 4, dtype=np.float32)
    attr.data.foreach_get("color", buf)
    values = buf.reshape(-1, 4)[:, :3].astype(np.float64)
    if not keep:
        me.color_attributes.remove(attr)
        if prev_active and prev_active in me.color_attributes:
            me.color_attributes.active_color_name = prev_active
    pos, nrm = corner_geometry(obj)
    return BakeResult(values, pos, nrm, bake_sample_points(obj), int(samples), int(seed), seconds)


def bake_file(blend_path: str, object_name: str, **kw) -> BakeResult:
    """Open ``blend_path`` (replacing the current file) and bake ``object_name``."""
    if not os.path.isfile(blend_path):
        raise FileNotFoundError(blend_path)
    bpy.ops.wm.open_mainfile(filepath=os.path.abspath(blend_path))
    return bake_object(object_name, **kw)


def bake_seeds(obj, seeds, **kw) -> list[BakeResult]:
    """Independent bakes of the same object with different seeds."""
    return [bake_object(obj, seed=s, **kw) for s in seeds]


def noise_sigma(b1: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """Per-corner standard deviation of ONE bake, estimated from two independent bakes.

    ``b1 - b2`` has variance ``2 sigma^2``, so ``sigma ~ |b1 - b2| / sqrt(2)`` (a one-sample
    estimate; noisy itself, so callers pool or smooth it). The mean of the two bakes has
    standard deviation ``sigma / sqrt(2)``.
    """
    return np.abs(np.asarray(b1) - np.asarray(b2)) / np.sqrt(2.0)


def light_radiance(light_obj, scene=None) -> np.ndarray:
    """Radiance (RGB) Cycles gives an AREA light: ``P / (pi A)`` with normalize on (``A``
    the world-space area, object scale included), ``P / pi`` with it off; times colour,
    ``2 ** exposure`` and the scene's (linear) film exposure. Verified by
    ``tests/addon/test_cycles_bake.py::test_units_unoccluded_floor_matches_closed_form``.
    """
    scene = scene or bpy.context.scene
    d = light_obj.data
    if d.type != "AREA":
        raise ValueError(f"light '{light_obj.name}' is a {d.type} light, not an AREA light")
    scale = float(d.energy) * (2.0 ** float(d.exposure)) * float(scene.cycles.film_exposure) / np.pi
    if d.normalize:
        scale /= light_area(light_obj)
    return scale * np.array(d.color, dtype=np.float64)


def light_area(light_obj) -> float:
    """World-space area of an AREA light (ellipse area for DISK / ELLIPSE)."""
    d = light_obj.data
    sx = float(d.size)
    sy = float(d.size_y) if d.shape in {"RECTANGLE", "ELLIPSE"} else sx
    m = np.array(light_obj.matrix_world, dtype=np.float64)[:3, :3]
    stretch = float(np.linalg.norm(np.cross(m[:, 0], m[:, 1])))
    base = sx * sy * (np.pi / 4 if d.shape in {"DISK", "ELLIPSE"} else 1.0)
    return base * stretch


def light_polygon(light_obj, disk_segments: int = 64) -> np.ndarray:
    """World-space light polygon, counter-clockwise seen from the lit side (local -Z).

    DISK / ELLIPSE lights become a regular ``disk_segments``-gon of the same area (an
    approximation; the exact evaluator handles polygons only)."""
    d = light_obj.data
    sx = float(d.size) / 2
    sy = (float(d.size_y) if d.shape in {"RECTANGLE", "ELLIPSE"} else float(d.size)) / 2
    if d.shape in {"SQUARE", "RECTANGLE"}:
        local = np.array([[-sx, -sy], [-sx, sy], [sx, sy], [sx, -sy]])
    else:
        k = int(disk_segments)
        t = -2 * np.pi * np.arange(k) / k  # clockwise seen from +Z = CCW seen from -Z
        r = np.sqrt(np.pi / (k / 2 * np.sin(2 * np.pi / k)))  # equal-area inflation
        local = np.stack([sx * r * np.cos(t), sy * r * np.sin(t)], axis=1)
    m = np.array(light_obj.matrix_world, dtype=np.float64)
    pts = np.concatenate([local, np.zeros((len(local), 1))], axis=1)
    return pts @ m[:3, :3].T + m[:3, 3]


def addon_package():
    """The repository root imported as package ``discontinuity_mesh`` (how Blender sees the
    extension), or None when the add-on cannot be imported."""
    import importlib.util

    name = "discontinuity_mesh"
    if name in sys.modules:
        return sys.modules[name]
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    init = os.path.join(root, "__init__.py")
    if not os.path.isfile(init):
        return None
    spec = importlib.util.spec_from_file_location(name, init, submodule_search_locations=[root])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception:
        del sys.modules[name]
        return None
    return module


def core_scene(receivers=None, disk_segments: int = 64, *, use_addon: bool = True):
    """The current bpy scene as a ``core.scene.Scene``: its one AREA light, every visible mesh
    an occluder, ``receivers`` (object names; default all meshes) receiving.

    Uses the add-on's reader (``addon/read_scene.prepare``) when importable, else a minimal
    extraction of world-space geometry done here (``use_addon=False`` forces it). The mesh
    order follows the reader: with the add-on, receivers first.
    """
    scene = bpy.context.scene
    lights = [o for o in scene.objects if o.type == "LIGHT" and o.data.type == "AREA" and not o.hide_render]
    if len(lights) != 1:
        raise ValueError(f"expected exactly one area light, found {len(lights)}")
    pkg = addon_package() if use_addon else None
    if pkg is not None:
        import importlib

        rs = importlib.import_module(pkg.__name__ + ".addon.read_scene")
        objs = [o for o in scene.objects if o.type == "MESH" and not o.hide_render]
        recv = [o for o in objs if receivers is None or o.name in receivers]
        view_layer = bpy.context.view_layer
        prep = rs.prepare(scene, view_layer, bpy.context.evaluated_depsgraph_get(), lights[0], recv, disk_segments)
        # Re-wrap in the top-level ``core`` classes (the add-on's copy of core is a
        # different module, ``discontinuity_mesh.core``, with distinct classes).
        from core.scene import Light, Mesh, Scene

        s = prep.scene
        return Scene(
            Light(s.light.vertices, s.light.radiance),
            [Mesh(m.name, m.vertices, m.face_offsets, m.face_indices, m.receiver, m.occluder) for m in s.meshes],
        )
    from core.scene import Light, Mesh, Scene

    scene = bpy.context.scene
    lights = [o for o in scene.objects if o.type == "LIGHT" and o.data.type == "AREA" and not o.hide_render]
    if len(lights) != 1:
        raise ValueError(f"expected exactly one area light, found {len(lights)}")
    light = Light(light_polygon(lights[0], disk_segments), light_radiance(lights[0], scene))
    depsgraph = bpy.context.evaluated_depsgraph_get()
    meshes = []
    for ob in scene.objects:
        if ob.type != "MESH" or ob.hide_render:
            continue
        ev = ob.evaluated_get(depsgraph)
        me = ev.to_mesh()
        try:
            co = np.empty(len(me.vertices) * 3, dtype=np.float32)
            me.vertices.foreach_get("co", co)
            loops = np.empty(len(me.loops), dtype=np.int32)
            me.loops.foreach_get("vertex_index", loops)
            start = np.empty(len(me.polygons), dtype=np.int32)
            me.polygons.foreach_get("loop_start", start)
            total = np.empty(len(me.polygons), dtype=np.int32)
            me.polygons.foreach_get("loop_total", total)
        finally:
            ev.to_mesh_clear()
        mw = np.array(ob.matrix_world, dtype=np.float64)
        verts = co.reshape(-1, 3).astype(np.float64) @ mw[:3, :3].T + mw[:3, 3]
        order = np.argsort(start, kind="stable")
        idx = np.concatenate([loops[s : s + t] for s, t in zip(start[order], total[order])]) if len(start) else loops
        offsets = np.concatenate([[0], np.cumsum(total[order])])
        recv = receivers is None or ob.name in receivers
        meshes.append(Mesh(ob.name, verts, offsets, idx, receiver=recv))
    return Scene(light, meshes)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("blend")
    ap.add_argument("object")
    ap.add_argument("--samples", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--out", help="write an .npz with values, positions, normals")
    args = ap.parse_args(argv)
    r = bake_file(args.blend, args.object, samples=args.samples, seed=args.seed, threads=args.threads)
    print(f"{args.object}: {len(r.values)} corners, {r.samples} samples, {r.seconds:.2f} s, mean {r.values.mean(0)}")
    if args.out:
        np.savez(args.out, values=r.values, positions=r.positions, normals=r.normals)


if __name__ == "__main__":
    main(sys.argv[1:] if "--" not in sys.argv else sys.argv[sys.argv.index("--") + 1 :])
