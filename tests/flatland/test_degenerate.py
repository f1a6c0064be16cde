# SPDX-License-Identifier: GPL-3.0-or-later
"""Each documented degeneracy decision (sweep.py docstring), checked by hand and oracle."""
from __future__ import annotations

from fractions import Fraction as F

import pytest

from core import flatland
from core.flatland.oracle import Oracle

from .test_paper_figures import agrees_with_oracle

SRC = ((-10.0, 10.0), (10.0, 10.0))
FLOOR = [(-30, 0), (30, 0)]


def run(**kw):
    sc = flatland.FlatlandScene(source=kw.pop("source", SRC), emit=kw.pop("emit", "right"), **kw)
    m = flatland.compute(sc)
    agrees_with_oracle(sc, m)
    return sc, m


def test_three_collinear_endpoints_one_point_canonical_tag():
    """u1=(0,7), u2=(0,5), u3=(0,3) on x=0, each with an edge to the left: crossing x=0
    on the floor replaces one delimiter by another; one point, tag (nearest, farthest)."""
    sc, m = run(polylines=[[(0, 7), (-2, 7.3)], [(0, 5), (-2, 5.2)], [(0, 3), (-2, 3.1)], FLOOR])
    P = sc.endpoints
    u1, u2, u3 = P.index((0.0, 7.0)), P.index((0.0, 5.0)), P.index((0.0, 3.0))
    floor = m.segments[-1]
    (pt,) = [p for p in floor.points if p.t_exact == F(1, 2)]
    assert pt.pairs == [(u1, u3)]
    assert pt.lines == [(u1, u2, u3)]
    assert m.swaps >= m.events


def test_simultaneous_events_on_two_lines():
    """Two lines through the same source point (0,10): x=0 through (0,6),(0,3) and the
    line of slope 1 through (-4,6),(-7,3). Both are processed at the same s*."""
    sc, m = run(polylines=[[(0, 6), (-2, 6.3)], [(0, 3), (-2, 3.2)],
                           [(-4, 6), (-4.5, 7)], [(-7, 3), (-7.5, 4)], FLOOR])
    floor = m.segments[-1]
    xs = sorted(round(p.xy[0], 9) for p in floor.points)
    assert 0.0 in xs and -10.0 in xs      # slope-1 line meets y=0 at x=-10


def test_endpoints_on_source_line_and_crossing_it():
    """An endpoint exactly on the source line outside the source (12,10) and a segment
    crossing the source line beyond the source: the part behind is dark, with a point
    tagged (source0, source1) where it crosses -- if the lit side sees anything there."""
    sc, m = run(polylines=[[(-12, 10), (-16, 6)], [(14, 6), (16, 12)], FLOOR])
    cross = m.segments[1]
    (h,) = [p for p in cross.points if p.pairs == [("source0", "source1")]]
    assert h.t_exact == F(2, 3)           # y = 6 + 6t = 10
    assert cross.cells[-1].pieces == []
    assert not cross.fully_visible


def test_segment_parallel_to_source():
    """A segment parallel to the source never swaps its own two rays."""
    sc, m = run(polylines=[[(-2, 5), (2, 5)], FLOOR])
    assert m.segments[0].fully_visible
    assert all((0, 1) not in p.pairs and (1, 0) not in p.pairs for p in m.segments[1].points)


def test_shared_endpoints_polygon():
    """A triangle: shared vertices get one id each; its lower edges are hidden by its top."""
    sc, m = run(polygons=[[(-2, 6), (2, 6), (0, 3)]], polylines=[FLOOR])
    assert len(sc.endpoints) == 5
    top, right, left = m.segments[:3]
    assert top.fully_visible and not right.fully_visible and not left.fully_visible


def test_lines_through_source_endpoints_only():
    """A single segment: every point comes from a line through a source endpoint."""
    sc, m = run(polylines=[[(-1, 5), (1, 5)], FLOOR])
    for p in m.segments[1].points:
        assert p.pairs[0][0] in ("source0", "source1")


def test_point_obstacle_appears_but_does_not_block():
    sc_with, m_with = run(polylines=[FLOOR], points=[(0, 5)])
    sc_wo, m_wo = run(polylines=[FLOOR])
    floor = m_with.segments[0]
    e = sc_with.point_ids[0]
    # below the point the source is split at the point's projection ...
    mid = [c for c in floor.cells if any(p.d1 == e for p in c.pieces)]
    assert mid
    for c in mid:
        assert sum(p.s1 - p.s0 for p in c.pieces) == pytest.approx(1.0)
    # ... and the point's lines through source0/source1 are the only discontinuities
    assert sorted(p.pairs[0] for p in floor.points) == [("source0", e), ("source1", e)]
    assert m_wo.segments[0].fully_visible


def test_grazing_segment_receives_but_does_not_block():
    sc, m = run(polylines=[[(-1, 6), (1, 6)]], grazing=[[(-8, 3), (8, 3)], FLOOR])
    graz, floor = m.segments[1], m.segments[2]
    assert graz.points and not graz.blocking
    # the floor is shadowed by the blocking segment only: its points come from (-1,6),(1,6)
    # and the grazing endpoints (markers), never from a shadow of the grazing segment
    o = Oracle(sc)
    assert o.backprojection(2, F(1, 2))[0] == ("s", "source0")


@pytest.mark.parametrize("emit", ["left", "right"])
def test_emit_side_mirror(emit):
    """The same scene emitted to the left by reversing the source gives mirrored params."""
    segs = [[(-1, 5), (1, 6)], [(2, 3), (4, 2)], FLOOR]
    src = SRC if emit == "right" else (SRC[1], SRC[0])
    sc, m = run(source=src, emit=emit, polylines=segs)
    sc2, m2 = run(polylines=segs)
    t1 = [p.t_exact for p in m.segments[2].points]
    t2 = [p.t_exact for p in m2.segments[2].points]
    assert t1 == t2
    for c1, c2 in zip(m.segments[2].cells, m2.segments[2].cells):
        got = ([1 - x for p in reversed(c1.pieces) for x in (p.s1, p.s0)] if emit == "left"
               else [x for p in c1.pieces for x in (p.s0, p.s1)])
        assert got == pytest.approx([x for p in c2.pieces for x in (p.s0, p.s1)])


def test_behind_source_ignored():
    """Segments wholly behind the source line neither block nor receive."""
    sc, m = run(polylines=[[(-5, 12), (5, 12)], FLOOR])
    assert m.segments[0].cells[0].pieces == [] and not m.segments[0].fully_visible
    assert m.segments[1].fully_visible
