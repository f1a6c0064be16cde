# SPDX-License-Identifier: GPL-3.0-or-later
"""The sweep's per-line records (Sweep.line_recs) and what §2.2 builds on them.

* Each record (pts, src, X, n0) against an exact brute force: the line's endpoints are
  every emit-side endpoint on it (nearest to p* first), X is the nearest blocking
  segment (not incident to pts) crossing the ray from p* through pts, n0 the number of
  pts nearer to p* than X; every line through two emit-side endpoints meeting the closed
  source has exactly one record.
* The Propagator's case-vi decisions from the records equal those from the per-line
  crosser search (``Propagator.use_records = False``): the lines around every endpoint
  and the walks of every deposit's stretch.
* Vertex links (turning around an endpoint shared by two segments) on polyline scenes:
  every propagated seed is checked against the direct one (verify=True) and the cells
  against the exact oracle."""
from __future__ import annotations

import random
from fractions import Fraction as F

from core import flatland
from core.flatland.backprojection import Geometry, Propagator
from core.flatland.sweep import Sweep
from core.predicates import line_source_param_exact, orient2d_exact

from .gen import random_float_scene
from .test_paper_figures import agrees_with_oracle
from .test_random_oracle import scene_for
from .test_walks import _queries


def _scenes(n_grid=200, n_float=20, seed=11):
    for s in range(n_grid):
        yield scene_for(s)
    rng = random.Random(seed)
    n = 0
    while n < n_float:
        sc = random_float_scene(rng, 10)
        if sc is not None:
            n += 1
            yield sc


def _sgn(v):
    return (v > 0) - (v < 0)


def _check_record(sc, sw, rec):
    pts, src, X, n0 = rec
    P = sc.endpoints
    S0, S1 = sc.s0, sc.s1
    if src is None:
        s = line_source_param_exact(P[pts[0]], P[pts[-1]], S0, S1)
        assert s is not None and 0 < s < 1
    else:
        s = F(0) if src == "source0" else F(1)
    ps = (F(S0[0]) + s * (F(S1[0]) - F(S0[0])), F(S0[1]) + s * (F(S1[1]) - F(S0[1])))
    q = (F(P[pts[-1]][0]), F(P[pts[-1]][1]))
    dx, dy = q[0] - ps[0], q[1] - ps[1]

    def lam(p):                          # parameter along p* -> q of a point on the line
        return ((F(p[0]) - ps[0]) * dx + (F(p[1]) - ps[1]) * dy) / (dx * dx + dy * dy)
    on = [e for e in range(len(P)) if sw.cls[e] > 0 and orient2d_exact(ps, q, P[e]) == 0
          and lam(P[e]) > 0]
    assert sorted(on, key=lambda e: lam(P[e])) == list(pts)
    hits = []
    for sg in sc.segments:
        if not sg.blocking or not sw.seg_ok[sg.id] or sg.a_id in pts or sg.b_id in pts:
            continue
        oa, ob = orient2d_exact(ps, q, sg.a), orient2d_exact(ps, q, sg.b)
        if _sgn(oa) * _sgn(ob) >= 0:
            continue                     # no proper crossing (touching: degenerate)
        t = oa / (oa - ob)
        z = (F(sg.a[0]) + t * (F(sg.b[0]) - F(sg.a[0])),
             F(sg.a[1]) + t * (F(sg.b[1]) - F(sg.a[1])))
        lz = lam(z)
        if lz > 0:
            hits.append((lz, sg.id))
    if not hits:
        assert X == -1 and n0 == len(pts)
        return
    lmin = min(h[0] for h in hits)
    assert X in [sid for l_, sid in hits if l_ == lmin]
    assert n0 == sum(1 for e in pts if lam(P[e]) < lmin)


def test_line_records_against_brute_force():
    n_rec = n_x = 0
    for sc in _scenes():
        sw = Sweep(sc)
        sw.run()
        seen = set()
        for rec in sw.line_recs:
            _check_record(sc, sw, rec)
            pts = rec[0]
            for i in range(len(pts)):
                for j in range(i + 1, len(pts)):
                    key = (min(pts[i], pts[j]), max(pts[i], pts[j]))
                    assert key not in seen            # one record per line
                    seen.add(key)
            n_rec += 1
            n_x += rec[2] != -1
        # every line through two emit-side endpoints meeting the closed source
        p = Propagator(sw, Geometry(sc))
        I, J = p._pairs_bruteforce()
        assert seen == set(zip(I.tolist(), J.tolist()))
    assert n_rec > 3000 and n_x > 1000, (n_rec, n_x)


def test_record_based_case_vi_equals_crosser_search():
    n_around = n_walk = 0
    for sc in _scenes(n_grid=250):
        sw = Sweep(sc)
        res = sw.run()
        g = Geometry(sc)
        new = Propagator(sw, g)
        old = Propagator(sw, g)
        old._recs = None                  # the crosser-search path
        for u in new.emit:
            a, b = new.around(u), old.around(u)
            assert sorted(map(repr, a)) == sorted(map(repr, b)), u
            n_around += len(a)
        qs = _queries(sc, res)
        if qs:
            for x, y in zip(new.walks(qs), old.walks(qs)):
                assert [(h.pts, h.src, h.tt) for h in x] == [(h.pts, h.src, h.tt) for h in y]
                n_walk += len(x)
    assert n_around > 1000 and n_walk > 100, (n_around, n_walk)


def _terrain(rng, n):
    """A jagged polyline (independent heights: sharp peaks, whose free sector around the
    tip holds the rays beyond it from the source) under a source above its middle."""
    pts = [(float(i), rng.choice([-1, 1]) * rng.uniform(0.5, 4.0)) for i in range(n + 1)]
    W = float(n)
    return flatland.FlatlandScene(source=((0.4 * W, 0.3 * W + 3), (0.6 * W, 0.3 * W + 3)),
                                  emit="right", polylines=[pts])


def test_vertex_links_on_polylines():
    """Random terrains (one polyline) and the random scenes: every propagated seed, vertex
    links included, equals the direct one (verify=True); terrains also against the exact
    oracle. Vertex links must really run and change backprojections."""
    rng = random.Random(7)
    n_vertex = n_rot = 0
    scenes = [_terrain(rng, rng.randint(6, 14)) for _ in range(12)] + [scene_for(982)]
    for k, sc in enumerate(scenes + list(_scenes(n_grid=300, n_float=0))):
        m = flatland.compute(sc, verify=True)
        if k < len(scenes):
            agrees_with_oracle(sc, m)
        for tr in m.trace.values():
            if tr["seed"] == "vertex":
                n_vertex += 1
                n_rot += sum(1 for x in tr["rotation"] if x[2])
    # a vertex link's turn seldom crosses a line that changes the backprojection (the
    # free sector from T's lit side to S's lit side rarely holds a ray beyond u from the
    # source); scene_for(982) has one
    assert n_vertex > 30 and n_rot >= 1, (n_vertex, n_rot)


def test_full_compute_without_records_equals_direct_seeding(monkeypatch):
    """The records-off path end to end (``Propagator.use_records = False``: pairs from
    the window enumeration, case vi by the per-line crosser search): every propagated
    seed equals the direct visibility computation (verify=True), and the whole mesh
    equals the one seeded directly everywhere (``seeding="direct"``, no propagation);
    propagation must really run."""
    monkeypatch.setattr(Propagator, "use_records", False)
    n_prop = 0
    for sc in _scenes(n_grid=300, n_float=20, seed=5):
        m = flatland.compute(sc, verify=True)
        ref = flatland.compute(sc, seeding="direct")
        for a, b in zip(m.segments, ref.segments):
            assert [p.t_exact for p in a.points] == [p.t_exact for p in b.points]
            assert [c.tokens for c in a.cells] == [c.tokens for c in b.cells], a.id
            assert a.fully_visible == b.fully_visible
        n_prop += m.propagated_seeds
    assert n_prop > 100, n_prop
