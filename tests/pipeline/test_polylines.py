# SPDX-License-Identifier: GPL-3.0-or-later
"""Polyline curves (EEE conic arcs) before splitting: ``core.pipeline.simplify_polylines``.

Oracles: every dropped point lies within ``eps`` of the simplified polyline (brute-force
point-to-segment distance), kept points are original points in order, end points stay;
and on a torus over a floor (whose EEE arcs come out straight, 24 collinear points 3e-5
apart) the floor is split at all -- before, the float32 CDT's slivers left it unsplit.
"""

from __future__ import annotations

import numpy as np

from core.curves import Curve, CurveKind
from core.pipeline import build_mesh, simplify_polylines
from core.scene import Light, Mesh, Scene


def _dist_to_polyline(p, Q):
    best = np.inf
    for a, b in zip(Q[:-1], Q[1:]):
        u = b - a
        t = np.clip((p - a) @ u / max(u @ u, 1e-300), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(a + t * u - p)))
    return best


def test_simplification_is_within_eps_and_keeps_shape():
    rng = np.random.default_rng(3)
    for trial in range(40):
        n = int(rng.integers(3, 40))
        t = np.sort(rng.random(n))
        amp = 10.0 ** rng.uniform(-9, -3)
        P = np.stack([t, amp * np.sin(7 * t + trial), np.zeros(n)], axis=1)
        eps = 1e-6
        c = Curve(CurveKind.EEE, P, (0, 0), (("x",),))
        (s,) = simplify_polylines([c], eps)
        Q = s.points
        assert np.array_equal(Q[0], P[0]) and np.array_equal(Q[-1], P[-1])
        idx = [int(np.flatnonzero(np.all(P == q, axis=1))[0]) for q in Q]
        assert idx == sorted(idx)  # original points, in order
        for p in P:
            assert _dist_to_polyline(p, Q) <= eps * (1 + 1e-9)
        if amp < 1e-7:
            assert len(Q) == 2  # a straight run becomes one segment
        if amp > 1e-4:
            assert len(Q) > 2  # real shape is kept


def _dp_recursive(p, eps):
    """Textbook recursive Douglas-Peucker (the oracle of the iterative one)."""
    if len(p) <= 2:
        return p
    a, b = p[0], p[-1]
    u = b - a
    L = float(np.linalg.norm(u))
    d = np.linalg.norm(np.cross(p[1:-1] - a, u), axis=1) / L if L > 0 else np.linalg.norm(p[1:-1] - a, axis=1)
    i = int(np.argmax(d)) + 1
    if d[i - 1] <= eps:
        return np.array([a, b])
    return np.concatenate([_dp_recursive(p[:i + 1], eps)[:-1], _dp_recursive(p[i:], eps)])


def test_iterative_douglas_peucker_equals_the_recursive_one():
    from core.pipeline import _douglas_peucker

    rng = np.random.default_rng(5)
    for trial in range(500):
        n = int(rng.integers(3, 60))
        s = np.sort(rng.random(n))
        P = np.stack([np.cos(3 * s), np.sin(3 * s), s * s], axis=1) + rng.normal(0.0, 10.0 ** rng.uniform(-9, -2), (n, 3))
        if trial % 7 == 0:
            P[n // 2] = P[0]  # a closed run: a zero chord in a sub-range
        eps = 10.0 ** rng.uniform(-8, -2)
        assert np.array_equal(_douglas_peucker(P, eps), _dp_recursive(P, eps))


def _torus(R, r, nu, nv, z):
    V, F = [], []
    for i in range(nu):
        for j in range(nv):
            u, v = 2 * np.pi * i / nu, 2 * np.pi * j / nv
            V.append([(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u), z + r * np.sin(v)])
    for i in range(nu):
        for j in range(nv):
            F.append([i * nv + j, ((i + 1) % nu) * nv + j, ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv])
    return np.array(V), F


def test_torus_floor_is_split():
    V, F = _torus(0.5, 0.15, 16, 8, 0.45)
    floor = Mesh.from_faces("Floor", np.array([[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0.0]]), [[0, 1, 2, 3]],
                            occluder=False)
    ang = np.linspace(0, 2 * np.pi, 17)[:-1]
    light = Light(np.stack([0.3 * np.cos(-ang) + 0.2, 0.3 * np.sin(-ang), np.full(16, 2.0)], axis=1))
    sc = Scene(light, [floor, Mesh.from_faces("Torus", V, F)])
    mr = build_mesh(sc)
    st = mr.split_stats[0]
    assert any(c.kind == CurveKind.EEE for c in mr.curves.for_mesh(0))
    assert not st.faces_failed, st.notes
    assert st.cells > 500
