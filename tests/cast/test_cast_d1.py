"""Casting D1 surfaces (core/cast.py): analytic positions and the derivative-jump oracle.

The oracle is the exact evaluator (core/visibility.py), which knows nothing of discontinuity
meshes: across a true D1 curve the one-sided derivatives of the irradiance differ by an
amount that does not shrink with the probe step, while the value is continuous.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "surfaces"))
from test_d1_find import box, floor, light_above, rotation  # noqa: E402

from core.cast import cast_d1_surfaces  # noqa: E402
from core.curves import CurveKind  # noqa: E402
from core.scene import Light, Mesh, Scene  # noqa: E402
from core.surfaces.d1 import find_d1_surfaces  # noqa: E402
from core.visibility import Evaluator  # noqa: E402


def cast(sc):
    curves, stats = cast_d1_surfaces(sc, find_d1_surfaces(sc))
    assert not stats.failures
    return curves


def kink(ev, x0, w, nrm, h):
    """Estimates of the jump K in the first derivative of F along x0 + t w at t = 0.

    With J(h) = (F(h) - F(0))/h - (F(0) - F(-h))/h, a kink of size K gives J(h) = K + c h
    (c from the curvature), so K1 = 2 J(h/2) - J(h) and K2 = 2 J(h/4) - J(h/2) both
    estimate K; at a smooth point both are O(h^2). Returns (K1, K2, F at -h/4, 0, h/4)."""
    ts = np.array([-h, -h / 2, -h / 4, 0.0, h / 4, h / 2, h])
    pts = x0[None, :] + ts[:, None] * w[None, :]
    f = ev.evaluate(pts, np.repeat(nrm[None, :], len(ts), axis=0)).form_factor

    def J(i):  # i = index of +step in ts
        step = ts[i]
        return (f[i] - f[3]) / step - (f[3] - f[6 - i]) / step

    k1 = 2 * J(5) - J(6)
    k2 = 2 * J(4) - J(5)
    return k1, k2, f[2:5]


def is_kink(k1, k2):
    """A first-derivative jump: consistent across step sizes and far above rounding
    (F is exact to ~1e-15; over steps of 1e-5 scale that is ~1e-10 in K)."""
    return abs(k2) > 1e-8 and abs(k1 - k2) <= 0.2 * abs(k2)


def assert_d1(ev, curve, scale, normal):
    p, q = curve.points
    d = (q - p) / np.linalg.norm(q - p)
    w = np.cross(normal, d)
    h = 1e-5 * scale
    for t in (0.3, 0.5, 0.7):
        x0 = p + t * (q - p)
        k1, k2, f = kink(ev, x0, w, normal, h)
        assert is_kink(k1, k2), (curve.generators, x0, k1, k2)
        # Continuous value: the jump across the curve is of the order of the step.
        slope = max(abs(f[2] - f[1]), abs(f[1] - f[0])) / (h / 4)
        assert abs(f[2] - f[0]) <= 1.5 * slope * h / 2 + 1e-13


def test_box_under_parallel_light_positions_by_similar_triangles():
    """Unit box [-.5,.5]^2 x [0,1], light 2x2 at z=3.

    Edge-edge: the far top edge y=-.5 (z=1) and the light edge y=1 (z=3) span a plane that
    meets the floor at y = -.5 - 1*(1.5/2) = -1.25 (similar triangles: 0.75 per unit of
    height). A floor point (x, -1.25) sees both generators on one ray iff some edge point
    x_e in [-.5, .5] maps to a light point 3 x_e - 2 x in [-1, 1]: |x| <= 1.25.
    Face: the plane y=-.5 of the box face meets the floor beyond the box for x in
    [.5, 1.25]: rays from (x, -.5, 0) must cross the face square [-.5,.5] x [0,1] and reach
    the chord z=3, |x_l| <= 1: at z=1 the ray is at x + (x_l - x)/3 <= .5 iff x <= 1.25.
    By symmetry the same on every side.
    """
    sc = Scene(light_above(), [floor(), box("b", [-.5, -.5, 0], [.5, .5, 1])])
    curves = cast(sc)
    assert all(c.kind == CurveKind.D1 and c.receiver[0] == 0 for c in curves)

    def key(c):
        a, b = sorted(map(tuple, np.round(c.points, 9).tolist()))
        return a, b

    got = sorted(key(c) for c in curves)
    want = []
    for s in (1, -1):
        want.append(tuple(sorted([(-1.25, s * 1.25, 0.0), (1.25, s * 1.25, 0.0)])))
        want.append(tuple(sorted([(s * 1.25, -1.25, 0.0), (s * 1.25, 1.25, 0.0)])))
        for r in (1, -1):
            want.append(tuple(sorted([(s * .5, r * .5, 0.0), (s * .5, r * 1.25, 0.0)])))
            want.append(tuple(sorted([(r * .5, s * .5, 0.0), (r * 1.25, s * .5, 0.0)])))
    want = sorted(set(want))
    assert len(got) == len(want) == 12
    for g, w in zip(got, want):
        assert np.allclose(np.array(g), np.array(w), atol=1e-9)


SCENES = {
    "box": lambda: Scene(light_above(), [floor(), box("b", [-.5, -.5, 0], [.5, .5, 1])]),
    "stacked": lambda: Scene(light_above(), [floor(), box("lo", [-.5, -.5, 0], [.5, .5, 1]),
                                             box("hi", [-.3, -.3, 1], [.3, .3, 1.6])]),
    "coplanar-top-edges": lambda: Scene(
        Light.rectangle([1, 0, 3], [2, 0, 0], [0, -1, 0]),
        [floor(), box("A", [-.5, -.5, 0], [.5, .5, 1]), box("B", [1.5, .25, 0], [2.5, 1.25, 2])]),
    "wall-under-light-edge": lambda: Scene(light_above(), [
        floor(), Mesh.from_faces("wall", [[1, -.4, .5], [1, .4, .5], [1, .4, 1.5], [1, -.4, 1.5]],
                                 [[0, 1, 2, 3]])]),
}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_every_d1_curve_is_a_derivative_jump(name):
    sc = SCENES[name]()
    curves = cast(sc)
    assert curves
    ev = Evaluator(sc)
    normals = {m: sc.meshes[m].face_normals() for m in {c.receiver[0] for c in curves}}
    checked = 0
    for c in curves:
        if c.length < 1e-3 * sc.scale:
            continue
        assert_d1(ev, c, sc.scale, normals[c.receiver[0]][c.receiver[1]])
        checked += 1
    assert checked >= 3


def test_random_probes_away_from_curves_show_no_first_derivative_jump():
    sc = SCENES["box"]()
    curves = cast(sc)
    ev = Evaluator(sc)
    rng = np.random.default_rng(1)
    segs = [c.points for c in curves]
    n = np.array([0.0, 0, 1])
    tested = 0
    while tested < 40:
        x0 = np.array([*rng.uniform(-2.5, 2.5, size=2), 0.0])
        if np.all(np.abs(x0[:2]) < .6):
            continue  # under or at the box: contact (D0) region
        dist = min(np.linalg.norm(np.cross(q - p, x0 - p)) / np.linalg.norm(q - p)
                   if 0 <= (x0 - p) @ (q - p) <= (q - p) @ (q - p) else
                   min(np.linalg.norm(x0 - p), np.linalg.norm(x0 - q)) for p, q in segs)
        if dist < 1e-2:
            continue
        ang = rng.uniform(0, np.pi)
        w = np.array([np.cos(ang), np.sin(ang), 0.0])
        k1, k2, _ = kink(ev, x0, w, n, 1e-5 * sc.scale)
        assert not is_kink(k1, k2), (x0, k1, k2)
        tested += 1


def test_generic_scene_has_only_face_d1_curves_and_they_are_kinks():
    rng = np.random.default_rng(21)
    meshes = [floor()]
    for i in range(3):
        c = np.array([*rng.uniform(-1, 1, size=2), 1.0])
        meshes.append(box(f"b{i}", c - .25, c + .25, rot=rotation(rng)))
    a = 0.37
    sc = Scene(Light.rectangle([0, 0, 3], [np.cos(a), np.sin(a), 0], [np.sin(a), -np.cos(a), 0]), meshes)
    curves = cast(sc)
    assert curves
    assert all(all(g[0] == "face" for g in c.generators) for c in curves)
    ev = Evaluator(sc)
    nrm = sc.meshes[0].face_normals()[0]
    for c in curves:
        if c.receiver[0] == 0 and c.length > 1e-3 * sc.scale:
            assert_d1(ev, c, sc.scale, nrm)


def test_cast_is_stable_under_float32_rounding_and_rotation():
    """The same curves (to float32 precision) after a rigid rotation and float32 rounding."""
    base = SCENES["stacked"]()
    ref = cast(base)
    R = rotation(np.random.default_rng(4))

    def tf(p):
        return (np.asarray(p) @ R.T).astype(np.float32).astype(np.float64)

    sc = Scene(Light(tf(base.light.vertices)),
               [Mesh.from_faces(m.name, tf(m.vertices), [m.face(f) for f in range(m.face_count)])
                for m in base.meshes])
    got = cast(sc)

    def by_key(curves, R=None):
        out = {}
        for c in curves:
            pts = c.points if R is None else c.points @ R.T
            out.setdefault((c.receiver, c.generators), []).append(sorted(map(tuple, pts)))
        return {k: sorted(v) for k, v in out.items()}

    a, b = by_key(ref, R), by_key(got)
    assert a.keys() == b.keys()
    for k in a:
        assert len(a[k]) == len(b[k]), k
        for x, y in zip(a[k], b[k]):
            assert np.allclose(x, y, atol=1e-5), k
