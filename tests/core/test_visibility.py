# SPDX-License-Identifier: GPL-3.0-or-later
"""The exact evaluator (core.visibility) against hand-derived closed forms and an
independent ray-casting quadrature.

Setting for the closed-form cases: a rectangle light [-A, A] x [-B, B] in the plane
z = H emitting downwards, receivers on the floor z = 0 facing up. A point at the origin
sees the light rectangle [x0, x1] x [y0, y1] (light-plane coordinates) with
F = f_rect(x0, x1, y0, y1, H) (corner decomposition; see f_rect). An opaque planar
occluder at height z between the point and the light hides, by similar triangles, the
light-plane region = its footprint scaled by H / z about the point.
"""

import math

import numpy as np
import pytest

from core.lambert import edge_terms
from core.scene import Light, Mesh, Scene
from core.visibility import Backprojection, Cancelled, Evaluator, Feature, evaluate

A, B, H = 1.0, 0.6, 2.0


def f_corner(a, b, h):
    """Parallel a x b rectangle with the point at distance h below one corner
    (classical; Lambert's formula with the two far edges contributing)."""
    a, b = a / h, b / h
    sa, sb = math.sqrt(1 + a * a), math.sqrt(1 + b * b)
    return (a / sa * math.atan(b / sa) + b / sb * math.atan(a / sb)) / (2 * math.pi)


def f_rect(x0, x1, y0, y1, h):
    """Parallel rectangle [x0,x1] x [y0,y1] relative to the foot of the point: signed
    corner rectangles by inclusion-exclusion (F is additive and reflection-even)."""

    def G(a, b):
        if a == 0 or b == 0:
            return 0.0
        return math.copysign(1, a) * math.copysign(1, b) * f_corner(abs(a), abs(b), h)

    return G(x1, y1) - G(x0, y1) - G(x1, y0) + G(x0, y0)


def light(radiance=1.0):
    # u x v = (A,0,0) x (0,-B,0) = (0,0,-AB): emits downwards. Vertices:
    # 0 (-A, B), 1 (A, B), 2 (A, -B), 3 (-A, -B); edge i runs vertex i -> i+1.
    return Light.rectangle([0, 0, H], [A, 0, 0], [0, -B, 0], radiance)


def quad(name, pts, **kw):
    return Mesh.from_faces(name, np.asarray(pts, float), [[0, 1, 2, 3]], **kw)


FLOOR = quad("floor", [[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0]])
UP = np.array([[0.0, 0.0, 1.0]])
O = np.array([[0.0, 0.0, 0.0]])
F_FULL = f_rect(-A, A, -B, B, H)


def ev(meshes, pts=O, nrm=UP, bp=False, **kw):
    return Evaluator(Scene(light(), [FLOOR] + list(meshes)), **kw).evaluate(pts, nrm, backprojection=bp)


def boundary_F(bp, x, n):
    return sum(float(edge_terms(e.start - x, e.end - e.start, n)) for lp in bp.loops for e in lp)


def loop_area_sign(loop, normal):
    """Sign of the loop's vector area along ``normal`` (Newell)."""
    P = np.array([e.start for e in loop])
    return np.sign(np.cross(P, np.roll(P, -1, axis=0)).sum(axis=0) @ normal)


L = [Feature("light", -1, -1, i) for i in range(4)]


# ----------------------------------------------------------------- unoccluded
def test_unoccluded_matches_closed_form_everywhere():
    rng = np.random.default_rng(3)
    pts = np.c_[rng.uniform(-3, 3, (500, 2)), np.zeros(500)]
    r = ev([], pts, np.tile(UP, (500, 1)))
    want = [f_rect(-A - p[0], A - p[0], -B - p[1], B - p[1], H) for p in pts]
    np.testing.assert_allclose(r.form_factor, want, rtol=1e-12)
    np.testing.assert_allclose(r.irradiance, np.pi * r.form_factor[:, None] * np.ones(3))
    np.testing.assert_allclose(r.bake_value, r.form_factor[:, None] * np.ones(3))


def test_radiance_scales_irradiance():
    sc = Scene(light([2.0, 0.5, 0.0]), [FLOOR])
    r = Evaluator(sc).evaluate(O, UP)
    np.testing.assert_allclose(r.irradiance[0], np.pi * F_FULL * np.array([2.0, 0.5, 0.0]), rtol=1e-13)


# ----------------------------------------------------------------- occlusion, closed forms
def test_half_covered():
    # occluder at z = 1 covering x >= 0 (far beyond the light's projection): by
    # similar triangles it hides light-plane x >= 0, leaving [-A, 0] x [-B, B].
    occ = quad("occ", [[0, -9, 1], [9, -9, 1], [9, 9, 1], [0, 9, 1]])
    r = ev([occ], bp=True)
    assert r.form_factor[0] == pytest.approx(f_rect(-A, 0, -B, B, H), rel=1e-12)
    assert r.form_factor[0] == pytest.approx(F_FULL / 2, rel=1e-12)  # symmetry
    # boundary: light edge 0 (top, partly), occluder edge 3 ((0,9)->(0,-9) projects to
    # x = 0 running from y=+B to y=-B), light edge 2 (partly), light edge 3.
    occ_e = Feature("occluder", 1, 0, 3)
    assert r.backprojections[0].topology() == ((L[0], occ_e, L[2], L[3]),)


def test_fully_covered():
    occ = quad("occ", [[-9, -9, 1], [9, -9, 1], [9, 9, 1], [-9, 9, 1]])
    r = ev([occ], bp=True)
    assert r.form_factor[0] == 0.0
    assert r.backprojections[0].loops == []


def test_hole_through_occluder_frame():
    # A frame at z = 1 (4 quads) around a hole [-0.2, 0.3] x [-0.1, 0.25]: the hole
    # projects (scale H/z = 2) to [-0.4, 0.6] x [-0.2, 0.5], inside the light.
    z, big = 1.0, 9.0
    x0, x1, y0, y1 = -0.2, 0.3, -0.1, 0.25
    V = [[-big, -big, z], [big, -big, z], [big, big, z], [-big, big, z], [x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]]
    frame = Mesh.from_faces("frame", V, [[0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
    r = ev([frame], bp=True)
    assert r.form_factor[0] == pytest.approx(f_rect(2 * x0, 2 * x1, 2 * y0, 2 * y1, H), rel=1e-12)
    (loop,) = r.backprojections[0].loops
    feats = {e.feature for e in loop}
    # the hole's boundary = the inner edges (corner 2 -> 3) of the four frame faces
    assert feats == {Feature("occluder", 1, f, 2) for f in range(4)}
    assert loop_area_sign(loop, np.array([0, 0, -1.0])) > 0  # CCW seen from the point


def test_occluder_inside_gives_a_hole_loop():
    # A square [-0.1, 0.2]^2 at z = 1 hides [-0.2, 0.4]^2 on the light: two loops, the
    # outer CCW light boundary and a CW hole of the four occluder edges.
    occ = quad("occ", [[-0.1, -0.1, 1], [0.2, -0.1, 1], [0.2, 0.2, 1], [-0.1, 0.2, 1]])
    r = ev([occ], bp=True)
    want = F_FULL - f_rect(-0.2, 0.4, -0.2, 0.4, H)
    assert r.form_factor[0] == pytest.approx(want, rel=1e-12)
    bp = r.backprojections[0]
    assert len(bp.loops) == 2
    down = np.array([0, 0, -1.0])  # light normal: CCW seen from the lit side
    signs = sorted(loop_area_sign(lp, down) for lp in bp.loops)
    assert signs == [-1, 1]
    topo = bp.topology()
    assert (L[0], L[1], L[2], L[3]) in topo
    hole = [t for t in topo if t[0].kind == "occluder"][0]
    assert set(hole) == {Feature("occluder", 1, 0, e) for e in range(4)}
    assert boundary_F(bp, O[0], UP[0]) == pytest.approx(want, rel=1e-12)


def test_occluder_straddling_the_light_plane():
    # Wall in the plane x = 0, z from H/2 to H + 1, seen from p = (x0, 0, 0), x0 < 0.
    # The ray to a light point (X, Y, H), X > 0, meets x = 0 at parameter
    # s = -x0/(X - x0) and height H s; blocked iff H/2 <= H s <= H iff X <= -x0.
    # The part above the light plane must not count (projected naively it would hide
    # a strip at X < 0, the wrong side).
    x0 = -0.3
    wall = quad("wall", [[0, -9, H / 2], [0, 9, H / 2], [0, 9, H + 1], [0, -9, H + 1]])
    p = np.array([[x0, 0.0, 0.0]])
    r = ev([wall], p, bp=True)
    # visible: X in [-A, 0] and [-x0, A] (relative to the foot: subtract x0)
    want = f_rect(-A - x0, 0 - x0, -B, B, H) + f_rect(-x0 - x0, A - x0, -B, B, H)
    assert r.form_factor[0] == pytest.approx(want, rel=1e-12)
    feats = {e.feature for lp in r.backprojections[0].loops for e in lp}
    assert Feature("occluder", 1, 0, -1) in feats  # where the wall pierces the light plane


def test_occluders_behind_point_or_beyond_light_do_nothing():
    below = quad("below", [[-9, -9, -1], [9, -9, -1], [9, 9, -1], [-9, 9, -1]])
    above = quad("above", [[-9, -9, H + 0.5], [9, -9, H + 0.5], [9, 9, H + 0.5], [-9, 9, H + 0.5]])
    r = ev([below, above], bp=True)
    assert r.form_factor[0] == pytest.approx(F_FULL, rel=1e-12)
    assert r.backprojections[0].topology() == ((L[0], L[1], L[2], L[3]),)


def test_light_partly_below_horizon_vertical_receiver():
    # Receiver at the origin with normal +x: the horizon plane x = 0 cuts the light,
    # leaving [0, A] x [-B, B]. Rotate to the perpendicular-rectangle configuration
    # (normal z', rectangle in the plane y' = d with an edge on the tangent plane):
    # Lambert (only the edge on the tangent plane and the opposite edge count) gives,
    # for the half y in [0, B],  (1/2pi)[atan(B/H) - H/sqrt(H^2+A^2) atan(B/sqrt(H^2+A^2))],
    # and the other half is its mirror image.
    r = ev([], O, np.array([[1.0, 0, 0]]), bp=True)
    s = math.sqrt(H * H + A * A)
    want = 2 * (math.atan(B / H) - H / s * math.atan(B / s)) / (2 * math.pi)
    assert r.form_factor[0] == pytest.approx(want, rel=1e-12)
    (loop,) = r.backprojections[0].loops
    assert Feature("horizon", -1, -1, -1) in {e.feature for e in loop}
    # cycle L0, L1, L2, horizon; rotation-normalised ('horizon' < 'light')
    assert r.backprojections[0].topology() == ((Feature("horizon", -1, -1, -1), L[0], L[1], L[2]),)


def test_light_wholly_below_horizon_and_degenerate_positions():
    pts = np.array([[0, 0, 0], [0, 0, H], [3, 0, H], [0, 0, H + 1], [0, 0, 1.0]])
    nrm = np.array([[0, 0, -1.0], [0, 0, 1], [0, 0, 1], [0, 0, -1], [0, 0, 1]])
    r = ev([], pts, nrm, bp=True)
    # facing away; on the light plane (inside and outside the light); behind the light
    assert list(r.form_factor[:4]) == [0.0, 0.0, 0.0, 0.0]
    assert r.form_factor[4] == pytest.approx(f_rect(-A, A, -B, B, H - 1), rel=1e-12)
    assert all(bp.loops == [] for bp in r.backprojections[:4])


def test_non_convex_occluder_is_triangulated():
    # L-shaped hexagon at z = 1 = union of [0,0.1]x[0,0.2] and [0.1,0.2]x[0,0.1]; it
    # hides twice those on the light (disjoint, so the closed forms add).
    V = [[0, 0, 1], [0.2, 0, 1], [0.2, 0.1, 1], [0.1, 0.1, 1], [0.1, 0.2, 1], [0, 0.2, 1]]
    Lsh = Mesh.from_faces("L", V, [[0, 1, 2, 3, 4, 5]])
    r = ev([Lsh], bp=True)
    want = F_FULL - f_rect(0, 0.2, 0, 0.4, H) - f_rect(0.2, 0.4, 0, 0.2, H)
    assert r.form_factor[0] == pytest.approx(want, rel=1e-12)
    loops = r.backprojections[0].loops
    assert len(loops) == 2
    hole = [lp for lp in loops if lp[0].feature.kind == "occluder"][0]
    # the triangulation's diagonals never show; the hole has the six real edges
    assert sorted(e.feature for e in hole) == [Feature("occluder", 1, 0, e) for e in range(6)]


def test_degenerate_occluder_edges_are_harmless():
    occ = Mesh.from_faces("occ", [[-0.1, -0.1, 1], [0.2, -0.1, 1], [0.2, -0.1, 1], [0.2, 0.2, 1], [-0.1, 0.2, 1]], [[0, 1, 2, 3, 4]])
    r = ev([occ])
    assert r.form_factor[0] == pytest.approx(F_FULL - f_rect(-0.2, 0.4, -0.2, 0.4, H), rel=1e-12)


# ----------------------------------------------------------------- backprojection
def test_whole_light_is_one_ccw_loop_of_light_edges():
    r = ev([], np.array([[0.3, -0.2, 0.0]]), bp=True)
    bp = r.backprojections[0]
    assert isinstance(bp, Backprojection)
    assert bp.topology() == ((L[0], L[1], L[2], L[3]),)
    assert loop_area_sign(bp.loops[0], np.array([0, 0, -1.0])) > 0
    assert all(abs(e.start[2] - H) < 1e-12 for e in bp.loops[0])


def test_box_partial_shadow_and_boundary_agrees_with_pieces():
    box = Mesh.from_faces(
        "box",
        np.array([[x, y, z] for z in (0.5, 1.1) for y in (-0.3, 0.3) for x in (0.0, 0.6)]),
        [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]],
    )
    rng = np.random.default_rng(5)
    pts = np.c_[rng.uniform(-1.5, 1.5, (150, 2)), np.zeros(150)]
    nrm = np.tile(UP, (150, 1))
    r = ev([box], pts, nrm, bp=True)
    r2 = ev([box], pts, nrm, bp=False)
    np.testing.assert_allclose(r.form_factor, r2.form_factor, rtol=0, atol=1e-15)
    partial = 0
    for i, bp in enumerate(r.backprojections):
        assert boundary_F(bp, pts[i], nrm[i]) == pytest.approx(r.form_factor[i], rel=1e-10, abs=1e-14)
        kinds = {e.feature.kind for lp in bp.loops for e in lp}
        if "occluder" in kinds:
            partial += 1
            assert all(f.mesh == 1 for lp in bp.loops for e in lp for f in [e.feature] if f.kind == "occluder")
        for lp in bp.loops:  # loops close up
            for e0, e1 in zip(lp, lp[1:] + lp[:1]):
                assert np.allclose(e0.end, e1.start, atol=1e-9)
    assert partial > 10


def test_repeated_points_are_evaluated_once_with_the_same_values():
    """evaluate() merges repeated (point, normal) rows (the corners around one output
    vertex): the values equal a row-by-row evaluation bitwise, the merge is taken, and
    rows differing only in the normal are kept apart."""
    import core.visibility as vis

    box = Mesh.from_faces(
        "box",
        np.array([[x, y, z] for z in (0.5, 1.1) for y in (-0.3, 0.3) for x in (0.0, 0.6)]),
        [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]],
    )
    sc = Scene(light(), [FLOOR, box])
    E = Evaluator(sc)
    rng = np.random.default_rng(11)
    base = np.c_[rng.uniform(-1.5, 1.5, (60, 2)), np.zeros(60)]
    tilt = UP + np.array([0.2, 0.0, 0.0])
    pts = np.concatenate([base, base[rng.integers(0, 60, 240)], base[:20]])
    nrm = np.concatenate([np.tile(UP, (300, 1)), np.tile(tilt, (20, 1))])
    seen = []
    orig = E._form_factors
    E._form_factors = lambda X, N, bps: seen.append(len(X)) or orig(X, N, bps)
    F = E.evaluate(pts, nrm).form_factor
    assert seen == [80]  # 60 points with the up normal, 20 with the tilted one
    one = np.array([orig(pts[i:i + 1], nrm[i:i + 1] / np.linalg.norm(nrm[i]), None)[0] for i in range(len(pts))])
    assert np.array_equal(F, one)
    assert np.any(F[300:] != F[:20])  # the tilted normal gives other values
    assert vis._DEDUP_MIN <= len(pts)


def test_shared_edges_cancel_and_silhouette_has_canonical_name():
    # Two coplanar quads sharing an edge act as one rectangle [-0.1,0.3] x [-0.1,0.2];
    # the shared edge (vertex pair 1-4) never shows in the backprojection.
    V = [[-0.1, -0.1, 1], [0.1, -0.1, 1], [0.3, -0.1, 1], [-0.1, 0.2, 1], [0.1, 0.2, 1], [0.3, 0.2, 1]]
    occ = Mesh.from_faces("occ", V, [[0, 1, 4, 3], [1, 2, 5, 4]])
    r = ev([occ], bp=True)
    assert r.form_factor[0] == pytest.approx(F_FULL - f_rect(-0.2, 0.6, -0.2, 0.4, H), rel=1e-12)
    hole = [lp for lp in r.backprojections[0].loops if lp[0].feature.kind == "occluder"][0]
    feats = [e.feature for e in hole]
    # face 0 edges: 0 (0-1), 2 (4-3), 3 (3-0); face 1 edges 0 (1-2), 1 (2-5), 2 (5-4);
    # the shared edge 1-4 (face 0 edge 1 / face 1 edge 3) is absent.
    assert set(feats) == {Feature("occluder", 1, 0, 0), Feature("occluder", 1, 0, 2), Feature("occluder", 1, 0, 3),
                          Feature("occluder", 1, 1, 0), Feature("occluder", 1, 1, 1), Feature("occluder", 1, 1, 2)}
    assert len(feats) == 6  # collinear edges of different faces stay separate features


# ----------------------------------------------------------------- robustness
def _rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_float32_coplanar_floor_never_shadows_itself():
    # A floor of many small triangles, rotated arbitrarily and rounded to float32;
    # points at its vertices. Nothing but the floor is in the scene, so the result must
    # equal the unoccluded closed form (in the rotated frame) to float32 accuracy.
    rng = np.random.default_rng(11)
    R = _rotation(rng)
    t = np.array([0.37, -1.2, 2.1])
    n = 12
    g = np.linspace(-2, 2, n + 1)
    gx, gy = np.meshgrid(g, g)
    local = np.c_[gx.ravel(), gy.ravel(), np.zeros(gx.size)]
    faces = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = i * (n + 1) + j, i * (n + 1) + j + 1, (i + 1) * (n + 1) + j + 1, (i + 1) * (n + 1) + j
            faces += [[a, b, c], [a, c, d]]
    world = (local @ R.T + t).astype(np.float32).astype(np.float64)
    floor = Mesh.from_faces("floor", world, faces)
    lt = Light.rectangle(R @ [0, 0, H] + t, R @ [A, 0, 0], R @ [0, -B, 0])
    normal = (R @ [0, 0, 1.0]).astype(np.float32).astype(np.float64)
    # receiver points: the vertices, plus face centroids and edge midpoints rounded to
    # float32 (these sit ~1e-7 off their own, and neighbouring, face planes: without
    # the coplanarity rule the own face would hide the whole light from half of them)
    F = np.array(faces)
    cen = local[F].mean(axis=1)
    mid = 0.5 * (local[F[:, 0]] + local[F[:, 1]])
    loc_pts = np.concatenate([local, cen, mid])
    pts = (loc_pts @ R.T + t).astype(np.float32).astype(np.float64)
    r = Evaluator(Scene(lt, [floor])).evaluate(pts, np.tile(normal, (len(pts), 1)))
    want = [f_rect(-A - p[0], A - p[0], -B - p[1], B - p[1], H) for p in loc_pts]
    np.testing.assert_allclose(r.form_factor, want, rtol=2e-6)


def test_bad_input_messages():
    e = Evaluator(Scene(light(), [FLOOR]))
    with pytest.raises(ValueError, match="normals"):
        e.evaluate(O, np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        e.evaluate(np.zeros((2, 2)), np.zeros((2, 2)))


def test_evaluate_chunks_progress_and_cancel():
    sc = Scene(light(), [FLOOR])
    pts = np.c_[np.linspace(-1, 1, 10), np.zeros(10), np.zeros(10)]
    nrm = np.tile(UP, (10, 1))
    calls = []
    r = evaluate(sc, pts, nrm, chunk_size=3, progress=lambda d, t: calls.append((d, t)), backprojection=True)
    assert calls == [(3, 10), (6, 10), (9, 10), (10, 10)]
    np.testing.assert_allclose(r.form_factor, Evaluator(sc).evaluate(pts, nrm).form_factor, rtol=0, atol=0)
    assert len(r.backprojections) == 10
    with pytest.raises(Cancelled):
        evaluate(sc, pts, nrm, chunk_size=4, progress=lambda d, t: d < 4)


# ----------------------------------------------------------------- independent oracle
def _ray_hits(orig, dirs, tris):
    """Moller-Trumbore: does the segment orig + s*dirs, 0 < s < 1, hit any triangle?"""
    hit = np.zeros(len(dirs), dtype=bool)
    for a, b, c in tris:
        e1, e2 = b - a, c - a
        pv = np.cross(dirs, e2)
        det = pv @ e1
        ok = np.abs(det) > 1e-14
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = orig - a
        uu = (pv @ tv) * inv
        qv = np.cross(tv, e1)
        vv = (dirs @ qv) * inv
        ss = (qv @ e2) * inv
        hit |= ok & (uu >= 0) & (vv >= 0) & (uu + vv <= 1) & (ss > 1e-9) & (ss < 1 - 1e-9)
    return hit


def _mixed_weight(vis, w, n, s):
    """Total kernel weight of the cells a visibility boundary may cross: cells holding
    either end of a pair of neighbouring subsamples (also across cell borders) whose
    visibility differs. Samples are ordered (cell i, cell j, sub i, sub j)."""
    full = vis.reshape(n, n, s, s).transpose(0, 2, 1, 3).reshape(n * s, n * s)
    mark = np.zeros_like(full)
    dx = full[1:, :] != full[:-1, :]
    dy = full[:, 1:] != full[:, :-1]
    mark[1:, :] |= dx
    mark[:-1, :] |= dx
    mark[:, 1:] |= dy
    mark[:, :-1] |= dy
    cells = mark.reshape(n, s, n, s).any(axis=(1, 3))
    return float(np.sum(w.reshape(n, n, s * s).sum(axis=2)[cells]))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_against_ray_cast_quadrature(seed):
    """Random triangles and quads between the floor and the light; random tilted
    normals. Quadrature: the light is split into n x n cells, each into s x s
    subsamples; the kernel cos_x cos_y / (pi r^2) (zero below the horizon) times the
    visibility of a ray cast with an independent segment-triangle test. Error bound:
    cells whose subsamples all agree are smooth (midpoint error ~ (cell/h)^2 relative,
    < 1e-4 F here); a cell a shadow boundary crosses errs by at most its full weight;
    such cells are those where neighbouring subsamples (also across cell borders)
    disagree, so |err| <= 1e-4 F + 2 * (their total weight), the factor 2 covering
    boundary cells no subsample pair detects."""
    rng = np.random.default_rng(100 + seed)
    tris, faces_m = [], []
    for k in range(5):
        c = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.5, 0.5), rng.uniform(0.4, 1.6)])
        if k % 2:
            P = c + rng.normal(scale=0.35, size=(3, 3))
            tris.append(P)
            faces_m.append(Mesh.from_faces(f"t{k}", P, [[0, 1, 2]]))
        else:
            u, v = rng.normal(scale=0.3, size=(2, 3))
            P = np.array([c - u - v, c + u - v, c + u + v, c - u + v])
            tris += [P[[0, 1, 2]], P[[0, 2, 3]]]
            faces_m.append(Mesh.from_faces(f"q{k}", P, [[0, 1, 2, 3]]))
    sc = Scene(light(), [FLOOR] + faces_m)
    npt = 12
    pts = np.c_[rng.uniform(-1.2, 1.2, (npt, 2)), np.zeros(npt)]
    nrm = np.c_[rng.normal(scale=0.4, size=(npt, 2)), np.ones(npt)]
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    Fx = Evaluator(sc).evaluate(pts, nrm).form_factor
    n, s = 120, 3
    cell = np.array([2 * A / n, 2 * B / n])
    sub = (np.arange(s) + 0.5) / s
    ci, cj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    si, sj = np.meshgrid(sub, sub, indexing="ij")
    X = -A + (ci[..., None, None] + si) * cell[0]
    Y = -B + (cj[..., None, None] + sj) * cell[1]
    Yl = np.stack([X, Y, np.full_like(X, H)], axis=-1).reshape(-1, 3)
    dA = cell[0] * cell[1] / (s * s)
    for i in range(npt):
        d = Yl - pts[i]
        r2 = np.einsum("ij,ij->i", d, d)
        cos_x = np.maximum(d @ nrm[i], 0) / np.sqrt(r2)
        cos_y = d[:, 2] / np.sqrt(r2)
        vis = (~_ray_hits(pts[i], d, tris)) & (cos_x > 0)
        w = cos_x * cos_y / (np.pi * r2) * dA
        Fq = np.sum(w * vis)
        bound = 1e-4 * Fq + 2 * _mixed_weight(vis, w, n, s)
        assert abs(Fx[i] - Fq) <= bound + 1e-12, (i, Fx[i], Fq, bound)


# ----------------------------------------------------------------- closed meshes
BOX_FACES = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]  # outward


def box_mesh(name, lo, hi, faces=BOX_FACES, flip=False):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    V = np.array([[(lo, hi)[x][0], (lo, hi)[y][1], (lo, hi)[z][2]] for z in (0, 1) for y in (0, 1) for x in (0, 1)])
    fs = [f[::-1] for f in faces] if flip else faces
    return Mesh.from_faces(name, V, fs)


def test_closed_box_back_faces_equal_open_box_both_sides():
    # A box sunk into the floor (z from -0.3 to 0.8). Closed, it is handled with its back
    # faces only; without its bottom face (below the floor, so irrelevant to floor
    # points) it is open and handled with all faces. Both must agree, for floor points
    # outside the footprint and inside it (inside the solid: fully dark), and the same
    # with the normals flipped.
    lo, hi = [-0.2, -0.3, -0.3], [0.4, 0.2, 0.8]
    closed = box_mesh("box", lo, hi)
    flipped = box_mesh("box", lo, hi, flip=True)
    open_ = box_mesh("box", lo, hi, faces=BOX_FACES[1:])
    rng = np.random.default_rng(21)
    pts = np.c_[rng.uniform(-1.5, 1.5, (400, 2)), np.zeros(400)]
    nrm = np.tile(UP, (400, 1))
    ec = Evaluator(Scene(light(), [FLOOR, closed]))
    def flags(e, what):
        return set(getattr(e.parts, what)[e.parts.mesh == 1].tolist())

    assert flags(ec, "closed") == {1} and flags(ec, "convex_group") == {1}
    ef = Evaluator(Scene(light(), [FLOOR, flipped]))
    assert flags(ef, "closed") == {-1}
    eo = Evaluator(Scene(light(), [FLOOR, open_]))
    assert flags(eo, "closed") == {0}
    Fc, Ff, Fo = (e.evaluate(pts, nrm).form_factor for e in (ec, ef, eo))
    np.testing.assert_allclose(Fc, Fo, rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(Ff, Fo, rtol=1e-11, atol=1e-15)
    inside = (pts[:, 0] > lo[0]) & (pts[:, 0] < hi[0]) & (pts[:, 1] > lo[1]) & (pts[:, 1] < hi[1])
    assert inside.sum() > 5 and np.all(Fc[inside] == 0.0)
    assert np.any((Fc > 0) & (Fc < F_FULL * 0.9))  # some penumbra


def _l_prism(z0, z1, s=0.3, off=(-0.3, -0.2)):
    L2 = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], float) * s + off
    V = np.r_[np.c_[L2, np.full(6, z0)], np.c_[L2, np.full(6, z1)]]
    faces = [[5, 4, 3, 2, 1, 0], [6, 7, 8, 9, 10, 11]] + [[i, (i + 1) % 6, 6 + (i + 1) % 6, 6 + i] for i in range(6)]
    return Mesh.from_faces("Lprism", V, faces)


@pytest.mark.parametrize("seed", [0, 1])
def test_nonconvex_closed_mesh_against_quadrature(seed):
    """A closed, non-convex L-prism (its projections overlap) plus a second closed box:
    back-face handling and the overlap decomposition against the ray-cast quadrature
    (same error bound as test_against_ray_cast_quadrature)."""
    rng = np.random.default_rng(200 + seed)
    prism = _l_prism(0.6, 1.1)
    box = box_mesh("box", [0.3, 0.1, 0.9], [0.6, 0.4, 1.4])
    sc = Scene(light(), [FLOOR, prism, box])
    ev_ = Evaluator(sc)
    sel = ev_.parts.mesh >= 1
    assert set(ev_.parts.closed[sel].tolist()) == {1}
    assert set(ev_.parts.convex_group[sel].tolist()) == {-1, 2}  # the prism is not convex
    tris = []
    for mesh in (prism, box):
        for f in range(mesh.face_count):
            P = mesh.face_points(f)
            # fan from the corner with the smallest x + y: the L is star-shaped from
            # its inner-angle-free corner (0, 0), and rectangles from any corner
            P = np.roll(P, -int(np.argmin(P[:, 0] + P[:, 1])), axis=0)
            tris += [P[[0, i, i + 1]] for i in range(1, len(P) - 1)]
    npt = 10
    pts = np.c_[rng.uniform(-1.0, 1.0, (npt, 2)), np.zeros(npt)]
    nrm = np.tile(UP, (npt, 1))
    Fx = ev_.evaluate(pts, nrm).form_factor
    n, s = 120, 3
    cell = np.array([2 * A / n, 2 * B / n])
    sub = (np.arange(s) + 0.5) / s
    ci, cj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    si, sj = np.meshgrid(sub, sub, indexing="ij")
    X = -A + (ci[..., None, None] + si) * cell[0]
    Y = -B + (cj[..., None, None] + sj) * cell[1]
    Yl = np.stack([X, Y, np.full_like(X, H)], axis=-1).reshape(-1, 3)
    dA = cell[0] * cell[1] / (s * s)
    shadowed = 0
    for i in range(npt):
        d = Yl - pts[i]
        r2 = np.einsum("ij,ij->i", d, d)
        w = (d[:, 2] / np.sqrt(r2)) ** 2 / (np.pi * r2) * dA
        vis = ~_ray_hits(pts[i], d, tris)
        Fq = np.sum(w * vis)
        bound = 1e-4 * Fq + 2 * _mixed_weight(vis, w, n, s)
        assert abs(Fx[i] - Fq) <= bound + 1e-12, (i, Fx[i], Fq, bound)
        shadowed += Fq < 0.99 * F_FULL
    assert shadowed >= 3


def test_non_planar_quad_equals_its_triangulations():
    # A twisted quad is triangulated internally; seen from below without folds, its
    # shadow is the region bounded by its four edges whichever diagonal is used, so
    # both explicit triangulations must give the same F, and the backprojection shows
    # the quad's own four edges (never the diagonal).
    V = [[-0.1, -0.1, 1], [0.2, -0.1, 1.3], [0.2, 0.2, 1], [-0.1, 0.2, 1.4]]
    quad_ = Mesh.from_faces("q", V, [[0, 1, 2, 3]])
    t1 = Mesh.from_faces("t", V, [[3, 0, 1], [1, 2, 3]])
    t2 = Mesh.from_faces("t", V, [[0, 1, 2], [2, 3, 0]])
    p = np.array([[0.05, 0.02, 0.0]])
    rq = ev([quad_], p, bp=True)
    for t in (t1, t2):
        assert rq.form_factor[0] == pytest.approx(ev([t], p).form_factor[0], rel=1e-12)
    occ = {e.feature for lp in rq.backprojections[0].loops for e in lp if e.feature.kind == "occluder"}
    assert occ == {Feature("occluder", 1, 0, e) for e in range(4)}
    assert 0 < rq.form_factor[0] < F_FULL
