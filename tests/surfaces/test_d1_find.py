"""Finding D1 surfaces (core/surfaces/d1.py): hand-derived planes, degeneracies, tolerance."""

import numpy as np
import pytest

from core.scene import Light, Mesh, Scene
from core.surfaces.d1 import COPLANAR_REL, coplanarity_tolerance, find_d1_surfaces

BOX_FACES = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]


def box(name, lo, hi, rot=None, center=None):
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], dtype=float)
    if rot is not None:
        c = v.mean(axis=0) if center is None else np.asarray(center)
        v = (v - c) @ rot.T + c
    return Mesh.from_faces(name, v, BOX_FACES)


def floor(size=5.0, z=0.0):
    s = size
    return Mesh.from_faces("floor", [[-s, -s, z], [s, -s, z], [s, s, z], [-s, s, z]], [[0, 1, 2, 3]])


def rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def light_above(h=3.0, half=1.0):
    # Square light at height h, emitting down (-z): CCW seen from below.
    return Light.rectangle([0, 0, h], [half, 0, 0], [0, -half, 0])


def planes(surfaces):
    """Canonical (normal, offset) of each surface, for comparison with hand values."""
    out = []
    for s in surfaces:
        n, d = s.normal, s.offset
        k = np.argmax(np.abs(n))
        if n[k] < 0:
            n, d = -n, -d
        out.append((tuple(np.round(n, 9)), round(d, 9), s))
    return out


def find_plane(surfaces, n, d, tol=1e-9):
    n = np.asarray(n, dtype=float)
    n = n / np.linalg.norm(n)
    hits = [s for s in surfaces
            if (np.allclose(s.normal, n, atol=tol) and abs(s.offset - d * 1) < tol)
            or (np.allclose(s.normal, -n, atol=tol) and abs(s.offset + d) < tol)]
    assert len(hits) <= 1, "a plane was reported twice"
    return hits[0] if hits else None


def test_box_under_parallel_light_hand_derived():
    """Unit box [-.5,.5]^2 x [0,1] under a 2x2 light at z=3 (edges y=+-1, x=+-1).

    By hand: each vertical face plane (x=+-.5, y=+-.5) cuts the light (|.5| < 1): four face
    surfaces. A top edge is tangent to the plane through the *opposite* light edge only:
    the top edge y=-.5, z=1 and light edge y=1, z=3 span 0.8y - 0.6z = -1 (through both
    lines; the box lies on the side 0.8y - 0.6z < -1 ... checked in the code's grazing test).
    The near pairing (y=.5, z=1 with y=1, z=3) cuts the box: not a D1 surface.
    """
    sc = Scene(light_above(), [floor(), box("box", [-.5, -.5, 0], [.5, .5, 1])])
    found = find_d1_surfaces(sc)
    for n, d in [((1, 0, 0), .5), ((1, 0, 0), -.5), ((0, 1, 0), .5), ((0, 1, 0), -.5)]:
        s = find_plane(found, n, d)
        assert s is not None and s.kind == "face" and len(s.faces) == 1
    # Far top edge y=-.5 with light edge y=+1: 0.8 y - 0.6 z = -1, and its mirror images.
    for n, d in [((0, .8, -.6), -1), ((0, -.8, -.6), -1), ((.8, 0, -.6), -1), ((-.8, 0, -.6), -1)]:
        s = find_plane(found, n, d)
        assert s is not None and s.kind == "edge-edge"
        assert len(s.light_edges) == 1 and len(s.edges) == 1
        mesh, a, b = next(iter(s.edges))
        pts = sc.meshes[mesh].vertices[[a, b]]
        assert np.allclose(pts[:, 2], 1.0)  # a top edge
    # Near pairing is absent: plane through y=.5,z=1 and y=1,z=3: 0.8y - 0.2z = 0.2.
    assert find_plane(found, (0, .8, -.2), .2) is None
    # Nothing parallel to the light: the top face z=1 and the floor z=0 miss the light.
    assert all(abs(abs(s.normal[2]) - 1) > 1e-9 for s in found)


def test_generic_scene_has_no_edge_edge_surfaces_and_exact_face_surfaces():
    """Random rotations: no two edges are coplanar, so only face planes can be D1.
    Independent check: a face plane is D1 exactly when light vertices lie strictly on both
    of its sides (no light vertex can lie on it in a generic scene)."""
    rng = np.random.default_rng(7)
    meshes = [floor()]
    for i in range(4):
        c = rng.uniform(-1.5, 1.5, size=3) * [1, 1, 0] + [0, 0, 1.0]
        meshes.append(box(f"b{i}", c - .3, c + .3, rot=rotation(rng)))
    a = 0.3  # turn the light about z so that its edges are parallel to no floor edge
    sc = Scene(Light.rectangle([0, 0, 3], [np.cos(a), np.sin(a), 0], [np.sin(a), -np.cos(a), 0]), meshes)
    found = find_d1_surfaces(sc)
    assert all(s.kind == "face" for s in found)
    expected = set()
    lv = sc.light.vertices
    for mid, m in enumerate(meshes):
        nrm = m.face_normals()
        for f in range(m.face_count):
            p = m.face_points(f)
            s = lv @ nrm[f] - p[0] @ nrm[f]
            if s.max() > 0 and s.min() < 0 and np.any(p @ sc.light.normal - sc.light.offset > 0):
                expected.add((mid, f))
    got = set().union(*(s.faces for s in found)) if found else set()
    assert got == expected
    assert all(len(s.faces) == 1 for s in found)  # no two generic faces share a plane


def test_stacked_aligned_boxes_merge_face_planes():
    """Two aligned boxes stacked: each vertical side plane holds one face of each box, and
    is reported once, with both faces."""
    sc = Scene(light_above(), [floor(), box("low", [-.5, -.5, 0], [.5, .5, 1]),
                               box("high", [-.5, -.5, 1], [.5, .5, 2])])
    found = find_d1_surfaces(sc)
    for n, d in [((1, 0, 0), .5), ((1, 0, 0), -.5), ((0, 1, 0), .5), ((0, 1, 0), -.5)]:
        s = find_plane(found, n, d)
        assert s is not None and {m for m, _ in s.faces} == {1, 2}


def test_light_edge_coplanar_with_wall():
    """A wall x = 1 under a light whose edge lies on x = 1: the wall's plane contains the light
    edge (the chord is that edge) and is a D1 surface with both the face and the light edge."""
    wall = Mesh.from_faces("wall", [[1, -2, 0], [1, 2, 0], [1, 2, 2], [1, -2, 2]], [[0, 1, 2, 3]])
    sc = Scene(light_above(), [floor(), wall])
    s = find_plane(find_d1_surfaces(sc), (1, 0, 0), 1.0)
    assert s is not None and s.faces == {(1, 0)}
    assert len(s.light_edges) == 1
    (i,) = s.light_edges
    e = sc.light.vertices[[i, (i + 1) % 4]]
    assert np.allclose(e[:, 0], 1.0)
    assert np.allclose(sorted(s.chord[:, 1]), [-1, 1])


def test_face_plane_through_light():
    """A tilted panel whose plane passes through the light's centre: a face D1 surface whose
    chord is the light's diameter along the plane."""
    n = np.array([1.0, 0.0, 0.5]) / np.linalg.norm([1.0, 0.0, 0.5])
    # Plane n.x = n.(0,0,3); build a quad in it below the light.
    d = n @ [0, 0, 3]
    u = np.array([0, 1.0, 0])
    w = np.cross(n, u)
    c = np.array([0, 0, 3]) - 2.0 * w  # 2 units down the plane
    quad = [c - .3 * u - .3 * w, c + .3 * u - .3 * w, c + .3 * u + .3 * w, c - .3 * u + .3 * w]
    panel = Mesh.from_faces("panel", quad, [[0, 1, 2, 3]])
    sc = Scene(light_above(), [floor(), panel])
    s = find_plane(find_d1_surfaces(sc), n, d)
    assert s is not None and s.faces == {(1, 0)}
    assert np.allclose(s.distance(s.chord), 0, atol=1e-12)
    # The plane meets z=3 along x = 0: the chord runs across the light along y.
    assert np.allclose(s.chord[:, 0], 0, atol=1e-12)
    assert np.allclose(sorted(s.chord[:, 1]), [-1, 1])


def test_two_boxes_with_coplanar_top_edges_and_light_edge():
    """Box A (height 1) and box B (height 2) placed so that A's far top edge, B's far top edge
    and the light edge y=1, z=3 all lie in one plane 0.8y - 0.6z = -1: one surface with the
    light edge and both occluder edges. By hand: at z=1, y=-0.5; at z=2, y=0.25."""
    a = box("A", [-.5, -.5, 0], [.5, .5, 1])  # far top edge (from y=1) at y=-.5
    b = box("B", [1.5, .25, 0], [2.5, 1.25, 2])  # far top edge at y=.25
    sc = Scene(Light.rectangle([1, 0, 3], [2, 0, 0], [0, -1, 0]), [floor(), a, b])
    s = find_plane(find_d1_surfaces(sc), (0, .8, -.6), -1.0)
    assert s is not None
    assert {m for m, *_ in s.edges} == {1, 2}
    assert len(s.light_edges) == 1


def _signature(found):
    return sorted((s.kind, len(s.light_edges), len(s.edges), len(s.faces)) for s in found)


@pytest.mark.parametrize("rel", [0.0, 1e-9, 1e-8, 1e-7, 1e-6])
def test_stable_below_tolerance_with_float32_and_rotation(rel):
    """Rotate the whole degenerate scene rigidly, round it to float32, and perturb one box's
    vertices by `rel` (relative to scene scale): the D1 surfaces are the same as unperturbed."""
    rng = np.random.default_rng(11)
    R = rotation(rng)
    base = [floor(), box("low", [-.5, -.5, 0], [.5, .5, 1]), box("high", [-.5, -.5, 1], [.5, .5, 2])]
    ref = _signature(find_d1_surfaces(Scene(light_above(), base)))

    def tf(p, jitter=0.0):
        p = p + jitter * rng.standard_normal(p.shape)
        return (p @ R.T).astype(np.float32).astype(np.float64)

    scale = Scene(light_above(), base).scale
    meshes = [Mesh.from_faces(m.name, tf(m.vertices, rel * scale if i == 2 else 0.0),
                              [m.face(f) for f in range(m.face_count)]) for i, m in enumerate(base)]
    lv = tf(light_above().vertices)
    got = _signature(find_d1_surfaces(Scene(Light(lv), meshes)))
    assert got == ref


@pytest.mark.parametrize("rel", [1e-4, 1e-3])
def test_changes_class_above_tolerance(rel):
    """Tilt the upper box by an angle giving a displacement of `rel` x scale (> tolerance):
    its side faces no longer share planes with the lower box's."""
    tilt = np.eye(3)
    base = Scene(light_above(), [floor(), box("low", [-.5, -.5, 0], [.5, .5, 1])])
    delta = rel * base.scale
    assert delta > COPLANAR_REL * base.scale
    th = delta / 1.0  # 1 = the box's extent: the far corner moves by ~delta
    tilt = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    sc = Scene(light_above(), [floor(), box("low", [-.5, -.5, 0], [.5, .5, 1]),
                               box("high", [-.5, -.5, 1], [.5, .5, 2], rot=tilt)])
    found = find_d1_surfaces(sc)
    shared = [s for s in found if {m for m, _ in s.faces} == {1, 2}]
    assert not shared
    assert sum(len(s.faces) for s in found) == 8  # every vertical face on its own plane


def test_tolerance_policy_scales_with_coordinates():
    near = Scene(light_above(), [box("b", [-.5, -.5, 0], [.5, .5, 1])])
    far = Scene(Light(light_above().vertices + 1000.0),
                [box("b", [999.5, 999.5, 1000], [1000.5, 1000.5, 1001])])
    assert coplanarity_tolerance(near) == pytest.approx(COPLANAR_REL * near.scale)
    assert coplanarity_tolerance(far) == pytest.approx(COPLANAR_REL * np.max(np.abs(far.light.vertices)))


def test_an_edge_shorter_than_twice_the_tolerance_pairs_with_no_light_edge():
    """Both ends of an edge at most 2 tol long lie within tol of the plane through any
    light edge and its midpoint: such a "D1 plane" means nothing, and it used to absorb the
    EV wedges at the edge's ends while casting nothing (the peer model ``well``'s rim). The
    EV wedges stay; a long edge in the same position still pairs with a parallel light edge."""
    from core.surfaces.wedges import find_wedges

    base = floor()
    sc0 = Scene(light_above(), [base])
    tol = coplanarity_tolerance(sc0)
    for length, pairs in ((1.5 * tol, False), (0.4, True)):
        # a thin triangle whose one edge (0 -> 1) runs parallel to the light's edges
        tri = Mesh.from_faces("tri", [[0.2, 0.3, 1.5], [0.2 + length, 0.3, 1.5], [0.25, 0.9, 1.2]], [[0, 1, 2]])
        sc = Scene(light_above(), [base, tri])
        d1 = find_d1_surfaces(sc, tol=tol)
        with_light = [s for s in d1 if s.light_edges and any(e[0] == 1 and e[1:] in ((0, 1), (1, 0)) for e in s.edges)]
        assert bool(with_light) == pairs, (length, with_light)
        if not pairs:
            ev = [w for w in find_wedges(sc, d1_surfaces=d1, tol=tol, kinds=("EV",)) if w.mesh == 1]
            assert {w.feature[0] for w in ev} >= {0, 1}  # both ends keep their EV wedges


def test_grazes_many_equals_the_plain_grazes():
    """_Occluders.grazes_many (all candidate pairs at once) against the per-edge plain-float
    test, on random planes through the edges of a non-convex mesh (valences 1 and 2), with
    planes near the tolerance where the two could part on rounding."""
    from core.surfaces.d1 import _Occluders

    rng = np.random.default_rng(4)
    V = rng.normal(size=(30, 3))
    F = [[int(a), int(b), int(c)] for a, b, c in (rng.choice(30, 3, replace=False) for _ in range(40))]
    light = Light(np.array([[-0.4, -0.4, 5.0], [-0.4, 0.4, 5.0], [0.4, 0.4, 5.0], [0.4, -0.4, 5.0]]))
    sc = Scene(light, [Mesh.from_faces("Soup", V, F, receiver=False)])
    occ = _Occluders(sc, coplanarity_tolerance(sc))
    table = occ.tables[0]
    e = rng.integers(0, table.count, 3000)
    n = rng.normal(size=(3000, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    # half the planes through the edge itself: its faces' reaches are then of either sign
    d = table.q[e] - table.p[e]
    n[::2] = np.cross(d[::2], rng.normal(size=(1500, 3)))
    n[::2] /= np.linalg.norm(n[::2], axis=1)[:, None]
    got = occ.grazes_many(table, e, n)
    ref = np.array([occ.grazes(table, int(k), m) for k, m in zip(e, n)])
    assert np.array_equal(got, ref)
    assert got.any() and not got.all()
