# SPDX-License-Identifier: GPL-3.0-or-later
"""Occluder preparation, spatial culling and the exact pyramid clip (vectorised).

* :func:`build_parts` turns every face of every occluding mesh into convex planar
  *parts*: a convex planar face is one part; a non-convex or non-planar face is
  ear-clipped into triangles (its internal diagonals get their own features). Each part
  edge carries an integer feature id; an edge shared by several faces of a mesh (same
  vertex-index pair) has ONE id, named after the lowest-numbered face using it, so
  shared edges cancel and silhouettes get canonical names.
* :class:`UniformGrid` buckets part AABBs; :func:`candidate_pairs` finds (point, part)
  pairs for a batch of points by querying the grid with the AABB of each spatial tile of
  points together with the light (and tile-level versions of the tests below, which drop
  only parts that every point of the tile would drop), then applies the per-pair
  conservative tests (which the full scan ``cull=False`` applies too, so both modes give
  identical results):
  AABB of the pyramid (x, light) vs the part's AABB; part plane passing within ``tol`` of
  ``x`` (coplanar: never shadows); ``x`` and the whole light strictly on the same side of
  the part's plane (cannot occlude).
* :func:`clip_to_pyramids` clips each pair's part to the pyramid with apex ``x`` over
  the light clipped to ``x``'s horizon (planes: horizon, light plane, one plane through
  ``x`` and each light edge), then centrally projects it through ``x`` onto the light
  plane. All in padded numpy arrays, with feature tags tracked through the clip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["OccluderParts", "build_parts", "UniformGrid", "candidate_pairs", "clip_padded", "clip_to_pyramids", "compact_rows"]


@dataclass
class OccluderParts:
    verts: np.ndarray  # (P, W, 3) padded with copies of vertex 0
    count: np.ndarray  # (P,) vertex count (>= 3)
    tags: np.ndarray  # (P, W) feature id of edge j (vertex j -> j+1)
    pierce: np.ndarray  # (P,) feature id of "the face pierces the light plane"
    normal: np.ndarray  # (P, 3) unit plane normal
    offset: np.ndarray  # (P,) plane offset (normal . y = offset)
    lo: np.ndarray  # (P, 3) AABB
    hi: np.ndarray  # (P, 3)
    light_side: np.ndarray  # (P,) +1 / -1: whole light strictly on that side of the plane; 0: straddles
    mesh: np.ndarray  # (P,) object id
    face: np.ndarray  # (P,) face index
    closed: np.ndarray  # (P,) +1/-1: part of a closed outward/inward oriented mesh wholly in front of the light; 0: no
    convex_group: np.ndarray  # (P,) mesh id if that closed mesh bounds a convex solid, else -1
    center: np.ndarray  # (P, 3) bounding-sphere centre
    radius: np.ndarray  # (P,) bounding-sphere radius
    feat_mesh: np.ndarray  # (K,) feature table: mesh, face, edge of feature id
    feat_face: np.ndarray
    feat_edge: np.ndarray

    @property
    def size(self) -> int:
        return len(self.count)


def _newell(P):
    """Newell normals (unnormalised, = 2 * area vector) of loops P (..., n, 3)."""
    Q = np.roll(P, -1, axis=-2)
    return np.cross(P, Q).sum(axis=-2)


def _ear_clip(pts2):
    """Triangulate a simple polygon (list of 2D points, either orientation) by ear
    clipping; returns index triples. Falls back to a fan if no ear is found.

    Ears are taken robustly first: a clear turn (twice the area above ``1e-9 ext^2``)
    and no other vertex inside or within that margin of the triangle. Only if no such
    ear exists is the exact test used. This keeps near-collinear vertex triples (a
    reflex vertex on the line of two others, as in an L-shape, blurred by float32) from
    becoming zero-area triangles whose diagonals would show in the backprojection."""
    n = len(pts2)
    idx = list(range(n))
    area = 0.0
    for i in range(n):
        x0, y0 = pts2[i]
        x1, y1 = pts2[(i + 1) % n]
        area += x0 * y1 - x1 * y0
    sgn = 1.0 if area >= 0 else -1.0
    xs = [p[0] for p in pts2]
    ys = [p[1] for p in pts2]
    ext = max(max(xs) - min(xs), max(ys) - min(ys))
    margins = (1e-9 * ext * ext, 0.0)

    def cross(o, a, b):
        return sgn * ((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    def find_ear(mg):
        m = len(idx)
        for k in range(m):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % m]
            a, b, c = pts2[i0], pts2[i1], pts2[i2]
            if cross(a, b, c) <= mg:
                continue
            inside = False
            for j in idx:
                if j in (i0, i1, i2):
                    continue
                p = pts2[j]
                if cross(a, b, p) >= -mg and cross(b, c, p) >= -mg and cross(c, a, p) >= -mg:
                    inside = True
                    break
            if not inside:
                return k
        return None

    tris = []
    while len(idx) > 3:
        k = None
        for mg in margins:
            k = find_ear(mg)
            if k is not None:
                break
        if k is None:
            break
        m = len(idx)
        tris.append((idx[k - 1], idx[k], idx[(k + 1) % m]))
        del idx[k]
    if len(idx) > 3:  # degenerate input: fan the rest
        for k in range(1, len(idx) - 1):
            tris.append((idx[0], idx[k], idx[k + 1]))
    elif len(idx) == 3:
        tris.append(tuple(idx))
    return tris


def _closed_orientation(mesh, a, b, light_verts, tol) -> int:
    """+1 (outward) / -1 (inward) if ``mesh`` is a closed, consistently oriented surface
    (every directed edge a->b used once and its reverse once) lying wholly in front of
    the light plane; else 0.

    For such a mesh only its *back* faces (``x`` behind the outward face plane) need to
    be projected: a segment from ``x`` to the light that meets the solid must leave it
    (the light is outside), crossing a face from inside to outside, i.e. a face whose
    outward side faces away from ``x``. This holds for ``x`` outside and inside the
    solid alike, and halves the work for closed objects while making the projections of
    convex ones disjoint."""
    nv = len(mesh.vertices) + 1
    fwd = a * nv + b
    rev = b * nv + a
    if len(np.unique(fwd)) != len(fwd) or not np.array_equal(np.sort(fwd), np.sort(rev)):
        return 0
    nL = _newell(light_verts)
    nL = nL / np.linalg.norm(nL)
    if np.min((mesh.vertices - light_verts[0]) @ nL) <= tol:
        return 0
    # signed volume (divergence theorem over fan triangles of each face)
    V = mesh.vertices
    off = mesh.face_offsets
    idx = mesh.face_indices
    sizes = np.diff(off)
    first = np.repeat(idx[off[:-1]], sizes)
    vol = np.einsum("ij,ij->i", V[first], np.cross(V[a], V[b])).sum() / 6.0
    ext = float(np.max(np.ptp(V, axis=0)))
    if abs(vol) <= 1e-9 * ext**3:
        return 0
    return 1 if vol > 0 else -1


def _is_convex_solid(mesh, sign, tol, max_work=4_000_000) -> bool:
    """Every vertex on the inner side (within ``tol``) of every face plane. For a closed
    mesh that means it bounds a convex solid: a ray crosses it at most once inwards and
    once outwards, so the projections of its back faces never overlap. Meshes too big
    for this O(F V) check count as non-convex (only slower, never wrong)."""
    F = mesh.face_count
    V = mesh.vertices
    if F * len(V) > max_work:
        return False
    N = mesh.face_normals() * sign  # outward
    if np.any(np.linalg.norm(N, axis=1) == 0):
        return False
    first = V[mesh.face_indices[mesh.face_offsets[:-1]]]
    d = np.einsum("fk,fk->f", N, first)
    # planar faces only (a non-planar face's Newell plane says little)
    corner_face = np.repeat(np.arange(F), np.diff(mesh.face_offsets))
    off = np.einsum("ck,ck->c", V[mesh.face_indices], N[corner_face]) - d[corner_face]
    if np.max(np.abs(off)) > tol:
        return False
    return bool(np.max(V @ N.T - d[None, :]) <= tol)


def build_parts(scene, light_verts, tol: float) -> OccluderParts:
    """Convex planar parts of all occluder faces (see the module docstring).

    ``tol`` is the plane-distance tolerance (planarity, coplanarity, light sidedness).
    """
    p_verts, p_tags, p_pierce, p_mesh, p_face, p_closed, p_group = [], [], [], [], [], [], []
    fm, ff, fe = [], [], []
    nfeat = 0

    def new_feature(m, f, e):
        nonlocal nfeat
        fm.append(m)
        ff.append(f)
        fe.append(e)
        nfeat += 1
        return nfeat - 1

    for m, mesh in scene.occluders():
        F = mesh.face_count
        if F == 0:
            continue
        off = mesh.face_offsets
        idx = mesh.face_indices
        sizes = np.diff(off)
        face_of_corner = np.repeat(np.arange(F), sizes)
        local = np.arange(len(idx)) - off[face_of_corner]
        nxt = np.arange(len(idx)) + 1
        nxt[off[1:] - 1] = off[:-1]
        a, b = idx, idx[nxt]
        key = np.minimum(a, b) * (len(mesh.vertices) + 1) + np.maximum(a, b)
        uniq, first, inv = np.unique(key, return_index=True, return_inverse=True)
        base = nfeat
        fm.extend([m] * len(uniq))
        ff.extend(face_of_corner[first].tolist())
        fe.extend(local[first].tolist())
        nfeat += len(uniq)
        corner_tag = base + inv.reshape(-1)
        closed_sign = _closed_orientation(mesh, a, b, light_verts, tol)
        cgroup = m if (closed_sign != 0 and _is_convex_solid(mesh, closed_sign, tol)) else -1
        pierce_base = nfeat
        fm.extend([m] * F)
        ff.extend(range(F))
        fe.extend([-1] * F)
        nfeat += F
        V = mesh.vertices
        for n in np.unique(sizes):
            faces = np.nonzero(sizes == n)[0]
            cidx = off[faces][:, None] + np.arange(n)[None, :]
            P = V[idx[cidx]]  # (G, n, 3)
            T = corner_tag[cidx]
            N = _newell(P)
            ln = np.linalg.norm(N, axis=1)
            ext = np.max(np.ptp(P, axis=1), axis=1)
            ok = ln > 1e-14 * np.maximum(ext, 1e-300) ** 2
            unit = np.zeros_like(N)
            unit[ok] = N[ok] / ln[ok, None]
            good = ok.copy()
            if n > 3:
                dist = np.abs(np.einsum("gnk,gk->gn", P - P.mean(axis=1, keepdims=True), unit))
                planar = dist.max(axis=1) <= tol
                E = np.roll(P, -1, axis=1) - P
                turn = np.einsum("gnk,gk->gn", np.cross(E, np.roll(E, -1, axis=1)), unit)
                convex = turn.min(axis=1) >= -1e-12 * np.maximum(ext, 1e-300) ** 2
                good = ok & planar & convex
            for g in np.nonzero(good)[0]:
                p_verts.append(P[g])
                p_tags.append(T[g])
                p_pierce.append(pierce_base + faces[g])
                p_mesh.append(m)
                p_face.append(faces[g])
                p_closed.append(closed_sign)
                p_group.append(cgroup)
            for g in np.nonzero(ok & ~good)[0]:
                # non-convex or non-planar: ear-clip in the Newell projection
                u = unit[g]
                ax = np.argmax(np.abs(u))
                keep = [i for i in range(3) if i != ax]
                pts2 = [tuple(p) for p in P[g][:, keep].tolist()]
                tris = _ear_clip(pts2)
                diag = {}
                f = int(faces[g])
                for tri in tris:
                    tv, tt = [], []
                    for k in range(3):
                        i, j = tri[k], tri[(k + 1) % 3]
                        tv.append(P[g][i])
                        if (j - i) % n == 1:
                            tt.append(T[g][i])
                        elif (i - j) % n == 1:
                            tt.append(T[g][j])
                        else:
                            dk = (min(i, j), max(i, j))
                            if dk not in diag:
                                diag[dk] = new_feature(m, f, n + len(diag))
                            tt.append(diag[dk])
                    tv = np.array(tv)
                    nn = np.cross(tv[1] - tv[0], tv[2] - tv[0])
                    if np.linalg.norm(nn) <= 1e-14 * max(float(np.max(np.ptp(tv, axis=0))), 1e-300) ** 2:
                        continue
                    p_verts.append(tv)
                    p_tags.append(np.array(tt))
                    p_pierce.append(pierce_base + f)
                    p_mesh.append(m)
                    p_face.append(f)
                    p_closed.append(closed_sign)
                    p_group.append(cgroup)

    P = len(p_verts)
    W = max([len(v) for v in p_verts], default=3)
    verts = np.zeros((P, W, 3))
    tags = np.zeros((P, W), dtype=np.int64)
    count = np.zeros(P, dtype=np.int64)
    for i, (v, t) in enumerate(zip(p_verts, p_tags)):
        k = len(v)
        verts[i, :k] = v
        verts[i, k:] = v[0]
        tags[i, :k] = t
        count[i] = k
    valid = np.arange(W)[None, :] < count[:, None]
    if P:
        N = _newell(np.where(valid[..., None], verts, verts[:, :1]))
        normal = N / np.linalg.norm(N, axis=1)[:, None]
        cen = (verts * valid[..., None]).sum(axis=1) / count[:, None]
        offset = np.einsum("pk,pk->p", normal, cen)
        sd = light_verts @ normal.T - offset[None, :]  # (k, P)
        light_side = np.where(np.all(sd > tol, axis=0), 1, np.where(np.all(sd < -tol, axis=0), -1, 0))
        lo = verts.min(axis=1)
        hi = verts.max(axis=1)
        center = 0.5 * (lo + hi)
        radius = np.linalg.norm(verts - center[:, None, :], axis=2).max(axis=1)
    else:
        center = np.zeros((0, 3))
        radius = np.zeros(0)
        normal = np.zeros((0, 3))
        offset = np.zeros(0)
        light_side = np.zeros(0, dtype=np.int64)
        lo = hi = np.zeros((0, 3))
    return OccluderParts(
        verts=verts,
        count=count,
        tags=tags,
        pierce=np.array(p_pierce, dtype=np.int64),
        normal=normal,
        offset=offset,
        lo=lo,
        hi=hi,
        light_side=light_side.astype(np.int64),
        mesh=np.array(p_mesh, dtype=np.int64),
        face=np.array(p_face, dtype=np.int64),
        closed=np.array(p_closed, dtype=np.int64),
        convex_group=np.array(p_group, dtype=np.int64),
        center=center,
        radius=radius,
        feat_mesh=np.array(fm, dtype=np.int64),
        feat_face=np.array(ff, dtype=np.int64),
        feat_edge=np.array(fe, dtype=np.int64),
    )


class UniformGrid:
    """Uniform grid over part AABBs (CSR: cell -> part ids)."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, max_dim: int = 48):
        P = len(lo)
        self.size = P
        if P == 0:
            self.origin = np.zeros(3)
            self.cell = np.ones(3)
            self.dims = np.ones(3, dtype=np.int64)
            self.offsets = np.zeros(2, dtype=np.int64)
            self.items = np.zeros(0, dtype=np.int64)
            return
        glo, ghi = lo.min(axis=0), hi.max(axis=0)
        ext = np.maximum(ghi - glo, 1e-9 * max(float(np.max(ghi - glo)), 1e-300))
        target = max(8, 2 * P)
        c = (np.prod(ext) / target) ** (1.0 / 3.0)
        dims = np.clip(np.ceil(ext / c), 1, max_dim).astype(np.int64)
        self.origin = glo
        self.cell = ext / dims
        self.dims = dims
        i0 = self._cell_index(lo)
        i1 = self._cell_index(hi)
        span = i1 - i0 + 1
        cnt = np.prod(span, axis=1)
        owner = np.repeat(np.arange(P), cnt)
        k = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        sx, sy = span[owner, 0], span[owner, 1]
        ix = i0[owner, 0] + k % sx
        iy = i0[owner, 1] + (k // sx) % sy
        iz = i0[owner, 2] + k // (sx * sy)
        cell = (iz * dims[1] + iy) * dims[0] + ix
        order = np.argsort(cell, kind="stable")
        self.items = owner[order]
        self.offsets = np.zeros(int(np.prod(dims)) + 1, dtype=np.int64)
        np.add.at(self.offsets, cell + 1, 1)
        self.offsets = np.cumsum(self.offsets)

    def _cell_index(self, p):
        i = np.floor((p - self.origin) / self.cell).astype(np.int64)
        return np.clip(i, 0, self.dims - 1)

    def query(self, lo, hi) -> np.ndarray:
        """Sorted unique ids of parts whose cells overlap the box [lo, hi]."""
        if self.size == 0:
            return np.zeros(0, dtype=np.int64)
        glo = self.origin
        ghi = self.origin + self.cell * self.dims
        if np.any(hi < glo) or np.any(lo > ghi):
            return np.zeros(0, dtype=np.int64)
        i0 = self._cell_index(np.asarray(lo))
        i1 = self._cell_index(np.asarray(hi))
        xs = np.arange(i0[0], i1[0] + 1)
        ys = np.arange(i0[1], i1[1] + 1)
        zs = np.arange(i0[2], i1[2] + 1)
        cells = ((zs[:, None, None] * self.dims[1] + ys[None, :, None]) * self.dims[0] + xs[None, None, :]).ravel()
        s, e = self.offsets[cells], self.offsets[cells + 1]
        cnt = e - s
        tot = int(cnt.sum())
        if tot == 0:
            return np.zeros(0, dtype=np.int64)
        pos = np.arange(tot) - np.repeat(np.cumsum(cnt) - cnt, cnt) + np.repeat(s, cnt)
        return np.unique(self.items[pos])


def _side_normals(X, light_verts):
    """(N, k, 3) unit normals of the planes through each point and each light edge,
    pointing into the pyramid."""
    k = len(light_verts)
    ra = light_verts[None, :, :] - X[:, None, :]
    rb = np.roll(light_verts, -1, axis=0)[None, :, :] - X[:, None, :]
    Ns = np.cross(rb, ra)
    return Ns / np.linalg.norm(Ns, axis=2, keepdims=True)


def _pair_tests(parts, X, Nrm, H, SN, nL, pts, cand, llo, lhi, tol, pre):
    """Conservative per-pair tests (identical in both culling modes) of every point
    ``pts`` against every part ``cand``; returns the surviving pairs (point, part).

    First, densely over the (part, point) table (three small matrix products): the
    part's bounding sphere wholly outside a side plane of the pyramid (x, light), the
    horizon or the light plane (signed distances ``center . n - x . n``, with the
    per-point ``x . n`` in ``pre``); then, on the surviving pairs: the part's plane within
    ``tol`` of ``x`` (coplanar); ``x`` and the light on one side of it; ``x`` in front of a
    face of a closed mesh (only back faces count, see ``_closed_orientation``); the
    AABBs of part and pyramid disjoint."""
    xs, xn, hx = pre  # (N, k) x . SN_i, (N,) x . n, (N,) h - x . nL
    C = parts.center[cand]
    r = (parts.radius[cand] + tol)[:, None]
    t = len(pts)
    k = SN.shape[1]
    keep = np.all((C @ SN[pts].reshape(t * k, 3).T).reshape(len(cand), t, k) - xs[pts][None] >= -r[..., None], axis=2)
    keep &= C @ Nrm[pts].T - xn[pts][None, :] >= -r
    keep &= (C @ nL)[:, None] + hx[pts][None, :] >= -r
    mi, ti = np.nonzero(keep)
    pi, fi = pts[ti], cand[mi]
    dx = np.einsum("mk,mk->m", parts.normal[fi], X[pi]) - parts.offset[fi]
    ls = parts.light_side[fi]
    cl = parts.closed[fi]
    keep = (np.abs(dx) > tol) & ~((ls != 0) & (np.sign(dx) == ls)) & ~((cl != 0) & (cl * dx > 0))
    pi, fi = pi[keep], fi[keep]
    plo = np.minimum(X[pi], llo)
    phi = np.maximum(X[pi], lhi)
    keep = np.all(parts.lo[fi] <= phi + tol, axis=1) & np.all(parts.hi[fi] >= plo - tol, axis=1)
    return pi[keep], fi[keep]


def _tile_culled(parts, cand, corners, light_verts, o_nL, nL, tol):
    """Parts ``cand`` that :func:`_pair_tests` culls for *every* point of a tile whose
    bounding box has the 8 ``corners``, by the bounding sphere wholly behind the light
    plane or wholly outside one side plane of the pyramid (x, light).

    Side plane i through ``x`` and light edge ``a -> b`` has the normal
    ``n(x) = (b - x) x (a - x) = b x a + x x (b - a)``, affine in ``x``; the test keeps the
    pair iff ``g(x) = (c - x) . n(x) + r |n(x)| >= 0`` (``c, r`` the sphere), where
    ``(c - x) . n(x) = det(c - x, b - c, a - c)`` is affine too, so ``g`` is convex and its
    maximum over the box is at a corner: ``g < 0`` at the 8 corners means every point of
    the tile drops the pair. The light-plane test ``(c - x) . nL + h(x) >= -r`` depends on
    ``x`` only through ``x . nL - h(x)`` (the light plane's offset ``o_nL``, up to rounding;
    the largest over the tile is passed). Both are applied with the radius enlarged by ``1e-3 tol``
    (``1e-9 R``), far above the rounding of either computation, so the per-pair tests
    (which run on the survivors) would drop every part dropped here: the pairs are the
    same as without this test, and as with the full scan."""
    c = parts.center[cand]
    r = parts.radius[cand] + tol + 1e-3 * tol
    gone = c @ nL - o_nL < -r
    k = len(light_verts)
    a = light_verts[None, :, :] - corners[:, None, :]  # (8, k, 3)
    b = np.roll(light_verts, -1, axis=0)[None, :, :] - corners[:, None, :]
    n = np.cross(b, a)
    ln = np.linalg.norm(n, axis=2)
    # a corner (nearly) on a light edge's line has no reliable plane: no tile culling by it
    ok = np.all(ln > 1e-9 * np.linalg.norm(a, axis=2) * np.linalg.norm(b, axis=2), axis=0)  # (k,)
    if not np.any(ok):
        return gone
    n = n[:, ok] / ln[:, ok, None]  # (8, k', 3) unit
    off = np.einsum("cik,ck->ci", n, corners)  # (8, k')
    d = (c @ n.reshape(-1, 3).T).reshape(len(cand), 8, -1) - off[None]  # (m, 8, k')
    gone |= np.any(np.all(d < -r[:, None, None], axis=1), axis=1)
    return gone


def candidate_pairs(parts, grid, X, Nrm, H, light_verts, tol, tile: int = 64):
    """(point index, part index) pairs that may occlude, for points ``X`` (N, 3) with
    unit normals ``Nrm`` and heights ``H`` above the light plane.

    With ``grid`` (a :class:`UniformGrid`) the parts are found per spatial tile of
    ``tile`` points; with ``grid=None`` every part is paired with every point (full
    scan). The same conservative per-pair tests follow in both cases.
    """
    N = len(X)
    P = parts.size
    if N == 0 or P == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    llo, lhi = light_verts.min(axis=0), light_verts.max(axis=0)
    SN = _side_normals(X, light_verts)
    nL = _newell(light_verts)
    nL = nL / np.linalg.norm(nL)
    pre = (np.einsum("nk,nik->ni", X, SN), np.einsum("nk,nk->n", X, Nrm), H - X @ nL)
    if grid is not None:
        tile = int(np.clip(200_000 // max(P, 1), tile, 4096))
        lo, hi = X.min(axis=0), X.max(axis=0)
        q = np.floor((X - lo) / np.maximum(hi - lo, 1e-300) * 15.999).astype(np.int64)
        order = np.lexsort((q[:, 0], q[:, 1], q[:, 2]))
    else:
        order = np.arange(N)
        tile = max(1, min(N, 200000 // max(P, 1)))
    out_p, out_f = [], []
    allp = np.arange(P)
    for s in range(0, N, tile):
        pts = order[s : s + tile]
        if grid is not None:
            tlo, thi = X[pts].min(axis=0), X[pts].max(axis=0)
            cand = grid.query(np.minimum(tlo, llo) - tol, np.maximum(thi, lhi) + tol)
            if len(cand):
                # tile-level version of the plane tests: the signed distance is linear,
                # so its range over the tile's box is spanned by the 8 corners; cull a
                # part only when every point of the tile would be culled per pair
                corners = np.array([[a, b, c] for a in (tlo[0], thi[0]) for b in (tlo[1], thi[1]) for c in (tlo[2], thi[2])])
                dxc = corners @ parts.normal[cand].T - parts.offset[cand][None, :]  # (8, c)
                dmin, dmax = dxc.min(axis=0), dxc.max(axis=0)
                ls = parts.light_side[cand]
                cl = parts.closed[cand]
                gone = ((ls > 0) & (dmin > tol)) | ((ls < 0) & (dmax < -tol))
                gone |= ((cl > 0) & (dmin > tol)) | ((cl < 0) & (dmax < -tol))
                gone |= (dmax < tol) & (dmin > -tol)
                # tile-level versions of the per-pair AABB, light-plane and side-plane
                # tests (see _tile_culled): only parts every point of the tile would lose
                gone |= np.any(parts.lo[cand] > np.maximum(thi, lhi) + tol, axis=1)
                gone |= np.any(parts.hi[cand] < np.minimum(tlo, llo) - tol, axis=1)
                o_nL = float(np.max(X[pts] @ nL - H[pts]))  # the light plane's offset, as H sees it
                gone |= _tile_culled(parts, cand, corners, light_verts, o_nL, nL, tol)
                cand = cand[~gone]
        else:
            cand = allp
        if len(cand) == 0:
            continue
        pi, fi = _pair_tests(parts, X, Nrm, H, SN, nL, pts, cand, llo, lhi, tol, pre)
        out_p.append(pi)
        out_f.append(fi)
    if not out_p:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    pi = np.concatenate(out_p)
    fi = np.concatenate(out_f)
    o = np.lexsort((fi, pi))
    return pi[o], fi[o]


def clip_padded(P, T, cnt, f, plane_tag):
    """Clip padded convex polygons by halfspaces ``f >= 0`` (Sutherland–Hodgman).

    ``P`` (M, W, D) vertices, ``T`` (M, W) edge tags, ``cnt`` (M,) counts, ``f`` (M, W)
    signed values at the vertices, ``plane_tag`` (M,) tag for the new edge on the plane.
    Returns ``(P, T, cnt)`` compacted (invalid slots hold copies of vertex 0). Zero-length
    edges may remain (harmless: they contribute nothing anywhere).
    """
    M, W = T.shape
    if M == 0:
        return P, T, cnt
    j = np.arange(W)[None, :]
    valid = j < cnt[:, None]
    nxt = np.where(j + 1 < cnt[:, None], j + 1, 0)
    rows = np.arange(M)[:, None]
    fn = f[rows, nxt]
    ins = f >= 0
    insn = fn >= 0
    keep_v = valid & ins
    cross = valid & (ins != insn)
    denom = np.where(cross, f - fn, 1.0)
    t = np.where(cross, f / denom, 0.0)
    Pn = P[rows, nxt]
    X = P + t[..., None] * (Pn - P)
    tagx = np.where(ins, plane_tag[:, None], T)
    # interleave: slot 2j = vertex j, slot 2j+1 = crossing on edge j; the kept slots, in
    # row-major order, fill the first newcnt slots of each output row
    V2 = np.stack([keep_v, cross], axis=2).reshape(M, 2 * W)
    P3, newcnt = compact_rows(np.stack([P, X], axis=2).reshape(M, 2 * W, P.shape[2]), V2)
    T3, _ = compact_rows(np.stack([T, tagx], axis=2).reshape(M, 2 * W, 1), V2)
    return P3, T3[..., 0], newcnt


def compact_rows(P, keep):
    """The slots of rows ``P`` (K, S, D) where ``keep`` (K, S), in order, in a new
    (K, max(kept, 3), D) array; slots past a row's count hold copies of its slot 0 (zeros
    if it keeps none). Returns (rows, counts). Slots move as opaque D-item records
    (a void view: plain copies, much faster than indexing the last axis along)."""
    K, S, D = P.shape
    cnt = keep.sum(axis=1)
    W = max(int(cnt.max()) if K else 0, 3)
    ok = np.arange(W)[None, :] < cnt[:, None]
    out = np.zeros((K, W, D), dtype=P.dtype)
    rec = np.dtype((np.void, P.dtype.itemsize * D))
    ov = out.view(rec).reshape(K, W)
    ov[ok] = np.ascontiguousarray(P).view(rec).reshape(K, S)[keep]
    pad = ~ok
    if np.any(pad):
        ov[pad] = ov[np.nonzero(pad)[0], 0]
    return out, cnt


def _pad_width(A, W):
    """Rows of ``A`` (M, w, ...) widened to ``W`` slots with copies of slot 0."""
    if A.shape[1] >= W:
        return A
    return np.concatenate([A, np.repeat(A[:, :1], W - A.shape[1], axis=1)], axis=1)


def clip_to_pyramids(parts, pi, fi, X, Nrm, H, light, frame, horizon_tag, tol=0.0):
    """Clip part ``fi[m]`` to the pyramid of point ``pi[m]`` and project it.

    ``X``, ``Nrm`` (N, 3) points and unit normals, ``H`` (N,) heights above the light
    plane (> 0). ``light`` (k, 3) vertices; ``frame`` = (o, u, v, nL) light-plane frame.
    Returns ``(rows, Q2, T, cnt)``: the pair indices that survive, their projected
    polygons in light-plane coordinates (M, W, 2), tags and counts.

    Part vertices within ``tol`` of the horizon plane of ``x`` are moved onto it (the
    plane-tolerance rule: a face edge shared with the receiver's own face, or any vertex
    lying in the receiver's tangent plane up to float32 noise, is *on* the horizon).
    Without this, noise of either sign leaves slivers: the neighbouring face of a convex
    fold would shadow a strip ~1e-10 wide along the horizon, and one of a concave fold
    would leave a visible strip between its edge and the horizon, so the backprojection's
    topology would depend on rounding. A polygon with no vertex strictly inside a
    clipping plane is dropped (it has no area).
    """
    o, u, v, nL = frame
    k = len(light)
    M = len(pi)
    if M == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 3, 2)), np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64)
    x = X[pi]
    Q = parts.verts[fi] - x[:, None, :]  # relative to the apex
    T = parts.tags[fi]
    cnt = parts.count[fi].copy()
    rows = np.arange(M)
    h = H[pi]
    nrm = Nrm[pi]

    # unit side-plane normals per distinct point (the same arithmetic as per pair)
    upts, uinv = np.unique(pi, return_inverse=True)
    SN = _side_normals(X[upts], light)  # (U, k, 3)
    # a part with every vertex more than 2 tol outside one side plane dies below anyway:
    # the horizon snap moves a vertex by at most tol and clipping only makes convex
    # combinations (to rounding), so no vertex ever gets strictly inside that plane
    far = 2.0 * tol + 1e-9 * float(np.abs(Q).max())
    fs = np.einsum("mwj,mij->mwi", Q, SN[uinv])  # (M, W, k); padding: copies of vertex 0
    out = np.any(np.all(fs < -far, axis=1), axis=1)
    # likewise a part with every vertex more than 2 tol inside every side plane is left
    # unchanged by the side-plane steps (no vertex ever gets outside): they are skipped
    inside = np.all(fs > far, axis=(1, 2))
    del fs
    if np.any(out):
        keep = ~out
        Q, T, cnt, rows, uinv = Q[keep], T[keep], cnt[keep], rows[keep], uinv[keep]
        nrm = nrm[keep]

    def step(fvals, tag):
        """Clip the live rows by ``fvals >= 0`` (``tag``: per-row tag of the new edge);
        a row with no vertex strictly inside is dropped before clipping."""
        nonlocal Q, T, cnt, rows, uinv
        valid = np.arange(fvals.shape[1])[None, :] < cnt[:, None]
        alive = np.any((fvals > 0) & valid, axis=1)
        if not np.all(alive):
            Q, T, cnt, rows, uinv = Q[alive], T[alive], cnt[alive], rows[alive], uinv[alive]
            fvals, tag, valid = fvals[alive], tag[alive], valid[alive]
        # alive rows have a vertex inside: those with one outside cross the plane
        cr = np.nonzero(np.any((fvals < 0) & valid, axis=1))[0]
        if len(cr):
            Qc, Tc, cc = clip_padded(Q[cr], T[cr], cnt[cr], fvals[cr], tag[cr])
            Wn = max(Q.shape[1], Qc.shape[1])
            if Wn > Q.shape[1]:
                Q = np.concatenate([Q, np.repeat(Q[:, :1], Wn - Q.shape[1], axis=1)], axis=1)
                T = np.concatenate([T, np.repeat(T[:, :1], Wn - T.shape[1], axis=1)], axis=1)
            if Qc.shape[1] < Wn:
                Qc = np.concatenate([Qc, np.repeat(Qc[:, :1], Wn - Qc.shape[1], axis=1)], axis=1)
                Tc = np.concatenate([Tc, np.repeat(Tc[:, :1], Wn - Tc.shape[1], axis=1)], axis=1)
            Q[cr], T[cr], cnt[cr] = Qc, Tc, cc  # Q, T, cnt are this function's own arrays
            if np.any(cc < 3):
                ok = cnt >= 3
                Q, T, cnt, rows, uinv = Q[ok], T[ok], cnt[ok], rows[ok], uinv[ok]

    # horizon: q . n >= 0, vertices within tol snapped onto the plane
    fh = np.einsum("mwk,mk->mw", Q, nrm)
    near = np.abs(fh) <= tol
    if np.any(near):
        Q = Q - np.where(near, fh, 0.0)[..., None] * nrm[:, None, :]
        fh = np.where(near, 0.0, fh)
    step(fh, np.full(len(rows), horizon_tag))
    # light plane: q . nL + h >= 0
    if len(rows):
        step(Q @ nL + h[rows][:, None], parts.pierce[fi[rows]])
    # side planes through x and light edge i: q . ((a_{i+1} - x) x (a_i - x)) >= 0
    skip = inside[rows]
    if np.any(skip):
        kept = Q[skip], T[skip], cnt[skip], rows[skip]
        Q, T, cnt, rows, uinv = Q[~skip], T[~skip], cnt[~skip], rows[~skip], uinv[~skip]
    for i in range(k):
        if not len(rows):
            break
        step(np.einsum("mwk,mk->mw", Q, SN[uinv, i]), np.full(len(rows), i))
    if np.any(skip):  # back together, in pair order
        Qs, Ts, cs, rs = kept
        Wn = max(Q.shape[1], Qs.shape[1])
        Q, T, cnt, rows = (
            np.concatenate([_pad_width(Q, Wn), _pad_width(Qs, Wn)]),
            np.concatenate([_pad_width(T, Wn), _pad_width(Ts, Wn)]),
            np.concatenate([cnt, cs]),
            np.concatenate([rows, rs]),
        )
        o_ = np.argsort(rows, kind="stable")
        Q, T, cnt, rows = Q[o_], T[o_], cnt[o_], rows[o_]
    if not len(rows):
        return rows, np.zeros((0, 3, 2)), np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64)
    x, h = x[rows], h[rows]
    delta = np.maximum(-(Q @ nL), 1e-300)
    scale = (h[:, None] / delta)[..., None]
    Y = x[:, None, :] - o + Q * scale  # on the light plane, relative to o
    Q2 = np.stack([Y @ u, Y @ v], axis=-1)
    return rows, Q2, T, cnt
