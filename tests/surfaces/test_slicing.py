"""Plane slicing (core/slicing.py): hand cases and a brute-force length oracle."""

import numpy as np

from core.scene import Light, Mesh, Scene
from core.slicing import FaceGrid, slice_scene

from test_d1_find import box, floor, light_above, rotation


def test_hand_cases_box_on_floor():
    sc = Scene(light_above(), [floor(), box("b", [-.5, -.5, 0], [.5, .5, 1])])
    # x = 0 cuts the floor and the box: floor segment of length 10, four box faces of the
    # cross-section square (bottom, top, two sides), each of length 1.
    r = slice_scene(sc, np.array([1.0, 0, 0]), 0.0, 1e-9)
    lengths = sorted(round(float(np.linalg.norm(s.q - s.p)), 12) for s in r.segments)
    assert lengths == [1, 1, 1, 1, 10]
    assert not r.coplanar_faces and not r.grazing_edges
    # x = .5 holds a box face: it is coplanar; its four edges touch the plane from one side
    # (the box is at x <= .5), so they graze; only the floor blocks.
    r = slice_scene(sc, np.array([1.0, 0, 0]), 0.5, 1e-9)
    assert r.coplanar_faces == [(1, 3)]
    assert len(r.grazing_edges) == 4
    assert [(s.mesh, s.face) for s in r.segments] == [(0, 0)]


def test_edge_with_faces_on_both_sides_blocks():
    """A plane through a box edge and the opposite edge (a diagonal plane) passes through the
    solid: the two edges lie in the plane with faces on both sides, so they block; the
    diagonal section crosses the top and bottom faces."""
    sc = Scene(light_above(), [box("b", [0, 0, 0], [1, 1, 1])])
    n = np.array([1.0, -1.0, 0]) / np.sqrt(2)
    r = slice_scene(sc, n, 0.0, 1e-9)
    faces = sorted(s.face for s in r.segments)
    assert faces.count(-1) == 2  # the two vertical edges on x = y
    assert 0 in faces and 1 in faces  # bottom and top diagonals
    assert not r.grazing_edges


def _brute_length(pts, n, d, samples=20000):
    """Length of plane ∩ convex face by dense sampling of the line in the face plane."""
    nf = np.cross(pts[1] - pts[0], pts[2] - pts[0])
    nf /= np.linalg.norm(nf)
    u = np.cross(nf, n)
    if np.linalg.norm(u) < 1e-12:
        return 0.0
    u /= np.linalg.norm(u)
    # A point on both planes.
    A = np.array([nf, n, u])
    x0 = np.linalg.solve(A, [nf @ pts[0], d, 0.0])
    ts = np.linspace(-10, 10, samples)
    line = x0 + ts[:, None] * u
    inside = np.ones(samples, dtype=bool)
    k = len(pts)
    for i in range(k):
        a, b = pts[i], pts[(i + 1) % k]
        inside &= (np.cross(b - a, line - a) @ nf) >= 0
    return inside.sum() * (ts[1] - ts[0])


def test_random_convex_faces_against_brute_force():
    rng = np.random.default_rng(5)
    for trial in range(30):
        R = rotation(rng)
        ang = np.sort(rng.uniform(0, 2 * np.pi, size=rng.integers(3, 7)))
        pts = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=1) @ R.T + rng.normal(size=3)
        mesh = Mesh.from_faces("f", pts, [list(range(len(pts)))])
        sc = Scene(Light.rectangle([0, 0, 9], [1, 0, 0], [0, -1, 0]), [mesh])
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        d = float(n @ pts.mean(axis=0)) + rng.uniform(-0.5, 0.5)
        r = slice_scene(sc, n, d, 1e-12, grid=FaceGrid(sc))
        got = sum(float(np.linalg.norm(s.q - s.p)) for s in r.segments)
        for s in r.segments:
            assert abs(s.p @ n - d) < 1e-9 and abs(s.q @ n - d) < 1e-9
        assert abs(got - _brute_length(pts, n, d)) < 2e-3
