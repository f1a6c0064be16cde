# SPDX-License-Identifier: GPL-3.0-or-later
"""The paper's flatland figures (2-6), reconstructed by hand with concrete coordinates.

The figures are lost; each scene below is built from the text and caption, and its
stated outcome is checked against expectations derived by hand (projections worked out
in the comments) and against the exact oracle.
"""
from __future__ import annotations

from fractions import Fraction as F

import pytest

from core import flatland
from core.flatland.oracle import Oracle

SRC = ((0.0, 10.0), (10.0, 10.0))      # source ab, emitting downward (right of a->b)


def mesh_of(**kw):
    sc = flatland.FlatlandScene(source=kw.pop("source", SRC), emit=kw.pop("emit", "right"), **kw)
    return sc, flatland.compute(sc)


def tags(seg):
    return [(p.t_exact, p.pairs) for p in seg.points]


def agrees_with_oracle(sc, mesh):
    o = Oracle(sc)
    for seg in mesh.segments:
        disc, _, _ = o.discontinuities(seg.id)
        assert [p.t_exact for p in seg.points] == [t for t, _ in disc]
        b = [F(0)] + [p.t_exact for p in seg.points] + [F(1)]
        for c, cell in enumerate(seg.cells):
            assert tuple(cell.tokens) == o.backprojection(seg.id, (b[c] + b[c + 1]) / 2)


def test_figure2_five_regions():
    """Fig. 2: source ab, segment cd; the floor is cut by <ac>,<ad>,<bc>,<bd> into five
    regions; in the middle one two pieces are visible, (a c) and (d b).

    c=(4,5), d=(6,5). On the floor y=0 (x from -20 to 30): <bc> hits x=-2, <bd> x=2,
    <ac> x=8, <ad> x=12 (similar triangles, the lines drop 5 in y per 5 to 10 in y)."""
    sc, m = mesh_of(polylines=[[(4, 5), (6, 5)], [(-20, 0), (30, 0)]])
    c, d = 0, 1
    floor = m.segments[1]
    xs = [p.xy[0] for p in floor.points]
    assert xs == pytest.approx([-2, 2, 8, 12])
    assert [p.pairs for p in floor.points] == [[("source1", c)], [("source1", d)],
                                               [("source0", c)], [("source0", d)]]
    assert len(floor.cells) == 5
    mid = floor.cells[2]
    assert [(p.d0, p.d1) for p in mid.pieces] == [("source0", c), (d, "source1")]
    # at the middle cell's midpoint x=5: c projects to x=3 (s=0.3), d to x=7 (s=0.7)
    assert [x for p in mid.pieces for x in (p.s0, p.s1)] == pytest.approx([0, 0.3, 0.7, 1])
    whole = [("source0", "source1")]
    assert [(p.d0, p.d1) for p in floor.cells[0].pieces] == whole
    assert [(p.d0, p.d1) for p in floor.cells[4].pieces] == whole
    assert m.segments[0].fully_visible and not floor.fully_visible
    agrees_with_oracle(sc, m)


def test_figure3_discontinuity_point_i():
    """Fig. 3: a part of the source seen through the gap between d and e vanishes when the
    viewpoint crosses <de>; i is the discontinuity point.

    d=(5,6) ends a segment going left, e=(6,3) starts one going right. From the floor
    point u=(6.5,0) the source piece between d's projection (x=4) and e's (x=4.83) is
    visible; from v=(7.5,0) nothing passes the gap. <de> has slope -3: it meets the floor
    at i=(7,0)."""
    sc, m = mesh_of(polylines=[[(-5, 6), (5, 6)], [(6, 3), (16, 3)], [(-10, 0), (30, 0)]])
    d, e = 1, 2
    floor = m.segments[2]
    pts = [p for p in floor.points if p.pairs == [(d, e)]]
    assert len(pts) == 1 and pts[0].xy == pytest.approx((7, 0))
    ti = pts[0].t_exact
    assert ti == F(17, 40)                       # (7 - (-10)) / 40
    k = [p.t_exact for p in floor.points].index(ti)
    before, after = floor.cells[k], floor.cells[k + 1]
    assert (d, e) in [(p.d0, p.d1) for p in before.pieces]
    assert (d, e) not in [(p.d0, p.d1) for p in after.pieces]
    o = Oracle(sc)
    assert o.backprojection(2, F(33, 80))[-2:] == (("s", d), ("e", e))     # u, x = 6.5
    agrees_with_oracle(sc, m)


def test_figure4_initial_deposit_on_gh():
    """Fig. 4: with p at the source's first endpoint, adjacent regions whose topmost
    segments differ put a discontinuity point on the farther one (gh), where the ray from
    p through the near segment's endpoint f meets it.

    ef = (1,7)-(3,7), gh = (-2,2)-(8,2); the ray from a=(0,10) through f=(3,7) meets gh at
    (8,2)? no: it drops 3 per 3 in x, so it reaches y=2 at x=8 -- use gh up to x=9."""
    sc, m = mesh_of(polylines=[[(1, 7), (3, 7)], [(-2, 2), (9, 2)]])
    f = 1
    gh = m.segments[1]
    dep = [p for p in gh.points if p.pairs == [("source0", f)]]
    assert len(dep) == 1 and dep[0].xy == pytest.approx((8, 2))
    assert m.segments[0].fully_visible
    agrees_with_oracle(sc, m)


# Fig. 5: u=(0,6), v=(0,3) on the vertical line x=0, which meets the source at its middle;
# the bottom segment R (y=0) crosses the line at w=(0,0), t = 1/2.
U, V = (0, 6), (0, 3)
R = [(-20, 0), (20, 0)]
SRC5 = ((-10.0, 10.0), (10.0, 10.0))
CASES = {
    # name: (polylines besides R, deposit expected on R at w with tag (u, v))
    "i_same_side": ([[U, (-3, 6.5)], [V, (-3, 2.5)]], True),
    "ii_opposite_sides": ([[U, (-3, 6.5)], [V, (3, 2.6)]], True),
    "iii_joined_same_side": ([[(-3, 6.5), U, V, (-3, 2.5)]], True),
    "iv_joined_opposite_sides": ([[(-3, 6.5), U, V, (3, 2.6)]], False),
    "v_u_edges_both_sides": ([[(-3, 6.5), U, (3, 6.6)], [V, (-3, 2.5)]], False),
    "vi_segment_above_u": ([[U, (-3, 6.5)], [V, (-3, 2.5)], [(-1, 8.1), (1.1, 8)]], False),
    "vii_segment_between": ([[U, (-3, 6.5)], [V, (3, 2.6)], [(-1, 4.6), (1.1, 4.5)]], False),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_figure5_cases(name):
    lines, expected = CASES[name]
    sc, m = mesh_of(source=SRC5, polylines=lines + [R])
    P = sc.endpoints
    u, v = P.index((0.0, 6.0)), P.index((0.0, 3.0))
    floor = m.segments[-1]
    at_w = [p for p in floor.points if p.t_exact == F(1, 2)]
    # no other line through two endpoints passes through w (coordinates chosen so)
    assert [ln for ln in Oracle(sc).candidate_lines()
            if (ln[2][0] - 0) * (ln[3][1] - 0) - (ln[2][1] - 0) * (ln[3][0] - 0) == 0
            ] == [ln for ln in Oracle(sc).candidate_lines() if {ln[0], ln[1]} == {u, v}]
    if expected:
        assert len(at_w) == 1 and at_w[0].pairs == [(u, v)], tags(floor)
    else:
        assert not at_w, tags(floor)
    agrees_with_oracle(sc, m)


def classify(before, after):
    """'replace' (one delimiter replaced), 'appear' / 'disappear' (a piece), or None."""
    if len(before) == len(after):
        diff = [(x, y) for x, y in zip(before, after) if x != y]
        return "replace" if len(diff) == 1 else None
    if len(after) == len(before) + 2:
        return "appear"
    if len(after) == len(before) - 2:
        return "disappear"
    return None


def test_figure6_backprojections_and_fully_visible():
    """Fig. 6: source ab, cd fully visible, ef not; along the bottom segment the four
    update rules of §2.2 occur: <df> replaces d by f or back (same side, off the source),
    <de> makes the piece (d e) appear/disappear (opposite sides), <bf> makes a piece
    (f b) appear (same side, b on the source), <be> replaces b by e (opposite sides, b on
    the source); <ac> takes the piece (a c) away on ef.

    c=(3,7), d=(5,7), e=(4.5,4), f=(8,4.5), bottom y=0 from x=-10 to 20."""
    sc, m = mesh_of(polylines=[[(3, 7), (5, 7)], [(4.5, 4), (8, 4.5)], [(-10, 0), (20, 0)]])
    c, d, e, f = 0, 1, 2, 3
    cd, ef, bottom = m.segments
    assert cd.fully_visible and not ef.fully_visible and not bottom.fully_visible
    assert [(x.d0, x.d1) for x in cd.cells[0].pieces] == [("source0", "source1")]
    kinds = {}
    for k, p in enumerate(bottom.points):
        for pair in p.pairs:
            kinds[pair] = classify(bottom.cells[k].tokens, bottom.cells[k + 1].tokens)
    assert kinds[(d, f)] == "replace"
    assert kinds[(d, e)] == "disappear"
    assert kinds[("source1", f)] == "appear"
    assert kinds[("source1", e)] == "replace"
    k = [p.pairs for p in ef.points].index([("source0", c)])
    assert classify(ef.cells[k].tokens, ef.cells[k + 1].tokens) == "disappear"
    # every cell has its own backprojection; all agree with the oracle
    agrees_with_oracle(sc, m)


def test_literal_definition_vs_cases_iv_v():
    """Read literally, §2's definition ("a line through two endpoints that meets the source
    without intersecting any segment between them and the source") would put a point at w
    in case v, where the paper itself deposits none: the backprojection does not change.
    Our points are the changes of the backprojection; the oracle confirms both sides equal."""
    lines, _ = CASES["v_u_edges_both_sides"]
    sc, m = mesh_of(source=SRC5, polylines=lines + [R])
    o = Oracle(sc)
    P = sc.endpoints
    u, v = P.index((0.0, 6.0)), P.index((0.0, 3.0))
    (ln,) = [x for x in o.candidate_lines() if {x[0], x[1]} == {u, v}]
    floor = len(sc.segments) - 1
    assert o.line_unobstructed((F(0), F(0)), *ln, floor)
    eps = F(1, 10 ** 6)
    assert o.backprojection(floor, F(1, 2) - eps) == o.backprojection(floor, F(1, 2) + eps)
