# SPDX-License-Identifier: GPL-3.0-or-later
"""Lambert's contour integral (core.lambert) against closed forms derived by hand."""

import math

import numpy as np
import pytest

from core.lambert import edge_terms, loop_form_factor


def f_corner(a, b, h):
    """Point at distance h below the corner of a parallel a x b rectangle (normal facing
    it). Classical result (Howell's catalogue B-3), also what Lambert's formula gives:
    only the two edges not through the foot point contribute, each with
    theta * cos(angle of its plane to the normal)."""
    A, B = a / h, b / h
    sa, sb = math.sqrt(1 + A * A), math.sqrt(1 + B * B)
    return (A / sa * math.atan(B / sa) + B / sb * math.atan(A / sb)) / (2 * math.pi)


def f_rect(x0, x1, y0, y1, h):
    """Parallel rectangle [x0,x1] x [y0,y1] (coordinates relative to the foot of the
    point, at distance h). F is additive over regions and even under reflections x->-x,
    y->-y, so with G(a, b) = sign(a) sign(b) f_corner(|a|, |b|) (the signed quadrant
    rectangle from the foot to (a, b)) inclusion-exclusion gives
    F = G(x1,y1) - G(x0,y1) - G(x1,y0) + G(x0,y0)."""

    def G(a, b):
        if a == 0 or b == 0:
            return 0.0
        return math.copysign(1, a) * math.copysign(1, b) * f_corner(abs(a), abs(b), h)

    return G(x1, y1) - G(x0, y1) - G(x1, y0) + G(x0, y0)


def f_perpendicular(w, hgt, d):
    """Point at the origin with normal +z; rectangle in the plane y = d, x in [0, w],
    z in [0, hgt] (its bottom edge on the receiver's tangent plane). Lambert: with
    n = z only edges whose plane through the origin is not vertical count. The bottom
    edge lies in z = 0: unit normal +-z, angle atan(w/d). The top edge spans the plane
    through (0,d,hgt), (w,d,hgt): normal (0, hgt, -d)/sqrt(d^2+hgt^2), angle
    atan(w/sqrt(d^2+hgt^2)). The vertical edges' planes contain z: no contribution. So
    F = (1/2pi) [atan(w/d) - d/sqrt(d^2+hgt^2) atan(w/sqrt(d^2+hgt^2))]
      = (1/2pi) [atan(1/Y) - Y/sqrt(X^2+Y^2) atan(1/sqrt(X^2+Y^2))], X = hgt/w, Y = d/w."""
    r = math.sqrt(d * d + hgt * hgt)
    return (math.atan(w / d) - d / r * math.atan(w / r)) / (2 * math.pi)


def rect_loop(x0, x1, y0, y1, z):
    # counter-clockwise seen from below (from z < z_light), the convention of F > 0
    return np.array([[x0, y0, z], [x0, y1, z], [x1, y1, z], [x1, y0, z]], dtype=float)


UP = np.array([0.0, 0.0, 1.0])


@pytest.mark.parametrize("a,b,h", [(1.0, 1.0, 1.0), (0.3, 2.5, 0.7), (10.0, 0.01, 3.0), (1e-3, 1e-3, 1.0)])
def test_corner_closed_form(a, b, h):
    F = loop_form_factor(np.zeros(3), UP, rect_loop(0, a, 0, b, h))
    assert F == pytest.approx(f_corner(a, b, h), rel=1e-12)


def test_general_positions_inclusion_exclusion():
    rng = np.random.default_rng(7)
    for _ in range(200):
        x0, x1 = np.sort(rng.uniform(-2, 2, 2))
        y0, y1 = np.sort(rng.uniform(-2, 2, 2))
        h = rng.uniform(0.05, 3)
        p = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), 0.0])
        loop = rect_loop(x0 + p[0], x1 + p[0], y0 + p[1], y1 + p[1], h)
        F = loop_form_factor(p, UP, loop)
        assert F == pytest.approx(f_rect(x0, x1, y0, y1, h), rel=1e-12, abs=1e-15)


def test_vectorised_over_points_and_loops():
    pts = np.array([[0.0, 0, 0], [0.5, 0.5, 0], [3.0, -1.0, 0.5]])
    loops = np.stack([rect_loop(-1, 1, -1, 1, 2.0)] * 3)
    F = loop_form_factor(pts, np.tile(UP, (3, 1)), loops)
    want = [f_rect(-1 - p[0], 1 - p[0], -1 - p[1], 1 - p[1], 2.0 - p[2]) for p in pts]
    np.testing.assert_allclose(F, want, rtol=1e-12)


@pytest.mark.parametrize("w,hgt,d", [(1.0, 1.0, 1.0), (2.0, 0.5, 0.3), (0.1, 5.0, 2.0)])
def test_perpendicular_rectangle(w, hgt, d):
    # loop CCW as seen from the origin: origin looks along +y at the plane y = d
    loop = np.array([[0, d, 0], [w, d, 0], [w, d, hgt], [0, d, hgt]], dtype=float)
    F = loop_form_factor(np.zeros(3), UP, loop)
    assert F == pytest.approx(f_perpendicular(w, hgt, d), rel=1e-12)


def test_orientation_sign_and_full_hemisphere_limit():
    loop = rect_loop(-1, 1, -1, 1, 1.0)
    F = loop_form_factor(np.zeros(3), UP, loop)
    assert F > 0
    assert loop_form_factor(np.zeros(3), UP, loop[::-1]) == pytest.approx(-F, rel=1e-15)
    # a huge rectangle fills the hemisphere: F -> 1 (deviation ~ h/size)
    big = rect_loop(-1e6, 1e6, -1e6, 1e6, 1.0)
    assert loop_form_factor(np.zeros(3), UP, big) == pytest.approx(1.0, abs=2e-6)


def test_collinear_and_zero_length_edges_are_zero_not_nan():
    r0 = np.array([[1.0, 0, 0], [1.0, 0, 0], [-1.0, 0, 0], [1e-300, 0, 0]])
    e = np.array([[1.0, 0, 0], [0.0, 0, 0], [2.0, 0, 0], [1e-300, 0, 0]])
    t = edge_terms(r0, e, np.tile(UP, (4, 1)))
    assert np.all(np.isfinite(t)) and np.all(t == 0.0)


def test_duplicate_vertices_change_nothing():
    loop = rect_loop(-0.3, 0.9, -0.2, 0.4, 1.3)
    dup = np.insert(loop, 2, loop[2], axis=0)
    dup = np.insert(dup, 0, dup[0], axis=0)
    p = np.array([0.1, 0.2, 0.0])
    assert loop_form_factor(p, UP, dup) == pytest.approx(loop_form_factor(p, UP, loop), rel=1e-15)


def test_split_edges_sum_exactly():
    # Splitting an edge into many collinear sub-edges: the angles add up and the plane
    # normal is the same, so the sum must not drift (tiny edges keep full precision).
    loop = rect_loop(-1, 1, -1, 1, 1.0)
    a, b = loop[0], loop[1]
    ts = np.linspace(0, 1, 2001)
    fine = np.concatenate([a + ts[:-1, None] * (b - a), loop[1:]])
    assert loop_form_factor(np.zeros(3), UP, fine) == pytest.approx(f_rect(-1, 1, -1, 1, 1.0), rel=1e-13)


def test_tiny_far_polygon_small_source_limit():
    # A square of side s at distance h straight above: F = s^2/(pi h^2) (1 + O(s^2/h^2)).
    # Computing r0 x r1 naively would lose ~1e-16 h^2 / (s h) relative = 1e-4 here.
    s, h = 1e-6, 1.0
    loop = rect_loop(-s / 2, s / 2, -s / 2, s / 2, h)
    F = loop_form_factor(np.zeros(3), UP, loop)
    assert F == pytest.approx(s * s / (math.pi * h * h), rel=1e-9)
    assert F == pytest.approx(f_rect(-s / 2, s / 2, -s / 2, s / 2, h), rel=1e-9)
