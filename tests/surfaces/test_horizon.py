"""Horizon-vertex VE curves (core/surfaces/horizon.py).

A wall whose plane cuts the light sees only the part of the light in front of it; a beam
piercing the wall's plane casts, on the wall, the lines from where its edges pierce the
plane away from the horizon vertices. Oracles: the exact evaluator's backprojection
topology jumps across every such curve, the lines pass through the pierce point and the
horizon vertex, and the cell-completeness oracle with no horizon allowance finds no mixed
cell with HVE curves but does find them without (the curves are needed)."""

import os
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "pipeline"))

from cellcheck import check_cells  # noqa: E402
from core.curves import CurveKind  # noqa: E402
from core.pipeline import ALL_KINDS, build_mesh, find_curves  # noqa: E402
from core.scene import Light, Mesh, Scene  # noqa: E402
from core.visibility import Evaluator  # noqa: E402

BOX_FACES = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]


def _box(name, lo, hi):
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = [[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0], [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]]
    return Mesh.from_faces(name, np.array(v, dtype=float), BOX_FACES)


def _scene(rot=0.0):
    c, s = np.cos(rot), np.sin(rot)
    light = Light.rectangle([0.0, 0.0, 3.0], [0, 1.0, 0], [1.0, 0, 0])  # emits -z, x, y in [-1, 1]
    # the wall: plane x = 0.5 facing -x (sees the part x < 0.5 of the light), y in [-3, 3], z in [0, 2.5]
    wall = Mesh.from_faces("wall", [[0.5, -3, 0], [0.5, -3, 2.5], [0.5, 3, 2.5], [0.5, 3, 0]], [[0, 1, 2, 3]],
                           occluder=False)
    beam = _box("beam", (0.3, 0.2, 1.9), (0.8, 0.35, 2.05))  # pierces the wall's plane
    # a slight rotation about z through the wall keeps the beam's edges off special directions
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    beam = Mesh.from_faces("beam", (beam.vertices - [0.5, 0, 0]) @ R.T + [0.5, 0, 0],
                           [list(beam.face(f)) for f in range(beam.face_count)])
    return Scene(light, [wall, beam])


def _changes_across(ev, scene, c, delta=1e-6):
    m, f = c.receiver
    nf = scene.meshes[m].face_normals()[f]
    d = c.points[1] - c.points[0]
    perp = np.cross(nf, d)
    perp /= np.linalg.norm(perp)
    xs = np.array([c.points[0] + t * d for t in (0.3, 0.7)])
    nrm = np.repeat(nf[None], len(xs), axis=0)
    a = ev.evaluate(xs + delta * perp, nrm, backprojection=True).backprojections
    b = ev.evaluate(xs - delta * perp, nrm, backprojection=True).backprojections
    return all(p.topology() != q.topology() for p, q in zip(a, b))


@pytest.mark.parametrize("rot", [0.0, 0.3])
def test_horizon_curves_are_real(rot):
    scene = _scene(rot)
    hve = [c for c in find_curves(scene).curves if c.kind == CurveKind.HVE]
    assert hve, "the beam's edges pierce the wall's plane below the light"
    ev = Evaluator(scene)
    Lv = scene.light.vertices
    for c in hve:
        assert c.receiver == (0, 0)
        tag, mid, face, i = c.generators[0]
        assert tag == "horizon-vertex" and (mid, face) == (0, 0)
        # the horizon vertex: where x = 0.5 crosses light edge i
        a, b = Lv[i], Lv[(i + 1) % len(Lv)]
        H = a + (0.5 - a[0]) / (b[0] - a[0]) * (b - a)
        # the curve lies on the line from H through the pierce point of the generating edge
        _, em, p, q = c.generators[1]
        P, Q = scene.meshes[em].vertices[p], scene.meshes[em].vertices[q]
        z = P + (0.5 - P[0]) / (Q[0] - P[0]) * (Q - P)
        u = (z - H) / np.linalg.norm(z - H)
        for x in c.points:
            w = x - H
            assert np.linalg.norm(w - (w @ u) * u) < 1e-9
            assert w @ u > np.linalg.norm(z - H)  # beyond the pierce point
        assert _changes_across(ev, scene, c), c.generators


def test_horizon_curves_complete_the_cells():
    scene = _scene(0.3)
    full = build_mesh(scene)
    st = check_cells(scene, full, per_face=5, seed=3, horizon=False)
    assert st["faces"] > 20 and not st["unexplained"], st["unexplained"][:2]
    without = build_mesh(scene, kinds=[k for k in ALL_KINDS if k != "HVE"])
    st2 = check_cells(scene, without, per_face=20, seed=3, horizon=False)
    assert st2["unexplained"], "without HVE curves some cells mix topologies"
