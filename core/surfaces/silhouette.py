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

__all__ = ["VertexStars", "silhouette_ranges"]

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
    if stars.boundary[v] or not len(stars.other[v]):
        return [(0.0, 1.0)]
    E = stars.other[v]
    m0 = np.cross(E, V - a)
    m1 = np.cross(E, b - a)
    al1 = np.einsum("ij,ij->i", stars.w1[v], m0)
    be1 = np.einsum("ij,ij->i", stars.w1[v], m1)
    al2 = np.einsum("ij,ij->i", stars.w2[v], m0)
    be2 = np.einsum("ij,ij->i", stars.w2[v], m1)
    roots = [0.0, 1.0]
    for al, be in ((al1, be1), (al2, be2)):
        nz = be != 0
        r = al[nz] / be[nz]
        roots.extend(r[(r > 0) & (r < 1)].tolist())
    roots = sorted(set(roots))
    sil = []
    for lo, hi in zip(roots[:-1], roots[1:]):
        if hi - lo <= 2 * _SHRINK:
            continue
        s = 0.5 * (lo + hi)
        f1 = al1 - s * be1
        f2 = al2 - s * be2
        blocked = bool(np.all(f1 * f2 < 0))  # no incident edge is a silhouette
        if not blocked:
            sil.append([lo, hi])
    # grow the silhouette ranges into the neighbouring non-silhouette ones by _SHRINK
    out = []
    for lo, hi in sil:
        lo, hi = max(0.0, lo - _SHRINK), min(1.0, hi + _SHRINK)
        if out and lo <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], hi))
        else:
            out.append((lo, hi))
    return out
