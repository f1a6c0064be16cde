# SPDX-License-Identifier: GPL-3.0-or-later
"""The interpolation-error benchmark (benchmarks/mesh_error.py, issue 5): its uniform
subdivision against closed forms, and the measurement on ``box_on_floor``'s floor."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import mesh_error as me
from core.scene import Light, Mesh, Scene


def _scene():
    # z = 0: a unit square, a trapezoid, a triangle, a regular pentagon (fanned), light above
    verts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],  # square 0..3
                      [2, 0, 0], [4, 0, 0], [3.5, 1, 0], [2.5, 1, 0],  # trapezoid 4..7
                      [5, 0, 0], [6, 0, 0], [5, 1, 0]], dtype=float)  # triangle 8..10
    pent = [[7.5 + np.cos(a), 0.5 + np.sin(a), 0] for a in np.linspace(0, 2 * np.pi, 6)[:-1]]
    verts = np.vstack([verts, pent])
    faces = [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10], list(range(11, 16))]
    light = Light.rectangle([3, 0.5, 3], [0.5, 0, 0], [0, -0.5, 0])
    return Scene(light, [Mesh.from_faces("R", verts, faces, receiver=True)])


def _samples(scene, n, rng):
    m = scene.meshes[0]
    tri, tf = me.fan_triangles(m.face_offsets)
    T = m.vertices[m.face_indices[tri]]
    pick = rng.integers(0, len(T), n)
    w = rng.dirichlet([1, 1, 1], n)
    X = np.einsum("nk,nkj->nj", w, T[pick])
    return np.zeros(n, dtype=np.int64), tf[pick], X, np.tile([0, 0, 1.0], (n, 1))


def test_uniform_vertex_counts_closed_form():
    # one square: (m+1)^2; two triangles sharing an edge: 2 (m+1)(m+2)/2 - (m+1)
    light = Light.rectangle([0, 0, 3], [0.5, 0, 0], [0, -0.5, 0])
    sq = Scene(light, [Mesh.from_faces("S", [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2, 3]])])
    tris = Scene(light, [Mesh.from_faces("T", [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])])
    for m in (1, 2, 3, 7):
        h = 1.0 / m  # edge 1 -> m cells; the diagonal sqrt(2) -> round(sqrt(2) m) for triangles
        assert me.UniformFamily(sq).vertex_count(h) == (m + 1) ** 2
        mt = int(round(np.sqrt(2) * m))
        assert me.UniformFamily(tris).vertex_count(np.sqrt(2) / mt) == 2 * (mt + 1) * (mt + 2) // 2 - (mt + 1)


def test_uniform_interpolation_linear_exact_and_1d_oracle():
    scene = _scene()
    uf = me.UniformFamily(scene)
    M, F, X, N = _samples(scene, 3000, np.random.default_rng(1))
    kind, pidx, loc = uf.locate(M, F, X)
    lin = lambda P, Q: P @ np.array([0.3, -0.7, 1.1]) + 2.0
    for h in (10.0, 0.5, 0.13, 0.031):
        got = uf.interpolate(lin, h, M, F, kind, pidx, loc, X, N)
        assert np.max(np.abs(got - lin(X, N))) < 1e-12
    # f = x^2 on the unit square: its interpolant on the m x m grid (either fan triangle of
    # a cell) is the 1D piecewise-linear interpolant of x^2 on the grid nodes.
    sq = F == 0
    for m in (1, 3, 8):
        got = uf.interpolate(lambda P, Q: P[:, 0] ** 2, 1.0 / m, M[sq], F[sq], kind[sq], pidx[sq], loc[sq], X[sq], N[sq])
        g = np.arange(m + 1) / m
        assert np.allclose(got, np.interp(X[sq, 0], g, g ** 2), atol=1e-12)
    # g = y^2 on the triangle (5,0)(6,0)(5,1): barycentric t = y; the barycentric grid's
    # interpolant of a function of t alone is the 1D interpolant on t = j / m.
    tr = F == 2
    for m in (1, 2, 5):
        got = uf.interpolate(lambda P, Q: P[:, 1] ** 2, np.sqrt(2) / m, M[tr], F[tr], kind[tr], pidx[tr], loc[tr],
                             X[tr], N[tr])
        g = np.arange(m + 1) / m
        assert np.allclose(got, np.interp(X[tr, 1], g, g ** 2), atol=1e-12)


@pytest.fixture(scope="module")
def floor_result():
    scene = me.load_scene("box_on_floor", receivers=["Floor"])
    return me.measure(scene, "box_on_floor/Floor", samples=2000, seed=3, cap=30_000, budget=20.0, log=lambda *a: None)


def test_dm_of_linear_field_is_exact():
    # with a linear field every interpolation is exact; the DM side only moves D0 corners by
    # the one-sided nudge (1e-5 R, R ~ 6.4 here), so its error is < |grad| * 1e-4 / max value
    scene = me.load_scene("box_on_floor", receivers=["Floor"])
    lin = lambda P, Q: P @ np.array([0.3, -0.7, 1.1]) + 2.0
    r = me.measure(scene, "lin", samples=500, seed=1, cap=5000, budget=5.0, field_fn=lin, log=lambda *a: None)
    assert r.dm_max < 1e-4
    assert r.eq_max < 1e-12


def test_discontinuity_mesh_wins_on_the_shadowed_floor(floor_result):
    r = floor_result
    assert r.dm_vertices > 441  # the floor's 21 x 21 vertices plus the mesh's own
    assert r.dm_rms < r.eq_rms and r.dm_max < r.eq_max
    # a uniform mesh needs several times the vertices to reach the DM's RMS
    assert r.match_vertices is None or r.match_vertices > 3 * r.dm_vertices


def test_refined_discontinuity_mesh_wins_on_the_whole_scene():
    """With refinement inside the cells (core/refine.py) the DM wins on every receiver of
    box_on_floor together, lit box faces included, in RMS and in max error (the plain DM
    loses there: benchmarks/results/mesh_error.md)."""
    from core.pipeline import build_mesh

    scene = me.load_scene("box_on_floor")
    r = me.measure(scene, "box_on_floor", samples=2000, seed=4, cap=30_000, budget=20.0,
                   mesh_result=build_mesh(scene, refine=0.01), log=lambda *a: None)
    assert r.dm_rms < r.eq_rms and r.dm_max < r.eq_max
