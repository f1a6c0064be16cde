# SPDX-License-Identifier: GPL-3.0-or-later
"""Culling (core.culling): the grid is conservative, and cull=True equals the full scan."""

import numpy as np

from core.culling import UniformGrid, build_parts, candidate_pairs
from core.lambert import edge_terms
from core.scene import Light, Mesh, Scene
from core.visibility import Evaluator


def _light():
    return Light.rectangle([0, 0, 3.0], [0.7, 0, 0], [0, -0.5, 0])


def _random_scene(seed, n_tris=300):
    rng = np.random.default_rng(seed)
    floor = Mesh.from_faces("floor", [[-4, -4, 0], [4, -4, 0], [4, 4, 0], [-4, 4, 0]], [[0, 1, 2, 3]])
    c = np.c_[rng.uniform(-3, 3, (n_tris, 2)), rng.uniform(0.2, 2.8, n_tris)]
    V = (c[:, None, :] + rng.normal(scale=0.15, size=(n_tris, 3, 3))).reshape(-1, 3)
    tris = Mesh.from_faces("tris", V, np.arange(3 * n_tris).reshape(-1, 3))
    # a second mesh of quads, some sharing edges
    g = np.linspace(-1, 1, 5)
    gx, gy = np.meshgrid(g, g)
    Vq = np.c_[gx.ravel(), gy.ravel(), 1.2 + 0.1 * np.sin(3 * gx.ravel())]
    quads = [[i * 5 + j, i * 5 + j + 1, (i + 1) * 5 + j + 1, (i + 1) * 5 + j] for i in range(4) for j in range(4) if (i + j) % 3]
    sheet = Mesh.from_faces("sheet", Vq, quads)
    # closed boxes (back faces only, convex-solid shortcut)
    boxes = []
    for b in range(3):
        lo = np.r_[rng.uniform(-2, 1.5, 2), rng.uniform(0.0, 1.5)]
        hi = lo + rng.uniform(0.2, 0.8, 3)
        V = np.array([[(lo, hi)[x][0], (lo, hi)[y][1], (lo, hi)[z][2]] for z in (0, 1) for y in (0, 1) for x in (0, 1)])
        F = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
        boxes.append(Mesh.from_faces(f"box{b}", V, F))
    return Scene(_light(), [floor, tris, sheet] + boxes), rng


def test_grid_query_is_conservative():
    rng = np.random.default_rng(0)
    lo = rng.uniform(-5, 5, (500, 3))
    hi = lo + rng.exponential(0.4, (500, 3))
    grid = UniformGrid(lo, hi)
    for _ in range(100):
        qlo = rng.uniform(-6, 6, 3)
        qhi = qlo + rng.exponential(1.0, 3)
        got = set(grid.query(qlo, qhi).tolist())
        brute = set(np.nonzero(np.all(lo <= qhi, axis=1) & np.all(hi >= qlo, axis=1))[0].tolist())
        assert brute <= got


def test_candidate_pairs_grid_equals_full_scan():
    sc, rng = _random_scene(1)
    ev = Evaluator(sc)
    pts = np.c_[rng.uniform(-3.5, 3.5, (700, 2)), np.zeros(700)]
    nrm = np.tile([0, 0, 1.0], (len(pts), 1))
    h = 3.0 - pts[:, 2]
    a = candidate_pairs(ev.parts, ev.grid, pts, nrm, h, sc.light.vertices, ev.tol)
    b = candidate_pairs(ev.parts, None, pts, nrm, h, sc.light.vertices, ev.tol)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    # and the grid really culls: far fewer pairs than points x parts
    assert len(a[0]) < 0.5 * len(pts) * ev.parts.size


def test_cull_and_full_scan_give_identical_results():
    for seed in (2, 3):
        sc, rng = _random_scene(seed)
        n = 400
        pts = np.c_[rng.uniform(-3.5, 3.5, (n, 2)), np.zeros(n)]
        nrm = np.c_[rng.normal(scale=0.3, size=(n, 2)), np.ones(n)]
        nrm /= np.linalg.norm(nrm, axis=1)[:, None]
        e1 = Evaluator(sc, cull=True)
        assert np.any(e1.parts.closed != 0) and np.any(e1.parts.convex_group >= 0)
        r1 = e1.evaluate(pts, nrm, backprojection=True)
        r0 = Evaluator(sc, cull=False).evaluate(pts, nrm, backprojection=True)
        assert np.array_equal(r1.form_factor, r0.form_factor)
        # the backprojection (built from clipped edges) and F (built from disjoint
        # convex pieces) are two different computations of the visible region
        for i, bp in enumerate(r1.backprojections):
            fb = sum(float(edge_terms(e.start - pts[i], e.end - e.start, nrm[i])) for lp in bp.loops for e in lp)
            assert abs(fb - r1.form_factor[i]) <= 1e-9 * max(r1.form_factor[i], 1e-3), i
        assert [b.topology() for b in r1.backprojections] == [b.topology() for b in r0.backprojections]
        assert np.any(r1.form_factor > 0) and np.any(
            r1.form_factor < Evaluator(Scene(sc.light, [sc.meshes[0]])).evaluate(pts, nrm).form_factor - 1e-6
        )


def test_parts_shared_edge_ids_and_triangulation():
    V = [[0, 0, 1], [1, 0, 1], [2, 0, 1], [0, 1, 1], [1, 1, 1], [2, 1.0, 1]]
    m = Mesh.from_faces("m", V, [[0, 1, 4, 3], [1, 2, 5, 4]])
    lshape = Mesh.from_faces("L", [[0, 0, 1], [2, 0, 1], [2, 1, 1], [1, 1, 1], [1, 2, 1], [0, 2, 1]], [[0, 1, 2, 3, 4, 5]])
    sc = Scene(_light(), [m, lshape])
    parts = build_parts(sc, sc.light.vertices, 1e-6)
    assert parts.size == 2 + 4  # two convex quads; the L-hexagon ear-clipped into 4 triangles
    t0 = parts.tags[0, :4].tolist()  # face 0 edges: 0-1, 1-4, 4-3, 3-0
    t1 = parts.tags[1, :4].tolist()  # face 1 edges: 1-2, 2-5, 5-4, 4-1
    assert t0[1] == t1[3]  # the shared edge 1-4 has one id ...
    fid = t0[1]
    assert (parts.feat_mesh[fid], parts.feat_face[fid], parts.feat_edge[fid]) == (0, 0, 1)  # ... named by face 0
    assert len(set(t0 + t1)) == 7
    # triangulated parts cover the L's area (3) exactly
    tri = parts.verts[parts.mesh == 1][:, :3]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    assert abs(area - 3.0) < 1e-12
    edges = parts.feat_edge[parts.tags[parts.mesh == 1][:, :3]]
    assert set(edges[edges >= 6].tolist()) == {6, 7, 8}  # three internal diagonals, named 6 + j
