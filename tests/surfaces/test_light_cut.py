# SPDX-License-Identifier: GPL-3.0-or-later
"""The light plane's cut of an occluder (core/surfaces/light_cut.py) and its wedges.

Oracles: the cut of an axis-aligned box by a horizontal light's plane is known exactly
(its vertical edges cross at the plane's height; the section square is clipped by the
light square), and the evaluator's own backprojections carry the cut as pierce lines
(``Feature('occluder', m, f, -1)``) exactly where the module says the cut edges are.
"""

from __future__ import annotations

import numpy as np

from core.scene import Light, Mesh, Scene
from core.surfaces.light_cut import cut_point, light_cut
from core.surfaces.wedges import find_wedges
from core.visibility import Evaluator

F_BOX = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]


def _box(lo, hi):
    return np.array([[(lo, hi)[sx][0], (lo, hi)[sy][1], (lo, hi)[sz][2]]
                     for sz in (0, 1) for sy in (0, 1) for sx in (0, 1)], dtype=float)


def _scene(lo, hi):
    # light square at z = 2 facing down (its plane: z = 2)
    light = Light(np.array([[-0.4, -0.4, 2.0], [-0.4, 0.4, 2.0], [0.4, 0.4, 2.0], [0.4, -0.4, 2.0]]))
    floor = Mesh.from_faces("Floor", np.array([[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0.0]]), [[0, 1, 2, 3]],
                            occluder=False)
    return Scene(light, [floor, Mesh.from_faces("Box", _box(lo, hi), F_BOX, receiver=False)])


def test_cut_of_a_box_inside_the_light():
    sc = _scene((-0.1, -0.2, 1.5), (0.15, 0.1, 2.5))
    assert np.allclose(sc.light.normal, [0, 0, -1])
    cut = light_cut(sc, 1e-5 * sc.scale)
    # the four vertical edges cross the plane inside the light: cut vertices
    got = {t: p for t, p in cut.vertices}
    assert all(t[0] == "cut-vertex" for t in got) and len(got) == 4
    V = sc.meshes[1].vertices
    for t, p in got.items():
        a, b = V[t[2]], V[t[3]]
        assert a[0] == b[0] and a[1] == b[1]  # a vertical edge
        np.testing.assert_allclose(p, [a[0], a[1], 2.0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(cut_point(sc, t), p, rtol=0, atol=1e-15)
    # four cut edges, the sides of the section rectangle, one per side face
    assert sorted(t[2] for t, _s in cut.edges) == [2, 3, 4, 5]
    for _t, seg in cut.edges:
        assert np.allclose(seg[:, 2], 2.0)
        assert all(any(np.allclose(q, p) for p in got.values()) for q in seg)


def test_cut_crossing_the_lights_boundary():
    # the section [0.2, 0.7] x [-0.1, 0.1] leaves the light (x <= 0.4) through its edge x = 0.4
    sc = _scene((0.2, -0.1, 1.5), (0.7, 0.1, 2.5))
    cut = light_cut(sc, 1e-5 * sc.scale)
    inside = [p for t, p in cut.vertices if t[0] == "cut-vertex"]
    on_edge = [(t, p) for t, p in cut.vertices if t[0] == "cut-light"]
    assert len(inside) == 2 and np.allclose(sorted(p[0] for p in inside), [0.2, 0.2])
    assert len(on_edge) == 2
    k = len(sc.light.vertices)
    for t, p in on_edge:
        np.testing.assert_allclose(p, [0.4, p[1], 2.0], rtol=0, atol=1e-15)
        assert abs(p[1]) == 0.1
        a, b = sc.light.vertices[t[3]], sc.light.vertices[(t[3] + 1) % k]
        assert np.allclose([a[0], b[0]], 0.4)  # on the light's own edge x = 0.4
        np.testing.assert_allclose(cut_point(sc, t), p, rtol=0, atol=1e-15)
    # the cut edges are the clipped section: x from 0.2 to 0.4
    for _t, seg in cut.edges:
        assert np.all(seg[:, 0] <= 0.4 + 1e-15) and np.all(seg[:, 0] >= 0.2 - 1e-15)


def test_pierce_lines_of_the_evaluator_are_the_cut_edges():
    """Seen from the floor, the visible light's boundary runs along the cut (the
    evaluator's pierce lines, edge -1) exactly where light_cut puts the cut edges."""
    sc = _scene((0.2, -0.1, 1.5), (0.7, 0.1, 2.5))
    cut = light_cut(sc, 1e-5 * sc.scale)
    faces_cut = {t[2] for t, _s in cut.edges}
    ev = Evaluator(sc)
    r = ev.evaluate(np.array([[0.3, 0.0, 0.0], [0.0, 0.05, 0.0]]), np.array([[0, 0, 1.0], [0, 0, 1.0]]),
                    backprojection=True)
    pierce = {f.face for bp in r.backprojections for cyc in bp.topology() for f in cyc if f.edge == -1}
    assert pierce and pierce <= faces_cut


def test_wedges_of_the_cut_only_where_a_plane_cuts_an_occluder():
    """A box through the light's plane and a bar below it: the bar's edges seen from the
    cut vertices (VE) and its vertices seen over the cut edges (EV) are wedges; the box's
    own features seen from its cut lie in its face planes (absorbed) or are no
    silhouettes. With the box below the plane there is no cut and no such wedge."""
    sc = _scene((0.2, -0.1, 1.5), (0.7, 0.1, 2.5))
    bar = Mesh.from_faces("Bar", _box((-0.3, -0.05, 1.0), (0.3, 0.05, 1.1)), F_BOX, receiver=False)
    sc = Scene(sc.light, sc.meshes + [bar])
    ws = find_wedges(sc)
    srcs = {(w.generators[0][0], w.kind.name) for w in ws}
    assert ("cut-vertex", "VE") in srcs and ("cut-edge", "EV") in srcs
    assert all(w.mesh == 2 for w in ws if w.generators[0][0].startswith("cut-"))  # the bar's features
    for w in ws:
        if w.generators[0][0].startswith("cut-"):
            assert w.light_index == -1
            # the plane holds its generators: the pivot and the swept segment
            assert np.allclose(w.generator_points @ w.normal, w.offset, atol=1e-12)
    below = _scene((0.2, -0.1, 0.5), (0.7, 0.1, 1.5))  # wholly in front of the light
    assert light_cut(below, 1e-5 * below.scale).vertices == []
    assert not any(w.generators[0][0].startswith("cut-") for w in find_wedges(below))
