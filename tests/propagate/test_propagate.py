# SPDX-License-Identifier: GPL-3.0-or-later
"""Propagated backprojections (core/propagate.py) against independent oracles.

* Local port model (§2.2 generalised): hand-derived chains for an occluder corner poking
  into the light across a light edge, and the cycle edit it implies.
* Whole pipeline on small hand-built scenes: every cell's propagated backprojection must
  equal the evaluator's brute-force one (``verify='strict'`` judges every update against
  brute force and counts the rejected ones), and shading from the cycles must match the
  evaluator at interior points to 1e-10 relative.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.backprojection3d import CellBackprojection, FeatureTable, canonical
from core.d1_update import UpdateError, apply_chains, local_chains
from core.pipeline import build_mesh
from core.propagate import _Graph, _positions, propagate, shade
from core.scene import Light, Mesh, Scene
from core.visibility import Evaluator, Feature

L = [Feature("light", -1, -1, i) for i in range(4)]
A = Feature("occluder", 0, 0, 0)
B = Feature("occluder", 0, 0, 1)


def test_local_model_ev_notch_by_hand():
    # l along +x, light above (y > 0); occluder corner at P pointing down (cone 225..315 deg).
    arcs = [(math.radians(225), math.radians(315), A, B)]
    out_chains, out_loops = local_chains(arcs, L[0], -1.0, "EV")  # P outside the light
    assert out_loops == [] and out_chains == {(L[0], "-"): ((L[0],), (L[0], "+"))}
    in_chains, in_loops = local_chains(arcs, L[0], +1.0, "EV")  # P inside: notch l, a, b, l
    assert in_loops == [] and in_chains == {(L[0], "-"): ((L[0], A, B, L[0]), (L[0], "+"))}


def test_apply_chains_insert_and_remove_are_inverse():
    arcs = [(math.radians(225), math.radians(315), A, B)]
    out = local_chains(arcs, L[0], -1.0, "EV")
    inn = local_chains(arcs, L[0], +1.0, "EV")
    sq = [tuple(L)]
    ins = apply_chains(sq, out, inn, lambda *a: 0.0)
    assert canonical(ins) == canonical([(L[0], A, B, L[0], L[1], L[2], L[3])])
    back = apply_chains(ins, inn, out, lambda *a: 0.0)
    assert canonical(back) == canonical(sq)


def test_local_model_ve_corner_loop():
    # light corner opening upwards (rays at 20 and 160 deg) at P below an occluder edge l
    # (occluder above, y > 0): only the tip below l is visible -> a closed triangle
    # (light edge, edge l, light edge); with P above l the corner is wholly hidden.
    arcs = [(math.radians(20), math.radians(160), L[1], L[0])]
    ch, loops = local_chains(arcs, A, -1.0, "VE")
    assert ch == {} and len(loops) == 1 and set(loops[0]) == {L[0], L[1], A}
    ch2, loops2 = local_chains(arcs, A, +1.0, "VE")
    assert ch2 == {} and loops2 == []


def test_missing_chain_raises():
    arcs = [(math.radians(225), math.radians(315), A, B)]
    inn = local_chains(arcs, L[0], +1.0, "EV")
    out = local_chains(arcs, L[0], -1.0, "EV")
    with pytest.raises(UpdateError):
        apply_chains([tuple(L)], inn, out, lambda *a: 0.0)


def _grid(n, size, z=0.0):
    xs = np.linspace(-size, size, n + 1)
    V = np.array([(x, y, z) for y in xs for x in xs])
    faces = []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            faces.append([a, a + 1, a + n + 2, a + n + 1])
    return V, faces


def _box(c, h):
    c = np.asarray(c, float)
    h = np.asarray(h, float)
    V = np.array([[c[0] + sx * h[0], c[1] + sy * h[1], c[2] + sz * h[2]]
                  for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)])
    F = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    return V, F


def _scene(tilt=0.0):
    light = Light(np.array([[-0.4, -0.4, 3.0], [-0.4, 0.4, 3.0], [0.4, 0.4, 3.0], [0.4, -0.4, 3.0]]))
    Vf, Ff = _grid(4, 2.0)
    Vb, Fb = _box((0.15, 0.05, 1.2), (0.3, 0.2, 0.1))
    if tilt:
        c, s = math.cos(tilt), math.sin(tilt)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        Vb = (Vb - [0.15, 0.05, 1.2]) @ R.T + [0.15, 0.05, 1.2]
    return Scene(light, [Mesh.from_faces("Floor", Vf, Ff, occluder=False),
                         Mesh.from_faces("Box", Vb, Fb, receiver=False)])


@pytest.fixture(scope="module", params=[0.3, 0.0], ids=["yawed-box", "aligned-box"])
def built(request):
    sc = _scene(request.param)
    return sc, build_mesh(sc)


def _cell_points(sc, mr, mid, pr):
    g = _Graph(sc, mid, mr.subdivisions[mid], mr.curves.for_mesh(mid), 1e-6 * sc.scale)
    ids = sorted(pr.receivers[mid].cells)
    return ids, np.array([g.centroid[g.cells[c][0]] for c in ids]), g


@pytest.mark.parametrize("method", ["symbolic", "chains"])
def test_every_cell_matches_brute_force(built, method):
    sc, mr = built
    ev = Evaluator(sc)
    pr = propagate(sc, mr, method=method, evaluator=ev, verify="strict")
    st = pr.stats()[0]
    ids, pts, _ = _cell_points(sc, mr, 0, pr)
    nrm = np.tile([0.0, 0.0, 1.0], (len(ids), 1))
    r = ev.evaluate(pts, nrm, backprojection=True)
    for c, bp in zip(ids, r.backprojections):
        assert pr.receivers[0].cells[c].topology() == bp.topology(), c
    # the D2 updates themselves must all have been right on this scene
    assert st["rejected"].get("EV", 0) == 0 and st["rejected"].get("VE", 0) == 0, st
    assert st["updates"].get("EV", 0) + st["updates"].get("VE", 0) > 0, st


def test_irradiance_from_cycles_matches_evaluator(built):
    sc, mr = built
    ev = Evaluator(sc)
    pr = propagate(sc, mr, evaluator=ev, verify="full")
    sub = mr.subdivisions[0]
    g = _Graph(sc, 0, sub, mr.curves.for_mesh(0), 1e-6 * sc.scale)
    rng = np.random.default_rng(1)
    pts, bps = [], []
    for c, fs in g.cells.items():
        for f in fs[:3]:
            corners = g.pos[g.idx[g.off[f]:g.off[f + 1]]]
            w = rng.dirichlet(np.ones(len(corners)))
            pts.append(w @ corners)
            bps.append(pr.receivers[0].cells[c])
    pts = np.array(pts)
    nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    from core.backprojection3d import form_factors

    ours = form_factors(bps, pts, nrm, pr.table)
    ref = ev.evaluate(pts, nrm).form_factor
    assert np.max(np.abs(ours - ref)) <= 1e-10 * np.max(ref)
    # and at every corner through shade()
    vals = shade(sc, pr, mr.subdivisions)[0]
    X = _positions(sc.meshes[0], sub)[sub.face_indices]
    E = ev.evaluate(X, np.tile([0.0, 0.0, 1.0], (len(X), 1))).bake_value
    assert np.max(np.abs(vals - E)) <= 1e-10 * np.max(E)


def test_unoccluded_cell_closed_form():
    # square light (half side s, height h) seen from below its centre: each edge subtends
    # 2 atan(s/d) (d = sqrt(s^2 + h^2)) in a plane whose normal makes cos = s/d with the
    # receiver's: F = 4 * (1/(2 pi)) * (s/d) * 2 atan(s/d)
    sc = _scene()
    table = FeatureTable(sc, 1e-6 * sc.scale)
    bp = CellBackprojection([tuple(L)], table)
    h, s = 3.0, 0.4
    a = s / math.hypot(s, h)
    ref = 4 * (1 / (2 * math.pi)) * a * 2 * math.atan(a)
    got = bp.form_factor(np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]))[0]
    assert abs(got - ref) <= 1e-14


def test_bad_arguments():
    sc = _scene()
    mr = build_mesh(sc, kinds=("D0",))
    with pytest.raises(ValueError):
        propagate(sc, mr, method="nope")
    with pytest.raises(ValueError):
        propagate(sc, mr, verify="sometimes")


def _peer_scene(name):
    """The peer model ``name`` (tools/peer_scenes.load_obj), or skip when the shared peer
    scenes are not beside the checkout."""
    import os
    import sys

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    path = os.path.join(root, "..", "shared", "peer-scenes", "olbrich-discontinuitymesh", name + ".obj")
    if not os.path.exists(path):
        pytest.skip("peer scenes not available")
    sys.path.insert(0, os.path.join(root, "tools"))
    from peer_scenes import load_obj

    return load_obj(path)[0]


def test_face_wholly_beyond_the_point_changes_nothing():
    """A face-plane D1 update where the face has no part between x* and the light (the
    peer model ``temple``: five updates across coplanar faces of its roof): the face,
    seen edge-on from x*, hides nothing on either side, so the cycles stay as they are
    (core.d1_update._update_face); they used to raise and fall back. Every cell of temple
    then equals the evaluator's brute force (verify='full': zero fallbacks)."""
    import core.d1_update as D

    beyond = []
    clip = D._clip_face

    def spy(*a):
        r = clip(*a)
        beyond.append(r is None)
        return r

    sc = _peer_scene("temple")
    D._clip_face = spy
    try:
        pr = propagate(sc, build_mesh(sc), evaluator=Evaluator(sc), verify="full")
    finally:
        D._clip_face = clip
    assert sum(beyond) >= 5  # the case occurs
    assert {m: rp.stats["fallbacks"] for m, rp in pr.receivers.items()} == {m: 0 for m in pr.receivers}


def _wall_scene():
    """A floor under a wall of two stacked quads in the plane x = 0.1, which cuts the light:
    the wall's vertical edges are each two collinear edges (one per quad), consecutive in
    the floor's backprojections, and its faces' planes are D1 planes."""
    light = Light(np.array([[-0.4, -0.4, 3.0], [-0.4, 0.4, 3.0], [0.4, 0.4, 3.0], [0.4, -0.4, 3.0]]))
    Vf, Ff = _grid(4, 2.0)
    V = np.array([[0.1, -0.5, 0.0], [0.1, 0.5, 0.0], [0.1, 0.5, 0.6], [0.1, -0.5, 0.6], [0.1, 0.5, 1.2],
                  [0.1, -0.5, 1.2]])
    return Scene(light, [Mesh.from_faces("Floor", Vf, Ff, occluder=False),
                         Mesh.from_faces("Wall", V, [[0, 1, 2, 3], [3, 2, 4, 5]])])


def test_collinear_edges_of_two_faces_are_consistent():
    """core.backprojection3d.consistent takes the vertex between consecutive collinear
    occluder edges (two faces' edges on one line, whose lines' crossing is undefined) from
    the shared vertex, as the shading does: the evaluator's own backprojection at every
    cell's centroid is consistent there (it was rejected, and 16 correct EV updates with
    it), and propagation has no fallback against the evaluator (verify='full')."""
    from core.backprojection3d import consistent

    sc = _wall_scene()
    result = build_mesh(sc)
    ev = Evaluator(sc)
    table = FeatureTable(sc, ev.tol)
    sub = result.subdivisions[0]
    g = _Graph(sc, 0, sub, result.curves.for_mesh(0), 1e-6 * sc.scale)
    pts = np.array([g.centroid[fs[0]] for fs in g.cells.values()])
    nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    bps = ev.evaluate(pts, nrm, backprojection=True).backprojections
    collinear = 0
    for x, bp in zip(pts, bps):
        cycles = bp.topology()
        for cyc in cycles:
            for f0, f1 in zip(cyc, cyc[1:] + cyc[:1]):
                collinear += f0.kind == f1.kind == "occluder" and f0.mesh == f1.mesh == 1 and f0.face != f1.face
        assert consistent(cycles, table, x, np.array([0.0, 0.0, 1.0]), 1e-9 * sc.scale), cycles
    assert collinear > 0  # the case occurs
    pr = propagate(sc, result, evaluator=ev, verify="full")
    assert {m: rp.stats["fallbacks"] for m, rp in pr.receivers.items()} == {m: 0 for m in pr.receivers}


def test_ev_event_of_a_vertex_inside_the_occluders_projection_changes_nothing():
    """An EV update whose vertex is not on the silhouette seen from x* (its faces' projections
    cover the whole circle around it: an interior vertex of a sheet that hides the whole
    light) leaves the cycles as they are: the event lies where the light is hidden anyway
    (man's floor: 29 such updates raised and fell back)."""
    from core import propagate as P

    light = Light(np.array([[-0.4, -0.4, 3.0], [-0.4, 0.4, 3.0], [0.4, 0.4, 3.0], [0.4, -0.4, 3.0]]))
    Vf, Ff = _grid(2, 2.0)
    Vs, Fs = _grid(2, 1.5, z=1.0)  # a 2 x 2 sheet hiding the light from below its centre
    sc = Scene(light, [Mesh.from_faces("Floor", Vf, Ff, occluder=False),
                       Mesh.from_faces("Sheet", Vs, Fs, receiver=False)])
    centre = int(np.argmin(np.linalg.norm(Vs - [0.0, 0.0, 1.0], axis=1)))
    ev = Evaluator(sc)
    table = FeatureTable(sc, ev.tol)
    geo = P._Geo(sc, table)
    xs, xb, n = np.array([0.0, 0.0, 0.0]), np.array([0.01, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    before = ev.evaluate(xs[None], n[None], backprojection=True).backprojections[0].topology()
    after = ev.evaluate(xb[None], n[None], backprojection=True).backprojections[0].topology()
    assert before == after == ()  # the umbra
    ctx = P._Ctx(geo, table, xs, xb, n, 1e-9 * sc.scale, 1e-9 * sc.scale)
    with pytest.raises(UpdateError, match="silhouette"):
        P._cone_at_vertex(geo, 1, centre, xs, 0.0, ctx.tol)
    assert P.update_ev([], ctx, 0, 1, centre) == []


@pytest.mark.parametrize("name", ["contact-shadow", "penetrating-cube"])
def test_side_of_an_event_beside_a_cube_standing_on_the_floor(name):
    """A VE curve from a cube's vertical edge standing on the floor ends at the cube's
    corner; the floor face on its far side reaches round that end, and at the face's
    centroid the edge is seen otherwise than just across the curve: the update took the
    wrong side and raised. It now retries with cell b's side taken just across the shared
    edge (core.propagate._side_probe): every cell of these peer models equals the
    evaluator's brute force (verify='full')."""
    sc = _peer_scene(name)
    pr = propagate(sc, build_mesh(sc), evaluator=Evaluator(sc), verify="full")
    assert {m: rp.stats["fallbacks"] for m, rp in pr.receivers.items()} == {m: 0 for m in pr.receivers}


def _corner_values(sc, mr, pr, ev):
    """(ours, brute force) bake values at every output corner of every receiver."""
    vals = shade(sc, pr, mr.subdivisions)
    out = {}
    for mid, sub in mr.subdivisions.items():
        mesh = sc.meshes[mid]
        X = _positions(mesh, sub)[sub.face_indices]
        N = mesh.face_normals()[sub.face_origin[sub.corner_face()]]
        out[mid] = (vals[mid][:, 0], ev.evaluate(X, N).bake_value[:, 0])
    return out


def test_ve_curve_clipped_at_the_light_plane_ends_on_the_light_plane_curve():
    """A tilted light whose plane cuts an occluder: the wedge finder clips the occluder's
    edges one tolerance in front of the plane, and a grazing edge put the VE curves' ends
    up to 4 tolerances short of the light-plane curve on the floor ('cube-light'). The
    umbra and the lit region then joined round the gaps into one cell, and shading from
    it was off by half the brightest value. Now the ends lie on the light-plane curve,
    every cell equals the evaluator's brute force, and so does every corner's value."""
    from core.curves import CurveKind
    from core.shading import _dist_to_segments

    light = Light(np.array([[-0.10182, 3.536693, -0.047727], [-0.087552, 3.990167, -0.221905],
                            [0.107956, 3.70984, -0.257738]]))
    floor = Mesh.from_faces("Floor", np.array([[-4.521314, 0.0, 1.889633], [3.932982, 0.0, 3.510615],
                                               [1.109646, 0.0, -4.62151]]), [[1, 2, 0]], occluder=False)
    tri = Mesh.from_faces("Tri", np.array([[0.929093, 1.0, -0.318328], [-0.796666, 1.0, -0.465822],
                                           [-0.06152, 1.0, 1.102477]]), [[1, 2, 0]], receiver=False)
    sc = Scene(light, [floor, tri])
    h = tri.vertices @ light.normal - light.offset
    assert h.min() < 0 < h.max()  # the light's plane cuts the occluder
    mr = build_mesh(sc)
    cs = mr.curves.for_mesh(0)
    lp = [c for c in cs if c.kind == CurveKind.D1 and c.generators == (("light-plane",),)]
    assert len(lp) == 1
    A, B = lp[0].points[:-1], lp[0].points[1:]
    crossing = 0
    for c in cs:
        if c.kind != CurveKind.VE:
            continue
        _, m, a, b = c.generators[1]
        ha, hb = (float(sc.meshes[m].vertices[i] @ light.normal - light.offset) for i in (a, b))
        if ha * hb < 0:
            crossing += 1
            assert np.min(_dist_to_segments(c.points[[0, -1]], A, B)) <= 1e-9 * sc.scale
    assert crossing >= 4
    ev = Evaluator(sc)
    pr = propagate(sc, mr, evaluator=ev, verify="full")
    assert {m: rp.stats["fallbacks"] for m, rp in pr.receivers.items()} == {m: 0 for m in pr.receivers}
    ours, ref = _corner_values(sc, mr, pr, ev)[0]
    assert np.max(np.abs(ours - ref)) <= 1e-10 * np.max(ref)


def test_vertex_touched_by_another_face_is_marked_for_the_evaluator():
    """A triangular sheet standing on one corner on the floor and leaning over it: at the
    floor vertex under that corner (where the corner's curves meet) the evaluator ignores
    the sheet, whose plane passes through the point ("a face through x never shadows
    x"), while the cell under the sheet is wholly shadowed by it up to that vertex. No D0
    curve marks a point contact; the vertex is one shade() takes from the evaluator, and
    every corner's value equals the evaluator's."""
    light = Light(np.array([[-0.4, -0.4, 3.0], [-0.4, 0.4, 3.0], [0.4, 0.4, 3.0], [0.4, -0.4, 3.0]]))
    Vf, Ff = _grid(2, 2.0)
    apex = np.array([0.35, 0.1, 0.0])
    sheet = Mesh.from_faces("Sheet", np.array([apex, [-0.25, -0.4, 1.2], [-0.25, 0.6, 1.2]]), [[0, 1, 2]],
                            receiver=False)
    sc = Scene(light, [Mesh.from_faces("Floor", Vf, Ff, occluder=False), sheet])
    mr = build_mesh(sc)
    ev = Evaluator(sc)
    pr = propagate(sc, mr, evaluator=ev, verify="full")
    pos = _positions(sc.meshes[0], mr.subdivisions[0])
    v = int(np.argmin(np.linalg.norm(pos - apex, axis=1)))
    assert np.linalg.norm(pos[v] - apex) <= 1e-9  # the corner's curves meet there
    under = apex + [-1e-4, 0.0, 0.0]  # just under the sheet: its limit there is 0
    assert ev.evaluate(under[None], np.array([[0.0, 0.0, 1.0]])).form_factor[0] == 0.0
    assert ev.evaluate(apex[None], np.array([[0.0, 0.0, 1.0]])).form_factor[0] > 0.0
    assert v in pr.receivers[0].d0_vertices
    ours, ref = _corner_values(sc, mr, pr, ev)[0]
    assert np.max(np.abs(ours - ref)) <= 1e-10 * np.max(ref)


@pytest.mark.parametrize("name", ["contact-shadow-d0-coincident", "pile-of-boxes"])
def test_corners_touched_by_other_faces_in_peer_models(name):
    """The same on peer models: a cube's lifted corner, whose inverted bottom face sees the
    light there through the side faces at that corner (0.45 of the brightest value off),
    and a box corner resting against another box (0.29 off)."""
    sc = _peer_scene(name)
    mr = build_mesh(sc)
    ev = Evaluator(sc)
    pr = propagate(sc, mr, evaluator=ev, verify="full")
    for mid, (ours, ref) in _corner_values(sc, mr, pr, ev).items():
        assert np.max(np.abs(ours - ref)) <= 1e-10 * np.max(ref), sc.meshes[mid].name
