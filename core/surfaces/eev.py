# SPDX-License-Identifier: GPL-3.0-or-later
"""Finding the non-emitter EV surfaces (EEV): an occluder vertex and an occluder edge.

EV and VE wedges (``wedges.py``) pair a light feature with an occluder feature. The
backprojection also changes topology where, seen from ``x``, an occluder *vertex* ``V``
crosses an occluder *edge* ``E`` inside the light: the projection of ``V`` appears on or
leaves the projection of ``E`` [GM90, DF94]. The surface is planar, in the plane of ``V``
and ``E``, and is the fan of lines through ``V`` that meet ``E`` and the light; it is the
limit of an EEE surface when two of the three edges meet at ``V`` (so it carries a D2
discontinuity, like EV/VE). With the light's chord ``A B`` (the plane's intersection with
the light polygon) as reference segment, it is cast exactly like an EV wedge of ``A B``
through ``V`` (``core/cast_wedge.py``), restricted to the rays that meet ``E``:

* **E on the light side of V** (between ``V`` and the light): the discontinuity starts at
  ``V`` and lies beyond it, as for EV;
* **E beyond V**: the line passes the light, then ``V``, then ``E``; the discontinuity
  lies beyond ``E`` (``Wedge.beyond_edge``), and anything between ``V`` and ``E`` hides it.

An edge crossing the line through ``V`` parallel to the chord is split there into its two
parts (one of each kind).

Silhouette conditions: ``V`` as for EV (``silhouette.py``: an incident edge is a silhouette
along the ray; an s-range of the chord), ``E`` as for VE (its faces on one side of the
plane). ``V`` must not be an endpoint of ``E`` (then every line through ``V`` meets ``E``:
that is the face-plane D1 or the EV surface of the edge itself). Wedges whose generator
points lie on a D1 plane are absorbed exactly like EV/VE wedges.

Cost: the candidate pairs are every (vertex, edge) of the occluders in front of the light,
O(V E k) filtered in numpy blocks (plane cuts the light; edge silhouette; the lines through
``V`` meeting ``E`` meet the chord); the vertex silhouette ranges are computed only for the
survivors.
"""

from __future__ import annotations

import numpy as np

from ..curves import CurveKind
from .d1 import incidence_extents
from .edges import edge_table
from .silhouette import VertexStars, silhouette_ranges_many

__all__ = ["find_eev_wedges"]

_BLOCK = 200_000  # pairs per numpy block


def _cross_dot(a, b, n):
    """(a x b) . n, row-wise."""
    return np.einsum("ij,ij->i", np.cross(a, b), n)


class _VertexData:
    """Candidate vertices (in front of the light, used by a face) of every occluder: mesh,
    index, position, incident faces; the vertex stars of each mesh (``silhouette.py``)."""

    def __init__(self, scene, tol, front_h):
        self.mesh, self.vid, self.pos, self.faces, self.stars = [], [], [], [], {}
        for mid, mesh in scene.occluders():
            if not mesh.face_count:
                continue
            X = mesh.vertices
            face_of = np.repeat(np.arange(mesh.face_count), np.diff(mesh.face_offsets))
            per = {}
            for c, f in zip(mesh.face_indices.tolist(), face_of.tolist()):
                per.setdefault(c, set()).add(f)
            front = front_h(X) > tol
            for v in sorted(per):
                if front[v]:
                    self.mesh.append(mid)
                    self.vid.append(v)
                    self.pos.append(X[v])
                    self.faces.append(tuple(sorted(per[v])))
            self.stars[mid] = VertexStars(mesh, mid)
        self.pos = np.array(self.pos).reshape(-1, 3)
        self.mesh = np.array(self.mesh, dtype=np.int64)
        self.vid = np.array(self.vid, dtype=np.int64)


class _EdgeData:
    """Per candidate edge: clipped endpoints, vertex ids, incident faces, interior
    directions scaled by the faces' reach (padded to the largest valence)."""

    def __init__(self, scene, tol, front_h):
        mesh_l, verts_l, P_l, Q_l, W_l, faces_l = [], [], [], [], [], []
        vmax = 1
        for mid, mesh in scene.occluders():
            if not mesh.face_count:
                continue
            t = edge_table(mesh, mid)
            if not t.count:
                continue
            reach = incidence_extents(mesh, t)
            hp, hq = front_h(t.p), front_h(t.q)
            val = t.valence()
            off = t.face_offsets
            Wi = t.interior * reach[:, None]
            keep = (hp > tol) | (hq > tol)
            # An interior edge between two coplanar faces is never a silhouette.
            two = np.flatnonzero(keep & (val == 2))
            w0, w1 = Wi[off[two]], Wi[off[two] + 1]
            u = (w0 / np.maximum(np.linalg.norm(w0, axis=1), 1e-300)[:, None]
                 + w1 / np.maximum(np.linalg.norm(w1, axis=1), 1e-300)[:, None])
            keep[two[np.linalg.norm(u, axis=1) < 1e-9]] = False
            P, Q = t.p.copy(), t.q.copy()
            with np.errstate(divide="ignore", invalid="ignore"):
                lo = keep & (hp < tol)
                P[lo] = P[lo] + ((tol - hp[lo]) / (hq[lo] - hp[lo]))[:, None] * (Q[lo] - P[lo])
                lq = keep & ~(hp < tol) & (hq < tol)
                Q[lq] = Q[lq] + ((tol - hq[lq]) / (hp[lq] - hq[lq]))[:, None] * (P[lq] - Q[lq])
            keep &= np.linalg.norm(Q - P, axis=1) > tol
            es = np.flatnonzero(keep)
            if not len(es):
                continue
            vmax = max(vmax, int(val[es].max()))
            mesh_l.append(np.full(len(es), mid, dtype=np.int64))
            verts_l.append(t.verts[es])
            P_l.append(P[es])
            Q_l.append(Q[es])
            W_l.append((Wi, off, val, es))
            faces = t.faces.tolist()
            ol = off.tolist()
            faces_l.extend(tuple(sorted(set(faces[ol[e]:ol[e + 1]]))) for e in es.tolist())
        self.mesh = np.concatenate(mesh_l) if mesh_l else np.zeros(0, dtype=np.int64)
        self.verts = np.concatenate(verts_l).astype(np.int64) if verts_l else np.zeros((0, 2), dtype=np.int64)
        self.P = np.concatenate(P_l) if P_l else np.zeros((0, 3))
        self.Q = np.concatenate(Q_l) if Q_l else np.zeros((0, 3))
        self.faces = faces_l
        self.W = np.zeros((len(self.P), vmax, 3))
        row = 0
        for Wi, off, val, es in W_l:
            for k in range(int(val[es].max())):
                has = val[es] > k
                self.W[row + np.flatnonzero(has), k] = Wi[off[es[has]] + k]
            row += len(es)


def _chords(Lv, Vp, n, tol):
    """Per pair: does the plane (through Vp, unit normal n) cut the light, and its chord."""
    d = n @ Lv.T - np.einsum("pj,pj->p", Vp, n)[:, None]  # (pairs, k) signed distances
    cut = (d.max(axis=1) > tol) & (d.min(axis=1) < -tol)
    pos = d > 0
    k = Lv.shape[0]
    nxt = np.roll(np.arange(k), -1)
    cross = pos != pos[:, nxt]
    A = np.zeros((len(n), 3))
    B = np.zeros((len(n), 3))
    rows = np.flatnonzero(cut)
    if len(rows):
        cr = cross[rows]
        # exactly two crossing edges for a convex polygon: the first and the last True
        i0 = np.argmax(cr, axis=1)
        i1 = k - 1 - np.argmax(cr[:, ::-1], axis=1)
        for out, ii in ((A, i0), (B, i1)):
            di, dj = d[rows, ii], d[rows, nxt[ii]]
            t = di / (di - dj)
            out[rows] = Lv[ii] + t[:, None] * (Lv[nxt[ii]] - Lv[ii])
        cut[rows] &= np.linalg.norm(B[rows] - A[rows], axis=1) > tol
    return cut, A, B


def _s_range(z0, z1, V, A, B, n, pole0, pole1):
    """s-range (lo, hi) of the central projection from V of the part z0 z1 onto line A B,
    row-wise; ``pole*`` marks an end on the line through V parallel to A B (s infinite)."""
    u = B - A
    with np.errstate(divide="ignore", invalid="ignore"):
        s = []
        mid = 0.5 * (z0 + z1)
        den_mid = _cross_dot(np.broadcast_to(u, mid.shape), mid - V, n)
        for z, pole in ((z0, pole0), (z1, pole1)):
            den = _cross_dot(np.broadcast_to(u, z.shape), z - V, n)
            num = -_cross_dot(A - V, z - V, n)
            val = num / den
            inf = np.sign(num) * np.sign(den_mid) * np.inf
            s.append(np.where(pole, inf, val))
    return np.minimum(s[0], s[1]), np.maximum(s[0], s[1])


def find_eev_wedges(scene, tol, front_h, counts) -> list:
    """Every EEV wedge passing the silhouette conditions (module docstring)."""
    from .wedges import Wedge

    Lv = scene.light.vertices
    vd = _VertexData(scene, tol, front_h)
    ed = _EdgeData(scene, tol, front_h)
    nv, ne = len(vd.pos), len(ed.P)
    counts["eev_candidates"] = nv * ne
    out = []
    if not nv or not ne:
        return out
    # Prefilter: the plane through V and E cuts the light only if the light's vertices lie
    # on both sides of it; the side of L_k is the sign of det(V - L_k, P - L_k, Q - L_k),
    # affine in V: one matrix product per light vertex for all pairs. (Exact zeros and
    # rounding are far below the tolerance the exact test below applies.)
    Ck = [np.cross(ed.P - L, ed.Q - L) for L in Lv]
    bk = [C @ L for C, L in zip(Ck, Lv)]
    vblock = max(1, 5 * _BLOCK // ne)
    for v0 in range(0, nv, vblock):
        Vb = vd.pos[v0:v0 + vblock]
        smax = smin = None
        for C, b in zip(Ck, bk):
            side = Vb @ C.T - b
            smax = side if smax is None else np.maximum(smax, side)
            smin = side if smin is None else np.minimum(smin, side)
        vi, ei = np.nonzero((smax > 0) & (smin < 0))
        vi = vi + v0
        # V must not be an endpoint of E
        same = vd.mesh[vi] == ed.mesh[ei]
        inc = same & ((ed.verts[ei, 0] == vd.vid[vi]) | (ed.verts[ei, 1] == vd.vid[vi]))
        V, P, Q = vd.pos[vi], ed.P[ei], ed.Q[ei]
        nrm = np.cross(Q - P, V - P)
        ln = np.linalg.norm(nrm, axis=1)
        ok = ~inc & (ln > tol * np.linalg.norm(Q - P, axis=1))
        vi, ei, V, P, Q, nrm, ln = (x[ok] for x in (vi, ei, V, P, Q, nrm, ln))
        n = nrm / ln[:, None]
        # E silhouette: its faces on one side of the plane
        r = np.einsum("pij,pj->pi", ed.W[ei], n)
        sil = ~(np.any(r > tol, axis=1) & np.any(r < -tol, axis=1))
        vi, ei, V, P, Q, n = (x[sil] for x in (vi, ei, V, P, Q, n))
        cut, A, B = _chords(Lv, V, n, tol)
        vi, ei, V, P, Q, n, A, B = (x[cut] for x in (vi, ei, V, P, Q, n, A, B))
        if not len(vi):
            continue
        # split E at the line through V parallel to the chord: light-side / beyond parts
        u = B - A
        sig = np.sign(_cross_dot(u, A - V, n))
        hp = sig * _cross_dot(u, P - V, n)
        hq = sig * _cross_dot(u, Q - V, n)
        split = (hp > 0) != (hq > 0)
        lam = np.where(split, hp / np.where(split, hp - hq, 1.0), 0.0)
        Z = P + lam[:, None] * (Q - P)
        for beyond in (False, True):
            inP = (hp > 0) != beyond
            inQ = (hq > 0) != beyond
            has = inP | inQ
            z0 = np.where(inP[:, None], P, Z)
            z1 = np.where(inQ[:, None], Q, Z)
            pole0 = ~inP & split
            pole1 = ~inQ & split
            lo, hi = _s_range(z0, z1, V, A, B, n, pole0, pole1)
            lo, hi = np.maximum(lo, 0.0), np.minimum(hi, 1.0)
            good = has & (hi - lo > 1e-12) & (np.linalg.norm(z1 - z0, axis=1) > tol)
            goods = np.flatnonzero(good)
            gm = vd.mesh[vi[goods]]
            ranges = {}
            for mid in np.unique(gm).tolist():
                js = goods[gm == mid]
                for j, rng in zip(js.tolist(), silhouette_ranges_many(vd.stars[mid], vd.vid[vi[js]], V[js],
                                                                      A[js], B[js])):
                    ranges[j] = rng
            lo_l, hi_l = lo.tolist(), hi.tolist()
            for j in goods.tolist():
                k = int(vi[j])
                rng = [(max(a, lo_l[j]), min(b, hi_l[j])) for a, b in ranges[j]]
                rng = [x for x in rng if x[1] - x[0] > 1e-12]
                if not rng:
                    continue
                e = int(ei[j])
                out.append(Wedge(CurveKind.EEV, -1, int(vd.mesh[k]), (int(vd.vid[k]),), V[j].copy(),
                                 np.array([A[j], B[j]]), n[j].copy(), float(n[j] @ V[j]), vd.faces[k],
                                 tuple(rng), edge_mesh=int(ed.mesh[e]),
                                 edge=tuple(int(x) for x in ed.verts[e]),
                                 edge_points=np.array([z0[j], z1[j]]), edge_faces=ed.faces[e],
                                 beyond_edge=beyond))
    return out
