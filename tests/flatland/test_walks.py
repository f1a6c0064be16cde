# SPDX-License-Identifier: GPL-3.0-or-later
"""§2.2 propagation, the walk from u to w (Figure 7's missing step): the batched,
float-filtered :meth:`Propagator.walks` equals the per-link exact :meth:`Propagator.walk`
(every candidate confirmed with rationals) on random degenerate and float scenes, for
every stretch (u, w) a deposit defines (u = the line's endpoint nearest w)."""
from __future__ import annotations

import random
from fractions import Fraction as F

from core import flatland
from core.flatland.backprojection import Geometry, Propagator
from core.flatland.sweep import Sweep

from .gen import random_float_scene
from .test_random_oracle import scene_for


def _queries(sc, res):
    P = sc.endpoints
    out = []
    for d in res.deposits:
        if d.horizon:
            continue
        sg = sc.segments[d.seg]
        te = flatland._exact_t(d, sg.a, sg.b)
        w = (F(sg.a[0]) + te * (F(sg.b[0]) - F(sg.a[0])),
             F(sg.a[1]) + te * (F(sg.b[1]) - F(sg.a[1])))
        vpt = P[d.line[-2]] if len(d.line) >= 2 else (sc.s0 if d.tag[0] == "source0" else sc.s1)
        out.append((d.line[-1], vpt, w))
    return out


def _scenes():
    for seed in range(250):
        yield scene_for(seed)
    rng = random.Random(11)
    n = 0
    while n < 20:
        sc = random_float_scene(rng, 12)
        if sc is not None:
            n += 1
            yield sc


def test_batched_walks_equal_exact_walks():
    n_q = n_hit = 0
    for sc in _scenes():
        sw = Sweep(sc)
        res = sw.run()
        qs = _queries(sc, res)
        if not qs:
            continue
        g = Geometry(sc)
        ref = [Propagator(sw, g).walk(*q) for q in qs]
        got = Propagator(sw, g).walks(qs)
        for a, b in zip(ref, got):
            assert [(x[1], x[2]) for x in a] == [(h.pts, h.src) for h in b]
            assert [x[0] for x in a] == [h.tt for h in b]          # exact crossing order
            assert [x[3] for x in a] == [h.z for h in b]           # exact crossing points
            n_q += 1
            n_hit += len(a)
    assert n_q > 300 and n_hit > 100, (n_q, n_hit)


def test_pairs_window_enumeration_equals_all_pairs():
    """Propagator.pairs (candidates from the radial orders around the source ends, about
    k + n of them) finds exactly the pairs whose line meets the closed source, as the test
    of all n (n - 1) / 2 pairs with exact orientations does, degenerate scenes included
    (endpoints collinear with a source end, on the source line, shared)."""
    rng = random.Random(3)
    scenes = [scene_for(s) for s in range(300)]
    while len(scenes) < 330:
        sc = random_float_scene(rng, 15)
        if sc is not None:
            scenes.append(sc)
    n_pairs = 0
    for sc in scenes:
        sw = Sweep(sc)
        sw.run()
        g = Geometry(sc)
        p = Propagator(sw, g)
        p._recs = None                    # the window enumeration (no sweep records)
        ref = p._pairs_bruteforce()
        got = p.pairs()
        assert got[0].tolist() == ref[0].tolist() and got[1].tolist() == ref[1].tolist()
        # the default, from the sweep's line records: the same pairs
        rec = Propagator(sw, g).pairs()
        assert rec[0].tolist() == ref[0].tolist() and rec[1].tolist() == ref[1].tolist()
        n_pairs += len(ref[0])
    assert n_pairs > 2000


def test_sparse_walk_stage_equals_dense(monkeypatch):
    """Above Propagator.walk_dense_rows lines, walks() first keeps per link the lines with
    both endpoints in the bounding box of (source, u, w); forced here on small scenes, the
    walks are the exact per-link ones."""
    monkeypatch.setattr(Propagator, "walk_dense_rows", -1)
    n_hit = 0
    for k, sc in enumerate(_scenes()):
        if k % 2:
            continue
        sw = Sweep(sc)
        qs = _queries(sc, sw.run())
        if not qs:
            continue
        g = Geometry(sc)
        ref = [Propagator(sw, g).walk(*q) for q in qs]
        got = Propagator(sw, g).walks(qs)
        for a, b in zip(ref, got):
            assert [(x[1], x[2], x[0]) for x in a] == [(h.pts, h.src, h.tt) for h in b]
            n_hit += len(a)
    assert n_hit > 50
