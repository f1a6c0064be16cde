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
