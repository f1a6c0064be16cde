"""D0 curves of a face touching the receiver over an area (core/surfaces/contact.py).

A box stands on a floor along one bottom edge; its bottom rises by ``1.5 tol`` over its
length (the peer scene ``wall``: a thin wall whose bottom is lifted by 0.002, touching the
floor only at its ends). Near the touching edge the bottom lies within the tolerance of the
floor over an area. The VE curves of the box's lifted bottom edges are cast only where the
edge is about a tolerance above the floor (casting stays clear of generators), so without
a curve bounding that contact region the lit floor beside the box and its shadow under the
box were one cell between the touching edge and the start of the VE curves.

Oracles, independent of the code under test:

* geometry: the contact region is computed here from the box's bottom plane (the part of
  the bottom within ``tol`` of the floor: the strip ``x0 <= x <= x0 + L tol / h``); the D0
  curves on the floor are exactly its boundary (the touching edge, two pieces of the long
  bottom edges, the iso-line at height exactly ``tol``);
* cells: the exact evaluator's backprojection topology is the same at the centroid of
  every face of every floor cell outside that region (paper §2.2: inside a cell of the
  complete discontinuity mesh the backprojection does not change). Inside the region the
  receiver is treated as in contact (the module's tolerance policy) although light reaches
  it through a sub-tolerance gap: that cell is not asserted.

Both with exact inputs and with float32-rounded, shifted ones.
"""

import numpy as np
import pytest

from core.curves import CurveKind
from core.pipeline import build_mesh
from core.propagate import _Graph
from core.scene import Light, Mesh, Scene
from core.surfaces.contact import find_contact_curves
from core.surfaces.d1 import coplanarity_tolerance
from core.visibility import Evaluator

BOX_FACES = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
X0, X1, Y0, Y1, TOP = -0.5, 0.5, -0.3, 0.3, 0.4
SHIFT = np.array([0.1234567, -0.0765432, 0.0])


def _scene(rise, f32):
    """Floor square (one face) and a box on it: bottom at height 0 along x = X0, rising
    linearly to ``rise`` at x = X1. Light above, offset to -y and +x (the box's y0 and x1
    sides are lit, so its lifted bottom edges there are silhouettes, whose wedges reach
    the floor under the box)."""
    floor = np.array([[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0]], dtype=np.float64)
    box = np.array([[X0, Y0, 0], [X1, Y0, rise], [X1, Y1, rise], [X0, Y1, 0],
                    [X0, Y0, TOP], [X1, Y0, TOP], [X1, Y1, TOP], [X0, Y1, TOP]], dtype=np.float64)
    shift = SHIFT if f32 else np.zeros(3)

    def prep(v):
        v = v + shift
        return v.astype(np.float32).astype(np.float64) if f32 else v

    meshes = [Mesh.from_faces("floor", prep(floor), [[0, 1, 2, 3]]),
              Mesh.from_faces("box", prep(box), BOX_FACES)]
    # Turned about z so that no light edge is parallel to a box edge: the lifted bottom
    # edges then give VE wedges (as in ``wall``), not two-edge D1 planes.
    c, s = np.cos(0.5), np.sin(0.5)
    light = Light.rectangle(np.array([1.3, -1.6, 2.5]) + shift, [0.25 * c, 0.25 * s, 0.0], [0.2 * s, -0.2 * c, 0.0])
    return Scene(light, meshes), shift


def _rise(f32):
    """1.5 tolerances of the scene (its size does not depend on the rise)."""
    return 1.5 * coplanarity_tolerance(_scene(0.0, f32)[0])


def _dist_to_segment(x, a, b):
    d = b - a
    t = np.clip((x - a) @ d / (d @ d), 0.0, 1.0)
    return np.linalg.norm(x - (a + t[..., None] * d), axis=-1)


@pytest.mark.parametrize("f32", [False, True])
def test_contact_region_is_bounded(f32):
    rise = _rise(f32)
    scene, shift = _scene(rise, f32)
    tol = coplanarity_tolerance(scene)
    assert tol < rise < 4 * tol
    # The contact region on the floor, from the bottom plane: height (x - X0) rise / L <= tol.
    xe = X0 + (X1 - X0) * tol / rise
    corners = np.array([[X0, Y0, 0], [xe, Y0, 0], [xe, Y1, 0], [X0, Y1, 0]]) + shift
    sides = [(corners[i], corners[(i + 1) % 4]) for i in range(4)]
    on_floor = [c for c in find_contact_curves(scene) if c.receiver[0] == 0]
    assert on_floor and all(c.kind == CurveKind.D0 for c in on_floor)
    # Every curve lies on the region's boundary (float32: the inputs move by ~1e-7)...
    atol = 1e-9 if not f32 else 1e-6
    for c in on_floor:
        x = c.points[0] + np.linspace(0, 1, 11)[:, None] * (c.points[1] - c.points[0])
        assert min(float(_dist_to_segment(x, a, b).max()) for a, b in sides) <= atol, c.points
    # ... and covers it.
    for a, b in sides:
        x = a + np.linspace(0, 1, 41)[:, None] * (b - a)
        near = np.min([_dist_to_segment(x, c.points[0], c.points[1]) for c in on_floor], axis=0)
        assert near.max() <= atol, (a, b)


@pytest.mark.parametrize("f32", [False, True])
def test_floor_cells_beside_a_lifted_box_are_one_region(f32):
    rise = _rise(f32)
    scene, shift = _scene(rise, f32)
    tol = coplanarity_tolerance(scene)
    mr = build_mesh(scene)
    g = _Graph(scene, 0, mr.subdivisions[0], mr.curves.for_mesh(0), 1e-6 * scene.scale)
    faces = np.arange(len(g.off) - 1)
    cen = g.centroid[faces]
    topo = [b.topology() for b in
            Evaluator(scene).evaluate(cen, g.fn[g.origin[faces]], backprojection=True).backprojections]
    # Inside the contact region: under the bottom and at most tol below it.
    x, y = (cen - shift)[:, 0], (cen - shift)[:, 1]
    height = (x - X0) * rise / (X1 - X0)
    inside = (x >= X0 - tol) & (y >= Y0 - tol) & (y <= Y1 + tol) & (height <= tol * (1 + 1e-6))
    assert inside.any() and not inside.all()
    bad = [c for c, fs in g.cells.items() if not inside[fs].all() and len({topo[f] for f in fs}) > 1]
    assert not bad, [(c, cen[g.cells[c]].min(axis=0), cen[g.cells[c]].max(axis=0)) for c in bad]
