# SPDX-License-Identifier: GPL-3.0-or-later
"""Finding the D1 discontinuity surfaces of a scene (paper §1 and §3).

A D1 surface lies in a plane that meets the light and is

(a) spanned by two coplanar edges: an occluder edge with a light edge (the common case:
    scene edges parallel to light edges), or two occluder edges not on the same face; or
(b) the plane of an occluder face.

The paper leaves finding them to [GM90, Hec92a, LTG92, DF94]; this module finds every
candidate plane, merged so that each distinct plane is cast once with all its generators
(§3 casts a plane, not a pair). Casting (``core/cast.py``) then keeps only the parts from
which a ray through the generators reaches the light unobstructed.

Which features count (silhouette conditions)
--------------------------------------------
* Everything behind the light plane, or on it, is skipped.
* An edge generates only where it *grazes* the candidate plane: none of its incident faces
  crosses the plane (faces lying in the plane are fine). The test uses each face's interior
  direction ``w`` (see ``edges.py``), so inconsistent face winding does not matter. This is
  the exact silhouette condition for the points of the light that lie on the plane (the
  chord), which are the only ones that matter for a D1 surface.
* Diagonals between coplanar faces (``w1 = -w2``) graze no plane but their own face plane,
  which is case (b); they are never used as edge generators.
* A plane must meet the light in a chord of positive length: it cuts the light's interior or
  contains a light edge. A plane through the light's vertex only is not a D1 surface.
* An occluder edge at most ``2 tol`` long pairs with no light edge (nor, as in the parallel
  search, at most ``tol`` long with another occluder edge): both its ends lie within ``tol``
  of the plane through any light edge and its midpoint, so "coplanar" says nothing. Its
  ends' EV wedges stand (two events, as far apart as the edge is long); as D1 surfaces
  they absorbed those wedges, and casting such a plane yields no curve (the well's rim has
  a 1.1e-4 edge against ``tol`` = 1.4e-4: its EV curves were missing).

Tolerance policy
----------------
``tol = COPLANAR_REL * max(scene.scale, largest |coordinate|)``, ``COPLANAR_REL = 1e-5``.
A point is on a plane when its distance is at most ``tol``. Blender stores float32
(relative spacing 6e-8), and transforms add a few roundings, so rotated scenes are off by
~1e-7 relative: ``tol`` leaves two orders of magnitude of margin, and configurations that are
non-coplanar by more than ``tol`` are treated as the EV/VE surfaces they are. Four nearly
coincident EV surfaces within ``tol`` become one D1 surface, never a fan of slivers.

Search cost
-----------
Face planes and light-edge pairs are O(n) (n edges, k light edges: O(nk)). Occluder edge
pairs are found by hashing edges by direction: only parallel edges can be coplanar without
a common face plane in the scenes we model, and pairs are tested within a direction class
only (vectorised), so the cost is O(n log n + sum of squared class sizes). Distinct planes
are merged through a hash of (normal, offset) quantised at the tolerance. Non-parallel
coplanar edge pairs that lie in no common face plane (a measure-zero coincidence outside
axis-aligned scenes, where every such pair lies in a face plane) are not searched; this is
a documented limitation.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from ..scene import Scene
from .edges import EdgeTable, edge_table

__all__ = ["COPLANAR_REL", "D1Surface", "coplanarity_tolerance", "find_d1_surfaces", "incidence_extents"]

COPLANAR_REL = 1e-5

# A fixed generic direction used to give planes and directions a canonical sign.
_G = np.array([0.8319, 0.4642, 0.3040])
_G /= np.linalg.norm(_G)


def coplanarity_tolerance(scene: Scene) -> float:
    """The distance below which a point counts as lying on a plane (module docstring)."""
    pts = [scene.light.vertices] + [m.vertices for m in scene.meshes if len(m.vertices)]
    max_abs = max(float(np.max(np.abs(p))) for p in pts)
    return COPLANAR_REL * max(scene.scale, max_abs)


@dataclass(eq=False)
class D1Surface:
    """A plane meeting the light, with every generator that lies in it.

    ``normal`` is a unit vector and the plane is ``{x : normal . x = offset}``. ``chord`` is
    the plane's intersection with the light (the flatland source, §3.1), as two points.
    ``light_edges`` are light edges lying in the plane; ``edges`` are grazing occluder edges
    as ``(mesh, vertex a, vertex b)``; ``faces`` are occluder faces lying in the plane as
    ``(mesh, face)``.
    """

    normal: np.ndarray
    offset: float
    chord: np.ndarray
    light_edges: set = field(default_factory=set)
    edges: set = field(default_factory=set)
    faces: set = field(default_factory=set)
    anchors: list = field(default_factory=list)  # points known to lie on the plane

    @property
    def kind(self) -> str:
        """``'face'`` when an occluder face lies in the plane, else ``'edge-edge'``."""
        return "face" if self.faces else "edge-edge"

    def distance(self, pts) -> np.ndarray:
        return np.asarray(pts, dtype=np.float64) @ self.normal - self.offset


def incidence_extents(mesh, table: EdgeTable) -> np.ndarray:
    """(I,) how far each incident face reaches from its edge along its interior direction
    (``edges.incidence_reach``, vectorised over all incidences at once)."""
    inc_edge = np.repeat(np.arange(table.count), table.valence())
    sizes = np.diff(mesh.face_offsets)[table.faces]
    off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    row = np.repeat(np.arange(len(table.faces)), sizes)
    corner = mesh.face_offsets[table.faces][row] + (np.arange(int(off[-1])) - off[row])
    rel = mesh.vertices[mesh.face_indices[corner]] - table.p[inc_edge[row]]
    val = np.einsum("ij,ij->i", rel, table.interior[row])
    return np.maximum.reduceat(val, off[:-1]) if len(val) else np.zeros(0)


def _canonical(n: np.ndarray, d: float):
    if n @ _G < 0:
        return -n, -d
    return n, d


class _PlaneIndex:
    """Distinct planes, merged within the tolerance through a quantised hash."""

    def __init__(self, tol: float, radius: float):
        self.tol = tol
        self.hn = 2.0 * tol / radius  # a normal change of hn moves points at radius by 2 tol
        self.hd = 2.0 * tol
        self.cells: dict = {}
        self.planes: list[D1Surface] = []

    def _key(self, n, d):
        return (*np.floor(n / self.hn).astype(np.int64).tolist(), int(np.floor(d / self.hd)))

    def find_or_add(self, n, d, chord, anchors) -> D1Surface:
        n, d = _canonical(np.asarray(n, dtype=np.float64), float(d))
        key = self._key(n, d)
        anchors = np.asarray(anchors, dtype=np.float64).reshape(-1, 3)
        for delta in itertools.product((-1, 0, 1), repeat=4):
            cell = tuple(k + dk for k, dk in zip(key, delta))
            for s in self.cells.get(cell, ()):
                if np.all(np.abs(s.distance(anchors)) <= self.tol) and np.all(
                    np.abs(np.asarray(s.anchors) @ n - d) <= self.tol
                ):
                    s.anchors.extend(anchors[:2].tolist())
                    return s
        s = D1Surface(normal=n, offset=d, chord=chord, anchors=anchors.tolist())
        self.cells.setdefault(key, []).append(s)
        self.planes.append(s)
        return s


def light_chord(light_vertices: np.ndarray, n: np.ndarray, d: float, tol: float):
    """Intersection of the plane ``n.x = d`` with the convex light polygon.

    Returns ``(chord, light_edges)``: the chord as a (2, 3) array or ``None`` when the plane
    misses the light or only touches a vertex, and the indices of light edges lying in it.
    """
    v = light_vertices
    s = (v @ n - d).tolist()  # the tests on plain floats: numpy's per-call cost dominates
    k = len(v)
    on = [abs(x) <= tol for x in s]
    if all(on):
        return None, []  # the light plane itself
    if not any(on) and (all(x > -tol for x in s) or all(x < tol for x in s)):
        return None, []
    pts = []
    edges = []
    for i in range(k):
        j = (i + 1) % k
        if on[i]:
            pts.append(v[i])
            if on[j]:
                edges.append(i)
        elif not on[j] and (s[i] > 0) != (s[j] > 0):
            t = s[i] / (s[i] - s[j])
            pts.append(v[i] + t * (v[j] - v[i]))
    if len(pts) < 2:
        return None, []
    pts = np.array(pts)
    # The chord's ends are the extreme points along the plane/light intersection line.
    axis = pts[np.argmax(np.linalg.norm(pts - pts[0], axis=1))] - pts[0]
    length = np.linalg.norm(axis)
    if length <= tol:
        return None, []
    t = (pts - pts[0]) @ axis
    chord = np.array([pts[np.argmin(t)], pts[np.argmax(t)]])
    return chord, edges


class _Occluders:
    """Per-mesh edge tables plus the geometric facts the searches need."""

    def __init__(self, scene: Scene, tol: float):
        self.scene = scene
        self.tol = tol
        light = scene.light
        self.n_light = light.normal
        self.d_light = light.offset
        self.tables: list[EdgeTable] = []
        self._extents: dict = {}
        for mid, mesh in scene.occluders():
            if mesh.face_count:
                self.tables.append(edge_table(mesh, mid))

    def front(self, pts) -> np.ndarray:
        return pts @ self.n_light - self.d_light > self.tol

    def extents(self, table: EdgeTable) -> list:
        """Per incidence: how far its face reaches from the edge along its interior
        direction (cached per table; vectorised over the incidences)."""
        key = id(table)
        got = self._extents.get(key)
        if got is None:
            ext = incidence_extents(self.scene.meshes[table.mesh], table)
            got = (ext.tolist(), table.interior.tolist(), table.face_offsets.tolist())
            self._extents[key] = got
        return got

    def edge_faces(self, table: EdgeTable, e: int) -> set:
        """The faces incident to edge ``e`` (cached per table)."""
        key = ("faces", id(table))
        got = self._extents.get(key)
        if got is None:
            faces, off = table.faces.tolist(), table.face_offsets.tolist()
            got = [set(faces[off[i]:off[i + 1]]) for i in range(table.count)]
            self._extents[key] = got
        return got[e]

    def face_extent(self, table: EdgeTable, inc: int) -> float:
        """How far face ``inc`` reaches from its edge, measured along its interior direction."""
        return self.extents(table)[0][inc]

    def grazes(self, table: EdgeTable, e: int, n) -> bool:
        """True when no face incident to edge ``e`` crosses the plane with normal ``n``
        through the edge (faces in the plane are allowed). Plain float math: called once
        per candidate pair."""
        ext, interior, off = self.extents(table)
        n0, n1, n2 = float(n[0]), float(n[1]), float(n[2])
        tol = self.tol
        pos = neg = False
        for inc in range(off[e], off[e + 1]):
            w = interior[inc]
            reach = (w[0] * n0 + w[1] * n1 + w[2] * n2) * ext[inc]
            if reach > tol:
                pos = True
            elif reach < -tol:
                neg = True
        return not (pos and neg)

    def grazes_many(self, table: EdgeTable, e: np.ndarray, n: np.ndarray) -> np.ndarray:
        """:meth:`grazes` for edges ``e`` (M,) of one table with normals ``n`` (M, 3), at
        once: the same products and sums, elementwise (so the same rounding)."""
        key = ("padded", id(table))
        got = self._extents.get(key)
        if got is None:
            ext, interior, off = self.extents(table)
            off = np.asarray(off, dtype=np.int64)
            got = self._extents[key] = (np.asarray(ext), np.asarray(interior).reshape(-1, 3), off)
        ext, W, off = got
        if not len(e):
            return np.ones(0, dtype=bool)
        start, cnt = off[e], off[e + 1] - off[e]
        K = max(int(cnt.max()), 1)
        k = np.arange(K)
        mask = k[None, :] < cnt[:, None]
        idx = np.where(mask, start[:, None] + k[None, :], 0)
        w = W[idx]
        reach = (w[..., 0] * n[:, 0:1] + w[..., 1] * n[:, 1:2] + w[..., 2] * n[:, 2:3]) * ext[idx]
        tol = self.tol
        pos = np.any(mask & (reach > tol), axis=1)
        neg = np.any(mask & (reach < -tol), axis=1)
        return ~(pos & neg)

    def flat(self, table: EdgeTable) -> np.ndarray:
        """Edges between two faces whose interior directions are opposite (a planar fold)."""
        val = table.valence()
        out = np.zeros(table.count, dtype=bool)
        two = np.flatnonzero(val == 2)
        a = table.interior[table.face_offsets[two]]
        b = table.interior[table.face_offsets[two] + 1]
        out[two] = np.einsum("ij,ij->i", a, b) < -1.0 + 1e-12
        return out


def find_d1_surfaces(scene: Scene, *, tol: float | None = None, stats: dict | None = None) -> list[D1Surface]:
    """Every D1 candidate plane of ``scene``, merged per plane (see the module docstring).

    ``stats`` (optional dict) receives the candidate counts: ``face_planes`` tested,
    ``light_edge_pairs`` and ``parallel_pairs`` examined, ``planes`` distinct."""
    if stats is None:
        stats = {}
    for key in ("face_planes", "light_edge_pairs", "parallel_pairs"):
        stats.setdefault(key, 0)
    if tol is None:
        tol = coplanarity_tolerance(scene)
    occ = _Occluders(scene, tol)
    light = scene.light
    lv = light.vertices
    radius = max(scene.scale, float(np.max(np.abs(lv))))
    index = _PlaneIndex(tol, radius)

    def add(n, d, anchors):
        chord, ledges = light_chord(lv, n, d, tol)
        if chord is None:
            return None
        s = index.find_or_add(n, d, chord, anchors)
        s.light_edges.update(ledges)
        return s

    # (b) face planes.
    for mid, mesh in scene.occluders():
        if not mesh.face_count:
            continue
        normals = mesh.face_normals()
        # Vectorised prefilter: faces in front of the light with a normal, whose plane
        # comes within (a margin over) tol of the light (light_chord decides exactly).
        starts = mesh.face_offsets[:-1]
        sizes = np.diff(mesh.face_offsets)
        corners = mesh.vertices[mesh.face_indices]
        face_of = np.repeat(np.arange(mesh.face_count), sizes)
        front = np.add.reduceat(occ.front(corners).astype(np.int64), starts) > 0
        usable = front & np.any(normals != 0, axis=1)
        stats["face_planes"] += int(np.count_nonzero(usable))
        d_approx = np.add.reduceat(np.einsum("ij,ij->i", corners, normals[face_of]), starts) / sizes
        sl = lv @ normals.T - d_approx  # (k, F)
        near = ~(np.all(sl > 1.5 * tol, axis=0) | np.all(sl < -1.5 * tol, axis=0))
        for f in np.flatnonzero(usable & near).tolist():
            pts = mesh.face_points(f)
            n = normals[f]
            d = float(np.mean(pts @ n))
            s = add(n, d, pts)
            if s is not None:
                s.faces.add((mid, f))

    # (a) light edge x occluder edge.
    k = len(lv)
    for table in occ.tables:
        if not table.count:
            continue
        front = occ.front(table.p) | occ.front(table.q)
        long_enough = np.linalg.norm(table.q - table.p, axis=1) > 2.0 * tol  # module docstring
        cand = np.flatnonzero(front & ~occ.flat(table) & long_enough)
        if not len(cand):
            continue
        p, q = table.p[cand], table.q[cand]
        stats["light_edge_pairs"] += k * len(cand)
        for i in range(k):
            a, u = lv[i], lv[(i + 1) % k] - lv[i]
            m1 = np.cross(u, p - a)
            m2 = np.cross(u, q - a)
            use2 = np.linalg.norm(m2, axis=1) > np.linalg.norm(m1, axis=1)
            m = np.where(use2[:, None], m2, m1)
            ml = np.linalg.norm(m, axis=1)
            ok = ml > 0
            m[ok] /= ml[ok, None]
            dist = np.maximum(np.abs(np.einsum("ij,ij->i", m, p - a)),
                              np.abs(np.einsum("ij,ij->i", m, q - a)))
            for j in np.flatnonzero(ok & (dist <= tol)):
                e = int(cand[j])
                n = m[j]
                if not occ.grazes(table, e, n):
                    continue
                s = add(n, float(n @ a), np.array([a, lv[(i + 1) % k], table.p[e], table.q[e]]))
                if s is not None and i in s.light_edges:
                    s.edges.add((table.mesh, *map(int, table.verts[e])))

    # (a) occluder edge x occluder edge, parallel (hashed by direction).
    items = []  # (table index, edge)
    dirs = []
    for ti, table in enumerate(occ.tables):
        if not table.count:
            continue
        front = occ.front(table.p) | occ.front(table.q)
        d = table.q - table.p
        length = np.linalg.norm(d, axis=1)
        keep = np.flatnonzero(front & ~occ.flat(table) & (length > tol))
        u = d[keep] / length[keep, None]
        u[u @ _G < 0] *= -1.0
        items.extend((ti, int(e)) for e in keep)
        dirs.append(u)
    if items:
        dirs = np.concatenate(dirs)
        ang = tol / radius
        keys = np.floor(dirs / (2.0 * ang)).astype(np.int64)
        classes: dict = {}
        for idx, key in enumerate(map(tuple, keys.tolist())):
            classes.setdefault(key, []).append(idx)
        # Group sizes (a class and its 26 neighbours) vectorised, to skip lone edges.
        uk, inv = np.unique(keys, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        counts = np.bincount(inv, minlength=len(uk))
        lo_k = uk.min(axis=0) - 1
        rad = uk.max(axis=0) - lo_k + 2
        code = ((uk[:, 0] - lo_k[0]) * rad[1] + (uk[:, 1] - lo_k[1])) * rad[2] + (uk[:, 2] - lo_k[2])
        total = np.zeros(len(uk), dtype=np.int64)
        for dx, dy, dz in itertools.product((-1, 0, 1), repeat=3):
            nb = code + (dx * rad[1] + dy) * rad[2] + dz
            pos = np.minimum(np.searchsorted(code, nb), len(code) - 1)
            hit = code[pos] == nb
            total[hit] += counts[pos[hit]]
        big = total[inv] >= 2  # per edge: its class's group has a pair
        seen = set()
        for key, members in classes.items():
            if not big[members[0]]:
                continue
            group = set(members)
            for delta in itertools.product((-1, 0, 1), repeat=3):
                nb = tuple(a + b for a, b in zip(key, delta))
                if nb != key:
                    group.update(classes.get(nb, ()))
            group = sorted(group)
            if len(group) < 2:
                continue
            stats["parallel_pairs"] += len(group) * (len(group) - 1) // 2
            _pair_parallel(occ, index, items, group, seen, add)
    out = [s for s in index.planes if s.faces or len(s.edges) + len(s.light_edges) >= 2]
    stats["planes"] = len(out)
    return out


def _pair_parallel(occ, index, items, group, seen, add):
    """Test the parallel edges of one direction class in pairs, all pairs at once (in
    blocks); the survivors are checked in the order (a, b), a < b."""
    tol = occ.tol
    tabs = occ.tables
    P = np.array([tabs[items[g][0]].p[items[g][1]] for g in group])
    Q = np.array([tabs[items[g][0]].q[items[g][1]] for g in group])
    k = len(group)
    g_table = np.fromiter((items[g][0] for g in group), dtype=np.int64, count=k)
    g_edge = np.fromiter((items[g][1] for g in group), dtype=np.int64, count=k)
    U = Q - P
    U = U / np.linalg.norm(U, axis=1)[:, None]
    ia_all, ib_all = np.triu_indices(k, 1)
    block = 1_000_000
    for b0 in range(0, len(ia_all), block):
        ia, ib = ia_all[b0:b0 + block], ib_all[b0:b0 + block]
        # Plane through edge a and the far endpoint of b; the other endpoint must lie on it.
        u = U[ia]
        dp = P[ib] - P[ia]
        dq = Q[ib] - P[ia]
        m = np.cross(u, dp)
        m2 = np.cross(u, dq)
        use2 = np.linalg.norm(m2, axis=1) > np.linalg.norm(m, axis=1)
        m = np.where(use2[:, None], m2, m)
        ml = np.linalg.norm(m, axis=1)
        ok = ml > tol  # collinear pairs span no single plane: skipped (module docstring)
        m[ok] /= ml[ok, None]
        dist = np.maximum(np.abs(np.einsum("ij,ij->i", m, dp)), np.abs(np.einsum("ij,ij->i", m, dq)))
        cand = np.flatnonzero(ok & (dist <= tol))
        # both edges' faces on one side of the plane (Occluders.grazes), for all at once
        graze = np.ones(len(ia), dtype=bool)
        for end in (ia, ib):
            te = g_table[end[cand]]
            for ti in np.unique(te).tolist():
                r = cand[te == ti]
                graze[r] &= occ.grazes_many(tabs[ti], g_edge[end[r]], m[r])
        # a pair fails or passes the graze test wherever it is met: the failing ones are
        # only marked as seen (pairs are distinct within a class)
        gsel = np.asarray(group, dtype=np.int64)
        fail = cand[~graze[cand]]
        lo = np.minimum(gsel[ia[fail]], gsel[ib[fail]])
        hi = np.maximum(gsel[ia[fail]], gsel[ib[fail]])
        seen.update(zip(lo.tolist(), hi.tolist()))
        for j in cand[graze[cand]].tolist():
            a, b = int(ia[j]), int(ib[j])
            pair = (group[a], group[b]) if group[a] < group[b] else (group[b], group[a])
            if pair in seen:
                continue
            seen.add(pair)
            ti, e = items[group[a]]
            ta = tabs[ti]
            tj, f = items[group[b]]
            tb = tabs[tj]
            if ti == tj and not occ.edge_faces(ta, e).isdisjoint(occ.edge_faces(tb, f)):
                continue  # edges of the same face: that face's plane is case (b)
            n = m[j]
            s = add(n, float(n @ P[a]), np.array([P[a], Q[a], P[b], Q[b]]))
            if s is not None:
                s.edges.add((ta.mesh, *map(int, ta.verts[e])))
                s.edges.add((tb.mesh, *map(int, tb.verts[f])))
