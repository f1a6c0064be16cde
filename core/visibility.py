# SPDX-License-Identifier: GPL-3.0-or-later
"""Exact direct irradiance from a convex polygon light, with the backprojection.

For a receiving point ``x`` with unit normal ``n`` the visible part of the light is
(Ghali & Stewart 1996, §1: "the exact primary irradiance of any point ... can be computed
with a simple contour integral around the boundary of the visible source")::

    V(x) = (light  ∩  {y : (y - x) . n >= 0})  minus  the central projections through x,
           onto the light plane, of all occluder faces between x and the light plane,

and ``F(x) = (1/pi) ∫_V cos(theta_x) d(omega)`` is Lambert's contour integral over the
boundary of ``V`` (:mod:`core.lambert`); ``E = pi L F``.

Method (vectorised over points, (point, occluder) pairs and the pieces of overlapping
projections; Python only for the backprojection's loops):

1. Light-plane frame ``(o, u, v, nL)``: ``o`` the light centroid, ``u, v`` orthonormal with
   ``u x v = nL``. The light is a CCW convex polygon in ``(u, v)``. Points with height
   ``h = (x - o) . nL <= tol`` (on or behind the light plane) get 0.
2. ``L'`` = light clipped to the horizon half-plane (convex), all points at once.
3. Candidate occluder parts per point (:mod:`core.culling`: uniform grid over part
   AABBs + conservative tests; ``cull=False``: full scan with the same per-pair tests,
   hence identical results). Closed, consistently oriented meshes lying wholly in front
   of the light contribute their *back* faces only (a segment from ``x`` to the light
   that meets the solid must leave it through one). Each part is clipped in 3D to the
   pyramid ``apex x, base L'`` (horizon plane, light plane, planes through ``x`` and each
   light edge) and centrally projected through ``x``: a convex polygon ``B`` inside ``L'``.
4. ``F = F(L') - F(union of B)`` with ``F(union) = sum_j F(B_j minus the earlier B_i that
   overlap it)`` (rows in sweep order). Overlapping pairs are found by sweep-and-prune
   on bounding boxes plus the separating-axis test; back faces of one convex closed mesh
   never overlap and are not tested. A ``B`` overlapping nothing earlier costs one
   vectorised Lambert integral; the others are cut into disjoint convex pieces
   (:func:`core.polygon.subtract`'s arithmetic, applied to all of them at once by
   ``Evaluator._subtract_overlaps``). Internal cut edges cancel in the sum. A single ``B``
   equal to ``L'`` gives exactly 0; so does ``F <= 1e-13 F(L')`` (the rounding residue,
   ~1e-16, of a light covered by several ``B``; never a real penumbra value).
5. Backprojection (on request): the boundary of ``V`` built directly from tagged
   edges — the parts of ``L'``'s edges, and of every ``B``'s edges (reversed), not inside
   the open interior of another ``B`` (only overlapping ones can contain them) — then
   coincident edges are resolved by 1D interval arithmetic per supporting line (a side
   is visible iff inside ``L'`` and not inside a ``B`` with an edge there), and the rest is
   chained into loops. Each surviving segment is a piece of a real edge, so its tag is
   right even where collinear edges of different faces meet. A segment is never tested
   against a ``B`` with an edge of its own feature (it lies on that edge's line, so not
   inside ``B``; extrapolating a short edge's line would say otherwise), and line
   coincidence tests the shorter representative against the longer one's line. ``B``s,
   ``L'`` and output loops thinner than ~4 ``eps`` are left out (their opposite edges
   would be merged as one line, losing the boundary: open chains). Every loop is closed;
   the tests check that Lambert over the loops equals ``F`` (up to the left-out slivers,
   ``<= 2 eps D / (pi h^2)`` each).

Features and orientation. A boundary edge lies on a light edge (``Feature('light', -1,
-1, i)``), on an occluder edge (``Feature('occluder', m, f, e)``; a mesh edge shared by
several faces is named after the lowest-numbered face; ``e >= corners`` names an internal
diagonal of a non-convex/non-planar face that was triangulated; ``e = -1`` is the line
where face ``f`` pierces the light plane), or on the receiver's horizon
(``Feature('horizon', -1, -1, -1)``: the receiver's own tangent plane cutting the light).
Loops are oriented with the visible region on their left in light-plane coordinates
``(u, v)``, which is the same as seen from ``x`` (``x`` is on the ``+nL`` side): outer
loops CCW, holes CW.

Tolerance policy. ``R = max(scene.scale, largest |coordinate|)`` (the second term covers
float32 quantisation of scenes far from the origin). ``tol = 1e-6 R`` is the plane
tolerance: a part whose plane passes within ``tol`` of ``x`` never shadows ``x`` (its own
face, coplanar faces, faces through ``x``), and ``h <= tol`` counts as on the light plane.
``eps = 1e-10 R`` is the 2D tolerance on the light plane: splitting never creates slivers
thinner than ``eps``, and segments/endpoints closer than ``eps`` are merged when building
the backprojection; the resulting error in ``F`` is of order ``eps`` times the light's
perimeter over ``h**2`` — far below float32 input noise. Otherwise the result is exact up
to floating-point rounding (unoccluded lights match closed forms to ~1e-15).
Consequences and the other thresholds: a point within ``tol`` of a face plane it does not
lie on (a floor point 1e-7 R from the foot of a wall) is treated as lying on it; occluder
vertices within ``tol`` of the receiver's tangent plane are moved onto it before the
horizon clip (an edge shared with the receiver's face is *on* the horizon, whatever the
sign of its float32 noise: no noise slivers along the horizon, topology independent of
rounding; see :func:`core.culling.clip_to_pyramids`); a face
deviating from its plane by more than ``tol`` is triangulated; the overlap test proves
separation only with edges longer than ``1e-6 R`` (shorter ones just send a pair to the
exact, slower path); the convex-solid check allows ``tol``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple, Optional

import numpy as np

from . import polygon as poly2d
from .culling import UniformGrid, build_parts, candidate_pairs, clip_padded, clip_to_pyramids, compact_rows
from .lambert import edge_terms
from .scene import Scene, SceneError

__all__ = [
    "Feature",
    "BoundaryEdge",
    "Backprojection",
    "Evaluation",
    "Cancelled",
    "Evaluator",
    "evaluate",
]


class Feature(NamedTuple):
    """What a backprojection boundary edge lies on (see the module docstring)."""

    kind: str  # 'light', 'occluder' or 'horizon'
    mesh: int  # object id (index in scene.meshes); -1 for light / horizon
    face: int  # face index in that mesh; -1 for light / horizon
    edge: int  # light edge i (vertex i -> i+1) or face edge e (corner e -> e+1)


HORIZON = Feature("horizon", -1, -1, -1)


@dataclass
class BoundaryEdge:
    start: np.ndarray  # (3,) world point on the light plane
    end: np.ndarray
    feature: Feature


def _canonical_cycle(seq: tuple) -> tuple:
    if not seq:
        return seq
    n = len(seq)
    return min(tuple(seq[i:] + seq[:i]) for i in range(n))


@dataclass
class Backprojection:
    """Boundary loops of the visible part of the light (outer CCW, holes CW in the
    light-plane frame, i.e. as seen from the point)."""

    loops: list

    def topology(self) -> tuple:
        """Canonical, hashable: sorted tuple of rotation-normalised cyclic Feature
        sequences (one per loop)."""
        return tuple(sorted(_canonical_cycle(tuple(e.feature for e in lp)) for lp in self.loops))


@dataclass
class Evaluation:
    form_factor: np.ndarray  # (N,)
    irradiance: np.ndarray  # (N, 3) W/m^2
    backprojections: Optional[list] = None

    @property
    def bake_value(self) -> np.ndarray:
        """(N, 3) = E/pi = L F: what Cycles' DIFFUSE/DIRECT bake writes."""
        return self.irradiance / np.pi


class Cancelled(Exception):
    """Raised by :func:`evaluate` when the progress callback returns False."""


def _dedup(pts, tags, eps):
    """Drop zero-length (< eps) edges: vertex j goes when it coincides with j+1."""
    m = len(pts)
    if m < 3:
        return pts, tags
    keep_p, keep_t = [], []
    for j in range(m):
        p, q = pts[j], pts[(j + 1) % m]
        if abs(p[0] - q[0]) <= eps and abs(p[1] - q[1]) <= eps:
            continue
        keep_p.append(p)
        keep_t.append(tags[j])
    return keep_p, keep_t


def _thin(pts, eps) -> bool:
    """A polygon of width below ~4 eps (2 |area| / bbox diagonal <= 4 eps; for a convex
    polygon that ratio lies between width / sqrt 2 and 2 width). A convex one's opposite edges
    would be merged as one line by :func:`_cancel`, which then sees it on both sides of
    that line and loses the boundary there; dropped from the backprojection instead
    (it changes the region by a set of measure ~eps x diameter; ``F`` is computed
    without this)."""
    xs = [p[0] for p in pts]
    ys = [p[1] for p in pts]
    diag = math.hypot(max(xs) - min(xs), max(ys) - min(ys))
    return 2.0 * abs(poly2d.signed_area(pts)) <= 4.0 * eps * diag


def _ccw_tagged(pts, tags):
    if poly2d.signed_area(pts) >= 0:
        return pts, tags
    m = len(pts)
    # reversed: new vertex j = old m-1-j; new edge j runs old (m-1-j) -> old (m-2-j),
    # which is old edge (m-2-j) reversed
    return pts[::-1], [tags[(m - 2 - j) % m] for j in range(m)]


def light_frame(light):
    """The light-plane frame ``(o, u, v, nL)`` (``o`` the centroid, ``u`` along the first
    edge, ``u x v = nL``) and the light's vertices in it, (k, 2): step 1 of the method."""
    nL = light.normal
    o = light.centroid
    u = light.vertices[1] - light.vertices[0]
    u = u - (u @ nL) * nL
    u /= np.linalg.norm(u)
    v = np.cross(nL, u)
    L2 = np.stack([(light.vertices - o) @ u, (light.vertices - o) @ v], axis=1)
    return (o, u, v, nL), L2


def distinct_rows(points, normals):
    """``(group of each row, first row of each group)`` for the distinct rows of
    ``[points | normals]`` ((N, 3) each): the output corners around one vertex of a face
    share both, so one evaluation serves them all (``values[first][group]``)."""
    key = np.ascontiguousarray(np.hstack([np.asarray(points, dtype=np.float64),
                                          np.asarray(normals, dtype=np.float64)]))
    if not len(key):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    _, first, grp = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return np.reshape(grp, -1), first


_DEDUP_MIN = 64  # evaluate() merges repeated (point, normal) rows from this many rows on
_DEDUP_SHARE = 0.9  # ... when at most this share of them is distinct


class Evaluator:
    """Exact direct irradiance for one scene; builds the culling structure once."""

    _CHUNK = 4096  # points processed together inside evaluate()

    def __init__(self, scene: Scene, *, cull: bool = True):
        if not isinstance(scene, Scene):
            raise SceneError("Evaluator needs a core.scene.Scene")
        self.scene = scene
        light = scene.light
        self.light_verts = light.vertices
        self.k = len(light.vertices)
        self.frame, self.L2 = light_frame(light)
        coords = [np.max(np.abs(light.vertices))] + [np.max(np.abs(m.vertices)) for m in scene.meshes if len(m.vertices)]
        self.R = max(scene.scale, float(max(coords)))
        self.tol = 1e-6 * self.R
        self.eps = 1e-10 * self.R
        self.cull = bool(cull)
        parts = build_parts(scene, light.vertices, self.tol)
        base = self.k + 1
        parts.tags += base
        parts.pierce += base
        self.parts = parts
        self.grid = UniformGrid(parts.lo, parts.hi) if (self.cull and parts.size) else None
        feats = [Feature("light", -1, -1, i) for i in range(self.k)] + [HORIZON]
        feats += [
            Feature("occluder", int(m), int(f), int(e))
            for m, f, e in zip(parts.feat_mesh, parts.feat_face, parts.feat_edge)
        ]
        self.features = feats

    # ----------------------------------------------------------------- helpers
    def _lambert2d(self, W0, Nrm, pt, P2, cnt):
        """F of padded 2D polygons P2 (M, Wd, 2) for points pt (M,): w = o - x."""
        o, u, v, nL = self.frame
        M, Wd = P2.shape[:2]
        j = np.arange(Wd)[None, :]
        nxt = np.where(j + 1 < cnt[:, None], j + 1, 0)
        nxt = np.where(j < cnt[:, None], nxt, j)  # padding: zero-length edges
        P2n = np.take_along_axis(P2, nxt[..., None], axis=1)
        d2 = P2n - P2
        r0 = W0[pt][:, None, :] + P2[..., :1] * u + P2[..., 1:] * v
        e = d2[..., :1] * u + d2[..., 1:] * v
        return edge_terms(r0, e, Nrm[pt][:, None, :]).sum(axis=1)

    def _clip_blocks(self, pi, fi, X, Nrm, H, block=250_000):
        """clip_to_pyramids in blocks of pairs (bounded memory), results concatenated."""
        k = self.k
        if len(pi) <= block:
            return clip_to_pyramids(self.parts, pi, fi, X, Nrm, H, self.light_verts, self.frame, k, self.tol)
        outs = []
        for s in range(0, len(pi), block):
            r, Q, T, c = clip_to_pyramids(
                self.parts, pi[s : s + block], fi[s : s + block], X, Nrm, H, self.light_verts, self.frame, k, self.tol
            )
            outs.append((r + s, Q, T, c))
        Wd = max(o[1].shape[1] for o in outs)

        def pad(a, w):
            if a.shape[1] == w:
                return a
            return np.concatenate([a, np.repeat(a[:, :1], w - a.shape[1], axis=1)], axis=1)

        return (
            np.concatenate([o[0] for o in outs]),
            np.concatenate([pad(o[1], Wd) for o in outs]),
            np.concatenate([pad(o[2], Wd) for o in outs]),
            np.concatenate([o[3] for o in outs]),
        )

    @staticmethod
    def _area2d(P2, cnt):
        Wd = P2.shape[1]
        j = np.arange(Wd)[None, :]
        nxt = np.where(j + 1 < cnt[:, None], j + 1, 0)
        nxt = np.where(j < cnt[:, None], nxt, j)
        Pn = np.take_along_axis(P2, nxt[..., None], axis=1)
        return 0.5 * (P2[..., 0] * Pn[..., 1] - Pn[..., 0] * P2[..., 1]).sum(axis=1)

    def _edges_lambert(self, W0, Nrm, pt, a, b, N):
        """Sum per point of Lambert terms of 2D edges a->b (E, 2) owned by pt (E,)."""
        o, u, v, nL = self.frame
        if len(pt) == 0:
            return np.zeros(N)
        r0 = W0[pt] + a[:, :1] * u + a[:, 1:] * v
        d = b - a
        e = d[:, :1] * u + d[:, 1:] * v
        t = edge_terms(r0, e, Nrm[pt])
        return np.bincount(pt, weights=t, minlength=N)

    # ----------------------------------------------------------------- main
    def evaluate(self, points, normals, *, backprojection: bool = False) -> Evaluation:
        X = np.ascontiguousarray(np.asarray(points, dtype=np.float64))
        Nrm = np.ascontiguousarray(np.asarray(normals, dtype=np.float64))
        if X.ndim != 2 or X.shape[1] != 3 or Nrm.shape != X.shape:
            raise SceneError(f"points and normals must both be (N, 3) arrays; got {X.shape} and {Nrm.shape}")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Nrm))):
            raise SceneError("points and normals must be finite")
        ln = np.linalg.norm(Nrm, axis=1)
        if np.any(ln == 0):
            raise SceneError("normals must be non-zero")
        Nrm = Nrm / ln[:, None]
        N = len(X)
        if not backprojection and N >= _DEDUP_MIN:
            # One evaluation per distinct (point, normal): the output corners around a
            # vertex inside a face share both (typically 3 to 6 corners per vertex), and
            # every row is computed on its own, so the copies are the same values bitwise
            inv, first = distinct_rows(X, Nrm)
            if len(first) <= _DEDUP_SHARE * N:
                F = self._form_factors(X[first], Nrm[first], None)[inv]
                E = np.pi * F[:, None] * self.scene.light.radiance[None, :]
                return Evaluation(form_factor=F, irradiance=E, backprojections=None)
        bps = [Backprojection([]) for _ in range(N)] if backprojection else None
        F = self._form_factors(X, Nrm, bps)
        E = np.pi * F[:, None] * self.scene.light.radiance[None, :]
        return Evaluation(form_factor=F, irradiance=E, backprojections=bps)

    def _form_factors(self, X, Nrm, bps):
        """F at points ``X`` with unit normals ``Nrm`` (filling ``bps`` when given)."""
        N = len(X)
        o, u, v, nL = self.frame
        F = np.zeros(N)
        H = (X - o) @ nL
        act_all = np.nonzero(H > self.tol)[0]
        for s in range(0, len(act_all), self._CHUNK):  # bounded memory and key range
            act = act_all[s : s + self._CHUNK]
            self._evaluate_active(act, X, Nrm, H, F, bps)
        return F

    def _evaluate_active(self, act, Xall, Nall, Hall, Fout, bps):
        o, u, v, nL = self.frame
        k = self.k
        X, Nrm, H = Xall[act], Nall[act], Hall[act]
        n = len(act)
        W0 = o - X  # (n, 3)
        # --- light clipped to the horizon, in 2D
        g = (
            np.einsum("nk,nk->n", W0, Nrm)[:, None]
            + np.outer(Nrm @ u, self.L2[:, 0])
            + np.outer(Nrm @ v, self.L2[:, 1])
        )  # (n, k): (y - x) . n at each light vertex
        # A light vertex within tol of the tangent plane is on it (as occluder vertices are):
        # otherwise a light edge lying in the receiver's plane is labelled light edge or
        # horizon at random, by the sign of rounding noise.
        g = np.where(np.abs(g) <= self.tol, 0.0, g)
        L2 = np.broadcast_to(self.L2, (n, k, 2)).copy()
        LT = np.broadcast_to(np.arange(k), (n, k)).copy()
        Lc = np.full(n, k)
        Lp, LT, Lc = clip_padded(L2, LT, Lc, g, np.full(n, k))
        lit = Lc >= 3
        F = np.zeros(n)
        idx = np.nonzero(lit)[0]
        if len(idx):
            F[idx] = self._lambert2d(W0, Nrm, idx, Lp[idx], Lc[idx])
        FL = F.copy()  # F of L', unoccluded
        # --- occluders
        cand = np.nonzero(lit)[0]
        pi, fi = candidate_pairs(self.parts, self.grid, X[cand], Nrm[cand], H[cand], self.light_verts, self.tol)
        pi = cand[pi]
        rows, Q2, QT, Qc = self._clip_blocks(pi, fi, X, Nrm, H)
        bpt = pi[rows]
        grp = self.parts.convex_group[fi[rows]]
        # signed area of each projected polygon
        if len(rows):
            Wd = Q2.shape[1]
            j = np.arange(Wd)[None, :]
            nxt = np.where(j + 1 < Qc[:, None], j + 1, 0)
            nxt = np.where(j < Qc[:, None], nxt, j)
            Qn = np.take_along_axis(Q2, nxt[..., None], axis=1)
            area = 0.5 * (Q2[..., 0] * Qn[..., 1] - Qn[..., 0] * Q2[..., 1]).sum(axis=1)
            keep = np.abs(area) > self.eps * self.eps
            bpt, Q2, QT, Qc, area, grp = bpt[keep], Q2[keep], QT[keep], Qc[keep], area[keep], grp[keep]
        else:
            area = np.zeros(0)
        # rows sorted by point, then by the left end of their bounding box (sweep order)
        if len(bpt):
            order = np.lexsort((Q2[..., 0].min(axis=1), bpt))
            bpt, Q2, QT, Qc, area, grp = bpt[order], Q2[order], QT[order], Qc[order], area[order], grp[order]
        # F(union of B) = sum_j F(B_j minus the earlier B_i that overlap it)
        FU, r_over, s_over = self._union_form_factor(W0, Nrm, bpt, Q2, Qc, area, grp, n)
        F -= FU
        # exact zeros: a single B equal to L' (B lies inside L' by construction), and
        # rounding residue below zero of a light covered by several B (|F| ~ 1e-16)
        if len(bpt):
            Larea = np.zeros(n)
            Larea[idx] = self._area2d(Lp[idx], Lc[idx])
            full = np.abs(area) >= Larea[bpt] * (1.0 - 1e-12)
            F[bpt[full]] = 0.0
            F[F <= 1e-13 * FL] = 0.0
        if bps is not None:
            starts = np.searchsorted(bpt, np.arange(n), side="left")
            ends = np.searchsorted(bpt, np.arange(n), side="right")
            partners = {}
            for r, s2 in zip(r_over.tolist(), s_over.tolist()):
                partners.setdefault(r, []).append(s2)
                partners.setdefault(s2, []).append(r)
            for i in np.nonzero(lit)[0]:
                s0 = int(starts[i])
                Brows = [(Q2[r], QT[r], Qc[r], area[r]) for r in range(s0, ends[i])]
                over = [[q - s0 for q in partners.get(r, ())] for r in range(s0, ends[i])]
                bps[act[i]] = self._backprojection_of(Lp[i], LT[i], Lc[i], Brows, over)
        Fout[act] = F

    def _overlapping_pairs(self, bpt, Q2, Qc, area, g, max_pairs=50_000):
        """Pairs (r, s), r < s, of projected polygons of the same point whose interiors
        overlap (more than eps). Conservative: bounding boxes, then the separating-axis
        test on edges longer than 1e-6 R (a short edge's direction is too uncertain to
        prove separation); pairs not proven separate count as overlapping."""
        eps = self.eps
        M, Wd = Q2.shape[:2]
        if M == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        j = np.arange(Wd)[None, :]
        valid = j < Qc[:, None]
        nxt = np.where(j + 1 < Qc[:, None], j + 1, 0)
        Qn = np.take_along_axis(Q2, nxt[..., None], axis=1)
        d = Qn - Q2
        ln = np.hypot(d[..., 0], d[..., 1])
        sgn = np.sign(area)[:, None]
        okl = valid & (ln > 1e-6 * self.R)
        safe = np.where(okl, ln, 1.0)
        la = -d[..., 1] / safe * sgn
        lb = d[..., 0] / safe * sgn
        lc = -(la * Q2[..., 0] + lb * Q2[..., 1])
        bmin = Q2.min(axis=1)
        bmax = Q2.max(axis=1)
        # sweep and prune along the first axis: rows are sorted by (point, bmin.x), so
        # the partners of r are the following rows of its point with bmin.x < bmax.x(r)
        span = float(bmax[:, 0].max() - bmin[:, 0].min()) + 1.0
        base0 = float(bmin[:, 0].min())
        key = bpt * (2.0 * span) + (bmin[:, 0] - base0)
        lim = bpt * (2.0 * span) + (bmax[:, 0] - base0 - eps)
        seg_end = np.searchsorted(key, lim, side="left")
        cnt = np.maximum(seg_end - np.arange(M) - 1, 0)
        out_r, out_s = [], []
        csum = np.cumsum(cnt)
        start = 0
        while start < M:
            base = csum[start - 1] if start else 0
            stop = int(np.searchsorted(csum, base + max_pairs, side="right"))
            stop = max(stop, start + 1)
            rr = np.arange(start, min(stop, M))
            c = cnt[rr]
            start = int(rr[-1]) + 1
            if c.sum() == 0:
                continue
            r = np.repeat(rr, c)
            s2 = r + 1 + (np.arange(int(c.sum())) - np.repeat(np.cumsum(c) - c, c))
            keep = np.all(bmin[r] <= bmax[s2] - eps, axis=1) & np.all(bmin[s2] <= bmax[r] - eps, axis=1)
            keep &= (g[r] != g[s2]) | (g[r] < 0)
            r, s2 = r[keep], s2[keep]
            if not len(r):
                continue
            sep = np.zeros(len(r), dtype=bool)
            for x, y in ((r, s2), (s2, r)):
                # edge i of x separates when all of y's vertices (padding: copies of
                # vertex 0) are on its outer side; one edge at a time keeps it in cache,
                # pairs sorted by x's vertex count so edge i concerns a prefix only
                po = np.argsort(-Qc[x], kind="stable")
                x, y = x[po], y[po]
                Qy = Q2[y]
                Qy0, Qy1 = Qy[..., 0], Qy[..., 1]
                lax, lbx, lcx, okx = la[x], lb[x], lc[x], okl[x]
                nx = np.searchsorted(-Qc[x], -np.arange(1, Wd + 1), side="right")  # rows with > i edges
                sp = np.zeros(len(x), dtype=bool)
                for i in range(Wd):
                    m = int(nx[i])
                    if m == 0:
                        break
                    f = lax[:m, i, None] * Qy0[:m] + lbx[:m, i, None] * Qy1[:m] + lcx[:m, i, None]
                    sp[:m] |= okx[:m, i] & np.all(f <= eps, axis=1)
                sep[po] |= sp
            out_r.append(r[~sep])
            out_s.append(s2[~sep])
        if not out_r:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        return np.concatenate(out_r), np.concatenate(out_s)

    def _union_form_factor(self, W0, Nrm, bpt, Q2, Qc, area, grp, n):
        """Per point: F of the union of its projected occluders (rows sorted by point)."""
        none = np.zeros(0, dtype=np.int64)
        if len(bpt) == 0:
            return np.zeros(n), none, none
        eps = self.eps
        # rows of one convex closed mesh never overlap: points whose rows all come from a
        # single such mesh need no overlap test at all
        g = np.where(grp >= 0, grp, -1 - np.arange(len(grp)))
        gmin = np.full(n, np.iinfo(np.int64).max)
        gmax = np.full(n, np.iinfo(np.int64).min)
        np.minimum.at(gmin, bpt, g)
        np.maximum.at(gmax, bpt, g)
        single = (gmin == gmax) & (gmin >= 0)
        test = np.nonzero(~single[bpt])[0]
        r_over, s_over = self._overlapping_pairs(bpt[test], Q2[test], Qc[test], area[test], g[test])
        r_over, s_over = test[r_over], test[s_over]
        dirty = np.zeros(len(bpt), dtype=bool)
        dirty[s_over] = True
        clean = np.nonzero(~dirty)[0]
        FU = np.zeros(n)
        if len(clean):
            FB = self._lambert2d(W0, Nrm, bpt[clean], Q2[clean], Qc[clean]) * np.sign(area[clean])
            FU += np.bincount(bpt[clean], weights=FB, minlength=n)
        if not len(s_over):
            return FU, r_over, s_over
        o = np.lexsort((r_over, s_over))
        r_over, s_over = r_over[o], s_over[o]
        FU += self._subtract_overlaps(W0, Nrm, bpt, Q2, Qc, area, np.nonzero(dirty)[0], r_over, s_over, n)
        return FU, r_over, s_over

    def _subtract_overlaps(self, W0, Nrm, bpt, Q2, Qc, area, srows, r_over, s_over, n):
        """Per point: the sum over the rows ``s`` in ``srows`` of F(B_s minus the earlier
        B_r overlapping it), the pairs ``(r_over, s_over)`` sorted by (s, r).

        The same computation as :func:`core.polygon.subtract` applied in turn (each B CCW
        and deduplicated; every fragment of ``B_s`` minus each ``B_r`` in increasing ``r``:
        separated pairs pass unchanged, else the fragment is split by ``B_r``'s edge lines
        in order, the outer parts kept), vectorised over all rows and fragments at once:
        round ``l`` subtracts the ``l``-th ``B_r`` of every row from its fragments, one
        edge line at a time. Identical arithmetic (``math.hypot`` for the line norms),
        so identical pieces; each fragment carries its rank in the sequential order
        (parent's rank, then the edge line that cut it off), so the Lambert terms are
        summed in the same order too: bitwise the sequential result."""
        eps = self.eps
        need = np.unique(np.concatenate([srows, r_over]))
        loc = np.full(len(bpt), -1, dtype=np.int64)
        loc[need] = np.arange(len(need))
        P, C = _ccw_dedup(Q2[need], Qc[need], area[need], eps)
        Lines = _edge_lines_padded(P, C)
        start = np.searchsorted(s_over, srows, side="left")
        nover = np.searchsorted(s_over, srows, side="right") - start
        own = np.nonzero(C[loc[srows]] >= 3)[0]  # index into srows
        FP, FC = P[loc[srows[own]]], C[loc[srows[own]]]
        rank = np.arange(len(own))
        S = P.shape[1] + 1  # more than any piece index (an edge slot of a B)
        done = []
        for lvl in range(int(nover.max()) if len(nover) else 0):
            fin = nover[own] <= lvl
            if np.any(fin):
                done.append((FP[fin], FC[fin], own[fin], rank[fin]))
                FP, FC, own, rank = FP[~fin], FC[~fin], own[~fin], rank[~fin]
            if not len(own):
                break
            b = loc[r_over[start[own] + lvl]]
            use = C[b] >= 3  # a B that deduplicates below 3 vertices is skipped
            parts = [(FP[~use], FC[~use], own[~use], rank[~use] * S)]
            u = np.nonzero(use)[0]
            if len(u):
                parts.extend(_subtract_batch(FP[u], FC[u], own[u], rank[u] * S, b[u], P, C, Lines, eps))
            FP, FC, own, key = _cat_padded(parts)
            rank = np.empty(len(key), dtype=np.int64)
            rank[np.argsort(key, kind="stable")] = np.arange(len(key))
        done.append((FP, FC, own, rank))
        FP, FC, own, rank = _cat_padded(done)
        if not len(own):
            return np.zeros(n)
        # the sequential order: rows in order, each row's fragments in its list order
        # (all fragments of one row finish in one round, so their ranks compare)
        o = np.lexsort((rank, own))
        FP, FC, own = FP[o], FC[o], own[o]
        W = FP.shape[1]
        ok = np.arange(W)[None, :] < FC[:, None]
        nxt = np.take_along_axis(FP, _next_slot(FC, W)[..., None], axis=1)
        pt = np.repeat(bpt[srows[own]], FC)
        return self._edges_lambert(W0, Nrm, pt, FP[ok], nxt[ok], n)

    # ----------------------------------------------------------------- backprojection
    def _backprojection_of(self, Lrow, LTrow, Lcnt, Brows, over=None) -> Backprojection:
        """Boundary loops of L' minus the union of the B (see the module docstring).
        ``over[j]``: indices of the B whose interiors may overlap B_j (None: all). Only
        those can contain part of B_j's boundary in their open interior."""
        eps = self.eps
        Lpts = [tuple(p) for p in Lrow[:Lcnt].tolist()]
        Ltag = LTrow[:Lcnt].tolist()
        Lpts, Ltag = _dedup(Lpts, Ltag, eps)
        if len(Lpts) < 3 or _thin(Lpts, eps):
            return Backprojection([])
        Bs = []  # (pts, tags, lines, bbox, tag set)
        local = {}
        for j, (Q, T, c, ar) in enumerate(Brows):
            pts = [tuple(p) for p in Q[:c].tolist()]
            tg = T[:c].tolist()
            pts, tg = _dedup(pts, tg, eps)
            if len(pts) < 3 or _thin(pts, eps):
                continue
            pts, tg = _ccw_tagged(pts, tg)
            xs = [p[0] for p in pts]
            ys = [p[1] for p in pts]
            local[j] = len(Bs)
            Bs.append((pts, tg, poly2d.edge_lines(pts), (min(xs), max(xs), min(ys), max(ys)), frozenset(tg)))
        if over is None:
            cand_of = [list(range(len(Bs))) for _ in Bs]
        else:
            cand_of = [None] * len(Bs)
            for j, lst in enumerate(over):
                if j in local:
                    cand_of[local[j]] = [local[q] for q in lst if q in local]
        all_b = list(range(len(Bs)))
        segs = []  # (p, q, tag, is_light)

        def emit(p, q, tag, cands, is_light):
            ivs = [(0.0, 1.0)]
            sx0, sx1 = (p[0], q[0]) if p[0] <= q[0] else (q[0], p[0])
            sy0, sy1 = (p[1], q[1]) if p[1] <= q[1] else (q[1], p[1])
            for bi in cands:
                if not ivs:
                    break
                _, _, lines, (bx0, bx1, by0, by1), btags = Bs[bi]
                if sx1 <= bx0 or sx0 >= bx1 or sy1 <= by0 or sy0 >= by1:
                    continue
                if tag in btags:
                    # the segment lies on the line of one of B's edges (same feature,
                    # hence the same line exactly): never in B's open interior. Testing
                    # it numerically would extrapolate a possibly short edge's line.
                    continue
                cut = poly2d.clip_segment(p, q, lines, eps)
                if cut is None:
                    continue
                c0, c1 = cut
                nxt = []
                for a, b in ivs:
                    if c1 <= a or c0 >= b:
                        nxt.append((a, b))
                        continue
                    if c0 > a:
                        nxt.append((a, c0))
                    if c1 < b:
                        nxt.append((c1, b))
                ivs = nxt
            dx, dy = q[0] - p[0], q[1] - p[1]
            for a, b in ivs:
                pa = p if a == 0.0 else (p[0] + a * dx, p[1] + a * dy)
                pb = q if b == 1.0 else (p[0] + b * dx, p[1] + b * dy)
                if math.hypot(pb[0] - pa[0], pb[1] - pa[1]) > eps:
                    segs.append((pa, pb, tag, is_light))

        m = len(Lpts)
        for j in range(m):
            emit(Lpts[j], Lpts[(j + 1) % m], Ltag[j], all_b, True)
        for bi, (pts, tg, _, _, _) in enumerate(Bs):
            mb = len(pts)
            cands = [c for c in cand_of[bi] if c != bi]
            for j in range(mb):
                emit(pts[(j + 1) % mb], pts[j], tg[j], cands, False)
        segs = _cancel(segs, eps)
        # a loop thinner than ~4 eps bounds no real region: the gap left where a thin B
        # (dropped above) separated two others, or two nearly collinear edges the chain
        # closed up; each loop is closed, so dropping whole loops keeps the rest closed
        loops = [lp for lp in _chain(segs, eps) if not _thin([e[0] for e in lp], eps)]
        o, u, v, nL = self.frame
        out = []
        for lp in loops:
            edges = []
            for p, q, tag in lp:
                edges.append(
                    BoundaryEdge(o + p[0] * u + p[1] * v, o + q[0] * u + q[1] * v, self.features[tag])
                )
            out.append(edges)
        return Backprojection(out)


# --------------------------------------------------------------------------- padded polygons
# Rows of convex polygons in (K, W, 2) arrays with counts (K,); slots past the count hold
# copies of vertex 0. The kernels below do what core.polygon does per polygon, with the
# same floating-point operations.


def _next_slot(cnt, W):
    j = np.arange(W)[None, :]
    return np.where(j + 1 < cnt[:, None], j + 1, 0)


def _compact(P, keep):
    """The slots of rows ``P`` (K, S, D) where ``keep`` (K, S), in order, re-padded."""
    return compact_rows(P, keep)


def _cat_padded(parts):
    """Concatenate ``(P, C, *per-row arrays)`` tuples of padded rows (widths made equal)."""
    parts = [p for p in parts if len(p[1])]
    if not parts:
        return (np.zeros((0, 3, 2)),) + (np.zeros(0, dtype=np.int64),) * 3
    W = max(p[0].shape[1] for p in parts)
    Ps = []
    for p in parts:
        P = p[0]
        if P.shape[1] < W:
            P = np.concatenate([P, np.repeat(P[:, :1], W - P.shape[1], axis=1)], axis=1)
        Ps.append(P)
    return (np.concatenate(Ps),) + tuple(np.concatenate([p[i] for p in parts]) for i in range(1, len(parts[0])))


def _ccw_dedup(Q, c, area, eps):
    """Rows made CCW (reversed where ``area < 0``) and deduplicated as :func:`_dedup`
    (vertex j dropped when within ``eps`` of vertex j+1 in both coordinates)."""
    K, W, _ = Q.shape
    j = np.arange(W)[None, :]
    valid = j < c[:, None]
    src = np.where(valid, np.where(area[:, None] < 0, c[:, None] - 1 - j, j), 0)
    P = np.take_along_axis(Q, src[..., None], axis=1)
    Pn = np.take_along_axis(P, _next_slot(c, W)[..., None], axis=1)
    dup = (np.abs(P[..., 0] - Pn[..., 0]) <= eps) & (np.abs(P[..., 1] - Pn[..., 1]) <= eps)
    return _compact(P, valid & ~dup)


def _edge_lines_padded(P, C):
    """:func:`core.polygon.edge_lines` per row: (a, b, c, ok) (K, W) per edge slot; ``ok``
    False for padding and zero-length edges (which edge_lines skips)."""
    K, W, _ = P.shape
    Pn = np.take_along_axis(P, _next_slot(C, W)[..., None], axis=1)
    dx = Pn[..., 0] - P[..., 0]
    dy = Pn[..., 1] - P[..., 1]
    valid = np.arange(W)[None, :] < C[:, None]
    ln = np.ones((K, W))
    ln[valid] = list(map(math.hypot, dx[valid].tolist(), dy[valid].tolist()))
    ok = valid & (ln != 0.0)
    ln[~ok] = 1.0
    a = -dy / ln
    b = dx / ln
    return a, b, -(a * P[..., 0] + b * P[..., 1]), ok


def _split_padded(R, RC, f, side):
    """:func:`core.polygon.split` of rows crossing their line (``f`` the line's values at
    the vertices, ``side`` -1/0/+1 beyond ``eps``): (inside, inside counts, outside,
    outside counts)."""
    K, W, _ = R.shape
    nxt = _next_slot(RC, W)
    valid = np.arange(W)[None, :] < RC[:, None]
    fn = np.take_along_axis(f, nxt, axis=1)
    sn = np.take_along_axis(side, nxt, axis=1)
    cross = valid & (side * sn < 0)
    t = np.where(cross, f / np.where(cross, f - fn, 1.0), 0.0)
    Rn = np.take_along_axis(R, nxt[..., None], axis=1)
    X = R + t[..., None] * (Rn - R)
    P2 = np.stack([R, X], axis=2).reshape(K, 2 * W, 2)
    Pin, cin = _compact(P2, np.stack([valid & (side >= 0), cross], axis=2).reshape(K, 2 * W))
    Pout, cout = _compact(P2, np.stack([valid & (side <= 0), cross], axis=2).reshape(K, 2 * W))
    return Pin, cin, Pout, cout


def _subtract_batch(A, AC, own, key, b, P, C, Lines, eps):
    """Fragments ``A`` minus polygons ``P[b]`` (:func:`core.polygon.subtract` per row):
    a list of ``(pieces, counts, owners, keys)``; a piece's key is its fragment's ``key``
    plus the slot of the edge line of B that cut it off (0 if B is separated)."""
    la, lb, lc, lok = Lines
    BP, BC = P[b], C[b]
    Bla, Blb, Blc, Blok = la[b], lb[b], lc[b], lok[b]
    Ala, Alb, Alc, Alok = _edge_lines_padded(A, AC)
    sep = np.zeros(len(A), dtype=bool)
    for e in range(int(BC.max())):  # A wholly outside an edge line of B (padding = vertex 0)
        f = Bla[:, e, None] * A[..., 0] + Blb[:, e, None] * A[..., 1] + Blc[:, e, None]
        sep |= Blok[:, e] & np.all(f <= eps, axis=1)
    for e in range(int(AC.max())):  # or B wholly outside an edge line of A
        f = Ala[:, e, None] * BP[..., 0] + Alb[:, e, None] * BP[..., 1] + Alc[:, e, None]
        sep |= Alok[:, e] & np.all(f <= eps, axis=1)
    out = [(A[sep], AC[sep], own[sep], key[sep])]
    w = ~sep
    R, RC, Rown, Rb, Rkey = A[w], AC[w], own[w], b[w], key[w]
    for e in range(int(BC.max())):
        if not len(R):
            break
        idx = np.nonzero(lok[Rb, e])[0]
        if not len(idx):
            continue
        Ri, RCi = R[idx], RC[idx]
        be = Rb[idx]
        f = la[be, e][:, None] * Ri[..., 0] + lb[be, e][:, None] * Ri[..., 1] + lc[be, e][:, None]
        valid = np.arange(R.shape[1])[None, :] < RCi[:, None]
        side = np.where(f > eps, 1, np.where(f < -eps, -1, 0))
        has_out = np.any(valid & (side < 0), axis=1)
        has_in = np.any(valid & (side > 0), axis=1)
        whole = has_out & ~has_in  # wholly outside this line: a piece, and R is spent
        both = has_out & has_in
        if np.any(whole):
            out.append((Ri[whole], RCi[whole], Rown[idx[whole]], Rkey[idx[whole]] + e))
        dead = np.zeros(len(R), dtype=bool)
        dead[idx[whole]] = True
        if np.any(both):
            Pin, cin, Pout, cout = _split_padded(Ri[both], RCi[both], f[both], side[both])
            big = cout >= 3
            out.append((Pout[big], cout[big], Rown[idx[both]][big], Rkey[idx[both]][big] + e))
            rb = idx[both]
            if Pin.shape[1] > R.shape[1]:
                R = np.concatenate([R, np.repeat(R[:, :1], Pin.shape[1] - R.shape[1], axis=1)], axis=1)
            elif Pin.shape[1] < R.shape[1]:
                Pin = np.concatenate([Pin, np.repeat(Pin[:, :1], R.shape[1] - Pin.shape[1], axis=1)], axis=1)
            R[rb], RC[rb] = Pin, cin
            dead[rb[cin < 3]] = True
        if np.any(dead):
            R, RC, Rown, Rb, Rkey = R[~dead], RC[~dead], Rown[~dead], Rb[~dead], Rkey[~dead]
    return out


def _line_of(p, q):
    dx, dy = q[0] - p[0], q[1] - p[1]
    ln = math.hypot(dx, dy)
    return p, (dx / ln, dy / ln)


def _cancel(segs, eps):
    """Resolve coincident segments per supporting line (1D interval arithmetic).

    ``segs`` holds ``(p, q, tag, is_light)``: a piece of an edge of ``L'`` (``L'`` on its
    left) or of a reversed occluder projection ``B`` (``B`` on its right). On each
    elementary interval of a line, a side is visible iff it is inside ``L'`` (no ``L'``
    edge there, or an ``L'`` edge with ``L'`` on that side) and no ``B`` edge there has
    its ``B`` on that side (a ``B`` covering both sides would have clipped every segment
    there away). A boundary edge remains where exactly one side is visible, directed with
    it on the left and tagged with the feature bounding the hidden side (light first,
    then the lowest occluder feature id).
    """
    groups = {}
    for s in segs:
        groups.setdefault(s[2], []).append(s)
    # Segments with one tag share a line. Groups of different tags on one line (edges of
    # different meshes that coincide, or a point lying on a D-surface) are merged too:
    # candidates come from a sweep over the line angle, then the exact endpoint test.
    lines = []  # (angle in [0, pi), tag, p, unit dir, longest seg, its length)
    for tag in sorted(groups):
        gs = groups[tag]
        longest = max(gs, key=lambda s: math.hypot(s[1][0] - s[0][0], s[1][1] - s[0][1]))
        p0, d = _line_of(longest[0], longest[1])
        ang = math.atan2(d[1], d[0]) % math.pi
        ln = math.hypot(longest[1][0] - longest[0][0], longest[1][1] - longest[0][1])
        lines.append((ang, tag, p0, d, longest, ln))
    lines.sort(key=lambda t: t[0])
    parent = {t[1]: t[1] for t in lines}

    def find(t):
        while parent[t] != t:
            parent[t] = parent[parent[t]]
            t = parent[t]
        return t

    def coincide(a, b):
        # test the shorter representative against the longer one's line: the line of a
        # short piece is only known to ~1e-16 / its length and must not be extrapolated
        if b[5] > a[5]:
            a, b = b, a
        c0, cd = a[2], a[3]
        return all(abs((pt[0] - c0[0]) * cd[1] - (pt[1] - c0[1]) * cd[0]) <= eps for pt in b[4][:2])

    ang_tol = 1e-6
    nl = len(lines)
    for i in range(nl):
        j = i + 1
        while j < nl and lines[j][0] - lines[i][0] <= ang_tol:
            if coincide(lines[i], lines[j]):
                parent[find(lines[j][1])] = find(lines[i][1])
            j += 1
    # wrap-around: angles near pi and near 0 describe nearly the same direction
    lo = [t for t in lines if t[0] <= ang_tol]
    for t in lines:
        if t[0] >= math.pi - ang_tol:
            for t2 in lo:
                if coincide(t, t2):
                    parent[find(t2[1])] = find(t[1])
    clusters = {}
    for ang, tag, p0, d, longest, _ in lines:
        root = find(tag)
        if root not in clusters:
            clusters[root] = [p0, d, []]
        clusters[root][2].extend(groups[tag])
    clusters = [clusters[r] if r == find(r) else None for r in clusters]
    clusters = [c for c in clusters if c is not None]
    out = []
    for p0, d, gs in clusters:
        if len(gs) == 1:
            out.append(gs[0][:3])
            continue
        ends = []
        recs = []
        for p, q, tag, is_l in gs:
            tp = (p[0] - p0[0]) * d[0] + (p[1] - p0[1]) * d[1]
            tq = (q[0] - p0[0]) * d[0] + (q[1] - p0[1]) * d[1]
            ends.append((tp, p))
            ends.append((tq, q))
            recs.append((tp, tq, tag, is_l))
        ends.sort(key=lambda e: e[0])
        reps = []
        for t, pt in ends:
            if reps and t - reps[-1][0] <= eps:
                continue
            reps.append((t, pt))
        ts = [r[0] for r in reps]

        def ci(t):
            lo, hi = 0, len(ts) - 1
            while lo < hi:
                mid = (lo + hi + 1) // 2
                if ts[mid] <= t + eps:
                    lo = mid
                else:
                    hi = mid - 1
            return lo

        ncell = len(reps) - 1
        if ncell <= 0:
            continue
        # per cell: [L on left, L on right, any L edge, B-left tags, B-right tags, L tags]
        cells = [[False, False, False, [], [], []] for _ in range(ncell)]
        for tp, tq, tag, is_l in recs:
            a, b = ci(tp), ci(tq)
            if a == b:
                continue
            fwd = b > a
            lo, hi = (a, b) if fwd else (b, a)
            for c in range(lo, hi):
                cell = cells[c]
                if is_l:
                    cell[2] = True
                    cell[0 if fwd else 1] = True  # L' is on the left of its own direction
                    cell[5].append(tag)
                else:
                    cell[4 if fwd else 3].append(tag)  # B on the right of its own direction
        for c, (l_left, l_right, has_l, b_left, b_right, l_tags) in enumerate(cells):
            if not has_l:
                l_left = l_right = True
            vis_l = l_left and not b_left
            vis_r = l_right and not b_right
            if vis_l == vis_r:
                continue
            if vis_l:
                tag = min(l_tags) if not l_right else min(b_right)
                out.append((reps[c][1], reps[c + 1][1], tag))
            else:
                tag = min(l_tags) if not l_left else min(b_left)
                out.append((reps[c + 1][1], reps[c][1], tag))
    return out


def _chain(segs, eps):
    """Chain directed segments into closed loops (region on the left). At a vertex with
    several outgoing edges, take the first one clockwise from the reversed incoming
    direction, which keeps loops that touch at a point separate."""
    if not segs:
        return []
    verts = []
    buckets = {}
    cell = 8 * eps

    def vid(p):
        # points within 4 eps are one vertex; hash on a grid of 8 eps, look at neighbours
        kx, ky = math.floor(p[0] / cell), math.floor(p[1] / cell)
        for ix in (kx - 1, kx, kx + 1):
            for iy in (ky - 1, ky, ky + 1):
                for i in buckets.get((ix, iy), ()):
                    q = verts[i]
                    if abs(p[0] - q[0]) <= 4 * eps and abs(p[1] - q[1]) <= 4 * eps:
                        return i
        verts.append(p)
        buckets.setdefault((kx, ky), []).append(len(verts) - 1)
        return len(verts) - 1

    E = [(vid(p), vid(q), tag, p, q) for p, q, tag in segs]
    E = [e for e in E if e[0] != e[1]]
    out_of = {}
    for i, e in enumerate(E):
        out_of.setdefault(e[0], []).append(i)
    used = [False] * len(E)
    loops = []
    for s in range(len(E)):
        if used[s]:
            continue
        lp = []
        cur = s
        while cur is not None and not used[cur]:
            used[cur] = True
            lp.append(cur)
            a, b = E[cur][0], E[cur][1]
            if b == E[s][0]:
                break
            cands = [i for i in out_of.get(b, []) if not used[i]]
            if not cands:
                cur = None
                break
            if len(cands) == 1:
                cur = cands[0]
                continue
            pa, pb = verts[a], verts[b]
            back = math.atan2(pa[1] - pb[1], pa[0] - pb[0])

            def cw_angle(i):
                q = verts[E[i][1]]
                ang = math.atan2(q[1] - pb[1], q[0] - pb[0])
                return (back - ang) % (2 * math.pi) or 2 * math.pi

            cur = min(cands, key=cw_angle)
        # merge consecutive collinear edges with the same tag
        items = [[verts[E[i][0]], verts[E[i][1]], E[i][2]] for i in lp]
        merged = []
        for it in items:
            if merged and merged[-1][2] == it[2]:
                merged[-1][1] = it[1]
            else:
                merged.append(it)
        if len(merged) > 1 and merged[0][2] == merged[-1][2]:
            merged[0][0] = merged[-1][0]
            merged.pop()
        loops.append([(a, b, t) for a, b, t in merged])
    return loops


def evaluate(
    scene: Scene,
    points,
    normals,
    *,
    backprojection: bool = False,
    cull: bool = True,
    progress: Optional[Callable[[int, int], object]] = None,
    chunk_size: int = 2048,
) -> Evaluation:
    """Chunked convenience; ``progress(done, total)`` after each chunk; if it returns
    ``False``, raise :class:`Cancelled`."""
    ev = Evaluator(scene, cull=cull)
    X = np.asarray(points, dtype=np.float64)
    Nn = np.asarray(normals, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 3 or Nn.shape != X.shape:
        raise SceneError(f"points and normals must both be (N, 3) arrays; got {X.shape} and {Nn.shape}")
    grp = None
    if not backprojection and len(X):
        # one evaluation per distinct (point, normal) row over all chunks (progress counts them)
        grp, first = distinct_rows(X, Nn)
        X, Nn = X[first], Nn[first]
    total = len(X)
    chunk_size = max(1, int(chunk_size))
    Fs, Es, Bs = [], [], [] if backprojection else None
    done = 0
    for s in range(0, total, chunk_size):
        r = ev.evaluate(X[s : s + chunk_size], Nn[s : s + chunk_size], backprojection=backprojection)
        Fs.append(r.form_factor)
        Es.append(r.irradiance)
        if backprojection:
            Bs.extend(r.backprojections)
        done = min(total, s + chunk_size)
        if progress is not None and progress(done, total) is False:
            raise Cancelled(f"cancelled after {done} of {total} points")
    if not Fs:
        return Evaluation(np.zeros(0), np.zeros((0, 3)), [] if backprojection else None)
    if grp is not None:
        return Evaluation(np.concatenate(Fs)[grp], np.concatenate(Es)[grp], Bs)
    return Evaluation(np.concatenate(Fs), np.concatenate(Es), Bs)
