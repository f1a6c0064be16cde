# SPDX-License-Identifier: GPL-3.0-or-later
"""Casting an EV/VE wedge: its visible part on the receivers (paper §3 for D2).

A D2 surface is cast like a D1 surface (§3.1): slice the scene by the wedge's plane
(:func:`core.slicing.slice_scene`) and solve a visibility problem in that plane. For a D2
surface the problem is one-dimensional (§5: "the casting step of D2 surfaces considers
visibility in one dimension"): every point of the wedge sees the light along exactly one
ray, through the generator.

The plane problem
-----------------
All rays of a wedge pass through a **pivot** ``O`` and are indexed by ``s in [0, 1]`` along
a **reference segment** ``A B``:

* EV: ``O = V``, ``A B`` = the light edge; ray ``s`` leaves ``V`` in direction
  ``D(s) = V - (A + s (B - A))`` (away from the light);
* VE: ``O = L``, ``A B`` = the occluder edge; ray ``s`` leaves ``L`` through
  ``A + s (B - A)`` and its receiving part lies beyond the edge.

Let ``T`` be the *light-side* triangle (``V a b`` for EV, ``L P Q`` for VE) and ``C`` the
*forward* region (the cone beyond the generator). A point ``x`` of ``C`` on ray ``s``
lies on the discontinuity exactly when

1. the part of ray ``s`` inside ``T`` (between generator and light) meets no occluder, and
2. the part of ray ``s`` between the generator and ``x`` meets no occluder.

In plane coordinates centred at ``O``, a blocking segment on a line not through ``O``
covers an interval of ``s`` (central projection from ``O`` onto ``A B``: for a point ``x``,
``s = cross(A, x) / (cross(A, x) + cross(x, B))``, valid on both sides of ``O``), and the
reciprocal distance along the ray, ``u = 1/t`` with ``x = t D(s)``, is an *affine* function
of ``s`` on it. Hence:

* condition 1 removes the union of the ``s``-intervals of the occluder pieces inside ``T``;
* condition 2 is the upper envelope of the affine functions ``u_j`` of the occluder pieces
  inside ``C`` (the nearest hit is the largest ``u``), computed exactly on the elementary
  intervals between segment endpoints (two pieces cross at most once: crossing points
  split an interval, found by solving the affine equations);
* a receiving piece is visible where it *is* the envelope (receivers that occlude) or lies
  in front of it (``u_r >= u_env``; receivers that do not occlude).

Both steps are exact up to rounding (only half-plane clipping, cross products and affine
comparisons). The generator's own faces touch the plane only at ``V`` or along ``PQ``
(silhouette condition): their pieces touching the generator are dropped, and hits within
``tol`` of the generator are excluded by the clipping regions, which stay ``tol`` away from
the generator (and from the light plane).

**Coincident pieces** (two faces in the same place, e.g. a box's bottom lying on the floor:
their ``u`` functions agree to rounding, relative ``_COINCIDENT``) are decided by a rule
rather than by rounding: a receiver piece coincident with an occluder piece is hidden by it
exactly where the ray meets that occluder's face from behind (the light feature ``y(s)`` is
not in front of its plane: the ray leaves the solid there, so the receiver lies under it),
and is visible where the ray meets it from the front.

Batching: :class:`_Batch` slices the scene by all wedge planes at once
(:func:`core.slicing.slice_planes`, skipping faces wholly outside the wedge's sector, the
cone ``gA . x >= 0, gB . x >= 0`` holding T and, for VE, C; for EV and EEV C is the opposite
cone) and computes the frames, clipping, ``s``-intervals and
affine ``u`` of every (wedge, segment) row with numpy; only the interval logic of each wedge
(``upper_envelope`` and the receivers' visible parts) runs per wedge, on Python floats.

A receiving face is one-sided like the evaluator's receivers: a piece is kept only where the
light feature ``y(s)`` it sees is strictly in front of the face's plane (the face normal's
side), i.e. above the receiver's horizon. Pieces on mesh edges lying in the plane (slice
segments with ``face = -1``) block but receive nothing.

The receiver of an output curve is the face of the piece hit; its points are on the
face's slice segment (so exactly on the face, not only on the plane).
"""

from __future__ import annotations

import bisect
import math
import time

import numpy as np

from .curves import Curve, CurveKind
from .scene import Scene, SceneError
from .slicing import FaceGrid, slice_planes
from .surfaces.d1 import coplanarity_tolerance
from .surfaces.wedges import Wedge

__all__ = ["cast_wedge", "cast_wedges"]

_EPS_S = 1e-12  # width below which an s-interval is empty
_COINCIDENT = 1e-12  # relative difference below which two pieces' u(s) are the same line


def _merge(intervals):
    """Union of (lo, hi) intervals, sorted and merged."""
    if not intervals:
        return []
    iv = sorted(intervals)
    out = [list(iv[0])]
    for lo, hi in iv[1:]:
        if lo <= out[-1][1] + _EPS_S:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return [tuple(x) for x in out]


def _complement(blocked):
    out = []
    cur = 0.0
    for lo, hi in blocked:
        if lo > cur + _EPS_S:
            out.append((cur, min(lo, 1.0)))
        cur = max(cur, hi)
    if cur < 1.0 - _EPS_S:
        out.append((cur, 1.0))
    return out


def _intersect(a, b):
    """Intersection of two sorted disjoint interval lists."""
    out = []
    i = j = 0
    while i < len(a) and j < len(b):
        lo = max(a[i][0], b[j][0])
        hi = min(a[i][1], b[j][1])
        if hi > lo + _EPS_S:
            out.append((lo, hi))
        if a[i][1] < b[j][1]:
            i += 1
        else:
            j += 1
    return out


def upper_envelope(lo, hi, alpha, beta):
    """Upper envelope of affine functions ``alpha_j + beta_j s`` on ``[lo_j, hi_j]``.

    Returns sorted pieces ``(s0, s1, j)`` covering the union of the intervals; ``j`` is the
    index of the largest function on the piece. Exact up to rounding: crossings inside an
    elementary interval are solved for and split it. Plain Python floats: the inputs of one
    wedge are a handful of segments, where numpy's per-call cost dominates.
    """
    lo, hi, alpha, beta = (list(map(float, x)) for x in (lo, hi, alpha, beta))
    m = len(lo)
    if m == 0:
        return []
    br = sorted(set(lo) | set(hi))
    pieces = []
    for s0, s1 in zip(br[:-1], br[1:]):
        if not s1 - s0 > _EPS_S:
            continue
        mid = 0.5 * (s0 + s1)
        js = [j for j in range(m) if lo[j] < mid < hi[j]]
        if not js:
            continue
        win, best = js[0], alpha[js[0]] + beta[js[0]] * mid
        for j in js[1:]:
            u = alpha[j] + beta[j] * mid
            if u > best:
                win, best = j, u
        tolu = 1e-13 * abs(best) if math.isfinite(best) else 0.0
        uLw = alpha[win] + beta[win] * s0 + tolu
        uRw = alpha[win] + beta[win] * s1 + tolu
        crossing = any(alpha[j] + beta[j] * s0 > uLw or alpha[j] + beta[j] * s1 > uRw for j in js)
        if not crossing:
            pieces.append((s0, s1, win))
            continue
        cuts = {s0, s1}
        for x in range(len(js)):
            for y in range(x + 1, len(js)):
                a, b = js[x], js[y]
                db = beta[a] - beta[b]
                if db != 0:
                    sc = (alpha[b] - alpha[a]) / db
                    if s0 < sc < s1:
                        cuts.add(sc)
        cuts = sorted(cuts)
        for c0, c1 in zip(cuts[:-1], cuts[1:]):
            if c1 - c0 <= _EPS_S:
                continue
            cm = 0.5 * (c0 + c1)
            j, bu = js[0], alpha[js[0]] + beta[js[0]] * cm
            for k in js[1:]:
                u = alpha[k] + beta[k] * cm
                if u > bu:
                    j, bu = k, u
            pieces.append((c0, c1, j))
    # merge consecutive pieces of the same function
    out = []
    for p in pieces:
        if out and out[-1][2] == p[2] and p[0] <= out[-1][1] + _EPS_S:
            out[-1] = (out[-1][0], p[1], p[2])
        else:
            out.append(p)
    return out


class _SceneData:
    """Per-scene constants of the receivers' one-sided test, by global face (grid order)."""

    def __init__(self, scene: Scene, grid: FaceGrid, tol: float):
        self.scene = scene
        self.grid = grid
        self.tol = tol
        self.nL = scene.light.normal
        self.dL = scene.light.offset
        M = len(scene.meshes)
        self.gstart = np.zeros(M + 1, dtype=np.int64)  # global face index of (mesh, 0)
        for mid, mesh in enumerate(scene.meshes):
            self.gstart[mid + 1] = self.gstart[mid] + mesh.face_count
        self.G = int(self.gstart[-1])
        self.occ_mesh = np.array([m.occluder for m in scene.meshes], dtype=bool)
        self.rec_mesh = np.array([m.receiver for m in scene.meshes], dtype=bool)
        normals = [m.face_normals() for m in scene.meshes]
        c0 = []
        for m, nf in zip(scene.meshes, normals):
            if m.face_count:
                fp = m.vertices[m.face_indices[m.face_offsets[:-1]]]
                c0.append(np.einsum("ij,ij->i", nf, fp))
        self.normals = np.concatenate(normals) if self.G else np.zeros((0, 3))
        self.c0 = np.concatenate(c0) if c0 else np.zeros(0)
        self.has_normal = np.any(self.normals != 0, axis=1)


def _dist_seg(x, S0, S1):
    """Row-wise distance from points x to segments S0 S1 (all (N, 2))."""
    dS = S1 - S0
    t = np.clip(np.einsum("ij,ij->i", x - S0, dS) / np.einsum("ij,ij->i", dS, dS), 0.0, 1.0)
    return np.linalg.norm(x - (S0 + t[:, None] * dS), axis=1)


def _rowdot(a, b):
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]


def _clip_rows(p, q, G, H):
    """Parameter range [l0, l1] of segments p->q (N, 2) inside the half-planes
    ``G[:, k] . x >= H[:, k]`` (per row: G (N, k, 2), H (N, k)); returns (l0, l1, ok)."""
    n = len(p)
    l0 = np.zeros(n)
    l1 = np.ones(n)
    d = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(G.shape[1]):
            g = G[:, k]
            a = _rowdot(p, g) - H[:, k]  # value at l = 0
            b = _rowdot(d, g)  # slope; a + l b >= 0
            t = -a / b
            l0 = np.where(b > 0, np.maximum(l0, t), l0)
            l1 = np.where(b < 0, np.minimum(l1, t), l1)
            l1 = np.where((b == 0) & (a < 0), -1.0, l1)
    return l0, l1, l1 > l0


def _s_rows(x, A, B):
    """Central projection parameter s of points x on A B (row-wise; nan where undefined)."""
    ca = A[:, 0] * x[:, 1] - A[:, 1] * x[:, 0]
    cb = x[:, 0] * B[:, 1] - x[:, 1] * B[:, 0]
    den = ca + cb
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den != 0, ca / den, np.nan)


class _Batch:
    """The plane problems of a list of wedges, set up together (module docstring).

    Everything up to the per-wedge interval logic is computed with numpy over all
    (wedge, slice segment) rows at once; :meth:`curves` then solves each wedge's 1D
    visibility problem on plain Python floats."""

    def __init__(self, data: _SceneData, wedges: list):
        self.data = data
        self.wedges = wedges
        tol = data.tol
        W = len(wedges)
        kind = np.array([int(w.kind) for w in wedges])
        self.is_ve = kind == int(CurveKind.VE)
        self.is_eev = kind == int(CurveKind.EEV)
        O = np.array([w.pivot for w in wedges]).reshape(W, 3)
        n = np.array([w.normal for w in wedges]).reshape(W, 3)
        ref = np.array([w.ref for w in wedges]).reshape(W, 2, 3)
        off = np.array([w.offset for w in wedges], dtype=np.float64)
        # Plane frames.
        e1 = ref[:, 0] - O
        e1 = e1 - np.einsum("ij,ij->i", e1, n)[:, None] * n
        e1 /= np.linalg.norm(e1, axis=1)[:, None]
        e2 = np.cross(n, e1)
        Fr = np.stack([e1, e2], axis=2)  # (W, 3, 2)
        A = np.einsum("wj,wjk->wk", ref[:, 0] - O, Fr)
        B = np.einsum("wj,wjk->wk", ref[:, 1] - O, Fr)
        K = A[:, 0] * B[:, 1] - A[:, 1] * B[:, 0]
        sgn = np.where(K > 0, 1.0, -1.0)
        gA = sgn[:, None] * np.stack([-A[:, 1], A[:, 0]], axis=1)
        gB = sgn[:, None] * np.stack([B[:, 1], -B[:, 0]], axis=1)
        # Only the fan's sector matters (T and C lie in gA.x >= 0, gB.x >= 0, or for EV and
        # EEV C in the opposite cone): faces wholly outside it by a margin are not sliced.
        sector = (O, e1 * gA[:, :1] + e2 * gA[:, 1:], e1 * gB[:, :1] + e2 * gB[:, 1:], ~self.is_ve,
                  1e-9 * data.scene.scale * np.maximum(np.linalg.norm(A, axis=1), np.linalg.norm(B, axis=1)))
        sl = slice_planes(data.grid, n, off, tol, sector=sector)
        self.count = np.bincount(sl.plane, minlength=W)
        if not len(sl.plane):
            self.rows = None
            return
        sw = sl.plane
        rel_p = sl.p - O[sw]
        rel_q = sl.q - O[sw]
        p = np.einsum("ij,ijk->ik", rel_p, Fr[sw])
        q = np.einsum("ij,ijk->ik", rel_q, Fr[sw])
        mids, fids = sl.mesh, sl.face
        occ = data.occ_mesh[mids]
        rec = data.rec_mesh[mids] & (fids >= 0)
        gface = np.where(fids >= 0, data.gstart[mids] + fids, -1)
        # The generator's own faces: drop their pieces touching the generator.
        G1 = max(data.G, 1)
        own_keys = np.array([i * G1 + data.gstart[w.mesh] + f for i, w in enumerate(wedges) for f in w.faces],
                            dtype=np.int64)
        key = np.where(gface >= 0, sw * G1 + gface, -1)
        own = np.isin(key, own_keys) & (gface >= 0)
        drop = np.zeros(len(sw), dtype=bool)
        if np.any(own):
            ve = self.is_ve[sw]
            near_v = (np.linalg.norm(p, axis=1) <= tol) | (np.linalg.norm(q, axis=1) <= tol)
            Ar, Br = A[sw], B[sw]
            near_e = np.zeros(len(sw), dtype=bool)
            if np.any(ve & own):
                r = np.flatnonzero(ve & own)
                near_e[r] = (_dist_seg(p[r], Ar[r], Br[r]) <= tol) | (_dist_seg(q[r], Ar[r], Br[r]) <= tol)
            drop = own & np.where(ve, near_e, near_v)
        E2 = np.zeros((W, 2, 2))
        if np.any(self.is_eev):
            ie = np.flatnonzero(self.is_eev)
            for i in ie.tolist():
                E2[i] = (wedges[i].edge_points - O[i]) @ Fr[i]
            own_e_keys = np.array([i * G1 + data.gstart[wedges[i].edge_mesh] + f for i in ie.tolist()
                                   for f in wedges[i].edge_faces], dtype=np.int64)
            own_e = np.isin(key, own_e_keys) & (gface >= 0)
            if np.any(own_e):
                r = np.flatnonzero(own_e)
                E0, E1 = E2[sw[r], 0], E2[sw[r], 1]
                drop[r] |= (_dist_seg(p[r], E0, E1) <= tol) & (_dist_seg(q[r], E0, E1) <= tol)
        keep = ~drop
        sw, p, q, mids, fids, gface, occ, rec = (x[keep] for x in (sw, p, q, mids, fids, gface, occ, rec))
        P3, Q3 = sl.p[keep], sl.q[keep]
        self.count = np.bincount(sw, minlength=W)
        # Half-planes of the light-side triangle T and of the forward cone C, per wedge.
        h0 = O @ data.nL - data.dL
        gh = np.einsum("wjk,j->wk", Fr, data.nL)
        dAB = B - A
        foot = A - (np.einsum("ij,ij->i", A, dAB) / np.einsum("ij,ij->i", dAB, dAB))[:, None] * dAB
        fl = np.linalg.norm(foot, axis=1)
        wdir = foot / fl[:, None]
        ve = self.is_ve[:, None]
        z = np.zeros(W)
        Gt = np.stack([gA, gB, np.where(ve, -wdir, wdir), gh], axis=1)
        Ht = np.stack([z, z, np.where(self.is_ve, tol - fl, tol), tol - h0], axis=1)
        Gf = np.stack([np.where(ve, gA, -gA), np.where(ve, gB, -gB), np.where(ve, wdir, -wdir)], axis=1)
        Hf = np.stack([z, z, np.where(self.is_ve, fl + tol, tol)], axis=1)
        sigma = np.where(self.is_ve, 1.0, -1.0)  # D(s) = sigma (A + s dAB)
        D0 = sigma[:, None] * A
        D1 = sigma[:, None] * (A + 1.0 * dAB)
        self.A, self.dAB, self.sigma, self.E2, self.fl = A, dAB, sigma, E2, fl
        self.D0, self.D1 = D0, D1
        Ar, Br = A[sw], B[sw]

        # Condition 1: occluder pieces inside T block their s-interval.
        oi = np.flatnonzero(occ)
        bw, blo, bhi = np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
        if len(oi):
            l0, l1, ok = _clip_rows(p[oi], q[oi], Gt[sw[oi]], Ht[sw[oi]])
            r = oi[ok]
            if len(r):
                d = q[r] - p[r]
                x0 = p[r] + l0[ok][:, None] * d
                x1 = p[r] + l1[ok][:, None] * d
                sa, sb = _s_rows(x0, Ar[r], Br[r]), _s_rows(x1, Ar[r], Br[r])
                good = np.isfinite(sa) & np.isfinite(sb)
                lo = np.clip(np.minimum(sa, sb)[good], 0.0, 1.0)
                hi = np.clip(np.maximum(sa, sb)[good], 0.0, 1.0)
                wide = hi - lo > _EPS_S
                bw, blo, bhi = sw[r][good][wide], lo[wide], hi[wide]
        self.blocked = (bw, blo, bhi)

        # Condition 2: pieces inside C, their s-intervals and affine u = alpha + beta s.
        l0, l1, ok = _clip_rows(p, q, Gf[sw], Hf[sw])
        fi = np.flatnonzero(ok & (occ | rec))
        d = q[fi] - p[fi]
        x0 = p[fi] + l0[fi][:, None] * d
        x1 = p[fi] + l1[fi][:, None] * d
        sa, sb = _s_rows(x0, Ar[fi], Br[fi]), _s_rows(x1, Ar[fi], Br[fi])
        mline = np.stack([-d[:, 1], d[:, 0]], axis=1)
        c = np.einsum("ij,ij->i", mline, p[fi])
        wf = sw[fi]
        lens = np.linalg.norm(d, axis=1)
        valid = np.isfinite(sa) & np.isfinite(sb) & (np.abs(c) > 1e-14 * lens * np.maximum(fl[wf], 1e-300))
        slo = np.clip(np.minimum(sa, sb), 0.0, 1.0)
        shi = np.clip(np.maximum(sa, sb), 0.0, 1.0)
        valid &= shi - slo > _EPS_S
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            alpha = _rowdot(mline, D0[wf]) / c
            beta = _rowdot(mline, D1[wf] - D0[wf]) / c
        v = fi[valid]
        self.rows = v
        # One-sided receivers: the light feature's height above the face plane at s = 0, 1.
        gv = np.maximum(gface[v], 0)
        nf = data.normals[gv]
        c0 = data.c0[gv]
        wv = sw[v]
        ref0 = np.where(self.is_ve[wv][:, None], O[wv], ref[wv, 0])
        ref1 = np.where(self.is_ve[wv][:, None], O[wv], ref[wv, 1])
        self.ya = np.einsum("ij,ij->i", nf, ref0) - c0
        self.yb = np.einsum("ij,ij->i", nf, ref1) - c0
        self.has_normal = data.has_normal[gv]
        self.sw = wv
        self.is_occ = occ[v]
        self.is_rec = rec[v]
        self.slo, self.shi = slo[valid], shi[valid]
        self.alpha, self.beta = alpha[valid], beta[valid]
        self.p, self.q, self.P3, self.Q3 = p[v], q[v], P3[v], Q3[v]
        self.mesh, self.face = mids[v], fids[v]

    def curves(self, progress=None, start: int = 0, total: int = 0):
        """Per wedge (in order): its curves. ``progress(done, total)`` after each wedge; a
        False return stops early (returns None for the rest)."""
        W = len(self.wedges)
        out = [[] for _ in range(W)]
        if self.rows is None:
            for i in range(W):
                if progress is not None and progress(start + i + 1, total) is False:
                    return out, False
            return out, True
        tol = self.data.tol
        bw, blo, bhi = self.blocked
        bsplit = np.searchsorted(bw, np.arange(W + 1))
        blo, bhi = blo.tolist(), bhi.tolist()
        split = np.searchsorted(self.sw, np.arange(W + 1))
        cols = (self.is_occ.tolist(), self.is_rec.tolist(), self.slo.tolist(), self.shi.tolist(),
                self.alpha.tolist(), self.beta.tolist(), self.ya.tolist(), self.yb.tolist(),
                self.has_normal.tolist())
        for i, w in enumerate(self.wedges):
            a, b = int(split[i]), int(split[i + 1])
            if self.count[i] and b > a and any(cols[1][a:b]):
                blocked = _merge(list(zip(blo[bsplit[i]:bsplit[i + 1]], bhi[bsplit[i]:bsplit[i + 1]])))
                allowed = _intersect(_complement(blocked), [tuple(r) for r in w.s_ranges])
                if allowed:
                    out[i] = self._solve(i, w, a, b, cols, allowed, tol)
            if progress is not None and progress(start + i + 1, total) is False:
                return out, False
        return out, True

    def _solve(self, i, w, a, b, cols, allowed, tol):
        is_occ, is_rec, slo, shi, alpha, beta, ya, yb, hn = (c[a:b] for c in cols)
        oj = [j for j in range(b - a) if is_occ[j]]
        env = upper_envelope([slo[j] for j in oj], [shi[j] for j in oj],
                             [alpha[j] for j in oj], [beta[j] for j in oj])
        full = []  # the envelope with its gaps (no occluder hit: j = -1)
        cur = 0.0
        for s0, s1, j in env:
            if s0 > cur + _EPS_S:
                full.append((cur, s0, -1))
            full.append((s0, s1, oj[j]))
            cur = s1
        if cur < 1.0 - _EPS_S:
            full.append((cur, 1.0, -1))
        ends = [p[1] for p in full]
        eev_beyond = bool(self.is_eev[i]) and w.beyond_edge
        if eev_beyond:
            # The discontinuity lies beyond the edge: receivers nearer than it (u larger)
            # are excluded; u_E(s) = alpha_E + beta_E s on the edge's line.
            E2 = self.E2[i]
            dE = E2[1] - E2[0]
            mE = np.array([-dE[1], dE[0]])
            cE = float(mE @ E2[0])
            alpha_E = float(mE @ self.D0[i]) / cE
            beta_E = float(mE @ (self.D1[i] - self.D0[i])) / cE
        kind, gens = w.kind, w.generators
        eps = _COINCIDENT
        Ax, Ay = float(self.A[i, 0]), float(self.A[i, 1])
        dx, dy = float(self.dAB[i, 0]), float(self.dAB[i, 1])
        sig = float(self.sigma[i])
        curves = []
        for r in range(b - a):
            if not is_rec[r]:
                continue
            lo_r, hi_r, al_r, be_r = slo[r], shi[r], alpha[r], beta[r]
            pieces = []
            for i in range(bisect.bisect_right(ends, lo_r), len(full)):
                s0, s1, j = full[i]
                if s0 >= hi_r:
                    break  # the pieces are sorted: none further overlaps [lo_r, hi_r]
                lo_ = s0 if s0 > lo_r else lo_r
                hi_ = s1 if s1 < hi_r else hi_r
                if hi_ - lo_ <= _EPS_S:
                    continue
                if j == -1:
                    pieces.append((lo_, hi_))
                    continue
                da = al_r - alpha[j]
                db = be_r - beta[j]
                if j == r or (abs(da) <= eps * abs(al_r) and abs(db) <= eps * (abs(al_r) + abs(be_r))):
                    # r is (at) the envelope. Coincident occluder pieces (module docstring)
                    # hide it iff the ray leaves their face through its back.
                    hide = []
                    for k in oj:
                        if k == r or not hn[k]:
                            continue
                        lk, hk = max(lo_, slo[k]), min(hi_, shi[k])
                        if (hk - lk > _EPS_S and abs(al_r - alpha[k]) <= eps * abs(al_r)
                                and abs(be_r - beta[k]) <= eps * (abs(al_r) + abs(be_r))):
                            sm = 0.5 * (lk + hk)
                            if ya[k] + sm * (yb[k] - ya[k]) <= 0:
                                hide.append((lk, hk))
                    if hide:
                        pieces.extend(_intersect([(lo_, hi_)], _complement(_merge(hide))))
                    else:
                        pieces.append((lo_, hi_))
                    continue
                # visible where u_r(s) >= u_j(s): affine inequality
                v0 = da + db * lo_
                v1 = da + db * hi_
                if v0 >= 0 and v1 >= 0:
                    pieces.append((lo_, hi_))
                elif v0 >= 0 or v1 >= 0:
                    sc = -da / db
                    pieces.append((lo_, sc) if v0 >= 0 else (sc, hi_))
            pieces = _intersect(_merge(pieces), allowed)
            if pieces and eev_beyond:
                # keep u_E(s) - u_r(s) > 0
                da, db = alpha_E - al_r, beta_E - be_r
                if abs(db) <= 1e-300:
                    beyond = [(0.0, 1.0)] if da > 0 else []
                else:
                    sc = -da / db
                    beyond = [(max(0.0, sc), 1.0)] if db > 0 else [(0.0, min(1.0, sc))]
                pieces = _intersect(pieces, beyond)
            if not pieces:
                continue
            k = a + r
            # One-sided receiver: the light feature y(s) must be in front of the face.
            if not hn[r]:
                continue
            front = _front_interval(ya[r], yb[r], tol)
            if front is None:
                continue
            pieces = _intersect(pieces, [front])
            px, py = float(self.p[k, 0]), float(self.p[k, 1])
            ex, ey = float(self.q[k, 0]) - px, float(self.q[k, 1]) - py
            L2 = ex * ex + ey * ey
            P3, Q3 = self.P3[k], self.Q3[k]
            dP = Q3 - P3
            recv = (int(self.mesh[k]), int(self.face[k]))
            for s0, s1 in pieces:
                lam = []
                for s in (s0, s1):
                    u = al_r + be_r * s
                    x = sig * (Ax + s * dx) / u
                    y = sig * (Ay + s * dy) / u
                    lam.append(((x - px) * ex + (y - py) * ey) / L2)
                pts = np.array([P3 + lam[0] * dP, P3 + lam[1] * dP])
                if np.linalg.norm(pts[1] - pts[0]) <= tol:
                    continue
                curves.append(Curve(kind, pts, recv, gens))
        return curves


def _front_interval(ya, yb, tol):
    """The s-interval where ya + s (yb - ya) > tol, or None."""
    if ya > tol and yb > tol:
        return (0.0, 1.0)
    if ya <= tol and yb <= tol:
        return None
    sc = (tol - ya) / (yb - ya)
    return (sc, 1.0) if yb > tol else (0.0, sc)


def cast_wedge(scene: Scene, wedge: Wedge, *, grid: FaceGrid | None = None,
               tol: float | None = None) -> list[Curve]:
    """The visible part of one wedge on the receivers (module docstring)."""
    return cast_wedges(scene, [wedge], grid=grid, tol=tol)


_CHUNK = 4096  # wedges set up together (bounds the memory of the batched arrays)


def cast_wedges(scene: Scene, wedges, *, grid: FaceGrid | None = None, tol: float | None = None,
                stats: dict | None = None, progress=None) -> list[Curve]:
    """Cast every wedge; ``stats`` (optional dict) receives ``wedges_cast``,
    ``wedges_with_curves``, ``curves`` and ``seconds``. ``progress(done, total)`` may return
    False to stop early (the curves found so far are returned).

    The wedges are set up in batches (:class:`_Batch`: slicing and the plane geometry
    vectorised over all wedges of the batch); only the 1D visibility step runs per wedge."""
    if not isinstance(scene, Scene):
        raise SceneError("cast_wedges needs a core.scene.Scene")
    if tol is None:
        tol = coplanarity_tolerance(scene)
    if grid is None:
        grid = FaceGrid(scene)
    t0 = time.perf_counter()
    wedges = list(wedges)
    data = _SceneData(scene, grid, tol)
    out: list[Curve] = []
    hit = 0
    for c0 in range(0, len(wedges), _CHUNK):
        per, go_on = _Batch(data, wedges[c0:c0 + _CHUNK]).curves(progress, c0, len(wedges))
        for c in per:
            if c:
                hit += 1
                out.extend(c)
        if not go_on:
            break
    if stats is not None:
        stats["wedges_cast"] = len(wedges)
        stats["wedges_with_curves"] = hit
        stats["curves"] = len(out)
        stats["seconds"] = time.perf_counter() - t0
    return out
