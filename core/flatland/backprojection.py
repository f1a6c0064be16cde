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

Seeds: fully visible segments (§2.2: the whole source, found by the sweep). For every
other segment the first cell is seeded by a direct visibility computation at its
midpoint (:class:`DirectSeeder`: numpy, filtered signs, error-bounded source
parameters, exact Fraction only for the ambiguous signs and near-equal parameters), then
propagated cell to cell along the segment. (The paper's segment-to-segment propagation around u, Figure 7, is not
used; see the package docstring.)
"""
from __future__ import annotations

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


def replace_local(tokens, dep, before_side, pos_at_w):
    """Apply the update of deposit ``dep`` to ``tokens`` (crossing from ``before_side``)."""
    lb = dep.tokens_p1 if before_side == "p1" else dep.tokens_p2
    la = dep.tokens_p2 if before_side == "p1" else dep.tokens_p1
    lb_core = [t for t in lb if t[1] is not None]
    la_core = [t for t in la if t[1] is not None]
    labels = set(dep.line)
    if dep.tag[0] in ("source0", "source1"):
        labels.add(dep.tag[0])
    idx = [i for i, t in enumerate(tokens) if t[1] in labels]
    if lb_core:
        if not idx or idx != list(range(idx[0], idx[0] + len(idx))) or \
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
        self.counts = {"exact_signs": 0, "exact_clusters": 0, "ties": 0}

    def tokens(self, x, own):
        np = self.np
        geom = self.geom
        gx, hx = geom.gh(x)
        if hx <= 0:
            return ()
        sig = geom.sig
        dx, dy = geom.d
        xx, xy = x
        E = self.E
        # D = d x (x - p): sign gives the band test, also the projection denominator
        l = dx * (xy - E[:, 1])
        r = dy * (xx - E[:, 0])
        D = l - r
        eD = _ORIENT_BOUND * (np.abs(l) + np.abs(r))
        sD = np.sign(D)
        amb = np.nonzero(np.abs(D) <= eD)[0]
        for k in amb:
            if eD[k] > 0:
                self.counts["exact_signs"] += 1
                sD[k] = _sgn(_det_d(geom.d, x, tuple(E[k])))
        up = (sig * sD > 0) & (self.cls_e > 0)        # strictly between source line and x
        ia, ib, ca, cb = self.ia, self.ib, self.ca, self.cb
        keep = self.ids != own
        ina = keep & (ca > 0) & up[ia]
        inb = keep & (cb > 0) & up[ib]
        one_a = ina & ~inb
        one_b = inb & ~ina
        neither = keep & ~ina & ~inb
        span = neither & ((ca <= 0) != (cb <= 0))
        need_o = (one_a & (cb > 0)) | (one_b & (ca > 0)) | span
        sel_o = np.nonzero(need_o)[0]
        so = np.zeros(self.nS)
        if len(sel_o):
            A, B = self.A[sel_o], self.B[sel_o]
            ol = (B[:, 0] - A[:, 0]) * (xy - A[:, 1])
            orr = (B[:, 1] - A[:, 1]) * (xx - A[:, 0])
            o = ol - orr
            so_s = np.sign(o)
            bad = np.nonzero(np.abs(o) <= _ORIENT_BOUND * (np.abs(ol) + np.abs(orr)))[0]
            self.counts["exact_signs"] += len(bad)
            for k in bad:
                so_s[k] = orient2d(tuple(A[k]), tuple(B[k]), x)
            so[sel_o] = so_s
        # projections of the endpoints that are needed: in-band ends, in-band markers
        im = self.im
        m_in = self.m_pos & up[im] if len(im) else np.zeros(0, bool)
        needE = np.zeros(self.nE, dtype=bool)
        needE[ia[ina]] = True
        needE[ib[inb]] = True
        needE[im[m_in]] = True
        selE = np.nonzero(needE)[0]
        vf = self.base_f.copy()
        ve = self.base_e.copy()
        exact_vals = {}
        if len(selE):
            vx, vy = self.vx[selE], self.vy[selE]
            ux, uy = xx - geom.S0[0], xy - geom.S0[1]
            nl = vx * uy
            nr = vy * ux
            N = nl - nr
            eN = _ORIENT_BOUND * (np.abs(nl) + np.abs(nr))
            Ds, eDs = D[selE], eD[selE]
            good = np.abs(Ds) > 2.0 * eDs
            with np.errstate(divide="ignore", invalid="ignore"):
                s = N / Ds
                es = 2.0 * ((eN + np.abs(s) * eDs) / (np.abs(Ds) - eDs) + 2 * _EPS * np.abs(s)) \
                    + 1e-300
            vf[selE] = s
            ve[selE] = es
            for j in np.nonzero(~good)[0]:
                k = selE[j]
                v = self._exact_proj(x, k)
                exact_vals[int(k)] = v
                f = float(v)
                vf[k] = f
                ve[k] = 2 * _EPS * abs(f) + 1e-300
        # intervals, in blocker order (as direct_tokens builds them)
        NI, PI, nE = self.NI, self.PI, self.nE
        g_id = nE + np.arange(self.nS)
        la, lb = self.la, self.lb
        n = self.nS
        lo = np.full(n, -1, np.int64)
        hi = np.full(n, -1, np.int64)
        llo = np.full(n, -1, np.int64)
        lhi = np.full(n, -1, np.int64)
        valid = ina | inb | span
        both = ina & inb
        # one end in: e = a (one_a) or b (one_b); other end behind -> [pe, g0]; above ->
        # to +-inf by the side of x (dirn = sig * orient(e, o, x))
        e_id = np.where(one_a, ia, ib)
        e_lab = np.where(one_a, la, lb)
        o_behind = np.where(one_a, cb <= 0, ca <= 0)
        dirn = sig * np.where(one_a, so, -so)
        # span: dirn = sig * orient(behind, above, x)
        dspan = sig * np.where(ca <= 0, so, -so)
        needed = [self.Z0, self.Z1]
        needed.append(ia[both])
        needed.append(ib[both])
        one = one_a | one_b
        needed.append(e_id[one])
        needed.append(g_id[one & o_behind])
        needed.append(g_id[span])
        needed.append(im[m_in])
        needed = np.unique(np.concatenate([np.atleast_1d(np.asarray(a, np.int64))
                                           for a in needed]))
        rank = self._ranks(needed, vf, ve, exact_vals, x)
        rank[NI] = -1
        rank[PI] = 1 << 60
        # both in
        ra, rb = rank[ia], rank[ib]
        a_lo = ra <= rb
        m = both
        lo[m] = np.where(a_lo, ia, ib)[m]
        hi[m] = np.where(a_lo, ib, ia)[m]
        llo[m] = np.where(a_lo, la, lb)[m]
        lhi[m] = np.where(a_lo, lb, la)[m]
        m = one & o_behind
        e_le = rank[e_id] <= rank[g_id]
        lo[m] = np.where(e_le, e_id, g_id)[m]
        hi[m] = np.where(e_le, g_id, e_id)[m]
        llo[m] = np.where(e_le, e_lab, -1)[m]
        lhi[m] = np.where(e_le, -1, e_lab)[m]
        m = one & ~o_behind
        pos = dirn > 0
        lo[m] = np.where(pos, e_id, NI)[m]
        hi[m] = np.where(pos, PI, e_id)[m]
        llo[m] = np.where(pos, e_lab, -1)[m]
        lhi[m] = np.where(pos, -1, e_lab)[m]
        m = span
        pos = dspan > 0
        lo[m] = np.where(pos, g_id, NI)[m]
        hi[m] = np.where(pos, PI, g_id)[m]
        sel = np.nonzero(valid)[0]
        rlo, rhi = rank[lo[sel]], rank[hi[sel]]
        r0, r1 = rank[self.Z0], rank[self.Z1]
        ov = (rhi > r0) & (rlo < r1)
        sel, rlo, rhi = sel[ov], rlo[ov], rhi[ov]
        order = np.lexsort((rhi, rlo))
        gaps = []
        reach, rlab = r0, "source0"
        rlo_l, rhi_l = rlo.tolist(), rhi.tolist()
        llo_l, lhi_l = llo[sel].tolist(), lhi[sel].tolist()
        for k in order.tolist():
            h = rhi_l[k]
            if h <= reach:
                continue
            lv = rlo_l[k]
            if lv > reach:
                gaps.append((reach, rlab, lv, _lab(llo_l[k])))
            reach, rlab = h, _lab(lhi_l[k])
            if reach >= r1:
                break
        if reach < r1:
            gaps.append((reach, rlab, r1, "source1"))
        mks = sorted(zip(rank[im[m_in]].tolist(), self.mk[m_in].tolist()))
        toks = []
        for g0_, l0, g1_, l1 in gaps:
            toks.append(("s", l0))
            for v, mm in mks:
                if g0_ < v < g1_:
                    toks.append(("e", mm))
                    toks.append(("s", mm))
            toks.append(("e", l1))
        return tuple(toks)

    def _exact_proj(self, x, k):
        p = tuple(self.E[k])
        return orient2d_exact(self.geom.S0, p, x) / _det_d(self.geom.d, x, p)

    def _exact_value(self, i, x, exact_vals):
        if i < self.nE:
            v = exact_vals.get(i)
            if v is None:
                v = exact_vals[i] = self._exact_proj(x, i)
            return v
        if i == self.Z0:
            return Fraction(0)
        if i == self.Z1:
            return Fraction(1)
        return self.g0x[i - self.nE]

    def _ranks(self, needed, vf, ve, exact_vals, x):
        """Integer ranks of the needed values consistent with their exact order (equal
        exact values share a rank). Floats decide whenever error intervals are disjoint."""
        np = self.np
        rank = np.zeros(len(vf), np.int64)
        f = vf[needed]
        order = np.argsort(f, kind="stable")
        fs = f[order]
        es = ve[needed][order]
        lo, hi = fs - es, fs + es
        starts = np.ones(len(fs), dtype=bool)
        if len(fs) > 1:
            starts[1:] = lo[1:] > np.maximum.accumulate(hi)[:-1]
        ids_sorted = needed[order]
        rank[ids_sorted] = np.arange(len(fs))
        if starts.all():
            return rank
        st = np.nonzero(starts)[0].tolist() + [len(fs)]
        for c0, c1 in zip(st, st[1:]):
            if c1 - c0 < 2:
                continue
            mem = ids_sorted[c0:c1].tolist()
            ex = sorted((self._exact_value(i, x, exact_vals), i) for i in mem)
            self.counts["exact_clusters"] += 1
            self.counts["ties"] += len(ex) - len({v for v, _ in ex})
            g = -1
            prev = None
            for v, i in ex:
                if prev is None or v != prev:
                    g += 1
                    prev = v
                rank[i] = c0 + g
        return rank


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
    the viewpoint next to u, ``pts`` ends with u."""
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
