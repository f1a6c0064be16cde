"""Backprojection invariants of the exact evaluator (core.visibility) on receivers lying
on self-shadowing meshes, and regressions for the open-loop bug seen on
sample_scenes/disk_torus.blend.

Invariant: every loop is closed (consecutive edges share endpoints, the last end is the
first start, within the evaluator's 2D tolerance ``eps``) and Lambert's contour
integral over the loops equals the reported ``F``. ``F`` itself is proven elsewhere
(closed forms, ray-cast quadrature); here it only checks that the loops bound the
region whose ``F`` is reported. The allowance: thin projected polygons (width below
~4 eps) are left out of the loops (module docstring of core.visibility), each changing
the integral by at most ``2 eps D / (pi h^2)`` (area <= 2 eps D, kernel <= 1/(pi h^2),
``D`` the light's diameter, ``h`` the point's height over the light plane).
"""

import numpy as np
import pytest

from core.lambert import edge_terms
from core.scene import Light, Mesh, Scene
from core.visibility import Evaluator, Feature


def _rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def torus(rmaj, rmin, nu, nv, R=np.eye(3), t=np.zeros(3), f32=True):
    """Closed quad torus (planar trapezoid faces, outward normals), rotated by ``R``,
    moved by ``t`` and, like Blender data, rounded to float32."""
    a = 2 * np.pi * np.arange(nu) / nu
    b = 2 * np.pi * np.arange(nv) / nv
    A, Bb = np.meshgrid(a, b, indexing="ij")
    V = np.stack([(rmaj + rmin * np.cos(Bb)) * np.cos(A), (rmaj + rmin * np.cos(Bb)) * np.sin(A), rmin * np.sin(Bb)], -1)
    V = V.reshape(-1, 3) @ R.T + t
    if f32:
        V = V.astype(np.float32).astype(np.float64)
    F = [[i * nv + j, ((i + 1) % nu) * nv + j, ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv]
         for i in range(nu) for j in range(nv)]
    return Mesh.from_faces("torus", V, F)


def l_prism(z0, z1, R, t):
    """Closed non-convex L-shaped prism (outward), rotated and float32-rounded."""
    L2 = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], float) * 0.4 - 0.4
    V = np.r_[np.c_[L2, np.full(6, z0)], np.c_[L2, np.full(6, z1)]] @ R.T + t
    V = V.astype(np.float32).astype(np.float64)
    faces = [[5, 4, 3, 2, 1, 0], [6, 7, 8, 9, 10, 11]] + [[i, (i + 1) % 6, 6 + (i + 1) % 6, 6 + i] for i in range(6)]
    return Mesh.from_faces("Lprism", V, faces)


def polygon_light(k, radius, z, tilt):
    """Regular k-gon (a disk light for large k) emitting downwards, tilted about y."""
    ang = 2 * np.pi * np.arange(k) / k
    P = np.c_[radius * np.cos(ang), -radius * np.sin(ang), np.full(k, z)]  # CW from above
    P[:, 2] += tilt * P[:, 0]
    return Light(P)


def points_on_faces(mesh, rng, per_face, concentration=1.0):
    """Random points inside each face (Dirichlet weights of its corners; small
    ``concentration`` pushes them towards edges and corners) with the face's unit
    Newell normal."""
    P, N = [], []
    for f in range(mesh.face_count):
        Q = mesh.face_points(f)
        n = np.cross(Q, np.roll(Q, -1, axis=0)).sum(axis=0)
        n /= np.linalg.norm(n)
        for _ in range(per_face):
            P.append(rng.dirichlet(np.full(len(Q), concentration)) @ Q)
            N.append(n)
    return np.array(P), np.array(N)


def loop_defects(bp, eps):
    """Problems of one backprojection's loops (empty list: all closed)."""
    out = []
    for lp in bp.loops:
        if len(lp) < 3:
            out.append(f"loop of {len(lp)} edges")
        for e0, e1 in zip(lp, lp[1:] + lp[:1]):
            gap = float(np.linalg.norm(e0.end - e1.start))
            if gap > eps:
                out.append(f"gap {gap:.3g} after {e0.feature}")
    return out


def loops_lambert(bp, x, n):
    return sum(float(edge_terms(e.start - x, e.end - e.start, n)) for lp in bp.loops for e in lp)


def check_invariants(ev, P, N):
    r = ev.evaluate(P, N, backprojection=True)
    lt = ev.scene.light
    D = float(np.max(np.linalg.norm(lt.vertices[:, None] - lt.vertices[None], axis=2)))
    h = (P - lt.centroid) @ lt.normal
    for i, bp in enumerate(r.backprojections):
        bad = loop_defects(bp, ev.eps)
        assert not bad, (i, P[i].tolist(), N[i].tolist(), bad, bp.topology())
        if h[i] > ev.tol:
            allow = 1e-10 * r.form_factor[i] + 1e-15 + 2 * ev.eps * D / (np.pi * h[i] ** 2)
            lam = loops_lambert(bp, P[i], N[i])
            assert abs(lam - r.form_factor[i]) <= allow, (i, lam, r.form_factor[i])
    return r


@pytest.mark.parametrize("seed", range(6))
def test_loops_close_on_self_shadowing_meshes(seed):
    """A float32-rounded, rotated torus (it shadows itself) and a non-convex closed
    L-prism under a polygon light; receivers on their own faces with face normals,
    half of them pushed towards edges and corners."""
    rng = np.random.default_rng(seed)
    R = _rotation(rng)
    R = np.linalg.qr(np.eye(3) + 0.4 * (R - np.eye(3)))[0]  # a moderate random tilt
    R *= np.sign(np.linalg.det(R))
    tor = torus(1.0, rng.uniform(0.3, 0.5), int(rng.integers(10, 20)), int(rng.integers(6, 12)), R, rng.uniform(-0.2, 0.2, 3))
    prism = l_prism(0.2, 0.9, R, np.array([1.6, 0.3, 0.0]))
    lt = polygon_light(int(rng.choice([4, 7, 32, 64])), rng.uniform(0.3, 1.0), rng.uniform(2.0, 3.0), rng.uniform(-0.3, 0.3))
    ev = Evaluator(Scene(lt, [tor, prism]))
    conc = 0.2 if seed % 2 else 1.0
    P1, N1 = points_on_faces(tor, rng, 3, conc)
    P2, N2 = points_on_faces(prism, rng, 12, conc)
    r = check_invariants(ev, np.r_[P1, P2], np.r_[N1, N2])
    kinds = {e.feature.kind for bp in r.backprojections for lp in bp.loops for e in lp}
    assert kinds == {"light", "horizon", "occluder"}  # the cases in question do occur


def uv_sphere(nu, nv, R, t):
    """Closed convex UV sphere (planar quads, triangle fans at the poles), float32."""
    V = [[0, 0, 1.0], [0, 0, -1.0]]
    for j in range(1, nv):
        th = np.pi * j / nv
        for i in range(nu):
            ph = 2 * np.pi * i / nu
            V.append([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
    V = (np.array(V) @ R.T + t).astype(np.float32).astype(np.float64)

    def ring(j, i):
        return 2 + (j - 1) * nu + i % nu

    F = [[0, ring(1, i), ring(1, i + 1)] for i in range(nu)]
    F += [[ring(j, i), ring(j + 1, i), ring(j + 1, i + 1), ring(j, i + 1)] for j in range(1, nv - 1) for i in range(nu)]
    F += [[1, ring(nv - 1, i + 1), ring(nv - 1, i)] for i in range(nu)]
    return Mesh.from_faces("sphere", V, F)


@pytest.mark.parametrize("seed", range(3))
def test_convex_solid_never_shadows_points_on_its_faces(seed):
    """Independent oracle: the whole of a convex solid lies on or below the tangent plane
    of any point on its surface, so it hides nothing from such a point; F equals that of
    the same point with the mesh absent, and no occluder feature appears. Float32
    rounding puts the neighbours' shared vertices up to ~1e-8 above the tangent plane;
    that must not create shadow slivers along the horizon (the disk_torus bug: those
    slivers broke loops and made the topology depend on rounding)."""
    rng = np.random.default_rng(40 + seed)
    R = _rotation(rng)
    sph = uv_sphere(24, 12, R, np.array([0.1, -0.2, 0.0]))
    lt = polygon_light(64, 0.6, 2.5, 0.2)
    with_mesh = Evaluator(Scene(lt, [sph]))
    without = Evaluator(Scene(lt, [Mesh.from_faces("far", [[9, 9, -9], [9.1, 9, -9], [9, 9.1, -9]], [[0, 1, 2]])]))
    P, N = points_on_faces(sph, rng, 4, 0.3)
    r = check_invariants(with_mesh, P, N)
    F0 = without.evaluate(P, N).form_factor
    np.testing.assert_allclose(r.form_factor, F0, rtol=1e-12, atol=1e-16)
    occ = [(i, e.feature) for i, bp in enumerate(r.backprojections) for lp in bp.loops for e in lp if e.feature.kind == "occluder"]
    assert occ == []
    assert sum(Feature("horizon", -1, -1, -1) in {e.feature for lp in bp.loops for e in lp} for bp in r.backprojections) > 20


# ----------------------------------------------------------------- regressions
H = 2.0
RECT = Light.rectangle([0, 0, H], [1, 0, 0], [0, -0.6, 0])  # [-1, 1] x [-0.6, 0.6] at z = H, emits down


def test_neighbour_face_along_the_horizon():
    """The disk_torus failure, reduced: the receiver (origin, tilted normal n) lies on
    face S-P-Q; the neighbour P-Q-R across the shared edge PQ folds down (convex fold),
    and PQ is lifted by d (float32-like noise) above the tangent plane. The horizon
    cuts the light at x = -0.5. Before the fix, the clip left a sliver of the neighbour
    between the horizon and PQ's projection; at widths near eps its two long edges were
    merged as one line and the horizon piece they covered was lost (two open chains).
    For every d below the plane tolerance the neighbour hides nothing: the visible part
    is exactly {x >= -0.5} of the light, with the closed form checked through Lambert
    over the hand-built loop."""
    n = np.array([4.0, 0, 1]) / np.sqrt(17.0)
    x = np.zeros((1, 3))
    corners = np.array([[-0.5, -0.6, H], [-0.5, 0.6, H], [1, 0.6, H], [1, -0.6, H]])  # CCW seen from x
    F_half = sum(float(edge_terms(corners[i], corners[(i + 1) % 4] - corners[i], n)) for i in range(4))
    want = {(Feature("horizon", -1, -1, -1), Feature("light", -1, -1, 0), Feature("light", -1, -1, 1), Feature("light", -1, -1, 2))}
    for d in np.geomspace(1e-13, 2e-6, 150):  # up to the plane tolerance (1e-6 R, R >= 2)
        P = np.array([-0.1, -0.5, 0.4]) + d * n
        Q = np.array([-0.1, 0.5, 0.4]) + d * n
        R, S = np.array([-0.5, 0, 0.3]), np.array([0.1, 0, -0.4])
        mesh = Mesh.from_faces("fold", np.array([P, Q, S, R]), [[0, 1, 2], [1, 0, 3]])
        ev = Evaluator(Scene(RECT, [mesh]))
        r = check_invariants(ev, x, n[None])
        assert set(r.backprojections[0].topology()) == want, (d, r.backprojections[0].topology())
        assert r.form_factor[0] == pytest.approx(F_half, rel=1e-12)


def test_concave_fold_neighbour_edge_lies_on_the_horizon():
    """As above but the neighbour folds up (concave fold) and shadows: with the shared
    edge within the plane tolerance of the tangent plane its projection is the horizon
    itself, whatever the sign of the noise, so the topology is the same for all d: the
    neighbour's far edge RP and RQ bound the shadow, the horizon and PQ never show
    together. Reference: d = 0 (PQ exactly in the tangent plane). The shadow triangle
    runs from the horizon to beyond light edge 1 and splits the visible part in two."""
    n = np.array([4.0, 0, 1]) / np.sqrt(17.0)
    x = np.zeros((1, 3))
    S = np.array([0.1, 0, -0.4])
    R = np.array([-0.1, 0.0, 0.4]) + 0.25 * n + np.array([0.1, 0, 0])  # above the tangent plane

    def run(d):
        P = np.array([-0.1, -0.05, 0.4]) + d * n  # PQ projects to y in [-0.25, 0.25] on x = -0.5
        Q = np.array([-0.1, 0.05, 0.4]) + d * n
        mesh = Mesh.from_faces("fold", np.array([P, Q, S, R]), [[0, 1, 2], [1, 0, 3]])
        return check_invariants(Evaluator(Scene(RECT, [mesh])), x, n[None])

    ref = run(0.0)
    topo = ref.backprojections[0].topology()
    feats = {f for cyc in topo for f in cyc}
    assert len(topo) == 2 and {f.kind for f in feats} == {"light", "horizon", "occluder"}
    assert Feature("occluder", 0, 0, 0) not in feats  # PQ (face 0 edge 0) is on the horizon
    for d in np.r_[-np.geomspace(1e-13, 2e-6, 40), np.geomspace(1e-13, 2e-6, 40)]:
        r = run(d)
        assert r.backprojections[0].topology() == topo, d
        assert r.form_factor[0] == pytest.approx(ref.form_factor[0], rel=1e-10)


def test_thin_sliver_along_a_light_edge():
    """An occluder quad whose edge runs at distance d inside (or outside) the side plane
    through the point and light edge x = 1, optionally slightly tilted: the clip leaves a
    sliver B along that light edge, with a short light-edge side whose line is only known
    to ~1e-16 / its length. Before the fix, the long light edge of L' was tested against
    that extrapolated line (a piece wrongly 'inside' B: a stray one-edge loop) and slivers
    thinner than eps lost their boundary in the line merge. Every case must give closed
    loops whose Lambert integral is F."""
    x, n = np.zeros((1, 3)), np.array([[0, 0, 1.0]])
    checked = 0
    for d in np.geomspace(1e-14, 1e-4, 60):
        for tilt in (0.0, 1e-9, 1e-7, 1e-4, 0.05):
            for inside in (True, False):
                a = 0.5 - d if inside else 0.5 + d
                V = np.array([[a, -0.2, 1.0], [a + tilt, 0.5, 1.0], [1.5, 0.5, 1.0], [1.5, -0.2, 1.0]])
                mesh = Mesh.from_faces("o", V, [[0, 1, 2, 3]] if inside else [[0, 3, 2, 1]])
                check_invariants(Evaluator(Scene(RECT, [mesh])), x, n)
                checked += 1
    assert checked == 600
