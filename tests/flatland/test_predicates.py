# SPDX-License-Identifier: GPL-3.0-or-later
"""Filtered predicates agree with exact rational arithmetic on near-degenerate input."""
from __future__ import annotations

import random
from fractions import Fraction as F

from core.predicates import (line_source_param, line_source_param_exact, orient2d, orient2d_val,
                             orient2d_exact, orient_at_line_point)


def exact_sign(a, b, c):
    v = (F(b[0]) - F(a[0])) * (F(c[1]) - F(a[1])) - (F(b[1]) - F(a[1])) * (F(c[0]) - F(a[0]))
    return (v > 0) - (v < 0)


def near_collinear(rng):
    a = (rng.uniform(-1e3, 1e3), rng.uniform(-1e3, 1e3))
    b = (rng.uniform(-1e3, 1e3), rng.uniform(-1e3, 1e3))
    t = rng.uniform(-2, 3)
    c = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
    k = rng.choice([0, 1, 2, 3])
    c = (c[0] + k * 1e-13 * rng.choice([-1, 1]), c[1])
    return a, b, c


def test_orient2d_exact_on_near_degenerate():
    rng = random.Random(5)
    zeros = 0
    for _ in range(3000):
        a, b, c = near_collinear(rng)
        s = exact_sign(a, b, c)
        zeros += s == 0
        assert orient2d(a, b, c) == s
        assert orient2d_exact(a, b, c) == (F(b[0]) - F(a[0])) * (F(c[1]) - F(a[1])) - \
            (F(b[1]) - F(a[1])) * (F(c[0]) - F(a[0]))
    assert orient2d((0, 0), (1, 1), (3, 3)) == 0 and orient2d((0, 0), (1, 0), (0, 1)) == 1


def test_line_source_param_bound_contains_exact():
    rng = random.Random(6)
    s0, s1 = (0.1, 10.0), (9.7, 10.3)
    for _ in range(2000):
        u = (rng.uniform(-5, 15), rng.uniform(0, 9.9))
        v = (u[0] + rng.uniform(-1, 1) * 10 ** rng.randint(-12, 0), u[1] - rng.uniform(1e-9, 3))
        r = line_source_param(u, v, s0, s1)
        ex = line_source_param_exact(u, v, s0, s1)
        if ex is None:
            assert r is None
            continue
        s, err = r
        assert abs(F(s) - ex) <= F(err)


def test_orient_at_line_point_matches_rational():
    rng = random.Random(7)
    s0, s1 = (0.0, 10.0), (10.0, 10.0)
    for _ in range(1500):
        u = (rng.randint(0, 10), rng.randint(0, 9))
        v = (rng.randint(-10, 20), rng.randint(-10, 8))
        if u[1] == v[1]:
            continue
        a = (rng.randint(-10, 20) + 0.5 * rng.randint(0, 1), rng.randint(-10, 9))
        b = (rng.randint(-10, 20), rng.randint(-10, 9))
        if a == b:
            continue
        s = line_source_param_exact(u, v, s0, s1)
        p = (F(s0[0]) + s * (F(s1[0]) - F(s0[0])), F(s0[1]) + s * (F(s1[1]) - F(s0[1])))
        assert orient_at_line_point(a, b, u, v, s0, s1) == exact_sign(a, b, p)


def test_cross_height_filter_matches_exact_crossings():
    """sweep._cross_order (filtered heights of line/segment crossings, §2.1 grazing
    receivers) equals the comparison of the exactly constructed crossing points, on
    near-degenerate input (segments whose crossings with L nearly or exactly coincide)."""
    from types import SimpleNamespace

    from core.flatland.sweep import _cross_order
    rng = random.Random(11)
    ties = 0
    for _ in range(3000):
        S0 = (rng.choice([0.0, rng.uniform(-2, 0)]), 5.0)
        S1 = (rng.uniform(1, 3), rng.choice([5.0, rng.uniform(4, 6)]))
        sigma = rng.choice([1, -1])
        L0 = (rng.randint(-4, 4) * 0.5, rng.randint(-4, 4) * 0.5)
        L1 = (L0[0] + rng.randint(1, 4) * 0.5, L0[1] + rng.randint(-4, 4) * 0.5)
        segs, P = [], []
        for _k in range(2):
            # a crossing point on L (shared by both segments half the time), segment through it
            t = rng.choice([0.5, 1.5, rng.uniform(-1, 2)])
            c = (L0[0] + t * (L1[0] - L0[0]), L0[1] + t * (L1[1] - L0[1]))
            dv = (rng.uniform(-1, 1), rng.uniform(-1, 1))
            u = rng.choice([0.5, rng.uniform(0.1, 0.9)])
            a = (c[0] - u * dv[0], c[1] - u * dv[1])
            b = (a[0] + dv[0], a[1] + dv[1])
            segs.append(SimpleNamespace(a=a, b=b, a_id=len(P), b_id=len(P) + 1))
            P += [a, b]

        def o_ex(p, q, r):
            return (F(q[0]) - F(p[0])) * (F(r[1]) - F(p[1])) - \
                (F(q[1]) - F(p[1])) * (F(r[0]) - F(p[0]))

        def h(sg):
            A, B = o_ex(L0, L1, sg.a), o_ex(L0, L1, sg.b)
            t = A / (A - B)
            X = (F(sg.a[0]) + t * (F(sg.b[0]) - F(sg.a[0])),
                 F(sg.a[1]) + t * (F(sg.b[1]) - F(sg.a[1])))
            return sigma * o_ex(S0, S1, X)
        if any(o_ex(L0, L1, sg.a) == o_ex(L0, L1, sg.b) for sg in segs):
            continue
        sw = SimpleNamespace(src_orient=[orient2d_val(S0, S1, p) for p in P], S0=S0, S1=S1,
                             sc=SimpleNamespace(segments=segs, sigma=sigma),
                             seg_xy={0: (segs[0].a, segs[0].b), 1: (segs[1].a, segs[1].b)})
        hg, hx = h(segs[0]), h(segs[1])
        ties += hg == hx
        assert _cross_order({"L0": L0, "L1": L1}, sw, 0, 1) == (-1 if hg < hx else 1)
    assert ties > 20, ties
