# SPDX-License-Identifier: GPL-3.0-or-later
"""The certified numpy seeder (backprojection.DirectSeeder, §2.2 seeds) equals the exact
rational reference (direct_tokens with exact=True) on degenerate integer-grid scenes, at
viewpoints chosen to create ties: grid and half-grid points (on lines through two
endpoints, at an endpoint's height, on a segment's line), plus the cell midpoints the
engine uses. The exact fallbacks (ambiguous signs, near-equal source parameters, exact
ties) and the batch's cull of segments outside the triangle (x, S0, S1) must actually be
exercised."""
from __future__ import annotations

import random
from fractions import Fraction as F

from core import flatland
from core.flatland.backprojection import DirectSeeder, Geometry, direct_tokens
from core.flatland.sweep import Sweep

from .gen import random_float_scene, random_grid_scene


def _setup(sc):
    sw = Sweep(sc)
    sw.run()
    geom = Geometry(sc)
    blockers = {}
    for sg in sc.segments:
        if sg.blocking and sw.seg_ok[sg.id]:
            g0 = None
            if sw.cls[sg.a_id] <= 0 or sw.cls[sg.b_id] <= 0:
                g0 = sw._line_param_of_segment(sg)
            blockers[sg.id] = (sg.a, sg.b, sg.a_id, sg.b_id, sw.cls[sg.a_id],
                               sw.cls[sg.b_id], g0)
    markers = [e for e, m in enumerate(sw.marker) if m and sw.cls[e] > 0]
    return geom, blockers, markers


def _viewpoints(sc, rng, k):
    xs = [p[0] for p in sc.endpoints] + [sc.s0[0], sc.s1[0]]
    ys = [p[1] for p in sc.endpoints] + [sc.s0[1], sc.s1[1]]
    out = []
    for _ in range(k):
        h = rng.choice([1.0, 0.5, 0.25])
        out.append((h * round(rng.uniform(min(xs) - 1, max(xs) + 1) / h),
                    h * round(rng.uniform(min(ys) - 1, max(ys) + 1) / h)))
    return out


def _check_scene(sc, rng, counts):
    geom, blockers, markers = _setup(sc)
    seeder = DirectSeeder(sc, geom, blockers, markers)
    pts = [(x, rng.choice([-1] + list(blockers))) for x in _viewpoints(sc, rng, 20)]
    mesh = flatland.compute(sc)
    for seg in mesh.segments:
        for c in seg.cells:
            tm = 0.5 * (c.t0 + c.t1)
            pts.append(((seg.a[0] + tm * (seg.b[0] - seg.a[0]),
                         seg.a[1] + tm * (seg.b[1] - seg.a[1])), seg.id))
    n = 0
    wants = []
    for x, own in pts:
        if geom.gh(x)[1] <= 0:
            wants.append(())    # the seeder's early exit (behind or on the source line)
            continue
        want = direct_tokens(sc, geom, (F(x[0]), F(x[1])), own, blockers, markers,
                             exact=True)
        assert seeder.tokens(x, own) == want, (x, own)
        wants.append(want)
        n += 1
    # the batched form (all viewpoints of the scene as rows, as compute() calls it)
    assert seeder.tokens_batch([x for x, _ in pts], [o for _, o in pts]) == wants
    for k, v in seeder.counts.items():
        counts[k] += v
    return n


def test_seeder_equals_exact_reference_on_degenerate_scenes():
    counts = {"exact_signs": 0, "exact_clusters": 0, "ties": 0, "culled": 0}
    n = 0
    for seed in range(300):
        rng = random.Random(seed)
        sc = None
        while sc is None:
            if seed % 5 == 4:
                sc = random_float_scene(rng, rng.randint(2, 6))
            else:
                sc = random_grid_scene(rng, n_objs=rng.randint(2, 7),
                                       grid=rng.choice([4, 6, 8]))
        n += _check_scene(sc, rng, counts)
    assert n > 3000, n
    # the float filters were not always enough: every exact fallback ran, exact ties too
    assert counts["exact_signs"] > 50 and counts["exact_clusters"] > 50 \
        and counts["ties"] > 50, counts
    assert counts["culled"] > 100, counts      # the triangle cull of tokens_batch ran


def test_projection_identity():
    """proj(x, p) = (v x u) / (d x (x - p)), the seeder's determinant form, equals the
    reference gx + (gp - gx) hx / (hx - hp) exactly."""
    rng = random.Random(3)
    for _ in range(200):
        sc = flatland.FlatlandScene(source=((rng.uniform(-3, 0), rng.uniform(2, 3)),
                                            (rng.uniform(1, 3), rng.uniform(2, 3))),
                                    emit=rng.choice(["left", "right"]))
        geom = Geometry(sc)
        x = (rng.uniform(-5, 5), rng.uniform(-5, 1))
        p = (rng.uniform(-5, 5), rng.uniform(-5, 1))
        ref = geom.proj((F(x[0]), F(x[1])), p, exact=True)
        S0, d = sc.s0, geom.d
        num = (F(p[0]) - F(S0[0])) * (F(x[1]) - F(S0[1])) - \
            (F(p[1]) - F(S0[1])) * (F(x[0]) - F(S0[0]))
        den = F(d[0]) * (F(x[1]) - F(p[1])) - F(d[1]) * (F(x[0]) - F(p[0]))
        assert num / den == ref
