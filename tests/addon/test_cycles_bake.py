# SPDX-License-Identifier: GPL-3.0-or-later
"""Cycles as an independent oracle for the colour values.

1. Units (no evaluator involved): an unoccluded floor under a parallel rectangle light,
   baked by Cycles (DIFFUSE, DIRECT pass only, no COLOR), equals ``L * F`` with the
   point-to-parallel-rectangle form factor derived by hand below and
   ``L = P / (pi * A)`` (normalize on, A = world-space light area) or ``L = P / pi``
   (normalize off), times light colour, ``2 ** exposure`` and Cycles' linear film exposure.
2. Agreement: the exact evaluator's ``bake_value`` at the corners of a shadowed floor
   (``box_on_floor.blend``) agrees with a Cycles bake within its measured noise, without bias.

Where Cycles shades a corner: not exactly at the vertex, but nudged 1e-4 * max(|P|, 1)
towards the centroid of the corner's first loop triangle (``bake_offset_towards_center`` in
Cycles' ``init_from_bake.h``). ``tools.cycles_bake.bake_sample_points`` reproduces these
points and the exact side is evaluated there: evaluating at the vertices instead leaves a
systematic, face-dependent error of ``|grad F| * 2e-4`` (measured on ``box_on_floor``: up
to 5e-4 of the maximum, 13 standard errors rms; it vanishes with the nudge).

Tolerance derivation. ``m`` bakes with different seeds give per-corner values
``b_1..b_m``; their mean has standard error ``se_i = s_i / sqrt(m)`` (``s_i`` the
per-corner sample standard deviation). We require, for every corner,
``|ours_i - mean_i| <= K * se_i + FLOOR`` with ``K = 8``, and no bias:
``|mean(ours - mean)| <= 3 * std / sqrt(n) + FLOOR / 10``. The floor is needed because
Cycles' seed does not randomise its sampling fully (seeded tabulated Sobol' patterns are a
finite set, and ``rng = hash(vertex) ^ seed``): with the nudge reproduced, the
standardised errors have rms 1.2-3 instead of 1 and a heavy tail (|z| up to ~100 on
~1-3 % of corners), but those errors shrink with the sample count (max |error| 9.9e-4 at
1024 spp, 1.2e-4 at 4096 spp against a hand-computed exact reference on
``box_on_floor``) and stay below 8e-4 of the maximum value on all rectangle-light sample
scenes at 4096 spp. Hence ``FLOOR = 1e-3 * max(bake)`` for the shadowed comparison
(4096 spp x 4 seeds) and ``2e-4 * max`` for the unoccluded units check, whose measured
error is below 1e-4 relative (mean +2e-5; up to 3e-4 right under a light 0.3 m away).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from tools import cycles_bake as cb  # noqa: E402

SAMPLES = 1024
SEEDS = tuple(range(1, 9))  # m = 8 independent bakes
K = 8.0
FLOOR_REL = 2e-4


# ------------------------------------------------------------------ hand-derived oracle


def corner_form_factor(a, b):
    """Form factor from a differential area (normal facing the light) to an a x b
    rectangle (in units of the height h) parallel to it, with the point under one corner:

        F = 1/(2 pi) [ a/sqrt(1+a^2) atan(b/sqrt(1+a^2)) + b/sqrt(1+b^2) atan(a/sqrt(1+b^2)) ]

    It is odd in a and in b, so signed sums over corner rectangles combine correctly.
    """
    sa, sb = np.sqrt(1 + a * a), np.sqrt(1 + b * b)
    return (a / sa * np.arctan(b / sa) + b / sb * np.arctan(a / sb)) / (2 * np.pi)


def rectangle_form_factor(points, x0, x1, y0, y1, h):
    """Point (on z = 0, normal +Z) to the rectangle [x0,x1] x [y0,y1] at height h."""
    px, py = points[:, 0], points[:, 1]

    def f(x, y):
        return corner_form_factor((x - px) / h, (y - py) / h)

    return f(x1, y1) - f(x0, y1) - f(x1, y0) + f(x0, y0)


def test_corner_form_factor_limits():
    # Infinite rectangle over the corner point covers a quarter of the hemisphere: F -> 1/4.
    assert corner_form_factor(np.array(1e9), np.array(1e9)) == pytest.approx(0.25, abs=1e-8)
    # Small rectangle: F ~ dA cos^2 / (pi h^2) = a b / pi (in units of h).
    assert corner_form_factor(np.array(1e-4), np.array(2e-4)) == pytest.approx(2e-8 / np.pi, rel=1e-6)


# ------------------------------------------------------------------ scene construction


def _new_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    world = bpy.data.worlds.new("World")
    world.color = (0, 0, 0)
    scene.world = world
    for n in world.node_tree.nodes:
        if n.type == "BACKGROUND":
            n.inputs["Strength"].default_value = 0.0
    return scene


def _floor(size=2.0, n=10):
    verts = [(-size / 2 + size * i / n, -size / 2 + size * j / n, 0.0) for j in range(n + 1) for i in range(n + 1)]
    faces = [(j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i) for j in range(n) for i in range(n)]
    me = bpy.data.meshes.new("Floor")
    me.from_pydata(verts, [], faces)
    ob = bpy.data.objects.new("Floor", me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def _rect_light(w, l, power, location):
    light = bpy.data.lights.new("Light", "AREA")
    light.shape = "RECTANGLE"
    light.size, light.size_y = w, l
    light.energy = power
    light.normalize = True
    ob = bpy.data.objects.new("Light", light)
    ob.location = location
    bpy.context.scene.collection.objects.link(ob)
    return ob


def _bakes(obj, samples=SAMPLES, seeds=SEEDS):
    res = [cb.bake_object(obj, samples=samples, seed=s) for s in seeds]
    vals = np.stack([r.values for r in res])  # (m, n, 3)
    return res[0], vals


def _check_within_noise(ours, vals, what, floor_rel=FLOOR_REL):
    """The per-corner and bias criteria of the module docstring; returns stats."""
    m = vals.shape[0]
    mean = vals.mean(axis=0)
    se = vals.std(axis=0, ddof=1) / math.sqrt(m)
    floor = floor_rel * float(np.max(mean))
    diff = ours - mean
    bad = np.abs(diff) > K * se + floor
    assert not bad.any(), (
        f"{what}: {int(bad.sum())} of {bad.size} values differ from the Cycles mean by more than "
        f"{K} standard errors + {floor:.2e}; worst |diff| {np.max(np.abs(diff)):.3e} "
        f"at index {np.unravel_index(np.argmax(np.abs(diff) - K * se), diff.shape)}"
    )
    d = diff.ravel()
    bias_tol = 3 * d.std() / math.sqrt(d.size) + floor / 10
    assert abs(d.mean()) <= bias_tol, f"{what}: mean signed error {d.mean():.3e} exceeds {bias_tol:.3e} (bias)"
    return dict(max_abs=float(np.max(np.abs(diff))), mean=float(d.mean()), max_se=float(se.max()))


# ------------------------------------------------------------------ 1. units


def test_units_unoccluded_floor_matches_closed_form():
    """Bake value = L F, L = P / (pi A_world) with normalize on, P / pi with it off;
    colour, 2**exposure and the (linear) film exposure multiply it."""
    scene = _new_scene()
    floor = _floor()
    w, l, power, h, cx, cy = 0.8, 0.5, 75.0, 1.5, 0.3, -0.2
    lob = _rect_light(w, l, power, (cx, cy, h))
    cases = [
        ("normalize on", {}, power / (np.pi * w * l) * np.ones(3), 1.0),
        ("normalize off", {"normalize": False}, power / np.pi * np.ones(3), 1.0),
        ("colour, exposure 1, film 0.5", {"color": (0.5, 1.0, 0.25), "exposure": 1.0, "film": 0.5},
         power / (np.pi * w * l) * np.array([0.5, 1.0, 0.25]) * 2.0 * 0.5, 1.0),
        # Object scale stretches the light: width 2 w, so A_world = 2 w l.
        ("object scale x2", {"scale": (2.0, 1.0, 1.0)}, power / (np.pi * 2 * w * l) * np.ones(3), 2.0),
    ]
    for what, change, radiance, wscale in cases:
        lob.data.normalize = change.get("normalize", True)
        lob.data.color = change.get("color", (1.0, 1.0, 1.0))
        lob.data.exposure = change.get("exposure", 0.0)
        scene.cycles.film_exposure = change.get("film", 1.0)
        lob.scale = change.get("scale", (1.0, 1.0, 1.0))
        first, vals = _bakes(floor, seeds=SEEDS[:4])
        hw = wscale * w / 2
        ff = rectangle_form_factor(first.sample_points, cx - hw, cx + hw, cy - l / 2, cy + l / 2, h)
        exact = ff[:, None] * radiance[None, :]
        ratio = vals.mean(axis=0) / exact
        assert np.all(np.abs(ratio - 1) < 1e-3), f"{what}: bake / (L F) in [{ratio.min():.6f}, {ratio.max():.6f}]"
        _check_within_noise(exact, vals, f"units, {what}")


def test_bake_object_rejects_bad_input():
    _new_scene()
    floor = _floor(n=2)
    with pytest.raises(ValueError, match="no area light"):
        cb.bake_object(floor, samples=4)
    with pytest.raises(KeyError, match="no object named"):
        cb.bake_object("NoSuchObject", samples=4)
    with pytest.raises(ValueError, match="samples"):
        cb.configure(bpy.context.scene, samples=0)


# ------------------------------------------------------------------ 2. agreement with the evaluator

visibility = pytest.importorskip("core.visibility")


@pytest.mark.slow
def test_evaluator_matches_cycles_on_shadowed_floor():
    """box_on_floor.blend, receiver Floor (1600 corners): the exact bake values at Cycles'
    shading points agree with 4 x 4096-sample Cycles bakes within noise, unbiased."""
    import os

    path = os.path.join(os.path.dirname(__file__), "..", "..", "sample_scenes", "box_on_floor.blend")
    bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path))
    scene = cb.core_scene(["Floor"])
    floor = bpy.data.objects["Floor"]
    first, vals = _bakes(floor, samples=4096, seeds=(104806, 209535, 314264, 418993))
    assert np.all(first.normals[:, 2] > 0.999)
    ev = visibility.Evaluator(scene)
    ours = ev.evaluate(first.sample_points, first.normals).bake_value
    # The scene really is shadowed: umbra, penumbra and lit corners all occur.
    mean = vals.mean(axis=0)[:, 0]
    assert (mean < 1e-6).sum() > 50 and ((mean > 0.05) & (mean < 0.9 * mean.max())).sum() > 100
    _check_within_noise(ours, vals, "box_on_floor Floor vs Cycles", floor_rel=1e-3)
    # Culling must not change the values.
    ours_nc = visibility.Evaluator(scene, cull=False).evaluate(first.sample_points, first.normals).bake_value
    np.testing.assert_allclose(ours_nc, ours, rtol=0, atol=1e-12)
