"""Cell completeness oracle (shared by tests/pipeline and benchmarks/mesh_quality).

A cell of the discontinuity mesh has one backprojection (paper §1). For every output face
we sample interior points and compare the exact evaluator's backprojection topology
(core/visibility.py: the feature tags of the visible region's boundary). A face whose
samples disagree is a *mixed cell*. Each mixed cell is then explained or not:

* the topology change between two samples is located by bisection to ~1e-10 R;
* (only with ``eee=True``) it is *explained by EEE* when three edges among the features of
  the two topologies (light edges or occluder edges) admit a line through the change point
  meeting all three (kept for meshes made without the EEE curves of
  ``core/surfaces/eee.py``);
* (only with ``horizon=True``; the key test runs with ``False`` since the HVE curves of
  ``core/surfaces/horizon.py`` exist) it is a *horizon event* when the receiver's own
  horizon (its plane cutting the light) is one of the features that change (kept for
  comparing meshes made without HVE curves);
* it is an *evaluator band* when the change lies within the evaluator's plane tolerance
  (``Evaluator.tol``) of the plane of an occluder face touching every changed edge, and the
  mesh has a D1 curve of that plane right there: the evaluator ignores a face whose plane
  passes within ``tol`` of ``x`` (the own-face rule), so at a face-plane D1 surface the
  topology changes ``tol`` away from the exact plane, where the mesh has its curve;
* it is a *contact zone* when the change lies within ten coplanarity tolerances
  (``core.surfaces.d1.coplanarity_tolerance``) of one of the occluder edges involved:
  there the generator touches the receiver or lies on it (self-shadowing), every wedge of that edge
  passes through the point, and casting deliberately stays a tolerance clear of
  generators (``core/cast_wedge.py``), so cells of that size are not resolved;
* it is *snapping* when the change lies within the endpoint snapping distance (four
  coplanarity tolerances, ``core.pipeline.snap_endpoints``) of a curve of the mesh on that
  receiver: the discontinuity is in the mesh, moved by at most the stated snap distance
  (or the sample fell between the exact curve and the cell's float boundary);
* it is a *sliver edge* when one of the changed features is an occluder edge shorter than
  the snapping distance (a corner split into two vertices): a known limitation, counted;
* it is an *evaluator defect* when one of the two backprojections is not a valid boundary
  (an empty topology while F > 0, or a loop that does not close): the oracle cannot judge
  there, and the count is reported (tests/core covers the evaluator's own invariants);
* otherwise the cell is a missing discontinuity: the test fails.

The evaluator knows nothing about curves, so this is independent of the mesher.
"""

from __future__ import annotations

import itertools

import numpy as np

from core.surfaces.d1 import coplanarity_tolerance
from core.visibility import Evaluator


def face_normal(pts):
    n = np.zeros(3)
    for i in range(len(pts)):
        n += np.cross(pts[i], pts[(i + 1) % len(pts)])
    return n / np.linalg.norm(n)


def _edge_of(scene, feat):
    """World segment (2, 3) of a feature, or None (horizon, pierce lines, diagonals)."""
    if feat.kind == "light":
        v = scene.light.vertices
        return np.array([v[feat.edge], v[(feat.edge + 1) % len(v)]])
    if feat.kind == "occluder" and feat.edge >= 0:
        pts = scene.meshes[feat.mesh].face_points(feat.face)
        if feat.edge < len(pts):
            return np.array([pts[feat.edge], pts[(feat.edge + 1) % len(pts)]])
    return None


def eee_explains(scene, x, feats, tol):
    """Is there a line through x meeting three of the given edges (within the segments)?"""
    segs = [s for s in (_edge_of(scene, f) for f in sorted(feats)) if s is not None]

    def share(P, Q):
        return min(np.linalg.norm(p - q) for p in P for q in Q) <= tol

    for a, b, c in itertools.combinations(range(len(segs)), 3):
        A, B, C = segs[a], segs[b], segs[c]
        # Three edges of which two meet at a vertex give a line through that vertex: a VE/EV
        # event, not EEE (and the construction below would depend on the order).
        if share(A, B) or share(A, C) or share(B, C):
            continue
        # The line through x meeting lines A and B: intersection of planes (x, A), (x, B).
        n1 = np.cross(A[1] - A[0], A[0] - x)
        n2 = np.cross(B[1] - B[0], B[0] - x)
        d = np.cross(n1, n2)
        if np.linalg.norm(d) < 1e-14:
            continue
        d /= np.linalg.norm(d)
        ok = True
        for S in (A, B, C):
            # Closest approach of segment S to the line (x, d): minimise |(w + s u) x d|.
            u = S[1] - S[0]
            w = S[0] - x
            wd, ud = np.cross(w, d), np.cross(u, d)
            if ud @ ud < 1e-20:
                ok = False  # S parallel to the line
                break
            s_ = float(np.clip(-(wd @ ud) / (ud @ ud), 0.0, 1.0))
            if np.linalg.norm(wd + s_ * ud) > tol:
                ok = False
                break
        if ok:
            return True
    return False


def horizon_ve_explains(scene, x, normal, feats, tol):
    """Is x on a VE surface of a *horizon vertex*: a point H where the receiver's tangent
    plane crosses the light's boundary (a vertex of the clipped light), with an occluder
    edge among ``feats`` meeting the line through x and H?"""
    v = scene.light.vertices
    s = (v - x) @ normal
    if np.min(np.abs(s)) <= tol:
        return True  # the tangent plane passes through a light vertex (non-planar face)
    hs = []
    for i in range(len(v)):
        j = (i + 1) % len(v)
        if (s[i] > 0) != (s[j] > 0):
            t = s[i] / (s[i] - s[j])
            hs.append(v[i] + t * (v[j] - v[i]))
    for H in hs:
        d = H - x
        d /= np.linalg.norm(d)
        for f in feats:
            S = _edge_of(scene, f)
            if S is None or f.kind != "occluder":
                continue
            u, w = S[1] - S[0], S[0] - x
            wd, ud = np.cross(w, d), np.cross(u, d)
            if ud @ ud < 1e-20:
                continue
            s_ = float(np.clip(-(wd @ ud) / (ud @ ud), 0.0, 1.0))
            if np.linalg.norm(wd + s_ * ud) <= tol:
                return True
    return False


def band_explains(scene, ev, curves, x, changed):
    """Is ``x`` in the evaluator's tolerance band of a face plane touching every changed
    edge, with a D1 curve of the mesh within a few band widths (module docstring)?"""
    segs = [_edge_of(scene, f) for f in changed if f.kind == "occluder"]
    if not segs or any(s is None for s in segs) or len(segs) != len(changed):
        return False
    pts = np.concatenate(segs)
    band = 2.0 * ev.tol
    found = False
    for mid in {f.mesh for f in changed}:
        mesh = scene.meshes[mid]
        N = mesh.face_normals()
        P0 = mesh.vertices[mesh.face_indices[mesh.face_offsets[:-1]]]
        off = np.einsum("ij,ij->i", N, P0)
        near = np.abs(N @ x - off) <= band
        for f in np.flatnonzero(near).tolist():
            # every changed edge touches the face: it lies in the plane, or starts at one of
            # the face's vertices (the silhouette at that vertex switches edges as the face
            # turns edge-on)
            fp = mesh.face_points(f)
            if all(np.min(np.linalg.norm(fp[:, None, :] - S[None, :, :], axis=2)) <= band for S in segs):
                found = True
                break
        if found:
            break
    if not found:
        return False
    for c in curves:
        if c.kind != 1:  # D1
            continue
        for a, b in zip(c.points[:-1], c.points[1:]):
            u = b - a
            t = float(np.clip((x - a) @ u / max(u @ u, 1e-300), 0.0, 1.0))
            if np.linalg.norm(a + t * u - x) <= 100.0 * ev.tol:
                return True
    return False


def _seg_dist(x, a, b):
    u = b - a
    t = float(np.clip((x - a) @ u / max(float(u @ u), 1e-300), 0.0, 1.0))
    return float(np.linalg.norm(a + t * u - x))


def contact_explains(scene, x, feats, tol):
    """Is ``x`` within ``10 tol`` of one of the occluder edges ``feats`` (a generator
    touching the receiver, or lying on it: a self-shadowing surface)?"""
    for f in feats:
        S = _edge_of(scene, f)
        if S is not None and f.kind == "occluder" and _seg_dist(x, S[0], S[1]) <= 10.0 * tol:
            return True
    return False


def near_occluder_edge(scene, x, dist, meshes=None) -> bool:
    """Is ``x`` within ``dist`` of an edge of an occluder (of ``meshes``, default all)?"""
    from core.surfaces.edges import edge_table

    for mid, mesh in scene.occluders():
        if (meshes is not None and mid not in meshes) or not mesh.face_count:
            continue
        t = edge_table(mesh, mid)
        u = t.q - t.p
        w = np.clip(np.einsum("ij,ij->i", x - t.p, u) / np.maximum(np.einsum("ij,ij->i", u, u), 1e-300), 0, 1)
        if np.min(np.linalg.norm(t.p + w[:, None] * u - x, axis=1)) <= dist:
            return True
    return False


def self_contact_explains(scene, mid, x, tol):
    """Is ``x`` within ``10 tol`` of an edge of its own (occluding) receiver mesh: the
    generators of self-shadowing lie on the receiver, and casting stays ``tol`` clear?"""
    return near_occluder_edge(scene, x, 10.0 * tol, meshes=(mid,))


def on_curve(curves, mid, x, eps):
    """Is ``x`` within ``eps`` of a curve of receiver ``mid`` (the cell's own boundary)?"""
    for c in curves:
        if c.receiver[0] != mid:
            continue
        for a, b in zip(c.points[:-1], c.points[1:]):
            if _seg_dist(x, a, b) <= eps:
                return True
    return False


def _topo(ev, pts, normal):
    """Topologies at the points; loops of fewer than three features are dropped: they bound
    no area (a region of the light plane bounded by straight edges needs three), and appear
    where the projections of two occluders' edges coincide (a leg under a table top)."""
    e = ev.evaluate(np.atleast_2d(pts), np.repeat(normal[None], len(np.atleast_2d(pts)), axis=0),
                    backprojection=True)
    return [tuple(c for c in b.topology() if len(c) >= 3) for b in e.backprojections]


def valid_backprojection(ev, p, normal, eps):
    """The evaluator's backprojection at p is a proper boundary of the visible region."""
    e = ev.evaluate(p[None], normal[None], backprojection=True)
    F, bp = float(e.form_factor[0]), e.backprojections[0]
    if not bp.loops:
        return F <= 1e-12
    for loop in bp.loops:
        for k, be in enumerate(loop):
            nxt = loop[(k + 1) % len(loop)]
            if np.linalg.norm(np.asarray(be.end) - np.asarray(nxt.start)) > eps:
                return False
    return True


def _horizon_neighbours(topo):
    """Features adjacent to the receiver's horizon in the cyclic sequences."""
    out = set()
    for cyc in topo:
        for i, f in enumerate(cyc):
            if f.kind == "horizon":
                out.add(cyc[i - 1])
                out.add(cyc[(i + 1) % len(cyc)])
                out.add(f)
    return out


def sliver_edge_explains(scene, changed, dist):
    """Is one of the changed features an occluder edge shorter than ``dist`` (the endpoint
    snapping distance)? Its two ends are one point to the mesher (their curves' ends are
    merged), and the silhouette tests at its ends depend on the sliver faces beside it (the
    rim of the peer scene ``well``: a corner split into two vertices 1.4e-4 apart, 1.1
    coplanarity tolerances): the EV events of such a corner are not guaranteed. Counted
    separately ("sliver"); a known limitation (README)."""
    for f in changed:
        seg = _edge_of(scene, f)
        if f.kind == "occluder" and seg is not None and np.linalg.norm(seg[1] - seg[0]) <= dist:
            return True
    return False


def check_cells(scene, result, *, per_face=5, max_faces=None, seed=0, horizon=True, eee=True):
    """Returns a dict of counters and the list of unexplained mixed cells. ``eee=False``
    drops the EEE explanation (for meshes with the EEE curves of ``core/surfaces/eee.py``)."""
    rng = np.random.default_rng(seed)
    ev = Evaluator(scene)
    R = max(scene.scale, float(max(np.abs(m.vertices).max() for m in scene.meshes)))
    stats = {"faces": 0, "points": 0, "mixed": 0, "eee": 0, "horizon": 0, "evaluator": 0, "band": 0,
             "contact": 0, "snapping": 0, "sliver": 0, "unexplained": []}
    ctol = coplanarity_tolerance(scene)
    curves = result.curves.curves
    for mid, sub in result.subdivisions.items():
        V = np.asarray(sub.vertex_position)
        mesh = scene.meshes[mid]
        pos = V.copy()
        keep = sub.vertex_origin >= 0
        pos[keep] = mesh.vertices[sub.vertex_origin[keep]]
        faces = np.arange(sub.face_count)
        if max_faces is not None and len(faces) > max_faces:
            faces = rng.choice(faces, size=max_faces, replace=False)
        for f in faces:
            loop = pos[sub.face_indices[sub.face_offsets[f]:sub.face_offsets[f + 1]]]
            nrm = face_normal(loop)
            # Random interior points: random triangle of the fan (by area), then barycentric
            # weights kept away from the edges.
            tri = [(loop[0], loop[i], loop[i + 1]) for i in range(1, len(loop) - 1)]
            area = np.array([np.linalg.norm(np.cross(b - a, c - a)) for a, b, c in tri])
            if area.sum() <= 0:
                continue
            pick = rng.choice(len(tri), size=per_face, p=area / area.sum())
            w = rng.dirichlet([2.0, 2.0, 2.0], size=per_face)
            pts = np.array([w[k, 0] * tri[j][0] + w[k, 1] * tri[j][1] + w[k, 2] * tri[j][2]
                            for k, j in enumerate(pick)])
            topos = _topo(ev, pts, nrm)
            stats["faces"] += 1
            stats["points"] += per_face
            if all(t == topos[0] for t in topos):
                continue
            stats["mixed"] += 1
            k = next(i for i, t in enumerate(topos) if t != topos[0])
            a, b = pts[0], pts[k]
            ta = topos[0]
            for _ in range(40):
                m = 0.5 * (a + b)
                tm = _topo(ev, m, nrm)[0]
                if tm == ta:
                    a = m
                else:
                    b = m
            x = 0.5 * (a + b)
            t1, t2 = _topo(ev, a, nrm)[0], _topo(ev, b, nrm)[0]
            feats = {f for cyc in t1 + t2 for f in cyc}
            changed = {f for cyc in t1 for f in cyc} ^ {f for cyc in t2 for f in cyc}
            near_horizon = _horizon_neighbours(t1) | _horizon_neighbours(t2)
            if not (valid_backprojection(ev, a, nrm, 1e-9 * R) and valid_backprojection(ev, b, nrm, 1e-9 * R)):
                stats["evaluator"] += 1
            elif horizon and changed and (any(f.kind == "horizon" for f in changed) or changed <= near_horizon
                                          or horizon_ve_explains(scene, x, nrm, feats, 1e-6 * R)):
                stats["horizon"] += 1
            elif eee and eee_explains(scene, x, feats, 1e-6 * R):
                stats["eee"] += 1
            elif band_explains(scene, ev, curves, x, changed):
                stats["band"] += 1
            elif contact_explains(scene, x, feats, ctol) or self_contact_explains(scene, mid, x, ctol):
                stats["contact"] += 1
            elif on_curve(curves, mid, x, 4.0 * ctol):
                stats["snapping"] += 1
            elif sliver_edge_explains(scene, changed, 4.0 * ctol):
                stats["sliver"] += 1
            else:
                stats["unexplained"].append((mid, int(f), x, t1, t2, a, b, nrm))
    return stats
