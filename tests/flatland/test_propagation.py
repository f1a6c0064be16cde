# SPDX-License-Identifier: GPL-3.0-or-later
"""§2.2 segment-to-segment propagation (compute's default seeding) against direct seeding
and the exact oracle; reachability by hand; the free-space walk from u to w.

Independent references: ``seeding="direct"`` (tested against exact ``direct_tokens`` in
test_seeder.py) and the exact rational oracle (core/flatland/oracle.py)."""
from __future__ import annotations

import random
from fractions import Fraction as F

from core import flatland
from core.flatland.oracle import Oracle

from .test_paper_figures import agrees_with_oracle
from .test_random_oracle import scene_for

SRC = ((-10.0, 10.0), (10.0, 10.0))
FLOOR = [(-30, 0), (30, 0)]


def test_propagated_equals_direct_on_random_and_degenerate_scenes():
    """600 random scenes (3 in 4 degenerate integer-grid scenes): every cell's tokens are
    the same with both seedings, and verify=True checks each propagated seed against the
    direct one as it is made. The propagation must really run (links, rotation and walk
    updates that change the backprojection)."""
    n_prop = n_walk = n_rot = 0
    for seed in range(600):
        sc = scene_for(seed)
        m = flatland.compute(sc, verify=True)
        ref = flatland.compute(sc, seeding="direct")
        assert m.seeding == "propagate" and ref.seeding == "direct"
        for a, b in zip(m.segments, ref.segments):
            assert [c.tokens for c in a.cells] == [c.tokens for c in b.cells], (seed, a.id)
            assert a.fully_visible == b.fully_visible
        n_prop += m.propagated_seeds
        for tr in m.trace.values():
            if tr["seed"] == "link":
                n_walk += sum(1 for x in tr["walk"] if x[2])
                n_rot += sum(1 for x in tr["rotation"] if x[2])
        assert ref.propagated_seeds == 0
    assert n_prop > 100 and n_walk > 10 and n_rot > 50, (n_prop, n_walk, n_rot)


def test_float_scene_propagation_matches_oracle():
    rng = random.Random(5)
    from .gen import random_float_scene
    done = 0
    while done < 40:
        sc = random_float_scene(rng, 7)
        if sc is None:
            continue
        m = flatland.compute(sc, verify=True)
        agrees_with_oracle(sc, m)
        done += 1


def test_no_direct_seeds_when_every_segment_is_reachable():
    """A fully visible bar at y=5 and a chain of segments below: every discontinuity point
    of the lower segments lies on a line through a bar endpoint or an endpoint of an
    already reached segment, whose lit side faces the source; no direct seed is needed."""
    scenes = [
        [[(-1, 5), (1, 5)], FLOOR],
        [[(-1, 5), (1, 5)], [(2, 3), (6, 2.5)], FLOOR],
        [[(-1, 5), (1, 5)], [(2, 3), (6, 2.5)], [(-6, 2), (-3, 2.5)], FLOOR],
    ]
    for pl in scenes:
        sc = flatland.FlatlandScene(source=SRC, emit="right", polylines=pl)
        m = flatland.compute(sc, verify=True)
        agrees_with_oracle(sc, m)
        assert m.direct_seeds == 0
        assert m.fully_visible_seeds == 1 and m.propagated_seeds == len(pl) - 1
        assert m.trace[0]["seed"] == "whole"
        assert all(m.trace[k]["seed"] == "link" for k in range(1, len(pl)))


def test_unreachable_segments_are_seeded_directly_and_counted():
    """A segment wholly in the shadow of a lower-lying one has no discontinuity point and is
    not fully visible: nothing links to it, it is seeded directly. A segment whose line
    crosses the source (vertical post) takes no part in propagation either."""
    sc = flatland.FlatlandScene(source=SRC, emit="right",
                                polylines=[[(-5, 5), (5, 5)], [(-1, 3), (1, 3)],
                                           [(8, 1), (8, 4)], FLOOR])
    m = flatland.compute(sc, verify=True)
    agrees_with_oracle(sc, m)
    assert m.trace[1]["seed"] == "direct" and m.trace[2]["seed"] == "direct"
    assert m.direct_seeds == 2


def test_free_space_line_crossing_the_stretch_u_w_is_needed():
    """Figure 7's u=(0,0) (segment to (3,-1)), v=(0,4) (edge to the left), floor y=-6 so
    <vu> gives w=(0,-6). Two endpoints x1=(-4.8,10.8), x2=(-4,8.5) on the line through
    z=(0,-3) and the source point (-8,20), each with an edge to the left (same side): the
    line crosses the free stretch (u, w) at z, unobstructed, and there one delimiter
    replaces the other. The backprojection beside the ray u->w next to u (what turning
    around u gives) differs from the one next to w, and compute -- forced to use the
    <vu> link -- walks across that line and gets the oracle's cell."""
    sc = flatland.FlatlandScene(
        source=((-10.0, 20.0), (10.0, 20.0)), emit="right",
        polylines=[[(0, 0), (3, -1)], [(0, 4), (-2, 4.5)], [(-4.8, 10.8), (-6.8, 10.8)],
                   [(-4, 8.5), (-6, 8.5)], [(-20, -6), (20, -6)]])
    P = sc.endpoints
    u, v = P.index((0.0, 0.0)), P.index((0.0, 4.0))
    x1, x2 = P.index((-4.8, 10.8)), P.index((-4.0, 8.5))
    o = Oracle(sc)
    eps = F(1, 10 ** 6)
    near_u = o.backprojection_at((-eps, -F(1, 1000)), -1)
    near_w = o.backprojection_at((-eps, F(-6) + F(1, 1000)), -1)
    assert near_u != near_w
    m = flatland.compute(sc, verify=True,
                         link_filter=lambda s, uu, T, tag: s != 4 or tag == (v, u))
    agrees_with_oracle(sc, m)
    tr = m.trace[4]
    assert tr["seed"] == "link" and tr["u"] == u and tr["line"] == (v, u)
    assert ((x1, x2), None, True) in tr["walk"]
    floor = m.segments[4]
    k = [p.t_exact for p in floor.points].index(F(1, 2))
    assert tr["point"] == k and tr["cell"] == k      # the cell left of w (x < 0)
    assert tuple(floor.cells[k].tokens) == near_w
