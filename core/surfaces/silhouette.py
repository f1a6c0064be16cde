# SPDX-License-Identifier: GPL-3.0-or-later
"""Silhouette vertices along a fan of rays: the extremality condition of EV and EEV wedges.

A vertex ``V`` of an occluder is a vertex of the occluders' outline seen along direction
``d`` exactly when one of its incident edges is a *silhouette edge* for ``d``: its two
faces lie on the same side of the plane through the edge and ``d`` (one faces the viewer,
one faces away), or the edge is a boundary edge (one face; more than two count the same).
Only then does the projection of ``V`` have a corner, and only then does the backprojection
change topology when ``V``'s projection crosses a light edge (EV) or an occluder edge
(EEV). This holds for convex corners (where it is the classical "all incident edges on one
side of the wedge plane", or the line missing the solid) and for saddle and reflex ones
(a window corner seen from below: the line through ``V`` passes between solid parts on
both sides, yet ``V`` is a corner of the hole's outline).

Along a wedge the ray direction is ``d(s) = V - (a + s (b - a))`` for ``s`` in [0, 1]
(``a b`` a light edge or the light's chord). For an edge ``V -> W`` with interior
directions ``w1, w2`` (``edges.py``, winding-independent), the side of face ``k`` is
``f_k(s) = w_k . ((W - V) x d(s))``, affine in ``s``; the edge is *not* a silhouette where
``f_1 f_2 < 0``. The vertex is a silhouette on the complement of the intersection of those
sets over its edges: a union of intervals bounded by the roots of the ``f_k``, found by
testing the midpoints of the elementary intervals between roots. The open "not a
silhouette" intervals are shrunk by ``1e-9`` at each end: a face seen edge-on counts as
a silhouette (a spare curve is harmless, a missing one is a mixed cell).
"""

from __future__ import annotations

import numpy as np

from .edges import edge_table

__all__ = ["VertexStars", "silhouette_ranges", "silhouette_ranges_many"]

_SHRINK = 1e-9


class VertexStars:
    """For every vertex of a mesh: its incident two-face edges (other endpoint, the two
    interior directions) and whether it lies on a boundary / non-manifold edge."""

    def __init__(self, mesh, mesh_id=0):
        t = edge_table(mesh, mesh_id)
        n = len(mesh.vertices)
        self.boundary = np.zeros(n, dtype=bool)
        val = t.valence()
        star = [[] for _ in range(n)]
        for e in range(t.count):
            a, b = (int(x) for x in t.verts[e])
            if val[e] != 2:
                self.boundary[a] = self.boundary[b] = True
                continue
            sl = t.incidences(e)
            w1, w2 = t.interior[sl]
            star[a].append((b, w1, w2))
            star[b].append((a, w1, w2))
        X = mesh.vertices
        # CSR form of the stars (for silhouette_ranges_many).
        counts = np.array([len(s) for s in star], dtype=np.int64)
        self.star_offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        flat = [t for s in star for t in s]
        self.star_other = np.array([o for o, _, _ in flat], dtype=np.int64)
        self.star_vertex = np.repeat(np.arange(n), counts)
        self.star_w1 = np.array([w for _, w, _ in flat]).reshape(-1, 3)
        self.star_w2 = np.array([w for _, _, w in flat]).reshape(-1, 3)
        self.star_edge = (X[self.star_other] - X[self.star_vertex]) if len(flat) else np.zeros((0, 3))
        self.other = []
        self.w1 = []
        self.w2 = []
        for v in range(n):
            if star[v]:
                self.other.append(X[[o for o, _, _ in star[v]]] - X[v])
                self.w1.append(np.array([w for _, w, _ in star[v]]))
                self.w2.append(np.array([w for _, _, w in star[v]]))
            else:
                self.other.append(np.zeros((0, 3)))
                self.w1.append(np.zeros((0, 3)))
                self.w2.append(np.zeros((0, 3)))


def silhouette_ranges(stars: VertexStars, v: int, V, a, b) -> list:
    """Sorted disjoint s-ranges of [0, 1] where vertex ``v`` (at ``V``) is a silhouette
    vertex along ``d(s) = V - (a + s (b - a))`` (module docstring)."""
    return silhouette_ranges_many(stars, [v], np.reshape(V, (1, 3)), np.reshape(a, (1, 3)),
                                  np.reshape(b, (1, 3)))[0]


def silhouette_ranges_many(stars: VertexStars, vs, V, a, b) -> list:
    """:func:`silhouette_ranges` for many rows at once: vertex ``vs[i]`` at ``V[i]`` along
    the fan of ``a[i] b[i]`` (``a``, ``b``: (n, 3), or (3,) for all rows). The affine side
    functions of every star edge are computed with numpy in one pass; the interval logic
    runs per row on Python floats."""
    vs = np.asarray(vs, dtype=np.int64)
    n = len(vs)
    V = np.asarray(V, dtype=np.float64).reshape(n, 3)
    a = np.broadcast_to(np.asarray(a, dtype=np.float64), (n, 3))
    b = np.broadcast_to(np.asarray(b, dtype=np.float64), (n, 3))
    out = [[(0.0, 1.0)] for _ in range(n)]
    if not n:
        return out
    lo_i, hi_i = stars.star_offsets[vs], stars.star_offsets[vs + 1]
    todo = np.flatnonzero(~stars.boundary[vs] & (hi_i > lo_i))
    if not len(todo):
        return out
    cnt = (hi_i - lo_i)[todo]
    off = np.concatenate([[0], np.cumsum(cnt)]).astype(np.int64)
    row = np.repeat(np.arange(len(todo)), cnt)
    idx = lo_i[todo][row] + (np.arange(int(off[-1])) - off[row])
    E = stars.star_edge[idx]
    r = todo[row]
    m0 = np.cross(E, V[r] - a[r])
    m1 = np.cross(E, b[r] - a[r])
    w1, w2 = stars.star_w1[idx], stars.star_w2[idx]
    al1 = np.einsum("ij,ij->i", w1, m0).tolist()
    be1 = np.einsum("ij,ij->i", w1, m1).tolist()
    al2 = np.einsum("ij,ij->i", w2, m0).tolist()
    be2 = np.einsum("ij,ij->i", w2, m1).tolist()
    off = off.tolist()
    for t, i in enumerate(todo.tolist()):
        k0, k1 = off[t], off[t + 1]
        A1, B1, A2, B2 = al1[k0:k1], be1[k0:k1], al2[k0:k1], be2[k0:k1]
        roots = {0.0, 1.0}
        for al, be in ((A1, B1), (A2, B2)):
            for x, y in zip(al, be):
                if y != 0:
                    q = x / y
                    if 0 < q < 1:
                        roots.add(q)
        roots = sorted(roots)
        sil = []
        for lo, hi in zip(roots[:-1], roots[1:]):
            if hi - lo <= 2 * _SHRINK:
                continue
            s = 0.5 * (lo + hi)
            # blocked: no incident edge is a silhouette
            if not all((x1 - s * y1) * (x2 - s * y2) < 0 for x1, y1, x2, y2 in zip(A1, B1, A2, B2)):
                sil.append((lo, hi))
        # grow the silhouette ranges into the neighbouring non-silhouette ones by _SHRINK
        res = []
        for lo, hi in sil:
            lo, hi = max(0.0, lo - _SHRINK), min(1.0, hi + _SHRINK)
            if res and lo <= res[-1][1]:
                res[-1] = (res[-1][0], max(res[-1][1], hi))
            else:
                res.append((lo, hi))
        out[i] = res
    return out
