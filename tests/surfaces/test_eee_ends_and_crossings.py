"""EEE curves where they meet other curves: at contact vertices and at crossings.

* Contact vertices (``core/surfaces/eee.py`` ``_to_contact_vertices``): a generator edge
  standing on the receiver (a table leg on the floor) has one transversal through its foot,
  so the conic ends there. Oracle: every cell of the table's floor is one region, i.e. the
  exact evaluator's backprojection topology is the same at the centroid of every face of
  the cell (before: the two EEE curves at a leg's foot stopped ten tolerances short of it
  and joined regions of different topology around their ends).
* Crossings (``core/surfaces/eee_crossings.py``): where an EEE polyline crosses a straight
  curve, the crossing is a knot of the polyline lying exactly on both the straight segment
  and the exact conic. Oracle: the EEE condition along the straight segment is a cubic in
  the segment's parameter; its coefficients are computed here in exact rational arithmetic
  (``fractions``) from four points, its root near the crossing found by bisection on the
  exact polynomial, and compared with the knot.
"""

import os
import sys
from fractions import Fraction

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "tools"))
sys.path.insert(0, HERE)

from core.curves import CurveKind  # noqa: E402
from core.pipeline import build_mesh  # noqa: E402
from core.propagate import _Graph  # noqa: E402
from core.surfaces.d1 import coplanarity_tolerance  # noqa: E402
from core.visibility import Evaluator  # noqa: E402


def _table():
    import bpy

    import cycles_bake as cb

    bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_scenes", "table.blend"))
    return cb.core_scene()


def _gen_segments(scene, gens):
    out = []
    for g in gens:
        if g[0] == "light-edge":
            v = scene.light.vertices
            out.append((v[g[1]], v[(g[1] + 1) % len(v)]))
        elif g[0] == "edge":
            V = scene.meshes[g[1]].vertices
            out.append((V[g[2]], V[g[3]]))
        else:
            return None
    return out


def _f_exact(segs, x):
    """The EEE condition of core.surfaces.eee_crossings, in Fractions (written here again)."""
    def sub(a, b):
        return [a[i] - b[i] for i in range(3)]

    def cross(a, b):
        return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]

    def dot(a, b):
        return sum(a[i] * b[i] for i in range(3))

    (p0, q0), (p1, q1), (p2, q2) = [([Fraction(float(c)) for c in p], [Fraction(float(c)) for c in q])
                                    for p, q in segs]
    d0, d1, d2 = sub(q0, p0), sub(q1, p1), sub(q2, p2)
    n1 = cross(d1, sub(p1, x))
    n2 = cross(d2, sub(p2, x))
    return dot(sub(p0, x), cross(cross(n1, n2), d0))


def _exact_root(segs, a, b, s0, w):
    """Root near s0 of the exact cubic f(a + s (b - a)), by bisection on Fractions."""
    A = [Fraction(float(c)) for c in a]
    B = [Fraction(float(c)) for c in b]

    def f(s):
        return _f_exact(segs, [A[i] + s * (B[i] - A[i]) for i in range(3)])

    # the cubic through four exact samples (Lagrange), evaluated exactly
    S = [Fraction(k, 3) for k in range(4)]
    F = [f(s) for s in S]

    def cubic(s):
        tot = Fraction(0)
        for i in range(4):
            term = F[i]
            for j in range(4):
                if j != i:
                    term *= (s - S[j]) / (S[i] - S[j])
            tot += term
        return tot

    lo, hi = Fraction(max(0.0, s0 - w)), Fraction(min(1.0, s0 + w))
    grid = [lo + (hi - lo) * Fraction(k, 64) for k in range(65)]
    vals = [cubic(s) for s in grid]
    best = None
    for k in range(64):
        if vals[k] == 0 or (vals[k] > 0) != (vals[k + 1] > 0):
            m = (grid[k] + grid[k + 1]) / 2
            if best is None or abs(m - Fraction(s0)) < abs(best[0] - Fraction(s0)):
                best = (m, k)
    if best is None:
        return None
    k = best[1]
    l, h, fl = grid[k], grid[k + 1], vals[k]
    for _ in range(60):
        m = (l + h) / 2
        fm = cubic(m)
        if fm == 0:
            return float(m)
        if (fm > 0) == (fl > 0):
            l, fl = m, fm
        else:
            h = m
    return float((l + h) / 2)


@pytest.mark.slow
def test_table_cells_are_one_region_at_the_legs():
    scene = _table()
    mr = build_mesh(scene)
    ev = Evaluator(scene)
    floor = [m for m, mesh in enumerate(scene.meshes) if mesh.name == "Floor"][0]
    g = _Graph(scene, floor, mr.subdivisions[floor], mr.curves.for_mesh(floor), 1e-6 * scene.scale)
    faces = np.arange(len(g.off) - 1)
    n = np.tile(g.fn[0], (len(faces), 1))
    topo = [b.topology() for b in ev.evaluate(g.centroid[faces], n, backprojection=True).backprojections]
    mixed = [c for c, fs in g.cells.items() if len({topo[f] for f in fs}) > 1]
    assert not mixed, f"{len(mixed)} floor cells hold faces of different backprojections: {mixed[:8]}"
    # and the EEE curves of the legs' vertical edges end exactly at the legs' feet
    tol = coplanarity_tolerance(scene)
    feet = np.array([v for m in scene.meshes if m.name.startswith("Leg") for v in m.vertices if abs(v[2]) <= tol])
    ended = 0
    for c in mr.curves.for_mesh(floor):
        if c.kind != CurveKind.EEE:
            continue
        for end in (c.points[0], c.points[-1]):
            d = np.min(np.linalg.norm(feet - end, axis=1))
            assert not (0 < d <= 20 * tol), f"EEE curve {c.generators} stops {d:.2e} short of a foot"
            ended += d == 0
    assert ended >= 8  # two per leg at least


def _crossings_of(mr, scene):
    """(EEE curve, straight curve, crossing point in the final polylines) on every face."""
    out = []
    for c in mr.curves.curves:
        if c.kind != CurveKind.EEE:
            continue
        for o in mr.curves.curves:
            if o is c or o.kind == CurveKind.EEE or o.receiver != c.receiver or len(o.points) != 2:
                continue
            a, b = o.points
            u = b - a
            for k in range(len(c.points) - 1):
                p, q = c.points[k], c.points[k + 1]
                M = np.array([[u @ u, -(u @ (q - p))], [u @ (q - p), -((q - p) @ (q - p))]])
                rhs = np.array([(p - a) @ u, (p - a) @ (q - p)])
                try:
                    s, t = np.linalg.solve(M, rhs)
                except np.linalg.LinAlgError:
                    continue
                if 0 < s < 1 and 0 <= t <= 1:
                    z = a + s * u
                    if np.linalg.norm(p + t * (q - p) - z) <= 1e-9 * scene.scale:
                        out.append((c, o, k, t, s))
    return out


@pytest.mark.parametrize("seed", [3, 9, 11])
def test_eee_crossings_are_exact_knots(seed):
    from test_eee import random_scene

    scene = random_scene(seed)
    mr = build_mesh(scene)
    eps = 1e-7 * scene.scale
    rows = _crossings_of(mr, scene)
    checked = 0
    for c, o, k, t, s in rows:
        segs = _gen_segments(scene, c.generators)
        if segs is None:
            continue
        z = c.points[k] + t * (c.points[k + 1] - c.points[k])
        # the crossing is at a knot of the polyline (t = 0 or 1 up to the snap distance)
        ki = k if t < 0.5 else k + 1
        if ki in (0, len(c.points) - 1):
            continue  # an end of the EEE polyline: snapped onto the other curve's exact point
        knot = c.points[ki]
        assert np.linalg.norm(knot - z) <= eps, (c.generators, o.kind, t)
        a, b = o.points
        L = float(np.linalg.norm(b - a))
        if min(s, 1 - s) * L <= eps:
            continue  # at the other curve's end (ends are snapped onto each other)
        sr = _exact_root(segs, a, b, s, 4 * coplanarity_tolerance(scene) / L)
        assert sr is not None, (c.generators, o.kind)
        zr = a + sr * (b - a)
        assert np.linalg.norm(knot - zr) <= 1e-10 * scene.scale, (c.generators, o.kind, np.linalg.norm(knot - zr))
        checked += 1
    assert checked >= 1, f"no EEE crossing in random scene {seed}"


def _cells_uniform(scene, mr, mid):
    """Cells of receiver ``mid`` whose faces' centroids do not all have one backprojection."""
    ev = Evaluator(scene)
    g = _Graph(scene, mid, mr.subdivisions[mid], mr.curves.for_mesh(mid), 1e-6 * scene.scale)
    faces = np.arange(len(g.off) - 1)
    n = g.fn[g.origin[faces]]
    topo = [b.topology() for b in ev.evaluate(g.centroid[faces], n, backprojection=True).backprojections]
    return [c for c, fs in g.cells.items() if len({topo[f] for f in fs}) > 1]


@pytest.mark.parametrize("f32", [False, True])
def test_wedge_curves_end_at_a_touching_vertex(f32):
    """One mesh: a floor square and a slanted triangle leaning over it from one of the
    floor's corners (the faces share only that vertex, so there is no contact curve). The
    VE wedges of the triangle's two edges through the corner pass through it, and their
    curves must end there, or the lit and the shadowed sides of them join around their
    ends (the slanted risers of the peer scene ``well``)."""
    from core.scene import Light, Mesh, Scene

    V = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0], [1.0, 0.3, 0.8], [0.3, 1.0, 0.75]], dtype=np.float64)
    if f32:
        V = (V + [0.1234567, -0.0765432, 0.0]).astype(np.float32).astype(np.float64)
    mesh = Mesh.from_faces("m", V, [[0, 1, 2, 3], [0, 4, 5]])
    scene = Scene(Light.rectangle([-1.0, -0.8, 3.0], [-0.05, 0.5, 0.1], [0.4, 0.05, 0]), [mesh])
    mr = build_mesh(scene)
    tol = coplanarity_tolerance(scene)
    near = [c for c in mr.curves.for_mesh(0) if c.kind in (CurveKind.VE, CurveKind.EV) and c.receiver[1] == 0
            and min(np.linalg.norm(c.points[[0, -1]] - V[0], axis=1)) <= 10 * tol]
    assert len(near) >= 4
    gaps = [float(min(np.linalg.norm(c.points[[0, -1]] - V[0], axis=1))) for c in near]
    assert max(gaps) <= 1e-12 * scene.scale, gaps
    assert not _cells_uniform(scene, mr, 0)
