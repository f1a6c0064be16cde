# SPDX-License-Identifier: GPL-3.0-or-later
"""Geometric predicates: the only place where signs are decided.

"Exact predicates, inexact constructions": every sign is computed first in floating point
with a forward error bound (a filter); when the result is within the bound the sign is
recomputed exactly with :class:`fractions.Fraction` on the floats' exact binary values.
No tolerance ever decides a combinatorial outcome.

Used by the flatland sweep (paper §2.1) for radial order, stack order and event order.
"""
from __future__ import annotations

from fractions import Fraction

_EPS = 2.0 ** -52
_ORIENT_BOUND = 8.0 * _EPS          # generous version of Shewchuk's ccwerrboundA


def _F(x: float) -> Fraction:
    return Fraction(x)


def orient2d_exact(a, b, c) -> Fraction:
    """Exact value of (b-a) x (c-a) as a Fraction (floats: scaled-integer arithmetic)."""
    xs = (a[0], a[1], b[0], b[1], c[0], c[1])
    if all(type(x) is float for x in xs):
        r = [x.as_integer_ratio() for x in xs]
        D = max(d for _, d in r)          # denominators are powers of two
        ax, ay, bx, by, cx, cy = [n * (D // d) for n, d in r]
        return Fraction((bx - ax) * (cy - ay) - (by - ay) * (cx - ax), D * D)
    ax, ay = _F(a[0]), _F(a[1])
    return (_F(b[0]) - ax) * (_F(c[1]) - ay) - (_F(b[1]) - ay) * (_F(c[0]) - ax)


def orient2d_val(a, b, c):
    """(value, error bound) of the float orientation determinant."""
    l = (b[0] - a[0]) * (c[1] - a[1])
    r = (b[1] - a[1]) * (c[0] - a[0])
    return l - r, _ORIENT_BOUND * (abs(l) + abs(r))


def orient2d(a, b, c) -> int:
    """Sign of (b-a) x (c-a): +1 if c is left of the directed line a->b, -1 right, 0 on it."""
    l = (b[0] - a[0]) * (c[1] - a[1])
    r = (b[1] - a[1]) * (c[0] - a[0])
    d = l - r
    if abs(d) > _ORIENT_BOUND * (abs(l) + abs(r)):
        return 1 if d > 0 else -1
    return orient2d_exact_sign(a, b, c)


def orient2d_exact_sign(a, b, c) -> int:
    """Exact sign of (b-a) x (c-a) (integer arithmetic on floats' binary values)."""
    xs = (a[0], a[1], b[0], b[1], c[0], c[1])
    if all(type(x) is float for x in xs):
        r = [x.as_integer_ratio() for x in xs]
        D = max(d for _, d in r)
        ax, ay, bx, by, cx, cy = [n * (D // d) for n, d in r]
        e = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    else:
        e = orient2d_exact(a, b, c)
    return (e > 0) - (e < 0)


def cross_diff_sign(a, b, c, d) -> int:
    """Sign of (b-a) x (d-c) (the direction of cd relative to ab), exact.

    Same float filter as :func:`orient2d` (each factor is one rounded difference of
    inputs, so Shewchuk's orientation error bound applies); integer arithmetic on the
    floats' binary values when uncertain."""
    l = (b[0] - a[0]) * (d[1] - c[1])
    r = (b[1] - a[1]) * (d[0] - c[0])
    e = l - r
    if abs(e) > _ORIENT_BOUND * (abs(l) + abs(r)):
        return 1 if e > 0 else -1
    xs = (a[0], a[1], b[0], b[1], c[0], c[1], d[0], d[1])
    if all(type(x) is float for x in xs):
        q = [x.as_integer_ratio() for x in xs]
        D = max(den for _, den in q)
        ax, ay, bx, by, cx, cy, dx, dy = [n * (D // den) for n, den in q]
        e = (bx - ax) * (dy - cy) - (by - ay) * (dx - cx)
    else:
        e = ((_F(b[0]) - _F(a[0])) * (_F(d[1]) - _F(c[1]))
             - (_F(b[1]) - _F(a[1])) * (_F(d[0]) - _F(c[0])))
    return (e > 0) - (e < 0)


def _sign(x) -> int:
    return (x > 0) - (x < 0)


def line_source_param_exact(u, v, s0, s1) -> Fraction | None:
    """Exact parameter s of line(u,v) ∩ line(s0,s1) along s0->s1; None if parallel."""
    xs = (u[0], u[1], v[0], v[1], s0[0], s0[1], s1[0], s1[1])
    if all(type(x) is float for x in xs):
        # one common power-of-two denominator: s = A / (A - B) with integer A, B
        r = [x.as_integer_ratio() for x in xs]
        D = max(d for _, d in r)
        ux, uy, vx, vy, ax, ay, bx, by = [n * (D // d) for n, d in r]
        A = (vx - ux) * (ay - uy) - (vy - uy) * (ax - ux)
        B = (vx - ux) * (by - uy) - (vy - uy) * (bx - ux)
        if A == B:
            return None
        return Fraction(A, A - B)
    A = orient2d_exact(u, v, s0)
    B = orient2d_exact(u, v, s1)
    if A == B:
        return None
    return A / (A - B)


def line_source_param(u, v, s0, s1):
    """(s, err) float parameter of line(u,v) on the source line with an error bound.

    Returns None if the lines are exactly parallel. The bound is rigorous up to the
    safety factor; when the float data are ill conditioned the exact value is used.
    """
    A, eA = orient2d_val(u, v, s0)
    B, eB = orient2d_val(u, v, s1)
    D = A - B
    eD = eA + eB + _EPS * abs(D)
    if abs(D) > 4.0 * eD:
        s = A / D
        err = 4.0 * ((eA + abs(s) * eD) / (abs(D) - eD) + _EPS * abs(s)) + 1e-300
        return s, err
    ex = line_source_param_exact(u, v, s0, s1)
    if ex is None:
        return None
    s = float(ex)
    return s, 4.0 * _EPS * abs(s) + 1e-300


def orient_at_line_point(a, b, u, v, s0, s1) -> int:
    """Sign of orient(a, b, P) where P = line(u,v) ∩ line(s0,s1) (a constructed point).

    orient(a,b,P) = (A*O1 - B*O0)/(A - B) with A,B = orient(u,v,s0/s1) and
    O0,O1 = orient(a,b,s0/s1). Requires line(u,v) not parallel to the source line.
    """
    A, eA = orient2d_val(u, v, s0)
    B, eB = orient2d_val(u, v, s1)
    O0, e0 = orient2d_val(a, b, s0)
    O1, e1 = orient2d_val(a, b, s1)
    D = A - B
    eD = eA + eB + _EPS * abs(D)
    p1 = A * O1
    p2 = B * O0
    N = p1 - p2
    eN = (eA * abs(O1) + abs(A) * e1 + eA * e1 + eB * abs(O0) + abs(B) * e0 + eB * e0
          + 4 * _EPS * (abs(p1) + abs(p2)))
    if abs(N) > 2.0 * eN and abs(D) > 2.0 * eD:
        return _sign(N) * _sign(D)
    A = orient2d_exact(u, v, s0)
    B = orient2d_exact(u, v, s1)
    O0 = orient2d_exact(a, b, s0)
    O1 = orient2d_exact(a, b, s1)
    return _sign(A * O1 - B * O0) * _sign(A - B)


def segment_intersection_kind(a, b, c, d) -> str:
    """Classify closed segments ab and cd: 'none', 'proper' (interiors cross at one point),
    'touch' (they share a point that is an endpoint of at least one of them), or 'overlap'
    (collinear with a common sub-segment of positive length). Exact."""
    o1 = orient2d(a, b, c)
    o2 = orient2d(a, b, d)
    o3 = orient2d(c, d, a)
    o4 = orient2d(c, d, b)
    if o1 == 0 and o2 == 0:
        # collinear: compare projections on the dominant axis
        k = 0 if abs(b[0] - a[0]) + abs(d[0] - c[0]) >= abs(b[1] - a[1]) + abs(d[1] - c[1]) else 1
        lo1, hi1 = sorted((a[k], b[k]))
        lo2, hi2 = sorted((c[k], d[k]))
        lo, hi = max(lo1, lo2), min(hi1, hi2)
        if lo > hi:
            return 'none'
        if lo == hi:
            return 'touch'
        return 'overlap'
    if o1 * o2 > 0 or o3 * o4 > 0:
        return 'none'
    if o1 != 0 and o2 != 0 and o3 != 0 and o4 != 0:
        return 'proper'
    return 'touch'


def cmp_ray_distance(p, direction, seg1, seg2) -> int:
    """Compare where two segments cross the ray p + t*direction (t>0): -1 if seg1 is nearer.

    Both segments must cross the line of the ray (non-parallel). Float filter, exact fallback.
    """
    def t_of(seg):
        a, b = seg
        ex, ey = b[0] - a[0], b[1] - a[1]
        num = (a[0] - p[0]) * ey - (a[1] - p[1]) * ex
        den = direction[0] * ey - direction[1] * ex
        return num / den
    t1, t2 = t_of(seg1), t_of(seg2)
    if abs(t1 - t2) > 1e-9 * (abs(t1) + abs(t2)):
        return -1 if t1 < t2 else 1

    def t_ex(seg):
        a, b = seg
        ex, ey = _F(b[0]) - _F(a[0]), _F(b[1]) - _F(a[1])
        num = (_F(a[0]) - _F(p[0])) * ey - (_F(a[1]) - _F(p[1])) * ex
        den = _F(direction[0]) * ey - _F(direction[1]) * ex
        return num / den
    e1, e2 = t_ex(seg1), t_ex(seg2)
    return (e1 > e2) - (e1 < e2)
