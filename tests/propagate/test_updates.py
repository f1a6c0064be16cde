# SPDX-License-Identifier: GPL-3.0-or-later
"""Single updates of core/propagate.py judged by the evaluator's brute force, curve by curve.

For every output edge shared by two cells that lies on a curve of the wanted kind, the
brute-force backprojection just on one side of the edge's midpoint is updated across the
edge (:func:`core.propagate._update`) and must equal the brute-force backprojection just on
the other side. Probing next to the edge (not at the cells' centroids) isolates the update
rule from the mesh's completeness (EEE events, which the mesh does not contain, may change a
cell's topology between its centroid and its edges).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from core import propagate as P
from core.backprojection3d import FeatureTable, canonical
from core.curves import CurveKind
from core.d1_update import UpdateError
from core.pipeline import build_mesh
from core.scene import Light, Mesh, Scene
from core.visibility import Evaluator

from tests.propagate.test_propagate import _box, _grid


def edge_frame(g, fb, key):
    """Midpoint of the shared edge ``key`` and the unit vector in the face's plane across it,
    towards face ``fb``'s centroid."""
    p, q = g.pos[key[0]], g.pos[key[1]]
    side = np.cross(g.fn[int(g.origin[fb])], q - p)
    side /= np.linalg.norm(side)
    xs = 0.5 * (p + q)
    return xs, (-side if (g.centroid[fb] - xs) @ side < 0 else side)


def local_updates(scene, result, kinds, offset, method="symbolic", receivers=None, keep=None, limit=None):
    """``[(curve kinds, before, after, ours | error string)]`` for every shared edge on a
    curve whose kind is in ``kinds``; ``offset`` (relative to the scene size) is the probe
    distance from the edge."""
    ev = Evaluator(scene)
    table = FeatureTable(scene, ev.tol)
    geo = P._Geo(scene, table)
    out = []
    for mid, sub in result.subdivisions.items():
        if receivers is not None and mid not in receivers:
            continue
        g = P._Graph(scene, mid, sub, result.curves.for_mesh(mid), 1e-6 * scene.scale)
        jobs, X, N = [], [], []
        for a in sorted(g.adj):
            for b, fa, fb, key in g.adj[a]:
                curves = g.curves_on(key, [fa, fb])
                if not curves or not any(c.kind in kinds for c in curves):
                    continue
                if keep is not None and not all(keep(c) for c in curves):
                    continue
                if any(c.kind == CurveKind.D0 for c in curves) or g.origin[fa] != g.origin[fb]:
                    continue
                p, q = g.pos[key[0]], g.pos[key[1]]
                if np.linalg.norm(q - p) < 100 * offset * scene.scale:
                    # too short for the probes: beside a crossing of another curve (e.g. an EEE
                    # curve at a shallow angle), they could straddle that curve too
                    continue
                n = g.fn[int(g.origin[fb])]
                xs, side = edge_frame(g, fb, key)
                if limit is not None and len(jobs) >= limit:
                    continue
                jobs.append((g, a, b, fa, fb, key, curves))
                X += [xs - offset * scene.scale * side, xs + offset * scene.scale * side]
                N += [n, n]
        if not jobs:
            continue
        r = ev.evaluate(np.array(X), np.array(N), backprojection=True)
        for j, (g, a, b, fa, fb, key, curves) in enumerate(jobs):
            ta = r.backprojections[2 * j].topology()
            tb = r.backprojections[2 * j + 1].topology()
            try:
                res, _ = P._update(scene, g, table, geo, ta, a, b, fa, fb, key, method, 1e-9 * scene.scale)
                res = canonical(res) if isinstance(res, list) else res
            except UpdateError as e:
                res = f"error: {e}"
            out.append((tuple(sorted(c.kind.name for c in curves)), ta, tb, res))
    return out


def _two_boxes():
    """A box under a smaller one yawed by 0.7 rad: the upper box's corners cross the lower
    box's edges inside the light (EEV), besides EV, VE and face-plane D1 curves."""
    light = Light(np.array([[-0.4, -0.4, 3.0], [-0.4, 0.4, 3.0], [0.4, 0.4, 3.0], [0.4, -0.4, 3.0]]))
    Vf, Ff = _grid(4, 2.0)
    Vb, Fb = _box((0.1, 0.0, 1.0), (0.3, 0.25, 0.1))
    Vc, Fc = _box((0.0, 0.0, 0.0), (0.15, 0.15, 0.05))
    c, s = math.cos(0.7), math.sin(0.7)
    Vc = Vc @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + [-0.15, 0.2, 2.0]
    return Scene(light, [Mesh.from_faces("Floor", Vf, Ff, occluder=False),
                         Mesh.from_faces("Box", Vb, Fb, receiver=False),
                         Mesh.from_faces("Top", Vc, Fc, receiver=False)])


def _check(rows, want_kind, min_rows):
    rows = [r for r in rows if want_kind is None or want_kind in r[0]]
    assert len(rows) >= min_rows, len(rows)
    bad = [r for r in rows if r[3] != r[2]]
    assert not bad, bad[:3]
    # the oracle is not vacuous: these crossings change the topology
    assert sum(r[1] != r[2] for r in rows) >= min_rows // 2


def test_eev_updates_two_boxes():
    sc = _two_boxes()
    _check(local_updates(sc, build_mesh(sc), {CurveKind.EEV}, 1e-7), "EEV", 10)


@pytest.mark.parametrize("scene", ["two_boxes", "random13", "random11"])
def test_eee_updates(scene):
    """EEE updates (core.propagate.update_eee) against brute force beside every shared edge
    on an EEE curve. The curve is a polyline within half the coplanarity tolerance
    (1e-5 of the scene) of the exact conic, so the probes stand 2e-5 of the scene off the
    edge, outside that band (nearer, the side of a probe is not known)."""
    from tests.surfaces.test_wedges import random_scene

    sc = _two_boxes() if scene == "two_boxes" else random_scene(int(scene[6:]), 3)
    _check(local_updates(sc, build_mesh(sc), {CurveKind.EEE}, 2e-5), "EEE", 10)


@pytest.mark.parametrize("seed", [11, 13])
def test_eev_updates_random_scenes(seed):
    from tests.surfaces.test_wedges import random_scene

    sc = random_scene(seed, 3)
    _check(local_updates(sc, build_mesh(sc), {CurveKind.EEV}, 1e-7, receivers={0}), "EEV", 8)


@pytest.mark.parametrize("method", ["symbolic", "chains"])
def test_face_d1_updates_two_boxes(method):
    # face-plane D1: probes farther out than the evaluator's plane tolerance (1e-6 R),
    # inside which the face is ignored
    sc = _two_boxes()
    rows = local_updates(sc, build_mesh(sc), {CurveKind.D1}, 1e-5, method=method,
                         keep=lambda c: c.generators and c.generators[0][0] == "face")
    _check(rows, "D1", 10)


@pytest.mark.parametrize("seed", [11, 14])
def test_d2_updates_random_scenes(seed):
    from tests.surfaces.test_wedges import random_scene

    sc = random_scene(seed, 3)
    rows = local_updates(sc, build_mesh(sc), {CurveKind.EV, CurveKind.VE}, 1e-7, receivers={0})
    _check([r for r in rows if r[0] in (("EV",), ("VE",))], None, 100)


def _two_edge(c):
    return c.kind != CurveKind.D1 or sorted(g[0] for g in c.generators) in (["edge", "light-edge"], ["edge", "edge"])


@pytest.mark.parametrize("which", ["aligned-box", "two-boxes"])
def test_two_edge_d1_updates(which):
    # §4.2: an occluder edge coplanar with a light edge (the box's edges parallel to the
    # square light's) or with another occluder edge; the sliver model against brute force
    from tests.propagate.test_propagate import _scene

    sc = _scene(0.0) if which == "aligned-box" else _two_boxes()
    rows = local_updates(sc, build_mesh(sc), {CurveKind.D1}, 1e-5, keep=_two_edge)
    _check(rows, "D1", 8)


@pytest.mark.parametrize("tilt", [0.0, 0.3], ids=["aligned-box", "yawed-box"])
def test_single_box_zero_fallbacks_and_exact_shading(tilt):
    # one box over a floor grid (no EEE events): propagation with the cheap check alone
    # (EV, VE, face-plane D1 and, aligned, §4.2 edge / light-edge D1 updates, face planes
    # along the grid's edges) needs no fallback, every cell equals brute force at its
    # centroid, and shading matches the evaluator at every output corner to 1e-10
    from core.propagate import _Graph, _positions, propagate, shade
    from tests.propagate.test_propagate import _scene

    sc = _scene(tilt)
    mr = build_mesh(sc)
    ev = Evaluator(sc)
    pr = propagate(sc, mr, evaluator=ev, verify="check")
    st = pr.stats()[0]
    assert st["fallbacks"] == 0, st
    if tilt == 0.0:
        assert st["updates"].get("D1-4.2", 0) > 0, st
    sub = mr.subdivisions[0]
    g = _Graph(sc, 0, sub, mr.curves.for_mesh(0), 1e-6 * sc.scale)
    ids = sorted(pr.receivers[0].cells)
    pts = np.array([g.centroid[g.cells[c][0]] for c in ids])
    r = ev.evaluate(pts, np.tile([0.0, 0.0, 1.0], (len(ids), 1)), backprojection=True)
    assert all(pr.receivers[0].cells[c].topology() == bp.topology() for c, bp in zip(ids, r.backprojections))
    vals = shade(sc, pr, mr.subdivisions)[0]
    X = _positions(sc.meshes[0], sub)[sub.face_indices]
    E = ev.evaluate(X, np.tile([0.0, 0.0, 1.0], (len(X), 1))).bake_value
    assert np.max(np.abs(vals - E)) <= 1e-10 * np.max(E)


@pytest.mark.skipif(not hasattr(CurveKind, "HVE"), reason="no horizon-vertex curves in this mesh")
def test_hve_updates_random_scene():
    from tests.surfaces.test_wedges import random_scene

    sc = random_scene(14, 3)
    mr = build_mesh(sc)
    if not any(c.kind == CurveKind.HVE for m in mr.subdivisions for c in mr.curves.for_mesh(m)):
        pytest.skip("the pipeline casts no horizon-vertex curves")
    rows = local_updates(sc, mr, {CurveKind.HVE}, 1e-7, receivers={1, 3})
    _check(rows, "HVE", 4)


def test_hidden_ve_events_change_nothing():
    # peer scene 'coplanar': triangles in one plane above the ground; many VE curves of an
    # edge and a light vertex lie where another triangle covers that light vertex (seen
    # from the point), so crossing them changes nothing; brute force beside each edge
    import os
    import sys

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    path = os.path.join(root, "..", "shared", "peer-scenes", "olbrich-discontinuitymesh", "coplanar.obj")
    if not os.path.exists(path):
        pytest.skip("peer scenes not available")
    sys.path.insert(0, os.path.join(root, "tools"))
    from peer_scenes import load_obj

    sc, _ = load_obj(path)
    rows = local_updates(sc, build_mesh(sc), {CurveKind.VE}, 1e-7, limit=400)
    rows = [r for r in rows if r[0] == ("VE",)]
    assert len(rows) >= 300
    assert sum(r[1] == r[2] for r in rows) >= 100  # hidden events are common here
    bad = [r for r in rows if r[3] != r[2]]
    assert not bad, bad[:2]
