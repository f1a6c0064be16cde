"""EEE curves (core/surfaces/eee.py): lines through the receiving point meeting three edges.

Oracles, independent of the code under test:
* brute force at points along every EEE curve: the line through the point that meets two
  of the generator segments (the intersection of the planes through the point and each
  segment, written here) meets the third segment too, and the exact evaluator's
  backprojection topology differs on the two sides of the curve (a real event);
* away from every curve of the mesh the topology does not jump;
* the cell oracle (tests/pipeline/cellcheck.py) without its EEE excuse: meshes with EEE
  curves have no unexplained mixed cell; without them the same scene has some (the curves
  are needed, so the check can fail);
* degenerate inputs: edges sharing a vertex (EEV, never EEE), parallel edges, an edge in
  the receiver's plane, float32-rounded vertices.
"""

import os
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "pipeline"))
sys.path.insert(0, os.path.join(ROOT, "tools"))

from cellcheck import check_cells  # noqa: E402
from core.curves import CurveKind  # noqa: E402
from core.pipeline import ALL_KINDS, build_mesh, find_curves  # noqa: E402
from core.scene import Light, Mesh, Scene  # noqa: E402
from core.surfaces.d1 import coplanarity_tolerance  # noqa: E402
from core.surfaces.eee import find_eee_curves  # noqa: E402
from core.visibility import Evaluator  # noqa: E402

NO_EEE = [k for k in ALL_KINDS if k != "EEE"]


def _floor():
    return Mesh.from_faces("floor", [[-4, -4, 0], [4, -4, 0], [4, 4, 0], [-4, 4, 0]], [[0, 1, 2, 3]], occluder=False)


def _light():
    return Light.rectangle([0.1, -0.05, 3.0], [0.05, 1.0, 0], [1.0, -0.05, 0])


def strips_scene():
    """Two thin quads crossing in projection at different heights (slightly skew)."""
    q1 = Mesh.from_faces("q1", [[-1.5, -0.1, 1.5], [1.5, -0.13, 1.52], [1.5, 0.1, 1.5], [-1.5, 0.1, 1.5]], [[0, 1, 2, 3]])
    q2 = Mesh.from_faces("q2", [[0.2, -1.5, 1.0], [0.43, -1.5, 1.0], [0.4, 1.5, 1.01], [0.2, 1.5, 1.0]], [[0, 1, 2, 3]])
    return Scene(_light(), [_floor(), q1, q2])


def random_scene(seed, f32=False):
    """2-4 random planar triangles / quads above a floor under a quad light."""
    rng = np.random.default_rng(seed)
    meshes = [_floor()]
    for i in range(int(rng.integers(2, 5))):
        c = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.6, 2.2)])
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        u, v = q[:, 0] * rng.uniform(0.4, 1.4), q[:, 1] * rng.uniform(0.1, 0.8)
        n = int(rng.integers(3, 5))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n)) if n == 3 else np.array([0.3, 1.9, 3.4, 4.9]) + rng.uniform(0, 0.3, 4)
        pts = c + np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v
        if f32:
            pts = pts.astype(np.float32).astype(np.float64)
        meshes.append(Mesh.from_faces(f"p{i}", pts, [list(range(n))]))
    return Scene(_light(), meshes)


# ---------------------------------------------------------------------------------------------
# brute-force oracles


def _segment(scene, tag):
    if tag[0] == "light-edge":
        v = scene.light.vertices
        return np.array([v[tag[1]], v[(tag[1] + 1) % len(v)]])
    _, m, a, b = tag
    return scene.meshes[m].vertices[[a, b]]


def _line_meets_all(scene, x, gens, tol):
    """Is there a line through x meeting the three generator segments? (The line through x
    meeting segments A and B is the intersection of the planes (x, A) and (x, B).)"""
    segs = [_segment(scene, g) for g in gens]
    for a, b in ((0, 1), (0, 2), (1, 2)):
        A, B = segs[a], segs[b]
        d = np.cross(np.cross(A[1] - A[0], A[0] - x), np.cross(B[1] - B[0], B[0] - x))
        if np.linalg.norm(d) < 1e-12:
            continue
        d /= np.linalg.norm(d)
        ok = True
        for S in segs:
            u, w = S[1] - S[0], S[0] - x
            wd, ud = np.cross(w, d), np.cross(u, d)
            s = float(np.clip(-(wd @ ud) / max(ud @ ud, 1e-300), 0, 1))
            ok &= np.linalg.norm(wd + s * ud) <= tol
        if ok:
            return True
    return False


def _points_along(c, fracs):
    L = np.r_[0, np.cumsum(np.linalg.norm(np.diff(c.points, axis=0), axis=1))]
    out = []
    for t in fracs:
        s = t * L[-1]
        k = int(np.clip(np.searchsorted(L, s) - 1, 0, len(L) - 2))
        u = (s - L[k]) / max(L[k + 1] - L[k], 1e-300)
        out.append((c.points[k] + u * (c.points[k + 1] - c.points[k]), c.points[k + 1] - c.points[k]))
    return out


def check_eee_curves(scene, curves, ev, delta):
    """Both brute-force soundness oracles at three points of every EEE curve; returns the
    number of points checked."""
    tol = coplanarity_tolerance(scene)
    n = 0
    for c in curves:
        m, f = c.receiver
        nf = scene.meshes[m].face_normals()[f]
        nf = nf / np.linalg.norm(nf)
        for x, d in _points_along(c, (0.2, 0.5, 0.8)):
            assert _line_meets_all(scene, x, c.generators, 10 * tol), (c.generators, x)
            perp = np.cross(nf, d)
            perp /= np.linalg.norm(perp)
            bp = ev.evaluate(np.array([x + delta * perp, x - delta * perp]), np.array([nf, nf]),
                             backprojection=True).backprojections
            assert bp[0].topology() != bp[1].topology(), ("no topology jump across", c.generators, x)
            n += 1
    return n


def _dist_to_curves(x, curves, mid):
    best = np.inf
    for c in curves:
        if c.receiver[0] != mid:
            continue
        a, b = c.points[:-1], c.points[1:]
        u = b - a
        t = np.clip(np.einsum("ij,ij->i", x - a, u) / np.maximum(np.einsum("ij,ij->i", u, u), 1e-300), 0, 1)
        best = min(best, float(np.min(np.linalg.norm(a + t[:, None] * u - x, axis=1))))
    return best


def _no_jump_away(scene, curves, ev, rng, n=150, delta=1e-3):
    """Random floor points farther than 3 delta from every curve: no topology jump."""
    nf = np.array([0, 0, 1.0])
    checked = 0
    for _ in range(n):
        x = np.array([rng.uniform(-2.5, 2.5), rng.uniform(-2.5, 2.5), 0.0])
        if _dist_to_curves(x, curves, 0) <= 3 * delta:
            continue
        phi = rng.uniform(0, 2 * np.pi)
        e = delta * np.array([np.cos(phi), np.sin(phi), 0])
        bp = ev.evaluate(np.array([x + e, x - e]), np.array([nf, nf]), backprojection=True).backprojections
        assert bp[0].topology() == bp[1].topology(), ("jump away from every curve", x.tolist())
        checked += 1
    return checked


# ---------------------------------------------------------------------------------------------
# tests


def test_strips_eee_curves_are_real_and_needed():
    scene = strips_scene()
    st = {}
    curves = find_eee_curves(scene, coplanarity_tolerance(scene), st)
    # four apparent crossings of the strips' long edges, each passing over light edges
    assert len(curves) >= 4 and st["surfaces"] >= 4
    assert all(c.kind == CurveKind.EEE and c.receiver == (0, 0) for c in curves)
    assert all(c.generators[0][0] == "light-edge" for c in curves)
    ev = Evaluator(scene)
    assert check_eee_curves(scene, curves, ev, 1e-4) == 3 * len(curves)
    full = build_mesh(scene)
    assert sum(c.kind == CurveKind.EEE for c in full.curves.curves) == len(curves)
    assert full.curves.receiver_stats(0)["curves"]["EEE"] == len(curves)
    st_full = check_cells(scene, full, per_face=5, seed=1, horizon=False, eee=False)
    assert st_full["faces"] > 100 and not st_full["unexplained"]
    without = build_mesh(scene, kinds=NO_EEE)
    st_without = check_cells(scene, without, per_face=5, max_faces=120, seed=1, horizon=False, eee=False)
    assert st_without["unexplained"], "without EEE curves the cell oracle must find mixed cells"
    # ... which the EEE excuse explains
    st_excused = check_cells(scene, without, per_face=5, max_faces=120, seed=1, horizon=False, eee=True)
    assert len(st_excused["unexplained"]) < len(st_without["unexplained"])


def test_curve_points_are_exact_and_fine():
    """Polyline vertices lie on the exact transversal (line-meets-all at 1e-9 R) and the
    chordal deviation between vertices is below the tolerance (the midpoint of every third
    chord has an exact curve point within tol along the chord's normal: the brute-force line
    test at 0.05 tol, probed at tol / 20 steps)."""
    scene = strips_scene()
    tol = coplanarity_tolerance(scene)
    for c in find_eee_curves(scene, tol):
        for x in c.points:
            assert _line_meets_all(scene, x, c.generators, 1e-9 * scene.scale + 1e-12)
        # an exact point between two vertices lies within tol of the chord: bisect in the
        # face plane along the chord's normal for the point where a line meets all three
        m, f = c.receiver
        nf = scene.meshes[m].face_normals()[f]
        for a, b in list(zip(c.points[:-1], c.points[1:]))[::3]:
            mid = 0.5 * (a + b)
            perp = np.cross(nf, b - a)
            perp /= np.linalg.norm(perp)
            found = any(_line_meets_all(scene, mid + t * perp, c.generators, 0.05 * tol)
                        for t in np.linspace(-tol, tol, 41))
            assert found, (c.generators, mid)


@pytest.mark.parametrize("seed,f32", [(3, False), (7, True), (9, False), (2, True)])
def test_random_scenes(seed, f32):
    scene = random_scene(seed, f32)
    ev = Evaluator(scene)
    res = build_mesh(scene)
    eee = [c for c in res.curves.curves if c.kind == CurveKind.EEE]
    assert eee
    _assert_pairwise_disjoint(scene, eee, coplanarity_tolerance(scene))
    check_eee_curves(scene, eee, ev, 1e-4)
    _no_jump_away(scene, res.curves.curves, ev, np.random.default_rng(seed))
    st = check_cells(scene, res, per_face=4, max_faces=400, seed=2, horizon=False, eee=False)
    assert not st["unexplained"], [(m, f, x.tolist()) for m, f, x, *_ in st["unexplained"][:3]]


# ---------------------------------------------------------------------------------------------
# degenerate inputs


def _edge_points(scene, tag):
    return _segment(scene, tag)


def _assert_pairwise_disjoint(scene, curves, tol):
    """No two generators of an EEE curve share a vertex (that is EEV/EV, not EEE)."""
    for c in curves:
        segs = [_edge_points(scene, g) for g in c.generators]
        for a in range(3):
            for b in range(a + 1, 3):
                ga, gb = c.generators[a], c.generators[b]
                if ga[0] == gb[0] == "edge" and ga[1] == gb[1]:
                    assert not set(ga[2:]) & set(gb[2:]), c.generators
                d = min(np.linalg.norm(p - q) for p in segs[a] for q in segs[b])
                assert d > tol, c.generators


def test_shared_vertex_edges_are_eev_not_eee():
    """Two triangles of one mesh meeting at a single vertex, over a crossing strip: the
    vertex's events are EEV curves; no EEE curve has two edges through the vertex, and no
    EEE curve runs along an EEV curve (never emitted twice)."""
    V = [0.1, 0.0, 1.6]
    bow = Mesh.from_faces("bow", [V, [-1.2, -0.3, 1.9], [-1.1, 0.35, 1.7], [1.3, -0.25, 1.75], [1.2, 0.4, 1.95]],
                          [[0, 1, 2], [0, 3, 4]])
    strip = Mesh.from_faces("strip", [[-0.2, -1.5, 1.0], [0.05, -1.5, 1.02], [0.1, 1.5, 0.98], [-0.15, 1.5, 1.0]],
                            [[0, 1, 2, 3]])
    scene = Scene(_light(), [_floor(), bow, strip])
    tol = coplanarity_tolerance(scene)
    res = find_curves(scene)
    eee = [c for c in res.curves if c.kind == CurveKind.EEE]
    eev = [c for c in res.curves if c.kind == CurveKind.EEV]
    assert eee and eev
    _assert_pairwise_disjoint(scene, eee, tol)
    for c in eee:
        for x, _d in _points_along(c, (0.3, 0.5, 0.7)):
            assert _dist_to_curves(x, eev, c.receiver[0]) > 10 * tol, ("EEE along an EEV curve", c.generators)
    check_eee_curves(scene, eee, Evaluator(scene), 1e-4)
    full = build_mesh(scene)
    st = check_cells(scene, full, per_face=4, max_faces=500, seed=3, horizon=False, eee=False)
    assert not st["unexplained"], [(m, f, x.tolist()) for m, f, x, *_ in st["unexplained"][:3]]


def test_parallel_edges_give_no_eee():
    """Axis-aligned strips under an axis-aligned light: every candidate triple has two
    parallel (so coplanar) edges, whose transversals pass through one point; those events
    are D1 (the edges' common plane) and EV/VE. No EEE curve, and the cells are complete."""
    light = Light.rectangle([0.0, 0.0, 3.0], [0, 1.0, 0], [1.0, 0, 0])
    q1 = Mesh.from_faces("q1", [[-1.5, -0.1, 1.5], [1.5, -0.1, 1.5], [1.5, 0.1, 1.5], [-1.5, 0.1, 1.5]], [[0, 1, 2, 3]])
    q2 = Mesh.from_faces("q2", [[0.2, -1.5, 1.0], [0.4, -1.5, 1.0], [0.4, 1.5, 1.0], [0.2, 1.5, 1.0]], [[0, 1, 2, 3]])
    scene = Scene(light, [_floor(), q1, q2])
    st = {}
    assert find_eee_curves(scene, coplanarity_tolerance(scene), st) == []
    assert st["pairs"] > 0 and st["ranges"] == 0
    full = build_mesh(scene)
    cells = check_cells(scene, full, per_face=4, max_faces=500, seed=3, horizon=False, eee=False)
    assert cells["faces"] > 50
    assert not cells["unexplained"], [(m, f, x.tolist()) for m, f, x, *_ in cells["unexplained"][:3]]


def test_edge_in_the_receiver_plane():
    """A triangle lying on the floor: lines from the floor through its edges stay in the
    floor's plane and never reach the light, so its edges generate no EEE curve; the EEE
    curves of the strips still cross it (it is a receiver) and are real."""
    base = strips_scene()
    tri = Mesh.from_faces("tri", [[0.3, -1.6, 0.0], [1.6, -1.0, 0.0], [0.8, -0.4, 0.0]], [[0, 1, 2]])
    scene = Scene(base.light, base.meshes + [tri])
    tid = len(scene.meshes) - 1
    curves = find_eee_curves(scene, coplanarity_tolerance(scene))
    assert curves
    assert not any(g[0] == "edge" and g[1] == tid for c in curves for g in c.generators)
    assert any(c.receiver[0] == tid for c in curves)
    check_eee_curves(scene, curves, Evaluator(scene), 1e-4)


def test_float32_far_from_origin():
    """The strips moved 100 units away and rounded to float32 (tolerance 1e-5 * 100): the
    curves are still real events (checked at three tolerances from the curve)."""
    base = strips_scene()
    off = np.array([100.0, -60.0, 0.0])

    def move(m):
        v = (m.vertices + off).astype(np.float32).astype(np.float64)
        return Mesh.from_faces(m.name, v, [list(m.face(f)) for f in range(m.face_count)], occluder=m.occluder)

    lv = (base.light.vertices + off).astype(np.float32).astype(np.float64)
    scene = Scene(Light(lv), [move(m) for m in base.meshes])
    tol = coplanarity_tolerance(scene)
    curves = find_eee_curves(scene, tol)
    assert len(curves) >= 4
    check_eee_curves(scene, curves, Evaluator(scene), 3 * tol)


def test_pipeline_wiring():
    scene = strips_scene()
    assert "EEE" in ALL_KINDS
    only = find_curves(scene, kinds=["EEE"])
    assert only.curves and all(c.kind == CurveKind.EEE for c in only.curves)
    assert only.eee_stats["curves"] == len(only.curves) and only.eee_stats["surfaces"] >= 4
    assert not [c for c in find_curves(scene, kinds=NO_EEE).curves if c.kind == CurveKind.EEE]


def _sample_scene(name):
    import bpy

    import cycles_bake as cb

    bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_scenes", name + ".blend"))
    return cb.core_scene()


@pytest.mark.slow
def test_table_eee_curves_are_real_and_needed():
    """The sample table: its EEE curves (legs x top edges x light) are real events, and the
    mesh made without them has mixed cells the cell oracle cannot explain without the EEE
    excuse (tests/pipeline/test_cell_completeness.py checks the full mesh is complete)."""
    scene = _sample_scene("table")
    tol = coplanarity_tolerance(scene)
    eee = find_eee_curves(scene, tol)
    assert len(eee) >= 20
    _assert_pairwise_disjoint(scene, eee, tol)
    check_eee_curves(scene, eee, Evaluator(scene), 1e-4)
    without = build_mesh(scene, kinds=NO_EEE)
    st = check_cells(scene, without, per_face=5, max_faces=600, seed=1, horizon=False, eee=False)
    assert st["unexplained"]


# ---------------------------------------------------------------------------------------------
# curves crossing many receiving faces


def _grid_floor(step):
    """The floor of ``_floor`` cut into ``step``-sized cells where the strips' EEE curves run
    (cell lines at irrational-looking offsets), with wide cells out to +-4."""
    xs = np.r_[-4.0, np.arange(-0.4, 1.2, step) + 0.0071, 4.0]
    ys = np.r_[-4.0, np.arange(-1.4, 1.4, step) + 0.0043, 4.0]
    V = [[x, y, 0.0] for y in ys for x in xs]
    n = len(xs)
    F = [[j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i]
         for j in range(len(ys) - 1) for i in range(n - 1)]
    return Mesh.from_faces("floor", V, F, occluder=False), xs, ys


def _true_eee_points(scene, z0, rows, span, axis, step=0.004):
    """Independent oracle: points of the floor (z = z0) where a line meets a light edge, an
    edge of q1 and an edge of q2, on scan lines ``rows`` (coordinate ``1 - axis`` fixed)
    over ``span`` of coordinate ``axis``. The line through x meeting segments A and B is the
    intersection of the planes (x, A) and (x, B); its Plücker product with the third line C
    changes sign where it meets C (found by sampling and bisection), and the point counts
    when the line meets all three segments 2 % inside their ends."""
    lv = scene.light.vertices
    q1, q2 = scene.meshes[1].vertices, scene.meshes[2].vertices
    segs_l = [(lv[i], lv[(i + 1) % len(lv)]) for i in range(len(lv))]
    segs_1 = [(q1[i], q1[(i + 1) % 4]) for i in range(4)]
    segs_2 = [(q2[i], q2[(i + 1) % 4]) for i in range(4)]
    out = []
    grid = np.arange(span[0], span[1], step)
    for C in segs_l:
        for A in segs_1:
            for B in segs_2:
                def side(xy):
                    x = np.zeros((len(xy), 3))
                    x[:, axis] = xy[:, 0]
                    x[:, 1 - axis] = xy[:, 1]
                    x[:, 2] = z0
                    na = np.cross(A[1] - A[0], A[0] - x)
                    nb = np.cross(B[1] - B[0], B[0] - x)
                    d = np.cross(na, nb)
                    m = np.cross(x, d)
                    u = C[1] - C[0]
                    return d @ np.cross(C[0], u) + m @ u, x, d
                for r in rows:
                    xy = np.stack([grid, np.full(len(grid), r)], axis=1)
                    f, _x, _d = side(xy)
                    for k in np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0):
                        a, b = grid[k], grid[k + 1]
                        fa = f[k]
                        for _ in range(60):
                            mid = 0.5 * (a + b)
                            fm = side(np.array([[mid, r]]))[0][0]
                            if np.sign(fm) == np.sign(fa):
                                a, fa = mid, fm
                            else:
                                b = mid
                        _f, x, d = side(np.array([[0.5 * (a + b), r]]))
                        x, d = x[0], d[0] / np.linalg.norm(d[0])
                        ok = True
                        for S in (A, B, C):
                            u, w = S[1] - S[0], S[0] - x
                            wd, ud = np.cross(w, d), np.cross(u, d)
                            s = -(wd @ ud) / (ud @ ud)
                            ok &= 0.02 < s < 0.98 and np.linalg.norm(wd + s * ud) <= 1e-9
                        if ok:
                            out.append(x)
    return out


def test_curves_crossing_many_faces_are_whole():
    """The strips over a floor of small cells (several per sampling step of every EEE
    curve): every true EEE point where the exact evaluator's topology jumps across it lies
    within 2 tol of an emitted EEE curve (pieces on faces between two samples are not
    missed), and consecutive pieces share their end point, on the cell edge (a piece
    stopping short of it does not split the face)."""
    base = strips_scene()
    floor, xs, ys = _grid_floor(0.03)
    scene = Scene(base.light, [floor] + base.meshes[1:])
    tol = coplanarity_tolerance(scene)
    curves = find_eee_curves(scene, tol)
    assert len(curves) > 16 * 20  # each of the 16 curves of the one-face floor crosses many cells
    ev = Evaluator(scene)
    pts = (_true_eee_points(scene, 0.0, np.arange(-1.33, 1.4, 0.1), (-0.45, 1.25), 0)
           + _true_eee_points(scene, 0.0, np.arange(-0.37, 1.2, 0.1), (-1.45, 1.45), 1))
    nf = np.array([0.0, 0.0, 1.0])
    checked = 0
    for x in pts:
        for e in (np.array([3 * tol, 0, 0]), np.array([0, 3 * tol, 0])):
            bp = ev.evaluate(np.array([x + e, x - e]), np.array([nf, nf]), backprojection=True).backprojections
            if bp[0].topology() != bp[1].topology():
                break
        else:
            continue  # not a visible event there (blocked, or not a silhouette)
        checked += 1
        assert _dist_to_curves(x, curves, 0) <= 2 * tol, ("true EEE point off every curve", x.tolist())
    assert checked >= 100
    # pieces meeting at cell edges share the end point (each piece once: no duplicates);
    # a few ends where a curve grazes a cell edge for a long way may stay apart
    assert len({(c.generators, c.receiver) for c in curves}) == len(curves)
    ends = [(c.generators, p) for c in curves for p in (c.points[0], c.points[-1])]
    on_edge = shared = exact = 0
    for g, p in ends:
        off = min(np.min(np.abs(xs - p[0])), np.min(np.abs(ys - p[1])))
        if off <= tol:
            on_edge += 1
            shared += sum(1 for g2, p2 in ends if g2 == g and np.array_equal(p2, p)) >= 2
            exact += off <= 1e-12 * scene.scale  # on the cell edge, not tol / 4 short of it
    assert on_edge > 300 and shared >= 0.98 * on_edge and exact >= 0.98 * on_edge, (on_edge, shared, exact)
