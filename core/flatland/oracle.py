# SPDX-License-Identifier: GPL-3.0-or-later
"""Brute-force exact flatland visibility (independent of the sweep; for tests).

Everything is fractions.Fraction. For a viewpoint q on segment X:
candidate breakpoints on the source are 0, 1 and the central projections of every
endpoint strictly between the source line and q's height; visibility is decided at the
midpoint of each sub-interval by testing the closed blocking segments (other than X)
against the segment from q to the source point. Visible sub-intervals merge into pieces
unless a visible point obstacle / grazing endpoint projects onto the common breakpoint.

Discontinuity points of X: every line through two endpoints (scene endpoints, source0,
source1) that meets the closed source, intersected with the interior of X; a candidate
is a discontinuity point iff the backprojections just before and after it differ.
"""
from __future__ import annotations

from fractions import Fraction as F


def _o(a, b, c):
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _sgn(x):
    return (x > 0) - (x < 0)


class Oracle:
    def __init__(self, scene):
        self.sc = scene
        self.S0 = (F(scene.s0[0]), F(scene.s0[1]))
        self.S1 = (F(scene.s1[0]), F(scene.s1[1]))
        self.sig = scene.sigma
        self.P = [(F(x), F(y)) for x, y in scene.endpoints]
        self.segs = [(sg.id, sg.a_id, sg.b_id, sg.blocking) for sg in scene.segments]
        self.markers = set(scene.point_ids)
        for sid, a, b, bl in self.segs:
            if not bl:
                self.markers.update((a, b))
        self.h = [self.sig * _o(self.S0, self.S1, p) for p in self.P]

    def height(self, q):
        return self.sig * _o(self.S0, self.S1, q)

    def src(self, s):
        return (self.S0[0] + s * (self.S1[0] - self.S0[0]), self.S0[1] + s * (self.S1[1] - self.S0[1]))

    def proj(self, q, p):
        """Parameter s where line(q, p) meets the source line."""
        A = _o(q, p, self.S0)
        B = _o(q, p, self.S1)
        return A / (A - B)

    def blocked(self, q, s, own):
        p = self.src(s)
        for sid, a, b, bl in self.segs:
            if not bl or sid == own:
                continue
            A, B = self.P[a], self.P[b]
            o1, o2 = _sgn(_o(q, p, A)), _sgn(_o(q, p, B))
            if o1 * o2 > 0:
                continue
            o3, o4 = _sgn(_o(A, B, q)), _sgn(_o(A, B, p))
            if o3 * o4 > 0:
                continue
            if o1 == 0 and o2 == 0:
                # collinear: overlap of the closed segments along the line
                k = 0 if q[0] != p[0] else 1
                lo, hi = sorted((q[k], p[k]))
                a_, b_ = sorted((A[k], B[k]))
                if max(lo, a_) <= min(hi, b_):
                    return True
                continue
            return True
        return False

    def backprojection(self, seg, t):
        """Token tuple seen from the point at parameter t (Fraction) of segment ``seg``."""
        _, a, b, _ = self.segs[seg]
        A, B = self.P[a], self.P[b]
        q = (A[0] + t * (B[0] - A[0]), A[1] + t * (B[1] - A[1]))
        return self.backprojection_at(q, seg)

    def backprojection_at(self, q, own):
        hq = self.height(q)
        if hq <= 0:
            return ()
        front = [e for e in range(len(self.P)) if 0 < self.h[e] < hq]
        projs = {}
        for e in front:
            projs.setdefault(self.proj(q, self.P[e]), []).append(e)
        bps = sorted({F(0), F(1)} | {s for s in projs if 0 < s < 1})
        vis = [not self.blocked(q, (bps[i] + bps[i + 1]) / 2, own) for i in range(len(bps) - 1)]
        toks = []
        n = len(vis)
        for i in range(n):
            if not vis[i]:
                continue
            left = bps[i]
            if i == 0 or not vis[i - 1]:
                toks.append(("s", "source0" if left == 0 else self._delim(q, left, projs, own,
                                                                         bps[i - 1] if i else None)))
            else:
                mk = [e for e in projs.get(left, []) if e in self.markers]
                if mk:
                    m = max(mk, key=lambda e: self.h[e])
                    toks.append(("e", m))
                    toks.append(("s", m))
            right = bps[i + 1]
            if i == n - 1 or not vis[i + 1]:
                toks.append(("e", "source1" if right == 1 else self._delim(q, right, projs, own,
                                                                          bps[i + 2])))
        return tuple(toks)

    def _delim(self, q, s, projs, own, other):
        """Endpoint delimiting a piece at breakpoint s; ``other`` bounds the blocked side."""
        cands = projs[s]
        mid = (s + other) / 2
        good = []
        for e in cands:
            for sid, a, b, bl in self.segs:
                if bl and sid != own and e in (a, b):
                    if self._seg_blocks(q, mid, sid):
                        good.append(e)
                        break
        pool = good or cands
        return max(pool, key=lambda e: self.h[e])

    def _seg_blocks(self, q, s, sid):
        keep = self.segs
        self.segs = [x for x in keep if x[0] == sid]
        try:
            return self.blocked(q, s, -1)
        finally:
            self.segs = keep

    # ------------------------------------------------------------ discontinuities
    def labelled_points(self):
        pts = [(e, self.P[e]) for e in range(len(self.P)) if self.h[e] > 0]
        return pts + [("source0", self.S0), ("source1", self.S1)]

    def candidate_lines(self):
        L = self.labelled_points()
        out = []
        for i in range(len(L)):
            for j in range(i + 1, len(L)):
                (la, pa), (lb, pb) = L[i], L[j]
                if {la, lb} == {"source0", "source1"}:
                    out.append((la, lb, pa, pb))
                    continue
                A, B = _o(pa, pb, self.S0), _o(pa, pb, self.S1)
                if A == B:
                    continue
                s = A / (A - B)
                if 0 <= s <= 1:
                    out.append((la, lb, pa, pb))
        return out

    def discontinuities(self, seg, lines=None):
        """[(t, {canonical tags of candidate lines through the point})] sorted by t."""
        if lines is None:
            lines = self.candidate_lines()
        _, a, b, _ = self.segs[seg]
        A, B = self.P[a], self.P[b]
        cand = {}
        for la, lb, pa, pb in lines:
            oa, ob = _o(pa, pb, A), _o(pa, pb, B)
            if oa == ob or oa * ob >= 0:
                continue
            t = oa / (oa - ob)
            cand.setdefault(t, []).append((la, lb, pa, pb))
        ts = sorted(cand)
        bounds = [F(0)] + ts + [F(1)]
        bps = [self.backprojection(seg, (bounds[i] + bounds[i + 1]) / 2)
               for i in range(len(bounds) - 1)]
        res = []
        for i, t in enumerate(ts):
            if bps[i] != bps[i + 1]:
                w = (A[0] + t * (B[0] - A[0]), A[1] + t * (B[1] - A[1]))
                res.append((t, {self.canonical_tag(w, ln) for ln in cand[t]}))
        return res, bounds, bps

    def canonical_tag(self, w, ln):
        la, lb, pa, pb = ln
        if {la, lb} == {"source0", "source1"}:
            return ("source0", "source1")
        A, B = _o(pa, pb, self.S0), _o(pa, pb, self.S1)
        s = A / (A - B)
        hw = self.height(w)
        on = [e for e in range(len(self.P)) if 0 < self.h[e] < hw and _o(pa, pb, self.P[e]) == 0]
        on.sort(key=lambda e: self.h[e])
        if not on:
            return None
        first = "source0" if s == 0 else ("source1" if s == 1 else on[0])
        return (first, on[-1])

    # -------------------------------------------------- the paper's literal definition
    def line_unobstructed(self, w, la, lb, pa, pb, own):
        """The paper's §2 definition read literally: the line through the two endpoints
        meets the source at p*, and no blocking segment (other than w's own) crosses the
        open stretch from p* to w properly (touching at endpoints, or lying along the
        line, does not count)."""
        if {la, lb} == {"source0", "source1"}:
            return True
        A, B = _o(pa, pb, self.S0), _o(pa, pb, self.S1)
        if A == B:
            return False
        s = A / (A - B)
        if not 0 <= s <= 1:
            return False
        ps = self.src(s)
        for sid, a, b, bl in self.segs:
            if not bl or sid == own:
                continue
            X, Y = self.P[a], self.P[b]
            o1, o2 = _sgn(_o(ps, w, X)), _sgn(_o(ps, w, Y))
            o3, o4 = _sgn(_o(X, Y, ps)), _sgn(_o(X, Y, w))
            if o1 * o2 < 0 and o3 * o4 < 0:
                return False
        return True
