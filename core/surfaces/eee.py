# SPDX-License-Identifier: GPL-3.0-or-later
"""EEE discontinuity curves: lines through the receiving point meeting three edges.

Seen from ``x``, the backprojection changes topology where the apparent crossing of two
occluder edges passes over a third edge: a light edge (a corner of the visible region is cut
off by the light's boundary) or another occluder edge (inside the light: a tiny triangle
appears or an edge is inserted). The critical lines meet three pairwise disjoint edges
(paper §1: "discontinuity surfaces are subsets of planes or quadric surfaces"; [GM90,
DF94]); they form one ruling of a ruled quadric (a regulus), so the curve on a planar
receiving face is a conic arc. Two light edges never meet a line off the light plane in
two points, so the triples are (light edge, occluder edge, occluder edge) and three
occluder edges. Two edges sharing a vertex give the planar EEV/EV surfaces instead
(``eev.py``, ``wedges.py``) and are excluded here, as are coplanar pairs that do not cross
(parallel ones included): their transversals lie in their plane (its D1 surface) or pass
through the point where their lines meet, off the segments.

**Crossing edges.** Two coplanar edges that cross at a point ``X`` inside both (overlapping
coplanar faces, interpenetrating objects) make a *virtual vertex*: the outline of their
union has a corner at ``X``, so the lines through ``X`` meeting a third edge (a light edge,
or an occluder edge: the line must then reach the light's interior) are events too, a
degenerate, planar EEE family. They are found and traced by the same machinery (the
generator point on both crossing edges is ``X``) and emitted as EEE curves.

Geometry
--------
The family is parameterised by a point ``p(s) = A + s U`` on one edge (the light edge when
there is one; the third edge for crossing pairs). The transversal through ``p`` meets line
``k`` where it crosses the plane ``(p, line j)``: ``u_k(s) = n_j(s) . (P_j - P_k) / n_j(s)
. D_k`` with ``n_j(s) = D_j x (P_j - p(s))`` affine in ``s``, a Möbius map. The ``s``-ranges
where the transversal meets both other *segments* (parameters ``tol`` away from their ends:
at an end the event becomes EV/VE/EEV, already in the mesh, and the curve ends there) are
therefore exact: split ``[0, 1]`` at the roots of ``u_k = lo, hi`` and at the poles and
test midpoints.

On those ranges the line conditions are sampled (``_SAMPLES`` per range, all ranges in one
numpy batch) and the ends of every run located by bisection on the exact conditions (all
ends at once), until the hits of the two bracketing lines on the face's plane are within
``tol / 4`` (``tol`` = ``core.surfaces.d1.coplanarity_tolerance``):

* the line is oriented away from the light; it meets the light's plane in ``y`` (``y = p``
  for a light edge; for three occluder edges ``y`` lies in the light polygon, ``tol``
  inside its boundary) and every generator point lies in front of the light;
* each occluder edge is a silhouette along the line: the faces at its generator point lie
  on one side of the plane through the line and the edge (the VE rule of ``wedges.py``;
  a vectorised pre-test with the faces' interior directions scaled by
  ``edges.incidence_reach``, then exactly with every face the BVH finds within ``tol / 2``
  of the point, so that a coincident face of an unwelded seam, or a coplanar face
  containing a crossing point, counts; faces of the other edge through a crossing point are
  exempt);
* BVH ray casts from ``y`` (every face through each hit point is examined, not only the one
  the cast returns): up to the last generator, any occluder face other than the
  generators' own faces blocks the event; beyond it, the receiving faces met before the
  first occluder face (an occluding receiver stops the list: it is ``x``'s own face) are
  the faces of ``x``. A generator's own face is never ``x``'s face (a line in a receiver's
  plane meets the light on its horizon: HVE), ``x`` must be ``10 tol`` clear of every
  generator along the line and in space (closer is the contact zone of a generator touching
  or lying on the receiver, which the mesh leaves unresolved by design, see
  ``tests/pipeline/cellcheck.py``), and a receiver is one-sided: ``y`` must lie ``tol`` in
  front of its plane.

Each maximal run of ``s`` with the same receiving face gives one curve. Its points are the
exact hits ``x(s)`` of the lines with the face's plane, refined until the chordal
deviation of the polyline from the conic is below ``tol / 2`` (midpoint test); its ends
are located by bisection (a generator end, the light boundary, a silhouette change, an
occluder starting to block, the face's boundary). Where a run ends because ``x`` passes
onto another receiving face, the run continues there even when that piece lies between two
samples (``_locate_ends``); ends meeting at a face boundary share one ``s``, placed exactly
on the face's edge, and one end point, so the pieces conform. A run that stops in the
contact zone of a generator standing on its face ends exactly at the contact vertex
(``_to_contact_vertices``: the one transversal through it); where other curves cross an
arc, ``eee_crossings.py`` pins the arc to the exact crossing. A run shorter than the
sampling step that touches no other run's end (an event appearing and vanishing between
two samples) can still be missed.

Pruning ("skip what a scene doesn't need")
------------------------------------------
* occluder edges in front of the light (``eev._EdgeData``: clipped to the emitting side;
  interior edges between coplanar faces dropped) that are a silhouette for *some* light
  point (not all light vertices strictly on the same non-silhouette side);
* pairs of edges: disjoint (no shared vertex, not within ``tol``), not coplanar, and their
  transversals can reach the light: when one edge lies wholly nearer the light plane than
  the other, the lines through both meet the plane inside the convex hull of the four
  endpoint-pair lines' hits, which must meet the light polygon (separating axes); pairs
  whose height ranges overlap are kept (conservative);
* triples: the two pairs with the third edge pass the pair test too (for a light edge: it
  is not coplanar with either), and the exact Möbius ranges are non-empty.

Counts (``stats``): ``edges``, ``pairs``, ``light_triples``, ``occluder_triples``
(candidates examined), ``crossings`` (crossing pairs), ``ranges`` (non-empty s-ranges
sampled), ``lines_with_receiver`` (sampled lines that are events on some face),
``surfaces`` (ranges with a curve), ``curves``, ``seconds_candidates`` and ``seconds``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._mathutils import Vector, bvhtree
from ..curves import Curve, CurveKind, edge as edge_tag, light_edge
from .eev import _EdgeData

__all__ = ["find_eee_curves"]

_SAMPLES = 24  # samples per exact s-range
_PAIR_BLOCK = 400_000
_MAX_HITS = 256


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


class _Faces:
    """Every face of the scene in one BVH with its owner, planes, points and roles."""

    def __init__(self, scene):
        verts, polys, self.owner, occ, rec, N, C, self.points = [], [], [], [], [], [], [], []
        base = 0
        for mid, mesh in enumerate(scene.meshes):
            if not mesh.face_count or not (mesh.occluder or mesh.receiver):
                continue
            verts.extend(mesh.vertices.tolist())
            nrm = mesh.face_normals()
            for f in range(mesh.face_count):
                idx = mesh.face(f)
                polys.append((idx + base).tolist())
                self.owner.append((mid, f))
                occ.append(bool(mesh.occluder))
                rec.append(bool(mesh.receiver))
                n = nrm[f]
                ln = np.linalg.norm(n)
                n = n / ln if ln > 0 else n
                N.append(n)
                pts = mesh.vertices[idx]
                self.points.append(pts)
                C.append(float(n @ pts.mean(axis=0)))
            base += len(mesh.vertices)
        self.index = {o: i for i, o in enumerate(self.owner)}
        self.tree = bvhtree.BVHTree.FromPolygons(verts, polys) if polys else None
        self.occ = np.array(occ, dtype=bool)
        self.rec = np.array(rec, dtype=bool)
        self.N = np.array(N).reshape(-1, 3)
        self.C = np.array(C)
        # the same in plain floats, for the per-line tests of :meth:`hits`
        self.N_list = [tuple(r) for r in self.N.tolist()]
        self.C_list = self.C.tolist()

    def near(self, g, r):
        """Faces within ``r`` of point ``g`` (a list of 3 floats)."""
        return {j for _l, _n, j, _d in self.tree.find_nearest_range(Vector(g), r)}

    def faces_near(self, G, own, tol):
        """Per generator point ``G[i]``: its own faces ``own[i]`` and every face within
        ``tol / 2`` of it (what :meth:`generator_faces` returns when the line is valid)."""
        return [self.near(g, 0.5 * tol) | o for g, o in zip(G, own)]

    def generator_faces(self, G, M, own, tol, near_sets):
        """The faces at each generator point ``G[i]`` (``M[i]``: unit normal of the plane
        through the line and the edge; own faces ``own[i]``), or ``None`` when one of them is not a silhouette along ``d``: every face
        touching the point (its own faces, and any coincident face: an unwelded seam) must lie
        on one side of the plane through the line and the edge; a face with points on both
        sides (one the line enters at the point) blocks it. Faces of other generators
        through the same point (crossing edges) are exempt. ``near_sets``: the faces at each
        point, :meth:`faces_near`."""
        # plain floats decide what they can; numpy (the reference arithmetic) decides the
        # values within a rounding guard band of a threshold, so the outcome is the same
        n = len(G)
        Gl = G.tolist()
        close = {}
        for i in range(n):
            for k in range(i + 1, n):
                a, b = Gl[i], Gl[k]
                d2 = (b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + (b[2] - a[2]) ** 2
                if abs(d2 - tol * tol) <= 1e-9 * (d2 + tol * tol):
                    close[i, k] = bool(np.linalg.norm(G[k] - G[i]) <= tol)
                else:
                    close[i, k] = d2 < tol * tol
        pts = self.__dict__.get("_points_list")
        if pts is None:
            pts = self._points_list = [[tuple(q) for q in P.tolist()] for P in self.points]
            # rounding of a 3-term dot of differences of coordinates (each <= 2 max|c|)
            ext = max((float(np.abs(P).max()) for P in self.points), default=0.0)
            self._dot_guard = 6e-12 * ext + 1e-300
        band = self._dot_guard
        lo_in, hi_in = tol - band, tol + band
        out = []
        for i in range(n):
            exempt = set()
            for k in range(n):
                if k != i and close[min(i, k), max(i, k)]:
                    exempt |= own[k]
            here = near_sets[i]
            g0, g1, g2 = Gl[i]
            m0, m1, m2 = M[i].tolist()
            pos = neg = False
            for j in here - exempt:
                for p0, p1, p2 in pts[j]:
                    r = (p0 - g0) * m0 + (p1 - g1) * m1 + (p2 - g2) * m2
                    if lo_in <= r <= hi_in or lo_in <= -r <= hi_in:
                        rr = (self.points[j] - G[i]) @ M[i]
                        pos |= bool(rr.max() > tol)
                        neg |= bool(rr.min() < -tol)
                        break
                    if r > tol:
                        pos = True
                    elif r < -tol:
                        neg = True
                if pos and neg:
                    return None
            out.append(here)
        return out

    def hits(self, y, d, t_edges, gen_faces, tol, far):
        """Receiving faces seen by the line ``y + t d`` beyond its last generator:
        ``{face: t}``, or ``None`` when an occluder blocks the line before it (module
        docstring). ``gen_faces``: per generator, (set of faces at it, t of its point)."""
        if self.tree is None:
            return {}
        t_last = max(t_edges)
        out = {}
        t0 = tol
        y0, y1, y2 = y.tolist()
        d0, d1, d2 = d.tolist()
        dv = Vector((d0, d1, d2))
        at_gen = set().union(*(fs for fs, _te in gen_faces))
        cast, nearest = self.tree.ray_cast, self.tree.find_nearest_range
        Nl, Cl = self.N_list, self.C_list
        for _ in range(_MAX_HITS):
            # the origin y + t0 d, as numpy would compute it (elementwise)
            loc, _n, idx, dist = cast(Vector((y0 + t0 * d0, y1 + t0 * d1, y2 + t0 * d2)), dv, far - t0)
            if loc is None:
                break
            t = t0 + dist
            # every face through the hit point (coplanar overlapping faces, a face meeting
            # a generator's face along an edge): the cast returns only one of them
            here = {idx}
            z0, z1, z2 = loc[:]
            for _l, _nn, j, _dd in nearest(loc, 0.5 * tol):
                # the line meets j's plane within tol of z (not merely passes near it)
                if j != idx:
                    n0, n1, n2 = Nl[j]
                    if abs(n0 * z0 + n1 * z1 + n2 * z2 - Cl[j]) <= tol * abs(n0 * d0 + n1 * d1 + n2 * d2):
                        here.add(j)
            stop = False
            for j in sorted(here):
                if j in at_gen:
                    # a face at a generator, grazed there (generator_faces checked it); met
                    # again only when the line nearly lies in its plane: it is not x's face
                    # (a line in a receiver's plane meets the light on its horizon)
                    continue
                if t < t_last + tol:
                    if self.occ[j]:
                        return None
                else:
                    # x a tolerance zone clear of the last generator (the contact zone: a
                    # generator on the receiver; casting keeps clear of generators by ``tol``)
                    if (self.rec[j] and t > t_last + 10.0 * tol and j not in out
                            and -(Nl[j][0] * d0 + Nl[j][1] * d1 + Nl[j][2] * d2) * t > tol):
                        out[j] = t
                    stop |= bool(self.occ[j])  # an occluding receiver hides what lies beyond
            if stop:
                break
            t0 = t + tol
        return out


def _moebius(A, U, P1, D1, P2, D2):
    """Coefficients (alpha, beta, gamma, delta) of u1(s) and u2(s) (module docstring)."""
    def coef(Pj, Dj, Pk, Dk):
        a = np.cross(Dj, Pj - A)
        b = -np.cross(Dj, U)
        w = Pj - Pk
        return (np.einsum("ij,ij->i", a, w), np.einsum("ij,ij->i", b, w),
                np.einsum("ij,ij->i", a, Dk), np.einsum("ij,ij->i", b, Dk))
    return coef(P2, D2, P1, D1), coef(P1, D1, P2, D2)


def _ranges(A, U, P1, D1, P2, D2, e_s, e_1, e_2):
    """Exact s-ranges where the transversal through p(s) meets both segments, parameters
    ``e`` inside their ends: list of (triple index, s0, s1)."""
    T = len(A)
    if not T:
        return []
    c1, c2 = _moebius(A, U, P1, D1, P2, D2)
    roots = [e_s[:, None] * np.ones((T, 1)), (1.0 - e_s)[:, None]]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for (al, be, ga, de), eps in ((c1, e_1), (c2, e_2)):
            for c in (eps, 1.0 - eps):
                roots.append(((c * ga - al) / (be - c * de))[:, None])
            roots.append((-ga / de)[:, None])
        R = np.concatenate(roots, axis=1)
        R = np.where(np.isfinite(R), R, -1.0)
        lo, hi = e_s[:, None], (1.0 - e_s)[:, None]
        R = np.clip(R, lo, hi)
        R.sort(axis=1)
        M = 0.5 * (R[:, 1:] + R[:, :-1])
        ok = (R[:, 1:] - R[:, :-1]) > 1e-13
        for (al, be, ga, de), eps in ((c1, e_1), (c2, e_2)):
            u = (al[:, None] + be[:, None] * M) / (ga[:, None] + de[:, None] * M)
            ok &= (u >= eps[:, None]) & (u <= 1.0 - eps[:, None])
    out = []
    for t in np.flatnonzero(ok.any(axis=1)).tolist():
        row = ok[t]
        j = 0
        n = len(row)
        while j < n:
            if row[j]:
                k = j
                while k + 1 < n and row[k + 1]:
                    k += 1
                out.append((t, float(R[t, j]), float(R[t, k + 1])))
                j = k + 1
            else:
                j += 1
    return out


def _edge_filter(ed, Lv, tol):
    """Edges that are a silhouette for some light point (conservative, module docstring)."""
    n = len(ed.P)
    if not n:
        return np.zeros(0, dtype=bool)
    D = ed.Q - ed.P
    M = _unit(np.cross(D[:, None, :], Lv[None, :, :] - ed.P[:, None, :]))  # (n, k, 3)
    r = np.einsum("nvj,nkj->nkv", ed.W, M)
    pos, neg = r > tol, r < -tol
    nonsil = pos.any(axis=2) & neg.any(axis=2)
    same = np.all(pos == pos[:, :1], axis=(1, 2)) & np.all(neg == neg[:, :1], axis=(1, 2))
    strict = np.all(pos | neg | (np.abs(ed.W).sum(axis=2)[:, None, :] == 0), axis=(1, 2))
    return ~(nonsil.all(axis=1) & same & strict)


def _pair_matrix(P, Q, mesh, verts, Lv, nL, dL, tol):
    """(n, n) symmetric: edge pairs passing the pair test (module docstring)."""
    n = len(P)
    ok = np.zeros((n, n), dtype=bool)
    if n < 2:
        return ok
    D = Q - P
    hP, hQ = P @ nL - dL, Q @ nL - dL
    hmin, hmax = np.minimum(hP, hQ), np.maximum(hP, hQ)
    e1 = np.cross(nL, Lv[1] - Lv[0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(nL, e1)
    L2 = np.stack([Lv @ e1, Lv @ e2], axis=1)  # (k, 2)
    k = len(L2)
    ledge = np.roll(L2, -1, axis=0) - L2
    laxes = np.stack([-ledge[:, 1], ledge[:, 0]], axis=1)
    pl_all = L2 @ laxes.T  # (k, k)
    pl_min, pl_max = pl_all.min(axis=0), pl_all.max(axis=0)
    ii, jj = np.triu_indices(n, 1)
    for s in range(0, len(ii), _PAIR_BLOCK):
        i, j = ii[s:s + _PAIR_BLOCK], jj[s:s + _PAIR_BLOCK]
        share = (mesh[i] == mesh[j]) & ((verts[i, 0] == verts[j, 0]) | (verts[i, 0] == verts[j, 1])
                                        | (verts[i, 1] == verts[j, 0]) | (verts[i, 1] == verts[j, 1]))
        ends_i = np.stack([P[i], Q[i]], axis=1)
        ends_j = np.stack([P[j], Q[j]], axis=1)
        dmin = np.min(np.linalg.norm(ends_i[:, :, None, :] - ends_j[:, None, :, :], axis=3), axis=(1, 2))
        cr = np.cross(D[i], D[j])
        lc = np.linalg.norm(cr, axis=1)
        par = lc <= 1e-12 * np.linalg.norm(D[i], axis=1) * np.linalg.norm(D[j], axis=1)
        dist = np.abs(np.einsum("ij,ij->i", P[j] - P[i], cr)) / np.where(par, 1.0, lc)
        good = ~share & (dmin > tol) & ~par & (dist > tol)
        # the transversals' hits on the light plane (when the height ranges are disjoint)
        sep = (hmax[i] < hmin[j] - tol) | (hmax[j] < hmin[i] - tol)
        rows = np.flatnonzero(good & sep)
        if len(rows):
            a = ends_i[rows]  # (r, 2, 3)
            b = ends_j[rows]
            ha = a @ nL - dL
            hb = b @ nL - dL
            A4 = np.repeat(a, 2, axis=1)  # a0 a0 a1 a1
            B4 = np.tile(b, (1, 2, 1))  # b0 b1 b0 b1
            hA4 = np.repeat(ha, 2, axis=1)
            hB4 = np.tile(hb, (1, 2))
            Y = A4 + (hA4 / (hA4 - hB4))[:, :, None] * (B4 - A4)
            Y2 = np.stack([Y @ e1, Y @ e2], axis=2)  # (r, 4, 2)
            pa, pb = np.triu_indices(4, 1)
            dif = Y2[:, pb] - Y2[:, pa]
            # separating axes: normals of the 6 point pairs (the hull's edges among them)
            axes = np.stack([-dif[..., 1], dif[..., 0]], axis=2)  # (r, 6, 2)
            py = np.einsum("rpj,raj->rpa", Y2, axes)
            pl = np.einsum("kj,raj->rka", L2, axes)
            al = np.linalg.norm(axes, axis=2) * tol
            disjoint = np.any((py.max(axis=1) < pl.min(axis=1) - al) | (pl.max(axis=1) < py.min(axis=1) - al), axis=1)
            # ... and the light's edge normals (its projections are fixed)
            pyl = Y2 @ laxes.T  # (r, 4, k)
            al = np.linalg.norm(laxes, axis=1) * tol
            disjoint |= np.any((pyl.max(axis=1) < pl_min - al) | (pl_max < pyl.min(axis=1) - al), axis=1)
            good[rows[disjoint]] = False
        g = np.flatnonzero(good)
        ok[i[g], j[g]] = True
        ok[j[g], i[g]] = True
    return ok


class _Finder:
    def __init__(self, scene, tol):
        self.scene, self.tol = scene, tol
        light = scene.light
        self.Lv = light.vertices
        self.nL, self.dL = light.normal, light.offset
        self.k = len(self.Lv)
        nL, dL = self.nL, self.dL
        ed = _EdgeData(scene, tol, lambda pts: pts @ nL - dL)
        keep = _edge_filter(ed, self.Lv, tol) if len(ed.P) else np.zeros(0, dtype=bool)
        sel = np.flatnonzero(keep)
        self.P, self.Q = ed.P[sel], ed.Q[sel]
        self.D = self.Q - self.P
        self.PD = list(zip(map(tuple, self.P.tolist()), map(tuple, self.D.tolist())))  # plain floats
        self.W = ed.W[sel]
        self.mesh = ed.mesh[sel]
        self.verts = ed.verts[sel]
        self.owners = [frozenset((int(ed.mesh[e]), f) for f in ed.faces[e]) for e in sel.tolist()]
        self.faces = None
        lo = [np.min(self.Lv, axis=0)] + [m.vertices.min(axis=0) for m in scene.meshes if len(m.vertices)]
        hi = [np.max(self.Lv, axis=0)] + [m.vertices.max(axis=0) for m in scene.meshes if len(m.vertices)]
        self.far = 4.0 * float(np.linalg.norm(np.max(hi, axis=0) - np.min(lo, axis=0))) + 1.0
        # inward unit normals of the light's edges (CCW about nL)
        ledge = np.roll(self.Lv, -1, axis=0) - self.Lv
        self.lin = _unit(np.cross(nL, ledge))
        self.loff = np.einsum("ij,ij->i", self.lin, self.Lv)

    # -- candidates ------------------------------------------------------------------
    def candidates(self, stats):
        n = len(self.P)
        stats["edges"] = n
        tol = self.tol
        pm = _pair_matrix(self.P, self.Q, self.mesh, self.verts, self.Lv, self.nL, self.dL, tol)
        stats["pairs"] = int(np.count_nonzero(pm)) // 2
        out = []
        i, j = np.nonzero(np.triu(pm, 1))
        lenD = np.linalg.norm(self.D, axis=1)
        eps = tol / np.maximum(lenD, 1e-300)
        # light edge x pair
        nlt = 0
        if len(i):
            for l in range(self.k):
                a, b = self.Lv[l], self.Lv[(l + 1) % self.k]
                U = b - a
                # the light edge's line must not be coplanar with either occluder edge
                okl = np.ones(len(i), dtype=bool)
                for e in (i, j):
                    cr = np.cross(np.broadcast_to(U, self.D[e].shape), self.D[e])
                    lc = np.linalg.norm(cr, axis=1)
                    dist = np.abs(np.einsum("ij,ij->i", self.P[e] - a, cr)) / np.where(lc > 0, lc, 1.0)
                    okl &= (lc > 1e-12 * np.linalg.norm(U) * lenD[e]) & (dist > tol)
                ii, jj = i[okl], j[okl]
                nlt += len(ii)
                T = len(ii)
                A = np.broadcast_to(a, (T, 3)).copy()
                UU = np.broadcast_to(U, (T, 3)).copy()
                es = np.full(T, tol / np.linalg.norm(U))
                for t, s0, s1 in _ranges(A, UU, self.P[ii], self.D[ii], self.P[jj], self.D[jj], es,
                                         eps[ii], eps[jj]):
                    out.append((("L", l, int(ii[t]), int(jj[t])), a, U, s0, s1))
        stats["light_triples"] = nlt
        # three occluder edges: e0 < e1 < e2, all three pairs pass
        not_ = 0
        for e0 in range(n):
            J = np.flatnonzero(pm[e0])
            J = J[J > e0]
            if len(J) < 2:
                continue
            sub = np.triu(pm[np.ix_(J, J)], 1)
            a1, a2 = np.nonzero(sub)
            if not len(a1):
                continue
            e1, e2 = J[a1], J[a2]
            T = len(e1)
            not_ += T
            A = np.broadcast_to(self.P[e0], (T, 3)).copy()
            UU = np.broadcast_to(self.D[e0], (T, 3)).copy()
            es = np.full(T, eps[e0])
            for t, s0, s1 in _ranges(A, UU, self.P[e1], self.D[e1], self.P[e2], self.D[e2], es, eps[e1], eps[e2]):
                out.append((("O", int(e0), int(e1[t]), int(e2[t])), self.P[e0], self.D[e0], s0, s1))
        stats["occluder_triples"] = not_
        out.extend(self._crossing_candidates(pm, stats))
        stats["ranges"] = len(out)
        return out

    def _crossing_candidates(self, pm, stats):
        """Coplanar edges crossing at an interior point ``X`` (overlapping coplanar faces,
        interpenetrating objects): the lines through ``X`` meeting a third edge (module
        docstring, "crossing edges")."""
        tol = self.tol
        n = len(self.P)
        out = []
        ncross = 0
        if n < 2:
            stats["crossings"] = 0
            return out
        lenD = np.linalg.norm(self.D, axis=1)
        eps = tol / np.maximum(lenD, 1e-300)
        ii, jj = np.triu_indices(n, 1)
        for b in range(0, len(ii), _PAIR_BLOCK):
            i, j = ii[b:b + _PAIR_BLOCK], jj[b:b + _PAIR_BLOCK]
            share = (self.mesh[i] == self.mesh[j]) & (
                (self.verts[i, 0] == self.verts[j, 0]) | (self.verts[i, 0] == self.verts[j, 1])
                | (self.verts[i, 1] == self.verts[j, 0]) | (self.verts[i, 1] == self.verts[j, 1]))
            Di, Dj = self.D[i], self.D[j]
            cr = np.cross(Di, Dj)
            lc = np.linalg.norm(cr, axis=1)
            par = lc <= 1e-9 * lenD[i] * lenD[j]
            w = self.P[j] - self.P[i]
            with np.errstate(divide="ignore", invalid="ignore"):
                dist = np.abs(np.einsum("ij,ij->i", w, cr)) / lc
                # closest points: P_i + a D_i, P_j + c D_j
                a = np.einsum("ij,ij->i", np.cross(w, Dj), cr) / lc ** 2
                c = np.einsum("ij,ij->i", np.cross(w, Di), cr) / lc ** 2
            good = (~share & ~par & (dist <= tol) & (a > eps[i]) & (a < 1 - eps[i])
                    & (c > eps[j]) & (c < 1 - eps[j]))
            for r in np.flatnonzero(good).tolist():
                e1, e2 = int(i[r]), int(j[r])
                X = self.P[e1] + a[r] * self.D[e1]
                if X @ self.nL - self.dL <= tol:
                    continue
                ncross += 1
                for l in range(self.k):
                    La, Lb = self.Lv[l], self.Lv[(l + 1) % self.k]
                    if np.linalg.norm(np.cross(Lb - La, X - La)) <= tol * np.linalg.norm(Lb - La):
                        continue
                    out.append((("XL", l, e1, e2, tuple(X.tolist())), La, Lb - La, tol / np.linalg.norm(Lb - La),
                                1.0 - tol / np.linalg.norm(Lb - La)))
                ks = np.flatnonzero(pm[e1] & pm[e2])
                for e3 in ks.tolist():
                    P3, D3 = self.P[e3], self.D[e3]
                    if np.linalg.norm(np.cross(D3, X - P3)) <= tol * lenD[e3]:
                        continue  # the third edge's line passes through X
                    out.append((("XO", e3, e1, e2, tuple(X.tolist())), P3, D3, eps[e3], 1.0 - eps[e3]))
        stats["crossings"] = ncross
        return out

    # -- the lines at s (batched) --------------------------------------------------------
    def lines(self, rows, S):
        """The transversals of ranges ``rows`` at parameters ``S`` (arrays, one per line):
        ``ok`` (the line conditions of the module docstring), ``y``, ``d``, ``T`` (t of the
        three generator slots; slot 0 is unused, nan, for a light edge), ``G`` (their points)
        and ``E`` (their occluder edges, -1 for none)."""
        tol = self.tol
        R = self.R
        code, A, U = R["code"][rows], R["A"][rows], R["U"][rows]
        e0, e1, e2, X = R["e0"][rows], R["e1"][rows], R["e2"][rows], R["X"][rows]
        n = len(rows)
        p = A + S[:, None] * U
        P1, D1, P2, D2 = self.P[e1], self.D[e1], self.P[e2], self.D[e2]
        cross = code >= 2
        with np.errstate(divide="ignore", invalid="ignore"):
            n2 = np.cross(D2, P2 - p)
            n1 = np.cross(D1, P1 - p)
            q1 = P1 + (np.einsum("ij,ij->i", n2, P2 - P1) / np.einsum("ij,ij->i", n2, D1))[:, None] * D1
            q2 = P2 + (np.einsum("ij,ij->i", n1, P1 - P2) / np.einsum("ij,ij->i", n1, D2))[:, None] * D2
        q1 = np.where(cross[:, None], X, q1)
        q2 = np.where(cross[:, None], X, q2)
        ok = np.all(np.isfinite(q1), axis=1) & np.all(np.isfinite(q2), axis=1)
        light = (code == 0) | (code == 2)
        # light kinds: from p on the light edge towards the farther generator point
        d1, d2 = q1 - p, q2 - p
        l1, l2 = np.linalg.norm(d1, axis=1), np.linalg.norm(d2, axis=1)
        dl = np.where((l1 >= l2)[:, None], d1, d2)
        # occluder kinds: the longest of the three point pairs
        pts = np.stack([p, q1, q2], axis=1)
        pairs = ((0, 1), (0, 2), (1, 2))
        diffs = np.stack([pts[:, b] - pts[:, a] for a, b in pairs], axis=1)
        dn_ = np.linalg.norm(diffs, axis=2)
        best = np.argmax(np.where(np.isfinite(dn_), dn_, -1.0), axis=1)
        do = diffs[np.arange(n), best]
        d = np.where(light[:, None], dl, do)
        ld = np.linalg.norm(d, axis=1)
        ok &= ld > tol
        d = d / np.where(ld > 0, ld, 1.0)[:, None]
        dn = d @ self.nL
        flip = ~light & (dn < 0)
        d[flip] *= -1.0
        dn = np.where(flip, -dn, dn)
        ok &= np.where(light, dn > 0, np.abs(dn) >= 1e-9)
        with np.errstate(divide="ignore", invalid="ignore"):
            y = np.where(light[:, None], p, p - ((p @ self.nL - self.dL) / dn)[:, None] * d)
        inside = np.all(y @ self.lin.T - self.loff > tol, axis=1)
        ok &= light | inside
        G = pts.copy()
        E = np.stack([np.where(light, -1, e0), e1, e2], axis=1)
        T = np.einsum("nkj,nj->nk", G - y[:, None, :], d)
        T[:, 0] = np.where(light, np.nan, T[:, 0])
        has = E >= 0
        with np.errstate(invalid="ignore"):
            ok &= np.all(~has | (T > tol), axis=1)
            off = np.linalg.norm(y[:, None, :] + T[:, :, None] * d[:, None, :] - G, axis=2)
            ok &= np.all(~has | (off <= tol), axis=1)
        # silhouettes along the line (vectorised pre-filter; generator_faces is exact)
        Mn = np.zeros((n, 3, 3))
        for k in range(3):
            e = np.where(has[:, k], E[:, k], 0)
            m = np.cross(self.D[e], d)
            lm = np.linalg.norm(m, axis=1)
            m = m / np.where(lm > 0, lm, 1.0)[:, None]
            Mn[:, k] = m
            r = np.einsum("nvj,nj->nv", self.W[e], m)
            bad = (np.any(r > tol, axis=1) & np.any(r < -tol, axis=1)) | (lm <= 0)
            ok &= ~has[:, k] | ~bad
        return ok, y, d, T, G, E, Mn

    def faces_at(self, ok, y, d, T, G, E, Mn):
        """Receiving faces ``{face: t}`` of each line ({} where not valid)."""
        out = []
        own_of = self.faces.__dict__.setdefault("_own_of_edge", {})  # edge -> its faces' indices
        index = self.faces.index
        rows = np.nonzero(ok)[0]
        El, Tl, Gl = E[rows].tolist(), T[rows].tolist(), G[rows].tolist()
        for r, i in enumerate(rows.tolist()):
            while len(out) < i:
                out.append({})
            cols = [k for k, e in enumerate(El[r]) if e >= 0]
            es = [El[r][k] for k in cols]
            own = []
            for e in es:
                got = own_of.get(e)
                if got is None:
                    got = own_of[e] = {index[o] for o in self.owners[e] if o in index}
                own.append(got)
            # the receivers first, with the faces at the generators as a valid line has
            # them; the silhouette test (the costly part) only for a line that hits one:
            # an invalid line gives {} either way
            gf = self.faces.faces_near([Gl[r][k] for k in cols], own, self.tol)
            Th = [Tl[r][k] for k in cols]
            h = self.faces.hits(y[i], d[i], Th, list(zip(gf, Th)), self.tol, self.far)
            if h and self.faces.generator_faces(G[i][cols], Mn[i][cols], own, self.tol, gf) is None:
                h = None
            if h:
                # the contact zone: x within 10 tol of a generator (module docstring), in
                # plain floats
                y0, y1, y2 = y[i].tolist()
                d0, d1, d2 = d[i].tolist()
                lim = 10.0 * self.tol
                for f, t in list(h.items()):
                    z0, z1, z2 = y0 + t * d0, y1 + t * d1, y2 + t * d2
                    for e in es:
                        (p0, p1, p2), (u0, u1, u2) = self.PD[e]
                        uu = u0 * u0 + u1 * u1 + u2 * u2
                        w = ((z0 - p0) * u0 + (z1 - p1) * u1 + (z2 - p2) * u2) / uu
                        w = 0.0 if w < 0.0 else (1.0 if w > 1.0 else w)
                        q0, q1, q2 = p0 + w * u0 - z0, p1 + w * u1 - z1, p2 + w * u2 - z2
                        if math.sqrt(q0 * q0 + q1 * q1 + q2 * q2) <= lim:
                            del h[f]
                            break
            out.append(h or {})
        while len(out) < len(ok):
            out.append({})
        return out


_CODES = {"L": 0, "O": 1, "XL": 2, "XO": 3}


def find_eee_curves(scene, tol: float, stats: dict | None = None) -> list:
    """Every EEE curve on the receivers of ``scene`` (module docstring)."""
    t_start = time.perf_counter()
    st = stats if stats is not None else {}
    out: list = []
    fd = _Finder(scene, tol)
    cands = fd.candidates(st)
    st["seconds_candidates"] = time.perf_counter() - t_start
    surfaces = 0
    if cands:
        fd.faces = _Faces(scene)
        nr = len(cands)
        fd.R = {
            "code": np.array([_CODES[c[0][0]] for c in cands]),
            "A": np.array([c[1] for c in cands], dtype=np.float64).reshape(-1, 3),
            "U": np.array([c[2] for c in cands], dtype=np.float64).reshape(-1, 3),
            "e0": np.array([c[0][1] for c in cands]),
            "e1": np.array([c[0][2] for c in cands]),
            "e2": np.array([c[0][3] for c in cands]),
            "X": np.array([c[0][4] if len(c[0]) > 4 else (np.nan,) * 3 for c in cands]),
            "s0": np.array([c[3] for c in cands]),
            "s1": np.array([c[4] for c in cands]),
        }
        rows = np.repeat(np.arange(nr), _SAMPLES)
        frac = np.tile(np.linspace(0.0, 1.0, _SAMPLES), nr)
        S = fd.R["s0"][rows] + frac * (fd.R["s1"][rows] - fd.R["s0"][rows])
        H = _faces_batch(fd, rows, S)
        st["lines_with_receiver"] = sum(1 for h in H if h)
        runs = []  # (range, face, lo, hi, interior samples)
        ends = []  # (run index, which end, row, face, s_in, s_out, faces at the two samples)
        for r in range(nr):
            Sr = S[r * _SAMPLES:(r + 1) * _SAMPLES]
            Hr = H[r * _SAMPLES:(r + 1) * _SAMPLES]
            faces = set()
            for h in Hr:
                faces.update(h)
            n = len(Sr)
            for f in sorted(faces):
                inside = [f in h for h in Hr]
                j = 0
                while j < n:
                    if not inside[j]:
                        j += 1
                        continue
                    k = j
                    while k + 1 < n and inside[k + 1]:
                        k += 1
                    ri = len(runs)
                    runs.append([r, f, float(Sr[j]), float(Sr[k]), [float(s) for s in Sr[j + 1:k]]])
                    if j > 0:
                        ends.append((ri, 2, r, f, float(Sr[j]), float(Sr[j - 1]), set(Hr[j]) | set(Hr[j - 1])))
                    if k < n - 1:
                        ends.append((ri, 3, r, f, float(Sr[k]), float(Sr[k + 1]), set(Hr[k]) | set(Hr[k + 1])))
                    j = k + 1
        joins = _locate_ends(fd, runs, ends)
        polys = _polyline_batch(fd, runs)
        for ks in joins:
            # consecutive pieces on faces side by side share their end point (the
            # arrangement conforms)
            P = [(polys[a], 0 if w == 2 else -1) for a, w in ks if polys[a] is not None]
            if P:
                m = _on_shared_line(fd, {runs[a][1] for a, _w in ks if polys[a] is not None},
                                    np.mean([pa[i] for pa, i in P], axis=0))
                for pa, i in P:
                    pa[i] = m
        _to_contact_vertices(fd, runs, polys)
        _to_generator_ends(fd, runs, polys)
        _to_light_plane_ends(fd, runs, polys)
        _to_face_boundary(fd, runs, polys, {(a, 0 if w == 2 else -1) for ks in joins for a, w in ks})
        by_range: dict = {}
        for (r, f, lo, hi, _mid), pts in zip(runs, polys):
            if pts is not None and len(pts) >= 2 and np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)) > tol:
                by_range.setdefault(r, []).append((f, pts))
        for r in sorted(by_range):
            key = cands[r][0]
            kind, e0, e1, e2 = key[:4]
            gens = ((light_edge(e0),) if kind in ("L", "XL") else (_tag(fd, e0),)) + (_tag(fd, e1), _tag(fd, e2))
            for face, pts in by_range[r]:
                out.append(Curve(CurveKind.EEE, pts, fd.faces.owner[face], gens, surfaces))
            surfaces += 1
    st["surfaces"] = surfaces
    st["curves"] = len(out)
    st["seconds"] = time.perf_counter() - t_start
    return out


def _on_shared_line(fd, faces, m):
    """The point shared by pieces on ``faces`` side by side: ``m`` (the mean of their ends),
    moved onto the line where the two faces' planes meet when they are not parallel (an
    arc running from a floor onto the side of a box standing on it: the mean lay off both
    planes, 1.6e-5 from the contact curve, and the cells beside the arc joined round the
    gap)."""
    if len(faces) != 2:
        return m
    f1, f2 = sorted(faces)
    n1, n2 = fd.faces.N[f1], fd.faces.N[f2]
    d = np.cross(n1, n2)
    dd = float(d @ d)
    if dd <= 1e-12:
        return m
    c1, c2 = float(fd.faces.C[f1]), float(fd.faces.C[f2])
    # the point of both planes nearest m: m plus a combination of the normals
    A = np.array([[n1 @ n1, n1 @ n2], [n1 @ n2, n2 @ n2]])
    r = np.array([c1 - n1 @ m, c2 - n2 @ m])
    a, b = np.linalg.solve(A, r)
    return m + a * n1 + b * n2


def _to_contact_vertices(fd, runs, polys):
    """End runs at the contact vertices they stop short of, in place. A generator edge with
    an endpoint ``c`` on the receiving face (a leg standing on the floor) has exactly one
    transversal through ``c`` (the line through ``c`` meeting the two other edges' lines),
    so the conic passes through ``c`` and ends there (beyond it the transversal misses the
    segment). Sampling stops ``10 tol`` short of every generator (the contact zone, module
    docstring), which leaves the two sides of the curve joined around its end; every other
    curve from ``c`` (EV/VE wedges, contact curves) reaches ``c`` exactly, so the run's end
    is moved onto ``c`` when it lies within the zone of it (``12 tol``: the zone plus the
    bisection's last step)."""
    tol = fd.tol
    R = fd.R
    for i, ((r, f, _lo, _hi, _mid), pts) in enumerate(zip(runs, polys)):
        if pts is None or len(pts) < 1:
            continue
        code = int(R["code"][r])
        es = [int(R["e1"][r]), int(R["e2"][r])] + ([int(R["e0"][r])] if code in (1, 3) else [])
        n, cf = fd.faces.N[f], fd.faces.C[f]
        for e in es:
            for v in (fd.P[e], fd.Q[e]):
                if abs(float(n @ v) - cf) > tol:
                    continue
                for end in (0, -1):
                    d = float(np.linalg.norm(pts[end] - v))
                    if d <= 12.0 * tol and d > 0.0:
                        other = (pts[1] if end == 0 else pts[-2]) if len(pts) > 1 else None
                        if other is not None and np.linalg.norm(other - v) < d:
                            continue  # the run passes c towards its other end: not this end
                        pts = np.vstack([v[None], pts]) if end == 0 else np.vstack([pts, v[None]])
        polys[i] = pts


def _to_generator_ends(fd, runs, polys):
    """End runs exactly where their range ends at a generator's end, in place. The ranges
    stop ``tol`` (in each segment's parameter) inside the segments' ends (module docstring):
    there the transversal passes through a generator vertex (or a light vertex), the EEE
    event becomes EV / VE, and every curve of that vertex meets the conic at one point, the
    hit of the one transversal through it. On the receiver, ``tol`` of parameter can be
    several tolerances (a torus edge seen from a floor 4x farther away): the arc stopped
    2.6e-4 short of the junction of a torus vertex's VE curves, farther than endpoint
    snapping reaches, and the two sides of the arc joined around its end. A run whose first
    or last sample is its range's end gets the exact root (``s``, ``u1`` or ``u2`` at 0 or 1,
    the nearest beyond the end) as its end point, when that point lies on the run's face
    and within ``12 tol`` or twice the run's last chord (a grazing receiver magnifies the
    inset)."""
    tol = fd.tol
    R = fd.R
    todo = [i for i, ((r, f, lo, hi, _m), pts) in enumerate(zip(runs, polys))
            if pts is not None and len(pts) >= 2 and int(R["code"][r]) in (0, 1)
            and (lo == float(R["s0"][r]) or hi == float(R["s1"][r]))]
    if not todo:
        return
    rr = np.array([runs[i][0] for i in todo])
    c1, c2 = _moebius(R["A"][rr], R["U"][rr], fd.P[R["e1"][rr]], fd.D[R["e1"][rr]], fd.P[R["e2"][rr]],
                      fd.D[R["e2"][rr]])
    with np.errstate(divide="ignore", invalid="ignore"):
        roots = np.stack([np.zeros(len(rr)), np.ones(len(rr))]
                         + [(c * ga - al) / (be - c * de) for al, be, ga, de in (c1, c2) for c in (0.0, 1.0)], axis=1)
    cand = []  # (run index, which end, s*)
    for n, i in enumerate(todo):
        r, f, lo, hi, _m = runs[i]
        ok = np.isfinite(roots[n])
        for end, s_end, outward, s_r in ((0, lo, -1.0, float(R["s0"][r])), (-1, hi, 1.0, float(R["s1"][r]))):
            if s_end != s_r:
                continue
            beyond = roots[n][ok & ((roots[n] - s_end) * outward > 0.0)]
            if len(beyond):
                cand.append((i, end, float(beyond[np.argmin(np.abs(beyond - s_end))])))
    if not cand:
        return
    XS = _x_batch(fd, np.array([runs[i][0] for i, _e, _s in cand]), np.array([runs[i][1] for i, _e, _s in cand]),
                  np.array([x for _i, _e, x in cand]))
    for (i, end, _s), xs in zip(cand, XS):
        pts = polys[i]
        if not np.all(np.isfinite(xs)):
            continue
        d = float(np.linalg.norm(xs - pts[end]))
        # the root is the range's own end, a parameter inset beyond the run's last sample;
        # on a grazing receiver that inset is many tolerances (5.8e-3 = 50 tol where two VE
        # curves of a light vertex meet), so the bound is the larger of 12 tol and twice the
        # run's last chord (a far root is not this run's end)
        chord = float(np.linalg.norm(pts[1] - pts[0] if end == 0 else pts[-1] - pts[-2]))
        if not 0.0 < d <= max(12.0 * tol, 2.0 * chord) or not _in_face(fd, runs[i][1], xs, 1e-3 * tol):
            continue
        polys[i] = np.vstack([xs[None], pts]) if end == 0 else np.vstack([pts, xs[None]])


def _to_light_plane_ends(fd, runs, polys):
    """End runs exactly where a generator edge crossing the light's plane does, in place.
    Such an edge is clipped one tolerance in front of the plane (``eev._EdgeData``), and its
    range ends at the transversal through the clipped end; the event ends at the one through
    the crossing ``c`` itself (beyond it the edge cannot hide the light), which meets the
    other two generator lines. With a light edge among them that transversal lies in the
    light's plane, so the arc ends on the light-plane curve, where the VE curve of ``c``
    (``light_cut.py``) ends too: the clipped end lay up to 8 tolerances from it, and the
    cells on the two sides of the arc joined round the gap. A run end within ``12 tol`` of
    that point, which lies on the run's face, is moved there (or the point appended when the
    run stops short of it)."""
    tol = fd.tol
    R = fd.R
    nL, dL = fd.nL, fd.dL
    for i, ((r, f, _lo, _hi, _m), pts) in enumerate(zip(runs, polys)):
        if pts is None or len(pts) < 2:
            continue
        code = int(R["code"][r])
        if code not in (0, 1):
            continue
        lines = [(R["A"][r], R["U"][r], int(R["e0"][r]) if code == 1 else -1),
                 (fd.P[int(R["e1"][r])], fd.D[int(R["e1"][r])], int(R["e1"][r])),
                 (fd.P[int(R["e2"][r])], fd.D[int(R["e2"][r])], int(R["e2"][r]))]
        for g, (P0, D0, e) in enumerate(lines):
            if e < 0:
                continue
            hp, hq = float(P0 @ nL - dL), float((P0 + D0) @ nL - dL)
            if not (abs(hp - tol) <= 1e-6 * tol or abs(hq - tol) <= 1e-6 * tol) or hp == hq:
                continue  # neither end clipped at the light plane
            c = P0 + (hp / (hp - hq)) * D0  # the crossing (h = 0) on the edge's line
            (Aa, Ua, _), (Ab, Ub, _) = [ln for k, ln in enumerate(lines) if k != g]
            d = np.cross(np.cross(Ua, Aa - c), np.cross(Ub, Ab - c))
            n, cf = fd.faces.N[f], fd.faces.C[f]
            den = float(n @ d)
            if not np.all(np.isfinite(d)) or abs(den) <= 1e-300:
                continue
            x = c + ((cf - float(n @ c)) / den) * d
            if not np.all(np.isfinite(x)) or not _in_face(fd, f, x, 1e-3 * tol):
                continue
            for end, inner in ((0, 1), (-1, -2)):
                dist = float(np.linalg.norm(x - pts[end]))
                if not 0.0 < dist <= 12.0 * tol:
                    continue
                if np.linalg.norm(x - pts[inner]) < dist:  # the run passes x: ends there
                    pts = pts.copy()
                    pts[end] = x
                else:
                    pts = np.vstack([x[None], pts]) if end == 0 else np.vstack([pts, x[None]])
                break
        polys[i] = pts


def _to_face_boundary(fd, runs, polys, joined=frozenset()):
    """End runs on their face's boundary when they stop within ``tol / 2`` of it, in place
    (not the ends in ``joined``: ``(run, end)`` shared with the next face's piece, already
    one point on the edge).
    A run leaving its face ends where bisection between the last sample on the face and
    the first off it stopped, up to ``tol / 4`` inside (``_bisect_batch``); the cells on the
    two sides of the arc then joined round the gap to the face's edge (a floor's border).
    The last chord is extended to the edge (or, where it runs along it, the end is
    projected onto it): a move below the polylines' own deviation bound."""
    tol = fd.tol
    for i, ((_r, f, _lo, _hi, _m), pts) in enumerate(zip(runs, polys)):
        if pts is None or len(pts) < 2:
            continue
        A = fd.faces.points[f]
        E = np.roll(A, -1, axis=0) - A
        L2 = np.maximum(np.einsum("ij,ij->i", E, E), 1e-300)
        for end, inner in ((0, 1), (-1, -2)):
            if (i, end) in joined:
                continue
            x, y = pts[end], pts[inner]
            t = np.clip(np.einsum("ij,ij->i", x - A, E) / L2, 0.0, 1.0)
            F = A + t[:, None] * E
            d = np.linalg.norm(F - x, axis=1)
            j = int(np.argmin(d))
            if not 0.0 < d[j] <= 0.5 * tol:
                continue
            # the chord's line (y -> x) meets the edge's line at y + w (x - y)
            u, e = x - y, E[j]
            n = np.cross(u, e)
            nn = float(n @ n)
            z = F[j]
            if nn > 0.0:
                w = float(np.cross(A[j] - y, e) @ n) / nn
                cand = y + w * u
                te = float((cand - A[j]) @ e) / float(L2[j])
                if np.linalg.norm(cand - x) <= 2.0 * tol and 0.0 <= te <= 1.0:
                    z = cand
            pts = pts.copy()
            pts[end] = z
        polys[i] = pts


def _in_face(fd, f, x, margin):
    """Is ``x`` (on face ``f``'s plane) on the inner side of every edge of the face, or within
    ``margin`` of it? Exact for convex faces; a non-convex face may reject a point inside it
    (:func:`_to_generator_ends` then leaves the run's end where it was)."""
    P = fd.faces.points[f]
    n = fd.faces.N[f]
    E = np.roll(P, -1, axis=0) - P
    side = np.einsum("ij,ij->i", np.cross(E, x - P), np.broadcast_to(n, E.shape)) / np.maximum(
        np.linalg.norm(E, axis=1), 1e-300)
    return bool(np.all(side >= -margin))


def _tag(fd, e):
    a, b = (int(v) for v in fd.verts[e])
    return edge_tag(int(fd.mesh[e]), a, b)


def _faces_batch(fd, rows, S):
    """Receiving faces ``{face: t}`` of the transversals of ranges ``rows`` at ``S``."""
    ok, *line = fd.lines(rows, S)
    H = [{}] * len(rows)
    live = np.flatnonzero(ok)
    if len(live):
        sub = fd.faces_at(ok[live], *(a[live] for a in line))
        for i, h in zip(live.tolist(), sub):
            H[i] = h
    return H


def _x_batch(fd, rows, faces, S):
    """(n, 3) hits of the transversals (ranges ``rows`` at ``S``) with the planes of
    ``faces`` (nan where parallel)."""
    _ok, y, d, *_ = fd.lines(rows, S)
    n, c = fd.faces.N[faces], fd.faces.C[faces]
    dn = np.einsum("ij,ij->i", d, n)
    with np.errstate(divide="ignore", invalid="ignore"):
        return y + ((c - np.einsum("ij,ij->i", y, n)) / dn)[:, None] * d


def _bisect_batch(fd, rows, faces, s_in, s_out):
    """Move each ``s_in`` (its face hit) towards ``s_out`` (not) until the two lines' hits on
    the face's plane are within tol / 4 (all ends at once); returns the last valid s and the
    first invalid one."""
    tol = fd.tol
    s_in, s_out = s_in.astype(np.float64).copy(), s_out.astype(np.float64).copy()
    todo = np.arange(len(rows))
    for _ in range(60):
        if not len(todo):
            break
        r, f = rows[todo], faces[todo]
        X = _x_batch(fd, np.r_[r, r], np.r_[f, f], np.r_[s_in[todo], s_out[todo]])
        xa, xb = X[:len(todo)], X[len(todo):]
        close = np.all(np.isfinite(xa), axis=1) & np.all(np.isfinite(xb), axis=1) & (
            np.linalg.norm(xa - xb, axis=1) <= 0.25 * tol)
        tiny = np.abs(s_out[todo] - s_in[todo]) <= 1e-15
        todo = todo[~(close | tiny)]
        if not len(todo):
            break
        m = 0.5 * (s_in[todo] + s_out[todo])
        H = _faces_batch(fd, rows[todo], m)
        hit = np.array([int(f) in h for f, h in zip(faces[todo].tolist(), H)], dtype=bool)
        s_in[todo[hit]] = m[hit]
        s_out[todo[~hit]] = m[~hit]
    return s_in, s_out


_MAX_HOPS = 16  # faces crossed between two samples by one run (continuations)


def _locate_ends(fd, runs, ends):
    """Locate every run end by bisection and continue runs across receiving faces.

    A run that ends because the line's receiving face changes (``x`` crosses a face's
    boundary, or the line starts hitting another receiver) continues on the faces the line
    hits at the end: when such a face is hit at neither bracketing sample, its run lies
    between the two samples (shorter than a step, which sampling alone misses) and is added
    here; both its ends are bisected (towards the two samples) and its far end is treated
    alike (a run crossing several narrow faces). Ends of runs on different faces that meet
    (hits on the two planes within ``2 tol``, or overlapping runs whose faces both count at
    the mean ``s``: a hit within ``tol / 2`` of a face counts for it, so neighbours overlap,
    along a grazing curve by much more) are joined at the mean of their ``s`` and their polylines
    later share the end point (every cluster of such ends: a piece between two of them
    collapses). Returns the clusters, lists of (run, end), ``end`` 2 = low, 3 = high (the
    run list's slots)."""
    tol = fd.tol
    joins = []
    located = {}  # (run, end) -> (row, face, s)
    # (run, end, row, face, s_in, s_out, known, continue?, gap between two samples)
    pending = [e + (True, (e[2], min(e[4], e[5]), max(e[4], e[5]))) for e in ends]
    spawned = set()  # (gap, face): a gap's piece on a face is found from both its sides
    for _hop in range(_MAX_HOPS):
        if not pending:
            break
        rows = np.array([e[2] for e in pending])
        s_in, s_out = _bisect_batch(fd, rows, np.array([e[3] for e in pending]),
                                    np.array([e[4] for e in pending]), np.array([e[5] for e in pending]))
        for e, s in zip(pending, s_in.tolist()):
            runs[e[0]][e[1]] = s
            located[(e[0], e[1])] = (e[2], e[3], s)
        go = [i for i, e in enumerate(pending) if e[7]]
        Hb = _faces_batch(fd, np.r_[rows[go], rows[go]], np.r_[s_in[go], s_out[go]])
        nxt = []
        for k, i in enumerate(go):
            ri, which, r, f, _si, s_far, known, _c, gap = pending[i]
            h_in, h_out = Hb[k], Hb[len(go) + k]
            for g in sorted((set(h_in) | set(h_out)) - {f} - known):
                if (gap, g) in spawned:
                    continue
                spawned.add((gap, g))
                # g's run starts at this end; no sample hits it
                rj = len(runs)
                s_g = float(s_in[i]) if g in h_in else float(s_out[i])
                runs.append([r, g, s_g, s_g, []])
                joins.append(((ri, which), (rj, 5 - which)))
                s_back = runs[ri][5 - which]  # a sample on f's side of the end, g not hit there
                nxt.append((rj, 5 - which, r, g, s_g, s_back, known, False, gap))
                nxt.append((rj, which, r, g, s_g, s_far, known | {f}, True, gap))
        pending = nxt
    # ends meeting at a face boundary: clusters (union-find) of the joins above, ends on
    # different faces within 2 tol, and overlapping ends whose faces both count at the mean s
    parent = {k: k for k in located}

    def root(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for ka, kb in joins:
        if ka in located and kb in located:
            parent[root(ka)] = root(kb)
    by_row: dict = {}
    for key, (r, f, s) in located.items():
        by_row.setdefault(r, []).append(key + (f, s))
    check = []
    for r, es in by_row.items():
        if len(es) < 2:
            continue
        X = _x_batch(fd, np.full(len(es), r), np.array([e[2] for e in es]), np.array([e[3] for e in es]))
        for a in range(len(es)):
            for b in range(a + 1, len(es)):
                ea, eb = es[a], es[b]
                if ea[2] == eb[2]:
                    continue
                if float(np.linalg.norm(X[a] - X[b])) <= 2.0 * tol:
                    parent[root(ea[:2])] = root(eb[:2])
                elif ea[1] != eb[1]:
                    hi, lo = (ea, eb) if ea[1] == 3 else (eb, ea)
                    if runs[lo[0]][2] <= hi[3] and runs[hi[0]][2] < lo[3] and runs[lo[0]][3] > hi[3]:
                        check.append((r, ea[:2], eb[:2], 0.5 * (ea[3] + eb[3]), ea[2], eb[2]))
    if check:
        Hm = _faces_batch(fd, np.array([c[0] for c in check]), np.array([c[3] for c in check]))
        for (_r, ka, kb, _m, fa, fb), h in zip(check, Hm):
            if fa in h and fb in h:
                parent[root(ka)] = root(kb)
    clusters: dict = {}
    for k in located:
        clusters.setdefault(root(k), []).append(k)
    out = [ks for ks in clusters.values() if len(ks) > 1]
    S = [float(np.mean([located[k][2] for k in ks])) for ks in out]
    _onto_face_edges(fd, out, S, [located[ks[0]][0] for ks in out], [located[ks[0]][1] for ks in out])
    for ks, m in zip(out, S):
        for k in ks:
            runs[k[0]][k[1]] = m
    return out


def _onto_face_edges(fd, clusters, S, rows, faces):
    """Move each cluster's ``S`` (in place) to where ``x`` crosses the nearest boundary edge
    of the face (within ``tol``): the located ends are only ``tol / 4`` from it, farther than
    the arrangement's snap distance, so a piece could stop short of the face's edge and not
    split it. The crossing is bracketed by widening steps and bisected on the signed distance
    of ``x`` from the edge's line (exact, continuous), so the end stays on the conic."""
    tol = fd.tol
    n = len(S)
    if not n:
        return
    rows, faces, S0 = np.array(rows), np.array(faces), np.array(S, dtype=np.float64)
    X = _x_batch(fd, rows, faces, S0)
    A = np.zeros((n, 3))
    E = np.zeros((n, 3))
    ok = np.all(np.isfinite(X), axis=1)
    for i in np.flatnonzero(ok).tolist():
        pts = fd.faces.points[faces[i]]
        a, b = pts, np.roll(pts, -1, axis=0)
        u = b - a
        w = np.clip(np.einsum("ij,ij->i", X[i] - a, u) / np.maximum(np.einsum("ij,ij->i", u, u), 1e-300), 0, 1)
        dist = np.linalg.norm(a + w[:, None] * u - X[i], axis=1)
        k = int(np.argmin(dist))
        if dist[k] > tol:
            ok[i] = False
            continue
        A[i], E[i] = a[k], np.cross(u[k], fd.faces.N[faces[i]])

    def side(s):
        x = _x_batch(fd, rows, faces, s)
        return np.einsum("ij,ij->i", x - A, E)

    f0 = side(S0)
    lo = np.full(n, np.nan)
    hi = np.full(n, np.nan)
    for w in 10.0 ** np.arange(-12.0, -1.0):
        for sg in (-1.0, 1.0):
            s1 = np.clip(S0 + sg * w, 0.0, 1.0)
            f1 = side(s1)
            new = ok & np.isnan(lo) & (np.sign(f1) * np.sign(f0) <= 0) & np.isfinite(f1)
            lo[new], hi[new] = S0[new], s1[new]
    good = ok & np.isfinite(lo)
    if not np.any(good):
        return
    flo = side(np.where(good, lo, S0))
    for _ in range(60):
        m = 0.5 * (lo + hi)
        fm = side(np.where(good, m, S0))
        same = np.sign(fm) == np.sign(flo)
        lo = np.where(good & same, m, lo)
        flo = np.where(good & same, fm, flo)
        hi = np.where(good & ~same, m, hi)
    s_new = np.where(good, 0.5 * (lo + hi), S0)
    Xn = _x_batch(fd, rows, faces, s_new)
    move = good & (np.linalg.norm(Xn - X, axis=1) <= tol)
    for i in np.flatnonzero(move).tolist():
        S[i] = float(s_new[i])


def _polyline_batch(fd, runs):
    """Points x(s) on each run's face plane at its knots, refined until the chordal deviation
    (midpoint test) is below tol / 2; every refinement level of every run in one batch."""
    tol = fd.tol
    X = [dict() for _ in runs]
    segs = []  # (run, a, b)
    ks_r, ks_s = [], []
    for i, (r, f, lo, hi, mid) in enumerate(runs):
        knots = [lo] + [s for s in mid if lo < s < hi] + [hi] if hi > lo else []
        for a, b in zip(knots[:-1], knots[1:]):
            segs.append((i, a, b))
        for s in knots:
            ks_r.append(i)
            ks_s.append(s)
    if ks_r:
        ri = np.array(ks_r)
        P = _x_batch(fd, np.array([runs[i][0] for i in ks_r]), np.array([runs[i][1] for i in ks_r]), np.array(ks_s))
        for i, s, p in zip(ks_r, ks_s, P):
            X[i][s] = p
        del ri
    bad = {i for i in range(len(runs)) if not all(np.all(np.isfinite(p)) for p in X[i].values())}
    done = [[] for _ in runs]
    for _depth in range(30):
        segs = [sg for sg in segs if sg[0] not in bad]
        if not segs:
            break
        mids = np.array([0.5 * (a + b) for _i, a, b in segs])
        XM = _x_batch(fd, np.array([runs[i][0] for i, _a, _b in segs]), np.array([runs[i][1] for i, _a, _b in segs]), mids)
        nxt = []
        for (i, a, b), sm, xm in zip(segs, mids.tolist(), XM):
            xa, xb = X[i][a], X[i][b]
            u = xb - xa
            lu = float(u @ u)
            w = xm - xa
            dev = np.linalg.norm(w - (w @ u) / lu * u) if lu > 0 else np.linalg.norm(w)
            if np.isfinite(dev) and dev > 0.5 * tol and a < sm < b:
                X[i][sm] = xm
                nxt.extend([(i, a, sm), (i, sm, b)])
            else:
                done[i].append((a, b))
        segs = nxt
    for i, a, b in segs:
        done[i].append((a, b))
    out = []
    for i in range(len(runs)):
        if i in bad or not done[i]:
            out.append(None)
            continue
        ss = sorted({a for a, _ in done[i]} | {b for _, b in done[i]})
        out.append(np.array([X[i][s] for s in ss]))
    return out


def drop_shadowed_duplicates(eee: list, others: list, dist: float) -> list:
    """EEE curves minus those running within ``dist`` of curves already kept on the same
    receiving face along their whole length (points and chord midpoints). Near a D1 plane
    the event of an occluder edge nearly parallel to a light edge and that of the light edge
    itself lie a small fraction of the coplanarity tolerance apart (below 0.1 of it on the
    peer scenes): one curve stands for both, and the face splitter is spared two polylines
    crossing at grazing angles. The pipeline passes ``0.2 tol``: an EEE arc running beside a
    VE/EV curve of one of its own edges about one tolerance away is a separate event (the
    thin cell between them has its own backprojection: peer scene ``temple``), kept. ``others`` are kept first, then EEE curves with a light edge, then the
    rest, in order."""
    by_face: dict = {}  # receiver -> [list of (k, 2, 3) segment blocks, concatenation or None]
    for c in others:
        by_face.setdefault(c.receiver, [[], None])[0].append(c.segments())
    order = sorted(range(len(eee)), key=lambda i: (eee[i].generators[0][0] != "light-edge", i))
    keep = [False] * len(eee)
    for i in order:
        c = eee[i]
        entry = by_face.get(c.receiver)
        if entry is not None and entry[0]:
            if entry[1] is None:
                S = np.concatenate(entry[0])
                entry[1] = (S, S.min(axis=1), S.max(axis=1))
            S, lo, hi = entry[1]
            # only the segments whose bounding box comes within ``dist`` of the curve's
            cl, ch = c.points.min(axis=0) - dist, c.points.max(axis=0) + dist
            near = np.all((hi >= cl) & (lo <= ch), axis=1)
            if np.any(near):
                Sn = S[near]
                a, u = Sn[:, 0], Sn[:, 1] - Sn[:, 0]
                q = np.concatenate([c.points, 0.5 * (c.points[:-1] + c.points[1:])])
                w = np.clip(np.einsum("qij,ij->qi", q[:, None, :] - a[None], u)
                            / np.maximum(np.einsum("ij,ij->i", u, u), 1e-300), 0.0, 1.0)
                d = np.linalg.norm(a[None] + w[:, :, None] * u[None] - q[:, None, :], axis=2).min(axis=1)
                if np.all(d <= dist):
                    continue
        keep[i] = True
        entry = by_face.setdefault(c.receiver, [[], None])
        entry[0].append(c.segments())
        entry[1] = None
    return [c for c, k in zip(eee, keep) if k]
