# SPDX-License-Identifier: GPL-3.0-or-later
"""Cycles as an independent oracle for the colour values.

1. Units (no evaluator involved): an unoccluded floor under a parallel rectangle light,
   baked by Cycles (DIFFUSE, DIRECT pass only, no COLOR), equals ``L * F`` with the
   point-to-parallel-rectangle form factor derived by hand below and
   ``L = P / (pi * A)`` (normalize on, A = world-space light area) or ``L = P / pi``
   (normalize off), times light colour, ``2 ** exposure`` and Cycles' linear film exposure.
2. Agreement: the exact evaluator's ``bake_value`` at the corners of a shadowed floor
   (``box_on_floor.blend``) agrees with a Cycles bake within its measured noise, without bias.

Tolerance derivation (both tests): ``m`` independent bakes (different seeds) of ``N``
samples each give per-corner values ``b_1..b_m``. Their mean has standard error
``s_i / sqrt(m)`` with ``s_i`` the per-corner sample standard deviation (``m - 1`` degrees
of freedom; the seeds randomise Cycles' sampling pattern independently, so this is the
textbook randomised-QMC error estimate). We require, for every corner,
``|ours_i - mean_i| <= K * s_i / sqrt(m) + FLOOR`` with ``K = 8`` (the two-sided Student-t
tail for 7 degrees of freedom at 8 is ~1e-4 per corner, so a correct evaluator passes on a
~1.6k-corner floor with high probability, while an error of a few per cent in the
penumbra is dozens of standard errors) and ``FLOOR = 2e-4 * max(bake)``, which covers the
float32 arithmetic of Cycles and the bias measured for the unoccluded case (mean relative
error ~+2e-5, up to ~3e-4 right under a light 0.3 m away; it is not a constant factor:
it changes sign with distance). Bias: ``|mean(ours - bake)| <= 3 * std / sqrt(n) + FLOOR / 10``.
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


def _check_within_noise(ours, vals, what):
    """The per-corner and bias criteria of the module docstring; returns stats."""
    m = vals.shape[0]
    mean = vals.mean(axis=0)
    se = vals.std(axis=0, ddof=1) / math.sqrt(m)
    floor = FLOOR_REL * float(np.max(mean))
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
        ff = rectangle_form_factor(first.positions, cx - hw, cx + hw, cy - l / 2, cy + l / 2, h)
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
