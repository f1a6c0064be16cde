# SPDX-License-Identifier: GPL-3.0-or-later
"""Backprojections of the flatland mesh cells (paper §2.2).

A backprojection is kept combinatorially as a token sequence in increasing source
parameter: ('s', d0), ('e', d1) per visible piece, d = endpoint id or "source0"/"source1".
Numbers (the piece ends s0, s1) are only evaluated for output, at the cell midpoint.

Update across a discontinuity <uv> (the paper's four cases, generalised): the sweep
records, for the line, the local structure of the visible source near the line's source
point seen from either side (sweep.local_tokens). Crossing the point replaces the run of
tokens labelled by the line's endpoints (or inserts at the line's source position when
that run is empty). "One of u and v replaces the other" and "segment uv appears or
disappears" are the two shapes this takes for two endpoints; lines through source0 and
source1 are the cases "u or v on the source".

Seeds (§2.2): fully visible segments (the whole source, found by the sweep; split by
visible point markers when there are any). From them :class:`Propagator` carries the
backprojection from segment to segment around endpoints u as in Figure 7 (rotation
around u), plus the walk along the stretch u->w that the paper leaves out and the turn
at w onto the receiving segment; along a segment it goes cell to cell. Segments no link
reaches are seeded by a direct visibility computation at one cell midpoint
(:class:`DirectSeeder`: numpy, filtered signs, error-bounded source parameters, exact
Fraction only for the ambiguous signs and near-equal parameters); ``compute(...,
seeding="direct")`` seeds every segment that way (the reference).
"""
from __future__ import annotations

import math
from fractions import Fraction

from ..predicates import _EPS, _ORIENT_BOUND, orient2d, orient2d_exact

WHOLE = (("s", "source0"), ("e", "source1"))


class Geometry:
    """Float and exact evaluation of source parameters (projections from a viewpoint)."""

    def __init__(self, scene):
        self.sc = scene
        self.S0, self.S1 = scene.s0, scene.s1
        self.d = (self.S1[0] - self.S0[0], self.S1[1] - self.S0[1])
        self.sig = scene.sigma

    def gh(self, p, exact=False):
        """(g, h): source-line parameter of p's foot and its height (scaled, >0 = emit)."""
        S0, d = self.S0, self.d
        if exact:
            F = Fraction
            px, py = F(p[0]) - F(S0[0]), F(p[1]) - F(S0[1])
            dx, dy = F(d[0]), F(d[1])
        else:
            px, py = p[0] - S0[0], p[1] - S0[1]
            dx, dy = d
        dd = dx * dx + dy * dy
        return (px * dx + py * dy) / dd, self.sig * (dx * py - dy * px) / dd

    def proj(self, x, p, exact=False):
        """Source parameter of line(x, p) on the source line (p nearer the line than x)."""
        gx, hx = self.gh(x, exact)
        gp, hp = self.gh(p, exact)
        return gx + (gp - gx) * hx / (hx - hp)


class LazyPoint:
    """An exact rational point a + t (b - a) (a, b float points, t a Fraction) whose float
    coordinates ``f`` (correctly rounded: one integer division each) are available at
    once and whose exact Fraction coordinates ``x`` are built on first use."""
    __slots__ = ("a", "b", "t", "f", "_x")

    def __init__(self, a, b, t):
        self.a, self.b, self.t, self._x = a, b, t, None
        if all(type(c) is float for c in (a[0], a[1], b[0], b[1])):
            r = [c.as_integer_ratio() for c in (a[0], a[1], b[0], b[1])]
            M = max([d for _, d in r])
            ax, ay, bx, by = [n * (M // d) for n, d in r]
            N, D = t.numerator, t.denominator
            den = D * M
            self.f = ((ax * D + N * (bx - ax)) / den, (ay * D + N * (by - ay)) / den)
        else:
            x = self.x
            self.f = (float(x[0]), float(x[1]))

    @property
    def x(self):
        if self._x is None:
            a, b, t = self.a, self.b, self.t
            F = Fraction
            self._x = (F(a[0]) + t * (F(b[0]) - F(a[0])), F(a[1]) + t * (F(b[1]) - F(a[1])))
        return self._x


def exact_point(w):
    """Exact coordinates of ``w`` (a :class:`LazyPoint` or a pair of rationals)."""
    return w.x if isinstance(w, LazyPoint) else w


def insert_index(geom, P, w, toks, s_star):
    """Index at which a run appearing at the line's source point ``s_star`` is inserted
    into ``toks`` seen from the exact point w: one past the last token whose source
    parameter proj(w, .) is < s_star. Each comparison is a float filter on
    proj(w, p) = ((p - S0) x (w - S0)) / (d x (w - p)) with a forward error bound (w
    rounded to floats included), exact rationals only when too close to call."""
    if not toks:
        return 0
    S0 = geom.S0
    dx, dy = geom.d
    wx, wy = w.f if isinstance(w, LazyPoint) else (float(w[0]), float(w[1]))
    ux, uy = wx - S0[0], wy - S0[1]
    ew = 2 * _EPS * (abs(wx) + abs(wy)) + 1e-300
    sf = float(s_star)
    esf = 2 * _EPS * abs(sf) + 1e-300
    k = 0
    for i, (kind, lab) in enumerate(toks):
        if lab == "source0":
            lt = 0 < s_star
        elif lab == "source1":
            lt = 1 < s_star
        else:
            p = P[lab]
            vx, vy = p[0] - S0[0], p[1] - S0[1]
            l_, r_ = vx * uy, vy * ux
            N = l_ - r_
            eN = _ORIENT_BOUND * (abs(l_) + abs(r_)) + 2 * ew * (abs(vx) + abs(vy))
            l2, r2 = dx * (wy - p[1]), dy * (wx - p[0])
            D = l2 - r2
            eD = _ORIENT_BOUND * (abs(l2) + abs(r2)) + 2 * ew * (abs(dx) + abs(dy))
            lt = None
            if abs(D) > 2 * eD:
                v = N / D
                ev = (eN + abs(v) * eD) / (abs(D) - eD) + 4 * _EPS * abs(v) + 1e-300
                if v + ev < sf - esf:
                    lt = True
                elif v - ev > sf + esf:
                    lt = False
            if lt is None:
                lt = geom.proj(exact_point(w), p, exact=True) < s_star
        if lt:
            k = i + 1
    return k


def replace_local(tokens, dep, before_side, pos_at_w):
    """Apply the update of deposit ``dep`` to ``tokens`` (crossing from ``before_side``)."""
    lb = dep.tokens_p1 if before_side == "p1" else dep.tokens_p2
    la = dep.tokens_p2 if before_side == "p1" else dep.tokens_p1
    core = getattr(dep, "core", None)
    if core is None:
        c1 = [t for t in dep.tokens_p1 if t[1] is not None]
        c2 = [t for t in dep.tokens_p2 if t[1] is not None]
        labels = set(dep.line)
        if dep.tag[0] in ("source0", "source1"):
            labels.add(dep.tag[0])
        core = (c1, c2, labels)
        try:
            dep.core = core             # _Dep and sweep Deposits (class default None)
        except AttributeError:
            pass
    lb_core, la_core = (core[0], core[1]) if before_side == "p1" else (core[1], core[0])
    labels = core[2]
    idx = [i for i, t in enumerate(tokens) if t[1] in labels]
    if lb_core:
        if not idx or idx[-1] - idx[0] + 1 != len(idx) or \
                [tokens[i] for i in idx] != lb_core:
            raise AssertionError(f"backprojection update mismatch at {dep.tag}: "
                                 f"cell {tokens}, local {lb}")
        return tokens[:idx[0]] + la_core + tokens[idx[-1] + 1:]
    if idx:
        raise AssertionError(f"backprojection update mismatch at {dep.tag}: "
                             f"cell {tokens}, local {lb}")
    if dep.tag[0] == "source0":
        k = 0
    elif dep.tag[0] == "source1":
        k = len(tokens)
    else:
        k = pos_at_w(tokens, dep)
    return tokens[:k] + la_core + tokens[k:]


def direct_tokens(scene, geom, x, own, blockers, markers, exact=False):
    """Backprojection tokens seen from point x (on segment ``own``), computed directly.

    Blocked source intervals are the central projections of the blocking segments' parts
    strictly between the source line and x's height; visible pieces are the positive-
    length gaps; a visible marker strictly inside a gap splits it. Positions in floats;
    if any two are within 1e-9 (or near 0/1) the computation is redone exactly.
    """
    gx, hx = geom.gh(x, exact)
    if not exact:
        if hx <= 0:
            return ()
    P = scene.endpoints
    ivs = []
    for sid, (a, b, aid, bid, ha_cls, hb_cls, g0) in blockers.items():
        if sid == own:
            continue
        _, ha = geom.gh(a, exact)
        _, hb = geom.gh(b, exact)
        ina = ha_cls > 0 and ha < hx
        inb = hb_cls > 0 and hb < hx
        if ina and inb:
            pa, pb = geom.proj(x, a, exact), geom.proj(x, b, exact)
            ivs.append((pa, aid, pb, bid) if pa <= pb else (pb, bid, pa, aid))
            continue
        if not ina and not inb:
            if (ha_cls > 0 and ha >= hx) and (hb_cls > 0 and hb >= hx):
                continue
            if ha_cls <= 0 and hb_cls <= 0:
                continue
            if ha_cls <= 0 or hb_cls <= 0:
                # spans the band: from the source-line crossing to infinity
                lo_pt, hi_pt = (a, b) if ha_cls <= 0 else (b, a)
                dirn = geom.sig * orient2d(lo_pt, hi_pt, x)
                g = g0 if exact else float(g0)
                ivs.append((g, None, float("inf"), None) if dirn > 0
                           else (float("-inf"), None, g, None))
            continue
        # exactly one endpoint inside the band
        e, eid, o, ocls = (a, aid, b, hb_cls) if ina else (b, bid, a, ha_cls)
        pe = geom.proj(x, e, exact)
        if ocls <= 0:
            g = g0 if exact else float(g0)
            ivs.append((pe, eid, g, None) if pe <= g else (g, None, pe, eid))
        else:
            dirn = geom.sig * orient2d(e, o, x)
            ivs.append((pe, eid, float("inf"), None) if dirn > 0
                       else (float("-inf"), None, pe, eid))
    mks = []
    for m in markers:
        _, hm = geom.gh(P[m], exact)
        if 0 < hm < hx:
            mks.append((geom.proj(x, P[m], exact), m))
    if not exact:
        vals = sorted([v for iv in ivs for v in (iv[0], iv[2]) if -0.5 < v < 1.5]
                      + [0.0, 1.0] + [v for v, _ in mks])
        for i in range(len(vals) - 1):
            if vals[i + 1] - vals[i] < 1e-9:
                xe = (Fraction(x[0]), Fraction(x[1]))
                return direct_tokens(scene, geom, xe, own, blockers, markers, exact=True)
    ivs.sort(key=lambda iv: (iv[0], iv[2]))
    gaps = []
    reach, rlab = 0, "source0"
    for lo, llab, hi, hlab in ivs:
        if hi <= reach:
            continue
        if lo > reach:
            if reach < 1:
                if lo >= 1:
                    gaps.append((reach, rlab, 1, "source1"))
                else:
                    gaps.append((reach, rlab, lo, llab))
        reach, rlab = hi, hlab
        if reach >= 1:
            break
    if reach < 1:
        gaps.append((reach, rlab, 1, "source1"))
    toks = []
    mks.sort()
    for g0_, l0, g1_, l1 in gaps:
        toks.append(("s", l0))
        for v, m in mks:
            if g0_ < v < g1_:
                toks.append(("e", m))
                toks.append(("s", m))
        toks.append(("e", l1))
    return tuple(toks)


class DirectSeeder:
    """Direct backprojection for seeds (§2.2), vectorised with numpy over the blocking
    segments: "exact predicates, inexact constructions". Every sign (height of an
    endpoint against the viewpoint's, side of a segment's line) is a filtered float
    determinant, recomputed exactly only when within its error bound; every source
    parameter (projection of an endpoint from x) carries a forward error bound and the
    parameters whose bounds overlap are ordered by their exact rational values. The
    result therefore equals :func:`direct_tokens` with ``exact=True`` (the reference,
    used as the oracle in tests/flatland/test_seeder.py).

    Projection identity used (d = source direction, u = x - S0, v = p - S0)::

        proj(x, p) = gx + (gp - gx) hx / (hx - hp) = (v x u) / (d x (x - p))

    so both the band test (hp < hx <=> sig * d x (x - p) > 0) and the value are
    2x2 determinants."""

    def __init__(self, scene, geom, blockers, markers):
        import numpy as np
        self.np = np
        self.sc, self.geom, self.blockers, self.markers = scene, geom, blockers, markers
        P = scene.endpoints
        ids = list(blockers)
        used = sorted({blockers[i][2] for i in ids} | {blockers[i][3] for i in ids}
                      | set(markers))
        loc = {e: k for k, e in enumerate(used)}
        self.used = used
        self.E = np.array([P[e] for e in used], dtype=float).reshape(-1, 2)
        self.nE = nE = len(used)
        self.nS = nS = len(ids)
        self.ids = np.array(ids, dtype=np.int64)
        self.ia = np.array([loc[blockers[i][2]] for i in ids], dtype=np.int64)
        self.ib = np.array([loc[blockers[i][3]] for i in ids], dtype=np.int64)
        self.la = np.array([blockers[i][2] for i in ids], dtype=np.int64)
        self.lb = np.array([blockers[i][3] for i in ids], dtype=np.int64)
        self.ca = np.array([blockers[i][4] for i in ids], dtype=np.int64)
        self.cb = np.array([blockers[i][5] for i in ids], dtype=np.int64)
        self.A = self.E[self.ia]
        self.B = self.E[self.ib]
        self.bx0 = np.minimum(self.A[:, 0], self.B[:, 0])
        self.bx1 = np.maximum(self.A[:, 0], self.B[:, 0])
        self.by0 = np.minimum(self.A[:, 1], self.B[:, 1])
        self.by1 = np.maximum(self.A[:, 1], self.B[:, 1])
        cls_e = np.zeros(nE, dtype=np.int64)
        cls_e[self.ia] = self.ca
        cls_e[self.ib] = self.cb
        self.im = np.array([loc[m] for m in markers], dtype=np.int64)
        self.mk = np.array(markers, dtype=np.int64)
        cls_e[self.im] = 1
        self.cls_e = cls_e
        self.g0x = [blockers[i][6] for i in ids]          # exact (Fraction) or None
        g0f = np.array([float(g) if g is not None else np.nan for g in self.g0x])
        # value table: endpoints (nE), segment line crossings g0 (nS), 0, 1, -inf, +inf
        self.Z0, self.Z1, self.NI, self.PI = nE + nS, nE + nS + 1, nE + nS + 2, nE + nS + 3
        self.base_f = np.concatenate([np.zeros(nE), g0f, [0.0, 1.0, -np.inf, np.inf]])
        self.base_e = np.concatenate([np.zeros(nE), 2 * _EPS * np.abs(g0f) + 1e-300,
                                      [0.0, 0.0, 0.0, 0.0]])
        S0 = geom.S0
        self.vx, self.vy = self.E[:, 0] - S0[0], self.E[:, 1] - S0[1]
        # markers: hm > 0 exactly (sig * d x (m - S0) > 0)
        dx, dy = geom.d
        sig = geom.sig
        mpos = []
        for m in markers:
            p = P[m]
            l, r = dx * (p[1] - S0[1]), dy * (p[0] - S0[0])
            v = l - r
            if abs(v) <= _ORIENT_BOUND * (abs(l) + abs(r)):
                v = _det_d(geom.d, p, S0)
            mpos.append(sig * v > 0)
        self.m_pos = np.array(mpos, dtype=bool)
        # how often the exact fallbacks ran (tests check that they are exercised)
        self.counts = {"exact_signs": 0, "exact_clusters": 0, "ties": 0, "culled": 0}
        # least height (float, lowered by a margin) of the blocking endpoints and markers,
        # <= 0 when a blocking segment reaches the source line (no clipping then)
        ext = max(float(np.abs(self.E).max()) if nE else 0.0,
                  abs(S0[0]), abs(S0[1]), abs(geom.S1[0]), abs(geom.S1[1]))
        self._bb_margin = 1e-9 * ext + 1e-300
        if nS or len(markers):
            hE = sig * (dx * (self.E[:, 1] - S0[1]) - dy * (self.E[:, 0] - S0[0]))
            h0 = float(hE.min()) if nE else 0.0
            if nS and (self.ca <= 0).any() or nS and (self.cb <= 0).any():
                h0 = 0.0
            self._H0 = h0 - 1e-9 * (abs(h0) + (abs(dx) + abs(dy)) * ext) - 1e-300
        else:
            self._H0 = 0.0

    def tokens(self, x, own):
        """Backprojection tokens seen from x on segment ``own`` (= direct_tokens)."""
        return self.tokens_batch([x], [own])[0]

    def tokens_batch(self, xs, owns):
        """:meth:`tokens` for many viewpoints at once (rows of numpy arrays), in chunks
        of bounded memory. Each chunk only looks at the blocking segments and markers
        whose bounding box meets the bounding box of some row's triangle (x, S0, S1):
        anything else blocks no ray from x to the source, projects outside [0, 1], and
        cannot change the result (bounding-box comparisons of floats are exact)."""
        np = self.np
        out = []
        n = len(xs)
        if not n:
            return out
        X = np.array(xs, dtype=float).reshape(-1, 2)
        S0, S1 = self.geom.S0, self.geom.S1
        # what can block x lies in the triangle (x, S0, S1) at heights in [H0, h(x)],
        # H0 = the least height of any blocking endpoint or marker: the triangle
        # (x, A0, A1), A_i = x + f (S_i - x), f = 1 - H0 / h(x) (enlarged by a margin)
        A0, A1 = np.broadcast_to(np.array(S0, float), X.shape), \
            np.broadcast_to(np.array(S1, float), X.shape)
        H0 = self._H0
        if H0 > 0:
            dx, dy = self.geom.d
            hx = self.geom.sig * (dx * (X[:, 1] - S0[1]) - dy * (X[:, 0] - S0[0]))
            with np.errstate(divide="ignore", invalid="ignore"):
                f = 1.0 - H0 / hx
            f = np.where(np.isfinite(f) & (hx > 0), np.clip(f * (1 + 1e-9) + 1e-9, 0, 1), 1.0)
            A0 = X + f[:, None] * (A0 - X)
            A1 = X + f[:, None] * (A1 - X)
        mg = self._bb_margin
        tx0 = np.minimum(X[:, 0], np.minimum(A0[:, 0], A1[:, 0])) - mg
        tx1 = np.maximum(X[:, 0], np.maximum(A0[:, 0], A1[:, 0])) + mg
        ty0 = np.minimum(X[:, 1], np.minimum(A0[:, 1], A1[:, 1])) - mg
        ty1 = np.maximum(X[:, 1], np.maximum(A0[:, 1], A1[:, 1])) + mg
        stack = [(0, n)]
        res = {}
        while stack:
            i0, i1 = stack.pop()
            if i1 - i0 > 64:
                h = (i0 + i1) // 2
                stack += [(h, i1), (i0, h)]
                continue
            bx0, bx1, by0, by1 = tx0[i0:i1].min(), tx1[i0:i1].max(), ty0[i0:i1].min(), \
                ty1[i0:i1].max()
            segsel = np.nonzero((self.bx1 >= bx0) & (self.bx0 <= bx1) & (self.by1 >= by0)
                                & (self.by0 <= by1))[0]
            M = self.E[self.im]
            mksel = np.nonzero((M[:, 0] >= bx0) & (M[:, 0] <= bx1) & (M[:, 1] >= by0)
                               & (M[:, 1] <= by1))[0]
            segsel, mksel = self._cull(X[i0:i1], segsel, mksel)
            width = 2 * len(segsel) + len(mksel) + 4
            if (i1 - i0) * width > 250000 and i1 - i0 > 1:
                h = (i0 + i1) // 2
                stack += [(h, i1), (i0, h)]
                continue
            sub = self._sub(segsel, mksel)
            res[i0] = sub._batch(xs[i0:i1], owns[i0:i1])
        for i0 in sorted(res):
            out.extend(res[i0])
        return out

    def _cull(self, X, segsel, mksel):
        """Drop the segments (markers) that lie, for every row x, strictly beyond the
        line (x, S0) or the line (x, S1) on the side away from the triangle (x, S0, S1):
        certified float signs only (filter bound), so kept sets are supersets."""
        np = self.np
        S0, S1 = self.geom.S0, self.geom.S1
        xs_, ys_ = X[:, 0:1], X[:, 1:2]

        def side(px, py, qx, qy, rx, ry):
            # certified sign of orient(p, q, r) (0 = uncertain)
            l_ = (qx - px) * (ry - py)
            r_ = (qy - py) * (rx - px)
            d_ = l_ - r_
            return np.where(np.abs(d_) > _ORIENT_BOUND * (np.abs(l_) + np.abs(r_)),
                            np.sign(d_), 0)
        # sign of the third vertex for each edge: orient(x, S0, S1), orient(x, S1, S0)
        t0 = side(xs_, ys_, S0[0], S0[1], S1[0], S1[1])       # (q, 1)
        t1 = -t0

        def outside(P):
            px, py = P[None, :, 0], P[None, :, 1]
            o0 = side(xs_, ys_, S0[0], S0[1], px, py)
            o1 = side(xs_, ys_, S1[0], S1[1], px, py)
            return (o0 * t0 < 0), (o1 * t1 < 0)
        if len(segsel):
            a0, a1 = outside(self.A[segsel])
            b0, b1 = outside(self.B[segsel])
            gone = ((a0 & b0) | (a1 & b1)).all(axis=0)
            self.counts["culled"] += int(gone.sum())
            segsel = segsel[~gone]
        if len(mksel):
            m0, m1 = outside(self.E[self.im[mksel]])
            mksel = mksel[~(m0 | m1).all(axis=0)]
        return segsel, mksel

    def _sub(self, segsel, mksel):
        """The seeder restricted to blocking segments ``segsel`` and markers ``mksel``
        (positions in this seeder's arrays); shares the counters."""
        np = self.np
        if len(segsel) == self.nS and len(mksel) == len(self.im):
            return self
        sub = object.__new__(DirectSeeder)
        sub.np, sub.sc, sub.geom, sub.counts = np, self.sc, self.geom, self.counts
        ia, ib, im = self.ia[segsel], self.ib[segsel], self.im[mksel]
        used = np.unique(np.concatenate([ia, ib, im]))
        remap = np.full(self.nE, -1, np.int64)
        remap[used] = np.arange(len(used))
        sub.E = self.E[used]
        sub.nE = nE = len(used)
        sub.nS = nS = len(segsel)
        sub.ids = self.ids[segsel]
        sub.ia, sub.ib, sub.im = remap[ia], remap[ib], remap[im]
        for k in ("la", "lb", "ca", "cb", "A", "B", "bx0", "bx1", "by0", "by1"):
            setattr(sub, k, getattr(self, k)[segsel])
        sub.mk, sub.m_pos = self.mk[mksel], self.m_pos[mksel]
        sub.cls_e = self.cls_e[used]
        sub.vx, sub.vy = self.vx[used], self.vy[used]
        sub.g0x = [self.g0x[k] for k in segsel.tolist()]
        sub.Z0, sub.Z1, sub.NI, sub.PI = nE + nS, nE + nS + 1, nE + nS + 2, nE + nS + 3
        g = self.nE + segsel
        tail = np.arange(self.Z0, self.Z0 + 4)
        sub.base_f = np.concatenate([np.zeros(nE), self.base_f[g], self.base_f[tail]])
        sub.base_e = np.concatenate([np.zeros(nE), self.base_e[g], self.base_e[tail]])
        return sub

    def _batch(self, xs, owns):
        np = self.np
        geom = self.geom
        out = [()] * len(xs)
        rows = [i for i, x in enumerate(xs) if geom.gh(x)[1] > 0]
        if not rows:
            return out
        X = np.array([xs[i] for i in rows], dtype=float).reshape(-1, 2)
        own = np.array([owns[i] for i in rows], dtype=np.int64)
        q = len(rows)
        sig = geom.sig
        dx, dy = geom.d
        xx, xy = X[:, 0:1], X[:, 1:2]
        E = self.E
        nE, nS = self.nE, self.nS
        # D = d x (x - p): its sign is the band test, it is also the projection denominator
        l = dx * (xy - E[None, :, 1])
        r = dy * (xx - E[None, :, 0])
        D = l - r
        eD = _ORIENT_BOUND * (np.abs(l) + np.abs(r))
        sD = np.sign(D)
        for i, k in zip(*np.nonzero((np.abs(D) <= eD) & (eD > 0))):
            self.counts["exact_signs"] += 1
            sD[i, k] = _sgn(_det_d(geom.d, tuple(X[i]), tuple(E[k])))
        up = (sig * sD > 0) & (self.cls_e > 0)[None, :]   # strictly between source line and x
        ia, ib, ca, cb = self.ia, self.ib, self.ca[None, :], self.cb[None, :]
        keep = self.ids[None, :] != own[:, None]
        ina = keep & (ca > 0) & up[:, ia]
        inb = keep & (cb > 0) & up[:, ib]
        one_a = ina & ~inb
        one_b = inb & ~ina
        one = one_a | one_b
        neither = keep & ~ina & ~inb
        span = neither & ((ca <= 0) != (cb <= 0))
        need_o = (one_a & (cb > 0)) | (one_b & (ca > 0)) | span
        # sign of orient(a, b, x) where a direction to infinity is needed
        A, B = self.A, self.B
        ol = (B[None, :, 0] - A[None, :, 0]) * (xy - A[None, :, 1])
        orr = (B[None, :, 1] - A[None, :, 1]) * (xx - A[None, :, 0])
        o = ol - orr
        so = np.sign(o)
        for i, k in zip(*np.nonzero(need_o & (np.abs(o) <= _ORIENT_BOUND * (np.abs(ol) + np.abs(orr))))):
            self.counts["exact_signs"] += 1
            so[i, k] = orient2d(tuple(A[k]), tuple(B[k]), tuple(X[i]))
        # source parameters of the needed endpoints, with forward error bounds
        im = self.im
        m_in = self.m_pos[None, :] & up[:, im]
        needE = np.zeros((q, nE), dtype=bool)
        rr, jj = np.nonzero(ina)
        needE[rr, ia[jj]] = True
        rr, jj = np.nonzero(inb)
        needE[rr, ib[jj]] = True
        rr, jj = np.nonzero(m_in)
        needE[rr, im[jj]] = True
        ux, uy = xx - geom.S0[0], xy - geom.S0[1]
        nl = self.vx[None, :] * uy
        nr = self.vy[None, :] * ux
        N = nl - nr
        eN = _ORIENT_BOUND * (np.abs(nl) + np.abs(nr))
        aD = np.abs(D)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = N / D
            es = 2.0 * ((eN + np.abs(s) * eD) / (aD - eD) + 2 * _EPS * np.abs(s)) + 1e-300
        nV = nE + nS + 4
        vf = np.broadcast_to(self.base_f, (q, nV)).copy()
        ve = np.broadcast_to(self.base_e, (q, nV)).copy()
        vf[:, :nE] = s
        ve[:, :nE] = es
        exact_vals = [dict() for _ in range(q)]
        for i, k in zip(*np.nonzero(needE & ~(aD > 2.0 * eD))):
            v = self._exact_proj(tuple(X[i]), k)
            exact_vals[i][int(k)] = v
            f = float(v)
            vf[i, k] = f
            ve[i, k] = 2 * _EPS * abs(f) + 1e-300
        NI, PI, Z0, Z1 = self.NI, self.PI, self.Z0, self.Z1
        g_id = np.broadcast_to(nE + np.arange(nS), (q, nS))
        IA = np.broadcast_to(ia, (q, nS))
        IB = np.broadcast_to(ib, (q, nS))
        LA = np.broadcast_to(self.la, (q, nS))
        LB = np.broadcast_to(self.lb, (q, nS))
        e_id = np.where(one_a, IA, IB)
        e_lab = np.where(one_a, LA, LB)
        o_behind = np.where(one_a, cb <= 0, ca <= 0)
        dirn = sig * np.where(one_a, so, -so)          # sig * orient(e, o, x)
        dspan = sig * np.where(ca <= 0, so, -so)       # sig * orient(behind, above, x)
        needed = np.zeros((q, nV), dtype=bool)
        needed[:, :nE] = needE
        needed[:, nE:nE + nS] = (one & o_behind) | span
        needed[:, Z0] = needed[:, Z1] = True
        rank = self._ranks_batch(needed, vf, ve, exact_vals, X)
        rank[:, NI] = -1
        rank[:, PI] = 1 << 60
        ra = np.take_along_axis(rank, IA, 1)
        rb = np.take_along_axis(rank, IB, 1)
        rg = rank[:, nE:nE + nS]
        re = np.take_along_axis(rank, e_id, 1)
        both = ina & inb
        a_lo = ra <= rb
        e_le = re <= rg
        beh = one & o_behind
        pos = dirn > 0
        spos = dspan > 0
        # interval ends (value ids) and labels (-1 = None), one interval per segment
        lo = np.select([both, beh, one, span],
                       [np.where(a_lo, IA, IB), np.where(e_le, e_id, g_id),
                        np.where(pos, e_id, NI), np.where(spos, g_id, NI)], NI)
        hi = np.select([both, beh, one, span],
                       [np.where(a_lo, IB, IA), np.where(e_le, g_id, e_id),
                        np.where(pos, PI, e_id), np.where(spos, PI, g_id)], NI)
        llo = np.select([both, beh, one], [np.where(a_lo, LA, LB), np.where(e_le, e_lab, -1),
                                           np.where(pos, e_lab, -1)], -1)
        lhi = np.select([both, beh, one], [np.where(a_lo, LB, LA), np.where(e_le, -1, e_lab),
                                           np.where(pos, -1, e_lab)], -1)
        valid = ina | inb | span
        rlo = np.take_along_axis(rank, lo, 1)
        rhi = np.take_along_axis(rank, hi, 1)
        r0 = rank[:, Z0:Z0 + 1]
        r1 = rank[:, Z1:Z1 + 1]
        use = valid & (rhi > r0) & (rlo < r1)
        BIG = 1 << 62
        order = np.lexsort((np.where(use, rhi, BIG), np.where(use, rlo, BIG)), axis=1)
        cnt = use.sum(axis=1)
        mrank = rank[:, im] if len(im) else np.zeros((q, 0), np.int64)
        mk = self.mk.tolist()
        for i in range(q):
            ordr = order[i, :cnt[i]]
            rl, rh = rlo[i, ordr].tolist(), rhi[i, ordr].tolist()
            ll, lh = llo[i, ordr].tolist(), lhi[i, ordr].tolist()
            reach, rlab = int(r0[i, 0]), "source0"
            end = int(r1[i, 0])
            gaps = []
            for k in range(len(rl)):
                h = rh[k]
                if h <= reach:
                    continue
                if rl[k] > reach:
                    gaps.append((reach, rlab, rl[k], _lab(ll[k])))
                reach, rlab = h, _lab(lh[k])
                if reach >= end:
                    break
            if reach < end:
                gaps.append((reach, rlab, end, "source1"))
            sel = np.nonzero(m_in[i])[0]
            mks = sorted(zip(mrank[i, sel].tolist(), [mk[j] for j in sel]))
            toks = []
            for g0_, l0, g1_, l1 in gaps:
                toks.append(("s", l0))
                for v, mm in mks:
                    if g0_ < v < g1_:
                        toks.append(("e", mm))
                        toks.append(("s", mm))
                toks.append(("e", l1))
            out[rows[i]] = tuple(toks)
        return out

    def _ranks_batch(self, needed, vf, ve, exact_vals, X):
        """Per row, integer ranks of the needed values consistent with their exact order
        (equal exact values share a rank); floats decide where error intervals are
        disjoint, exact rationals order each cluster of overlapping ones."""
        np = self.np
        f = np.where(needed, vf, np.inf)
        e = np.where(needed, ve, 0.0)
        order = np.argsort(f, axis=1, kind="stable")
        fs = np.take_along_axis(f, order, 1)
        es = np.take_along_axis(e, order, 1)
        ns = np.take_along_axis(needed, order, 1)
        q, n = f.shape
        rank = np.empty((q, n), np.int64)
        np.put_along_axis(rank, order, np.broadcast_to(np.arange(n), (q, n)), 1)
        if n < 2:
            return rank
        lo, hi = fs - es, fs + es
        with np.errstate(invalid="ignore"):
            joined = ~(lo[:, 1:] > np.maximum.accumulate(hi, axis=1)[:, :-1]) & ns[:, 1:]
        for i in np.nonzero(joined.any(axis=1))[0]:
            m = int(ns[i].sum())              # needed values come first (finite)
            starts = [0] + (np.nonzero(~joined[i, :m - 1])[0] + 1).tolist() + [m]
            ids_sorted = order[i].tolist()
            x = tuple(X[i])
            for c0, c1 in zip(starts, starts[1:]):
                if c1 - c0 < 2:
                    continue
                mem = ids_sorted[c0:c1]
                ex = sorted(((self._exact_value(k, x, exact_vals[i]), k) for k in mem),
                            key=lambda vk: vk[0])
                self.counts["exact_clusters"] += 1
                self.counts["ties"] += sum(1 for (u, _), (v, _) in zip(ex, ex[1:]) if u == v)
                g = -1
                prev = None
                for v, k in ex:
                    if prev is None or v != prev:
                        g += 1
                        prev = v
                    rank[i, k] = c0 + g
        return rank

    def _exact_proj(self, x, k):
        """Exact proj(x, E[k]) = orient(S0, p, x) / (d x (x - p)) as a :class:`_Q`."""
        p = tuple(self.E[k])
        S0, d = self.geom.S0, self.geom.d
        vals = (S0[0], S0[1], p[0], p[1], x[0], x[1], d[0], d[1])
        r = [float(v).as_integer_ratio() for v in vals]
        M = max(q for _, q in r)            # denominators are powers of two
        s0x, s0y, px, py, xx, xy, dx, dy = [n * (M // q) for n, q in r]
        num = (px - s0x) * (xy - s0y) - (py - s0y) * (xx - s0x)
        den = dx * (xy - py) - dy * (xx - px)
        return _Q(num, den)

    def _exact_value(self, i, x, exact_vals):
        if i < self.nE:
            v = exact_vals.get(i)
            if v is None:
                v = exact_vals[i] = self._exact_proj(x, i)
            return v
        if i == self.Z0:
            return _Q(0, 1)
        if i == self.Z1:
            return _Q(1, 1)
        g = self.g0x[i - self.nE]
        return _Q(g.numerator, g.denominator)


class _Q:
    """Exact rational n / d (not reduced; d != 0), compared by cross-multiplication."""
    __slots__ = ("n", "d")

    def __init__(self, n, d):
        if d < 0:
            n, d = -n, -d
        self.n, self.d = n, d

    def __lt__(self, o):
        return self.n * o.d < o.n * self.d

    def __eq__(self, o):
        return self.n * o.d == o.n * self.d

    def __hash__(self):
        return hash(Fraction(self.n, self.d))

    def __float__(self):
        return self.n / self.d


def _end_orients(pa, pb, Ak, Bk):
    """Float orientations of points ``Ak`` and ``Bk`` (row-wise) against the lines
    ``pa -> pb``, and their error bounds (``orient2d``'s filter): ``|o| > e`` decides the
    sign; otherwise the caller settles it exactly."""
    import numpy as np

    exx, exy = pb[:, 0] - pa[:, 0], pb[:, 1] - pa[:, 1]
    la = exx * (Ak[:, 1] - pa[:, 1])
    ra = exy * (Ak[:, 0] - pa[:, 0])
    lb = exx * (Bk[:, 1] - pa[:, 1])
    rb = exy * (Bk[:, 0] - pa[:, 0])
    return (la - ra, lb - rb, _ORIENT_BOUND * (np.abs(la) + np.abs(ra)),
            _ORIENT_BOUND * (np.abs(lb) + np.abs(rb)))


def _lab(v):
    return None if v == -1 else v


def _sgn(v):
    return (v > 0) - (v < 0)


def _det_d(d, x, p):
    """Exact d x (x - p) (Fraction)."""
    F = Fraction
    return F(d[0]) * (F(x[1]) - F(p[1])) - F(d[1]) * (F(x[0]) - F(p[0]))


def line_update(sweep, pts, pstar, tokens, x_before):
    """Update ``tokens`` (the backprojection of a viewpoint at ``x_before``, just beside
    the line) across the discontinuity line through ``pts`` (the endpoints on the line
    between the source and the viewpoint, nearest to the source first; ``pstar`` is
    ("event", u, v) with two of them, or ("src", source0/1 point)).

    This is the §2.2 update used when propagating around an endpoint (Figure 7): with
    the viewpoint next to u, ``pts`` ends with u. (compute uses the batched
    :meth:`Propagator.apply`, which also covers viewpoints beyond the last endpoint.)"""
    from .sweep import Deposit, local_tokens
    from ..predicates import orient2d
    P = sweep.sc.endpoints
    if pstar[0] == "event":
        L0, L1 = P[pts[0]], P[pts[-1]]
        domain, src = "all", None
        s_star = None
    else:
        S = pstar[1]
        L0, L1 = (S, P[pts[0]])
        first = S == sweep.S0
        domain, src = ("gt", "source0") if first else ("lt", "source1")
        s_star = 0 if first else 1
    if s_star is None:
        from ..predicates import line_source_param_exact
        s_star = line_source_param_exact(P[pstar[1]], P[pstar[2]], sweep.S0, sweep.S1)
    # a blocking segment crossing the line between the source and the viewpoint's endpoint
    # hides the whole neighbourhood of the line from the viewpoint: no change (case vi)
    S0, S1 = sweep.S0, sweep.S1
    ps = (Fraction(S0[0]) + s_star * (Fraction(S1[0]) - Fraction(S0[0])),
          Fraction(S0[1]) + s_star * (Fraction(S1[1]) - Fraction(S0[1])))
    ue = P[pts[-1]]
    for sg in sweep.sc.segments:
        if not sg.blocking or sg.a_id in pts or sg.b_id in pts:
            continue
        if _crosses(sg.a, sg.b, ps, ue):
            return tuple(tokens)
    B = sweep._block(list(pts), [], pstar, L0, L1)
    info, coll = sweep._point_info(B, len(pts))
    t1 = local_tokens(info, coll, "p1", domain, src)
    t2 = local_tokens(info, coll, "p2", domain, src)
    side = "p2" if orient2d(L0, L1, x_before) == B["p2sign"] else "p1"
    tag = (src, pts[-1]) if src else (pts[0], pts[-1])
    dep = Deposit(-1, 0.0, tag, tuple(pts), t1, t2, side, s_star, L0=L0, L1=L1)
    geom = Geometry(sweep.sc)
    w = (Fraction(P[pts[-1]][0]), Fraction(P[pts[-1]][1]))

    def pos(tk, dp):
        k = 0
        for i, (kind, lab) in enumerate(tk):
            v = 0 if lab == "source0" else (1 if lab == "source1" else geom.proj(w, P[lab], True))
            if v < dp.s_star:
                k = i + 1
        return k
    return tuple(replace_local(list(tokens), dep, side, pos))


def _crosses(a, b, p, q) -> bool:
    """Closed segment ab meets closed segment pq (exact; p, q may be Fractions)."""
    def o(x, y, z):
        v = orient2d_exact(x, y, z)
        return (v > 0) - (v < 0)
    o1, o2, o3, o4 = o(a, b, p), o(a, b, q), o(p, q, a), o(p, q, b)
    if o1 * o2 > 0 or o3 * o4 > 0:
        return False
    if o1 == o2 == 0:
        k = 0 if a[0] != b[0] else 1
        return max(min(a[k], b[k]), min(p[k], q[k])) <= min(max(a[k], b[k]), max(p[k], q[k]))
    return True


# --------------------------------------------------------------------------------------
# §2.2 segment-to-segment propagation (Figure 7), with the free-space walk from u to w.
# --------------------------------------------------------------------------------------

def _dot_sign(a0, a1, b0, b1) -> int:
    """Exact sign of (a1 - a0) . (b1 - b0) (float filter, Fraction fallback)."""
    ax, ay = a1[0] - a0[0], a1[1] - a0[1]
    bx, by = b1[0] - b0[0], b1[1] - b0[1]
    l_, r_ = ax * bx, ay * by
    v = l_ + r_
    if abs(v) > 32 * _EPS * (abs(l_) + abs(r_)):
        return 1 if v > 0 else -1
    F = Fraction
    v = ((F(a1[0]) - F(a0[0])) * (F(b1[0]) - F(b0[0]))
         + (F(a1[1]) - F(a0[1])) * (F(b1[1]) - F(b0[1])))
    return (v > 0) - (v < 0)


class _FloatOf(dict):
    """float(f(key)), computed on first use per key."""

    def __init__(self, f):
        super().__init__()
        self.f = f

    def __missing__(self, key):
        v = self[key] = float(self.f(key))
        return v


_LOCAL = {}       # local-structure templates (labels = indices into pts, "S" = src)


class _Dep:
    """The fields of a sweep Deposit that :func:`replace_local` reads (``s_star``, the
    line's exact source parameter, computed on first use: only insertions need it;
    ``core``: replace_local's token runs and labels, kept per line)."""
    __slots__ = ("tag", "line", "tokens_p1", "tokens_p2", "_s", "_L", "core")

    def __init__(self, tag, line, t1, t2, s_star, L=None):
        self.tag, self.line, self.tokens_p1, self.tokens_p2 = tag, tuple(line), t1, t2
        self._s, self._L = s_star, L
        self.core = None

    @property
    def s_star(self):
        if self._s is None:
            from ..predicates import line_source_param_exact
            self._s = line_source_param_exact(*self._L)
        return self._s


class _WalkHit:
    """One crossing of the walk u->w (:meth:`Propagator.walks`): ``pts``, ``src`` of the
    line, float parameter ``tf`` (error bound ``et``) along u->w; the exact parameter
    ``tt`` and point ``z`` are computed on first use. Unpacks as (tt, pts, src, z)."""
    __slots__ = ("q", "row", "pts", "src", "tf", "et", "_ex", "_fn")

    def __init__(self, it, exact_tz):
        self.q, self.row, self.pts, self.src, self.tf, self.et, self._ex = it
        self._fn = exact_tz

    def _exact(self):
        if self._ex is None:
            self._ex = self._fn(self.q, self.row)
        return self._ex

    @property
    def tt(self):
        return self._exact()[0]

    @property
    def z(self):
        return self._exact()[1]

    def __iter__(self):
        return iter((self.tt, self.pts, self.src, self.z))


class _Arc:
    """Exact angular order of directions around a point u, measured from ``d0`` in the
    sense ``rot`` (+1 counter-clockwise, -1 clockwise). A direction is (p, sgn) meaning
    sgn * (p - u) for a float point p."""
    __slots__ = ("u", "d0", "rot", "_k1")

    def __init__(self, u, d0, rot):
        self.u, self.d0, self.rot = u, d0, rot
        self._k1 = None

    def cross(self, d1, d2):
        """d1[1] d2[1] orient(u, p1, p2): orient2d's float filter inlined; 0 at once for
        p1 == p2 (exactly collinear), the exact sign when the filter is undecided."""
        p, q = d1[0], d2[0]
        if p == q:
            return 0
        u = self.u
        ux, uy = u
        l_ = (p[0] - ux) * (q[1] - uy)
        r_ = (p[1] - uy) * (q[0] - ux)
        d_ = l_ - r_
        if abs(d_) > _ORIENT_BOUND * (abs(l_) + abs(r_)):
            s = 1 if d_ > 0 else -1
        else:
            s = orient2d(u, p, q)
        return s if d1[1] == d2[1] else -s

    def key(self, d):
        c = self.rot * self.cross(self.d0, d)
        if c > 0:
            return 0
        if c == 0 and self.d0[1] * d[1] * _dot_sign(self.u, self.d0[0], self.u, d[0]) > 0:
            return 0
        return 1

    def cmp(self, a, b):
        ha, hb = self.key(a), self.key(b)
        if ha != hb:
            return -1 if ha < hb else 1
        c = self.rot * self.cross(a, b)
        return -1 if c > 0 else (1 if c < 0 else 0)

    def strictly_inside(self, d, d1):
        """d lies strictly between d0 and d1 (in the sense rot): = not (d along d0) and
        cmp(d, d1) < 0, with key(d1) computed once per d1."""
        c0 = self.rot * self.cross(self.d0, d)
        if c0 == 0 and self.d0[1] * d[1] * _dot_sign(self.u, self.d0[0], self.u, d[0]) > 0:
            return False                    # d along d0 (key 0, excluded)
        kd = 0 if c0 > 0 else 1
        k1 = self._k1
        if k1 is None or k1[0] is not d1:
            k1 = self._k1 = (d1, self.key(d1))
        if kd != k1[1]:
            return kd < k1[1]
        return self.rot * self.cross(d, d1) > 0


class Propagator:
    """§2.2 propagation of a backprojection from the cell C_u of a known segment T next to
    its endpoint u to the cell C_w of another segment S beside a discontinuity point w of
    S on a line <..u> (u the endpoint of the line nearest to w; Figure 7):

    1. *rotation around u* (the paper): from T's direction, turning into T's lit side
       (the side holding the whole source; T's line must miss the closed source), across
       the discontinuity lines through u in radial order, until just beside the ray u->w.
       A line through u is crossed twice per turn: below u (the viewpoint beyond u: its
       endpoints nearer the source plus u form the local structure) and above u (u not
       included; a change only for collinear runs or lines through a source end). The
       turn must not cross u's other blocking edges.
    2. *walk from u to w* (what the paper leaves out): along the open stretch (u, w) the
       viewpoint crosses every discontinuity line through two endpoints (or an endpoint
       and a source end) that meets it beyond those endpoints, unobstructed towards the
       source; each is applied in order along u->w.
    3. *turn around w* onto S: the other lines through w (further deposits on S at w) whose
       endpoints lie on the arrival side of <uv> are crossed as well.

    A *vertex link* is step 1 alone: S and T share the endpoint u, the turn from T's
    direction ends at S's direction (arriving on S's lit side) and gives S's cell next to
    u (``compute`` tries these first: no walk).

    Every update is the §2.2 rule (:func:`replace_local` on the local structures of
    :func:`sweep.local_tokens`, memoised per line: :meth:`_local_of`), and every sign is
    exact (float filters, Fraction fallback). The geometry is organised per
    discontinuity line, once per scene, from the sweep's *line records*
    (``Sweep.line_recs``: per line swept over, its endpoints nearest to p* first, its
    source end, X = the first blocking segment crossing it beyond p* not incident to
    them, n0 = how many endpoints are nearer than X -- the line's free stretch p*..X):

    * :meth:`pairs` -- the lines through two emit-side endpoints meeting the closed
      source: the records' pairs (:meth:`_pairs_from_records`; without records, from the
      radial orders around the source ends, ~k + n candidates), plus the lines through
      a source end (:meth:`_rows`, with float p* and error bounds);
    * case vi ("unobstructed from p* up to z") is "z nearer than X" (:meth:`_free_rec`:
      X's crossing height as a certified float, exact only when too close to call):
      O(1) per test, no search over the blocking segments; a walk can only cross the
      *live* lines (two endpoints nearer than X, one with a source end). Without
      records (``use_records = False``, the reference in tests) :meth:`_crossers` lists
      per line the blocking segments that may meet it and :meth:`_free_to` scans them;
    * :meth:`walks` -- step 2 for a batch of links at once: numpy over (link, live line)
      pairs (a matrix-product prefilter on both ends of the stretch, or per link the
      lines whose endpoints lie in the bounding box / angular slice the stretch allows),
      certified float tests, exact only where uncertain; the exact crossing points are
      constructed only when an update needs them. :meth:`walk` is the per-link
      all-exact reference (tests);
    * :meth:`around_many` -- step 1's lines through u: the records holding u with u
      nearer than X (:meth:`_around_rec`)."""

    use_records = True        # False: case vi from :meth:`_crossers` (tests compare)

    def __init__(self, sweep, geom):
        import numpy as np
        self.np = np
        self.sw, self.geom = sweep, geom
        sc = sweep.sc
        self.sc = sc
        P = sc.endpoints
        self.P = P
        self.S0, self.S1 = sweep.S0, sweep.S1
        self.emit = [e for e, c in enumerate(sweep.cls) if c > 0]
        self.XY = np.array(P, dtype=float).reshape(-1, 2)
        dx, dy = geom.d
        S0 = self.S0
        self.H = sc.sigma * (dx * (self.XY[:, 1] - S0[1]) - dy * (self.XY[:, 0] - S0[0]))
        blk = [sg for sg in sc.segments if sg.blocking and sweep.seg_ok[sg.id]]
        self.blk_ids = [sg.id for sg in blk]
        self.BA = np.array([sg.a for sg in blk], dtype=float).reshape(-1, 2)
        self.BB = np.array([sg.b for sg in blk], dtype=float).reshape(-1, 2)
        self.blk_inc = [[] for _ in P]          # endpoint -> rows of blocking segments
        for k, sg in enumerate(blk):
            self.blk_inc[sg.a_id].append(k)
            self.blk_inc[sg.b_id].append(k)
        self._around = {}
        self._local = {}         # (pts, src) -> the line's local structures (apply)
        self._pairs = None
        # the sweep's per-line records (Sweep.line_recs): each line's free stretch p*..X
        # gives case vi directly (no per-line search of the blocking segments)
        self._recs = getattr(sweep, "line_recs", None) if self.use_records else None
        self._rec = None
        self._emit_arr = np.array(self.emit, dtype=np.int64)
        self._hcache = {}
        self.counts = {"rotation_updates": 0, "walk_updates": 0, "w_updates": 0,
                       "exact_obstruction": 0}

    # ------------------------------------------------------------------ helpers
    def height_exact(self, p):
        return self.sc.sigma * orient2d_exact(self.S0, self.S1, p)

    def src_point(self, s):
        S0, S1 = self.S0, self.S1
        F = Fraction
        return (F(S0[0]) + s * (F(S1[0]) - F(S0[0])), F(S0[1]) + s * (F(S1[1]) - F(S0[1])))

    def clear(self, rows):
        """For each row (p_star exact, view exact, excluded endpoint ids): True iff no
        blocking segment other than those incident to the excluded endpoints meets the
        closed segment p_star-view (case vi)."""
        np = self.np
        m = len(rows)
        out = [True] * m
        if not m or not len(self.blk_ids):
            return out
        PS = np.array([(float(r[0][0]), float(r[0][1])) for r in rows])
        Z = np.array([(float(r[1][0]), float(r[1][1])) for r in rows])
        A, B = self.BA, self.BB
        n = len(A)
        step = max(1, 200000 // max(n, 1))
        for i0 in range(0, m, step):
            ps, z = PS[i0:i0 + step, None, :], Z[i0:i0 + step, None, :]
            a, b = A[None, :, :], B[None, :, :]

            def ori(p, q, r):
                l_ = (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                r_ = (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
                d_ = l_ - r_
                sure = np.abs(d_) > 1e-9 * (np.abs(l_) + np.abs(r_)) + 1e-300
                return np.where(sure, np.sign(d_), 0), sure
            o1, s1 = ori(ps, z, a)
            o2, s2 = ori(ps, z, b)
            o3, s3 = ori(a, b, ps)
            o4, s4 = ori(a, b, z)
            sep = (s1 & s2 & (o1 * o2 > 0)) | (s3 & s4 & (o3 * o4 > 0))
            hit = s1 & s2 & s3 & s4 & (o1 * o2 < 0) & (o3 * o4 < 0)
            unsure = ~sep & ~hit
            for r in range(ps.shape[0]):
                row = rows[i0 + r]
                excl = set()
                for e in row[2]:
                    excl.update(self.blk_inc[e])
                hr = np.nonzero(hit[r])[0]
                if any(int(k) not in excl for k in hr):
                    out[i0 + r] = False
                    continue
                for k in np.nonzero(unsure[r])[0].tolist():
                    if k in excl:
                        continue
                    self.counts["exact_obstruction"] += 1
                    if _crosses(tuple(A[k]), tuple(B[k]), row[0], row[1]):
                        out[i0 + r] = False
                        break
        return out

    def apply(self, pts, src, tokens, side_of, view):
        """The §2.2 update across the line through ``pts`` (endpoints between the source
        and the viewpoint, nearest to the source first; ``src`` = "source0"/"source1"
        when the line passes through that source end) for a viewpoint near ``view``
        beyond them, coming from the side ``side_of(L0, L1)`` (orientation sign)."""
        P = self.P
        key = (pts, src)
        got = self._local.get(key)
        if got is None:
            got = self._local[key] = self._local_of(pts, src)
        if not got:
            return tuple(tokens), False
        L0, L1, t1, t2, p2sign, dep = got
        side = "p2" if side_of(L0, L1) == p2sign else "p1"
        geom = self.geom

        def pos(tk, dp):
            vw = view() if callable(view) else view
            w = (Fraction(vw[0]), Fraction(vw[1]))
            return insert_index(geom, P, w, tk, dp.s_star)
        new = tuple(replace_local(list(tokens), dep, side, pos))
        return new, new != tuple(tokens)

    def _local_of(self, pts, src):
        """(L0, L1, tokens_p1, tokens_p2, p2sign, _Dep) of the line through ``pts`` (and
        the source end ``src``), or False when both sides' local structures are equal:
        :meth:`Sweep._block` + :func:`sweep.local_tokens` for a viewpoint beyond all of
        pts (same exact edge classification), with the token templates memoised per
        pattern of (edges above, edges below, marker) flags."""
        from .sweep import local_tokens
        P, sw = self.P, self.sw
        S0, S1 = self.S0, self.S1
        if src is None:
            L0, L1 = P[pts[0]], P[pts[-1]]
            domain = "all"
        else:
            S = S0 if src == "source0" else S1
            L0, L1 = (S, P[pts[0]]) if len(pts) == 1 else (P[pts[0]], P[pts[-1]])
            domain = "gt" if src == "source0" else "lt"
        o1 = orient2d(L0, L1, S1)
        p2sign = o1 if o1 != 0 else -orient2d(L0, L1, S0)
        rank = {e: i for i, e in enumerate(pts)}
        flags, coll = [], []
        marker, inc_xy = sw.marker, sw.inc_xy
        l0x, l0y = L0
        ldx, ldy = L1[0] - l0x, L1[1] - l0y
        for i, e in enumerate(pts):
            hp = hm = False
            for seg, other, oxy in inc_xy[e]:
                # = orient2d(L0, L1, oxy): its float filter inlined
                l_ = ldx * (oxy[1] - l0y)
                r_ = ldy * (oxy[0] - l0x)
                d_ = l_ - r_
                if abs(d_) > _ORIENT_BOUND * (abs(l_) + abs(r_)):
                    lr = 1 if d_ > 0 else -1
                else:
                    lr = orient2d(L0, L1, oxy)
                if lr == 0:
                    j = rank.get(other)
                    if j is not None and abs(j - i) == 1:
                        coll.append(min(i, j))
                    continue
                if lr == p2sign:
                    hp = True
                else:
                    hm = True
            flags.append((hp, hm, marker[e]))
        tkey = (tuple(flags), frozenset(coll), domain)
        tt = _LOCAL.get(tkey)
        if tt is None:
            info = [(j, f[0], f[1], f[2]) for j, f in enumerate(flags)]
            cl = set(coll)
            t1 = local_tokens(info, cl, "p1", domain, "S" if src else None)
            t2 = local_tokens(info, cl, "p2", domain, "S" if src else None)
            tt = _LOCAL[tkey] = (t1, t2) if t1 != t2 else False
        if not tt:
            return False

        def lab(x):
            return None if x is None else (src if x == "S" else pts[x])
        t1 = tuple((k_, lab(x)) for k_, x in tt[0])
        t2 = tuple((k_, lab(x)) for k_, x in tt[1])
        s_star = None if src is None else (0 if src == "source0" else 1)
        tag = (src, pts[-1]) if src else (pts[0], pts[-1])
        return L0, L1, t1, t2, p2sign, _Dep(tag, pts, t1, t2, s_star, (L0, L1, S0, S1))

    # --------------------------------------------------------- lines through u
    def around(self, u):
        """Discontinuity-line crossings of a viewpoint turning around endpoint u:
        [(direction (p, sgn), pts, src)], unobstructed ones only (cached per u)."""
        if u not in self._around:
            self.around_many([u])
        return self._around[u]

    def around_many(self, us):
        """:meth:`around` for several endpoints at once: the obstruction tests (case vi,
        p*-u against every blocking segment) of all their lines in one certified float
        pass (p* = the line's source point as a float with an error bound), exact
        rationals only for the undecided (segment, line) pairs."""
        todo = [u for u in dict.fromkeys(us) if u not in self._around]
        if not todo:
            return
        if self._recs is not None:
            for u in todo:
                self._around[u] = self._around_rec(u)
            return
        np = self.np
        specs = []                   # (u, item, ps float, eps, excl pts, src, above0)
        for u in todo:
            for item, psf, eps_, excl, src, a0 in self._around_lines(u):
                specs.append((u, item, psf, eps_, excl, src, a0))
        res = {u: [] for u in todo}
        if specs:
            rows = [self._row_of(sp[0], sp[5], sp[6]) for sp in specs]
            self._rows()
            if len(self.blk_ids):
                self._crossers(rows)
            S0, S1 = self.S0, self.S1
            eH = self._eH if hasattr(self, "_eH") else 0.0
            for (u, item, psf, eps_, excl_pts, src, a0), r in zip(specs, rows):
                if len(self.blk_ids):
                    def exact_ps_z(u=u, src=src, a0=a0):
                        up = self.P[u]
                        if src:
                            ps = self.src_point(0 if src == "source0" else 1)
                        else:
                            from ..predicates import line_source_param_exact
                            ps = self.src_point(line_source_param_exact(up, self.P[a0], S0, S1))
                        return ps, (Fraction(up[0]), Fraction(up[1]))
                    if not self._free_to(r, float(self.H[u]), eH, excl_pts, exact_ps_z):
                        continue
                res[u].extend(item)
        for u in todo:
            self._around[u] = res[u]

    def _around_rec(self, u):
        """:meth:`around` from the sweep's line records: every line through u is one
        record (its endpoints nearest to p* first, its source end); p*-u is free (case vi)
        iff u is nearer to p* than the record's X."""
        P = self.P
        t = self._rec_tables()
        recs, row_rec = self._recs, t["row_rec_l"]
        self._partners(u)
        rows = self._prow[self._poff[u]:self._poff[u + 1]]
        k = self._epos.get(u)
        if k is not None:
            nP, nE = self._rw["nP"], len(self.emit)
            rows = rows + [nP + k, nP + nE + k]
        out = []
        seen = set()
        for r in rows:
            ri = row_rec[r]
            if ri < 0 or ri in seen:
                continue
            seen.add(ri)
            pts, src, _, n0 = recs[ri]
            j = pts.index(u)
            if j >= n0:
                continue
            above = pts[:j]
            if above:
                d_up = (P[above[0]], 1)
            elif j + 1 < len(pts):
                d_up = (P[pts[j + 1]], -1)
            else:
                d_up = (self.S0 if src == "source0" else self.S1, 1)
            if above or src:
                out.append(((d_up[0], -d_up[1]), tuple(above) + (u,), src))
            if len(above) >= 2 or (above and src):
                out.append((d_up, tuple(above), src))
        return out

    def _rec_tables(self):
        """Index the sweep's line records: per row of :meth:`_rows`, the record of its
        line, X's row among the blocking segments (-1: none) and the float height of
        X's crossing with the line (error bound, certified flag), as :meth:`_crossers`
        computes it for every crossing segment; ``live``: the rows a walk can cross."""
        if self._rec is not None:
            return self._rec
        np = self.np
        rw = self._rows()
        recs = self._recs
        nP, nR = rw["nP"], len(rw["RH"])
        nE = len(self.emit)
        row_rec = np.full(nR, -1, np.int64)
        if recs:
            lens, flat, off, pts_t, src_t, x_t, n0_t = self._rec_flat()
            s0m = np.zeros(len(recs), bool)
            s1m = np.zeros(len(recs), bool)
            nz = [i for i, s_ in enumerate(src_t) if s_ is not None]
            s0m[[i for i in nz if src_t[i] == "source0"]] = True
            s1m[[i for i in nz if src_t[i] == "source1"]] = True
            # pair rows: their records (pairs() built from the records)
            row_rec[:nP] = self._pair_rid
            # source rows: every endpoint of a record through a source end
            epos = np.full(len(self.P), -1, np.int64)
            epos[self._emit_arr] = np.arange(nE)
            rid = np.repeat(np.arange(len(recs)), lens)
            for m_, base in ((s0m, nP), (s1m, nP + nE)):
                sel = m_[rid]
                e_pos = epos[flat[sel]]
                g = e_pos >= 0
                row_rec[base + e_pos[g]] = rid[sel][g]
            seg2blk = np.full(len(self.sc.segments) + 1, -1, np.int64)
            seg2blk[np.array(self.blk_ids, np.int64)] = np.arange(len(self.blk_ids))
            rec_x = np.append(seg2blk[np.array(x_t, np.int64)], -1)   # -1 -> last = -1
            n0 = np.append(np.array(n0_t, np.int64), 0)
            srcr = np.append(s0m | s1m, False)
        else:
            rec_x = np.array([-1], np.int64)
            n0 = np.array([0], np.int64)
            srcr = np.array([False])
        Xk = rec_x[row_rec]                       # row_rec = -1 -> the trailing -1
        # rows a walk can cross at all: beyond two endpoints (one and a source end)
        # and nearer than X, i.e. with that many endpoints nearer than X
        live = (n0[row_rec] >= np.where(srcr[row_rec], 1, 2)) | (row_rec < 0)
        hc = np.full(nR, np.nan)
        ehc = np.full(nR, np.nan)
        cert = np.zeros(nR, bool)
        # X's crossing height, for the live rows (the only ones walks test; elsewhere
        # cert = False: exact)
        sel = np.nonzero((Xk >= 0) & live)[0]
        if len(sel):
            eH = self._eH
            dx, dy = self.geom.d
            S0 = self.S0
            sg = self.sc.sigma
            k = Xk[sel]
            Ak, Bk = self.BA[k], self.BB[k]
            BHa = sg * (dx * (Ak[:, 1] - S0[1]) - dy * (Ak[:, 0] - S0[0]))
            BHb = sg * (dx * (Bk[:, 1] - S0[1]) - dy * (Bk[:, 0] - S0[0]))
            pa, pb = rw["RA"][sel], rw["RB"][sel]
            oa, ob, ea, eb = _end_orients(pa, pb, Ak, Bk)
            c = (np.abs(oa) > ea) & (np.abs(ob) > eb) & (oa * ob < 0)
            with np.errstate(divide="ignore", invalid="ignore"):
                tau = oa / (oa - ob)
                et = (ea * np.abs(1 - tau) + eb * np.abs(tau)) / (np.abs(oa - ob) - ea - eb) \
                    + 4 * _EPS
                dHb = BHb - BHa
                h_ = BHa + tau * dHb
                eh_ = et * np.abs(dHb) + 3 * eH
            c &= np.isfinite(h_) & np.isfinite(eh_) & (eh_ >= 0)
            hc[sel] = np.where(c, h_, np.nan)
            ehc[sel] = np.where(c, eh_, np.nan)
            cert[sel] = c
        with np.errstate(invalid="ignore"):
            hmin = np.where(cert & (hc - ehc > 0), hc + ehc, np.inf)
        self._rec = dict(row_rec=row_rec, row_rec_l=row_rec.tolist(), Xk=Xk, Xk_l=Xk.tolist(),
                         hc_l=hc.tolist(), ehc_l=ehc.tolist(), cert_l=cert.tolist(), hc=hc, ehc=ehc, cert=cert, hmin=hmin,
                         mem={}, live=live, live_idx=np.nonzero(live)[0])
        return self._rec

    def _rec_members(self, r):
        """:meth:`_line_members` from the record of row r's line (None: no record)."""
        t = self._rec
        got = t["mem"].get(r)
        if got is None:
            ri = int(t["row_rec"][r])
            if ri < 0:
                return None
            pts, src = self._recs[ri][0], self._recs[ri][1]
            got = t["mem"][r] = ([(self._hex(e), e) for e in pts], src)
        return got

    def _free_rec(self, r, hz, ehz, exact_ps_z):
        """Case vi from the record of row r's line: the closed segment p*-z (z the line's
        point at height hz, float with error bound ehz, beyond every endpoint of the line
        it is compared with and at none of them) meets no blocking segment iff z is
        nearer to p* than X (the first blocking segment crossing the line)."""
        t = self._rec
        k = t["Xk_l"][r]
        if k < 0:
            return True
        if t["cert_l"][r]:
            hc, ehc = t["hc_l"][r], t["ehc_l"][r]
            if hc + ehc < 0 or hc - ehc > hz + ehz:
                return True
            if hc - ehc > 0 and hc + ehc < hz - ehz:
                return False
        ps, z = exact_ps_z()
        self.counts["exact_obstruction"] += 1
        return not _crosses(tuple(self.BA[k]), tuple(self.BB[k]), ps, z)

    def _around_lines(self, u):
        """The lines through u (and one more emit-side endpoint or a source end) meeting
        the closed source, grouped by line: [(crossings, p* float, its error bound,
        endpoints excluded from the obstruction test, src, nearest endpoint)]."""
        np = self.np
        P, S0, S1 = self.P, self.S0, self.S1
        up = P[u]
        hu = self.H[u]
        groups = []          # (members, src)
        # the other endpoints e whose line with u meets the closed source: u's partners
        # in pairs() (ascending ids), each with the source end the line passes through
        keep, srcs = [], []
        for e in self._partners(u):
            a_ = orient2d(up, P[e], S0)
            b_ = orient2d(up, P[e], S1)
            keep.append(e)
            srcs.append("source0" if a_ == 0 else ("source1" if b_ == 0 else None))
        if keep:
            # group collinear ones (same line through u): sort by the "up" direction angle
            if keep:
                K = np.array(keep)
                dxs = self.XY[K, 0] - up[0]
                dys = self.XY[K, 1] - up[1]
                flip = np.where(self.H[K] > hu, -1.0, 1.0)
                ddx, ddy = self.geom.d
                along = (dxs * ddx + dys * ddy) * flip
                downh = -(self.H[K] - hu) * flip
                ang = np.arctan2(downh, along)
                order = np.argsort(ang, kind="stable").tolist()
                cur = None
                for idx in order:
                    e = keep[idx]
                    if cur is not None and abs(ang[idx] - cur[2]) < 1e-9 and \
                            orient2d(up, P[cur[0][0]], P[e]) == 0:
                        cur[0].append(e)
                        continue
                    cur = [[e], srcs[idx], ang[idx]]
                    groups.append(cur)
        have = {g[1] for g in groups if g[1]}
        for s in ("source0", "source1"):
            if s not in have:
                groups.append([[], s, None])
        out = []
        dd = self.geom.d
        mag = abs(S0[0]) + abs(S0[1]) + abs(S1[0]) + abs(S1[1])
        from ..predicates import line_source_param
        for members, src, _ in groups:
            above = sorted([e for e in members if self.H[e] < hu or
                            (abs(self.H[e] - hu) < 1e-9 * (abs(hu) + 1) and
                             self._hex(e) < self._hex(u))],
                           key=self._hex)
            below = [e for e in members if e not in above]
            if above:
                d_up = (P[above[0]], 1)
            elif below:
                d_up = (P[below[0]], -1)
            else:
                d_up = (S0 if src == "source0" else S1, 1)
            item = []
            if above or src:
                item.append(((d_up[0], -d_up[1]), tuple(above) + (u,), src))
            if len(above) >= 2 or (above and src):
                item.append((d_up, tuple(above), src))
            if not item:
                continue
            if src:
                psf, eps_ = (S0 if src == "source0" else S1), 0.0
                a0 = None
            else:
                a0 = above[0]
                sv, es = line_source_param(up, P[a0], S0, S1)
                psf = (S0[0] + sv * dd[0], S0[1] + sv * dd[1])
                eps_ = (es + 4 * _EPS * abs(sv)) * (abs(dd[0]) + abs(dd[1])) + 4 * _EPS * mag
            out.append((item, psf, eps_, tuple(above) + (u,), src, a0))
        return out

    # ------------------------------------------------------ the walk from u to w
    def pairs(self):
        """All lines through two emit-side endpoints meeting the closed source, as arrays
        of endpoint ids (I < J, sorted by (I, J)).

        Around a source end S, orient(i, j, S) is the sign of the angle from i to j seen
        from S, so line ij meets the closed source iff the radial orders of i and j around
        source0 and around source1 are not strictly the same (the sweep's swap pairs
        plus the lines through a source end). Candidates: with the endpoints sorted by
        their float angle around source0, the pairs (i, j) whose angles around source1
        are inverted or within 1e-9 rad (either order), enumerated in windows bounded by
        a suffix minimum -- about k + n pairs where k is the number of such lines, not
        n^2; each candidate is then decided by the orientation filter (exact when
        uncertain)."""
        if self._pairs is not None:
            return self._pairs
        np = self.np
        if self._recs is not None:
            return self._pairs_from_records()
        E = np.array(self.emit, dtype=np.int64)
        n = len(E)
        X = self.XY[E].reshape(-1, 2)
        S0, S1 = self.S0, self.S1
        dx, dy = self.geom.d
        dn = math.hypot(dx, dy)
        sig = self.sc.sigma
        m = 1e-9

        def ang(S):
            vx, vy = X[:, 0] - S[0], X[:, 1] - S[1]
            return np.arctan2(sig * (dx * vy - dy * vx) / dn, (dx * vx + dy * vy) / dn)
        t0, t1 = ang(S0), ang(S1)
        order = np.argsort(t0, kind="stable")
        t0s, t1s = t0[order], t1[order]
        Is, Js = [], []
        if n >= 2:
            sufmin = np.minimum.accumulate(t1s[::-1])[::-1]
            R = np.maximum(np.searchsorted(sufmin, t1s + m, side="right"),
                           np.searchsorted(t0s, t0s + m, side="right")) - 1
            lens = np.maximum(R - np.arange(n), 0)
            csum = np.concatenate([[0], np.cumsum(lens)])
            chunk = 4_000_000
            i0 = 0
            while i0 < n:
                # rows i0..i1 with about ``chunk`` candidates
                i1 = int(np.searchsorted(csum, csum[i0] + chunk, side="right"))
                i1 = min(n, max(i1 - 1, i0 + 1))
                ln = lens[i0:i1]
                tot = int(ln.sum())
                if tot:
                    ii = np.repeat(np.arange(i0, i1), ln)
                    st = np.repeat(csum[i0:i1] - csum[i0], ln)
                    jj = ii + 1 + (np.arange(tot) - st)
                    c = (t1s[jj] <= t1s[ii] + m) | (t0s[jj] <= t0s[ii] + m)
                    Is.append(order[ii[c]])
                    Js.append(order[jj[c]])
                i0 = i1
        if Is:
            I = np.concatenate(Is)
            J = np.concatenate(Js)
        else:
            I = J = np.zeros(0, np.int64)
        I, J = np.minimum(I, J), np.maximum(I, J)

        def ori(S):
            l_ = (X[J, 0] - X[I, 0]) * (S[1] - X[I, 1])
            r_ = (X[J, 1] - X[I, 1]) * (S[0] - X[I, 0])
            d_ = l_ - r_
            sure = np.abs(d_) > 8 * _EPS * (np.abs(l_) + np.abs(r_))
            return np.where(sure, np.sign(d_), 2)
        A, Bs = ori(S0), ori(S1)
        bad = (A != 2) & (Bs != 2) & (A * Bs > 0)
        keep = np.nonzero(~bad)[0]
        unsure = keep[(A[keep] == 2) | (Bs[keep] == 2)]
        drop = []
        for k in unsure.tolist():
            a_ = orient2d(tuple(X[I[k]]), tuple(X[J[k]]), S0)
            b_ = orient2d(tuple(X[I[k]]), tuple(X[J[k]]), S1)
            if a_ * b_ > 0 or (a_ == 0 and b_ == 0):
                drop.append(k)
        if drop:
            keep = np.setdiff1d(keep, np.array(drop))
        I, J = I[keep], J[keep]
        srt = np.lexsort((J, I))
        self._pairs = (E[I[srt]], E[J[srt]])
        return self._pairs

    def _rec_flat(self):
        """The sweep's records as arrays: lengths, flat endpoint ids, offsets, and the
        per-record tuples (pts, src, X, n0)."""
        got = getattr(self, "_rflat", None)
        if got is None:
            import itertools
            np = self.np
            recs = self._recs
            pts_t, src_t, x_t, n0_t = zip(*recs) if recs else ((), (), (), ())
            lens = np.fromiter(map(len, pts_t), np.int64, count=len(recs))
            flat = np.fromiter(itertools.chain.from_iterable(pts_t), np.int64,
                               count=int(lens.sum()))
            off = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
            got = self._rflat = (lens, flat, off, pts_t, src_t, x_t, n0_t)
        return got

    def _pairs_from_records(self):
        """:meth:`pairs` from the sweep's line records: the sweep swept over every line
        through two emit-side endpoints that meets the closed source (swap events
        inside it, Steps 2 / 4 at its ends), each once, as one record listing all the
        line's endpoints: its pairs are the line's pairs (tests compare with the test of
        all n (n - 1) / 2 pairs). Also keeps each pair's record (``_pair_rid``)."""
        np = self.np
        lens, flat, off, pts_t = self._rec_flat()[:4]
        two = np.nonzero(lens == 2)[0]
        Is, Js, Rs = [flat[off[two]]], [flat[off[two] + 1]], [two]
        for ri in np.nonzero(lens > 2)[0].tolist():
            pts = pts_t[ri]
            m = len(pts)
            a = [pts[i] for i in range(m) for j in range(i + 1, m)]
            b = [pts[j] for i in range(m) for j in range(i + 1, m)]
            Is.append(np.array(a, np.int64))
            Js.append(np.array(b, np.int64))
            Rs.append(np.full(len(a), ri, np.int64))
        I, J, R = np.concatenate(Is), np.concatenate(Js), np.concatenate(Rs)
        I, J = np.minimum(I, J), np.maximum(I, J)
        srt = np.argsort(I * (len(self.P) + 1) + J, kind="stable")     # by (I, J)
        self._pairs = (I[srt], J[srt])
        self._pair_rid = R[srt]
        return self._pairs

    def _pairs_bruteforce(self):
        """:meth:`pairs` by testing all n (n - 1) / 2 pairs (the reference in tests)."""
        np = self.np
        E = np.array(self.emit, dtype=np.int64)
        n = len(E)
        I, J = np.triu_indices(n, 1)
        X = self.XY[E]
        keep = []
        for k in range(len(I)):
            a_ = orient2d(tuple(X[I[k]]), tuple(X[J[k]]), self.S0)
            b_ = orient2d(tuple(X[I[k]]), tuple(X[J[k]]), self.S1)
            if not (a_ * b_ > 0 or (a_ == 0 and b_ == 0)):
                keep.append(k)
        keep = np.array(keep, dtype=np.int64)
        return (E[I[keep]], E[J[keep]]) if len(keep) else (E[:0], E[:0])

    def walk(self, u, vpt, w):
        """Discontinuity lines crossing the open stretch (u, w) beyond their endpoints and
        unobstructed towards the source, in order along u->w: [(t, pts, src, z)]."""
        np = self.np
        P = self.P
        up = P[u]
        wf = (float(w[0]), float(w[1]))
        I, J = self.pairs()
        XY, H = self.XY, self.H
        S0, S1 = self.S0, self.S1
        # lines through two endpoints, and through a source end and one endpoint
        E = np.array(self.emit, dtype=np.int64)
        hits = []
        for kind in ("pair", "source0", "source1"):
            if kind == "pair":
                Ai, Bj = XY[I], XY[J]
                hmax = np.maximum(H[I], H[J])
            else:
                S = S0 if kind == "source0" else S1
                Bj = XY[E]
                Ai = np.broadcast_to(np.array(S, dtype=float), Bj.shape)
                hmax = H[E]
            if not len(Bj):
                continue

            def ori(p):
                l_ = (Bj[:, 0] - Ai[:, 0]) * (p[1] - Ai[:, 1])
                r_ = (Bj[:, 1] - Ai[:, 1]) * (p[0] - Ai[:, 0])
                d_ = l_ - r_
                return d_, 1e-9 * (np.abs(l_) + np.abs(r_)) + 1e-300
            ou, eu = ori(up)
            ow, ew = ori(wf)
            sure_sep = (np.abs(ou) > eu) & (np.abs(ow) > ew) & (ou * ow < 0)
            maybe = ~((np.abs(ou) > eu) & (np.abs(ow) > ew) & (ou * ow > 0))
            with np.errstate(divide="ignore", invalid="ignore"):
                t = ou / (ou - ow)
            hz = H[u] + t * (self._hf(wf) - H[u])
            beyond = hz > hmax + 1e-9 * (np.abs(hz) + np.abs(hmax) + 1)
            near = np.abs(hz - hmax) <= 1e-9 * (np.abs(hz) + np.abs(hmax) + 1)
            sel = np.nonzero(maybe & (~sure_sep | beyond | near))[0]
            if len(sel) and len(self.BA):
                # float pre-filter: drop lines certainly crossed properly by a blocking
                # segment between their source point and the crossing (case vi)
                if kind == "pair":
                    a0, b0 = Ai[sel], Bj[sel]
                    dd = np.array(self.geom.d)
                    oa = (b0[:, 0] - a0[:, 0]) * (S0[1] - a0[:, 1]) - \
                        (b0[:, 1] - a0[:, 1]) * (S0[0] - a0[:, 0])
                    ob = (b0[:, 0] - a0[:, 0]) * (S1[1] - a0[:, 1]) - \
                        (b0[:, 1] - a0[:, 1]) * (S1[0] - a0[:, 0])
                    with np.errstate(divide="ignore", invalid="ignore"):
                        sst = oa / (oa - ob)
                    PSf = np.array(S0)[None, :] + sst[:, None] * dd[None, :]
                else:
                    PSf = Ai[sel]
                tz = t[sel]
                Zf = np.array(up)[None, :] + tz[:, None] * (np.array(wf) - np.array(up))[None, :]
                good = np.isfinite(PSf).all(axis=1) & np.isfinite(Zf).all(axis=1)
                blocked = self._surely_blocked(PSf, Zf) & good
                sel = sel[~blocked]
            for k in sel.tolist():
                if kind == "pair":
                    a, b = int(I[k]), int(J[k])
                    pa, pb = P[a], P[b]
                else:
                    a, b = kind, int(E[k])
                    pa, pb = (S0 if kind == "source0" else S1), P[b]
                oU = orient2d_exact(pa, pb, up)
                oW = orient2d_exact(pa, pb, w)
                if not (oU * oW < 0):
                    continue
                tt = oU / (oU - oW)
                z = (Fraction(up[0]) + tt * (w[0] - Fraction(up[0])),
                     Fraction(up[1]) + tt * (w[1] - Fraction(up[1])))
                hz_ = self.height_exact(z)
                if kind == "pair":
                    if not (self.height_exact(pa) < hz_ and self.height_exact(pb) < hz_):
                        continue
                elif not self.height_exact(pb) < hz_:
                    continue
                hits.append((tt, pa, pb, z, hz_))
        # full member list per line, dedupe
        seen = {}
        for tt, pa, pb, z, hz_ in hits:
            mem = []
            src = None
            for e in self.emit:
                if orient2d(pa, pb, P[e]) == 0:
                    he = self.height_exact(P[e])
                    if he < hz_:
                        mem.append((he, e))
            for s, S in (("source0", S0), ("source1", S1)):
                if orient2d(pa, pb, S) == 0:
                    src = s
            mem.sort()
            pts = tuple(e for _, e in mem)
            if not (len(pts) >= 2 or (pts and src)):
                continue
            key = (pts, src)
            if key not in seen:
                seen[key] = (tt, pts, src, z)
        items = sorted(seen.values(), key=lambda x: x[0])
        rows = []
        for tt, pts, src, z in items:
            if src:
                ps = self.src_point(0 if src == "source0" else 1)
            else:
                from ..predicates import line_source_param_exact
                ps = self.src_point(line_source_param_exact(P[pts[0]], P[pts[-1]], S0, S1))
            rows.append((ps, z, pts))
        ok = self.clear(rows)
        return [it for it, g in zip(items, ok) if g]

    def _surely_blocked(self, PS, Z):
        """Rows (float p*, z) certainly crossed properly by some blocking segment."""
        np = self.np
        m = len(PS)
        out = np.zeros(m, dtype=bool)
        A, B = self.BA, self.BB
        n = len(A)
        step = max(1, 200000 // max(n, 1))
        for i0 in range(0, m, step):
            ps, z = PS[i0:i0 + step, None, :], Z[i0:i0 + step, None, :]
            a, b = A[None, :, :], B[None, :, :]

            def ori(p, q, r):
                l_ = (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                r_ = (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
                d_ = l_ - r_
                return d_, np.abs(d_) > 1e-7 * (np.abs(l_) + np.abs(r_)) + 1e-300
            with np.errstate(invalid="ignore", over="ignore"):
                o1, s1 = ori(ps, z, a)
                o2, s2 = ori(ps, z, b)
                o3, s3 = ori(a, b, ps)
                o4, s4 = ori(a, b, z)
                hit = s1 & s2 & s3 & s4 & (o1 * o2 < 0) & (o3 * o4 < 0)
            out[i0:i0 + step] = hit.any(axis=1)
        return out

    def _hf(self, p):
        dx, dy = self.geom.d
        S0 = self.S0
        return self.sc.sigma * (dx * (p[1] - S0[1]) - dy * (p[0] - S0[0]))

    # ------------------------------------------- the walk, batched over many links
    def _rows(self):
        """The candidate lines of every walk, once per scene: one row per pair of
        :meth:`pairs`, then (source0, e) and (source1, e) for every emit-side endpoint e
        (the order of :meth:`walk`). Arrays: first point RA, second point RB (float),
        RH = the larger height of the row's endpoints, ra / rb endpoint ids (ra = -1 for
        a source end), rk = 0 pair / 1 source0 / 2 source1; plus float source points
        PS with absolute error bounds ePS (the line's meeting point with the source)."""
        if getattr(self, "_rw", None) is not None:
            return self._rw
        np = self.np
        I, J = self.pairs()
        E = np.array(self.emit, dtype=np.int64)
        XY, H = self.XY, self.H
        S0, S1 = self.S0, self.S1
        nP, nE = len(I), len(E)
        ra = np.concatenate([I, -np.ones(2 * nE, np.int64)])
        rb = np.concatenate([J, E, E])
        rk = np.concatenate([np.zeros(nP, np.int64), np.ones(nE, np.int64),
                             np.full(nE, 2, np.int64)])
        RA = np.concatenate([XY[I], np.broadcast_to(np.array(S0, float), (nE, 2)),
                             np.broadcast_to(np.array(S1, float), (nE, 2))]).reshape(-1, 2)
        RB = XY[rb].reshape(-1, 2)
        RH = np.concatenate([np.maximum(H[I], H[J]), H[E], H[E]])
        dd = np.array(self.geom.d, float)
        # float height errors: H = sig * d x (p - S0), |error| <= eH for every point used
        ext = np.abs(XY).max() if len(XY) else 0.0
        ext = max(ext, np.abs(np.array([S0, S1], float)).max())
        self._eH = 16 * _EPS * (abs(dd[0]) + abs(dd[1])) * (2 * ext + 1e-300)
        # PS, ePS: built on first use (:meth:`_rows_ps`; only the crosser search needs them)
        self._rw = dict(RA=RA, RB=RB, RH=RH, ra=ra, rb=rb, rk=rk, nP=nP)
        self._kN = len(self.P) + 1
        self._pkeys = I * self._kN + J              # sorted: pairs() is sorted by (I, J)
        self._epos = {e: k for k, e in enumerate(self.emit)}
        self._members = {}
        return self._rw

    def _rows_ps(self):
        """:meth:`_rows`' float source points PS of the rows (the line's meeting point
        with the source) with absolute error bounds ePS, built once."""
        rw = self._rows()
        if "PS" in rw:
            return rw
        np = self.np
        I, J = self.pairs()
        XY = self.XY
        S0, S1 = self.S0, self.S1
        nP, nE = len(I), len(self.emit)
        RA = rw["RA"]
        # source points of the pair lines: p* = S0 + s d, s = oa / (oa - ob)
        a0, b0 = XY[I], XY[J]
        ex, ey = b0[:, 0] - a0[:, 0], b0[:, 1] - a0[:, 1]
        l0, r0 = ex * (S0[1] - a0[:, 1]), ey * (S0[0] - a0[:, 0])
        l1, r1 = ex * (S1[1] - a0[:, 1]), ey * (S1[0] - a0[:, 0])
        oa, ob = l0 - r0, l1 - r1
        ea = _ORIENT_BOUND * (np.abs(l0) + np.abs(r0))
        eb = _ORIENT_BOUND * (np.abs(l1) + np.abs(r1))
        den = np.abs(oa - ob)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = oa / (oa - ob)
            es = (ea * np.abs(1 - s) + eb * np.abs(s)) / (den - ea - eb) + 4 * _EPS
        es = np.where(den > 2 * (ea + eb), es, np.inf)
        dd = np.array(self.geom.d, float)
        PSp = np.array(S0, float)[None, :] + s[:, None] * dd[None, :]
        mag = np.abs(S0[0]) + np.abs(S0[1]) + np.abs(S1[0]) + np.abs(S1[1])
        ePSp = es * (abs(dd[0]) + abs(dd[1])) + 4 * _EPS * mag
        rw["PS"] = np.concatenate([PSp.reshape(-1, 2), RA[nP:]]).reshape(-1, 2)
        rw["ePS"] = np.concatenate([ePSp, np.zeros(2 * nE)])
        return rw

    def _partners(self, u):
        """Endpoints e with a row (u, e) in :meth:`pairs`, ascending."""
        np = self.np
        if not hasattr(self, "_poff"):
            I, J = self.pairs()
            # sorted by (end, other): pairs() is sorted by (I, J) with I < J, so a stable
            # sort by end of [(J, I) rows, then (I, J) rows] keeps, per end e, the partners
            # below e (ascending) before those above it (ascending)
            ends = np.concatenate([J, I])
            oth = np.concatenate([I, J])
            o = np.argsort(ends, kind="stable")
            self._poth = oth[o].tolist()
            self._prow = np.concatenate([np.arange(len(I)), np.arange(len(I))])[o].tolist()
            self._poff = np.searchsorted(ends[o], np.arange(len(self.P) + 1)).tolist()
        return self._poth[self._poff[u]:self._poff[u + 1]]

    def _row_of(self, u, src, a0):
        """Row of :meth:`_rows` holding the line through u and a0 (an emit-side endpoint)
        or through u and the source end ``src``."""
        np = self.np
        rw = self._rows()
        if src is not None and a0 is None:
            k = self._epos[u]
            return rw["nP"] + k + (len(self.emit) if src == "source1" else 0)
        a, b = (a0, u) if a0 < u else (u, a0)
        key = a * self._kN + b
        r = int(np.searchsorted(self._pkeys, key))
        assert r < len(self._pkeys) and self._pkeys[r] == key, "line not among the pairs"
        return r

    def _line_members(self, r):
        """(members sorted by exact height [(h, e)], source end or None) of row r's line:
        the emit-side endpoints exactly on it, and the source end it passes through
        (cached per row; float filter, exact orientation when uncertain)."""
        got = self._members.get(r)
        if got is not None:
            return got
        np = self.np
        rw = self._rw
        P, S0, S1 = self.P, self.S0, self.S1
        k = int(rw["rk"][r])
        pb = P[int(rw["rb"][r])]
        pa = P[int(rw["ra"][r])] if k == 0 else (S0 if k == 1 else S1)
        E = self._emit_arr
        X = self.XY[E]
        l_ = (pb[0] - pa[0]) * (X[:, 1] - pa[1])
        r_ = (pb[1] - pa[1]) * (X[:, 0] - pa[0])
        d_ = l_ - r_
        cand = np.nonzero(np.abs(d_) <= _ORIENT_BOUND * (np.abs(l_) + np.abs(r_)))[0]
        mem = []
        for i in cand.tolist():
            e = int(E[i])
            if orient2d(pa, pb, P[e]) == 0:
                mem.append((self._hex(e), e))
        mem.sort()
        src = None
        for s, S in (("source0", S0), ("source1", S1)):
            if orient2d(pa, pb, S) == 0:
                src = s
        got = self._members[r] = (mem, src)
        return got

    def _hex(self, e):
        """Exact height of endpoint e (cached)."""
        c = self._hcache.get(e)
        if c is None:
            c = self._hcache[e] = self.height_exact(self.P[e])
        return c

    def walks(self, queries):
        """:meth:`walk` for many links at once: ``queries`` = [(u, vpt, w)] (w exact).
        Same lines, same order, same exactness: the crossing test (the line separates u
        and w strictly), the "beyond" test (the crossing z is farther from the source
        line than the line's endpoints) and the obstruction test (case vi: a blocking
        segment meets p*-z) are decided by float determinants with forward error bounds
        (the bounds include the errors of the constructed points z and p*), over all
        (link, line) pairs with numpy; only the uncertain ones are decided with exact
        rationals, as :meth:`walk` does for every candidate."""
        np = self.np
        rw = self._rows()
        RA, RB, RH, rk = rw["RA"], rw["RB"], rw["RH"], rw["rk"]
        m = len(RH)
        out = [[] for _ in queries]
        if not m or not queries:
            return out
        P, H, eH = self.P, self.H, self._eH
        nq = len(queries)
        U = np.array([P[q[0]] for q in queries], float).reshape(-1, 2)
        W = np.array([q[2].f if isinstance(q[2], LazyPoint) else (float(q[2][0]), float(q[2][1]))
                      for q in queries], float).reshape(-1, 2)
        UI = np.array([q[0] for q in queries], np.int64)
        HU = H[UI]
        dx_, dy_ = self.geom.d
        # = self._hf(w) per row (the same float operations, elementwise)
        HW = self.sc.sigma * (dx_ * (W[:, 1] - self.S0[1]) - dy_ * (W[:, 0] - self.S0[0]))
        self._wq = [(q[0], float(hw)) for q, hw in zip(queries, HW)]
        if "ex" not in rw:
            rw["ex"], rw["ey"] = RB[:, 0] - RA[:, 0], RB[:, 1] - RA[:, 1]
            rw["aex"] = np.abs(rw["ex"]) + np.abs(rw["ey"])
        ex, ey, aex = rw["ex"], rw["ey"], rw["aex"]
        # with the sweep's records only the live lines can be crossed (_rec_tables)
        m_eff = len(self._rec_tables()["live_idx"]) if self._recs is not None else m
        step = max(1, 1_000_000 // max(m_eff, 1))
        cand = []              # (query, row, t float, et, sure) in (query, row) order
        if m_eff > self.walk_dense_rows:
            # many lines: per link, only the lines with both endpoints in the bounding
            # box of (source, u, w) can cross (u, w) beyond them (they lie on p*-z)
            cand = self._walk_sparse(U, W, UI, HU, HW, ex, ey, aex)
            nq_dense = 0
        else:
            nq_dense = nq
        if nq_dense:
            for q0 in range(0, nq_dense, step):
                q1 = min(nq, q0 + step)
                qi, ri = self._walk_dense(U[q0:q1], W[q0:q1])
                if len(qi):
                    cand.append(self._walk_pairs(qi + q0, ri, U, W, UI, HU, HW, ex, ey, aex))
        if not cand:
            return out
        qi = np.concatenate([c[0] for c in cand])
        ri = np.concatenate([c[1] for c in cand])
        tf = np.concatenate([c[2] for c in cand])
        etf = np.concatenate([c[3] for c in cand])
        sure = np.concatenate([c[4] for c in cand])
        # obstruction pre-filter: a certain proper crossing of the line by a blocking
        # segment between p* and z (per line, :meth:`_crossers`) hides z
        if self._recs is not None:
            hmin_r = self._rec_tables()["hmin"][ri]
        else:
            self._crossers(ri)
            hmin_r = self._hmin[ri]
        with np.errstate(invalid="ignore"):
            hzq = HU[qi] + tf * (HW[qi] - HU[qi])
            ehq = etf * np.abs(HW[qi] - HU[qi]) + 3 * eH
            blocked = sure & (hmin_r < hzq - ehq)
        keepm = ~blocked
        qi, ri, tf, etf, sure = qi[keepm], ri[keepm], tf[keepm], etf[keepm], sure[keepm]
        S0, S1 = self.S0, self.S1
        F = Fraction
        ra_, rb_ = rw["ra"], rw["rb"]

        def line_pts(r):
            k = int(rk[r])
            pb = P[int(rb_[r])]
            return (P[int(ra_[r])] if k == 0 else (S0 if k == 1 else S1)), pb

        def exact_tz(q, r):
            u, _, w = queries[q]
            w = exact_point(w)
            up = P[u]
            pa, pb = line_pts(r)
            oU = orient2d_exact(pa, pb, up)
            oW = orient2d_exact(pa, pb, w)
            if not (oU * oW < 0):
                return None
            tt = oU / (oU - oW)
            return tt, (F(up[0]) + tt * (w[0] - F(up[0])), F(up[1]) + tt * (w[1] - F(up[1])))
        # per query, in row order: confirm the uncertain candidates exactly, find the
        # line's endpoints nearer the source than z (float heights with error bounds),
        # keep the first row of each line
        bounds = np.searchsorted(qi, np.arange(nq + 1))
        hexf = _FloatOf(self._hex)          # float(exact height), cached per endpoint
        items = []           # [q, r, pts, src, t float, et, (tt, z) exact or None]
        degen = set()        # items decided by :meth:`_free_to` (no usable line record)
        bounds = bounds.tolist()
        ri_l, sure_l, tf_l, etf_l = ri.tolist(), sure.tolist(), tf.tolist(), etf.tolist()
        HU_l, HW_l = HU.tolist(), HW.tolist()
        for q in range(nq):
            i0, i1 = bounds[q], bounds[q + 1]
            if i0 == i1:
                continue
            seen = set()
            dH = HW_l[q] - HU_l[q]
            for j in range(i0, i1):
                r = ri_l[j]
                ex_ = None
                if sure_l[j]:
                    t_, et_ = tf_l[j], etf_l[j]
                else:
                    ex_ = exact_tz(q, r)
                    if ex_ is None:
                        continue
                    hz_ = self.height_exact(ex_[1])
                    pa, pb = line_pts(r)
                    if int(rk[r]) == 0:
                        if not (self.height_exact(pa) < hz_ and self.height_exact(pb) < hz_):
                            continue
                    elif not self.height_exact(pb) < hz_:
                        continue
                    t_, et_ = float(ex_[0]), 2 * _EPS
                got = self._rec_members(r) if self._recs is not None else None
                if got is None:
                    degen.add(len(items))
                    got = self._line_members(r)
                mem, src = got
                hzf = HU_l[q] + t_ * dH
                ehz = et_ * abs(dH) + 4 * eH
                pts = []
                for he, e in mem:
                    d_ = hzf - hexf[e]
                    if abs(d_) <= ehz:
                        if ex_ is None:
                            ex_ = exact_tz(q, r)
                        hz_ = self.height_exact(ex_[1])
                        ok = he < hz_
                        if he == hz_:          # z is an endpoint of the line
                            degen.add(len(items))
                    else:
                        ok = d_ > 0
                    if ok:
                        pts.append(e)
                pts = tuple(pts)
                if not (len(pts) >= 2 or (pts and src)):
                    continue
                key = (pts, src)
                if key not in seen:
                    seen.add(key)
                    items.append([q, r, pts, src, t_, et_, ex_])
        if not items:
            return out
        # the final obstruction test (case vi), certified; exact only where uncertain
        ok = self._clear_items(items, U, W, exact_tz, degen)
        res = {}
        for it, g in zip(items, ok):
            if g:
                res.setdefault(it[0], []).append(_WalkHit(it, exact_tz))
        for q, lst in res.items():
            # order along u->w: floats where the error intervals are disjoint, exact
            # rationals inside each run of overlapping ones (stable: row order on ties)
            lst.sort(key=lambda h: h.tf)
            i = 0
            while i < len(lst):
                j, hi = i + 1, lst[i].tf + lst[i].et
                while j < len(lst) and lst[j].tf - lst[j].et <= hi:
                    hi = max(hi, lst[j].tf + lst[j].et)
                    j += 1
                if j - i > 1:
                    lst[i:j] = sorted(lst[i:j], key=lambda h: (h.tt, h.row))
                i = j
            out[q] = lst
        return out

    walk_dense_rows = 5000      # above this many (live) lines, :meth:`walks` selects per link

    def _walk_pairs(self, qi, ri, U, W, UI, HU, HW, ex, ey, aex):
        """The certified tests of :meth:`walks` on (link qi, line ri) pairs: drop the
        lines with u and w certainly on one side (or through u); of the others keep
        the possible crossings beyond the line's endpoints: (qi, ri, t, et, sure) with
        t the float crossing parameter along u->w (error bound et) and sure = certainly
        a strict crossing beyond the endpoints."""
        np = self.np
        rw = self._rw
        RA, RH = rw["RA"], rw["RH"]
        ra, rb = rw["ra"], rw["rb"]
        eH = self._eH
        u, w = U[qi], W[qi]
        A = RA[ri]
        exr, eyr = ex[ri], ey[ri]
        lu = exr * (u[:, 1] - A[:, 1])
        ru = eyr * (u[:, 0] - A[:, 0])
        ou = lu - ru
        eu = _ORIENT_BOUND * (np.abs(lu) + np.abs(ru))
        lw = exr * (w[:, 1] - A[:, 1])
        rw_ = eyr * (w[:, 0] - A[:, 0])
        ow = lw - rw_
        # w is a rounded exact point: its rounding moves ow by <= 2 eps |w| |b - a|
        ew = (_ORIENT_BOUND * (np.abs(lw) + np.abs(rw_))
              + 4 * _EPS * (np.abs(w[:, 0]) + np.abs(w[:, 1])) * aex[ri])
        same = (ou * ow > 0) & (np.abs(ou) > eu) & (np.abs(ow) > ew)
        # u is exactly on the lines through u: never a strict crossing
        same |= (ra[ri] == UI[qi]) | (rb[ri] == UI[qi])
        k = np.nonzero(~same)[0]
        qi, ri, ou, eu, ow, ew = qi[k], ri[k], ou[k], eu[k], ow[k], ew[k]
        cross = (np.abs(ou) > eu) & (np.abs(ow) > ew)      # opposite sides, certain
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ou / (ou - ow)
            et = (eu * np.abs(1 - t) + ew * np.abs(t)) / (np.abs(ou - ow) - eu - ew) \
                + 4 * _EPS
            dH = HW[qi] - HU[qi]
            hz = HU[qi] + t * dH
            ehz = et * np.abs(dH) + 3 * eH
        beyond = hz - RH[ri] > ehz
        notb = RH[ri] - hz > ehz
        keep = ~(cross & notb)
        return qi[keep], ri[keep], t[keep], et[keep], (cross & beyond)[keep]

    def _walk_dense(self, U, W):
        """(link, line) pairs that may cross: all pairs except those with u and w
        certainly strictly on one side of the line, by one matrix product per end
        (s = n . p - c with n the line's normal; a generous bound 1e-10 (|nx| + |ny|) M,
        M bounding every coordinate, covers the rounding of n, c, the products and of
        the exact point w; uncertain pairs stay)."""
        np = self.np
        rw = self._rw
        if getattr(self, "_dn", None) is None:
            RA, RB = rw["RA"], rw["RB"]
            nx, ny = RA[:, 1] - RB[:, 1], RB[:, 0] - RA[:, 0]
            c = nx * RA[:, 0] + ny * RA[:, 1]
            S0, S1 = self.S0, self.S1
            M = max(float(np.abs(self.XY).max()) if len(self.XY) else 0.0,
                    abs(S0[0]), abs(S0[1]), abs(S1[0]), abs(S1[1]))
            nb = 1e-10 * (np.abs(nx) + np.abs(ny)) * (4 * M + 1e-300)
            self._dn = (np.stack([nx, ny]), c, nb)
        Nm, c, nb = self._dn
        live = None
        if self._recs is not None:
            # only the lines a walk can cross unobstructed (see _rec_tables)
            t = self._rec_tables()
            if "dn_live" not in t:
                li = t["live_idx"]
                t["dn_live"] = (Nm[:, li], c[li], nb[li])
            Nm, c, nb = t["dn_live"]
            live = t["live_idx"]
        su = U @ Nm
        su -= c
        sw = W @ Nm
        sw -= c
        same = (su * sw > 0) & (np.abs(su) > nb) & (np.abs(sw) > nb)
        qi, ri = np.nonzero(~same)
        return (qi, ri) if live is None else (qi, live[ri])


    def _walk_sparse(self, U, W, UI, HU, HW, ex, ey, aex):
        """First stage of :meth:`walks` for many lines: per link the rows whose endpoints
        lie in the bounding box of (S0, S1, u, w) (pairs) or (S, u, w) (lines through a
        source end S) -- every line crossing the stretch beyond its endpoints does, as
        they lie on p*-z -- then the same certified tests as the dense stage.

        Selection without a pass over every endpoint or row per link: pair rows whose
        endpoints' bounding box lies in the link's box, from the rows sorted by least x
        (or by least y, whichever slice is shorter: binary searches), then four exact
        comparisons; lines through a source end from the endpoints sorted by angle
        around it. Vectorised over blocks of links (index arithmetic), each link's rows
        ascending as before."""
        np = self.np
        rw = self._rw
        ra, rb = rw["ra"], rw["rb"]
        nP = rw["nP"]
        E = self._emit_arr
        nE = len(E)
        XY = self.XY
        X = XY[E]
        S0, S1 = self.S0, self.S1
        out = []
        live = self._rec_tables()["live"] if self._recs is not None else None
        m_all = nP + 2 * nE
        bb = getattr(self, "_pair_bb", None)
        if bb is None:
            Ar, Br = XY[ra[:nP]], XY[rb[:nP]]
            rx0, rx1 = np.minimum(Ar[:, 0], Br[:, 0]), np.maximum(Ar[:, 0], Br[:, 0])
            ry0, ry1 = np.minimum(Ar[:, 1], Br[:, 1]), np.maximum(Ar[:, 1], Br[:, 1])
            ox = np.argsort(rx0, kind="stable")
            oy = np.argsort(ry0, kind="stable")
            bb = self._pair_bb = (rx0, rx1, ry0, ry1, ox, rx0[ox], oy, ry0[oy])
        rx0, rx1, ry0, ry1, ox, rx0s, oy, ry0s = bb
        # lines through a source end S and e: e lies on S-z, so its angle around S lies
        # between those of u and w (float angles, 1e-9 rad margin): a slice of the
        # endpoints sorted by angle around S
        dx, dy = self.geom.d
        dn = math.hypot(dx, dy)
        sig = self.sc.sigma

        def ang(S, px, py):
            vx, vy = px - S[0], py - S[1]
            return np.arctan2(sig * (dx * vy - dy * vx) / dn, (dx * vx + dy * vy) / dn)
        by_ang = []
        for S in (S0, S1):
            a_ = ang(S, X[:, 0], X[:, 1])
            o = np.argsort(a_, kind="stable")
            by_ang.append((o, a_[o], ang(S, U[:, 0], U[:, 1]), ang(S, W[:, 0], W[:, 1])))
        # the links' boxes (the same float operations as per link, elementwise)
        mw = 4 * _EPS * (np.abs(W[:, 0]) + np.abs(W[:, 1])) + 1e-300
        x0 = np.minimum(np.minimum(U[:, 0], W[:, 0]), min(S0[0], S1[0])) - mw
        x1 = np.maximum(np.maximum(U[:, 0], W[:, 0]), max(S0[0], S1[0])) + mw
        y0 = np.minimum(np.minimum(U[:, 1], W[:, 1]), min(S0[1], S1[1])) - mw
        y1 = np.maximum(np.maximum(U[:, 1], W[:, 1]), max(S0[1], S1[1])) + mw

        def gather(start, ln):
            """(owner, position) of the index ranges [start, start + ln) per link."""
            T = int(ln.sum())
            own = np.repeat(np.arange(len(ln)), ln)
            pos = np.repeat(start - (np.cumsum(ln) - ln), ln) + np.arange(T)
            return own, pos
        nq = len(U)
        blk = 256
        for q0 in range(0, nq, blk):
            q1 = min(nq, q0 + blk)
            sl = slice(q0, q1)
            i0 = np.searchsorted(rx0s, x0[sl])
            i1 = np.searchsorted(rx0s, x1[sl], side="right")
            j0 = np.searchsorted(ry0s, y0[sl])
            j1 = np.searchsorted(ry0s, y1[sl], side="right")
            usex = (i1 - i0) <= (j1 - j0)
            own, pos = gather(np.where(usex, i0, j0), np.where(usex, i1 - i0, j1 - j0))
            cnd = np.where(usex[own], ox[pos], oy[pos])
            g = own + q0
            inb = (rx0[cnd] >= x0[g]) & (rx1[cnd] <= x1[g]) & (ry0[cnd] >= y0[g]) \
                & (ry1[cnd] <= y1[g])
            Qs, Rs = [g[inb]], [cnd[inb]]
            for base, (o, a_s, au, aw) in zip((nP, nP + nE), by_ang):
                lo = np.minimum(au[sl], aw[sl]) - 1e-9
                hi = np.maximum(au[sl], aw[sl]) + 1e-9
                k0 = np.searchsorted(a_s, lo)
                k1 = np.searchsorted(a_s, hi, side="right")
                own, pos = gather(k0, np.maximum(k1 - k0, 0))
                Qs.append(own + q0)
                Rs.append(base + o[pos])
            qi, r = np.concatenate(Qs), np.concatenate(Rs)
            if live is not None:
                k = live[r]
                qi, r = qi[k], r[k]
            if len(r):
                srt = np.argsort(qi * m_all + r, kind="stable")     # by link, then row
                out.append(self._walk_pairs(qi[srt], r[srt], U, W, UI, HU, HW, ex, ey, aex))
        return out

    def _clear_items(self, items, U, W, exact_tz, degen=None):
        """:meth:`clear` for walk items [q, r, pts, src, t, et, exact (tt, z) or None]:
        z = u + t (w - u) in floats with its height's error bound, against the line's
        crossers (:meth:`_crossers`): a certain proper crossing certainly between p*
        and z blocks, one certainly outside does not, the rest (touching, collinear,
        too close to call) are decided exactly (p* and z as rationals)."""
        if not len(self.blk_ids):
            return [True] * len(items)
        recs = self._recs is not None
        if recs:
            self._rec_tables()
            old = [it[1] for i, it in enumerate(items) if i in degen]
            if old:
                self._crossers(old)
        else:
            self._crossers([it[1] for it in items])
        H, eH = self.H, self._eH
        out = []
        for i, it in enumerate(items):
            q, r, pts, src, t_, et_, ex_ = it
            u = self._wq[q][0]
            hu, hw = float(H[u]), self._wq[q][1]
            hz = hu + t_ * (hw - hu)
            ehz = et_ * abs(hw - hu) + 3 * eH
            ex = lambda it=it: self._item_exact(it, exact_tz)
            if recs and i not in degen:
                good = self._free_rec(r, hz, ehz, ex)
            else:
                good = self._free_to(r, hz, ehz, pts, ex)
            out.append(good)
        return out

    def _item_exact(self, it, exact_tz):
        """Exact (p*, z) of a walk item (computed on demand)."""
        if it[6] is None:
            it[6] = exact_tz(it[0], it[1])
        pts, src = it[2], it[3]
        if src:
            ps = self.src_point(0 if src == "source0" else 1)
        else:
            from ..predicates import line_source_param_exact
            ps = self.src_point(line_source_param_exact(self.P[pts[0]], self.P[pts[-1]],
                                                        self.S0, self.S1))
        return ps, it[6][1]

    def _free_to(self, r, hz, ehz, pts, exact_ps_z):
        """Case vi along the line of row r: no blocking segment other than those at the
        endpoints ``pts`` meets the closed segment p*-z, z the line's point at height hz
        (float, error bound ehz). Decided from the line's crossers (:meth:`_crossers`,
        computed for r beforehand): certain proper crossings certainly inside [0, hz]
        block, certainly outside do not; the others are decided exactly with the
        rational p*, z from ``exact_ps_z()``."""
        excl = set()
        for e in pts:
            excl.update(self.blk_inc[e])
        todo = []
        for k, hc, ehc, cert in zip(*self._cr[r]):
            if k in excl:
                continue
            if cert:
                if hc + ehc < 0 or hc - ehc > hz + ehz:
                    continue
                if hc - ehc > 0 and hc + ehc < hz - ehz:
                    return False
            todo.append(k)
        if not todo:
            return True
        ps, z = exact_ps_z()
        for k in todo:
            self.counts["exact_obstruction"] += 1
            if _crosses(tuple(self.BA[k]), tuple(self.BB[k]), ps, z):
                return False
        return True

    def _blocked_bounded(self, PS, ePS, Z, eZ, want_unsure=False):
        """Rows (p*, z) given as floats with absolute error bounds: which blocking
        segments certainly cross the closed segment p*-z properly, and (with
        ``want_unsure``) which ones cannot be decided in floats. Without
        ``want_unsure``: a boolean per row (some certain proper crossing)."""
        np = self.np
        m = len(PS)
        A, B = self.BA, self.BB
        n = len(A)
        res_any = np.zeros(m, dtype=bool)
        hits, uns = ([None] * m, [None] * m) if want_unsure else (None, None)
        step = max(1, 400000 // max(n, 1))
        for i0 in range(0, m, step):
            i1 = min(m, i0 + step)
            ps, z = PS[i0:i1, None, :], Z[i0:i1, None, :]
            ep, ez = ePS[i0:i1, None], eZ[i0:i1, None]
            a, b = A[None, :, :], B[None, :, :]

            def ori(p, q, r, e_p, e_q):
                l_ = (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                r_ = (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
                d_ = l_ - r_
                e_ = (_ORIENT_BOUND * (np.abs(l_) + np.abs(r_))
                      + 2 * (e_p + e_q) * (np.abs(q[..., 0] - p[..., 0]) + np.abs(q[..., 1] - p[..., 1])
                                           + np.abs(r[..., 0] - p[..., 0]) + np.abs(r[..., 1] - p[..., 1]))
                      + 4 * (e_p + e_q) ** 2 + 1e-300)
                return np.sign(d_), np.abs(d_) > e_
            with np.errstate(invalid="ignore", over="ignore"):
                o1, s1 = ori(ps, z, a, ep, ez)
                o2, s2 = ori(ps, z, b, ep, ez)
                o3, s3 = ori(a, b, ps, 0.0, ep)      # error of p* moves only r
                o4, s4 = ori(a, b, z, 0.0, ez)
            sep = (s1 & s2 & (o1 * o2 > 0)) | (s3 & s4 & (o3 * o4 > 0))
            hit = s1 & s2 & s3 & s4 & (o1 * o2 < 0) & (o3 * o4 < 0)
            if not want_unsure:
                res_any[i0:i1] = hit.any(axis=1)
                continue
            unsure = ~sep & ~hit
            for r in range(i1 - i0):
                hr = np.nonzero(hit[r])[0]
                ur = np.nonzero(unsure[r])[0]
                hits[i0 + r] = hr.tolist() if len(hr) else None
                uns[i0 + r] = ur.tolist() if len(ur) else None
        if want_unsure:
            return hits, uns
        return res_any, None

    # ------------------------------ per line: the blocking segments meeting it
    def _crossers(self, R):
        """For rows ``R`` of :meth:`_rows` (computed once per line, cached): the blocking
        segments whose endpoints are not certainly on one side of the line, with the
        float height hc of their crossing with the line (its error bound ehc; heights
        are the viewpoint heights used everywhere, p* of the line has height 0) and
        whether the crossing is a certain proper one; and ``hmin`` per row, the least
        certain upper bound of a certain proper crossing above p* (inf if none): a
        point z of the line at a height certainly above hmin is certainly hidden from
        the source along the line (case vi)."""
        np = self.np
        if not hasattr(self, "_cr"):
            self._cr = {}
            m = len(self._rw["RH"])
            self._hmin = np.full(m, np.nan)
            if len(self.BA):
                dx, dy = self.geom.d
                S0 = self.S0
                sg = self.sc.sigma
                self._BHa = sg * (dx * (self.BA[:, 1] - S0[1]) - dy * (self.BA[:, 0] - S0[0]))
                self._BHb = sg * (dx * (self.BB[:, 1] - S0[1]) - dy * (self.BB[:, 0] - S0[0]))
        R = np.unique(np.asarray(R, np.int64))
        new = R[np.isnan(self._hmin[R])]
        if not len(new):
            return
        if not len(self.BA):
            self._hmin[new] = np.inf
            for r in new.tolist():
                self._cr[r] = ([], [], [], [])
            return
        rw = self._rows_ps()
        A, B = self.BA, self.BB
        eH = self._eH
        nb = len(A)
        if not hasattr(self, "_bx"):
            # blocking segments sorted by their smallest x, for the x-window of a line
            bx0 = np.minimum(A[:, 0], B[:, 0])
            o = np.argsort(bx0, kind="stable")
            self._bx = (o, bx0[o], float(np.max(np.abs(A[:, 0] - B[:, 0]))))
            self._Hmax = float(max(np.max(self.H), np.max(self._BHa), np.max(self._BHb)))
        bo, bx0s, maxlen = self._bx
        for i0 in range(0, len(new), 4096):
            rr = new[i0:i0 + 4096]
            # the part of the line any viewpoint can reach: heights 0 .. Hmax (every
            # viewpoint is on a segment); its x-range, widened by error margins, bounds
            # the blocking segments that can meet it
            PSr, Br = rw["PS"][rr], rw["RB"][rr]
            hB = self.H[rw["rb"][rr]]
            with np.errstate(divide="ignore", invalid="ignore"):
                top = PSr + ((self._Hmax + 4 * eH) / hB)[:, None] * (Br - PSr)
            x0 = np.minimum(PSr[:, 0], top[:, 0])
            x1 = np.maximum(PSr[:, 0], top[:, 0])
            mg = 1e-9 * (np.abs(x0) + np.abs(x1) + np.abs(PSr[:, 0]) + np.abs(top[:, 0])) \
                + rw["ePS"][rr] * (2 + np.abs((self._Hmax + 4 * eH) / hB)) + 1e-300
            ok = np.isfinite(x0) & np.isfinite(x1) & np.isfinite(mg) & (hB > 0)
            lo = np.where(ok, np.searchsorted(bx0s, x0 - mg - maxlen), 0)
            hi = np.where(ok, np.searchsorted(bx0s, x1 + mg, side="right"), nb)
            ln = np.maximum(hi - lo, 0)
            tot = int(ln.sum())
            ri = np.repeat(np.arange(len(rr)), ln)
            cs = np.concatenate([[0], np.cumsum(ln)[:-1]])
            ki = bo[np.repeat(lo, ln) + (np.arange(tot) - np.repeat(cs, ln))]
            pa, pb = rw["RA"][rr][ri], rw["RB"][rr][ri]
            Ak, Bk = A[ki], B[ki]
            oa, ob, ea, eb = _end_orients(pa, pb, Ak, Bk)
            sa, sb = np.abs(oa) > ea, np.abs(ob) > eb
            rel = np.nonzero(~(sa & sb & (oa * ob > 0)))[0]
            ri, ki = ri[rel], ki[rel]
            srt = np.lexsort((ki, ri))
            rel, ri, ki = rel[srt], ri[srt], ki[srt]
            oa, ob, ea, eb = oa[rel], ob[rel], ea[rel], eb[rel]
            cert = sa[rel] & sb[rel]                  # then opposite sides: proper
            with np.errstate(divide="ignore", invalid="ignore"):
                tau = oa / (oa - ob)
                et = (ea * np.abs(1 - tau) + eb * np.abs(tau)) / (np.abs(oa - ob) - ea - eb) \
                    + 4 * _EPS
                dHb = self._BHb[ki] - self._BHa[ki]
                hc = self._BHa[ki] + tau * dHb
                ehc = et * np.abs(dHb) + 3 * eH
            cert &= np.isfinite(hc) & np.isfinite(ehc) & (ehc >= 0)
            hc = np.where(cert, hc, np.nan)
            ehc = np.where(cert, ehc, np.nan)
            above = cert & (hc - ehc > 0)
            ub = np.where(above, hc + ehc, np.inf)
            hm = np.full(len(rr), np.inf)
            np.minimum.at(hm, ri, ub)
            self._hmin[rr] = hm
            bnd = np.searchsorted(ri, np.arange(len(rr) + 1))
            kl, hl, el, cl = ki.tolist(), hc.tolist(), ehc.tolist(), cert.tolist()
            for j, r in enumerate(rr.tolist()):
                a_, b_ = int(bnd[j]), int(bnd[j + 1])
                self._cr[r] = (kl[a_:b_], hl[a_:b_], el[a_:b_], cl[a_:b_])
