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
midpoint (filtered floats, exact Fraction fallback), then propagated cell to cell along
the segment. (The paper's segment-to-segment propagation around u, Figure 7, is not
used; see the package docstring.)
"""
from __future__ import annotations

from fractions import Fraction

from ..predicates import orient2d, orient2d_exact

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
    """Vectorised (numpy) direct backprojection for seeds; falls back to the exact
    scalar routine whenever any comparison is within its float error margin."""

    def __init__(self, scene, geom, blockers, markers):
        import numpy as np
        self.np = np
        self.sc, self.geom, self.blockers, self.markers = scene, geom, blockers, markers
        ids = list(blockers)
        self.ids = np.array(ids, dtype=np.int64)
        A = np.array([blockers[i][0] for i in ids], dtype=float).reshape(-1, 2)
        B = np.array([blockers[i][1] for i in ids], dtype=float).reshape(-1, 2)
        self.A, self.B = A, B
        self.la = np.array([blockers[i][2] for i in ids], dtype=np.int64)
        self.lb = np.array([blockers[i][3] for i in ids], dtype=np.int64)
        self.ca = np.array([blockers[i][4] for i in ids], dtype=np.int64)
        self.cb = np.array([blockers[i][5] for i in ids], dtype=np.int64)
        self.g0 = np.array([float(blockers[i][6]) if blockers[i][6] is not None else np.nan
                            for i in ids], dtype=float)
        self.ga, self.ha = self._gh(A)
        self.gb, self.hb = self._gh(B)
        P = scene.endpoints
        M = np.array([P[m] for m in markers], dtype=float).reshape(-1, 2)
        self.mk = np.array(markers, dtype=np.int64)
        self.gm, self.hm = self._gh(M)

    def _gh(self, X):
        g = self.geom
        px, py = X[:, 0] - g.S0[0], X[:, 1] - g.S0[1]
        dx, dy = g.d
        dd = dx * dx + dy * dy
        return (px * dx + py * dy) / dd, g.sig * (dx * py - dy * px) / dd

    def tokens(self, x, own):
        r = self._fast(x, own)
        if r is None:
            xe = (Fraction(x[0]), Fraction(x[1]))
            return direct_tokens(self.sc, self.geom, xe, own, self.blockers, self.markers,
                                 exact=True)
        return r

    def _fast(self, x, own):
        np = self.np
        gx, hx = self.geom.gh(x)
        if hx <= 0:
            return ()
        tol = 1e-12 * (abs(hx) + 1.0)
        keep = self.ids != own
        ha, hb = self.ha, self.hb
        if np.any(keep & (self.ca > 0) & (np.abs(ha - hx) < tol)) or \
                np.any(keep & (self.cb > 0) & (np.abs(hb - hx) < tol)):
            return None
        ina = keep & (self.ca > 0) & (ha < hx)
        inb = keep & (self.cb > 0) & (hb < hx)
        with np.errstate(divide="ignore", invalid="ignore"):
            pa = gx + (self.ga - gx) * hx / (hx - ha)
            pb = gx + (self.gb - gx) * hx / (hx - hb)
        # direction of the unbounded end for segments leaving the band upward
        ex, ey = x
        A, B = self.A, self.B
        # orient(in-band end, other end, x) for the in-band end being a / b
        oab_l = (B[:, 0] - A[:, 0]) * (ey - A[:, 1])
        oab_r = (B[:, 1] - A[:, 1]) * (ex - A[:, 0])
        oab = oab_l - oab_r
        if np.any(keep & (np.abs(oab) <= 1e-12 * (np.abs(oab_l) + np.abs(oab_r)))):
            return None
        sig = self.geom.sig
        lo, hi, llo, lhi = [], [], [], []
        inf = np.inf
        both = ina & inb
        sel = np.nonzero(both)[0]
        a_lo = pa[sel] <= pb[sel]
        lo.append(np.where(a_lo, pa[sel], pb[sel]))
        hi.append(np.where(a_lo, pb[sel], pa[sel]))
        llo.append(np.where(a_lo, self.la[sel], self.lb[sel]))
        lhi.append(np.where(a_lo, self.lb[sel], self.la[sel]))
        # exactly one end in the band
        for e_in, o_cls, pe, le, sgn in ((ina & ~inb, self.cb, pa, self.la, 1),
                                        (inb & ~ina, self.ca, pb, self.lb, -1)):
            sel = np.nonzero(e_in)[0]
            if not len(sel):
                continue
            behind = o_cls[sel] <= 0
            g = self.g0[sel]
            p = pe[sel]
            # other end at/below the source line: [pe, g0] ; above the band: to +-inf
            dirn = sig * sgn * np.sign(oab[sel])        # orient(e, o, x) = sgn * orient(a, b, x)
            up_lo = np.where(dirn > 0, p, -inf)
            up_hi = np.where(dirn > 0, inf, p)
            up_llo = np.where(dirn > 0, le[sel], -1)
            up_lhi = np.where(dirn > 0, -1, le[sel])
            b_lo = np.minimum(p, g)
            b_hi = np.maximum(p, g)
            b_llo = np.where(p <= g, le[sel], -1)
            b_lhi = np.where(p <= g, -1, le[sel])
            lo.append(np.where(behind, b_lo, up_lo))
            hi.append(np.where(behind, b_hi, up_hi))
            llo.append(np.where(behind, b_llo, up_llo))
            lhi.append(np.where(behind, b_lhi, up_lhi))
        # neither end in the band but spanning it (one end behind, the other above)
        span = keep & ~ina & ~inb & (((self.ca <= 0) & (self.cb > 0)) | ((self.cb <= 0) & (self.ca > 0)))
        sel = np.nonzero(span)[0]
        if len(sel):
            a_low = self.ca[sel] <= 0               # a behind: lo_pt = a, hi_pt = b
            dirn = sig * np.where(a_low, 1, -1) * np.sign(oab[sel])
            g = self.g0[sel]
            lo.append(np.where(dirn > 0, g, -inf))
            hi.append(np.where(dirn > 0, inf, g))
            llo.append(np.full(len(sel), -1))
            lhi.append(np.full(len(sel), -1))
        lo = np.concatenate(lo) if lo else np.zeros(0)
        hi = np.concatenate(hi) if hi else np.zeros(0)
        llo = np.concatenate(llo).astype(np.int64) if llo else np.zeros(0, np.int64)
        lhi = np.concatenate(lhi).astype(np.int64) if lhi else np.zeros(0, np.int64)
        m_in = self.hm < hx            # markers are all strictly on the emit side
        if np.any(np.abs(self.hm - hx) < tol):
            return None
        with np.errstate(divide="ignore", invalid="ignore"):
            pm = gx + (self.gm - gx) * hx / (hx - self.hm)
        pm, mk = pm[m_in], self.mk[m_in]
        # certification: distinct labels' values in the window must be well separated
        vals = np.concatenate([lo, hi, pm, [0.0, 1.0]])
        labs = np.concatenate([llo, lhi, mk, [-2, -3]])
        w = np.isfinite(vals) & (vals > -0.5) & (vals < 1.5)
        vals, labs = vals[w], labs[w]
        order = np.argsort(vals, kind="stable")
        vs, ls = vals[order], labs[order]
        close = (np.diff(vs) < 1e-9) & (ls[1:] != ls[:-1])
        if np.any(close):
            return None
        # union of blocked intervals over [0, 1]
        ov = (hi > 0) & (lo < 1)
        lo, hi, llo, lhi = lo[ov], hi[ov], llo[ov], lhi[ov]
        idx = np.lexsort((hi, lo))
        gaps = []
        reach, rlab = 0.0, "source0"
        for k in idx:
            l, h = lo[k], hi[k]
            if h <= reach:
                continue
            if l > reach:
                gaps.append((reach, rlab, l, int(llo[k])))
            reach, rlab = h, int(lhi[k])
            if reach >= 1:
                break
        if reach < 1:
            gaps.append((reach, rlab, 1.0, "source1"))
        toks = []
        mo = np.argsort(pm)
        pm, mk = pm[mo], mk[mo]
        for g0_, l0, g1_, l1 in gaps:
            toks.append(("s", l0))
            j0, j1 = np.searchsorted(pm, g0_, "right"), np.searchsorted(pm, g1_, "left")
            for j in range(j0, j1):
                toks.append(("e", int(mk[j])))
                toks.append(("s", int(mk[j])))
            toks.append(("e", l1))
        return tuple(toks)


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
