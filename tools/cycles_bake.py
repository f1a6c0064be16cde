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

Vertex-colour baking evaluates every corner at its own vertex position with that
corner's normal (the face normal for flat faces, the smooth normal otherwise), so the
matching exact query is :func:`corner_geometry` -> ``Evaluator.evaluate(points, normals)``.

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
    return BakeResult(values, pos, nrm, int(samples), int(seed), seconds)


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
