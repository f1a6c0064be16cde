# SPDX-License-Identifier: GPL-3.0-or-later
"""Split receiving faces along discontinuity curves (the face-splitting stage).

The *discontinuity mesh* is "a set of maximal cells on the faces of the scene such that
the backprojection is constant for all viewpoints within each cell. Adjacent cells on a
face are divided by discontinuity curves, which are the intersection of the face with
discontinuity surfaces" (Ghali & Stewart 1996, §1). This module turns a receiver
:class:`~core.scene.Mesh` plus the :class:`~core.curves.Curve` objects found on its faces
into a :class:`~core.subdivision.Subdivision` whose output faces never straddle a curve,
and labels every output face with the *cell* (connected region of its face's
arrangement, curves being the separators) it belongs to.

Per face with curves:

1. The face is projected to its plane: origin at the corner centroid, orthonormal axes
   ``(u, v)`` with ``u x v`` = the face's Newell normal (so counter-clockwise in 2D is the
   face's orientation) and ``u`` along its longest edge, coordinates divided by the
   face radius ``s`` (the largest centroid-corner distance) so that they lie in [-1, 1].
2. Every curve segment is clipped to the face polygon (convex or not). Parts within the
   snap distance of the boundary are dropped; their ends, and every point where a curve
   ends on, touches or crosses the boundary, become *boundary points*: snapped to the
   nearest corner, or to a parameter on the nearest face edge. Curve points inside the
   face closer than the snap distance merge.
3. Boundary points are collected per *original mesh edge* from every face (a curve on
   face A that ends on the edge A shares with B splits B's boundary too), merged along
   the edge, and become shared output vertices: the mesh stays conforming (no
   T-junctions, no cracks).
4. The face is triangulated with ``mathutils.geometry.delaunay_2d_cdt`` with output type
   1 (inside): the input face (its boundary loop including the inserted boundary
   points) bounds the result and every clipped curve piece is a constrained edge; the
   CDT computes the curve-curve intersections. Tried in Blender 5.0: type 0 adds the
   convex hull (wrong for non-convex faces); type 2 ("inside with holes") drops regions
   enclosed by closed curves; 3 returns the bare input faces; 4 and 5 return polygons
   (valid BMesh faces), not triangles.
   The CDT works in float32 internally (``mathutils`` parses coordinates as float), hence
   the face-relative normalisation and the face-relative floor on the snap distance;
   the CDT decides the combinatorics only, and every output position is then recomputed
   in float64 (input points are taken as given, curve-curve intersections are
   re-intersected from the float64 input segments).
5. Checked and repaired in float64: a triangle flattened by the float32 rounding (height
   below 5% of the snap distance) is removed by flipping its longest side, or dropped if
   it is a fold over the boundary; then the triangulation's boundary must be exactly
   the face's loop, else :class:`ArrangementError`. A curve-curve intersection within a
   quarter of the snap distance of the face boundary is made a boundary point (step 3,
   so the neighbour gets it too) and the faces are rebuilt (at most ``_MAX_ROUNDS``).
6. Cells: triangles are joined across every edge that is not a curve edge; the
   connected components are the face's cells (a curve that ends inside the face does
   not separate). Cells never span two original faces; ids are numbered over the mesh
   in face order (a face without curves is one cell).

Faces without curves are passed through as they are. If a neighbour's curve ends on one
of their edges, that boundary point is inserted into the polygon (still one polygon, not
triangulated), which is what conformity demands.

Snapping policy. ``tol`` (world units, default ``DEFAULT_RELATIVE_TOL`` = 1e-7 times the
mesh's bounding-box diagonal: Blender stores float32 coordinates, relative spacing
6e-8, so points closer than that cannot stay distinct in the written mesh). On a face of
radius ``s`` the snap distance is ``max(tol, FACE_RELATIVE_EPS * s)`` (the float32 CDT
cannot resolve less); points along one mesh edge merge within the largest snap distance
of the faces using it.

Interpolation weights (the :class:`~core.subdivision.Subdivision` contract): an output
vertex that is an original vertex has one-hot weight on its own corner (UVs there are
unchanged exactly); a point on an original edge has the two linear weights of that
edge; any other point of a triangle face has its exact barycentric coordinates, of an
n-gon its mean value coordinates (Floater 2003; Hormann & Floater 2006 for non-convex
polygons) in the face's 2D projection, which are exact at corners and linear on edges.
New vertex positions: the 2D point lifted to the face plane; for a non-planar face
(corners farther than the snap distance from the plane) the weighted sum of its corner
positions instead.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ._mathutils import geometry
from .subdivision import Subdivision

__all__ = [
    "DEFAULT_RELATIVE_TOL",
    "FACE_RELATIVE_EPS",
    "ArrangementError",
    "SplitStats",
    "split_mesh",
    "split_receivers",
    "mean_value_weights",
]

#: Default snap distance, relative to the mesh's bounding-box diagonal.
DEFAULT_RELATIVE_TOL = 1e-7
#: Floor of the snap distance relative to the face radius (float32 inside the CDT).
FACE_RELATIVE_EPS = 2.0**-20
#: Rounds of snapping near-boundary curve intersections before giving up.
_MAX_ROUNDS = 4

# Boundary-point references produced by clipping (see _clip_group).
_CORNER, _EDGE, _INTERIOR = 0, 1, 2


class ArrangementError(RuntimeError):
    """The arrangement of a face could not be built consistently (says which face)."""


@dataclass
class SplitStats:
    """What :func:`split_mesh` did. ``notes`` holds remarks (ignored zero-area faces,
    rounds of boundary snapping)."""

    faces_split: int = 0  # faces with curves, replaced by triangles
    faces_touched: int = 0  # faces without curves that got boundary points inserted
    vertices_added: int = 0  # new output vertices (on edges and inside faces)
    triangles: int = 0  # output triangles made by splitting
    curves_used: int = 0  # curves whose receiver mesh is this mesh
    cells: int = 0  # number of cells (every output face has one)
    tol: float = 0.0  # snap distance used (world units)
    max_off_plane: float = 0.0  # largest distance of a curve point from its face plane
    seconds: float = 0.0
    faces_failed: list = field(default_factory=list)  # with fallback=True: faces left unsplit
    notes: list = field(default_factory=list)


# ----------------------------------------------------------------------------- helpers


def _cross2(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def mean_value_weights(poly: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Mean value coordinates of points ``x`` (N, 2) in polygon ``poly`` (k, 2).

    Floater's formula with signed angles, so it is valid inside non-convex polygons
    (Hormann & Floater 2006): ``w_i = (tan(a_{i-1}/2) + tan(a_i/2)) / r_i`` normalised,
    with ``tan(a_i/2) = A_i / (r_i r_{i+1} + D_i)``. Exact at corners (one-hot) and
    linear on edges (handled explicitly). For a triangle these are the barycentric
    coordinates. Returns (N, k), rows summing to 1.
    """
    poly = np.asarray(poly, dtype=np.float64)
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    k = len(poly)
    N = len(x)
    out = np.zeros((N, k))
    if k == 3:
        a, b, c = poly
        det = _cross2(b - a, c - a)
        l1 = _cross2(c - b, x - b) / det
        l2 = _cross2(a - c, x - c) / det
        out[:, 0] = l1
        out[:, 1] = l2
        out[:, 2] = 1.0 - l1 - l2
        return out
    size = float(np.max(np.ptp(poly, axis=0)))
    s = poly[None, :, :] - x[:, None, :]  # (N, k, 2)
    r = np.linalg.norm(s, axis=2)
    s1 = np.roll(s, -1, axis=1)
    r1 = np.roll(r, -1, axis=1)
    A = _cross2(s, s1)
    D = np.sum(s * s1, axis=2)
    tiny = 1e-14 * size
    done = np.zeros(N, dtype=bool)
    # At a corner: one-hot.
    at_vertex = r <= tiny
    rows = np.nonzero(at_vertex.any(axis=1))[0]
    if len(rows):
        out[rows, np.argmax(at_vertex[rows], axis=1)] = 1.0
        done[rows] = True
    # On an edge (angle pi): linear.
    on_edge = (np.abs(A) <= 1e-13 * r * r1) & (D < 0) & ~done[:, None]
    rows = np.nonzero(on_edge.any(axis=1))[0]
    if len(rows):
        j = np.argmax(on_edge[rows], axis=1)
        ra, rb = r[rows, j], r1[rows, j]
        out[rows, j] = rb / (ra + rb)
        out[rows, (j + 1) % k] = ra / (ra + rb)
        done[rows] = True
    rest = np.nonzero(~done)[0]
    if len(rest):
        t = A[rest] / (r[rest] * r1[rest] + D[rest])  # tan(a_i / 2)
        w = (np.roll(t, 1, axis=1) + t) / r[rest]
        out[rest] = w / np.sum(w, axis=1, keepdims=True)
    return out


def _point_segment(X, A, B):
    """Distances (N, k) from points X (N, 2) to segments A->B ((k, 2), or (N, k, 2): one
    polygon per point) and the clamped parameters u."""
    if A.ndim == 2:
        A, B = A[None], B[None]
    E = B - A
    ee = np.einsum("...i,...i->...", E, E)
    ee = np.where(ee > 0, ee, 1.0)
    D = X[:, None, :] - A
    u = np.clip(np.einsum("...i,...i->...", D, E) / ee, 0.0, 1.0)
    R = D - u[..., None] * E
    return np.sqrt(np.einsum("...i,...i->...", R, R)), u


def _inside(X, A, B):
    """Even-odd point-in-polygon for points X (N, 2); polygon edges A->B ((k, 2) or
    (N, k, 2))."""
    if A.ndim == 2:
        A, B = A[None], B[None]
    ay, by = A[..., 1], B[..., 1]
    y = X[:, 1:2]
    straddle = (ay > y) != (by > y)
    dy = np.where(by != ay, by - ay, 1.0)
    xc = A[..., 0] + (y - ay) * (B[..., 0] - A[..., 0]) / dy
    hit = straddle & (X[:, 0:1] < xc)
    return (np.sum(hit, axis=1) % 2) == 1


class _Frame:
    """2D frame of one face (see the module docstring, step 1); built by :func:`_frames`."""

    __slots__ = ("P", "c", "n", "u", "v", "s", "q", "off_plane")

    def to2d(self, X):
        d = np.asarray(X) - self.c
        return np.stack([d @ self.u, d @ self.v], axis=-1) / self.s

    def to3d(self, x):
        x = np.asarray(x)
        return self.c + self.s * (x[..., 0:1] * self.u + x[..., 1:2] * self.v)


def _frames(V0, off, idx, fids):
    """Frames of faces ``fids`` (vectorised per face size): origin at the corner
    centroid, normal = normalised vector area, ``u`` along the longest edge (edges of
    axis-aligned faces stay axis-aligned in 2D, so collinear points stay collinear after
    the CDT's float32 rounding), scale = largest centroid-corner distance. Returns
    ``{face: _Frame}``; zero-area faces are left out."""
    out = {}
    fids = np.asarray(fids, dtype=np.int64)
    sizes = off[fids + 1] - off[fids]
    for k in np.unique(sizes).tolist():
        grp = fids[sizes == k]
        P = V0[idx[off[grp][:, None] + np.arange(k)[None, :]]]  # (g, k, 3)
        c = P.mean(axis=1)
        d = P - c[:, None, :]
        w = np.roll(d, -1, axis=1)
        n = np.cross(d, w).sum(axis=1)
        ln = np.linalg.norm(n, axis=1)
        e = w - d
        ee = np.einsum("gki,gki->gk", e, e)
        ei = e[np.arange(len(grp)), np.argmax(ee, axis=1)]
        ok = ln > 0
        n = n / np.where(ok, ln, 1.0)[:, None]
        u = ei - np.einsum("gi,gi->g", ei, n)[:, None] * n
        lu = np.linalg.norm(u, axis=1)
        ok &= lu > 0
        u = u / np.where(lu > 0, lu, 1.0)[:, None]
        v = np.cross(n, u)
        sc = np.sqrt(np.max(np.einsum("gki,gki->gk", d, d), axis=1))
        ok &= sc > 0
        q = np.stack([np.einsum("gki,gi->gk", d, u), np.einsum("gki,gi->gk", d, v)], axis=2) / np.where(ok, sc, 1.0)[:, None, None]
        offp = np.max(np.abs(np.einsum("gki,gi->gk", d, n)), axis=1)
        for i, f in enumerate(grp.tolist()):
            if not ok[i]:
                continue
            fr = _Frame()
            fr.P, fr.c, fr.n, fr.u, fr.v = P[i], c[i], n[i], u[i], v[i]
            fr.s, fr.q, fr.off_plane = float(sc[i]), q[i], float(offp[i])
            out[f] = fr
    return out


def _clip_group(Q: np.ndarray, owner: np.ndarray, segs: np.ndarray, eps: np.ndarray):
    """Clip curve segments to their faces' polygons, for a group of faces of one size.

    ``Q`` (g, k, 2): the faces' normalised corners; ``segs`` (S, 2, 2): segments in the
    coordinates of face ``owner[i]``; ``eps`` (g,): normalised snap distances. Returns one
    ``(pieces, contacts)`` per face: ``pieces`` are ``(ref0, ref1)`` constrained segments
    inside the face, ``contacts`` boundary refs that must be vertices although no piece
    ends there (ends of parts lying along the boundary). A ref is ``(_CORNER, j)``,
    ``(_EDGE, j, u)`` (the point ``q[j] + u (q[j+1] - q[j])``) or ``(_INTERIOR, x, y)``.

    Along every segment the candidate split parameters are its ends, its crossings with
    the face edges and the feet of the corners within ``eps`` of it (the ends of an
    overlap with an edge); candidates closer than ``eps`` merge. A candidate point is a
    boundary point if within ``eps`` of the boundary; an interval between candidates is
    kept if its midpoint is inside the face by more than ``eps``.
    """
    g, k = Q.shape[:2]
    result = [([], []) for _ in range(g)]
    p0, p1 = segs[:, 0], segs[:, 1]
    d = p1 - p0
    L = np.linalg.norm(d, axis=1)
    es = eps[owner]
    keep = L > es
    p0, d, L, es, owner = p0[keep], d[keep], L[keep], es[keep], owner[keep]
    S = len(p0)
    if S == 0:
        return result
    A = Q[owner]  # (S, k, 2)
    B = np.roll(A, -1, axis=1)
    E = B - A
    elen = np.linalg.norm(E, axis=2)  # (S, k)
    den = _cross2(d[:, None, :], E)  # (S, k)
    ap = A - p0[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_cross = _cross2(ap, E) / den
        u_cross = _cross2(ap, d[:, None, :]) / den
    par = np.abs(den) <= 1e-12 * L[:, None] * elen  # (near) parallel: no crossing
    ok = ~par & (u_cross >= 0) & (u_cross <= 1)
    t_cross = np.where(ok, t_cross, np.nan)
    t_corner = np.einsum("ski,si->sk", ap, d) / (L * L)[:, None]
    foot = p0[:, None, :] + t_corner[..., None] * d[:, None, :]
    dist_c = np.linalg.norm(foot - A, axis=2)
    t_corner = np.where(dist_c <= es[:, None], t_corner, np.nan)
    T = np.concatenate([t_cross, t_corner], axis=1)
    el = (es / L)[:, None]
    with np.errstate(invalid="ignore"):
        T[~((T > el) & (T < 1.0 - el))] = np.nan  # near an end: the end itself
        T.sort(axis=1)
        dup = np.diff(T, axis=1) <= el
    T[:, 1:][dup] = np.nan
    T = np.concatenate([np.zeros((S, 1)), T, np.ones((S, 1))], axis=1)
    T.sort(axis=1)  # NaNs last; the end 1.0 is the last valid value
    M = T.shape[1]
    nvalid = np.sum(~np.isnan(T), axis=1)
    X = p0[:, None, :] + np.nan_to_num(T)[..., None] * d[:, None, :]  # (S, M, 2)
    Mid = 0.5 * (X[:, :-1] + X[:, 1:])
    Ar = np.repeat(A, M, axis=0)
    Br = np.repeat(B, M, axis=0)
    dX, uX = _point_segment(X.reshape(-1, 2), Ar, Br)
    jX = np.argmin(dX, axis=1)
    rows = np.arange(len(jX))
    er = np.repeat(es, M)
    on_X = dX[rows, jX] <= er
    uj = uX[rows, jX]
    ej = np.repeat(elen, M, axis=0)[rows, jX]
    at_start = on_X & (uj * ej <= er)
    at_end = on_X & ~at_start & ((1.0 - uj) * ej <= er)
    Am, Bm = np.repeat(A, M - 1, axis=0), np.repeat(B, M - 1, axis=0)
    Mf = Mid.reshape(-1, 2)
    dM, _ = _point_segment(Mf, Am, Bm)
    on_M = dM.min(axis=1) <= np.repeat(es, M - 1)
    in_M = _inside(Mf, Am, Bm) & ~on_M
    on_X, at_start, at_end = on_X.reshape(S, M).tolist(), at_start.reshape(S, M).tolist(), at_end.reshape(S, M).tolist()
    jX, uj, Xl = jX.reshape(S, M).tolist(), uj.reshape(S, M).tolist(), X.tolist()
    on_M, in_M = on_M.reshape(S, M - 1).tolist(), in_M.reshape(S, M - 1).tolist()
    owner_l, nvalid = owner.tolist(), nvalid.tolist()
    for si in range(S):
        n = nvalid[si]
        refs = []
        onx, ats, ate, js, us, xs = on_X[si], at_start[si], at_end[si], jX[si], uj[si], Xl[si]
        for i in range(n):
            if onx[i]:
                j = js[i]
                if ats[i]:
                    refs.append((_CORNER, j))
                elif ate[i]:
                    refs.append((_CORNER, (j + 1) % k))
                else:
                    refs.append((_EDGE, j, us[i]))
            else:
                refs.append((_INTERIOR, xs[i][0], xs[i][1]))
        pieces, contacts = result[owner_l[si]]
        inm, onm = in_M[si], on_M[si]
        for i in range(n - 1):
            if inm[i]:
                if refs[i] != refs[i + 1]:
                    pieces.append((refs[i], refs[i + 1]))
            elif onm[i]:
                # ends of a maximal run along the boundary must be vertices
                if i == 0 or not onm[i - 1]:
                    contacts.append(refs[i])
                if i == n - 2 or not onm[i + 1]:
                    contacts.append(refs[i + 1])
    return result


# ------------------------------------------------------------------------------- main


def split_mesh(mesh, mesh_id: int, curves: list, *, tol: float | None = None, fallback: bool = False):
    """Split the faces of receiver ``mesh`` (object id ``mesh_id``) along ``curves``.

    Only curves with ``curve.receiver[0] == mesh_id`` are used; each lies on face
    ``curve.receiver[1]`` (points are projected to that face's plane; parts outside the
    face are clipped away). ``tol`` is the snap distance in world units (default
    ``DEFAULT_RELATIVE_TOL`` times the mesh's bounding-box diagonal; the pipeline should
    pass ``1e-7 * scene.scale``).

    Returns ``(subdivision, stats)``: a :class:`~core.subdivision.Subdivision` with
    ``face_cell`` set (cell ids numbered 0.. over the whole mesh, in face order), and a
    :class:`SplitStats`. Raises ``ValueError`` for a curve naming a missing face and
    :class:`ArrangementError` if a face's arrangement cannot be made consistent, unless
    ``fallback``: then such a face is left unsplit (one polygon, with the boundary points
    its neighbours need, so the mesh stays conforming) and listed in
    ``stats.faces_failed`` with the reason in ``stats.notes``.
    """
    t_start = time.perf_counter()
    V0 = np.asarray(mesh.vertices, dtype=np.float64)
    off = np.asarray(mesh.face_offsets, dtype=np.int64)
    idx = np.asarray(mesh.face_indices, dtype=np.int64)
    F = len(off) - 1
    nV = len(V0)
    sizes = np.diff(off)
    if tol is None:
        diag = float(np.linalg.norm(np.ptp(V0, axis=0))) if nV else 1.0
        tol = DEFAULT_RELATIVE_TOL * (diag if diag > 0 else 1.0)
    tol = float(tol)
    if not (tol > 0 and np.isfinite(tol)):
        raise ValueError(f"split_mesh: tol must be a positive finite distance, got {tol}")
    stats = SplitStats(tol=tol)

    by_face: dict[int, list] = {}
    for c in curves:
        if c.receiver[0] != mesh_id:
            continue
        f = c.receiver[1]
        if not 0 <= f < F:
            raise ValueError(f"split_mesh: a curve lies on face {f} of mesh {mesh_id}, which has {F} faces")
        by_face.setdefault(f, []).append(np.asarray(c.points, dtype=np.float64))
        stats.curves_used += 1

    # Original edges: canonical (small, large) vertex pairs, one id per pair.
    nxt = np.arange(len(idx)) + 1
    nxt[off[1:] - 1] = off[:-1]
    a, b = idx, idx[nxt]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    ekeys = lo * (nV + 1) + hi
    uniq, corner_edge = np.unique(ekeys, return_inverse=True)
    edge_v0 = uniq // (nV + 1)
    edge_v1 = uniq % (nV + 1)
    edge_len = np.linalg.norm(V0[edge_v1] - V0[edge_v0], axis=1)
    nE = len(uniq)

    # ---- pass 1: clip curves on every face with curves (vectorised per face size)
    frames = _frames(V0, off, idx, sorted(by_face))
    for f in sorted(set(by_face) - set(frames)):
        stats.notes.append(f"face {f}: zero area, curves ignored")
    faces = {}
    fl = sorted(frames)
    fsize = sizes[fl] if fl else np.zeros(0, dtype=np.int64)
    for k in np.unique(fsize).tolist():
        grp = [f for f, kk in zip(fl, fsize.tolist()) if kk == k]
        fr_g = [frames[f] for f in grp]
        eps_w = np.array([max(tol, FACE_RELATIVE_EPS * fr.s) for fr in fr_g])
        eps_n = eps_w / np.array([fr.s for fr in fr_g])
        pts, own, last = [], [], []
        for gi, f in enumerate(grp):
            for p in by_face[f]:
                pts.append(p)
                own.append(np.full(len(p), gi))
                z = np.zeros(len(p), dtype=bool)
                z[-1] = True
                last.append(z)
        allp = np.concatenate(pts)
        own = np.concatenate(own)
        last = np.concatenate(last)
        C_ = np.array([fr.c for fr in fr_g])[own]
        U_ = np.array([fr.u for fr in fr_g])[own]
        W_ = np.array([fr.v for fr in fr_g])[own]
        N_ = np.array([fr.n for fr in fr_g])[own]
        S_ = np.array([fr.s for fr in fr_g])[own]
        dd = allp - C_
        stats.max_off_plane = max(stats.max_off_plane, float(np.max(np.abs(np.einsum("ij,ij->i", dd, N_)))))
        x2 = np.stack([np.einsum("ij,ij->i", dd, U_), np.einsum("ij,ij->i", dd, W_)], axis=1) / S_[:, None]
        si = np.nonzero(~last)[0]  # no segment starts at the last point of a curve
        segs = np.stack([x2[si], x2[si + 1]], axis=1)
        Q = np.array([fr.q for fr in fr_g])
        clipped = _clip_group(Q, own[si], segs, eps_n)
        for gi, f in enumerate(grp):
            pieces, contacts = clipped[gi]
            faces[f] = (fr_g[gi], float(eps_n[gi]), float(eps_w[gi]), pieces, contacts)

    # Passes 2 and 3 run again if a face's triangulation finds a curve-curve
    # intersection within the snap distance of its boundary: that point becomes a
    # boundary point too (shared with the neighbour), and the faces are redone.
    extra: dict[int, list] = {}
    for _round in range(_MAX_ROUNDS):
        new_pos, out, requests = _passes_2_3(
            faces, extra, stats, V0, off, idx, sizes, corner_edge, edge_v0, edge_v1, edge_len, nE, nV, F, fallback
        )
        if not requests:
            break
        for f, refs in requests.items():
            extra.setdefault(f, []).extend(refs)
        stats.notes.append(f"round {_round + 1}: {sum(map(len, requests.values()))} intersection(s) snapped to face boundaries")
    else:
        raise ArrangementError(f"faces {sorted(requests)[:5]}: curve intersections on the boundary did not settle")

    # ---- assemble
    Vn = len(new_pos)
    vertex_origin = np.concatenate([np.arange(nV, dtype=np.int64), np.full(Vn, -1, dtype=np.int64)])
    vertex_position = np.concatenate([V0, np.asarray(new_pos, dtype=np.float64).reshape(-1, 3)])
    stats.vertices_added = Vn
    parts = {k: [] for k in ("sizes", "vids", "wcount", "wcorner", "wvalue", "origin", "cell")}
    cell_base = 0
    affected = sorted(out)
    local_all = np.arange(len(idx), dtype=np.int64) - np.repeat(off[:-1], sizes)
    prev = 0
    for f in affected + [F]:
        if f > prev:  # untouched faces prev..f-1, as they are
            a0, a1 = off[prev], off[f]
            nf = f - prev
            parts["sizes"].append(sizes[prev:f])
            parts["vids"].append(idx[a0:a1])
            parts["wcount"].append(np.ones(a1 - a0, dtype=np.int64))
            parts["wcorner"].append(local_all[a0:a1])
            parts["wvalue"].append(np.ones(a1 - a0))
            parts["origin"].append(np.arange(prev, f, dtype=np.int64))
            parts["cell"].append(cell_base + np.arange(nf, dtype=np.int64))
            cell_base += nf
        if f == F:
            break
        fs, fv, wc, wk, wv, cl, nc = out[f]
        parts["sizes"].append(fs)
        parts["vids"].append(fv)
        parts["wcount"].append(wc)
        parts["wcorner"].append(wk)
        parts["wvalue"].append(wv)
        parts["origin"].append(np.full(len(fs), f, dtype=np.int64))
        parts["cell"].append(cell_base + cl)
        cell_base += nc
        prev = f + 1
    cat = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in parts.items()}
    fsz = cat["sizes"].astype(np.int64)
    face_offsets = np.zeros(len(fsz) + 1, dtype=np.int64)
    face_offsets[1:] = np.cumsum(fsz)
    wcount = cat["wcount"].astype(np.int64)
    weight_offsets = np.zeros(len(wcount) + 1, dtype=np.int64)
    weight_offsets[1:] = np.cumsum(wcount)
    sub = Subdivision(
        vertex_origin=vertex_origin,
        vertex_position=vertex_position,
        face_offsets=face_offsets,
        face_indices=cat["vids"].astype(np.int64),
        face_origin=cat["origin"].astype(np.int64),
        weight_offsets=weight_offsets,
        weight_corner=cat["wcorner"].astype(np.int64),
        weight_value=cat["wvalue"].astype(np.float64),
        face_cell=cat["cell"].astype(np.int64),
    )
    stats.cells = cell_base
    stats.seconds = time.perf_counter() - t_start
    return sub, stats


def _passes_2_3(faces, extra, stats, V0, off, idx, sizes, corner_edge, edge_v0, edge_v1, edge_len, nE, nV, F, fallback):
    """Pass 2 (merge boundary points per original edge into shared vertices) and pass 3
    (build every affected face). Returns ``(new_pos, out, requests)``; ``requests`` maps
    a face to boundary refs its triangulation needs (then ``out`` is incomplete)."""
    # boundary points on edges, in the order each face will consume them
    bp_edge, bp_t, bp_eps, bp_owner = [], [], [], []
    for f, (fr, eps, eps_w, pieces, contacts) in faces.items():
        for ref in [r for pc in pieces for r in pc] + contacts + extra.get(f, []):
            if ref[0] == _EDGE:
                j, u = ref[1], ref[2]
                ge = corner_edge[off[f] + j]
                forward = idx[off[f] + j] == edge_v0[ge]
                bp_edge.append(ge)
                bp_t.append(u if forward else 1.0 - u)
                bp_eps.append(eps_w)
                bp_owner.append(f)

    new_pos = []  # positions of new vertices (global id nV + i)
    edge_points: dict[int, list] = {}  # edge id -> [(t, vid)], increasing t
    bp_vid = np.zeros(len(bp_edge), dtype=np.int64)
    if bp_edge:
        be = np.asarray(bp_edge, dtype=np.int64)
        bt = np.asarray(bp_t)
        merge = np.zeros(nE)
        np.maximum.at(merge, be, np.asarray(bp_eps))
        order = np.lexsort((bt, be))
        bounds = np.concatenate([[0], np.nonzero(np.diff(be[order]))[0] + 1, [len(order)]])
        for i, j in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
            e = int(be[order[i]])
            ts = bt[order[i:j]]
            m = merge[e] / edge_len[e] if edge_len[e] > 0 else np.inf
            # clusters of consecutive parameters closer than the merge distance
            starts = np.concatenate([[0], np.nonzero(np.diff(ts) > m)[0] + 1, [len(ts)]])
            lst = []
            P0, P1 = V0[edge_v0[e]], V0[edge_v1[e]]
            for s0, s1 in zip(starts[:-1].tolist(), starts[1:].tolist()):
                tc = float(np.mean(ts[s0:s1]))
                if tc <= m:
                    vid = int(edge_v0[e])
                elif 1.0 - tc <= m:
                    vid = int(edge_v1[e])
                else:
                    vid = nV + len(new_pos)
                    new_pos.append(P0 + tc * (P1 - P0))
                    lst.append((tc, vid))
                bp_vid[order[i + s0 : i + s1]] = vid
            if lst:
                edge_points[e] = lst

    # faces whose boundary gets points: the faces around those edges
    touched = set()
    if edge_points:
        has_pts = np.zeros(nE, dtype=bool)
        has_pts[list(edge_points)] = True
        touched = set(np.unique(np.repeat(np.arange(F), sizes)[has_pts[corner_edge]]).tolist())
    bp_lookup: dict[int, list] = {}
    for r in range(len(bp_edge)):
        bp_lookup.setdefault(bp_owner[r], []).append(int(bp_vid[r]))

    out = {}  # f -> (face_sizes, face_vids, w_counts, w_corner, w_value, cell_local, ncells)
    requests = {}
    stats.faces_split = stats.faces_touched = stats.triangles = 0
    stats.faces_failed = []
    for f in sorted(set(faces) | touched):
        k = int(sizes[f])
        vids = idx[off[f] : off[f + 1]]
        # boundary loop: corners with inserted edge points (in local edge direction)
        loop_vid, loop_w, loop_t = [], [], []  # loop_w: (corners, values); loop_t: (edge j, u)
        for j in range(k):
            loop_vid.append(int(vids[j]))
            loop_w.append(((j,), (1.0,)))
            loop_t.append((j, 0.0))
            ge = corner_edge[off[f] + j]
            pts = edge_points.get(int(ge))
            if pts:
                forward = vids[j] == edge_v0[ge]
                seq = pts if forward else [(1.0 - t, v) for t, v in reversed(pts)]
                for u, v in seq:
                    loop_vid.append(v)
                    loop_w.append(((j, (j + 1) % k), (1.0 - u, u)))
                    loop_t.append((j, u))
        if f not in faces or not faces[f][3]:
            if len(loop_vid) > k:
                out[f] = _polygon_output(loop_vid, loop_w)
                stats.faces_touched += 1
            continue
        fr, eps, eps_w, pieces, contacts = faces[f]
        mark = len(new_pos)
        try:
            res, req = _triangulate_face(f, fr, eps, pieces, loop_vid, loop_w, loop_t, bp_lookup.get(f, []), new_pos, nV)
        except ArrangementError as e:
            if not fallback:
                raise
            del new_pos[mark:]
            out[f] = _polygon_output(loop_vid, loop_w)
            stats.faces_failed.append(f)
            stats.notes.append(f"left unsplit: {e}")
            continue
        if req:
            requests[f] = req
            continue
        out[f] = res
        stats.faces_split += 1
        stats.triangles += len(res[0])
    return new_pos, out, requests


def _polygon_output(loop_vid, loop_w):
    """One output polygon (the face with inserted boundary points), one cell."""
    wc = np.array([len(w[0]) for w in loop_w], dtype=np.int64)
    wk = np.array([c for w in loop_w for c in w[0]], dtype=np.int64)
    wv = np.array([x for w in loop_w for x in w[1]], dtype=np.float64)
    return (
        np.array([len(loop_vid)], dtype=np.int64),
        np.asarray(loop_vid, dtype=np.int64),
        wc,
        wk,
        wv,
        np.zeros(1, dtype=np.int64),
        1,
    )


def _heights(tri, xy):
    """Per triangle: signed height over its longest side, and that side's position."""
    P = xy[tri]  # (T, 3, 2)
    E = np.roll(P, -1, axis=1) - P  # side m runs from corner m to m + 1
    le = np.linalg.norm(E, axis=2)
    m = np.argmax(le, axis=1)
    area2 = _cross2(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
    return area2 / np.maximum(le[np.arange(len(tri)), m], 1e-300), m


_PLAIN_FLIPS = 16  # steps on the plain scan before building the edge map and heap


def _tri_height(P0, P1, P2):
    """:func:`_heights` of one triangle from its corners' (x, y) tuples, in plain floats
    with numpy's operation order (bitwise the same values)."""
    le = []
    for (ax, ay), (bx, by) in ((P0, P1), (P1, P2), (P2, P0)):
        ex, ey = bx - ax, by - ay
        le.append(math.sqrt(ex * ex + ey * ey))
    m = 0 if le[0] >= le[1] and le[0] >= le[2] else (1 if le[1] >= le[2] else 2)
    area2 = (P1[0] - P0[0]) * (P2[1] - P0[1]) - (P1[1] - P0[1]) * (P2[0] - P0[0])
    return area2 / max(le[m], 1e-300), m


class _PlainTris:
    """Triangles for :func:`_repair_steps`: the lowest by a full argmin over the heights,
    neighbours by a scan of all triangles (O(T) each; the tests' oracle)."""

    def __init__(self, tri, xy):
        self.tri, self.xy = tri, xy
        self.alive = np.ones(len(tri), dtype=bool)
        self.h, self.m = _heights(tri, xy)

    def lowest(self):
        return int(np.argmin(self.h)) if len(self.h) else -1

    def height(self, i):
        return float(self.h[i])

    def row(self, i):
        return [int(v) for v in self.tri[i]]

    def side(self, i):
        return int(self.m[i])

    def across(self, i, q, p):
        t = self.tri
        nb = np.nonzero(((t[:, 0] == q) & (t[:, 1] == p)) | ((t[:, 1] == q) & (t[:, 2] == p))
                        | ((t[:, 2] == q) & (t[:, 0] == p)))[0]
        return [int(x) for x in nb if x != i and self.alive[x]]

    def drop(self, i):
        self.alive[i] = False
        self.h[i] = np.inf

    def replace(self, i, k, ti, tk):
        self.tri[i], self.tri[k] = ti, tk
        hh, mm = _heights(self.tri[[i, k]], self.xy)
        self.h[[i, k]] = hh
        self.m[[i, k]] = mm

    def with_vertex(self, v):
        return np.flatnonzero(self.alive & np.any(self.tri == v, axis=1)).tolist()

    def relabel(self, i, b, a):
        self.tri[i][self.tri[i] == b] = a
        hh, mm = _heights(self.tri[[i]], self.xy)
        self.h[i], self.m[i] = hh[0], mm[0]


class _HeapTris:
    """Triangles for :func:`_repair_steps`: the lowest sliver from a heap of heights (lazy
    deletion: an entry is stale once its triangle changed), neighbours from a map of
    directed edges; O(log T) per step. Only slivers (height <= ``hmin``) are in the heap,
    which is all :func:`_repair_steps` asks of :meth:`lowest`."""

    def __init__(self, plain: _PlainTris, hmin):
        self.tri = plain.tri
        self.pts = [tuple(r) for r in np.asarray(plain.xy, dtype=np.float64).tolist()]
        self.rows = plain.tri.tolist()
        self.alive = plain.alive
        self.hl, self.ml = plain.h.tolist(), plain.m.tolist()
        self.hmin = hmin
        self.ver = [0] * len(self.rows)
        self.heap = [(self.hl[i], i, 0) for i in range(len(self.rows)) if self.hl[i] <= hmin]
        heapq.heapify(self.heap)
        self.owner: dict = {}  # directed edge (a, b) -> alive triangles having it
        for i in np.flatnonzero(self.alive).tolist():
            self._add(i)

    def _edges(self, i):
        a, b, c = self.rows[i]
        return (a, b), (b, c), (c, a)

    def _add(self, i):
        for e in self._edges(i):
            self.owner.setdefault(e, []).append(i)

    def _remove(self, i):
        for e in self._edges(i):
            self.owner[e].remove(i)

    def lowest(self):
        heap, ver = self.heap, self.ver
        while heap and heap[0][2] != ver[heap[0][1]]:
            heapq.heappop(heap)
        return heap[0][1] if heap else -1

    def height(self, i):
        return self.hl[i]

    def row(self, i):
        return list(self.rows[i])

    def side(self, i):
        return self.ml[i]

    def across(self, i, q, p):
        return [x for x in self.owner.get((q, p), ()) if x != i]

    def drop(self, i):
        self.alive[i] = False
        self.ver[i] += 1
        self.hl[i] = math.inf
        self._remove(i)

    def replace(self, i, k, ti, tk):
        self._remove(i)
        self._remove(k)
        self.rows[i], self.rows[k] = list(ti), list(tk)
        self.tri[i], self.tri[k] = ti, tk
        for t in (i, k):
            self._add(t)
            self._update(t)

    def _update(self, t):
        a, b, c = self.rows[t]
        self.hl[t], self.ml[t] = _tri_height(self.pts[a], self.pts[b], self.pts[c])
        self.ver[t] += 1
        if self.hl[t] <= self.hmin:
            heapq.heappush(self.heap, (self.hl[t], t, self.ver[t]))

    def with_vertex(self, v):
        return [i for i, r in enumerate(self.rows) if self.alive[i] and v in r]

    def relabel(self, i, b, a):
        self._remove(i)
        self.rows[i] = [a if v == b else v for v in self.rows[i]]
        self.tri[i] = self.rows[i]
        self._add(i)
        self._update(i)


def _collapse(T, bad, xy, cons_key, nO, merge, rank):
    """Merge the two ends of ``bad``'s shortest side when it is at most ``merge`` long
    (two vertices within the CDT's own merging distance that its float32 arithmetic kept
    apart, or that the float64 re-intersection of crossings put together: flips cannot
    separate them, and a pair of slivers on them would swap back and forth). The lower ``rank`` goes (0 a crossing
    the CDT made, 1 an input point, 2 a boundary point, never moved); of equal ranks, the
    higher index. The triangles on that side go; the others take the kept vertex. Returns
    False (nothing done) when the side is longer or both ends are boundary points."""
    row = T.row(bad)
    d = [float(np.hypot(*(xy[row[(j + 1) % 3]] - xy[row[j]]))) for j in range(3)]
    j = int(np.argmin(d))
    if d[j] > merge:
        return False
    u, v = row[j], row[(j + 1) % 3]
    if rank[u] == rank[v] == 2:
        return False
    a, b = (u, v) if (rank[u], -u) > (rank[v], -v) else (v, u)  # keep a, remove b
    for i in T.with_vertex(b):
        if a in T.row(i):
            T.drop(i)
        else:
            T.relabel(i, b, a)
    for key in [kk for kk in cons_key if kk // nO == b or kk % nO == b]:
        cons_key.discard(key)
        e0, e1 = (a if w == b else w for w in (key // nO, key % nO))
        if e0 != e1:
            cons_key.add(min(e0, e1) * nO + max(e0, e1))
    return True


def _repair_steps(f, T, xy, cons_key, nO, hmin, steps, rank=None, merge=0.0):
    """Up to ``steps`` steps of :func:`_repair_slivers` on triangles ``T`` (in place).
    Returns ``(done, steps used)``.

    With ``rank`` (per vertex, :func:`_collapse`), a sliver whose shortest side is at most
    ``merge`` long has its two ends merged first.

    A step takes the lowest sliver and walks from it across its longest side while the
    triangle there is a sliver too whose own longest side is another (a run of nearly
    collinear points: flipping the first sliver against the second only makes two
    slivers again, and the pair would swap back and forth), then flips the last sliver of
    the walk, whose longest side faces a proper triangle (or a sliver sharing that side,
    or nothing: a fold over the boundary, dropped)."""
    for k in range(steps):
        bad = T.lowest()
        if bad < 0 or T.height(bad) > hmin:
            return True, k
        if rank is not None and _collapse(T, bad, xy, cons_key, nO, merge, rank):
            continue
        seen = {bad}
        while True:
            row, j = T.row(bad), T.side(bad)
            p, q, r = row[j], row[(j + 1) % 3], row[(j + 2) % 3]
            nb = T.across(bad, q, p)  # the neighbour across pq runs q -> p
            if len(nb) != 1 or nb[0] in seen or T.height(nb[0]) > hmin:
                break
            rn, jn = T.row(nb[0]), T.side(nb[0])
            if (rn[jn], rn[(jn + 1) % 3]) == (q, p):
                break
            bad = nb[0]
            seen.add(bad)
        if not nb:
            # a zero-area fold lying on the boundary (p, r, q consecutive boundary points
            # that the float32 CDT saw as not collinear): drop it; the boundary check
            # afterwards proves the rest is still a triangulation of the face
            T.drop(bad)
            continue
        if len(nb) != 1:
            raise ArrangementError(f"face {f}: non-manifold edge at a degenerate triangle")
        x = [v for v in T.row(nb[0]) if v != p and v != q][0]
        new = []
        for a, b, c in ((p, r, x), (r, q, x)):
            if _cross2(xy[b] - xy[a], xy[c] - xy[a]) < 0:
                b, c = c, b
            new.append((a, b, c))
        T.replace(bad, nb[0], *new)
        kpq = min(p, q) * nO + max(p, q)
        if kpq in cons_key:
            cons_key.discard(kpq)
            cons_key.add(min(p, r) * nO + max(p, r))
            cons_key.add(min(r, q) * nO + max(r, q))
    return False, steps


def _repair_slivers(f, tri, xy, cons_key, nO, hmin, *, plain_only=False, rank=None, merge=0.0):
    """Remove triangles whose height is below ``hmin`` (float32 rounding inside the CDT
    can make nearly collinear points into a sliver, or flip one) by flipping their
    longest side: for a sliver (p, q, r) with r almost on pq and neighbour (q, p, x),
    the pair becomes (p, r, x) and (r, q, x). If pq was a curve edge, pr and rq are. A
    sliver without a neighbour across pq is a fold over the boundary and is dropped.
    Order and walk: :func:`_repair_steps`. Raises ArrangementError when a sliver cannot
    be removed (after 4 T + 8 steps).

    The first ``_PLAIN_FLIPS`` steps scan all triangles (:class:`_PlainTris`); a face
    with more (flips cascade along runs of nearly collinear points) goes on with a heap
    and an edge map (:class:`_HeapTris`): the same steps in the same order. ``plain_only``:
    every step on the scan (the tests' oracle). ``rank``: per vertex, for merging the
    ends of a sliver's side at most ``merge`` long (:func:`_collapse`); ``None``: no
    merging."""
    tri = tri.copy()
    budget = 4 * len(tri) + 8
    T = _PlainTris(tri, xy)
    first = budget if plain_only or np.isnan(T.h).any() else min(budget, _PLAIN_FLIPS)
    done, used = _repair_steps(f, T, xy, cons_key, nO, hmin, first, rank, merge)
    if not done:
        done, _ = _repair_steps(f, _HeapTris(T, hmin), xy, cons_key, nO, hmin, budget - used, rank, merge)
    if not done:
        raise ArrangementError(f"face {f}: could not remove degenerate triangles")
    return tri[T.alive]


def _cluster_points(X: np.ndarray, eps: float) -> np.ndarray:
    """Representative (smallest index) of every point, points within ``eps`` of each
    other (transitively) sharing one."""
    n = len(X)
    parent = np.arange(n)

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    order = np.argsort(X[:, 0], kind="stable")
    xs = X[order, 0]
    for ii in range(n):
        jj = ii + 1
        while jj < n and xs[jj] - xs[ii] <= eps:
            a, b = order[ii], order[jj]
            if np.hypot(*(X[a] - X[b])) <= eps:
                ra, rb = find(a), find(b)
                if ra != rb:
                    parent[max(ra, rb)] = min(ra, rb)
            jj += 1
    return np.array([find(i) for i in range(n)], dtype=np.int64)


def _line_intersection(p, r, q, s):
    """Intersection of lines p + t r and q + u s (float64); None if parallel."""
    den = r[0] * s[1] - r[1] * s[0]
    if abs(den) <= 1e-14 * np.linalg.norm(r) * np.linalg.norm(s):
        return None
    t = ((q[0] - p[0]) * s[1] - (q[1] - p[1]) * s[0]) / den
    return p + t * r


def _triangulate_face(f, fr, eps, pieces, loop_vid, loop_w, loop_t, bp_vids, new_pos, nV):
    """CDT of one face with its clipped curve pieces (module docstring, step 4)."""
    q = fr.q
    k = len(q)
    L = len(loop_vid)
    # 2D positions of the loop vertices (edge points linear along the 2D edge).
    J = np.array([t[0] for t in loop_t], dtype=np.int64)
    U = np.array([t[1] for t in loop_t])
    qa, qb = q[J], q[(J + 1) % k]
    loop_xy = np.where((U == 0.0)[:, None], qa, qa + U[:, None] * (qb - qa))
    loop_W = np.zeros((L, k))
    loop_W[np.arange(L), J] = 1.0 - U
    loop_W[np.arange(L), (J + 1) % k] += U
    loop_index = {}
    for i, v in enumerate(loop_vid):
        loop_index.setdefault(v, i)
    # corner j -> loop index
    corner_pos = [i for i, (j, u) in enumerate(loop_t) if u == 0.0]

    # Resolve refs to CDT input indices. _EDGE refs are resolved in the order they were
    # recorded in pass 1 (pieces then contacts, same order here).
    interior_xy = []
    interior_index = {}
    cursor = [0]

    def resolve(ref):
        kind = ref[0]
        if kind == _CORNER:
            return corner_pos[ref[1]]
        if kind == _EDGE:
            c = cursor[0]
            cursor[0] = c + 1
            return loop_index[bp_vids[c]]
        key = (ref[1], ref[2])
        i = interior_index.get(key)
        if i is None:
            i = L + len(interior_xy)
            interior_index[key] = i
            interior_xy.append(key)
        return i

    edges = []
    for r0, r1 in pieces:
        edges.append((resolve(r0), resolve(r1)))
    # merge interior points closer than the snap distance (first one wins)
    if interior_xy:
        ixy = np.asarray(interior_xy, dtype=np.float64)
        rep = _cluster_points(ixy, eps)
        keep = np.unique(rep)
        new_index = np.arange(L + len(ixy))
        new_index[L + np.arange(len(ixy))] = L + np.searchsorted(keep, rep)
        interior_xy = [interior_xy[i] for i in keep]
        edges = [(int(new_index[a]), int(new_index[b])) for a, b in edges]
    edges = list(dict.fromkeys((a, b) for a, b in edges if a != b))
    # (contacts are recorded after the pieces in pass 1, so the cursor stays aligned;
    # they are loop vertices already)
    in_xy = np.concatenate([loop_xy, np.asarray(interior_xy, dtype=np.float64).reshape(-1, 2)])
    verts = in_xy.tolist()
    nin_e = len(edges)
    res = geometry.delaunay_2d_cdt(verts, edges, [list(range(L))], 1, 0.5 * eps)
    out_xy, out_edges, out_faces, orig_v, orig_e, _ = res
    nO = len(out_xy)
    xy = np.array([tuple(v) for v in out_xy], dtype=np.float64).reshape(-1, 2)
    gvid = np.full(nO, -1, dtype=np.int64)  # global vertex id
    kind = np.zeros(nO, dtype=np.int64)  # 0 boundary, 1 interior/new
    loop_of = np.full(nO, -1, dtype=np.int64)
    unrefined = []
    for o in range(nO):
        ov = orig_v[o]
        bnd = sorted({i for i in ov if i < L})
        if len(bnd) > 1:
            raise ArrangementError(f"face {f}: boundary points {bnd} merged by the triangulation")
        if bnd:
            loop_of[o] = bnd[0]
            xy[o] = loop_xy[bnd[0]]
            gvid[o] = loop_vid[bnd[0]]
        elif ov:
            xy[o] = in_xy[ov[0]]
            kind[o] = 1
        else:
            kind[o] = 1
            unrefined.append(o)
    if unrefined:
        # Curve-curve intersections: re-intersect the float64 input segments.
        inc = {o: set() for o in unrefined}
        for (e0, e1), oe in zip(out_edges, orig_e):
            cons = [i for i in oe if i < nin_e]
            if not cons:
                continue
            for o in (e0, e1):
                if o in inc:
                    inc[o].update(cons)
        for o, cons in inc.items():
            cons = sorted(cons)
            best, best_sin = None, 0.0
            for ii in range(len(cons)):
                for jj in range(ii + 1, len(cons)):
                    a0, a1 = in_xy[edges[cons[ii]][0]], in_xy[edges[cons[ii]][1]]
                    b0, b1 = in_xy[edges[cons[jj]][0]], in_xy[edges[cons[jj]][1]]
                    r, s = a1 - a0, b1 - b0
                    sn = abs(_cross2(r, s)) / (np.linalg.norm(r) * np.linalg.norm(s))
                    if sn > best_sin:
                        x = _line_intersection(a0, r, b0, s)
                        if x is not None:
                            best, best_sin = x, sn
            if best is not None and np.linalg.norm(best - xy[o]) <= 8 * eps:
                xy[o] = best
    # a curve-curve intersection (almost) on the boundary must be a boundary point, shared
    # with the neighbour: ask for it and let the caller redo the faces
    if unrefined:
        A_, B_ = q, np.roll(q, -1, axis=0)
        dq, uq = _point_segment(xy[unrefined], A_, B_)
        jn = np.argmin(dq, axis=1)
        elen = np.linalg.norm(B_ - A_, axis=1)
        req = []
        for r_, o in enumerate(unrefined):
            j = int(jn[r_])
            if dq[r_, j] > 0.25 * eps:
                continue
            u = float(uq[r_, j])
            if u * elen[j] <= eps or (1.0 - u) * elen[j] <= eps:
                continue  # at a corner: nothing to insert
            if np.min(np.linalg.norm(loop_xy - xy[o], axis=1)) <= eps:
                continue  # at a boundary point already
            req.append((_EDGE, j, u))
        if req:
            return None, req
    # constrained (curve) edges, as undirected keys
    cons_key = set()
    for (e0, e1), oe in zip(out_edges, orig_e):
        if any(i < nin_e for i in oe):
            cons_key.add(min(e0, e1) * nO + max(e0, e1))
    # triangles, oriented, non-degenerate in float64: repair the CDT's float32 slivers
    tri = np.array(out_faces, dtype=np.int64).reshape(-1, 3)
    rank = np.where(kind == 0, 2, 1)
    rank[unrefined] = 0
    tri = _repair_slivers(f, tri, xy, cons_key, nO, 0.05 * eps, rank=rank, merge=0.5 * eps)
    # boundary check: the triangulation's boundary edges must be exactly the loop's
    te = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    key = np.minimum(te[:, 0], te[:, 1]) * nO + np.maximum(te[:, 0], te[:, 1])
    ukey, cnt = np.unique(key, return_counts=True)
    if np.any(cnt > 2):
        raise ArrangementError(f"face {f}: non-manifold triangulation")
    bkey = ukey[cnt == 1]
    bu, bv = bkey // nO, bkey % nO
    okb = (loop_of[bu] >= 0) & (loop_of[bv] >= 0)
    dl = np.abs(loop_of[bu] - loop_of[bv])
    okb &= (dl == 1) | (dl == L - 1)
    if not np.all(okb) or len(bkey) != L:
        raise ArrangementError(f"face {f}: the triangulation changed the face boundary")
    # positions and weights (dense over the face's k corners)
    used = np.zeros(nO, dtype=bool)
    used[tri.reshape(-1)] = True
    inter = np.nonzero((kind == 1) & used)[0]  # (a vertex merged away by the repair is unused)
    W = np.zeros((nO, k))
    bo = np.nonzero(kind == 0)[0]
    W[bo] = loop_W[loop_of[bo]]
    if len(inter):
        W[inter] = mean_value_weights(q, xy[inter])
        gvid[inter] = nV + len(new_pos) + np.arange(len(inter))
        if fr.off_plane <= eps * fr.s:  # planar: lift the 2D point to the plane
            new_pos.extend(fr.to3d(xy[inter]))
        else:  # non-planar: the weighted corner positions
            new_pos.extend(W[inter] @ fr.P)
    # cells: triangles connected across non-constraint edges (label propagation)
    T = len(tri)
    te = np.stack([tri, np.roll(tri, -1, axis=1)], axis=2).reshape(-1, 2)  # (3T, 2)
    ek = np.minimum(te[:, 0], te[:, 1]) * nO + np.maximum(te[:, 0], te[:, 1])
    owner = np.repeat(np.arange(T), 3)
    free = ~np.isin(ek, np.fromiter(cons_key, dtype=np.int64, count=len(cons_key)))
    order = np.argsort(ek[free], kind="stable")
    ekf, of_ = ek[free][order], owner[free][order]
    same = np.nonzero(ekf[1:] == ekf[:-1])[0]
    pa, pb = of_[same], of_[same + 1]
    label = np.arange(T)
    while len(pa):
        lo = np.minimum(label[pa], label[pb])
        changed = (label[pa] != lo) | (label[pb] != lo)
        if not changed.any():
            break
        np.minimum.at(label, pa, lo)
        np.minimum.at(label, pb, lo)
        label = label[label]  # pointer jumping
    _, cell = np.unique(label, return_inverse=True)
    ncell = int(cell.max()) + 1 if T else 0
    # corners: nonzero weights of every triangle corner
    corners = tri.reshape(-1)
    Wc = W[corners]
    nz = Wc != 0.0
    wc = nz.sum(axis=1).astype(np.int64)
    rows, cols = np.nonzero(nz)
    res = (np.full(T, 3, dtype=np.int64), gvid[corners], wc, cols.astype(np.int64), Wc[rows, cols], cell.astype(np.int64), ncell)
    return res, None


def split_receivers(scene, curves: list, *, tol: float | None = None, fallback: bool = False) -> dict:
    """:func:`split_mesh` for every receiver of ``scene``: ``{mesh id: (subdivision,
    stats)}``. ``tol`` defaults to ``DEFAULT_RELATIVE_TOL * scene.scale``."""
    if tol is None:
        tol = DEFAULT_RELATIVE_TOL * scene.scale
    return {i: split_mesh(m, i, curves, tol=tol, fallback=fallback) for i, m in scene.receivers()}
