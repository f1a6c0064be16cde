# SPDX-License-Identifier: GPL-3.0-or-later
"""Figure 7 (§2.2): propagating the backprojection from the cell C_u next to u to the
cell C_w next to w by updating it across the discontinuity lines through u, in radial
order around u: <ua>, then <ub>; crossing lines above u changes nothing.

Scene (source y=20, x in [-10, 10], emitting downward): u=(0,0) ends C_u's segment
u-(3,-1); v=(0,4) with an edge to the left, so <uv> (x=0) deposits w=(0,-6) on the floor;
a=(2,5) (segment to (5,9), which also hides source1 from u) and b=(1,6) (segment to
b'=(0.5,7)). Rotating counter-clockwise around u from above C_u's segment, the viewpoint
crosses every line through u above u (no change), then below u: <u source1> (blocked
between u and the source: no change), <ua> at 248 degrees, <ub> at 260.5 degrees, <ub'>
at 265.9 degrees (b's segment's other end; the figure does not show one), and reaches
<uv> at 270 degrees, just left of it: the side of C_w.
"""
from __future__ import annotations

import math
from fractions import Fraction as F

from core import flatland
from core.flatland.backprojection import line_update
from core.flatland.oracle import Oracle
from core.flatland.sweep import Sweep


def test_figure7_propagation_order():
    sc = flatland.FlatlandScene(
        source=((-10.0, 20.0), (10.0, 20.0)), emit="right",
        polylines=[[(0, 0), (3, -1)], [(0, 4), (-2, 4.5)], [(2, 5), (5, 9)],
                   [(1, 6), (0.5, 7)], [(-20, -6), (20, -6)]])
    P = sc.endpoints
    u, v, a, b = (P.index(p) for p in ((0.0, 0.0), (0.0, 4.0), (2.0, 5.0), (1.0, 6.0)))
    o = Oracle(sc)
    rho = F(1, 1000)

    def around(deg):
        r = math.radians(deg)
        return (F(math.cos(r)) * rho, F(math.sin(r)) * rho)

    B = {deg: o.backprojection_at(around(deg), -1)
         for deg in (345, 30, 100, 200, 246, 255, 265, 269.5)}
    b2 = P.index((0.5, 7.0))
    # C_u: on u's own segment next to u
    bcu = o.backprojection(0, F(1, 10000))
    assert bcu == B[345] == B[30] == B[100] == B[200] == B[246]   # nothing changes above u
    assert B[246] != B[255] != B[265] != B[269.5]                  # <ua>, <ub>, <ub'>

    sw = Sweep(sc)
    sw.run()
    # engine updates, in Figure 7's order
    t = line_update(sw, [u], ("src", sc.s1), B[200], around(200))
    assert t == B[246]
    t = line_update(sw, [a, u], ("event", a, u), t, around(246))
    assert t == B[255]
    t = line_update(sw, [b, u], ("event", b, u), t, around(255))
    assert t == B[265]
    t = line_update(sw, [b2, u], ("event", b2, u), t, around(265))
    assert t == B[269.5]
    # ... which is the backprojection of C_w, the floor cell left of w on the other side of
    # <uv> from C_u (C_u's segment lies right of x = 0)
    m = flatland.compute(sc)
    floor = m.segments[-1]
    k = [p.t_exact for p in floor.points].index(F(1, 2))
    assert floor.points[k].pairs == [(v, u)]
    assert tuple(floor.cells[k].tokens) == t


def test_figure7_compute_propagates_via_ua_ub():
    """compute(), forced to reach the floor through the <vu> link of Figure 7, starts from
    C_u (u's segment, a direct seed here) and turns counter-clockwise (into the segment's
    lit side) over the top of u. <u source1> is crossed first (blocked between u and the
    source: the segment's cell already lacks that part), then the lines that change the
    backprojection are <ua>, <ub> and <ub'>, in this order; the result is C_w (oracle)."""
    sc = flatland.FlatlandScene(
        source=((-10.0, 20.0), (10.0, 20.0)), emit="right",
        polylines=[[(0, 0), (3, -1)], [(0, 4), (-2, 4.5)], [(2, 5), (5, 9)],
                   [(1, 6), (0.5, 7)], [(-20, -6), (20, -6)]])
    P = sc.endpoints
    u, v, a, b = (P.index(p) for p in ((0.0, 0.0), (0.0, 4.0), (2.0, 5.0), (1.0, 6.0)))
    b2 = P.index((0.5, 7.0))
    m = flatland.compute(sc, verify=True,
                         link_filter=lambda s, uu, T, tag: s != 4 or tag == (v, u))
    tr = m.trace[4]
    assert tr["seed"] == "link" and tr["u"] == u and tr["T"] == 0 and tr["rot"] == 1
    changed = [pts for pts, src, ch in tr["rotation"] if ch]
    assert changed == [(a, u), (b, u), (b2, u)]
    floor = m.segments[4]
    k = [p.t_exact for p in floor.points].index(F(1, 2))
    assert tr["cell"] == k
    o = Oracle(sc)
    bnd = [F(0)] + [p.t_exact for p in floor.points] + [F(1)]
    assert tuple(floor.cells[k].tokens) == o.backprojection(4, (bnd[k] + bnd[k + 1]) / 2)
