# SPDX-License-Identifier: GPL-3.0-or-later
"""D0 (contact) discontinuity curves: where an occluder touches or penetrates a receiver.

Irradiance itself jumps across these curves: they are the zeroth-order (D0) class of
Heckbert's discontinuity meshing [Hec91, Hec92a], cited in paper §1 (the paper itself
treats D1). They come from objects in contact, not from the light, so they are found from
geometry alone.

For every receiving face ``R`` (mesh with ``receiver=True``) and every face ``F`` of a
*different* mesh with ``occluder=True`` that crosses or touches it, the curve on ``R`` is:

* **crossing / touching planes** (``F`` not in ``R``'s plane): the part of the line
  ``plane(R) ∩ plane(F)`` lying inside *both* closed polygons. This covers penetration
  (a cube sunk into a floor), a face standing on ``R`` along one of its edges (a box's side
  face: its bottom edge), and an edge resting on ``R`` (a cube tilted onto an edge).
  Non-convex faces are handled: the line is cut at every vertex on it and every edge
  crossing, and each piece is kept when its midpoint is inside both polygons.
* **coincident faces** (``F`` lies in ``R``'s plane): the boundary of ``F ∩ R``, i.e. the
  edges of ``F`` clipped to ``R``. Edges of ``F`` whose neighbouring face of the same mesh
  continues in the plane (a subdivided box bottom) bound no contact region and are
  skipped; ``R``'s own boundary edges inside ``F`` are mesh edges already and are not
  emitted.
* **touching over an area** (``F`` not in ``R``'s plane, not passing through the slab
  ``|distance to plane(R)| <= tol``, but inside that slab over a region wider than
  ``_AREA = 4`` tolerances across its level lines: a lid resting on one edge and tilted by
  a little more than ``tol`` over its length), in addition to the crossing line: the
  boundary of that *contact region* (the part of ``F`` inside the slab, projected onto
  ``R`` and clipped to ``R``), i.e. the pieces of ``F``'s edges inside the slab (skipping
  edges across which a face of ``F``'s mesh continues the contact on the other side: it
  lies in the plane, or touches it over an area itself) and the iso-line where ``F``
  leaves the slab (distance exactly ``tol``). Inside such a region the occluder is within
  the tolerance of the receiver, where the other curves stop (casting stays ``tol`` clear
  of generators, ``core/cast_wedge.py``): the VE curves of ``F``'s lifted edges start
  inside the region and cross its iso-line, so the lit and the shadowed sides of them no
  longer join through the gap between their ends and the crossing line (the thin wall of
  the peer scene ``wall``, whose bottom is lifted by 16 tolerances and touches the floor
  only at its ends). Below ``_AREA`` tolerances the region's boundary would lie within the
  pipeline's endpoint-merging distance (4 tolerances, ``core/pipeline.py``) of the
  crossing line, where the ends of the other curves are merged onto it anyway. Two faces
  of one mesh meeting at a vertex position (neighbours across an unwelded seam) get no
  such boundary, as neighbours sharing a vertex are not paired.

If both meshes are receivers (and both occluders), each receives its own curve on its own
face. Within one mesh (a joined object, an OBJ group holding several boxes) faces that share
no vertex are paired too, so parts of one object touching each other give contact curves;
neighbouring faces of one mesh meet along their common edge by construction and are not
paired.

A box standing on a floor yields the footprint twice (bottom face coincident, side faces
touching along the bottom edges): per receiving face, collinear segments that overlap or
abut (within ``tol``) are merged into one, so each piece of contact curve is emitted once;
a merged curve lists all its generating faces. Curve points are projected onto the
receiving face's plane (a move of at most ``tol``).

Pieces lying along the receiving face's own boundary (a box edge exactly on a grid line
of a subdivided floor) are kept, on each face sharing that edge: the jump is there, and a
consumer that shares vertices across the edge needs to know it.

Geometry that is on the unlit side of a receiver is not filtered out: contact is purely
geometric here, an extra D0 curve only adds an edge to the mesh.

Tolerance policy
----------------
``tol`` defaults to :func:`core.surfaces.d1.coplanarity_tolerance` (``1e-5`` times the
larger of the scene diameter and the largest coordinate). A vertex within ``tol`` of a
plane is *on* it; a face all of whose vertices are on the other face's plane is
*coincident*; points within ``tol`` of a polygon (in its plane) are inside it; curve pieces
not longer than ``tol`` are dropped. So float32-rounded and rigidly rotated inputs (errors
~1e-7 relative) give the same curves as exact ones: a box resting on a floor stays a
contact, not a sliver penetration or a miss. Geometry off by more than ``tol`` is treated
as what it is (a real, shallow penetration or a real gap). Faces tilted against each
other by just over ``tol`` across their extent meet along a line that is ill-defined
across the sliver; the crossing curve then runs within ``tol`` of both planes, but its
position inside that sliver is not otherwise specified. The contact region of a face
touching over an area is bounded exactly, by a stated choice: its iso-line is where the
face is at distance *exactly* ``tol`` from the receiving plane (the level line in ``F``'s
plane, ends computed on ``F``'s edges, oriented by vertex index so that two faces sharing
an edge give the same point), and the edge pieces end there. The receiver inside the
region is treated as in contact although light may reach it through the sub-tolerance
gap: curves there (VE curves starting a tolerance short of their lifted generator edge)
may end inside it.

Candidate pairs
---------------
Mesh bounding boxes (padded by ``tol``) are tested first; for each overlapping pair the
faces of the mesh with fewer faces query a ``mathutils`` BVH tree of the other mesh with
``find_nearest_range`` (a sphere around the face, padded by ``tol``: it reports touching and
coplanar faces, which ``BVHTree.overlap`` does not), then face bounding boxes are compared.
No pass over all face pairs.
"""

from __future__ import annotations

import numpy as np

from .._mathutils import bvhtree
from ..curves import Curve, CurveKind, face as face_tag
from ..scene import Scene, SceneError
from .d1 import coplanarity_tolerance
from .edges import edge_table

__all__ = ["find_contact_curves"]


class _Faces:
    """Per-face geometry of one mesh: planes, 2D frames, bounds (lazily: edges, BVH)."""

    def __init__(self, mid: int, mesh, tol: float):
        self.mid = mid
        self.mesh = mesh
        self.tol = tol
        n = mesh.face_count
        self.normals = mesh.face_normals()
        off = mesh.face_offsets
        pts = mesh.vertices[mesh.face_indices]
        counts = np.diff(off)
        starts = off[:-1]
        self.centroids = np.add.reduceat(pts, starts, axis=0) / counts[:, None] if n else np.zeros((0, 3))
        self.lo = np.minimum.reduceat(pts, starts, axis=0) if n else np.zeros((0, 3))
        self.hi = np.maximum.reduceat(pts, starts, axis=0) if n else np.zeros((0, 3))
        cen = np.repeat(self.centroids, counts, axis=0)
        dist = np.linalg.norm(pts - cen, axis=1)
        self.radius = np.maximum.reduceat(dist, starts) if n else np.zeros(0)
        self.valid = np.linalg.norm(self.normals, axis=1) > 0
        self.offsets = np.einsum("ij,ij->i", self.normals, self.centroids)
        self._frames: dict = {}
        self._tree = None
        self._edges = None

    # -- per-face data -------------------------------------------------------------------
    def frame(self, f: int):
        """(points (k,3), normal, offset, origin, e1, e2, polygon as (x, y) list) of ``f``."""
        fr = self._frames.get(f)
        if fr is None:
            pts = self.mesh.face_points(f)
            n = self.normals[f]
            o = self.centroids[f]
            axis = np.zeros(3)
            axis[int(np.argmin(np.abs(n)))] = 1.0
            e1 = _cross(n, axis)
            e1 /= np.linalg.norm(e1)
            e2 = _cross(n, e1)
            rel = pts - o
            poly = list(zip((rel @ e1).tolist(), (rel @ e2).tolist()))
            fr = (pts, n, float(self.offsets[f]), o, e1, e2, poly)
            self._frames[f] = fr
        return fr

    def tree(self):
        if self._tree is None:
            m = self.mesh
            polys = [m.face(f).tolist() for f in range(m.face_count)]
            self._tree = bvhtree.BVHTree.FromPolygons(m.vertices.tolist(), polys)
        return self._tree

    def neighbours(self, f: int, corner: int):
        """Other faces of this mesh sharing edge ``corner`` of face ``f``, with the unit
        interior directions ``(w of f, [w of each neighbour])`` (see ``edges.py``)."""
        if self._edges is None:
            t = edge_table(self.mesh, self.mid)
            edge_of_inc = np.repeat(np.arange(t.count), t.valence())
            lookup = {(int(fa), int(c)): int(e) for fa, c, e in zip(t.faces, t.corners, edge_of_inc)}
            self._edges = (t, lookup)
        t, lookup = self._edges
        e = lookup.get((f, corner))
        if e is None:
            return None, []
        sl = t.incidences(e)
        own = None
        others = []
        for inc in range(sl.start, sl.stop):
            if int(t.faces[inc]) == f and int(t.corners[inc]) == corner and own is None:
                own = t.interior[inc]
            else:
                others.append((int(t.faces[inc]), t.interior[inc]))
        return own, others


def _cross(a, b) -> np.ndarray:
    """3-vector cross product (``np.cross`` costs ~10x more on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


# -- 2D helpers --------------------------------------------------------------------------
def _inside(poly: list, x: float, y: float, tol: float) -> bool:
    """Closed point-in-polygon (any simple polygon, a list of ``(x, y)``), boundary
    thickened by ``tol``. Plain floats: the polygons are tiny."""
    tol2 = tol * tol
    odd = False
    xa, ya = poly[-1]
    for xb, yb in poly:
        dx, dy = xb - xa, yb - ya
        px, py = x - xa, y - ya
        ll = dx * dx + dy * dy
        t = (px * dx + py * dy) / ll if ll > 0.0 else 0.0
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        ex, ey = px - t * dx, py - t * dy
        if ex * ex + ey * ey <= tol2:
            return True
        if (ya > y) != (yb > y) and x < xa + (y - ya) * dx / dy:
            odd = not odd
        xa, ya = xb, yb
    return odd


def _breaks(pts: np.ndarray, s: np.ndarray, tol: float) -> list:
    """Points where the closed polygon ``pts`` meets the zero set of the signed distances
    ``s``: vertices within ``tol`` and strict crossings of edges."""
    on = np.abs(s) <= tol
    out = [p for p in pts[on]]
    nxt = np.arange(1, len(pts) + 1) % len(pts)
    pos, neg = s > tol, s < -tol
    cr = (pos & neg[nxt]) | (neg & pos[nxt])
    for i in np.flatnonzero(cr):
        j = nxt[i]
        w = s[i] / (s[i] - s[j])
        out.append(pts[i] + w * (pts[j] - pts[i]))
    return out


def _in_face(fr, p: np.ndarray, tol: float) -> bool:
    _, _, _, o, e1, e2, poly = fr
    r = p - o
    return _inside(poly, float(r @ e1), float(r @ e2), tol)


def _pieces(points: list, u: np.ndarray, keep, tol: float) -> list:
    """Sort ``points`` (all on one line of direction ``u``), cut the line there, keep the
    pieces whose midpoint passes ``keep``, merge consecutive kept pieces."""
    if len(points) < 2:
        return []
    pts = np.array(points)
    order = np.argsort(pts @ u, kind="stable")
    pts = pts[order]
    out = []
    start = None
    for i in range(len(pts) - 1):
        p, q = pts[i], pts[i + 1]
        ok = keep(0.5 * (p + q)) if np.linalg.norm(q - p) > tol else start is not None
        if ok:
            if start is None:
                start = p
            end = q
        elif start is not None:
            out.append((start, end))
            start = None
    if start is not None:
        out.append((start, end))
    return [(p, q) for p, q in out if np.linalg.norm(q - p) > tol]


# -- the two cases -----------------------------------------------------------------------
def _crossing(fa, fb, sa_b, sb_a, tol: float) -> list:
    """Pieces of plane(A) ∩ plane(B) inside both faces (3D point pairs)."""
    pa, na = fa[0], fa[1]
    pb, nb = fb[0], fb[1]
    u = _cross(na, nb)
    ul = np.linalg.norm(u)
    if ul == 0.0:
        return []
    u /= ul
    b_pts = _breaks(pb, sa_b, tol)  # where B meets A's plane
    if not b_pts:
        return []
    a_pts = _breaks(pa, sb_a, tol)  # where A meets B's plane
    if not a_pts:
        return []
    return _pieces(b_pts + a_pts, u, lambda m: _in_face(fa, m, tol) and _in_face(fb, m, tol), tol)


def _coincident(frame_r, fg, g: int, tol: float) -> list:
    """Edges of face ``g`` (data ``fg``: a :class:`_Faces`) clipped to receiving face
    ``frame_r``, skipping edges where ``g``'s mesh continues in the plane."""
    pts_r, n, d, o, e1, e2, poly = frame_r
    pts_g = fg.frame(g)[0]
    k = len(pts_g)
    out = []
    for c in range(k):
        p, q = pts_g[c], pts_g[(c + 1) % k]
        dq = q - p
        length = np.linalg.norm(dq)
        if length <= tol:
            continue
        if _continues(fg, g, c, n, d, tol):
            continue
        out.extend(_clip_to_face(frame_r, p, q, tol))
    return out


def _clip_to_face(frame_r, p: np.ndarray, q: np.ndarray, tol: float) -> list:
    """Pieces of segment ``p q`` (within ``tol`` of receiving face ``frame_r``'s plane)
    inside that face: cut at the face's vertices on its line and its edges crossing it (in
    the face's plane), keep the pieces whose midpoint is inside."""
    pts_r, n = frame_r[0], frame_r[1]
    dq = q - p
    length = np.linalg.norm(dq)
    if length <= tol:
        return []
    u = dq / length
    side = _cross(n, u)  # in-plane normal of the edge's line
    s = (pts_r - p) @ side
    cuts = [p, q]
    for x in _breaks(pts_r, s, tol):
        t = float((x - p) @ u)
        if -tol < t < length + tol:
            cuts.append(p + min(max(t, 0.0), length) * u)
    return _pieces(cuts, u, lambda m: _in_face(frame_r, m, tol), tol)


# -- contact over an area: faces lying within tol of the receiver's plane over a region -----
_AREA = 4.0  # a slab region is an area when wider than this many tolerances (see docstring)


def _slab_wide(n_r: np.ndarray, n_f: np.ndarray, s: np.ndarray, tol: float) -> bool:
    """Whether a face (unit normal ``n_f``, vertex distances ``s`` to the receiving plane of
    unit normal ``n_r``) *touches* that plane over an area: it does not pass through the
    slab ``|s| <= tol`` (a penetrating face meets the plane along its exact crossing line)
    and its part inside the slab is wider than ``_AREA * tol`` across the level lines of
    ``s``, projected onto the receiving plane. The distance grows by ``tan(angle)`` per unit
    of projected length, so that width is ``span / tan(angle)`` with ``span`` the range of
    ``s`` inside the slab."""
    lo, hi = float(s.min()), float(s.max())
    if lo < -tol and hi > tol:
        return False
    span = min(tol, hi) - max(-tol, lo)
    if span <= 0.0:
        return False
    cos = abs(float(n_f @ n_r))
    sin = float(np.linalg.norm(_cross(n_f, n_r)))
    return span * cos > _AREA * tol * sin


def _continues(fg, g: int, corner: int, n: np.ndarray, d: float, tol: float) -> bool:
    """Whether a face of ``g``'s mesh across edge ``corner`` of ``g`` continues the contact
    with the plane ``(n, d)`` beyond that edge: it lies on the plane (all vertices within
    ``tol``) or within the slab over an area (:func:`_slab_wide`), and it lies on the other
    side of the edge (not folded back onto ``g``). Such an edge bounds no contact region."""
    own, others = fg.neighbours(g, corner)
    for h, w in others:
        if own is not None and float(own @ w) >= 0.0:
            continue
        sh = fg.mesh.face_points(h) @ n - d
        if np.all(np.abs(sh) <= tol):
            return True
        if fg.valid[h] and _slab_wide(n, fg.normals[h], sh, tol):
            return True
    return False


def _share_position(pa: np.ndarray, pb: np.ndarray, tol: float) -> bool:
    """Whether two faces (vertex arrays) have a vertex each within ``tol`` of each other."""
    return bool(np.any(np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2) <= tol))


def _slab(frame_r, fg, g: int, s: np.ndarray, tol: float) -> list:
    """Boundary of the contact region of occluder face ``g`` (a :class:`_Faces` ``fg``;
    vertex distances ``s`` to receiving face ``frame_r``'s plane) when ``g`` is not in that
    plane but lies within ``tol`` of it over an area (:func:`_slab_wide`): the pieces of
    ``g``'s edges inside the slab ``|s| <= tol`` (skipping edges across which ``g``'s mesh
    continues the contact, :func:`_continues`) and the iso-lines ``s = +-tol`` inside ``g``,
    clipped to the receiving face. 3D point pairs (the caller projects them).

    Points on an edge at a level are computed from the edge oriented by vertex index, so
    the two faces sharing it give the very same point."""
    pts_r, n, d = frame_r[0], frame_r[1], frame_r[2]
    fr_g = fg.frame(g)
    pts = fr_g[0]
    if not fg.valid[g] or not _slab_wide(n, fg.normals[g], s, tol):
        return []
    idx = fg.mesh.face(g)
    k = len(pts)

    def at(i, j, level):
        # point of edge (i, j) where s == level, edge oriented by vertex index
        if idx[j] < idx[i]:
            i, j = j, i
        t = (level - s[i]) / (s[j] - s[i])
        return pts[i] + t * (pts[j] - pts[i])

    out = []
    # g's edges inside the slab.
    for c in range(k):
        i, j = c, (c + 1) % k
        si, sj = float(s[i]), float(s[j])
        if si == sj:
            if abs(si) > tol:
                continue
            a, b = pts[i], pts[j]
        else:
            ta, tb = (-tol - si) / (sj - si), (tol - si) / (sj - si)
            lo, hi = max(0.0, min(ta, tb)), min(1.0, max(ta, tb))
            if hi <= lo:
                continue
            a = pts[i] if lo == 0.0 else at(i, j, -tol if lo == ta else tol)
            b = pts[j] if hi == 1.0 else at(i, j, -tol if hi == ta else tol)
        if _continues(fg, g, c, n, d, tol):
            continue
        a = a - (a @ n - d) * n
        b = b - (b @ n - d) * n
        out.extend(_clip_to_face(frame_r, a, b, tol))
    # The iso-lines where g leaves the slab: level lines of s, parallel to the plane.
    u = _cross(fg.normals[g], n)
    ul = np.linalg.norm(u)
    if ul == 0.0:
        return out
    u = u / ul
    side = _cross(n, u)
    for level in (tol, -tol):
        if not (np.any(s > level) and np.any(s < level)):
            continue
        cuts = [pts[i] for i in range(k) if s[i] == level]
        for i in range(k):
            j = (i + 1) % k
            if (s[i] - level) * (s[j] - level) < 0.0:
                cuts.append(at(i, j, level))
        if len(cuts) < 2:
            continue
        x0 = cuts[0]
        x0r = x0 - (x0 @ n - d) * n  # its projection; the line is parallel to the plane
        for y in _breaks(pts_r, (pts_r - x0r) @ side, tol):
            cuts.append(x0 + float((y - x0r) @ u) * u)
        for p, q in _pieces(cuts, u, lambda m: _in_face(fr_g, m, tol) and _in_face(frame_r, m, tol), tol):
            out.append((p, q))
    return out


def _merge(segs: list, tol: float) -> list:
    """Union collinear segments that overlap or abut within ``tol`` (one receiving face).
    ``segs`` is a list of ``(p, q, generator)``; returns ``(p, q, generators)``."""
    k = len(segs)
    P = np.array([s[0] for s in segs])
    Q = np.array([s[1] for s in segs])
    D = Q - P
    L = np.linalg.norm(D, axis=1)
    U = D / L[:, None]
    parent = list(range(k))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i in range(k - 1):
        w1 = P[i + 1:] - P[i]
        w2 = Q[i + 1:] - P[i]
        t1 = w1 @ U[i]
        t2 = w2 @ U[i]
        d1 = np.linalg.norm(w1 - t1[:, None] * U[i], axis=1)
        d2 = np.linalg.norm(w2 - t2[:, None] * U[i], axis=1)
        lo = np.minimum(t1, t2)
        hi = np.maximum(t1, t2)
        hit = (d1 <= tol) & (d2 <= tol) & (lo <= L[i] + tol) & (hi >= -tol)
        for j in np.flatnonzero(hit):
            a, b = find(i), find(i + 1 + int(j))
            if a != b:
                parent[b] = a
    groups: dict = {}
    for i in range(k):
        groups.setdefault(find(i), []).append(i)
    out = []
    for members in groups.values():
        m = max(members, key=lambda i: L[i])
        ends = np.concatenate([P[members], Q[members]])
        t = (ends - P[m]) @ U[m]
        gens = tuple(sorted({segs[i][2] for i in members}))
        out.append((ends[int(np.argmin(t))], ends[int(np.argmax(t))], gens))
    return out


# -- driver ------------------------------------------------------------------------------
def _candidate_pairs(data: dict, pairs_of_meshes: list, tol: float):
    """Face pairs ``(ma, fa, mb, fb)`` whose faces may touch, via BVH range queries."""
    pad = 3.0 * tol
    for ma, mb in pairs_of_meshes:
        A, B = data[ma], data[mb]
        small, big = (A, B) if A.mesh.face_count <= B.mesh.face_count else (B, A)
        blo = big.lo.min(axis=0) - pad
        bhi = big.hi.max(axis=0) + pad
        near = np.flatnonzero(
            small.valid & np.all(small.hi >= blo, axis=1) & np.all(small.lo <= bhi, axis=1)
        )
        if not len(near):
            continue
        tree = big.tree()
        for f in near:
            hits = tree.find_nearest_range(small.centroids[f].tolist(), float(small.radius[f]) * (1 + 1e-6) + pad)
            if not hits:
                continue
            cand = np.unique(np.fromiter((h[2] for h in hits), dtype=np.int64))
            cand = cand[big.valid[cand]]
            ok = np.all(big.hi[cand] >= small.lo[f] - pad, axis=1) & np.all(big.lo[cand] <= small.hi[f] + pad, axis=1)
            if ma == mb:
                # Self-contact: only later faces (each pair once) sharing no vertex with f
                # (neighbours meet along their common edge by construction).
                mine = set(small.mesh.face(int(f)).tolist())
                ok &= cand > f
                for k in np.flatnonzero(ok):
                    if mine & set(big.mesh.face(int(cand[k])).tolist()):
                        ok[k] = False
            for g in cand[ok]:
                if small is A:
                    yield ma, int(f), mb, int(g)
                else:
                    yield ma, int(g), mb, int(f)


def find_contact_curves(scene: Scene, *, tol: float | None = None) -> list[Curve]:
    """Every D0 contact curve of ``scene`` (see the module docstring).

    Returns :class:`~core.curves.Curve` objects with ``kind=CurveKind.D0``, two points each,
    ``receiver=(mesh, face)`` and ``generators`` the :func:`~core.curves.face` tags of the
    occluder faces producing it (one, or several when collinear pieces were merged).
    """
    if tol is None:
        tol = coplanarity_tolerance(scene)
    tol = float(tol)
    if not np.isfinite(tol) or tol <= 0.0:
        raise SceneError(f"contact tolerance must be a positive length, got {tol!r}")
    meshes = scene.meshes
    live = [i for i, m in enumerate(meshes) if m.face_count and (m.receiver or m.occluder)]
    data = {i: _Faces(i, meshes[i], tol) for i in live}
    # Mesh pairs: one side receives, the other occludes; bounding boxes overlap.
    pairs = []
    if live:
        lo = np.array([data[i].lo.min(axis=0) for i in live]) - tol
        hi = np.array([data[i].hi.max(axis=0) + tol for i in live])
        for a in range(len(live)):
            ov = np.flatnonzero(np.all(hi[a + 1:] >= lo[a], axis=1) & np.all(lo[a + 1:] <= hi[a], axis=1))
            for b in ov + a + 1:
                ma, mb = live[a], live[int(b)]
                A, B = meshes[ma], meshes[mb]
                if (A.receiver and B.occluder) or (B.receiver and A.occluder):
                    pairs.append((ma, mb))
        # One mesh made of several touching parts (a joined object, an OBJ group of boxes).
        pairs += [(m, m) for m in live if meshes[m].receiver and meshes[m].occluder]

    per_face: dict = {}  # (mesh, face) -> [(p, q, generator)]

    def emit(m, f, frame, segs, gen):
        _, n, d, *_ = frame
        lst = per_face.setdefault((m, f), [])
        for p, q in segs:
            lst.append((p - (p @ n - d) * n, q - (q @ n - d) * n, gen))

    for ma, fa, mb, fb in _candidate_pairs(data, pairs, tol):
        A, B = data[ma], data[mb]
        a_gets = meshes[ma].receiver and meshes[mb].occluder
        b_gets = meshes[mb].receiver and meshes[ma].occluder
        fra, frb = A.frame(fa), B.frame(fb)
        sa_b = frb[0] @ fra[1] - fra[2]  # B's vertices against A's plane
        if np.all(sa_b > tol) or np.all(sa_b < -tol):
            continue
        sb_a = fra[0] @ frb[1] - frb[2]
        if np.all(sb_a > tol) or np.all(sb_a < -tol):
            continue
        if np.all(np.abs(sa_b) <= tol) or np.all(np.abs(sb_a) <= tol):
            if a_gets:
                emit(ma, fa, fra, _coincident(fra, B, fb, tol), face_tag(mb, fb))
            if b_gets:
                emit(mb, fb, frb, _coincident(frb, A, fa, tol), face_tag(ma, fa))
            continue
        segs = _crossing(fra, frb, sa_b, sb_a, tol)
        # Contact over an area; not between faces of one mesh meeting at a vertex position
        # (neighbours across an unwelded seam, like neighbours sharing a vertex).
        area = ma != mb or not _share_position(fra[0], frb[0], tol)
        if a_gets:
            emit(ma, fa, fra, segs + (_slab(fra, B, fb, sa_b, tol) if area else []), face_tag(mb, fb))
        if b_gets:
            emit(mb, fb, frb, segs + (_slab(frb, A, fa, sb_a, tol) if area else []), face_tag(ma, fa))

    curves = []
    for key in sorted(per_face):
        segs = [s for s in per_face[key] if np.linalg.norm(s[1] - s[0]) > tol]
        if not segs:
            continue
        for p, q, gens in _merge(segs, tol):
            if np.linalg.norm(q - p) > tol:
                curves.append(Curve(CurveKind.D0, np.array([p, q]), key, gens))
    return curves
