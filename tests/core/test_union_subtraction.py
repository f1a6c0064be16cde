# SPDX-License-Identifier: GPL-3.0-or-later
"""The evaluator's vectorised union of projected occluders (core.visibility,
``Evaluator._subtract_overlaps``, step 4 of its method) against the per-polygon kernel
it vectorises: every B_s minus the earlier overlapping B_r by :func:`core.polygon.subtract`
in turn, summed edge by edge. Same arithmetic and summation order, so the results must be
bitwise equal, including CW rows, duplicate vertices, shared edges and separated pairs."""

import numpy as np

from core import polygon as poly2d
from core.scene import Light, Mesh, Scene
from core.visibility import Evaluator, _dedup


def _scene():
    light = Light.rectangle([0, 0, 3.0], [0.7, 0, 0], [0, -0.5, 0])
    floor = Mesh.from_faces("floor", [[-4, -4, 0], [4, -4, 0], [4, 4, 0], [-4, 4, 0]], [[0, 1, 2, 3]])
    return Scene(light, [floor])


def _rows(rng, n_points, per_point, eps):
    """Random convex polygons (light-plane coordinates) per point, as the evaluator's
    padded rows sorted by point; some reversed, some with a duplicated vertex, some
    sharing an edge with the previous one."""
    polys, pts = [], []
    for p in range(n_points):
        prev = None
        for _ in range(per_point):
            m = int(rng.integers(3, 7))
            c = rng.uniform(-0.4, 0.4, 2)
            ang = np.sort(rng.uniform(0, 2 * np.pi, m))
            P = c + rng.uniform(0.05, 0.3) * np.c_[np.cos(ang), np.sin(ang)]
            kind = rng.random()
            if prev is not None and kind < 0.3:  # a triangle on an edge of the previous one
                a, b = prev[0], prev[1]
                mid = 0.5 * (a + b)
                nrm = np.array([a[1] - b[1], b[0] - a[0]])  # into the previous one
                if kind < 0.15:  # one vertex 1.5 eps inside it: split off beyond eps
                    a = a + 1.5 * eps * nrm / np.linalg.norm(nrm)
                P = np.array([b, a, mid - 0.5 * nrm])
            elif kind < 0.4:  # a duplicated vertex (within eps)
                P = np.insert(P, 1, P[0] + 0.3 * eps, axis=0)
            if rng.random() < 0.4:
                P = P[::-1]
            polys.append(P)
            pts.append(p)
            prev = P if poly2d.signed_area([tuple(q) for q in P]) > 0 else P[::-1]
    W = max(len(P) for P in polys)
    Q2 = np.zeros((len(polys), W, 2))
    Qc = np.zeros(len(polys), dtype=np.int64)
    for i, P in enumerate(polys):
        Q2[i, : len(P)] = P
        Q2[i, len(P):] = P[0]
        Qc[i] = len(P)
    area = np.array([poly2d.signed_area([tuple(q) for q in P]) for P in polys])
    return np.array(pts), Q2, Qc, area


def _sequential(ev, W0, Nrm, bpt, Q2, Qc, area, srows, r_over, s_over, n):
    eps = ev.eps

    def poly(r):
        P = [tuple(p) for p in Q2[r][: Qc[r]].tolist()]
        if area[r] < 0:
            P = P[::-1]
        return _dedup(P, [0] * len(P), eps)[0]

    bounds = np.searchsorted(s_over, np.arange(len(bpt) + 1))
    ept, ea, eb = [], [], []
    for srow in srows.tolist():
        P = poly(srow)
        frags = [P] if len(P) >= 3 else []
        for r in r_over[bounds[srow] : bounds[srow + 1]].tolist():
            if not frags:
                break
            Br = poly(r)
            if len(Br) < 3:
                continue
            Bl = poly2d.edge_lines(Br)
            frags = [g for fr in frags for g in poly2d.subtract(fr, Br, Bl, poly2d.edge_lines(fr), eps)]
        for fr in frags:
            for j in range(len(fr)):
                ept.append(int(bpt[srow]))
                ea.append(fr[j])
                eb.append(fr[(j + 1) % len(fr)])
    if not ept:
        return np.zeros(n)
    return ev._edges_lambert(W0, Nrm, np.array(ept), np.array(ea), np.array(eb), n)


def test_vectorised_union_equals_sequential_subtraction():
    ev = Evaluator(_scene())
    rng = np.random.default_rng(5)
    n = 40
    bpt, Q2, Qc, area = _rows(rng, n, 9, ev.eps)
    X = np.c_[rng.uniform(-1, 1, (n, 2)), np.zeros(n)]
    Nrm = np.tile([0, 0, 1.0], (n, 1))
    W0 = ev.frame[0] - X
    # every earlier row of the same point counts as overlapping (separated pairs included)
    r_over, s_over = [], []
    for s in range(len(bpt)):
        for r in range(s):
            if bpt[r] == bpt[s]:
                r_over.append(r)
                s_over.append(s)
    r_over, s_over = np.array(r_over), np.array(s_over)
    srows = np.unique(s_over)
    got = ev._subtract_overlaps(W0, Nrm, bpt, Q2, Qc, area, srows, r_over, s_over, n)
    ref = _sequential(ev, W0, Nrm, bpt, Q2, Qc, area, srows, r_over, s_over, n)
    assert np.any(ref != 0)
    assert np.array_equal(got, ref)
