# SPDX-License-Identifier: GPL-3.0-or-later
"""The vectorised ``grouped_form_factors`` (core/backprojection3d.py) against two oracles.

* The per-helper reference ``_grouped_form_factors_reference`` (the implementation it
  replaced: generator lines from :meth:`FeatureTable.lines`, vertices from
  :func:`polygon_points` / :func:`implied_vertices`, sides from
  :meth:`FeatureTable.visible_sides`, :func:`_beyond_segment`): the same values to rounding
  and the same per-point validity, at every output corner of propagated scenes (each with
  its own cell's cycles, and with a wrong cell's cycles, where the cycles do not hold: the
  validity test and the vertex-replacement rule then do real work).
* The brute-force evaluator (Ghali & Stewart 1996, §1: the backprojection at a point, and
  Lambert's integral over the visible part of the light): at random points and at corners,
  the evaluator's own backprojection there, shaded from its cycles alone, gives the
  evaluator's form factor.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.backprojection3d import CellBackprojection, FeatureTable, _grouped_form_factors_reference, \
    cycle_arrays, grouped_form_factors, implied_vertices
from core.pipeline import build_mesh
from core.propagate import _positions, propagate
from core.scene import Light, Mesh, Scene
from core.visibility import Evaluator

from tests.propagate.test_propagate import _box, _grid, _scene

# rounding: the two formulations round differently (light-frame coordinates, another
# order of the terms in each point's sum); observed <= ~1e-14 of the receiver's largest F
RTOL = 5e-14


def _pentagon_scene():
    """A tilted pentagonal light (5 light edges, none axis-aligned) over a floor, a yawed box,
    a tetrahedron-like wedge and a pole through the light plane (pierce lines); every
    mesh receives (vertical faces: the horizon cuts the light)."""
    ang = np.linspace(0.0, 2 * math.pi, 6)[:-1] + 0.2
    ring = np.stack([0.5 * np.cos(ang), 0.5 * np.sin(ang), np.zeros(5)], axis=1)[::-1]  # CW from above
    c, s = math.cos(0.25), math.sin(0.25)
    R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    light = Light(ring @ R.T + [0.1, -0.2, 3.0])
    Vf, Ff = _grid(5, 2.0)
    Vb, Fb = _box((0.2, 0.1, 1.0), (0.3, 0.2, 0.25))
    c, s = math.cos(0.5), math.sin(0.5)
    Vb = (Vb - [0.2, 0.1, 1.0]) @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + [0.2, 0.1, 1.0]
    Vw = np.array([[-0.6, -0.5, 1.6], [-0.1, -0.6, 1.7], [-0.3, -0.1, 1.5], [-0.35, -0.4, 2.1]])
    Fw = [[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]]
    Vp, Fp = _box((0.35, -0.1, 2.9), (0.06, 0.05, 0.5))
    return Scene(light, [Mesh.from_faces("Floor", Vf, Ff), Mesh.from_faces("Box", Vb, Fb),
                         Mesh.from_faces("Wedge", Vw, Fw), Mesh.from_faces("Pole", Vp, Fp)])


def _make(name):
    if name == "yawed-box":
        return _scene(0.3)
    if name == "aligned-box":  # degenerate: box edges parallel to the light's, D1 coplanarities
        return _scene(0.0)
    if name == "two-boxes":
        from tests.propagate.test_updates import _two_boxes

        return _two_boxes()
    if name == "pentagon":
        return _pentagon_scene()
    from tests.surfaces.test_wedges import random_scene

    return random_scene(int(name[6:]), 3)


@pytest.fixture(scope="module", params=["yawed-box", "aligned-box", "two-boxes", "pentagon", "random11",
                                        "random13"])
def built(request):
    sc = _make(request.param)
    mr = build_mesh(sc)
    ev = Evaluator(sc)
    pr = propagate(sc, mr, evaluator=ev, verify="check")
    recs = []
    for mid, sub in mr.subdivisions.items():
        rp = pr.receivers[mid]
        X = _positions(sc.meshes[mid], sub)[np.asarray(sub.face_indices)]
        cell = np.asarray(sub.face_cell)[sub.corner_face()]
        uc, inv = np.unique(cell, return_inverse=True)
        objs = [rp.cells.get(int(c)) for c in uc]
        Nc = np.array([rp.cell_normal[int(c)] for c in uc]).reshape(-1, 3)[inv]
        recs.append((mid, X, objs, inv, Nc))
    return sc, ev, pr, recs, request.param


def _crossing_condition(objs, group, X, Nrm, table):
    """(N,) the smallest ``|l_j x l_j+1|`` over the point's crossings (consecutive generator
    lines, unit normals and light-frame offsets, whose vertex is not known symbolically:
    not a shared occluder vertex nor a light vertex); inf without crossings. Near 0 the
    two lines nearly coincide: ``x`` (nearly) in a plane holding both generators, e.g. an
    occluder edge and the plane of a face through it (a face-plane D1 surface). The
    crossing's rounding error grows like 1 / that value: any two formulations may disagree
    on it, on the value and (below ~1e-7) on the validity."""
    out = np.full(len(X), np.inf)
    for g, bp in enumerate(objs):
        pts = np.nonzero(group == g)[0]
        if bp is None or not bp.cycles or not len(pts):
            continue
        fid, nxt, _ = cycle_arrays(bp.cycles, table)
        crossing = implied_vertices(table, fid, nxt)[0] == 0
        if not np.any(crossing):
            continue
        S = len(fid)
        Ls = table.lines(np.tile(fid, len(pts)), np.repeat(X[pts], S, axis=0), np.repeat(Nrm[pts], S, axis=0))
        Ls = Ls / np.maximum(np.linalg.norm(Ls[:, :2], axis=1), 1e-300)[:, None]
        Ls = Ls.reshape(len(pts), S, 3)
        H = np.linalg.norm(np.cross(Ls, Ls[:, nxt]), axis=2)
        out[pts] = np.min(np.where(crossing[None, :], H, np.inf), axis=1)
    return out


def _compare(objs, group, X, Nrm, table, eps, hmin):
    """Values and validity of the vectorised path against the reference's; returns the
    values, the validity and the degenerate points. Both round differently: the bound on a
    value grows where a crossing is ill-conditioned (:func:`_crossing_condition` ``c``:
    ``RTOL + 1e-15 / c`` of the largest value), and the validity may differ where
    ``c < 1e-6`` (the callers check that these are few, at most 10 %: corners on
    face-plane D1 curves). Values at invalid points (the cycles do not hold there) are not
    compared: the caller discards them, and they can be rounding noise in both (a vertex
    far outside the light, left by the one-step replacement when two consecutive vertices
    are out, then Lambert's terms of edges ~1e15 long). Nor are values at points within
    ``hmin`` of the light plane (or behind it): nothing is defined in the plane, both
    divide by rounding noise there, and the caller sets F = 0 (``shade``, like the
    evaluator)."""
    F0, v0 = _grouped_form_factors_reference(objs, group, X, Nrm, table, check_eps=eps)
    F1, v1 = grouped_form_factors(objs, group, X, Nrm, table, check_eps=eps)
    F2 = grouped_form_factors(objs, group, X, Nrm, table)
    assert F1.shape == F0.shape and v1.dtype == bool and v1.shape == v0.shape
    assert np.array_equal(F2, F1)  # the check changes nothing in the values
    assert np.all(np.isfinite(F1))
    if not len(F0):
        return F1, v1, np.zeros(0, dtype=bool)
    cond = _crossing_condition(objs, group, X, Nrm, table)
    deg = cond < 1e-6
    bad = np.nonzero((v0 != v1) & ~deg)[0]
    assert not len(bad), (len(bad), bad[:5])
    live = (X - table.o) @ table.nL > hmin
    scale = max(float(np.max(np.abs(F0[live]), initial=0.0)), 1e-300)
    with np.errstate(divide="ignore"):
        err = np.where(live & v0 & v1, np.abs(F1 - F0), 0.0) / (scale * (1.0 + 1e-15 / cond / RTOL))
    assert np.max(err, initial=0.0) <= RTOL
    return F1, v1, deg


def test_every_corner_matches_reference(built):
    sc, ev, pr, recs, name = built
    eps = 1e-9 * sc.scale
    lit = ndeg = total = 0
    kinds = set()
    for _mid, X, objs, inv, Nc in recs:
        kinds |= {int(pr.table.kind[pr.table.index[f]]) for bp in objs if bp is not None for c in bp.cycles for f in c}
        F, valid, deg = _compare(objs, inv, X, Nc, pr.table, eps, ev.tol)
        lit += int(np.sum(F > 0))
        ndeg += int(np.sum(deg))
        total += len(F)
    assert lit > 0 and ndeg <= 0.1 * total, (lit, ndeg, total)
    # light edges, occluder edges, and in the pentagon scene the horizon and pierce lines
    assert kinds >= ({0, 1, 2, 3} if name == "pentagon" else {0, 1}), kinds


def test_wrong_cells_match_reference(built):
    """Each corner shaded with another (random) cell's cycles: mostly not valid there
    (edges against their sides, vertices outside the light, edges past their segments);
    values and validity must still be the reference's, point by point. Also points near and
    beyond the light plane."""
    sc, ev, pr, recs, _ = built
    eps = 1e-9 * sc.scale
    rng = np.random.default_rng(7)
    invalid = total = ndeg = 0
    t = pr.table
    for _mid, X, objs, inv, Nc in recs:
        if len(objs) < 2:
            continue
        wrong = (inv + rng.integers(1, len(objs), size=len(inv))) % len(objs)
        _, valid, deg = _compare(objs, wrong, X, Nc, t, eps, ev.tol)
        invalid += int(np.sum(~valid))
        total += len(valid)
        ndeg += int(np.sum(deg))
        # just below the light plane (h = 1e-3 of the scene: projections far out) and
        # beyond it (h < 0: the projections flip); in the plane itself (h = 0, up to
        # rounding) nothing is defined and the caller sets F = 0
        h = (X - t.o) @ t.nL
        for target in (1e-3 * sc.scale, -0.5 * h):
            _compare(objs, wrong, X - (h - target)[:, None] * t.nL[None, :], Nc, t, eps, ev.tol)
    if total:
        assert invalid > 0.05 * total and ndeg <= 0.1 * total, (invalid, ndeg, total)


def test_evaluator_backprojections_shaded_from_cycles(built):
    """Lambert's integral over the polygon implied by the evaluator's own backprojection
    (its cycles only) at random interior points and at corners equals the evaluator's F."""
    sc, ev, pr, recs, _ = built
    table = pr.table
    rng = np.random.default_rng(3)
    for mid, X, objs, inv, Nc in recs:
        mesh = sc.meshes[mid]
        fn = mesh.face_normals()
        faces = rng.integers(0, mesh.face_count, size=300)
        inner = np.array([rng.dirichlet(np.ones(len(mesh.face(f)))) @ mesh.face_points(f) for f in faces])
        corners = rng.choice(len(X), size=min(len(X), 300), replace=False)
        pts = np.concatenate([inner, X[corners]])
        nrm = np.concatenate([fn[faces], Nc[corners]])
        r = ev.evaluate(pts, nrm, backprojection=True)
        cycles = [tuple(tuple(e.feature for e in lp) for lp in bp.loops) for bp in r.backprojections]
        keys = {}
        grp = np.array([keys.setdefault(c, len(keys)) for c in cycles])
        objs2 = [CellBackprojection(c, table) for c in keys]
        F, valid = grouped_form_factors(objs2, grp, pts, nrm, table, check_eps=1e-9 * sc.scale)
        ref = r.form_factor
        scale = max(float(np.max(ref)), 1e-300)
        assert np.mean(valid) > 0.9
        # in the light plane: F = 0 by the caller; degenerate points: the vertex is noise
        live = valid & ((pts - table.o) @ table.nL > ev.tol) & (_crossing_condition(objs2, grp, pts, nrm, table) > 1e-6)
        assert np.max(np.abs(F - ref)[live]) <= 1e-12 * scale
        _compare(objs2, grp, pts, nrm, table, 1e-9 * sc.scale, ev.tol)


def test_empty_and_unlit_groups():
    sc = _scene(0.3)
    table = FeatureTable(sc, 1e-6 * sc.scale)
    from core.visibility import Feature

    L = tuple(Feature("light", -1, -1, i) for i in range(4))
    full = CellBackprojection([L], table)
    dark = CellBackprojection([], table)
    X = np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.0], [1.0, 1.0, 0.0], [0.5, 0.0, 0.0]])
    N = np.tile([0.0, 0.0, 1.0], (4, 1))
    for objs, grp in (([None], [0, 0, 0, 0]), ([dark], [0, 0, 0, 0]), ([full, None, dark], [0, 1, 2, 0]),
                      ([dark, full], [1, 0, 1, 0])):
        grp = np.array(grp)
        F, valid, _ = _compare(objs, grp, X, N, table, 1e-9, 1e-6)
        lit = np.array([objs[g] is full for g in grp])
        assert np.all(F[~lit] == 0.0) and np.all(F[lit] > 0) and np.all(valid)
    F, valid = grouped_form_factors([full], np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 3)), table,
                                    check_eps=1e-9)
    assert F.shape == (0,) and valid.shape == (0,)
    assert grouped_form_factors([], np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 3)), table).shape == (0,)


def test_blocks_change_nothing(built, monkeypatch):
    """Many points go in blocks of (point, slot) pairs (memory bound): with tiny blocks the
    values and the validity are those of one pass."""
    import core.backprojection3d as b3

    sc, _, pr, recs, _ = built
    eps = 1e-9 * sc.scale
    mid, X, objs, inv, Nc = max(recs, key=lambda r: len(r[1]))
    F0, v0 = grouped_form_factors(objs, inv, X, Nc, pr.table, check_eps=eps)
    monkeypatch.setattr(b3, "_GFF_SPLIT", 10)
    monkeypatch.setattr(b3, "_GFF_BLOCK", 97)
    F1, v1 = grouped_form_factors(objs, inv, X, Nc, pr.table, check_eps=eps)
    F2 = grouped_form_factors(objs, inv, X, Nc, pr.table)
    assert np.array_equal(v0, v1) and np.array_equal(F1, F2)
    assert np.max(np.abs(F1 - F0)) <= 1e-15 * max(float(np.max(np.abs(F0))), 1e-300)
