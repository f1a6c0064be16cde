"""EV/VE wedges: finding (core/surfaces/wedges.py) and casting (core/cast_wedge.py).

Oracles, all independent of the code under test:
* hand-derived curves (similar triangles) for a rotated square and a tetrahedron over a
  floor, with silhouettes decided by the convex-polyhedron vertex rule written here;
* brute-force soundness: at points of every curve, the line through the occluder feature
  meets the light feature and is unobstructed (ray/triangle tests written here), and the
  exact evaluator's backprojection topology differs on the two sides of the curve;
* brute-force completeness: topology changes found by dense sampling + bisection along
  lines on the floor all lie on an emitted EV/VE curve or on a D1 plane;
* D1 absorption: a wedge is dropped exactly when its generator points lie on a D1 plane.
"""

import numpy as np
import pytest

from core.cast_wedge import cast_wedges, upper_envelope
from core.curves import CurveKind
from core.scene import Light, Mesh, Scene, SceneError
from core.surfaces.d1 import coplanarity_tolerance, find_d1_surfaces
from core.surfaces.wedges import find_wedges
from core.visibility import Evaluator

BOX_FACES = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
TET_FACES = [[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]]  # outward


def rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def rot_z(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def floor(size=30.0):
    s = size
    return Mesh.from_faces("floor", [[-s, -s, 0], [s, -s, 0], [s, s, 0], [-s, s, 0]], [[0, 1, 2, 3]])


def square_light(H=3.0, half=1.0):
    return Light.rectangle([0, 0, H], [half, 0, 0], [0, -half, 0])  # emits -z


def box_mesh(name, center, half, R):
    c = np.asarray(center, dtype=float)
    corners = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                        [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=float) * half
    return Mesh.from_faces(name, corners @ R.T + c, BOX_FACES)


def tet_mesh(name, center, size, R):
    v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float) * size
    return Mesh.from_faces(name, v @ R.T + np.asarray(center, dtype=float), TET_FACES)


def by_generators(curves):
    out = {}
    for c in curves:
        out.setdefault(c.generators, []).append(c)
    return out


def same_segment(pts, a, b, tol):
    return (np.allclose(pts[0], a, atol=tol) and np.allclose(pts[1], b, atol=tol)) or (
        np.allclose(pts[0], b, atol=tol) and np.allclose(pts[1], a, atol=tol))


# --------------------------------------------------------------------------- brute force
def triangles(scene, occluders_only=True):
    tris, owner = [], []
    for mid, m in enumerate(scene.meshes):
        if occluders_only and not m.occluder:
            continue
        for f in range(m.face_count):
            loop = m.face(f)
            for j in range(1, len(loop) - 1):
                tris.append(m.vertices[[loop[0], loop[j], loop[j + 1]]])
                owner.append((mid, f))
    return np.array(tris), owner


def segment_hits(x, y, tris, eps=1e-12):
    """Points where segment x->y meets triangles (Moller-Trumbore, closed triangles)."""
    d = y - x
    e1 = tris[:, 1] - tris[:, 0]
    e2 = tris[:, 2] - tris[:, 0]
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-14
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = x - tris[:, 0]
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = (q @ d) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps) & (t >= -eps) & (t <= 1 + eps)
    return x + t[hit, None] * d


def point_segment_distance(x, a, b):
    d = b - a
    t = np.clip((x - a) @ d / (d @ d), 0.0, 1.0)
    return np.linalg.norm(x - (a + t * d))


def brute_force_check(scene, curve, samples=(0.2, 0.5, 0.8)):
    """The line from points of ``curve`` through its occluder feature meets the light
    feature, the feature lies between, and nothing else blocks the segment to the light."""
    light = scene.light
    nL, dL = light.normal, light.offset
    scale = scene.scale
    tris, _ = triangles(scene)
    tol = coplanarity_tolerance(scene)
    lg, og = curve.generators
    m = scene.meshes[og[1]]
    for t in samples:
        x = curve.points[0] + t * (curve.points[1] - curve.points[0])
        if curve.kind == CurveKind.EEV:
            # lg = the occluder vertex, og = the occluder edge: the line from x through V
            # meets the edge and the light polygon, both generators between x and the light
            V = scene.meshes[lg[1]].vertices[lg[2]]
            P, Q = m.vertices[og[2]], m.vertices[og[3]]
            tau = (dL - nL @ x) / (nL @ (V - x))
            assert tau > 1.0, "the vertex is not between the point and the light"
            y = x + tau * (V - x)
            lv = light.vertices
            k = len(lv)
            side = [np.cross(lv[(i + 1) % k] - lv[i], y - lv[i]) @ nL for i in range(k)]
            assert min(side) > -1e-7 * scale, "the line misses the light"
            d1, d2 = y - x, Q - P
            A = np.array([[d1 @ d1, -d1 @ d2], [d1 @ d2, -d2 @ d2]])
            s_, u_ = np.linalg.solve(A, [(P - x) @ d1, (P - x) @ d2])
            assert 0 < s_ < 1 and -1e-9 <= u_ <= 1 + 1e-9, "the edge is not between point and light"
            assert np.linalg.norm(x + s_ * d1 - (P + u_ * d2)) < 1e-7 * scale, "the line misses the edge"
            gen_dist = lambda z: min(np.linalg.norm(z - V), point_segment_distance(z, P, Q))  # noqa: E731
        elif curve.kind == CurveKind.EV:
            V = m.vertices[og[2]]
            i = lg[1]
            a, b = light.vertices[i], light.vertices[(i + 1) % len(light.vertices)]
            tau = (dL - nL @ x) / (nL @ (V - x))
            assert tau > 1.0, "the vertex is not between the point and the light"
            y = x + tau * (V - x)
            assert point_segment_distance(y, a, b) < 1e-7 * scale, "the line misses the light edge"
            gen_dist = lambda z: np.linalg.norm(z - V)  # noqa: E731
        else:
            L = light.vertices[lg[1]]
            P, Q = m.vertices[og[2]], m.vertices[og[3]]
            y = L
            # the segment x->L crosses segment PQ
            d1, d2 = L - x, Q - P
            A = np.array([[d1 @ d1, -d1 @ d2], [d1 @ d2, -d2 @ d2]])
            r = P - x
            s_, u_ = np.linalg.solve(A, [r @ d1, r @ d2])
            assert 0 < s_ < 1 and -1e-9 <= u_ <= 1 + 1e-9, "the edge is not between point and light"
            assert np.linalg.norm(x + s_ * d1 - (P + u_ * d2)) < 1e-7 * scale, "the line misses the edge"
            gen_dist = lambda z: point_segment_distance(z, P, Q)  # noqa: E731
        # Obstacles within the coplanarity tolerance of the generator count as touching it
        # (the stated policy of core/cast_wedge.py).
        for h in segment_hits(x, y, tris):
            near = min(np.linalg.norm(h - x), np.linalg.norm(h - y), gen_dist(h))
            assert near < tol, f"blocked at {h} (curve {curve.generators} on {curve.receiver})"


def topology_changes_across(ev, scene, curve, samples=(0.37, 0.61), delta=1e-6):
    m, f = curve.receiver
    nf = scene.meshes[m].face_normals()[f]
    d = curve.points[1] - curve.points[0]
    perp = np.cross(nf, d)
    perp /= np.linalg.norm(perp)
    xs = np.array([curve.points[0] + t * d for t in samples])
    dl = delta * scene.scale
    nrm = np.repeat(nf[None], len(xs), axis=0)
    a = ev.evaluate(xs + dl * perp, nrm, backprojection=True).backprojections
    b = ev.evaluate(xs - dl * perp, nrm, backprojection=True).backprojections
    return all(p.topology() != q.topology() for p, q in zip(a, b))


# --------------------------------------------------------------------------- hand cases
def test_rotated_square_over_floor_similar_triangles():
    """A square (one quad, open mesh) at height h, rotated by theta about z, under a square
    light at height H. With k = H / (H - h) a ray from light point y through occluder point
    z lands at k z + (1 - k) y. VE: every light vertex with every edge (one face: always a
    silhouette), the image of the edge. EV: every light edge with every vertex: the quad's
    single corner at V meets any EV plane in at most one ray from V, which is on one side of
    every line through V, so each vertex's image crosses each light edge's image (a real
    event): the full image of the light edge."""
    H, h, c, theta = 3.0, 1.0, 0.5, 0.3
    sq = np.array([[-c, -c, h], [c, -c, h], [c, c, h], [-c, c, h]]) @ rot_z(theta).T
    light = square_light(H)
    scene = Scene(light, [floor(), Mesh.from_faces("square", sq, [[0, 1, 2, 3]])])
    k = H / (H - h)
    curves = cast_wedges(scene, find_wedges(scene))
    assert all(c.receiver == (0, 0) for c in curves)
    got = by_generators(curves)
    lv = light.vertices
    expected = {}
    for i in range(4):
        for e in range(4):
            P, Q = sq[e], sq[(e + 1) % 4]
            key = (("light-vertex", i), ("edge", 1, *sorted((e, (e + 1) % 4))))
            expected[key] = (k * P + (1 - k) * lv[i], k * Q + (1 - k) * lv[i])
    for i in range(4):
        a, b = lv[i], lv[(i + 1) % 4]
        for v in range(4):
            V = sq[v]
            expected[(("light-edge", i), ("vertex", 1, v))] = (k * V + (1 - k) * a, k * V + (1 - k) * b)
    assert set(got) == set(expected)
    for key, (a, b) in expected.items():
        assert len(got[key]) == 1
        assert same_segment(got[key][0].points, a, b, 1e-9), key


def tetra_expected(scene, tet, light):
    """Expected VE floor curves of a single convex occluder: silhouette edges by the convex
    polyhedron rule (the other vertices on one side of the plane), full images on z = 0."""
    V = tet.vertices
    lv = light.vertices
    nL, dL = light.normal, light.offset
    edges = {tuple(sorted((f[j], f[(j + 1) % 3]))) for f in TET_FACES for j in range(3)}
    out = {}

    def land(y, z):  # the ray from y through z meets z = 0
        return y + (z - y) * (y[2] / (y[2] - z[2]))

    def one_side(pts, n, d):
        s = pts @ n - d
        return np.all(s > 1e-9) or np.all(s < -1e-9)

    for i, L in enumerate(lv):
        for (p, q) in edges:
            n = np.cross(V[p] - L, V[q] - L)
            others = np.delete(V, [p, q], axis=0)
            if one_side(others, n, n @ L):
                out[(("light-vertex", i), ("edge", 1, p, q))] = (land(L, V[p]), land(L, V[q]))
    return out


def tangent(V, v, d):
    """The line through vertex v of a convex polytope with direction d misses its interior:
    projected along d, vertex v is on the boundary of the convex hull of the projections."""
    d = d / np.linalg.norm(d)
    e1 = np.cross(d, [0.3, 0.5, 0.8])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    P = np.stack([(V - V[v]) @ e1, (V - V[v]) @ e2], axis=1)
    others = np.delete(P, v, axis=0)
    angles = np.sort(np.arctan2(others[:, 1], others[:, 0]))
    gaps = np.diff(np.append(angles, angles[0] + 2 * np.pi))
    return np.max(gaps) >= np.pi - 1e-9  # all others within a half-plane through v


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_single_tetrahedron_hand(seed):
    """VE: exactly the silhouette edges, full images. EV: along each light edge, our curves
    cover exactly the points y whose line through V is tangent to the tetrahedron (hull test
    here, sampled), landing where the similar-triangle map sends them."""
    rng = np.random.default_rng(seed)
    light = square_light(4.0, 1.0)
    tet = tet_mesh("tet", [rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), 1.8], 0.5, rotation(rng))
    scene = Scene(light, [floor(60.0), tet])
    expected = tetra_expected(scene, tet, light)
    curves = cast_wedges(scene, find_wedges(scene))
    # Rays beyond a silhouette of a convex solid leave it: no curve on the tetrahedron.
    assert all(c.receiver == (0, 0) for c in curves)
    got = by_generators(curves)
    ve = {k: v for k, v in got.items() if k[0][0] == "light-vertex"}
    assert set(ve) == set(expected)
    for key, (a, b) in expected.items():
        assert len(ve[key]) == 1 and same_segment(ve[key][0].points, a, b, 1e-8), key
    V = tet.vertices
    lv = light.vertices
    for i in range(4):
        a, b = lv[i], lv[(i + 1) % 4]
        for v in range(4):
            key = (("light-edge", i), ("vertex", 1, v))
            segs = [c.points for c in got.get(key, [])]
            for s in np.linspace(0.0025, 0.9975, 200):
                y = a + s * (b - a)
                land = y + (V[v] - y) * (y[2] / (y[2] - V[v][2]))
                on = any(point_segment_distance(land, p, q) < 1e-9 for p, q in segs)
                t = tangent(V, v, V[v] - y)
                near_switch = any(tangent(V, v, V[v] - (a + (s + ds) * (b - a))) != t for ds in (-2e-3, 2e-3))
                if not near_switch:
                    assert on == t, (key, s, on, t)


def test_occluded_wedge_is_cut_hand_case():
    """A big horizontal plate between the light and the square hides one side of the
    light: the EV wedge of a light edge hidden by the plate is gone, and a VE wedge whose
    light vertex is hidden too. Plate: z = 2.5, covering y > 0.2 above the square (the
    light is y in [-1, 1] at z = 3). Light vertices with y = +1 are hidden from the whole
    square (the plate blocks every segment from the square's points up to them), so no
    VE curve of those vertices survives; light vertices with y = -1 are seen."""
    H, h, c = 3.0, 1.0, 0.5
    sq = np.array([[-c, -c, h], [c, -c, h], [c, c, h], [-c, c, h]]) @ rot_z(0.3).T
    plate = Mesh.from_faces("plate", [[-9, 0.2, 2.5], [9, 0.2, 2.5], [9, 9, 2.5], [-9, 9, 2.5]], [[0, 1, 2, 3]])
    scene = Scene(square_light(H), [floor(), Mesh.from_faces("square", sq, [[0, 1, 2, 3]]), plate])
    curves = cast_wedges(scene, find_wedges(scene))
    lv = scene.light.vertices
    sq_ve = [c for c in curves if c.kind == CurveKind.VE and c.generators[1][1] == 1]
    assert sq_ve
    for cv in sq_ve:
        assert lv[cv.generators[0][1]][1] < 0, "VE of a light vertex hidden by the plate"
    for cv in curves:
        brute_force_check(scene, cv)


# --------------------------------------------------------------------------- D1 absorption
def test_axis_aligned_square_all_absorbed():
    """Axis-aligned square under an axis-aligned square light: every EV/VE plane of the
    square contains a light edge and a parallel square edge, i.e. is a D1 plane."""
    c, h = 0.5, 1.0
    sq = np.array([[-c, -c, h], [c, -c, h], [c, c, h], [-c, c, h]])
    scene = Scene(square_light(), [Mesh.from_faces("square", sq, [[0, 1, 2, 3]])])
    d1 = find_d1_surfaces(scene)
    tol = coplanarity_tolerance(scene)
    kept = find_wedges(scene, d1_surfaces=d1)
    everything = find_wedges(scene, d1_surfaces=[])
    # degenerate: each vertex has one edge in the plane of a parallel light edge, so all
    # 4 x 4 EV pairs pass the silhouette rule, plus the 16 VE pairs
    assert len(everything) == 32 and kept == []
    # the rule: absorbed iff all generator points lie within tol of some D1 plane
    for w in everything:
        assert any(np.all(np.abs(w.generator_points @ s.normal - s.offset) <= tol) for s in d1)


@pytest.mark.parametrize("angle_factor,absorbed", [(0.1, True), (30.0, False)])
def test_absorption_threshold(angle_factor, absorbed):
    """Rotate the square by an angle that moves its corners by angle_factor * tol off the
    D1 planes: below tol the wedges are absorbed (and D1 surfaces exist), well above they
    are EV/VE wedges and no D1 plane contains them."""
    c, h = 0.5, 1.0
    base = np.array([[-c, -c, h], [c, -c, h], [c, c, h], [-c, c, h]])
    scene0 = Scene(square_light(), [Mesh.from_faces("square", base, [[0, 1, 2, 3]])])
    tol = coplanarity_tolerance(scene0)
    theta = angle_factor * tol / c / 2.0  # corner moves ~ c * theta; plane offsets ~ that
    sq = base @ rot_z(theta).T
    scene = Scene(square_light(), [Mesh.from_faces("square", sq, [[0, 1, 2, 3]])])
    stats = {}
    kept = find_wedges(scene, stats=stats)
    if absorbed:
        assert kept == [] and stats["absorbed"] == stats["silhouettes"] > 0
    else:
        d1 = find_d1_surfaces(scene)
        assert stats["absorbed"] == 0 and len(kept) == 32  # 16 EV + 16 VE (lone quad)
        for w in kept:
            assert not any(np.all(np.abs(w.generator_points @ s.normal - s.offset) <= tol) for s in d1)


# --------------------------------------------------------------------------- silhouettes
def test_silhouette_rules_reflex_corner_and_behind_light():
    """An L-shaped (non-convex) horizontal sheet. Its reflex vertex V is a corner of the
    sheet's outline from every direction (its two edges are boundary edges), so every
    light edge gives an EV wedge over the whole edge -- also where the plane through V has
    both edges on one side and the line through V passes through the sheet (the old
    flatland cross-section rule dropped those). Oracle: the exact evaluator's topology on
    the floor changes across each wedge plane at two rays of each wedge. A face behind the
    light plane generates nothing."""
    h = 1.0
    L = np.array([[0, 0, h], [1, 0, h], [1, 0.4, h], [0.4, 0.4, h], [0.4, 1, h], [0, 1, h]]) - [0.5, 0.5, 0]
    L = L @ rot_z(0.2).T
    behind = np.array([[0, 0, 5.0], [0.3, 0, 5.0], [0, 0.3, 5.2]])
    light = square_light()
    scene = Scene(light, [Mesh.from_faces("L", L, [[0, 1, 2, 3, 4, 5]]),
                          Mesh.from_faces("behind", behind, [[0, 1, 2]])])
    ws = find_wedges(scene, d1_surfaces=[])
    reflex = {w.light_index: w for w in ws if w.kind == CurveKind.EV and w.mesh == 0 and w.feature == (3,)}
    lv = light.vertices
    oracle_scene = Scene(light, [floor()] + list(scene.meshes))
    ev = Evaluator(oracle_scene)
    kinds = set()
    V = L[3]
    for i in range(4):
        a, b = lv[i], lv[(i + 1) % 4]
        n = np.cross(b - a, V - a)
        n /= np.linalg.norm(n)
        kinds.add(bool(np.sign(n @ (L[2] - V)) == np.sign(n @ (L[4] - V))))
        assert i in reflex and reflex[i].s_ranges == ((0.0, 1.0),)
        for s_ in (0.3, 0.7):
            d = V - (a + s_ * (b - a))
            x = V - V[2] / d[2] * d  # on the floor z = 0
            topo = []
            for e in (-1e-4, 1e-4):
                p = x + e * n
                p[2] = 0.0
                topo.append(ev.evaluate(p[None], np.array([[0, 0, 1.0]]), backprojection=True)
                            .backprojections[0].topology())
            assert topo[0] != topo[1], (i, s_)
    assert kinds == {True, False}  # both situations occur in this scene
    assert not [w for w in ws if w.mesh == 1]


@pytest.mark.parametrize("centre,triangulate", [((3.0, 0.0, 3.5), False), ((3.0, 0.9, 1.9), True),
                                                ((4.0, -0.7, 3.0), True)])
def test_saddle_vertex_window_corner(centre, triangulate):
    """A thick wall with a square window (quads, or triangulated). At a window corner the
    line through the corner passes between wall material on both sides, yet the corner is
    a vertex of the hole's outline seen from below: EV events exist there (the cell oracle
    found them missing on the peer scene 'wall'; the former cross-section rule missed
    about half of the events below). Oracle: at floor points on the ray through each
    corner from three points of each light edge, wherever the exact evaluator's topology
    differs on the two sides of the EV plane, a wedge of that corner and light edge must
    cover that ray. The light is rotated so that no light edge is parallel to a wall edge
    (then the plane would be a D1 surface through two corners)."""
    import itertools

    # wall: the slab 0.9 <= x <= 1.1, |y| <= 2, 0 <= z <= 2, with a hole |y| <= 0.4, 0.8 <= z <= 1.6
    xs, ys, zs = (0.9, 1.1), (-2.0, -0.4, 0.4, 2.0), (0.0, 0.8, 1.6, 2.0)
    verts = [(x, y, z) for x in xs for y in ys for z in zs]
    vid = {v: i for i, v in enumerate(verts)}
    faces = []

    def add(f):
        faces.extend([f[:3], [f[0], f[2], f[3]]] if triangulate else [f])

    for x in xs:  # front and back faces, minus the hole
        for j, k in itertools.product(range(3), range(3)):
            if (j, k) == (1, 1):
                continue
            q = [(x, ys[j], zs[k]), (x, ys[j + 1], zs[k]), (x, ys[j + 1], zs[k + 1]), (x, ys[j], zs[k + 1])]
            add([vid[p] for p in (q if x > 1 else q[::-1])])
    for (y0, z0), (y1, z1) in [((ys[1], zs[1]), (ys[2], zs[1])), ((ys[2], zs[1]), (ys[2], zs[2])),
                               ((ys[2], zs[2]), (ys[1], zs[2])), ((ys[1], zs[2]), (ys[1], zs[1]))]:
        add([vid[(0.9, y0, z0)], vid[(0.9, y1, z1)], vid[(1.1, y1, z1)], vid[(1.1, y0, z0)]])
    wall = Mesh.from_faces("wall", np.array(verts, dtype=float), faces)
    c, sn = np.cos(0.37), np.sin(0.37)
    light = Light.rectangle(centre, [0.3 * sn, 0.3 * c, 0.05], [0.3 * c, -0.3 * sn, 0])  # emits down
    scene = Scene(light, [floor(), wall])
    ws = {(w.light_index, w.feature[0]): w for w in find_wedges(scene, d1_surfaces=[])
          if w.kind == CurveKind.EV and w.mesh == 1}
    ev = Evaluator(scene)
    lv = light.vertices
    changes = 0
    for V in [(x, y, z) for x in xs for y in (-0.4, 0.4) for z in (0.8, 1.6)]:
        v = vid[V]
        P = np.array(V)
        for i in range(4):
            a, b = lv[i], lv[(i + 1) % 4]
            n = np.cross(b - a, P - a)
            n /= np.linalg.norm(n)
            for s_ in (0.25, 0.5, 0.75):
                d = P - (a + s_ * (b - a))
                x = P - P[2] / d[2] * d  # where the ray through V meets the floor
                topo = []
                for e in (-1e-5, 1e-5):
                    p = x + e * n
                    p[2] = 0.0
                    topo.append(ev.evaluate(p[None], np.array([[0, 0, 1.0]]), backprojection=True)
                                .backprojections[0].topology())
                if topo[0] != topo[1]:
                    changes += 1
                    w = ws.get((i, v))
                    assert w is not None and any(lo <= s_ <= hi for lo, hi in w.s_ranges), (V, i, s_)
    assert changes >= 20, "the window corners do cast EV events on the floor"
    for cv in cast_wedges(scene, list(ws.values())):
        brute_force_check(scene, cv)


def test_bad_input():
    with pytest.raises(SceneError):
        find_wedges("not a scene")
    scene = Scene(square_light(), [floor()])
    with pytest.raises(SceneError):
        find_wedges(scene, tol=0.0)


def test_upper_envelope_crossing_lines():
    """Two crossing affine functions on [0, 1] and a short third one: the envelope is
    solved exactly at the crossing s = 0.5."""
    env = upper_envelope(np.array([0.0, 0.0, 0.8]), np.array([1.0, 1.0, 0.9]),
                         np.array([0.0, 1.0, 10.0]), np.array([2.0, 0.0, 0.0]))
    assert [j for _, _, j in env] == [1, 0, 2, 0]
    assert env[0][1] == pytest.approx(0.5) and env[2][:2] == (0.8, 0.9)


# --------------------------------------------------------------------------- random scenes
def random_scene(seed, n_objects):
    rng = np.random.default_rng(seed)
    # a generic rectangle light, tilted, emitting downwards
    R = rotation(rng)
    u, v = R[:, 0] * rng.uniform(0.5, 1.0), R[:, 1] * rng.uniform(0.5, 1.0)
    if np.cross(u, v)[2] > 0:
        v = -v
    nz = np.cross(u, v)
    nz /= np.linalg.norm(nz)
    if nz[2] > -0.6:  # keep it facing down enough
        return random_scene(seed + 1000, n_objects)
    light = Light.rectangle([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), 4.0], u, v)
    meshes = [floor(6.0)]
    for j in range(n_objects):
        c = [rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2), rng.uniform(1.0, 2.5)]
        if rng.uniform() < 0.5:
            meshes.append(box_mesh(f"box{j}", c, rng.uniform(0.15, 0.4, size=3), rotation(rng)))
        else:
            meshes.append(tet_mesh(f"tet{j}", c, rng.uniform(0.2, 0.4), rotation(rng)))
    return Scene(light, meshes)


@pytest.mark.parametrize("seed", [11, 12, 13, 14])
def test_random_scenes_sound(seed):
    scene = random_scene(seed, 3)
    curves = cast_wedges(scene, find_wedges(scene))
    assert curves
    ev = Evaluator(scene)
    for c in curves:
        brute_force_check(scene, c)
        assert topology_changes_across(ev, scene, c), (c.generators, c.receiver)


def floor_changes(ev, scene, rng, n_lines=6, n_samples=400):
    """Topology change points along random lines on the floor (z = 0), by bisection."""
    out = []
    up = np.array([[0, 0, 1.0]])

    def topo(x):
        return ev.evaluate(x[None], up, backprojection=True).backprojections[0].topology()

    for _ in range(n_lines):
        a = np.append(rng.uniform(-3.5, 3.5, size=2), 0.0)
        b = np.append(rng.uniform(-3.5, 3.5, size=2), 0.0)
        ts = np.linspace(0, 1, n_samples)
        X = a + ts[:, None] * (b - a)
        bps = ev.evaluate(X, np.repeat(up, len(X), axis=0), backprojection=True).backprojections
        tops = [bp.topology() for bp in bps]
        for j in range(len(ts) - 1):
            if tops[j] == tops[j + 1]:
                continue
            lo, hi, tlo = ts[j], ts[j + 1], tops[j]
            for _ in range(45):
                mid = 0.5 * (lo + hi)
                if topo(a + mid * (b - a)) == tlo:
                    lo = mid
                else:
                    hi = mid
            # a crossing, not an isolated point: the two sides differ
            step = 1e-7 * scene.scale / np.linalg.norm(b - a)
            if topo(a + (lo - step) * (b - a)) != topo(a + (hi + step) * (b - a)):
                out.append(a + 0.5 * (lo + hi) * (b - a))
    return out


@pytest.mark.parametrize("seed", [21, 22, 23, 24, 25])
def test_single_object_complete(seed):
    """One floating convex object: every topology change on the floor is on an emitted
    EV/VE curve or on a D1 plane (the object's face planes that cut the light)."""
    scene = random_scene(seed, 1)
    curves = [c for c in cast_wedges(scene, find_wedges(scene)) if c.receiver == (0, 0)]
    d1 = find_d1_surfaces(scene)
    ev = Evaluator(scene)
    changes = floor_changes(ev, scene, np.random.default_rng(seed))
    assert changes, "the sample lines should cross some shadow"
    segs = np.array([c.points for c in curves])
    tol = 1e-6 * scene.scale
    for x in changes:
        dmin = min(point_segment_distance(x, s[0], s[1]) for s in segs) if len(segs) else np.inf
        # the evaluator drops faces whose plane passes within 1e-6 R of the point, which moves
        # face-plane events by up to that much: allow a few times it for D1 planes
        on_d1 = any(abs(x @ s.normal - s.offset) < 5 * tol for s in d1)
        assert dmin < tol or on_d1, f"topology change at {x} not on any curve (nearest {dmin:.3g})"


@pytest.mark.slow
@pytest.mark.parametrize("seed", [31, 32])
def test_two_objects_complete_up_to_eee(seed):
    """Two objects: changes are on EV/VE/EEV curves, D1 planes, or true EEE surfaces (a line
    through the point meeting three pairwise disjoint edges, brute force here)."""
    scene = random_scene(seed, 2)
    curves = [c for c in cast_wedges(scene, find_wedges(scene)) if c.receiver == (0, 0)]
    d1 = find_d1_surfaces(scene)
    ev = Evaluator(scene)
    changes = floor_changes(ev, scene, np.random.default_rng(seed), n_lines=4)
    segs = np.array([c.points for c in curves])
    tol = 1e-6 * scene.scale
    edges = []
    for m in scene.meshes[1:]:
        for f in range(m.face_count):
            loop = m.face(f)
            for j in range(len(loop)):
                edges.append((m.vertices[loop[j]], m.vertices[loop[(j + 1) % len(loop)]]))
    lv = scene.light.vertices
    light_edges = [(lv[i], lv[(i + 1) % len(lv)]) for i in range(len(lv))]

    def meets(x, d, a, b):
        """Distance from the ray x + t d (t > 0) to segment ab, at their closest points."""
        e = b - a
        A = np.array([[d @ d, -d @ e], [d @ e, -e @ e]])
        if abs(np.linalg.det(A)) < 1e-14:
            return np.inf
        t, u = np.linalg.solve(A, [(a - x) @ d, (a - x) @ e])
        if t <= 0 or u < -1e-9 or u > 1 + 1e-9:
            return np.inf
        return np.linalg.norm(x + t * d - (a + u * e))

    def share(e, f):
        return min(np.linalg.norm(p - q) for p in e for q in f) < 1e-12

    def eee(x):
        """A true EEE line: three edges no two of which meet (two edges meeting at a
        vertex make an EV, VE or EEV event, which must be on a curve)."""
        for i, (p1, q1) in enumerate(edges):
            n1 = np.cross(p1 - x, q1 - x)
            for p2, q2 in edges[i + 1:]:
                if share((p1, q1), (p2, q2)):
                    continue
                d = np.cross(n1, np.cross(p2 - x, q2 - x))
                if np.linalg.norm(d) < 1e-12:
                    continue
                d /= np.linalg.norm(d)
                if d[2] < 0:
                    d = -d  # towards the light (up)
                if meets(x, d, p1, q1) > 1e-9 or meets(x, d, p2, q2) > 1e-9:
                    continue
                for a, b in light_edges + edges:
                    if share((a, b), (p1, q1)) or share((a, b), (p2, q2)):
                        continue
                    if meets(x, d, a, b) < 1e-6 * scene.scale:
                        return True
        return False

    for x in changes:
        dmin = min(point_segment_distance(x, s[0], s[1]) for s in segs) if len(segs) else np.inf
        if dmin < tol or any(abs(x @ s.normal - s.offset) < 5 * tol for s in d1):
            continue
        assert eee(x), f"topology change at {x} not explained (nearest EV/VE {dmin:.3g})"


@pytest.mark.parametrize("seed", [11, 13])
def test_eev_curves_are_real(seed):
    """EEV curves (occluder vertex x occluder edge, surfaces/eev.py) of random three-object
    scenes: each passes the brute-force line check (through the vertex, meeting the edge
    and the light, unblocked) and the exact evaluator's topology differs across it."""
    scene = random_scene(seed, 3)
    eev = [c for c in cast_wedges(scene, find_wedges(scene)) if c.kind == CurveKind.EEV]
    assert eev, "these scenes have EEV events"
    ev = Evaluator(scene)
    for c in eev:
        brute_force_check(scene, c)
        assert topology_changes_across(ev, scene, c), (c.generators, c.receiver)
