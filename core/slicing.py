# SPDX-License-Identifier: GPL-3.0-or-later
"""Slicing the scene by a plane: the two-dimensional scene of a cast (paper §3.1).

Casting a planar surface runs the flatland mesher in the plane, on the intersections of the
plane with the scene's faces (the *potential discontinuity segments*). Candidate faces come
from a uniform grid over face bounding boxes, as in [DF94]: only faces in cells the plane
crosses are intersected.

Classification of a face against the plane, with the tolerance ``tol`` of
``core.surfaces.d1`` (a vertex within ``tol`` of the plane is *on* it):

* the face crosses the plane: each piece of ``face ∩ plane`` is a **blocking** segment,
  tagged with its ``(mesh, face)``;
* the face lies in the plane: it is **coplanar** (a D1 generator of case (b)); it blocks no
  ray of the plane (rays graze it) and is reported separately;
* the face touches the plane along an edge or at a vertex only: it contributes nothing by
  itself. An edge lying in the plane blocks only when its incident faces lie on both sides
  (the solid passes through the plane along the edge); otherwise it is a **grazing** edge,
  non-blocking, reported separately (generators of case (a) are such edges).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .scene import Scene

__all__ = ["SliceSegment", "PlaneSlice", "PlaneSegments", "FaceGrid", "slice_scene", "slice_planes"]


@dataclass(frozen=True, eq=False)
class SliceSegment:
    """A blocking piece of ``face ∩ plane`` in 3D, with the face it lies on."""

    p: np.ndarray
    q: np.ndarray
    mesh: int
    face: int


@dataclass(eq=False)
class PlaneSlice:
    segments: list = field(default_factory=list)  # SliceSegment
    coplanar_faces: list = field(default_factory=list)  # (mesh, face)
    grazing_edges: dict = field(default_factory=dict)  # (mesh, a, b) -> (p, q)
    faces_tested: int = 0


class FaceGrid:
    """Uniform grid over the bounding boxes of all faces of a scene (built once), plus the
    flat corner arrays that :func:`slice_scene` works on (vectorised over faces)."""

    def __init__(self, scene: Scene, cells_per_axis: int | None = None):
        pos, vid, sizes, ids, nrm = [], [], [], [], []
        for mid, mesh in enumerate(scene.meshes):
            if not mesh.face_count:
                continue
            pos.append(mesh.vertices[mesh.face_indices])
            vid.append(mesh.face_indices)
            sizes.append(np.diff(mesh.face_offsets))
            ids.append(np.stack([np.full(mesh.face_count, mid), np.arange(mesh.face_count)], axis=1))
            nrm.append(mesh.face_normals())
        self.scene = scene
        if not ids:
            self.ids = np.zeros((0, 2), dtype=np.int64)
            self.cell_keys = np.zeros((0, 3), dtype=np.int64)
            self.cell_faces = []
            return
        self.pos = np.concatenate(pos)  # (C, 3) corner positions
        self.vid = np.concatenate(vid)  # (C,) mesh-local vertex index per corner
        self.sizes = np.concatenate(sizes)
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(np.int64)
        self.ids = np.concatenate(ids)
        self.normals = np.concatenate(nrm)
        n = len(self.ids)
        starts = self.offsets[:-1]
        lo = np.minimum.reduceat(self.pos, starts, axis=0)
        hi = np.maximum.reduceat(self.pos, starts, axis=0)
        self.convex = self._convexity()
        self.face_centre = 0.5 * (lo + hi)  # per-face bounding boxes (slice_planes' prefilter)
        self.face_half = 0.5 * (hi - lo)
        self.face_of = np.repeat(np.arange(n), self.sizes)  # face of each corner
        nxt = np.arange(len(self.pos)) + 1
        nxt[self.offsets[1:] - 1] = self.offsets[:-1]
        self.next_corner = nxt  # the next corner of the same face
        res = cells_per_axis or max(1, min(64, int(round(n ** (1 / 3)))))
        self.lo = lo.min(axis=0)
        extent = np.maximum(hi.max(axis=0) - self.lo, 1e-12)
        self.size = extent / res
        c0 = np.clip(np.floor((lo - self.lo) / self.size).astype(np.int64), 0, res - 1)
        c1 = np.clip(np.floor((hi - self.lo) / self.size).astype(np.int64), 0, res - 1)
        cells: dict = {}
        for i in range(n):
            for x in range(c0[i, 0], c1[i, 0] + 1):
                for y in range(c0[i, 1], c1[i, 1] + 1):
                    for z in range(c0[i, 2], c1[i, 2] + 1):
                        cells.setdefault((x, y, z), []).append(i)
        self.cell_keys = np.array(list(cells.keys()), dtype=np.int64).reshape(-1, 3)
        self.cell_faces = [np.array(v, dtype=np.int64) for v in cells.values()]

    def _convexity(self) -> np.ndarray:
        """Per face: convex (every turn agrees with the Newell normal, within rounding)."""
        C = len(self.pos)
        face = np.repeat(np.arange(len(self.sizes)), self.sizes)
        nxt = np.arange(C) + 1
        nxt[self.offsets[1:] - 1] = self.offsets[:-1]
        nxt2 = nxt[nxt]
        a, b, c = self.pos, self.pos[nxt], self.pos[nxt2]
        turn = np.einsum("ij,ij->i", np.cross(b - a, c - b), self.normals[face])
        scale = np.linalg.norm(b - a, axis=1) * np.linalg.norm(c - b, axis=1)
        bad = turn < -1e-9 * scale
        return np.add.reduceat(bad.astype(np.int64), self.offsets[:-1]) == 0

    def faces_near_plane(self, n: np.ndarray, d: float, tol: float) -> np.ndarray:
        """Indices (into ``ids``) of faces in grid cells the plane ``n.x = d`` meets."""
        if not len(self.cell_keys):
            return np.zeros(0, dtype=np.int64)
        half = 0.5 * self.size
        centre = self.lo + self.cell_keys * self.size + half
        radius = np.abs(n) @ half
        hit = np.flatnonzero(np.abs(centre @ n - d) <= radius + tol)
        if not len(hit):
            return np.zeros(0, dtype=np.int64)
        return np.unique(np.concatenate([self.cell_faces[k] for k in hit]))


def _crossing_points(cross, owner, P, sd, sg, nxt):
    """Where the plane cuts the selected faces (``cross`` per face, ``owner`` per corner):
    points on edges whose ends lie strictly on either side, and corners on the plane.
    Returns the points and their faces (edge points first, then corners)."""
    sel = cross[owner]
    zero_v = sel & (sg == 0)
    i = np.flatnonzero(sel & (sg * sg[nxt] < 0))
    t = sd[i] / (sd[i] - sd[nxt[i]])
    pts = np.concatenate([P[i] + t[:, None] * (P[nxt[i]] - P[i]), P[zero_v]])
    return pts, np.concatenate([owner[i], owner[zero_v]])


def _in_plane_edges(key, sides, e):
    """Mesh edges lying in the cutting plane, grouped by ``key`` (one row per face corner
    ``e`` on such an edge, ``sides``: the side of the plane its face lies on, -1/0/+1).
    Returns the unique keys, the first corner of each and whether the solid passes through
    the plane there (faces on both sides, or a face in the plane) -- then the edge blocks;
    otherwise it only grazes."""
    uk, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    plus = np.zeros(len(uk), dtype=bool)
    minus = np.zeros(len(uk), dtype=bool)
    zero = np.zeros(len(uk), dtype=bool)
    np.logical_or.at(plus, inv, sides > 0)
    np.logical_or.at(minus, inv, sides < 0)
    np.logical_or.at(zero, inv, sides == 0)
    first = np.zeros(len(uk), dtype=np.int64)
    first[inv[::-1]] = e[::-1]
    return uk, first, (plus & minus) | zero


def slice_scene(scene: Scene, n: np.ndarray, d: float, tol: float, grid: FaceGrid | None = None,
                meshes=None) -> PlaneSlice:
    """Intersect the plane ``n.x = d`` with the scene's faces (see the module docstring).

    ``meshes`` restricts the slice to those object ids (default: all). Vectorised over the
    candidate faces; only non-convex crossing faces take a per-face path.
    """
    n = np.asarray(n, dtype=np.float64)
    out = PlaneSlice()
    if grid is None:
        grid = FaceGrid(scene)
    cand = grid.faces_near_plane(n, d, tol)
    if meshes is not None and len(cand):
        cand = cand[np.isin(grid.ids[cand, 0], np.fromiter(meshes, dtype=np.int64))]
    out.faces_tested = int(len(cand))
    if not len(cand):
        return out
    sizes = grid.sizes[cand]
    starts = grid.offsets[cand]
    F = len(cand)
    local_off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    K = int(local_off[-1])
    face_of = np.repeat(np.arange(F), sizes)
    ci = starts[face_of] + (np.arange(K) - local_off[face_of])
    nxt = np.arange(K) + 1
    nxt[local_off[1:] - 1] = local_off[:-1]
    P = grid.pos[ci]
    sd = P @ n - d
    sg = np.where(sd > tol, 1, np.where(sd < -tol, -1, 0))
    has_pos = np.add.reduceat((sg > 0).astype(np.int64), local_off[:-1]) > 0
    has_neg = np.add.reduceat((sg < 0).astype(np.int64), local_off[:-1]) > 0
    coplanar = ~has_pos & ~has_neg
    crossing = has_pos & has_neg
    side = np.where(crossing, 0, np.where(has_pos, 1, -1))
    mids = grid.ids[cand]
    for f in np.flatnonzero(coplanar):
        out.coplanar_faces.append((int(mids[f, 0]), int(mids[f, 1])))

    # Edges lying in the plane, from faces that are not in it: grazing or blocking.
    in_plane = (sg == 0) & (sg[nxt] == 0) & ~coplanar[face_of]
    if np.any(in_plane):
        e = np.flatnonzero(in_plane)
        va, vb = grid.vid[ci[e]], grid.vid[ci[nxt[e]]]
        mesh_e = mids[face_of[e], 0]
        lo_v, hi_v = np.minimum(va, vb), np.maximum(va, vb)
        key = np.stack([mesh_e, lo_v, hi_v], axis=1)
        uk, first, through = _in_plane_edges(key, side[face_of[e]], e)
        for k in range(len(uk)):
            j = first[k]
            p, q = P[j], P[nxt[j]]
            kk = (int(uk[k, 0]), int(uk[k, 1]), int(uk[k, 2]))
            if through[k]:
                out.segments.append(SliceSegment(p, q, kk[0], -1))  # the solid passes through here
            else:
                out.grazing_edges[kk] = (p, q)

    # Crossing faces: convex ones in one vectorised pass (the section is the segment
    # between the extreme crossing points along the line), others one by one.
    cross_convex = crossing & grid.convex[cand]
    if np.any(cross_convex):
        pts, fid = _crossing_points(cross_convex, face_of, P, sd, sg, nxt)
        line = np.cross(n, grid.normals[cand[fid]])
        par = np.einsum("ij,ij->i", pts, line)
        order = np.lexsort((par, fid))
        fid, pts = fid[order], pts[order]
        firsts = np.flatnonzero(np.r_[True, fid[1:] != fid[:-1]])
        lasts = np.r_[firsts[1:] - 1, len(fid) - 1]
        for a, b in zip(firsts, lasts):
            if a == b:
                continue
            f = fid[a]
            out.segments.append(SliceSegment(pts[a], pts[b], int(mids[f, 0]), int(mids[f, 1])))
    for f in np.flatnonzero(crossing & ~grid.convex[cand]):
        a, b = local_off[f], local_off[f + 1]
        for p, q in _crossing_pieces(P[a:b], sd[a:b], sg[a:b], n):
            out.segments.append(SliceSegment(p, q, int(mids[f, 0]), int(mids[f, 1])))
    return out


def _crossing_pieces(pts, s, sign, n):
    """Pieces of a planar polygon's intersection with the plane (face crosses it).

    Crossing points are where an edge changes strict sign, or a vertex on the plane between
    vertices of opposite signs; they are sorted along the intersection line and paired
    (even-odd rule), which is exact for convex faces and for simple non-convex ones.
    """
    k = len(pts)
    # Symbolic rule for vertices on the plane: give them the sign of the previous nonzero
    # vertex, so that a touching vertex does not count as a crossing.
    eff = sign.copy()
    nz = np.flatnonzero(sign)
    last = sign[nz[-1]]
    for i in range(k):
        if sign[i] == 0:
            eff[i] = last
        else:
            last = sign[i]
    crossings = []
    for i in range(k):
        j = (i + 1) % k
        if eff[i] != eff[j]:
            if sign[j] == 0:
                crossings.append(pts[j])
            elif sign[i] == 0:
                crossings.append(pts[i])
            else:
                t = s[i] / (s[i] - s[j])
                crossings.append(pts[i] + t * (pts[j] - pts[i]))
    if len(crossings) < 2:
        return []
    c = np.array(crossings)
    axis = c[np.argmax(np.linalg.norm(c - c[0], axis=1))] - c[0]
    if not np.any(axis):
        return []
    order = np.argsort((c - c[0]) @ axis)
    c = c[order]
    return [(c[i], c[i + 1]) for i in range(0, len(c) - 1, 2)]


@dataclass(eq=False)
class PlaneSegments:
    """The blocking segments of many plane slices, as flat arrays sorted by plane."""

    plane: np.ndarray  # (S,) index of the plane
    p: np.ndarray  # (S, 3)
    q: np.ndarray  # (S, 3)
    mesh: np.ndarray  # (S,)
    face: np.ndarray  # (S,) -1 for a mesh edge lying in the plane with the solid through it


def slice_planes(grid: FaceGrid, N: np.ndarray, D: np.ndarray, tol: float,
                 budget: int = 1_000_000, sector=None) -> PlaneSegments:
    """The ``segments`` of :func:`slice_scene` for every plane ``N[i] . x = D[i]`` at once,
    in the same order within each plane (so casting sees exactly the same slice), vectorised
    over (plane, face) pairs. Faces are prefiltered by their bounding boxes (a face whose
    corners are all farther than ``tol`` from the plane contributes nothing); ``budget``
    bounds the size of the plane-by-face test of one chunk.

    ``sector = (O, ga, gb, double, margin)`` (per-plane arrays) restricts each slice to the
    cone ``ga.(x - O) >= 0, gb.(x - O) >= 0`` (and its opposite where ``double``): a face
    whose corners all lie outside by more than ``margin`` is skipped (its piece of the slice
    lies outside too). Edges lying in the plane outside the sector may then be classified
    from part of their faces; inside it every face of theirs is kept."""
    N = np.asarray(N, dtype=np.float64).reshape(-1, 3)
    D = np.asarray(D, dtype=np.float64).reshape(-1)
    W = len(N)
    parts = []
    F = len(grid.ids)
    if W and F:
        step = max(1, budget // F)
        for w0 in range(0, W, step):
            sec = None if sector is None else tuple(x[w0:w0 + step] for x in sector)
            parts.append(_slice_chunk(grid, N[w0:w0 + step], D[w0:w0 + step], tol, w0, sec))
    if not parts:
        z = np.zeros(0, dtype=np.int64)
        return PlaneSegments(z, np.zeros((0, 3)), np.zeros((0, 3)), z, z)
    return PlaneSegments(*(np.concatenate([p[k] for p in parts]) for k in range(5)))


def _slice_chunk(grid, N, D, tol, w0, sector=None):
    z = np.zeros(0, dtype=np.int64)
    empty = (z, np.zeros((0, 3)), np.zeros((0, 3)), z, z)
    # |n . c - d| <= |n| . h + 2 tol, by broadcasting (a k = 3 matrix product is memory
    # bound, and BLAS threads only contend on a shared machine)
    c, h = grid.face_centre, grid.face_half
    an = np.abs(N)
    gap = N[:, 0:1] * c[:, 0]
    gap += N[:, 1:2] * c[:, 1]
    gap += N[:, 2:3] * c[:, 2]
    gap -= D[:, None]
    np.abs(gap, out=gap)
    for k in range(3):
        gap -= an[:, k:k + 1] * h[:, k]
    pw, pf = np.nonzero(gap <= 2.0 * tol)  # (plane, face) pairs, sorted by plane then face
    if sector is not None and len(pw):
        # Bounding boxes wholly outside the sector (by the margin) first (the corners below).
        O, ga, gb, double, margin = sector
        rel = c[pf] - O[pw]
        hf = h[pf]
        m = margin[pw]
        out_p = np.zeros(len(pw), dtype=bool)
        out_m = np.zeros(len(pw), dtype=bool)
        for g in (ga[pw], gb[pw]):
            cv = np.einsum("ij,ij->i", rel, g)
            rv = np.einsum("ij,ij->i", hf, np.abs(g))
            out_p |= cv + rv < -m
            out_m |= cv - rv > m
        keep = ~(out_p & (out_m | ~double[pw]))
        pw, pf = pw[keep], pf[keep]
    if not len(pw):
        return empty
    sizes = grid.sizes[pf]
    local_off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    K = int(local_off[-1])
    pair_of = np.repeat(np.arange(len(pf)), sizes)
    ci = grid.offsets[pf][pair_of] + (np.arange(K) - local_off[pair_of])
    nxt = np.arange(K) + 1
    nxt[local_off[1:] - 1] = local_off[:-1]
    P = grid.pos[ci]
    wc = pw[pair_of]
    sd = np.einsum("ij,ij->i", P, N[wc]) - D[wc]
    sg = np.where(sd > tol, 1, np.where(sd < -tol, -1, 0))
    has_pos = np.add.reduceat((sg > 0).astype(np.int64), local_off[:-1]) > 0
    has_neg = np.add.reduceat((sg < 0).astype(np.int64), local_off[:-1]) > 0
    coplanar = ~has_pos & ~has_neg
    crossing = has_pos & has_neg
    side = np.where(crossing, 0, np.where(has_pos, 1, -1))
    mids = grid.ids[pf]
    skip = None
    if sector is not None:
        O, ga, gb, double, margin = sector
        rel = P - O[wc]
        va = np.einsum("ij,ij->i", rel, ga[wc])
        vb = np.einsum("ij,ij->i", rel, gb[wc])
        m = margin[wc]
        starts = local_off[:-1]

        def every(x):
            return np.minimum.reduceat(x.astype(np.int8), starts) > 0

        out_plus = every(va < -m) | every(vb < -m)
        out_minus = every(va > m) | every(vb > m)
        skip = out_plus & (out_minus | ~double[pw])
        crossing = crossing & ~skip
    # (plane, category, rank) of every output segment: in-plane edges first (in the order of
    # their (mesh, a, b) keys), then convex crossing faces, then the others (by face).
    out_w, out_cat, out_rank, out_p, out_q, out_m, out_f = [], [], [], [], [], [], []

    in_plane = (sg == 0) & (sg[nxt] == 0) & ~coplanar[pair_of]
    if skip is not None:
        in_plane &= ~skip[pair_of]
    if np.any(in_plane):
        e = np.flatnonzero(in_plane)
        va, vb = grid.vid[ci[e]], grid.vid[ci[nxt[e]]]
        mesh_e = mids[pair_of[e], 0]
        key = np.stack([pw[pair_of[e]], mesh_e, np.minimum(va, vb), np.maximum(va, vb)], axis=1)
        uk, first, through = _in_plane_edges(key, side[pair_of[e]], e)
        blk = np.flatnonzero(through)
        if len(blk):
            j = first[blk]
            out_w.append(uk[blk, 0])
            out_cat.append(np.zeros(len(blk), dtype=np.int64))
            out_rank.append(np.arange(len(blk)))
            out_p.append(P[j])
            out_q.append(P[nxt[j]])
            out_m.append(uk[blk, 1])
            out_f.append(np.full(len(blk), -1, dtype=np.int64))

    convex = grid.convex[pf]
    cross_convex = crossing & convex
    if np.any(cross_convex):
        pts, fid = _crossing_points(cross_convex, pair_of, P, sd, sg, nxt)
        line = np.cross(N[pw[fid]], grid.normals[pf[fid]])
        par = np.einsum("ij,ij->i", pts, line)
        # The extreme points along the line per face, as a stable sort by (face, par) would
        # give them (ties keep the input order): faces with two points directly, others sorted.
        byf = np.argsort(fid, kind="stable")  # two sorted runs: a linear merge
        fs = fid[byf]
        firsts = np.flatnonzero(np.r_[True, fs[1:] != fs[:-1]])
        cnt = np.diff(np.r_[firsts, len(fs)])
        t2 = firsts[cnt == 2]
        i0, i1 = byf[t2], byf[t2 + 1]
        swap = par[i1] < par[i0]
        a = np.where(swap, i1, i0)
        b = np.where(swap, i0, i1)
        many = np.flatnonzero(np.isin(fid, fs[firsts[cnt > 2]]))
        if len(many):
            order = many[np.lexsort((par[many], fid[many]))]
            fm = fid[order]
            f0 = np.flatnonzero(np.r_[True, fm[1:] != fm[:-1]])
            f1 = np.r_[f0[1:] - 1, len(fm) - 1]
            a = np.concatenate([a, order[f0]])
            b = np.concatenate([b, order[f1]])
        f = fid[a]
        out_w.append(pw[f])
        out_cat.append(np.ones(len(f), dtype=np.int64))
        out_rank.append(f)
        out_p.append(pts[a])
        out_q.append(pts[b])
        out_m.append(mids[f, 0])
        out_f.append(mids[f, 1])
    other = np.flatnonzero(crossing & ~convex)
    if len(other):
        rows = []
        for f in other.tolist():
            a, b = local_off[f], local_off[f + 1]
            for p, q in _crossing_pieces(P[a:b], sd[a:b], sg[a:b], N[pw[f]]):
                rows.append((f, p, q))
        if rows:
            f = np.array([r[0] for r in rows], dtype=np.int64)
            out_w.append(pw[f])
            out_cat.append(np.full(len(f), 2, dtype=np.int64))
            out_rank.append(np.arange(len(f)))
            out_p.append(np.array([r[1] for r in rows]))
            out_q.append(np.array([r[2] for r in rows]))
            out_m.append(mids[f, 0])
            out_f.append(mids[f, 1])
    if not out_w:
        return empty
    w = np.concatenate(out_w)
    cat = np.concatenate(out_cat)
    rank = np.concatenate(out_rank)
    order = np.lexsort((rank, cat, w))
    return (w[order] + w0, np.concatenate(out_p)[order], np.concatenate(out_q)[order],
            np.concatenate(out_m)[order], np.concatenate(out_f)[order])
