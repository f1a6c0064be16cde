# SPDX-License-Identifier: GPL-3.0-or-later
"""The sweep + backprojections against the exact brute-force oracle on random scenes.

Proves, for 1000 small random scenes (integer-grid scenes built to be degenerate, plus
float scenes): the discontinuity points equal the oracle's set exactly (rational t), their
tags are canonical lines through the point, every cell's backprojection equals the
oracle's at random interior rational points (cell constancy), adjacent cells differ
(minimality), and fully_visible agrees with the oracle.
"""
from __future__ import annotations

import random
from fractions import Fraction as F

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from core import flatland
from core.flatland import strip_markers
from core.flatland.oracle import Oracle

from .gen import random_float_scene, random_grid_scene

WHOLE = (("s", "source0"), ("e", "source1"))


def scene_for(seed: int):
    """A valid random scene for the seed (redraws until the generator yields one)."""
    rng = random.Random(seed)
    for _ in range(200):
        if seed % 4 == 3:
            sc = random_float_scene(rng, rng.randint(2, 6))
        else:
            sc = random_grid_scene(rng, n_objs=rng.randint(1, 6), grid=rng.choice([4, 6, 8]))
        if sc is not None:
            return sc
    raise AssertionError("generator failed")


def check_against_oracle(sc, rng, n_probe=3):
    mesh = flatland.compute(sc)
    o = Oracle(sc)
    lines = o.candidate_lines()
    for seg in mesh.segments:
        disc, _, _ = o.discontinuities(seg.id, lines)
        assert [p.t_exact for p in seg.points] == [t for t, _ in disc], f"segment {seg.id}"
        for p, (t, tags) in zip(seg.points, disc):
            assert p.pairs and set(p.pairs) <= tags, (seg.id, p.pairs, tags)
            assert p.t == float(t)
            # each point also lies on a line of the paper's literal definition
            w = (F(seg.a[0]) + t * (F(seg.b[0]) - F(seg.a[0])),
                 F(seg.a[1]) + t * (F(seg.b[1]) - F(seg.a[1])))
            assert any(o.line_unobstructed(w, *ln, seg.id) for ln in lines
                       if (ln[2][0] - w[0]) * (ln[3][1] - w[1]) == (ln[2][1] - w[1]) * (ln[3][0] - w[0])
                       and o.canonical_tag(w, ln) in p.pairs)
        bounds = [F(0)] + [p.t_exact for p in seg.points] + [F(1)]
        assert len(seg.cells) == len(bounds) - 1
        oracle_cells = []
        for c, (t0, t1) in enumerate(zip(bounds, bounds[1:])):
            cell = seg.cells[c]
            ref = o.backprojection(seg.id, (t0 + t1) / 2)
            assert tuple(cell.tokens) == ref, (seg.id, c)
            for _ in range(n_probe):
                u = F(rng.randint(1, 999), 1000)
                assert o.backprojection(seg.id, t0 + u * (t1 - t0)) == ref, (seg.id, c, u)
            # pieces: delimiters as tokens, numbers increasing inside [0, 1]
            assert [(pc.d0, pc.d1) for pc in cell.pieces] == \
                [(ref[i][1], ref[i + 1][1]) for i in range(0, len(ref), 2)]
            for pc in cell.pieces:
                assert -1e-9 <= pc.s0 <= pc.s1 + 1e-9 and pc.s1 <= 1 + 1e-9
            oracle_cells.append(ref)
        for x, y in zip(oracle_cells, oracle_cells[1:]):
            assert x != y, f"segment {seg.id}: adjacent cells equal"
        ofv = all(strip_markers(r) == WHOLE for r in oracle_cells)
        assert seg.fully_visible == ofv, seg.id
    return mesh


@pytest.mark.slow
@settings(max_examples=1000, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(st.integers(min_value=0, max_value=2**31))
def test_random_scenes_match_oracle(seed):
    check_against_oracle(scene_for(seed), random.Random(seed))


def test_generator_is_degenerate():
    """The grid scenes really contain the degeneracies the random test must cover."""
    from core.predicates import orient2d
    coll = shared = online = 0
    for seed in range(400):
        sc = scene_for(seed)
        if sc is None or seed % 4 == 3:
            continue
        P = sc.endpoints
        ids = [e for sg in sc.segments for e in (sg.a_id, sg.b_id)]
        if len(ids) != len(set(ids)):
            shared += 1
        if any(orient2d(sc.s0, sc.s1, p) == 0 for p in P):
            online += 1
        pts = list(P) + [sc.s0, sc.s1]
        if any(orient2d(pts[i], pts[j], pts[k]) == 0 for i in range(len(pts))
               for j in range(i + 1, len(pts)) for k in range(j + 1, len(pts))):
            coll += 1
    assert coll > 50 and shared > 20 and online > 20, (coll, shared, online)
