# SPDX-License-Identifier: GPL-3.0-or-later
"""Horizon-vertex VE events (HVE): where the receiver's own plane clips the light.

A receiving face sees only the part of the light in front of its plane. When that plane
``P`` cuts the light, the clipped light has two *horizon vertices* ``H``: the points where
``P`` crosses the light's boundary. They are light vertices like any other for the
backprojection (core/visibility.py clips the light to the horizon), so an occluder edge
``E`` whose projection crosses ``H`` changes the topology (VE, with ``H`` as the light
vertex). Seen from a point ``x`` of the face, ``H`` lies in ``P`` and so does ``x``: the line
``x H`` lies in ``P`` and meets ``E`` only where ``E`` pierces ``P``, at ``z``. The event
curve on the face is therefore the half-line from ``z`` away from ``H`` (in ``P``), where

* ``E`` pierces ``P`` (its ends more than the evaluator's tolerance ``tol / 10`` on either
  side; the plane cuts the light by the same rule) or leaves it from one end (``z`` is then
  that end: an edge leaving a vertex of the receiving face on a self-shadowing surface), ``z`` lies in
  front of the light's plane, and ``E`` is a silhouette for the plane through ``H`` and
  ``E`` (its faces on one side of it, the VE rule of ``wedges.py``);
* nothing blocks the segment ``H z`` and, beyond ``z``, the part of the half-line up to
  ``x`` (first hits found with a BVH ray cast over the occluders; the ray lies in ``P``, so
  only faces crossing ``P`` strictly block it: ``E``'s own faces, the receiver's own face,
  coplanar faces and neighbours meeting ``P`` along an edge are grazed);
* the half-line is clipped to the receiving face.

A flat face has no other horizon events: a vertex ``V`` would have to lie in ``P`` for its
projection to cross the horizon line. Only faces whose plane cuts the light are examined
(none on a floor under a ceiling light), and only the edges piercing that plane.
"""

from __future__ import annotations

import numpy as np

from .._mathutils import Vector, bvhtree
from ..curves import Curve, CurveKind, edge as edge_tag
from .edges import edge_table, incidence_reach

__all__ = ["find_horizon_curves", "horizon_vertex"]


def horizon_vertex(mesh: int, face: int, i: int) -> tuple:
    """Generator tag: the horizon vertex on light edge ``i`` of receiver face ``(mesh, face)``."""
    return ("horizon-vertex", int(mesh), int(face), int(i))


class _Occluders:
    """Every occluder face in one BVH, their planes, and every occluder edge with its
    faces' interior directions scaled by reach (padded to the largest valence)."""

    def __init__(self, scene):
        verts, polys, self.owner = [], [], []
        P, Q, W, emesh, everts, efaces = [], [], [], [], [], []
        base = 0
        for mid, mesh in scene.occluders():
            if not mesh.face_count:
                continue
            verts.extend(mesh.vertices.tolist())
            for f in range(mesh.face_count):
                polys.append((mesh.face(f) + base).tolist())
                self.owner.append((mid, f))
            base += len(mesh.vertices)
            t = edge_table(mesh, mid)
            reach = incidence_reach(mesh, t)
            for e in range(t.count):
                sl = t.incidences(e)
                P.append(t.p[e])
                Q.append(t.q[e])
                W.append(t.interior[sl] * reach[sl, None])
                emesh.append(mid)
                everts.append(tuple(int(v) for v in t.verts[e]))
                efaces.append(frozenset((mid, int(f)) for f in t.faces[sl].tolist()))
        self.tree = bvhtree.BVHTree.FromPolygons(verts, polys) if polys else None
        V = np.array(verts).reshape(-1, 3)
        self.face_points = [V[p] for p in polys]
        self.P = np.array(P).reshape(-1, 3)
        self.Q = np.array(Q).reshape(-1, 3)
        vmax = max((len(w) for w in W), default=1)
        self.W = np.zeros((len(W), vmax, 3))
        for i, w in enumerate(W):
            self.W[i, :len(w)] = w
        self.emesh, self.everts, self.efaces = emesh, everts, efaces

    def first_hit(self, origin, d, dist, skip, plane, tol):
        """Distance along unit ``d`` (a direction in ``plane = (n, c)``) to the first face
        not in ``skip`` that crosses the plane strictly, or ``dist`` if none before it."""
        if self.tree is None:
            return dist
        n, c = plane
        o = np.asarray(origin, dtype=np.float64)
        travelled = 0.0
        while travelled < dist:
            loc, _nrm, idx, hd = self.tree.ray_cast(Vector(o.tolist()), Vector(d.tolist()), dist - travelled)
            if loc is None:
                return dist
            travelled += hd
            owner = self.owner[idx]
            # The ray lies in the plane: only a face crossing the plane strictly blocks it;
            # one that touches it from one side (the receiver's own and coplanar faces, a
            # neighbour meeting it along an edge) is grazed.
            sd = self.face_points[idx] @ n - c
            if owner not in skip and sd.max() > tol and sd.min() < -tol:
                return travelled
            step = max(tol, 1e-9)
            o = np.array(loc[:]) + step * d
            travelled += step
        return dist


def _clip_ray(z, d, poly2, to2d):
    """Parameters [t0, t1] (t >= 0) of the ray z + t d inside the polygon (2D, closed)."""
    zz, dd = to2d(z), to2d(z + d) - to2d(z)
    ts = [0.0]
    k = len(poly2)
    for i in range(k):
        a, b = poly2[i], poly2[(i + 1) % k]
        e = b - a
        den = dd[0] * e[1] - dd[1] * e[0]
        if abs(den) < 1e-300:
            continue
        w = a - zz
        t = (w[0] * e[1] - w[1] * e[0]) / den
        s = (w[0] * dd[1] - w[1] * dd[0]) / den
        if t > 0 and -1e-12 <= s <= 1 + 1e-12:
            ts.append(float(t))
    ts = sorted(set(ts))
    out = []
    for t0, t1 in zip(ts[:-1], ts[1:]):
        m = zz + 0.5 * (t0 + t1) * dd
        if _inside(poly2, m):
            out.append((t0, t1))
    return out


def _inside(poly2, p) -> bool:
    c = False
    k = len(poly2)
    for i in range(k):
        a, b = poly2[i], poly2[(i + 1) % k]
        if (a[1] > p[1]) != (b[1] > p[1]):
            x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            if x > p[0]:
                c = not c
    return c


def find_horizon_curves(scene, tol: float) -> list:
    """Every HVE curve on the receivers (module docstring)."""
    light = scene.light
    Lv = light.vertices
    k = len(Lv)
    nL, dL = light.normal, light.offset
    # The receiver's horizon is the evaluator's: light and occluder vertices within its
    # tolerance (1e-6 R = tol / 10) of the face plane are on it, the rest cut or pierce it.
    htol = 0.1 * tol
    occ = None
    out = []
    for mid, mesh in scene.receivers():
        if not mesh.face_count:
            continue
        nrm = mesh.face_normals()
        first = mesh.vertices[mesh.face_indices[mesh.face_offsets[:-1]]]
        off = np.einsum("ij,ij->i", nrm, first)
        S = Lv @ nrm.T - off  # (k, F)
        cut = np.flatnonzero((S.max(axis=0) > htol) & (S.min(axis=0) < -htol) & (np.linalg.norm(nrm, axis=1) > 0))
        if not len(cut):
            continue
        if occ is None:
            occ = _Occluders(scene)
            if not len(occ.P):
                return out
        for f in cut.tolist():
            n, c = nrm[f], float(off[f])
            s = S[:, f]
            a = occ.P @ n - c
            b = occ.Q @ n - c
            # edges crossing the plane, and edges with one end on it (an edge leaving a vertex
            # of the receiving face, as on a self-shadowing surface)
            on_a, on_b = np.abs(a) <= htol, np.abs(b) <= htol
            cross = ((a > htol) & (b < -htol)) | ((a < -htol) & (b > htol))
            pierce = np.flatnonzero(cross | (on_a ^ on_b))
            if not len(pierce):
                continue
            t = np.where(on_a[pierce], 0.0, np.where(on_b[pierce], 1.0,
                         a[pierce] / np.where(cross[pierce], a[pierce] - b[pierce], 1.0)))
            Z = occ.P[pierce] + t[:, None] * (occ.Q[pierce] - occ.P[pierce])
            front = Z @ nL - dL > tol
            pierce, Z = pierce[front], Z[front]
            if not len(pierce):
                continue
            pts = mesh.face_points(f)
            axis = np.zeros(3)
            axis[int(np.argmin(np.abs(n)))] = 1.0
            e1 = np.cross(n, axis)
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(n, e1)

            def to2d(p, o=pts[0], e1=e1, e2=e2):
                r = np.asarray(p) - o
                return np.array([r @ e1, r @ e2])

            poly2 = [to2d(p) for p in pts]
            for i in range(k):
                j = (i + 1) % k
                if abs(s[i]) <= htol or abs(s[j]) <= htol or (s[i] > 0) == (s[j] > 0):
                    continue
                H = Lv[i] + s[i] / (s[i] - s[j]) * (Lv[j] - Lv[i])
                for e, z in zip(pierce.tolist(), Z):
                    d = z - H
                    L_hz = float(np.linalg.norm(d))
                    if L_hz <= tol:
                        continue
                    d = d / L_hz
                    d -= (d @ n) * n  # exactly in the plane
                    d /= np.linalg.norm(d)
                    spans = _clip_ray(z, d, poly2, to2d)
                    if not spans:
                        continue
                    # E silhouette for the plane through H and E
                    m = np.cross(z - H, occ.Q[e] - occ.P[e])
                    lm = np.linalg.norm(m)
                    if lm <= 0:
                        continue
                    r = occ.W[e] @ (m / lm)
                    if np.any(r > tol) and np.any(r < -tol):
                        continue
                    skip = occ.efaces[e]
                    # H z unobstructed (from just beside H to just before z)
                    if occ.first_hit(H + tol * d, d, L_hz - 2 * tol, skip, (n, c), tol) < L_hz - 2 * tol:
                        continue
                    t_end = spans[-1][1]
                    block = occ.first_hit(z + tol * d, d, t_end, skip, (n, c), tol) + tol
                    gens = (horizon_vertex(mid, f, i), edge_tag(occ.emesh[e], *occ.everts[e]))
                    for t0, t1 in spans:
                        t1 = min(t1, block)
                        t0 = max(t0, tol)
                        if t1 - t0 > tol:
                            out.append(Curve(CurveKind.HVE, np.array([z + t0 * d, z + t1 * d]), (mid, f), gens))
    return out
