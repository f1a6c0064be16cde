# SPDX-License-Identifier: GPL-3.0-or-later
"""EEE polylines pinned to their exact crossings with the other curves of a face.

An EEE curve is a conic arc (``eee.py``) that the mesh carries as a polyline within
``tol / 2`` of the exact curve (``tol``: the coplanarity tolerance). Where another curve
crosses it (an EV/VE/EEV line, a D1 trace, a contact curve, another EEE arc), the
arrangement puts a vertex at the crossing of the two polylines, which can lie up to that
deviation off the exact conic: on the wrong side of the event, so that the vertex's exact
irradiance (the evaluator, and Cycles) differs from the limit of either cell's
backprojection there by ~1e-8 of the peak (paper §2.2: a vertex of the mesh is where
discontinuity curves meet; its backprojection is the degenerate one of both events).

Here every such crossing is moved onto the exact conic: a knot is inserted into the EEE
polyline at the point where the other curve's segment meets the conic (a root, by
bisection, of the EEE condition along that segment), or for two EEE arcs at the common
root of both conditions (Newton's method in the face's plane from the chords' crossing).
The other curve's segment passes through the new knot exactly (a straight curve) or gets
it as a knot too (an EEE arc), so both curves meet at a point of both exact curves.
Planar families (two generator lines meet: crossing coplanar edges) are straight and
exact already; they are left alone.

EEE condition: with the generator lines ``(P_j, D_j)``, the planes through ``x`` and lines
1 and 2 have normals ``n_j = D_j x (P_j - x)``; their common line through ``x`` has
direction ``t = n_1 x n_2`` and meets line 0 iff ``f(x) = (P_0 - x) . (t x D_0) = 0`` (the
ruled quadric of the lines meeting all three; a polynomial in ``x``, continuous, so a sign
change brackets a root). The search stays within a window around the polylines' crossing
(the deviation bound over the sine of the crossing angle), where only this branch of the
conic is.
"""

from __future__ import annotations

import numpy as np

from ..curves import Curve, CurveKind
from ..vectors import cross

__all__ = ["pin_crossings", "eee_condition", "condition_rows", "generator_lines"]

_BISECT = 80


def generator_lines(scene, gens):
    """(P, D): the three generator lines of an EEE curve (light edge first when there is one)."""
    P, D = [], []
    lv = scene.light.vertices
    for g in gens:
        if g[0] == "light-edge":
            a, b = lv[int(g[1])], lv[(int(g[1]) + 1) % len(lv)]
        elif g[0] == "edge":
            V = scene.meshes[int(g[1])].vertices
            a, b = V[int(g[2])], V[int(g[3])]
        else:
            return None
        P.append(np.asarray(a, dtype=np.float64))
        D.append(np.asarray(b, dtype=np.float64) - np.asarray(a, dtype=np.float64))
    return np.array(P), np.array(D)


def _curved(lines, tol):
    """``lines``, or ``None`` for a planar family (two of the lines meet: crossing coplanar
    edges, a virtual vertex): its curve is straight, the polyline exact, nothing to pin."""
    if lines is None:
        return None
    P, D = lines
    for i, j in ((0, 1), (0, 2), (1, 2)):
        m = np.cross(D[i], D[j])
        lm = float(np.linalg.norm(m))
        if lm <= 1e-12 * float(np.linalg.norm(D[i]) * np.linalg.norm(D[j])) or abs(float((P[j] - P[i]) @ m)) <= tol * lm:
            return None
    return lines


def eee_condition(lines, x):
    """``f(x)`` of the module docstring for points ``x`` (..., 3)."""
    P, D = lines
    x = np.asarray(x, dtype=np.float64)
    return condition_rows(np.asarray(P)[None], np.asarray(D)[None], x.reshape(1, -1, 3)).reshape(x.shape[:-1])


def condition_rows(P, D, x):
    """``f`` for rows of lines ``P, D`` (J, 3, 3) at points ``x`` (J, ..., 3)."""
    sh = (P.shape[0],) + (1,) * (x.ndim - 2) + (3,)
    p0, p1, p2 = (P[:, k].reshape(sh) for k in range(3))
    d0, d1, d2 = (D[:, k].reshape(sh) for k in range(3))
    n1 = cross(d1, p1 - x)
    n2 = cross(d2, p2 - x)
    return np.einsum("...j,...j->...", p0 - x, cross(cross(n1, n2), d0))


def _roots_on_segments(P, D, A, B, s0, w):
    """Per row, the root of ``f(A + s (B - A))`` nearest ``s0`` within ``s0 +- w`` (clipped to
    [0, 1]): the sign change nearest ``s0`` on a grid of 33, then bisection (all rows at
    once). (J,) parameters, nan where there is none."""
    J = len(A)
    lo, hi = np.maximum(0.0, s0 - w), np.minimum(1.0, s0 + w)
    K = 33
    S = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, K)[None, :]
    U = B - A
    F = condition_rows(P, D, A[:, None, :] + S[..., None] * U[:, None, :])
    sg = np.sign(F)
    change = sg[:, :-1] * sg[:, 1:] <= 0
    mids = 0.5 * (S[:, :-1] + S[:, 1:])
    dist = np.where(change, np.abs(mids - s0[:, None]), np.inf)
    k = np.argmin(dist, axis=1)
    ok = np.isfinite(dist[np.arange(J), k]) & (hi > lo)
    r = np.arange(J)
    s_lo, s_hi = S[r, k], S[r, k + 1]
    f_lo, f_hi = F[r, k], F[r, k + 1]
    exact_lo, exact_hi = f_lo == 0, f_hi == 0
    for _ in range(_BISECT):
        m = 0.5 * (s_lo + s_hi)
        fm = condition_rows(P, D, (A + m[:, None] * U)[:, None, :])[:, 0]
        same = (fm > 0) == (f_lo > 0)
        s_lo = np.where(same, m, s_lo)
        f_lo = np.where(same, fm, f_lo)
        s_hi = np.where(same, s_hi, m)
    out = 0.5 * (s_lo + s_hi)
    out = np.where(exact_lo, S[r, k], np.where(exact_hi, S[r, k + 1], out))
    return np.where(ok, out, np.nan)


def _common_root(l1, l2, x0, e1, e2, w):
    """Newton's method for ``f1 = f2 = 0`` in the plane spanned by ``e1, e2`` through ``x0``;
    ``None`` unless it converges within ``w`` of ``x0``."""
    x = np.array(x0, dtype=np.float64)
    h = 1e-3 * w
    for _ in range(30):
        F = np.array([eee_condition(l1, x), eee_condition(l2, x)])
        J = np.empty((2, 2))
        for k, e in enumerate((e1, e2)):
            J[0, k] = (eee_condition(l1, x + h * e) - eee_condition(l1, x - h * e)) / (2 * h)
            J[1, k] = (eee_condition(l2, x + h * e) - eee_condition(l2, x - h * e)) / (2 * h)
        try:
            step = np.linalg.solve(J, -F)
        except np.linalg.LinAlgError:
            return None
        x = x + step[0] * e1 + step[1] * e2
        if np.linalg.norm(x - x0) > w:
            return None
        if np.hypot(*step) <= 1e-15 * max(1.0, float(np.max(np.abs(x)))):
            break
    return x


def _crossings(A0, A1, B0, B1, e1, e2):
    """Proper crossings of chords ``A0 A1`` (m) with segments ``B0 B1`` (k) in the plane
    spanned by ``e1, e2``: arrays (i, j, t along A, s along B, sine of the angle)."""
    a0 = np.stack([A0 @ e1, A0 @ e2], axis=1)
    da = np.stack([(A1 - A0) @ e1, (A1 - A0) @ e2], axis=1)
    b0 = np.stack([B0 @ e1, B0 @ e2], axis=1)
    db = np.stack([(B1 - B0) @ e1, (B1 - B0) @ e2], axis=1)
    den = da[:, None, 0] * db[None, :, 1] - da[:, None, 1] * db[None, :, 0]
    w = b0[None, :, :] - a0[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * db[None, :, 1] - w[..., 1] * db[None, :, 0]) / den
        s = (w[..., 0] * da[:, None, 1] - w[..., 1] * da[:, None, 0]) / den
        la = np.linalg.norm(da, axis=1)[:, None]
        lb = np.linalg.norm(db, axis=1)[None, :]
        sin = np.abs(den) / (la * lb)
    ok = np.isfinite(t) & np.isfinite(s) & (t >= 0) & (t <= 1) & (s >= 0) & (s <= 1) & (sin > 1e-6)
    i, j = np.nonzero(ok)
    return i, j, t[i, j], s[i, j], sin[i, j]


def pin_crossings(curves: list, scene, tol: float, eps: float, stats: dict | None = None) -> list:
    """``curves`` with every EEE polyline pinned to its exact crossings with the other curves
    on its face (module docstring). ``tol``: the polylines' deviation bound's scale (the
    coplanarity tolerance); ``eps``: the arrangement's snap distance (a crossing that close
    to an existing knot or to the other curve's end is left alone)."""
    st = stats if stats is not None else {}
    by_face: dict = {}
    for i, c in enumerate(curves):
        by_face.setdefault(c.receiver, []).append(i)
    new_pts = {i: None for i, c in enumerate(curves) if c.kind == CurveKind.EEE}
    if not new_pts:
        return curves
    inserts: dict = {i: [] for i in new_pts}  # curve -> [(chord, t, point)]
    lines = {i: _curved(generator_lines(scene, curves[i].generators), tol) for i in new_pts}
    n_pinned = n_missed = 0
    normals: dict = {}  # mesh -> its face normals
    jobs = []  # (EEE curve, chord, other segment's ends, s at the chords' crossing, window)
    for rec, idx in by_face.items():
        eees = [i for i in idx if i in new_pts and lines[i] is not None]
        if not eees:
            continue
        segs = [(i, k) for i in idx for k in range(len(curves[i].points) - 1)]
        SA = np.array([curves[i].points[k] for i, k in segs])
        SB = np.array([curves[i].points[k + 1] for i, k in segs])
        owner = np.array([i for i, _k in segs])
        if rec[0] not in normals:
            normals[rec[0]] = scene.meshes[rec[0]].face_normals()
        nrm = np.asarray(normals[rec[0]][rec[1]], dtype=np.float64)
        nrm = nrm / max(float(np.linalg.norm(nrm)), 1e-300)
        e1 = np.cross(nrm, [1.0, 0.0, 0.0] if abs(nrm[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(nrm, e1)
        lo_all, hi_all = np.minimum(SA, SB), np.maximum(SA, SB)
        for i in eees:
            P = curves[i].points
            lo, hi = P.min(axis=0) - eps, P.max(axis=0) + eps
            cand = np.flatnonzero((owner != i) & np.all(hi_all >= lo, axis=1) & np.all(lo_all <= hi, axis=1))
            if not len(cand):
                continue
            ci, cj, t, s, sin = _crossings(P[:-1], P[1:], SA[cand], SB[cand], e1, e2)
            for a, b, ta, sb, sn in zip(ci, cj, t, s, sin):
                k = int(cand[b])
                j_owner = int(owner[k])
                other = curves[j_owner]
                x0 = P[a] + ta * (P[a + 1] - P[a])
                if min(np.linalg.norm(x0 - P[a]), np.linalg.norm(x0 - P[a + 1])) <= eps:
                    continue  # at a knot: exact already (or an end snapped onto the other curve)
                w_len = 2.0 * tol / max(float(sn), 0.05)
                if other.kind == CurveKind.EEE and lines.get(j_owner) is not None:
                    if j_owner < i:
                        continue  # each pair once
                    z = _common_root(lines[i], lines[j_owner], x0, e1, e2, w_len)
                    if z is None:
                        n_missed += 1
                        continue
                    # z's parameter on the other polyline's chord
                    qa, qb = SA[k], SB[k]
                    u = qb - qa
                    inserts[j_owner].append((segs[k][1], float((z - qa) @ u / (u @ u)), z))
                else:
                    qa, qb = SA[k], SB[k]
                    L = float(np.linalg.norm(qb - qa))
                    if L > 0:
                        jobs.append((i, int(a), qa, qb, float(sb), w_len / L))
                    continue
                u = P[a + 1] - P[a]
                inserts[i].append((int(a), float((z - P[a]) @ u / (u @ u)), z))
                n_pinned += 1
    if jobs:
        Pj = np.array([lines[i][0] for i, *_ in jobs])
        Dj = np.array([lines[i][1] for i, *_ in jobs])
        A = np.array([j[2] for j in jobs])
        B = np.array([j[3] for j in jobs])
        sr = _roots_on_segments(Pj, Dj, A, B, np.array([j[4] for j in jobs]), np.array([j[5] for j in jobs]))
        for (i, a, qa, qb, _s0, _w), r in zip(jobs, sr):
            if not np.isfinite(r):
                n_missed += 1
                continue
            z = qa + r * (qb - qa)
            P = curves[i].points
            u = P[a + 1] - P[a]
            inserts[i].append((a, float((z - P[a]) @ u / (u @ u)), z))
            n_pinned += 1
    out = list(curves)
    for i, ins in inserts.items():
        if not ins:
            continue
        P = curves[i].points
        rows = [P[0]]
        by_chord: dict = {}
        for a, ta, z in ins:
            by_chord.setdefault(a, []).append((ta, z))
        for a in range(len(P) - 1):
            for _ta, z in sorted(by_chord.get(a, []), key=lambda r: r[0]):
                if np.linalg.norm(z - rows[-1]) > eps and np.linalg.norm(z - P[a + 1]) > eps:
                    rows.append(z)
            rows.append(P[a + 1])
        c = curves[i]
        out[i] = Curve(c.kind, np.array(rows), c.receiver, c.generators, c.surface)
    st["pinned"] = st.get("pinned", 0) + n_pinned
    st["pin_missed"] = st.get("pin_missed", 0) + n_missed
    return out

