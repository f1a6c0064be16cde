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

A receiving face is one-sided like the evaluator's receivers: a piece is kept only where the
light feature ``y(s)`` it sees is strictly in front of the face's plane (the face normal's
side), i.e. above the receiver's horizon. Pieces on mesh edges lying in the plane (slice
segments with ``face = -1``) block but receive nothing.

The receiver of an output curve is the face of the piece hit; its points are on the
face's slice segment (so exactly on the face, not only on the plane).
"""

from __future__ import annotations

import time

import numpy as np

from .curves import Curve, CurveKind
from .scene import Scene, SceneError
from .slicing import FaceGrid, slice_scene
from .surfaces.d1 import coplanarity_tolerance
from .surfaces.wedges import Wedge

__all__ = ["cast_wedge", "cast_wedges"]

_EPS_S = 1e-12  # width below which an s-interval is empty


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _clip(p, q, halfplanes):
    """Parameter range [l0, l1] of segments p->q (N, 2) inside all half-planes g.x >= h;
    returns (l0, l1, ok)."""
    n = len(p)
    l0 = np.zeros(n)
    l1 = np.ones(n)
    d = q - p
    for g, h in halfplanes:
        a = p @ g - h  # value at l = 0
        b = d @ g  # slope
        # a + l b >= 0
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -a / b
        inc = b > 0
        dec = b < 0
        l0 = np.where(inc, np.maximum(l0, t), l0)
        l1 = np.where(dec, np.minimum(l1, t), l1)
        flat_out = (b == 0) & (a < 0)
        l1 = np.where(flat_out, -1.0, l1)
    return l0, l1, l1 > l0


def _s_of(x, A, B):
    ca = _cross(A, x)
    cb = _cross(x, B)
    den = ca + cb
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(den != 0, ca / den, np.nan)
    return s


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
    elementary interval are solved for and split it.
    """
    m = len(lo)
    if m == 0:
        return []
    br = np.unique(np.concatenate([lo, hi]))
    s0, s1 = br[:-1], br[1:]
    wide = s1 - s0 > _EPS_S
    s0, s1 = s0[wide], s1[wide]
    if not len(s0):
        return []
    mid = 0.5 * (s0 + s1)
    act = (lo[None, :] < mid[:, None]) & (hi[None, :] > mid[:, None])  # (K, m)
    uL = np.where(act, alpha[None, :] + beta[None, :] * s0[:, None], -np.inf)
    uR = np.where(act, alpha[None, :] + beta[None, :] * s1[:, None], -np.inf)
    uM = np.where(act, alpha[None, :] + beta[None, :] * mid[:, None], -np.inf)
    win = np.argmax(uM, axis=1)
    any_act = act.any(axis=1)
    rows = np.arange(len(s0))
    best = uM[rows, win]
    tolu = 1e-13 * np.where(np.isfinite(best), np.abs(best), 0.0)
    crossing = (np.any(uL > uL[rows, win][:, None] + tolu[:, None], axis=1)
                | np.any(uR > uR[rows, win][:, None] + tolu[:, None], axis=1))
    pieces = []
    for r in range(len(s0)):
        if not any_act[r]:
            continue
        if not crossing[r]:
            pieces.append((float(s0[r]), float(s1[r]), int(win[r])))
            continue
        js = np.flatnonzero(act[r])
        cuts = [s0[r], s1[r]]
        for x in range(len(js)):
            for y in range(x + 1, len(js)):
                a, b = js[x], js[y]
                db = beta[a] - beta[b]
                if db != 0:
                    sc = (alpha[b] - alpha[a]) / db
                    if s0[r] < sc < s1[r]:
                        cuts.append(sc)
        cuts = np.unique(cuts)
        for c0, c1 in zip(cuts[:-1], cuts[1:]):
            if c1 - c0 <= _EPS_S:
                continue
            cm = 0.5 * (c0 + c1)
            j = js[int(np.argmax(alpha[js] + beta[js] * cm))]
            pieces.append((float(c0), float(c1), int(j)))
    # merge consecutive pieces of the same function
    out = []
    for p in pieces:
        if out and out[-1][2] == p[2] and p[0] <= out[-1][1] + _EPS_S:
            out[-1] = (out[-1][0], p[1], p[2])
        else:
            out.append(p)
    return out


class _Caster:
    def __init__(self, scene: Scene, grid, tol):
        self.scene = scene
        self.grid = grid
        self.tol = tol
        self.nL = scene.light.normal
        self.dL = scene.light.offset
        self.normals = [m.face_normals() for m in scene.meshes]
        self.first_point = [m.vertices[m.face_indices[m.face_offsets[:-1]]] if m.face_count
                            else np.zeros((0, 3)) for m in scene.meshes]

    def cast(self, w: Wedge) -> list:
        scene, tol = self.scene, self.tol
        sl = slice_scene(scene, w.normal, w.offset, tol, self.grid)
        segs = sl.segments
        if not segs:
            return []
        O = w.pivot
        n = w.normal
        e1 = w.ref[0] - O
        e1 = e1 - (e1 @ n) * n
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        F = np.stack([e1, e2], axis=1)  # (3, 2)
        P3 = np.array([s.p for s in segs])
        Q3 = np.array([s.q for s in segs])
        mids = np.array([s.mesh for s in segs])
        fids = np.array([s.face for s in segs])
        p = (P3 - O) @ F
        q = (Q3 - O) @ F
        occ = np.array([scene.meshes[m].occluder for m in mids.tolist()])
        rec = np.array([scene.meshes[m].receiver for m in mids.tolist()]) & (fids >= 0)
        # The generator's own faces: drop their pieces touching the generator.
        A, B = (w.ref - O) @ F  # 2D reference points
        own = (mids == w.mesh) & np.isin(fids, w.faces)
        eev = w.kind == CurveKind.EEV
        if eev:
            E2 = (w.edge_points - O) @ F  # the occluder edge (its part) in plane coordinates
            own_e = (mids == w.edge_mesh) & np.isin(fids, w.edge_faces)
        else:
            own_e = np.zeros(len(p), dtype=bool)

        def dist_seg(x, S0, S1):
            dS = S1 - S0
            t = np.clip((x - S0) @ dS / (dS @ dS), 0.0, 1.0)
            return np.linalg.norm(x - (S0 + t[:, None] * dS), axis=1)

        if np.any(own) or np.any(own_e):
            if w.kind in (CurveKind.EV, CurveKind.EEV):
                near = (np.linalg.norm(p, axis=1) <= tol) | (np.linalg.norm(q, axis=1) <= tol)
            else:
                near = (dist_seg(p, A, B) <= tol) | (dist_seg(q, A, B) <= tol)
            drop = own & near
            if eev:
                drop |= own_e & (dist_seg(p, *E2) <= tol) & (dist_seg(q, *E2) <= tol)
            keep = ~drop
            P3, Q3, mids, fids, p, q, occ, rec = (x[keep] for x in (P3, Q3, mids, fids, p, q, occ, rec))
            if not len(p):
                return []
        K = _cross(A, B)
        sg = 1.0 if K > 0 else -1.0
        gA = sg * np.array([-A[1], A[0]])  # gA . x = sg cross(A, x)
        gB = sg * np.array([B[1], -B[0]])  # gB . x = sg cross(x, B)
        # Light-plane height in plane coordinates: h(x) = h0 + gh . x.
        h0 = float(O @ self.nL - self.dL)
        gh = F.T @ self.nL
        dAB = B - A
        foot = A - (A @ dAB) / (dAB @ dAB) * dAB  # foot of O on line AB
        fl = float(np.linalg.norm(foot))
        wdir = foot / fl
        if w.kind in (CurveKind.EV, CurveKind.EEV):
            tri = [(gA, 0.0), (gB, 0.0), (wdir, tol), (gh, tol - h0)]
            fwd = [(-gA, 0.0), (-gB, 0.0), (-wdir, tol)]

            def D(s):
                return -(A + s * dAB)
        else:
            tri = [(gA, 0.0), (gB, 0.0), (-wdir, tol - fl), (gh, tol - h0)]
            fwd = [(gA, 0.0), (gB, 0.0), (wdir, fl + tol)]

            def D(s):
                return A + s * dAB

        # Condition 1: rays blocked between generator and light.
        allowed = [(0.0, 1.0)]
        oi = np.flatnonzero(occ)
        if len(oi):
            l0, l1, ok = _clip(p[oi], q[oi], tri)
            if np.any(ok):
                d = q[oi] - p[oi]
                x0 = p[oi][ok] + l0[ok][:, None] * d[ok]
                x1 = p[oi][ok] + l1[ok][:, None] * d[ok]
                sa, sb = _s_of(x0, A, B), _s_of(x1, A, B)
                good = np.isfinite(sa) & np.isfinite(sb)
                lo = np.clip(np.minimum(sa, sb)[good], 0.0, 1.0)
                hi = np.clip(np.maximum(sa, sb)[good], 0.0, 1.0)
                blocked = _merge([(a, b) for a, b in zip(lo.tolist(), hi.tolist()) if b - a > _EPS_S])
                allowed = _complement(blocked)
        allowed = _intersect(allowed, [tuple(r) for r in w.s_ranges])
        if not allowed:
            return []

        # Condition 2: forward envelope.
        l0, l1, ok = _clip(p, q, fwd)
        fi = np.flatnonzero(ok & (occ | rec))
        if not len(fi):
            return []
        d = q[fi] - p[fi]
        x0 = p[fi] + l0[fi][:, None] * d
        x1 = p[fi] + l1[fi][:, None] * d
        sa, sb = _s_of(x0, A, B), _s_of(x1, A, B)
        mline = np.stack([-d[:, 1], d[:, 0]], axis=1)
        c = np.einsum("ij,ij->i", mline, p[fi])
        D0, D1 = D(0.0), D(1.0)
        lens = np.linalg.norm(d, axis=1)
        valid = np.isfinite(sa) & np.isfinite(sb) & (np.abs(c) > 1e-14 * lens * max(fl, 1e-300))
        slo = np.clip(np.minimum(sa, sb), 0.0, 1.0)
        shi = np.clip(np.maximum(sa, sb), 0.0, 1.0)
        valid &= shi - slo > _EPS_S
        with np.errstate(divide="ignore", invalid="ignore"):
            alpha = (mline @ D0) / c
            beta = (mline @ (D1 - D0)) / c
        fi, slo, shi, alpha, beta = fi[valid], slo[valid], shi[valid], alpha[valid], beta[valid]
        if not len(fi):
            return []
        is_occ = occ[fi]
        oj = np.flatnonzero(is_occ)
        env = upper_envelope(slo[oj], shi[oj], alpha[oj], beta[oj])
        env = [(a, b, int(oj[j])) for a, b, j in env]
        # gaps of the envelope (no occluder hit): j = -1
        full = []
        cur = 0.0
        for a, b, j in env:
            if a > cur + _EPS_S:
                full.append((cur, a, -1))
            full.append((a, b, j))
            cur = b
        if cur < 1.0 - _EPS_S:
            full.append((cur, 1.0, -1))

        curves = []
        kind = w.kind
        gens = w.generators
        if eev and w.beyond_edge:
            # The discontinuity lies beyond the edge: receivers nearer than it (u larger)
            # are excluded; u_E(s) = alpha_E + beta_E s on the edge's line.
            dE = E2[1] - E2[0]
            mE = np.array([-dE[1], dE[0]])
            cE = float(mE @ E2[0])
            alpha_E, beta_E = (mE @ D0) / cE, (mE @ (D1 - D0)) / cE
        for r in np.flatnonzero(rec[fi]).tolist():
            seg = fi[r]
            pieces = []
            for a, b, j in full:
                lo_, hi_ = max(a, slo[r]), min(b, shi[r])
                if hi_ - lo_ <= _EPS_S:
                    continue
                if j == r or j == -1:
                    pieces.append((lo_, hi_))
                    continue
                # visible where u_r(s) >= u_j(s): affine inequality
                da = alpha[r] - alpha[j]
                db = beta[r] - beta[j]
                v0 = da + db * lo_
                v1 = da + db * hi_
                if v0 >= 0 and v1 >= 0:
                    pieces.append((lo_, hi_))
                elif v0 >= 0 or v1 >= 0:
                    sc = -da / db
                    pieces.append((lo_, sc) if v0 >= 0 else (sc, hi_))
            pieces = _intersect(_merge(pieces), allowed)
            if pieces and eev and w.beyond_edge:
                # keep u_E(s) - u_r(s) > 0
                da, db = alpha_E - alpha[r], beta_E - beta[r]
                if abs(db) <= 1e-300:
                    beyond = [(0.0, 1.0)] if da > 0 else []
                else:
                    sc = -da / db
                    beyond = [(max(0.0, sc), 1.0)] if db > 0 else [(0.0, min(1.0, sc))]
                pieces = _intersect(pieces, beyond)
            if not pieces:
                continue
            # One-sided receiver: the light feature y(s) must be in front of the face.
            m, f = int(mids[seg]), int(fids[seg])
            nf = self.normals[m][f]
            if not np.any(nf):
                continue
            c0 = float(nf @ self.first_point[m][f])
            if kind in (CurveKind.EV, CurveKind.EEV):
                ya, yb = nf @ w.ref[0] - c0, nf @ w.ref[1] - c0
            else:
                ya = yb = nf @ w.pivot - c0
            front = _front_interval(ya, yb, tol)
            if front is None:
                continue
            pieces = _intersect(pieces, [front])
            dseg = q[seg] - p[seg]
            L2 = dseg @ dseg
            for a, b in pieces:
                pts = []
                for s in (a, b):
                    u = alpha[r] + beta[r] * s
                    x = D(s) / u
                    lam = (x - p[seg]) @ dseg / L2
                    pts.append(P3[seg] + lam * (Q3[seg] - P3[seg]))
                pts = np.array(pts)
                if np.linalg.norm(pts[1] - pts[0]) <= tol:
                    continue
                curves.append(Curve(kind, pts, (m, f), gens))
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
    if tol is None:
        tol = coplanarity_tolerance(scene)
    if grid is None:
        grid = FaceGrid(scene)
    return _Caster(scene, grid, tol).cast(wedge)


def cast_wedges(scene: Scene, wedges, *, grid: FaceGrid | None = None, tol: float | None = None,
                stats: dict | None = None, progress=None) -> list[Curve]:
    """Cast every wedge; ``stats`` (optional dict) receives ``wedges_cast``,
    ``wedges_with_curves``, ``curves`` and ``seconds``. ``progress(done, total)`` may return
    False to stop early (the curves found so far are returned)."""
    if not isinstance(scene, Scene):
        raise SceneError("cast_wedges needs a core.scene.Scene")
    if tol is None:
        tol = coplanarity_tolerance(scene)
    if grid is None:
        grid = FaceGrid(scene)
    t0 = time.perf_counter()
    caster = _Caster(scene, grid, tol)
    out: list[Curve] = []
    hit = 0
    wedges = list(wedges)
    for i, w in enumerate(wedges):
        c = caster.cast(w)
        if c:
            hit += 1
            out.extend(c)
        if progress is not None and progress(i + 1, len(wedges)) is False:
            break
    if stats is not None:
        stats["wedges_cast"] = len(wedges)
        stats["wedges_with_curves"] = hit
        stats["curves"] = len(out)
        stats["seconds"] = time.perf_counter() - t0
    return out
