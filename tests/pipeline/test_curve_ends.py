# SPDX-License-Identifier: GPL-3.0-or-later
"""Curve ends before splitting (``core/pipeline.py``): which ends may move, and where to.

* ``snap_endpoints`` with ``exact_end_test``: ends where casting clipped a curve to its
  face's boundary, and a wedge's own ends (a vertex's projection from a light vertex), are
  exact. Two such ends of different curves stay apart however close (two VE curves crossing
  a floor tile's edge 1e-5 of the scene apart: merging them turned one off its wedge plane);
  a piece between two exact ends is kept however short; inexact ends still snap.
* ``close_t_junctions``: a curve ending 3e-7 beside another curve's segment (occluded by a
  non-planar face whose D1 trace is that segment) is moved onto it; ends on the face's
  boundary are not.
* EEE arcs end at the exact transversal through a generator's vertex
  (``eee._to_generator_ends``), checked against exact rational arithmetic on the sample
  scene ``disk_torus``.

Oracles are the exact wedge planes (every point of an EV / VE curve lies on its plane), and
``fractions`` for the EEE junctions.
"""

from __future__ import annotations

import os
from fractions import Fraction

import numpy as np
import pytest

from core.curves import Curve, CurveKind, edge, light_vertex
from core.pipeline import close_t_junctions, exact_end_test, snap_endpoints
from core.scene import Light, Mesh, Scene

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _floor_scene():
    """Two floor tiles sharing the edge y = 0; a light square above; an occluder quad."""
    V = [(-1, -1, 0), (1, -1, 0), (1, 0, 0), (-1, 0, 0), (1, 1, 0), (-1, 1, 0)]
    floor = Mesh.from_faces("floor", np.array(V, float), [(0, 1, 2, 3), (3, 2, 4, 5)], occluder=False)
    occ = Mesh.from_faces("occ", np.array([(-0.3, -0.2, 1.0), (0.3, -0.2, 1.0), (0.3, 0.2, 1.2), (-0.3, 0.2, 1.2)]),
                          [(0, 1, 2, 3)], receiver=False)
    light = Light(np.array([(-0.2, -0.2, 3.0), (0.2, -0.2, 3.0), (0.2, 0.2, 3.0), (-0.2, 0.2, 3.0)]))
    return Scene(light, [floor, occ])


def _ve(scene, lv, a, b, face, pts):
    return Curve(CurveKind.VE, np.array(pts, float), (0, face), (light_vertex(lv), edge(1, a, b)))


def test_boundary_ends_of_different_curves_stay_apart():
    scene = _floor_scene()
    h = 1e-5 * scene.scale  # below the snapping distance (4 coplanarity tolerances)
    tol = 4e-5 * scene.scale
    fine = 1e-7 * scene.scale
    # two curves each crossing the shared edge y = 0, h apart there; each in two pieces
    c = [
        _ve(scene, 0, 0, 1, 0, [(0.0, -0.5, 0), (0.1, 0.0, 0)]),
        _ve(scene, 0, 0, 1, 1, [(0.1, 0.0, 0), (0.2, 0.5, 0)]),
        _ve(scene, 1, 1, 2, 0, [(0.3, -0.5, 0), (0.1 + h, 0.0, 0)]),
        _ve(scene, 1, 1, 2, 1, [(0.1 + h, 0.0, 0), (-0.1, 0.5, 0)]),
    ]
    moved_old: dict = {}
    old = snap_endpoints(c, tol, moved_old)
    assert moved_old, "without exact ends the two crossings merge (the old behaviour)"
    moved: dict = {}
    new = snap_endpoints(c, tol, moved, pinned=exact_end_test(scene, fine), exact=fine)
    assert not moved
    assert [np.array_equal(a.points, b.points) for a, b in zip(new, c)] == [True] * 4
    del old


def test_short_piece_between_exact_ends_is_kept_and_inexact_ends_snap():
    scene = _floor_scene()
    tol = 4e-5 * scene.scale
    fine = 1e-7 * scene.scale
    d = 0.5 * tol
    # a piece across the corner of tile 1, shorter than the snapping distance, both ends on
    # the tile's boundary (x = 1 and y = 0)
    corner = _ve(scene, 0, 0, 1, 1, [(1.0 - d, 0.0, 0), (1.0, d, 0)])
    # an inexact end (casting stopped short) 0.3 tol from an exact boundary end
    a = _ve(scene, 2, 2, 3, 0, [(0.5, -0.5, 0), (-0.2, 0.0, 0)])
    b = _ve(scene, 3, 3, 0, 0, [(0.4, -0.7, 0), (-0.2 + 0.3 * tol, -0.1 * tol, 0)])
    out = snap_endpoints([corner, a, b], tol, {}, pinned=exact_end_test(scene, fine), exact=fine)
    assert len(out) == 3 and np.array_equal(out[0].points, corner.points)
    assert np.array_equal(out[2].points[-1], a.points[-1])  # the inexact end moved onto it
    assert np.array_equal(out[1].points, a.points)
    # without exact ends the corner piece is dropped as shorter than the snapping distance
    assert len(snap_endpoints([corner, a, b], tol, {})) == 2


def test_natural_ends_are_exact():
    """A wedge's own end: the projection of its occluder vertex from its light vertex."""
    scene = _floor_scene()
    fine = 1e-7 * scene.scale
    pinned = exact_end_test(scene, fine)
    s, v = scene.light.vertices[0], scene.meshes[1].vertices[1]
    x = s + (0.0 - s[2]) / (v[2] - s[2]) * (v - s)
    c = _ve(scene, 0, 1, 2, 0, [x, (0.5, -0.9, 0)])
    assert pinned(c, c.points[0])
    assert not pinned(c, c.points[0] + (10 * fine, 0, 0))
    assert not pinned(c, c.points[1])


def test_t_junction_closed_but_boundary_ends_stay():
    scene = _floor_scene()
    fine = 1e-7 * scene.scale
    pinned = exact_end_test(scene, fine)
    long_ = Curve(CurveKind.D1, np.array([(-0.8, -0.5, 0), (0.8, -0.5, 0)]), (0, 0), (("face", 1, 0),))
    gap = 3e-7 * scene.scale
    t = _ve(scene, 0, 0, 1, 0, [(0.1, -0.9, 0), (0.1, -0.5 - gap, 0)])
    # a boundary end 3 fine from the long curve's segment: stays on the boundary
    far = Curve(CurveKind.D1, np.array([(-0.8, -3 * fine, 0), (0.8, -3 * fine, 0)]), (0, 0), (("face", 1, 0),))
    b = _ve(scene, 1, 1, 2, 0, [(0.3, -0.9, 0), (0.3, 0.0, 0)])
    moved: dict = {}
    out = close_t_junctions([long_, t, far, b], 8 * fine, moved, on_boundary=pinned.on_boundary)
    np.testing.assert_allclose(out[1].points[-1], [0.1, -0.5, 0.0], rtol=0, atol=1e-15)
    assert np.array_equal(out[3].points, b.points)
    assert len(moved[0]) == 1
    # an end farther than the distance is left alone
    t2 = _ve(scene, 0, 0, 1, 0, [(0.1, -0.9, 0), (0.1, -0.5 - 20 * fine, 0)])
    assert np.array_equal(close_t_junctions([long_, t2], 8 * fine)[1].points, t2.points)


def test_eee_end_beside_a_segment_closes_but_nothing_moves_onto_an_eee_chord():
    """An EEE arc ending 7e-7 beside another curve's segment (disk_torus: beside the
    junction of a face-plane D1 curve and two EV curves; the cells on its two sides joined
    round the gap) is moved onto the segment; an end beside an EEE polyline stays (its
    chords are not the exact conic)."""
    scene = _floor_scene()
    fine = 1e-7 * scene.scale
    seg = Curve(CurveKind.D1, np.array([(-0.8, -0.5, 0), (0.8, -0.5, 0)]), (0, 0), (("face", 1, 0),))
    eee = Curve(CurveKind.EEE, np.array([(0.2, -0.9, 0), (0.21, -0.7, 0), (0.2, -0.5 + 3 * fine, 0)]), (0, 0),
                (("light-edge", 0), edge(1, 0, 1), edge(1, 2, 3)))
    mid = 0.5 * (eee.points[1] + eee.points[2])  # 2 fine beside the EEE chord's middle
    ve = _ve(scene, 0, 0, 1, 0, [(0.5, -0.9, 0), mid + (2 * fine, 0, 0)])
    out = close_t_junctions([seg, eee, ve], 8 * fine)
    np.testing.assert_allclose(out[1].points[-1], [0.2, -0.5, 0.0], rtol=0, atol=1e-15)
    assert np.array_equal(out[1].points[:-1], eee.points[:-1])
    assert np.array_equal(out[2].points, ve.points)  # beside the EEE chord: left alone


def _F(x):
    return [Fraction(float(v)) for v in x]


def _sub(a, b):
    return [p - q for p, q in zip(a, b)]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return sum(p * q for p, q in zip(a, b))


def _transversal_hit(s, P1, Q1, P2, Q2, n, c):
    """Exact hit on the plane n.x = c of the line through s meeting lines P1Q1 and P2Q2."""
    s, P1, Q1, P2, Q2, n = (_F(v) for v in (s, P1, Q1, P2, Q2, n))
    c = Fraction(float(c))
    n1 = _cross(_sub(Q1, P1), _sub(P1, s))  # plane (s, line 1)
    n2 = _cross(_sub(Q2, P2), _sub(P2, s))
    d = _cross(n1, n2)
    den = _dot(n, d)
    if den == 0:
        return None
    t = (c - _dot(n, s)) / den
    return np.array([float(s[i] + t * d[i]) for i in range(3)])


@pytest.mark.slow
def test_disk_torus_eee_arcs_end_at_exact_junctions(dm):
    """In the mesh, every EEE arc of a light edge ending near the transversal through one of that edge's
    light vertices (within 12 tolerances) ends exactly there, the meeting point of the two
    VE curves of that light vertex (2.6e-4 short of it before, beyond endpoint snapping),
    or on another curve of the mesh that ends it (a VE curve crossing the arc there)."""
    bpy = pytest.importorskip("bpy")
    import sys

    sys.path.insert(0, os.path.join(ROOT, "tools"))
    import cycles_bake as cb

    from core.pipeline import build_mesh
    from core.surfaces.d1 import coplanarity_tolerance

    bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_scenes", "disk_torus.blend"))
    scene = cb.core_scene(disk_segments=32)
    tol = coplanarity_tolerance(scene)
    res = build_mesh(scene).curves  # after endpoint snapping: the curves the mesh is split along
    nL = len(scene.light.vertices)
    others: dict = {}
    for c in res.curves:
        if c.kind != CurveKind.EEE:
            others.setdefault(c.receiver, []).extend(c.segments())
    checked = exact = 0
    for c in res.curves:
        if c.kind != CurveKind.EEE or c.generators[0][0] != "light-edge":
            continue
        l = int(c.generators[0][1])
        (_, m1, a1, b1), (_, m2, a2, b2) = c.generators[1], c.generators[2]
        V1, V2 = scene.meshes[m1].vertices, scene.meshes[m2].vertices
        mesh = scene.meshes[c.receiver[0]]
        n = mesh.face_normals()[c.receiver[1]]
        off = float(n @ mesh.face_points(c.receiver[1]).mean(axis=0))
        for lv in (l, (l + 1) % nL):
            X = _transversal_hit(scene.light.vertices[lv], V1[a1], V1[b1], V2[a2], V2[b2], n, off)
            if X is None:
                continue
            for end in (c.points[0], c.points[-1]):
                d = float(np.linalg.norm(end - X))
                if d <= 12 * tol:
                    checked += 1
                    if d <= 1e-9 * scene.scale:
                        exact += 1
                        continue
                    S = np.array(others.get(c.receiver, np.zeros((0, 2, 3))))
                    A, D = S[:, 0], S[:, 1] - S[:, 0]
                    t = np.clip(np.einsum("ij,ij->i", end - A, D) / np.einsum("ij,ij->i", D, D), 0, 1)
                    on = np.linalg.norm(A + t[:, None] * D - end, axis=1).min() if len(S) else np.inf
                    assert on <= 1e-7 * scene.scale, (c.generators, lv, d / tol, on)
    assert exact >= 10 and exact >= 0.8 * checked, (exact, checked)


def test_ends_near_segments_equals_brute_force():
    """The vectorised search (all ends x all segments, in the face's plane) against a plain
    loop over every end and segment, on random curves of a tilted plane, near-misses
    included."""
    from core.pipeline import _ends_near_segments

    rng = np.random.default_rng(5)
    n = np.array([0.3, -0.5, 0.8])
    n /= np.linalg.norm(n)
    e1 = np.cross(n, [1.0, 0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    o = np.array([1.0, 2.0, -0.5])
    found = 0
    for trial in range(20):
        curves = []
        for _ in range(int(rng.integers(2, 25))):
            m = int(rng.integers(2, 5))
            uv = rng.uniform(-1, 1, (m, 2))
            curves.append(Curve(CurveKind.VE, o + uv[:, :1] * e1 + uv[:, 1:] * e2, (0, 0), ()))
        # ends placed just beside other curves' segments (T-junctions and near misses)
        for j in range(0, len(curves) - 1, 2):
            a, b = curves[j + 1].points[:2]
            x = a + 0.4 * (b - a) + 10.0 ** rng.uniform(-9, -5) * np.cross(n, b - a) / np.linalg.norm(b - a)
            P = curves[j].points.copy()
            P[-1] = x
            curves[j] = Curve(CurveKind.VE, P, (0, 0), ())
        dist = 1e-6
        ids = list(range(len(curves)))
        got = _ends_near_segments(curves, ids, dist)
        found += sum(1 for d, _x in got.values() if d <= dist)
        for i in ids:
            for k in (0, len(curves[i].points) - 1):
                p = curves[i].points[k]
                best = (np.inf, None)
                for q in ids:
                    if q == i:
                        continue
                    for a, b in curves[q].segments():
                        u = b - a
                        L = float(np.linalg.norm(u))
                        t = float((p - a) @ u) / (L * L)
                        if t * L > dist and (1 - t) * L > dist:
                            x = a + t * u
                            d = float(np.linalg.norm(x - p))
                            if d <= 4 * dist and d < best[0]:
                                best = (d, x)
                if best[1] is None:
                    assert (i, k) not in got
                else:
                    assert (i, k) in got, (trial, i, k, best[0])
                    assert abs(got[(i, k)][0] - best[0]) <= 1e-12 and np.allclose(got[(i, k)][1], best[1], atol=1e-12)
    assert found >= 20, found  # the planted T-junctions are found
