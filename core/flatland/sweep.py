# SPDX-License-Identifier: GPL-3.0-or-later
"""The flatland discontinuity-mesh sweep (paper §2.1).

A point p sweeps the source from source[0] (s=0) to source[1] (s=1). Rays from p to every
scene endpoint on the emit side are kept in radial order (``order``), bracketed by two
sentinel rays along the source line. Region k lies between ``order[k]`` and
``order[k+1]``; its *segment stack* ``stacks[k]`` lists the blocking segments crossing it,
nearest to p first. A priority queue holds the source parameters where adjacent rays
become collinear (the line through the two endpoints meets the source there).

Event queue: two forms, same events in the same order
-----------------------------------------------------
* *Kinetic* (the paper's): a heap of the adjacent pairs' parameters; after each swap the
  two new adjacencies are scheduled (``_events_kinetic``).
* *Batch* (default, ``_events_batch``): two rays u, v swap inside the source iff their
  radial orders around source0 and source1 differ strictly -- then orient(u, v, S0) and
  orient(u, v, S1) have opposite signs, i.e. line uv meets the open source -- and they
  swap exactly once. So every event is known in advance: the inversions between the
  initial order and the exact radial groups around source1, enumerated with numpy
  (candidates bounded by a prefix maximum), given certified float parameter intervals,
  sorted by lower bound; runs of overlapping intervals are ordered, and split into
  equal-parameter groups, with exact rationals. The queue is that sorted list, consumed
  in order; each pair must be adjacent when reached (checked), simultaneous pairs chain
  into blocks as in the kinetic form, and the final order is checked against source1's.
  The kinetic heap runs instead for small scenes (``Sweep.batch_min_rays``), when the
  candidate set exceeds ``Sweep.batch_limit`` or a float radial sort fails its exact
  check (``Sweep.force_kinetic`` forces it).
* Fast paths (results identical to the general ``_process_block`` / ``_deposit_block``
  code): a two-ray block (``_make_swap2``, inlined filtered predicates, insertion by the
  sign of X's direction across L instead of the constructed point p*, local structures
  memoised per flag pattern; in batch mode the edges at u and v are classified against
  L in advance by ``_edge_codes`` when every sign is certain) and one-point blocks on
  lines through a source endpoint (``_src1``); grazing receivers go through the shared
  ``_graz_receivers``. Blocks of three or more collinear endpoints take the general
  path. Equivalences used by the fast paths (each follows from the sweep's invariants:
  a pair swaps once, stacks are ordered along the rays): before its swap u precedes v,
  so the S1 side of L is -sigma; the region between them holds exactly u's S0-side
  edges, v's S1-side edges and the edge uv (taken out in place; filtered by incidence
  if not found); a segment nearer than u is nearer than v; Step 4 only asks whether the
  point is nearer than the top of the stack.

Events and their treatment
--------------------------
All heap entries with the same exact parameter s* are processed together. Adjacent
pairs collinear at s* chain into *blocks*: the endpoints u_1..u_m on one line L through
p* (m >= 2 means three or more collinear endpoints when m > 2). Each block's rays reverse
(nearest-first before p*, farthest-first after); that is the paper's swap, generalised.
The new inner regions' stacks are the paper's update: keep the segments that cross L
(the "crossing set" C, in their order), remove the edges at u_i on the S0 side
("left edges at u, right edges at v" for m = 2) and add the edges at u_i on the S1 side
(and the converse at the farther endpoint), each inserted at its position along L;
an edge lying on L (u_i to u_{i+1}) fills the region between them.

Deposits (cases i-vii)
----------------------
The receiver is the nearest segment X of C (the top of the middle region once the
edges at the block endpoints are discounted); P = the block endpoints nearer to p* than
X. A viewpoint on X near L, on either side, sees near p* a *local structure*: each
endpoint of P with edges on the S1 side blocks source parameters above its threshold,
with edges on the S0 side those below; an edge on L blocks between its two thresholds;
point obstacles and grazing endpoints split a visible piece. The thresholds keep their
order by distance on one side of L and reverse it on the other. A discontinuity point
is deposited on X iff the two local structures differ. This reproduces cases i-iii
(same side / opposite sides / joined: one delimiter replaces another or a piece
appears), and iv-vii give equal structures (a chain crossing L transversally, an
endpoint with edges on both sides, a segment crossing L above u (X would be that
segment, with P = {}) or between u and v (P = {u})). The same local structures drive
the backprojection update of §2.2 (see backprojection.py).

Line records (for §2.2): every block processed (each line swept over, Steps 2-4) appends
``(pts, src, X, n0)`` to ``Sweep.line_recs``: its endpoints nearest to p* first, the
source end it passes through (or None), X = C[0], the first blocking segment crossing the
line beyond p* and not incident to pts (-1 if none), and n0 = the number of pts nearer
than X (those with insertion index 0). So the stretch p*..X of the line is free: the
backprojection phase decides the paper's case vi from it (backprojection.Propagator).

Steps 2 and 4 (rays through the source's own endpoints) are the same test on lines
through source0 / source1 with the source restricted to s > 0 / s < 1; the tag then
pairs "source0"/"source1" with the endpoint.

Decisions on degeneracies (tested in tests/flatland)
----------------------------------------------------
* Three or more collinear endpoints: one block, one event; the tag is (nearest-to-the-
  source endpoint of P, farthest endpoint of P) and ``line`` lists all of P.
* Simultaneous events (different lines through the same p*): independent blocks.
* Event order is exact: float parameters with a certified error bound, Fraction
  comparison whenever two bounds overlap (both queue forms).
* Events at exactly s = 0 or 1 are not swaps: the initial order is the order just after
  source0, the final one just before source1; those lines are handled by Steps 2/4.
* Endpoints on the source line (outside the source) and the clipped ends of segments
  crossing the source line beyond it see p along the source line: they are part of the
  sentinel rays and never swap. Parts behind the source line receive nothing; a segment
  crossing the source line gets a discontinuity point there tagged
  ("source0", "source1").
* Segments parallel to the source: nothing special (their endpoints' line never meets
  the source line, so that pair never swaps).
* Shared endpoints: one endpoint id; its edges are sorted by angle within a stack.
* Grazing (non-blocking) segments are not in the stacks; at each block they receive a
  deposit if they cross L nearer than X, with P restricted to the endpoints before them.
* Fully visible (§2.2): a blocking segment is fully visible iff it is never below the
  top of a stack it belongs to (checked at the start and for every new stack) and lies
  wholly on the emit side.
"""
from __future__ import annotations

import gc
import heapq
import math
from contextlib import contextmanager
from dataclasses import dataclass, field
from fractions import Fraction
from functools import cmp_to_key

import numpy as np

from ..predicates import (_EPS, _ORIENT_BOUND, line_source_param, line_source_param_exact,
                          cross_diff_sign, orient2d, orient2d_exact, orient2d_exact_sign,
                          orient2d_val,
                          orient_at_line_point)

F0, FPI = -1, -2      # sentinel rays: along +source direction / along -source direction
_TOK2 = {}            # local-structure templates of two-point blocks (labels 0, 1), see _swap2
_TOK1 = {}            # ... of one-point blocks through a source endpoint, see _src1


@contextmanager
def _gc_paused():
    """Pause the cyclic garbage collector: the sweep allocates many small acyclic
    objects, and with a large scene alive every generation-2 pass rescans it (up to
    half the time of a 10000-segment sweep)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


@dataclass
class Deposit:
    """A discontinuity point deposited by the sweep on one segment."""
    seg: int
    t: float                  # parameter along a->b (float construction)
    tag: tuple                # (u, v): endpoint ids or "source0"/"source1"
    line: tuple               # all endpoints of P on the line (nearest to source first)
    tokens_p1: tuple          # local structure seen from the S0 side of the line
    tokens_p2: tuple          # ... from the S1 side
    a_side: str               # 'p1' or 'p2': side of the line containing the segment's a
    s_star: object            # exact source parameter of the line (Fraction or 0/1)
    horizon: bool = False     # the source line itself (segment crossing it)
    L0: tuple = None          # two points of the line (exact construction of t)
    L1: tuple = None


class _LazyS:
    """The exact source parameter of a line (L0, L1), computed on first use (most
    deposits never need it: only an update that inserts a run at the line's source point
    reads ``Deposit.s_star``); shared by the deposits of one line."""
    __slots__ = ("L", "v")

    def __init__(self, L0, L1, S0, S1):
        self.L, self.v = (L0, L1, S0, S1), None

    def value(self):
        if self.v is None:
            self.v = line_source_param_exact(*self.L)
        return self.v


def _s_star_get(self):
    s = self._s_star
    if type(s) is _LazyS:
        s = self._s_star = s.value()
    return s


def _s_star_set(self, v):
    self._s_star = v


# Deposit.s_star: the field, read through a property (a _LazyS is resolved on first use)
Deposit.s_star = property(_s_star_get, _s_star_set)
Deposit.core = None       # backprojection.replace_local's per-deposit cache (not a field)


@dataclass
class SweepResult:
    deposits: list
    fully_visible: list       # per segment id
    events: int               # blocks processed (distinct lines swept over)
    swaps: int                # adjacent-pair swaps (sum over blocks of m(m-1)/2)
    rays: int


class Sweep:
    force_kinetic = False     # tests / benchmarks: skip the batch event precomputation
    batch_limit = 5_000_000   # max candidate pairs for the batch event queue (memory)
    batch_min_rays = 48       # below this the kinetic heap is faster (no numpy overhead)
    _chunk = 1_000_000        # candidate pairs enumerated at once
    edge_codes_min = 0.5      # classify edges in advance when events > this * endpoints

    def __init__(self, scene):
        with _gc_paused():
            self._setup(scene)

    def _setup(self, scene):
        self.sc = scene
        S0, S1 = scene.s0, scene.s1
        self.S0, self.S1 = S0, S1
        sig = scene.sigma
        P = scene.endpoints
        # classify endpoints: +1 emit side (a ray), 0 on the source line, -1 behind
        # (orient2d(S0, S1, p) vectorised: same float filter, exact sign when uncertain)
        # (numpy only for larger scenes: its per-call overhead dominates small ones)
        vec = len(P) >= 64
        if vec:
            XY = self._XY
            l_ = (S1[0] - S0[0]) * (XY[:, 1] - S0[1])
            r_ = (S1[1] - S0[1]) * (XY[:, 0] - S0[0])
            d_ = l_ - r_
            b_ = _ORIENT_BOUND * (np.abs(l_) + np.abs(r_))
            o_ = np.where(d_ > b_, 1, np.where(d_ < -b_, -1, 0))
            cls = o_.tolist()
            for e in np.flatnonzero(np.abs(d_) <= b_).tolist():
                cls[e] = orient2d_exact_sign(S0, S1, P[e])
            self.cls = [sig * c for c in cls]
            self.src_orient = list(zip(d_.tolist(), b_.tolist()))   # orient2d_val(S0, S1, p)
        else:
            self.cls = [sig * orient2d(S0, S1, p) for p in P]
            self.src_orient = [orient2d_val(S0, S1, p) for p in P]
        self.inc = [[] for _ in P]          # blocking edges at endpoint: (seg, other id | None)
        self.fixed_start = []               # segments with an F0-fixed end (region 0 initially)
        self.graz = []                      # grazing segments wholly or partly on the emit side
        self.seg_ok = [False] * len(scene.segments)   # has a part on the emit side
        self.clipped = []                   # (seg) crossing the source line
        self.fixed_side = {}                # seg -> F0 / FPI for its fixed end
        self.marker = [False] * len(P)
        for e in scene.point_ids:
            self.marker[e] = True
        dx, dy = S1[0] - S0[0], S1[1] - S0[1]
        self._d2 = dx * dx + dy * dy
        for sg in scene.segments:
            ca, cb = self.cls[sg.a_id], self.cls[sg.b_id]
            if ca <= 0 and cb <= 0:
                continue
            self.seg_ok[sg.id] = True
            if not sg.blocking:
                self.graz.append(sg.id)
                self.marker[sg.a_id] = self.marker[sg.b_id] = True
                if ca < 0 or cb < 0:
                    self.clipped.append(sg.id)
                continue
            if ca > 0 and cb > 0:
                self.inc[sg.a_id].append((sg.id, sg.b_id))
                self.inc[sg.b_id].append((sg.id, sg.a_id))
                continue
            # one end on or behind the source line: fixed at a sentinel
            h_id, f_id = (sg.a_id, sg.b_id) if ca > 0 else (sg.b_id, sg.a_id)
            if self.cls[f_id] < 0:
                self.clipped.append(sg.id)
            g = self._line_param_of_segment(sg)
            side = F0 if g > 1 else FPI
            self.fixed_side[sg.id] = side
            self.inc[h_id].append((sg.id, None))
            if side == F0:
                self.fixed_start.append((g, sg.id, h_id))
        self.seg_xy = {sg.id: (sg.a, sg.b) for sg in scene.segments}
        self.inc_xy = [[(seg, other, self._other_xy(seg, e)) for seg, other in lst]
                       for e, lst in enumerate(self.inc)]
        # seg_orients[id] = orient2d_val(a, b, S0) + orient2d_val(a, b, S1) (vectorised)
        segs = scene.segments
        if vec:
            A_ = np.array([sg.a for sg in segs], dtype=float).reshape(-1, 2)
            B_ = np.array([sg.b for sg in segs], dtype=float).reshape(-1, 2)
            ex_, ey_ = B_[:, 0] - A_[:, 0], B_[:, 1] - A_[:, 1]
            cols = []
            for S in (S0, S1):
                l_ = ex_ * (S[1] - A_[:, 1])
                r_ = ey_ * (S[0] - A_[:, 0])
                cols += [(l_ - r_).tolist(), (_ORIENT_BOUND * (np.abs(l_) + np.abs(r_))).tolist()]
            so = list(zip(*cols))
            self.seg_orients = {sg.id: so[k] for k, sg in enumerate(segs)}
        else:
            self.seg_orients = {sg.id: orient2d_val(sg.a, sg.b, S0) + orient2d_val(sg.a, sg.b, S1)
                                for sg in segs}
        self.rays = [e for e, c in enumerate(self.cls) if c > 0]
        self.deposits: list[Deposit] = []
        self.not_fv = [not ok for ok in self.seg_ok]
        # ever_top[id]: the segment was the top of some stack (visible from some source
        # point); a blocking segment never on top sees nothing of the source (dark)
        self.ever_top = [False] * len(scene.segments)
        for sid in self.clipped:
            self.not_fv[sid] = True
        self.events = 0
        self.swaps = 0
        # per processed block (every line swept over, Steps 2-4): (pts nearest to p*
        # first, src = None / "source0" / "source1", X = the first blocking segment
        # crossing the line beyond p* not incident to pts (-1 if none), n0 = how many
        # of pts are nearer to p* than X): the line's free stretch p*..X (§2.2 case vi)
        self.line_recs = []
        self._last_blocks = []
        # flat per-segment / per-endpoint data for the fast paths (_swap2, _src1)
        self._inc_set = [frozenset(seg for seg, _ in lst) for lst in self.inc]
        # per segment id: (ax, ay, bx - ax, by - ay, side), side = the sign of
        # orient(a, b, q) shared by every point q of the closed source when certain
        # (orient(a, b, S0) and orient(a, b, S1) certified and equal), else 0
        so = self.seg_orients
        self._seg_q = [None] * len(scene.segments)
        for sg in scene.segments:
            O0, e0, O1, e1 = so[sg.id]
            side = ((1 if O0 > 0 else -1)
                    if abs(O0) > e0 and abs(O1) > e1 and (O0 > 0) == (O1 > 0) else 0)
            self._seg_q[sg.id] = (sg.a[0], sg.a[1], sg.b[0] - sg.a[0], sg.b[1] - sg.a[1], side)
        self.mode = None                    # 'batch' or 'kinetic' once run (see _events)
        self._g1l = None                    # radial group ids around source1 (batch mode)

    @property
    def _XY(self):
        """Endpoints as an (n, 2) float array (built on first use)."""
        xy = self.__dict__.get("_xy_arr")
        if xy is None:
            xy = self._xy_arr = np.array(self.sc.endpoints, dtype=float).reshape(-1, 2)
        return xy

    # ----------------------------------------------------------------- helpers
    def _line_param_of_segment(self, sg) -> Fraction:
        """Exact source-line parameter where the segment's line meets the source line."""
        return line_source_param_exact(sg.a, sg.b, self.S0, self.S1)

    def _other_xy(self, seg, e):
        a, b = self.seg_xy[seg]
        sg = self.sc.segments[seg]
        return b if sg.a_id == e else a

    # ------------------------------------------------------------ block logic
    def _block(self, pts, C, pstar, L0, L1):
        """Analyse a block: endpoints ``pts`` (nearest to p* first) on line L = L0->L1.

        ``pstar`` is ('event', u, v) or ('src', S) for a source endpoint. Returns a dict
        with per-point side data, insertion indices into C and helpers.
        """
        P = self.sc.endpoints
        S0, S1 = self.S0, self.S1
        o1 = orient2d(L0, L1, S1)
        p2sign = o1 if o1 != 0 else -orient2d(L0, L1, S0)
        rank = {e: i for i, e in enumerate(pts)}
        plus, minus, coll = [], [], set()
        inc_xy = self.inc_xy
        lx, ly = L0
        dx, dy = L1[0] - lx, L1[1] - ly
        for i, e in enumerate(pts):
            pl, mi = [], []
            for seg, other, oxy in inc_xy[e]:
                # orient2d(L0, L1, oxy), float filter inlined
                l_ = dx * (oxy[1] - ly)
                r_ = dy * (oxy[0] - lx)
                d_ = l_ - r_
                if abs(d_) > 8.0 * _EPS * (abs(l_) + abs(r_)):
                    lr = 1 if d_ > 0 else -1
                else:
                    lr = orient2d(L0, L1, oxy)
                if lr == 0:
                    j = rank.get(other)
                    if j is not None and abs(j - i) == 1:
                        coll.add(min(i, j))
                    # else: cannot happen in a valid scene (T-junction on L)
                    continue
                (pl if lr == p2sign else mi).append((seg, oxy, lr))
            plus.append(self._sort_group(e, pl) if len(pl) > 1 else [x[0] for x in pl])
            minus.append(self._sort_group(e, mi) if len(mi) > 1 else [x[0] for x in mi])
        # insertion index of each point in C (number of C segments nearer than it)
        if pstar[0] == "event":
            _, u, v = pstar
            uxy, vxy = P[u], P[v]
            A, eA = orient2d_val(uxy, vxy, S0)
            Bv, eB = orient2d_val(uxy, vxy, S1)
            D = A - Bv
            eD = eA + eB + _EPS * abs(D)
            sD = 1 if D > 0 else -1
            good_D = abs(D) > 2.0 * eD
            so = self.seg_orients

            def ps_sign(seg):
                # sign of orient(seg, p*) = sign(A*O1 - B*O0) * sign(A - B)
                O0, e0, O1, e1 = so[seg]
                p1 = A * O1
                p2 = Bv * O0
                N = p1 - p2
                eN = (eA * abs(O1) + abs(A) * e1 + eA * e1 + eB * abs(O0) + abs(Bv) * e0
                      + eB * e0 + 4 * _EPS * (abs(p1) + abs(p2)))
                if good_D and abs(N) > 2.0 * eN:
                    return sD if N > 0 else -sD
                a, b = self.seg_xy[seg]
                return orient_at_line_point(a, b, uxy, vxy, S0, S1)
        else:
            S = pstar[1]

            def ps_sign(seg):
                a, b = self.seg_xy[seg]
                return orient2d(a, b, S)
        cache = {}

        def sgn_p(seg):
            r = cache.get(seg)
            if r is None:
                r = cache[seg] = ps_sign(seg)
            return r

        def nearer(seg, e):
            a, b = self.seg_xy[seg]
            return orient2d(a, b, P[e]) != sgn_p(seg)

        ins = []
        for e in pts:
            lo, hi = 0, len(C)
            while lo < hi:
                mid = (lo + hi) // 2
                if nearer(C[mid], e):
                    lo = mid + 1
                else:
                    hi = mid
            ins.append(lo)
        return dict(pts=pts, plus=plus, minus=minus, coll=coll, ins=ins, nearer=nearer,
                    p2sign=p2sign, L0=L0, L1=L1)

    def _sort_group(self, e, edges):
        """Edges at endpoint e on one side of L, in the order a nearly-parallel ray meets
        them: the edge pointing more backward (toward the source) first."""
        if len(edges) < 2:
            return [s for s, _, _ in edges]
        ex = self.sc.endpoints[e]

        def cmp(x, y):
            o = orient2d(ex, y[1], x[1]) * x[2]
            return -1 if o > 0 else (1 if o < 0 else 0)
        return [s for s, _, _ in sorted(edges, key=cmp_to_key(cmp))]

    def _merge(self, C, groups):
        """Insert groups (list of (ins_index, rank, [segs])) into C."""
        if not groups:
            return list(C)
        groups.sort(key=lambda g: (g[0], g[1]))
        out = []
        k = 0
        for idx, _, segs in groups:
            if idx > k:
                out.extend(C[k:idx])
                k = idx
            out.extend(segs)
        out.extend(C[k:])
        return out

    def _inner_stacks_after(self, B, C):
        """Stacks of the m-1 new inner regions after p* (S1 side configuration), listed
        in the new radial order (farthest pair first)."""
        pts, plus, minus, ins, coll = B["pts"], B["plus"], B["minus"], B["ins"], B["coll"]
        m = len(pts)
        res = []
        for q in range(m - 2, -1, -1):       # region between pts[q+1] (far) and pts[q]
            groups = []
            for j in range(m):
                segs = list(plus[j]) if j <= q else list(minus[j])
                if j == q and q in coll:
                    segs = segs + [self._coll_seg(pts[q], pts[q + 1])]
                if segs:
                    groups.append((ins[j], j, segs))
            res.append(self._merge(C, groups))
        return res

    def _coll_seg(self, e, f):
        for seg, other in self.inc[e]:
            if other == f:
                return seg
        raise AssertionError("collinear edge not found")

    def _check_tops(self, stack):
        if stack:
            self.ever_top[stack[0]] = True
        for seg in stack[1:]:
            self.not_fv[seg] = True

    # --------------------------------------------------------------- deposits
    def _point_info(self, B, upto):
        """Local-structure inputs for the first ``upto`` block points."""
        info = []
        for j in range(upto):
            e = B["pts"][j]
            info.append((e, bool(B["plus"][j]), bool(B["minus"][j]), self.marker[e]))
        coll = {q for q in B["coll"] if q + 1 < upto}
        return info, coll

    def _deposit_block(self, B, C, domain, s_star):
        """Deposit on the receivers of a block (paper's cases i-vii, generalised)."""
        pts = B["pts"]
        L0, L1 = B["L0"], B["L1"]
        src = {"all": None, "gt": "source0", "lt": "source1"}[domain]
        self.line_recs.append((tuple(pts), src, C[0] if C else -1,
                               B["ins"].count(0) if C else len(pts)))
        receivers = []
        if C:
            X = C[0]
            receivers.append((X, B["ins"].count(0)))
        receivers += self._graz_receivers(B, C, pts)
        for seg, npts in receivers:
            n = npts
            # P = the first n points; for a blocking receiver n = #points with ins == 0
            info, coll = self._point_info(B, n)
            if not info and src is None:
                continue
            t1 = local_tokens(info, coll, "p1", domain, src)
            t2 = local_tokens(info, coll, "p2", domain, src)
            if t1 == t2:
                continue
            a, b = self.seg_xy[seg]
            oa = orient2d(L0, L1, a)
            a_side = "p2" if oa == B["p2sign"] else "p1"
            t = _line_seg_param(L0, L1, a, b)
            if src is None:
                tag = (info[0][0], info[-1][0])
            else:
                tag = (src, info[-1][0])
            if callable(s_star):
                s_star = s_star()
            self.deposits.append(Deposit(seg, t, tag, tuple(x[0] for x in info), t1, t2,
                                         a_side, s_star, L0=L0, L1=L1))

    def _graz_receivers(self, B, C, pts):
        """Grazing segments receiving at a block: (segment, number of block points before
        its crossing) for those crossing L on the ray from p* nearer than C[0]. Uses
        B["L0"], B["L1"], B["pstar"] only."""
        L0, L1 = B["L0"], B["L1"]
        receivers = []
        # grazing receivers nearer than the first blocking crossing segment
        lx, ly = L0
        dx, dy = L1[0] - lx, L1[1] - ly
        bound = 8.0 * _EPS
        for g in self.graz:
            a, b = self.seg_xy[g]
            # orient2d(L0, L1, a / b), float filter inlined (exact when uncertain)
            l_, r_ = dx * (a[1] - ly), dy * (a[0] - lx)
            d_ = l_ - r_
            if abs(d_) > bound * (abs(l_) + abs(r_)):
                oa = 1 if d_ > 0 else -1
            else:
                oa = orient2d(L0, L1, a)
            if oa == 0:
                continue
            l_, r_ = dx * (b[1] - ly), dy * (b[0] - lx)
            d_ = l_ - r_
            if abs(d_) > bound * (abs(l_) + abs(r_)):
                ob = 1 if d_ > 0 else -1
            else:
                ob = orient2d(L0, L1, b)
            if oa * ob >= 0:
                continue
            sg = self.sc.segments[g]
            if sg.a_id in pts or sg.b_id in pts:
                continue
            # on the emit side of p*, i.e. the crossing lies on the ray from p*
            if not self._crosses_ray(B, g):
                continue
            if C and not self._graz_before(B, g, C[0]):
                continue
            n_before = sum(1 for e in pts if self._graz_after_point(B, g, e))
            receivers.append((g, n_before))
        return receivers

    def _crosses_ray(self, B, g):
        """The crossing of grazing segment g (known to straddle L) with L lies on the emit
        side, i.e. on the ray from p* that carries the block."""
        a, b = self.seg_xy[g]
        S0, S1 = self.S0, self.S1
        sig = self.sc.sigma
        ca = self.cls[self.sc.segments[g].a_id]
        cb = self.cls[self.sc.segments[g].b_id]
        if ca > 0 and cb > 0:
            return True
        # partly behind the source line: height of X = L ∩ g (filtered, else exact)
        L0, L1 = B["L0"], B["L1"]
        sg = self.sc.segments[g]
        v = _cross_height(L0, L1, a, b, self.src_orient[sg.a_id], self.src_orient[sg.b_id])
        if v is not None and abs(v[0]) > v[1]:
            return sig * v[0] > 0
        A = orient2d_exact(L0, L1, a)
        Bv = orient2d_exact(L0, L1, b)
        t = A / (A - Bv)
        X = (Fraction(a[0]) + t * (Fraction(b[0]) - Fraction(a[0])),
             Fraction(a[1]) + t * (Fraction(b[1]) - Fraction(a[1])))
        return sig * orient2d_exact(S0, S1, X) > 0

    def _graz_before(self, B, g, X):
        """Grazing segment g crosses L nearer to p* than segment X (exact)."""
        return _cross_order(B, self, g, X) < 0

    def _graz_after_point(self, B, g, e):
        """Block point e lies strictly between p* and g's crossing with L."""
        a, b = self.seg_xy[g]
        P = self.sc.endpoints
        return orient2d(a, b, P[e]) == self._pstar_side(B, g)

    def _pstar_side(self, B, g):
        a, b = self.seg_xy[g]
        if B["pstar"][0] == "event":
            _, u, v = B["pstar"]
            P = self.sc.endpoints
            return orient_at_line_point(a, b, P[u], P[v], self.S0, self.S1)
        return orient2d(a, b, B["pstar"][1])

    # -------------------------------------------------------------- the sweep
    def run(self) -> SweepResult:
        with _gc_paused():
            self._initial()
            self._events()
            self._final()
            self._horizon()
        return SweepResult(self.deposits, [not x for x in self.not_fv], self.events,
                           self.swaps, len(self.rays))

    def _radial_groups(self, S):
        """Rays sorted radially around source endpoint S (sigma-CCW from +d); collinear
        rays grouped, each group sorted by distance (nearest first)."""
        P = self.sc.endpoints
        sig = self.sc.sigma
        dx, dy = self.S1[0] - self.S0[0], self.S1[1] - self.S0[1]

        # float angles, stable sort, then near-ties repaired exactly
        if len(self.rays) >= 64:
            ra = np.array(self.rays, dtype=np.int64)
            XY = self._XY
            x, y = XY[ra, 0] - S[0], XY[ra, 1] - S[1]
            an = np.arctan2(sig * (dx * y - dy * x), dx * x + dy * y)
            idx = np.argsort(an, kind="stable")
            rays = ra[idx].tolist()
            angs = an[idx].tolist()
        else:
            def ang(e):
                x, y = P[e][0] - S[0], P[e][1] - S[1]
                return math.atan2(sig * (dx * y - dy * x), dx * x + dy * y)
            rays = sorted(self.rays, key=ang)
            angs = [ang(e) for e in rays]
        out = []
        i = 0
        n = len(rays)

        def cmp(a, b):
            o = sig * orient2d(S, P[a], P[b])
            return -1 if o > 0 else (1 if o < 0 else 0)
        groups = []
        while i < n:
            j = i + 1
            while j < n and angs[j] - angs[j - 1] <= 1e-9 * (1 + abs(angs[j])):
                j += 1
            run = rays[i:j]
            if len(run) > 1:
                run.sort(key=cmp_to_key(cmp))
                # collinear rays (exact) only inside a run of near-equal float angles
                start = len(groups)
                for e in run:
                    if len(groups) > start and cmp(groups[-1][-1], e) == 0:
                        groups[-1].append(e)
                    else:
                        groups.append([e])
            else:
                groups.append(run)
            i = j
        for gr in groups:
            if len(gr) > 1:
                gr.sort(key=cmp_to_key(self._cmp_height))
        return groups

    def _cmp_height(self, a, b):
        """-1 if a is nearer the source line than b (for points on one ray from it)."""
        P = self.sc.endpoints
        sig = self.sc.sigma
        ha = sig * orient2d_exact(self.S0, self.S1, P[a])
        hb = sig * orient2d_exact(self.S0, self.S1, P[b])
        return -1 if ha < hb else (1 if ha > hb else 0)

    def _initial(self):
        """Step 1 and 2: radial order just after source0, stacks, deposits on lines
        through source0."""
        S0 = self.S0
        P = self.sc.endpoints
        groups = self._radial_groups(S0)
        self._groups0 = groups
        # region 0 stack: segments with an F0-fixed end
        fs = sorted(self.fixed_start, key=cmp_to_key(self._cmp_fixed))
        active = [sid for _, sid, _ in fs]
        order = [F0]
        stacks = [None]
        stacks[0] = active
        self._check_tops(active)
        fast = True
        for gr in groups:
            m = len(gr)
            if m == 1 and fast:
                after = self._src1(gr[0], active, S0, "gt")
                order.append(gr[0])
                stacks.append(after)
                self._check_tops(after)
                active = after
                continue
            inc_ids = set()
            for e in gr:
                for seg, _ in self.inc[e]:
                    inc_ids.add(seg)
            C = [s for s in active if s not in inc_ids]
            L0, L1 = (S0, P[gr[0]]) if m == 1 else (P[gr[0]], P[gr[-1]])
            B = self._block(gr, C, ("src", S0), L0, L1)
            B["pstar"] = ("src", S0)
            self._deposit_block(B, C, "gt", 0)
            if m > 1:
                inner = self._inner_stacks_after(B, C)
            else:
                inner = []
            # outer stack after the group: C + S0-side (p1) edges of all points
            groups_ = []
            for j in range(m):
                if B["minus"][j]:
                    groups_.append((B["ins"][j], j, list(B["minus"][j])))
            after = self._merge(C, groups_)
            # new order: farthest first
            for r in range(m):
                order.append(gr[m - 1 - r])
                if r < m - 1:
                    stacks.append(inner[r])
                    self._check_tops(inner[r])
            stacks.append(after)
            self._check_tops(after)
            active = after
        order.append(FPI)
        self.order = order
        self.stacks = stacks
        self.pos = {e: i for i, e in enumerate(order)}

    def _src1(self, e, stack, S, domain):
        """A one-point block on the line S -> e through a source endpoint (Steps 2 / 4):
        _block + _deposit_block specialised. Returns the stack
        after the ray (C with e's S0-side edges inserted) for domain 'gt'."""
        P = self.sc.endpoints
        L1 = P[e]
        ex_, ey_ = L1
        Sx, Sy = S
        dx, dy = ex_ - Sx, ey_ - Sy
        # the general code's orient(S0, e, S1) (gt) / -orient(S1, e, S0) (lt) both equal
        # -orient(S0, S1, e) = -sigma for a ray e (cls[e] = sigma * orient(S0, S1, e) = 1)
        p2sign = -self.sc.sigma
        BND = _ORIENT_BOUND
        pl, mi = [], []
        for seg, other, oxy in self.inc_xy[e]:
            l_ = dx * (oxy[1] - Sy)
            r_ = dy * (oxy[0] - Sx)
            d_ = l_ - r_
            if abs(d_) > BND * (abs(l_) + abs(r_)):
                lr = 1 if d_ > 0 else -1
            else:
                lr = orient2d(S, L1, oxy)
                if lr == 0:
                    continue
            (pl if lr == p2sign else mi).append((seg, oxy, lr))
        iset = self._inc_set[e]
        C = list(stack) if iset.isdisjoint(stack) else [x for x in stack if x not in iset]
        ins = 0
        if C:
            segq, seg_xy = self._seg_q, self.seg_xy
            # Step 4 only asks whether e is nearer than C[0] (C is ordered along the ray)
            lo, hi = 0, (len(C) if domain == "gt" else 1)
            while lo < hi:
                mid = (lo + hi) >> 1
                sg = C[mid]
                sax, say, ex, ey, _ = segq[sg]
                # nearer: orient(X, e) != orient(X, S) (float filters inlined)
                l_ = ex * (Sy - say)
                r_ = ey * (Sx - sax)
                d_ = l_ - r_
                if abs(d_) > BND * (abs(l_) + abs(r_)):
                    sp = 1 if d_ > 0 else -1
                else:
                    sa, sb = seg_xy[sg]
                    sp = orient2d_exact_sign(sa, sb, S)
                l_ = ex * (ey_ - say)
                r_ = ey * (ex_ - sax)
                d_ = l_ - r_
                if abs(d_) > BND * (abs(l_) + abs(r_)):
                    oe = 1 if d_ > 0 else -1
                else:
                    sa, sb = seg_xy[sg]
                    oe = orient2d_exact_sign(sa, sb, L1)
                if oe != sp:
                    lo = mid + 1
                else:
                    hi = mid
            ins = lo
            if ins == 0:
                self._src1_deposit(C[0], e, S, domain, pl, mi, p2sign)
        self.line_recs.append(((e,), "source0" if domain == "gt" else "source1",
                               C[0] if C else -1, 0 if ins else 1))
        if self.graz:
            B = {"L0": S, "L1": L1, "pstar": ("src", S)}
            for g, nb in self._graz_receivers(B, C, (e,)):
                if nb == 1:
                    self._src1_deposit(g, e, S, domain, pl, mi, p2sign)
        if domain != "gt":
            return None
        if not mi:
            return C
        segs = [mi[0][0]] if len(mi) == 1 else self._sort2(e, mi)
        return C[:ins] + segs + C[ins:]

    def _src1_deposit(self, X, e, S, domain, pl, mi, p2sign):
        """Deposit of a one-point source block on receiver X when the local structures
        differ (memoised per flag pattern)."""
        src = "source0" if domain == "gt" else "source1"
        key = (bool(pl), bool(mi), self.marker[e], domain)
        tt = _TOK1.get(key)
        if tt is None:
            info = [(0, key[0], key[1], key[2])]
            t1 = local_tokens(info, set(), "p1", domain, "S")
            t2 = local_tokens(info, set(), "p2", domain, "S")
            tt = _TOK1[key] = (t1, t2) if t1 != t2 else False
        if not tt:
            return
        L1 = self.sc.endpoints[e]
        lab = {0: e, None: None, "S": src}
        t1 = tuple((k_, lab[x]) for k_, x in tt[0])
        t2 = tuple((k_, lab[x]) for k_, x in tt[1])
        a, b = self.seg_xy[X]
        a_side = "p2" if orient2d(S, L1, a) == p2sign else "p1"
        t = _line_seg_param(S, L1, a, b)
        self.deposits.append(Deposit(X, t, (src, e), (e,), t1, t2, a_side,
                                     0 if domain == "gt" else 1, L0=S, L1=L1))

    def _cmp_fixed(self, x, y):
        gx, sx, hx = x
        gy, sy, hy = y
        if gx != gy:
            # nearer to source0 first
            return -1 if gx < gy else 1
        # same fixed point: the edge making the larger angle with +d is met first
        P = self.sc.endpoints
        # both leave the common point c0 on the source line; compare directions
        fx = self._fixed_point(sx)
        o = self.sc.sigma * orient2d(fx, P[hy], P[hx])
        return -1 if o > 0 else (1 if o < 0 else 0)

    def _fixed_point(self, sid):
        sg = self.sc.segments[sid]
        return sg.a if self.cls[sg.a_id] <= 0 else sg.b

    def _push(self, i):
        """Schedule the adjacent pair at positions (i, i+1) if it swaps after s_now."""
        order = self.order
        a, b = order[i], order[i + 1]
        if a < 0 or b < 0:
            return
        P = self.sc.endpoints
        r = line_source_param(P[a], P[b], self.S0, self.S1)
        if r is None:
            return
        s, err = r
        if s + err <= 0 or s - err >= 1:
            return
        if s - err <= 0 or s + err >= 1 or abs(s - self.s_now_f) <= err + self.s_now_e:
            ex = line_source_param_exact(P[a], P[b], self.S0, self.S1)
            if not (0 < ex < 1) or (self.s_now_pair is not None and ex <= self._s_now_exact()):
                return
        elif s < self.s_now_f:
            return
        heapq.heappush(self.heap, (s, err, a, b))

    def _events(self):
        """Step 3: process the collinearity events in exact order (batch mode when the
        candidate set is small enough, else the kinetic heap; see the module docstring)."""
        ev = None
        if not self.force_kinetic and len(self.rays) >= self.batch_min_rays:
            ev = self._swap_events()
        try:
            if ev is None:
                self.mode = "kinetic"
                self._events_kinetic()
            else:
                self.mode = "batch"
                self._events_batch(ev)
        finally:
            # the swap closure refers back to the sweep (a reference cycle): dropped so
            # the sweep's state is freed by reference counting, not left to the cyclic
            # collector (its pass over ~7000 objects per 100 segments cost ~3 %)
            self._swap2 = None

    def _events_kinetic(self):
        """Step 3, kinetic form: a heap of the adjacent pairs' collinearity parameters."""
        self._swap2 = self._make_swap2()
        self.heap = []
        self.s_now_pair, self.s_now_f, self.s_now_e = None, -1.0, 0.0
        self._s_now_cache = None
        n = len(self.order)
        for i in range(n - 1):
            self._push(i)
        P = self.sc.endpoints
        heap = self.heap
        pos = self.pos
        order = self.order
        while heap:
            s, err, a, b = heapq.heappop(heap)
            if pos[b] != pos[a] + 1:
                continue
            batch = [(s, err, a, b)]
            while heap and heap[0][0] - heap[0][1] <= s + err:
                batch.append(heapq.heappop(heap))
            seen = set()
            batch = [x for x in batch if pos[x[3]] == pos[x[2]] + 1
                     and not ((x[2], x[3]) in seen or seen.add((x[2], x[3])))]
            if len(batch) > 1:
                ex = {}
                for x in batch:
                    ex[(x[2], x[3])] = line_source_param_exact(P[x[2]], P[x[3]], self.S0, self.S1)
                smin = min(ex.values())
                now = [x for x in batch if ex[(x[2], x[3])] == smin]
                for x in batch:
                    if ex[(x[2], x[3])] != smin:
                        heapq.heappush(heap, x)
                s_exact = smin
            else:
                now = batch
                s_exact = None
            # chain pairs into blocks
            starts = {}
            for x in now:
                starts[pos[x[2]]] = x
            used = set()
            for i0 in sorted(starts):
                if i0 in used:
                    continue
                j = i0
                while j in starts:
                    used.add(j)
                    j += 1
                # block occupies positions i0..j
                x = starts[i0]
                if j == i0 + 1:
                    self.events += 1
                    self.swaps += 1
                    self._swap2(i0, s_exact)
                    self._last_blocks.append((i0, 2))
                else:
                    self._process_block(i0, j + 1 - i0, (x[2], x[3]), s_exact)
            self.s_now_pair = (a, b)
            self._s_now_cache = s_exact
            self.s_now_f, self.s_now_e = s, err
            # schedule new adjacencies
            for (i_lo, m) in self._last_blocks:
                if i_lo - 1 >= 0:
                    self._push(i_lo - 1)
                if i_lo + m - 1 < n - 1:
                    self._push(i_lo + m - 1)
            self._last_blocks = []

    # ------------------------------------------------------- batch event queue
    def _swap_events(self):
        """All swap events of Step 3, precomputed (numpy), in exact order.

        Two rays swap inside the source iff their radial orders around source0 and
        source1 differ strictly (then orient(u, v, S0) and orient(u, v, S1) have opposite
        signs, i.e. line uv meets the open source), and then exactly once. The candidates
        are the inversions between the initial order (just after source0, exact) and the
        exact radial groups around source1; their parameters get a certified float
        interval, intervals are sorted by lower bound, and runs of overlapping intervals
        are ordered (and split into equal-parameter groups) with exact rationals.

        Returns (EA, EB, multi): pair lists in event order and {start index: (length,
        [(s_exact, pairs), ...])} for the overlapping runs; None when the candidate set is
        too large (or a radial order fails its exact check): the kinetic heap then runs.
        """
        seq = self.order[1:-1]
        R = len(seq)
        if R < 2:
            return [], [], {}, None
        P = self.sc.endpoints
        XY = self._XY
        g0 = np.full(len(P), -1, dtype=np.int64)
        for gi, gr in enumerate(self._groups0):
            for e in gr:
                g0[e] = gi
        seq_a = np.array(seq, dtype=np.int64)
        if not self._sorted_check(self.S0, seq_a, g0, XY):
            return None
        g1 = self._radial_rank(self.S1, XY)
        h = g1[seq_a]
        prefmax = np.maximum.accumulate(h)
        lo = np.searchsorted(prefmax, h, side="right")
        c = np.maximum(np.arange(R) - lo, 0)
        T = int(c.sum())
        if T > self.batch_limit:
            return None
        g0s = g0[seq_a]
        cc = np.cumsum(c)
        parts_a, parts_b = [], []
        q0 = 0
        while q0 < R:            # chunks of about a million candidate pairs
            q1 = int(np.searchsorted(cc, (cc[q0 - 1] if q0 else 0) + self._chunk, side="right"))
            q1 = min(max(q1, q0 + 1), R)
            cq = c[q0:q1]
            Tq = int(cq.sum())
            if Tq:
                qs = np.repeat(np.arange(q0, q1), cq)
                ps = np.repeat(lo[q0:q1], cq) + (np.arange(Tq) - np.repeat(np.cumsum(cq) - cq, cq))
                keep = (h[ps] > h[qs]) & (g0s[ps] != g0s[qs])
                parts_a.append(seq_a[ps[keep]])
                parts_b.append(seq_a[qs[keep]])
            q0 = q1
        a = np.concatenate(parts_a) if parts_a else np.zeros(0, dtype=np.int64)
        b = np.concatenate(parts_b) if parts_b else np.zeros(0, dtype=np.int64)
        K = len(a)
        if K == 0:
            return [], [], {}, None
        (S0x, S0y), (S1x, S1y) = self.S0, self.S1
        ax, ay, bx, by = XY[a, 0], XY[a, 1], XY[b, 0], XY[b, 1]
        dx, dy = bx - ax, by - ay
        l_, r_ = dx * (S0y - ay), dy * (S0x - ax)
        A, eA = l_ - r_, _ORIENT_BOUND * (np.abs(l_) + np.abs(r_))
        l_, r_ = dx * (S1y - ay), dy * (S1x - ax)
        Bv, eB = l_ - r_, _ORIENT_BOUND * (np.abs(l_) + np.abs(r_))
        D = A - Bv
        aD = np.abs(D)
        eD = eA + eB + _EPS * aD
        good = aD > 4.0 * eD
        with np.errstate(divide="ignore", invalid="ignore"):
            s = A / D
            err = 4.0 * ((eA + np.abs(s) * eD) / (aD - eD) + _EPS * np.abs(s)) + 1e-300
        exact = {}
        for k in np.flatnonzero(~good).tolist():       # ill-conditioned: exact value
            ex = line_source_param_exact(P[int(a[k])], P[int(b[k])], self.S0, self.S1)
            exact[k] = ex
            s[k] = float(ex)
            err[k] = 4.0 * _EPS * abs(s[k]) + 1e-300
        lo_ = s - err
        o = np.argsort(lo_, kind="stable")
        hi_s = (s + err)[o]
        lo_s = lo_[o]
        brk = np.empty(K, dtype=bool)
        brk[0] = True
        brk[1:] = lo_s[1:] > np.maximum.accumulate(hi_s)[:-1]
        starts = np.flatnonzero(brk)
        lens = np.diff(np.append(starts, K))
        EA = a[o].tolist()
        EB = b[o].tolist()
        codes = None
        if K > self.edge_codes_min * len(P):
            codes = self._edge_codes(a, b, ax, ay, dx, dy, o)
        multi = {}
        if len(starts) < K:
            orig = o.tolist()
            for st, ln in zip(starts[lens > 1].tolist(), lens[lens > 1].tolist()):
                vals = []
                for k in range(st, st + ln):
                    ex = exact.get(orig[k])
                    if ex is None:
                        ex = line_source_param_exact(P[EA[k]], P[EB[k]], self.S0, self.S1)
                    vals.append((ex, EA[k], EB[k]))
                vals.sort(key=lambda x: x[0])
                groups = []
                for ex, u, v in vals:
                    if groups and groups[-1][0] == ex:
                        groups[-1][1].append((u, v))
                    else:
                        groups.append((ex, [(u, v)]))
                multi[st] = (ln, groups)
        return EA, EB, multi, codes

    def _edge_codes(self, a, b, ax, ay, dx, dy, o):
        """Per swap event (u, v) = (a, b), in event order ``o``: the classification of the
        edges at u and v against L = uv that :meth:`_make_swap2` would compute (S1 side,
        S0 side, on L), when every sign is certain and no side needing a sort has two
        edges. Returns lists (flags, u's S1-side edge, v's S0-side edge, edge on L, u's
        S0-side edge, v's S1-side edge; -1 none, -2 several) with flags = -1 where swap2
        must classify itself; None when degrees are too high."""
        inc = self.inc_xy
        nP = len(inc)
        deg = np.fromiter((len(x) for x in inc), dtype=np.int64, count=nP)
        D = int(deg.max()) if nP else 0
        if D > 6:
            return None
        K = len(a)
        OX = np.zeros((nP, max(D, 1)))
        OY = np.zeros((nP, max(D, 1)))
        OID = np.full((nP, max(D, 1)), -9, dtype=np.int64)
        SEG = np.full((nP, max(D, 1)), -1, dtype=np.int64)
        for e, lst in enumerate(inc):
            for d, (seg, other, oxy) in enumerate(lst):
                OX[e, d], OY[e, d] = oxy
                OID[e, d] = -3 if other is None else other
                SEG[e, d] = seg
        plus_pos = -self.sc.sigma > 0         # S1 side of L is sign -sigma (see swap2)
        cpu = np.zeros(K, dtype=np.int64)
        cmu, cpv, cmv = cpu.copy(), cpu.copy(), cpu.copy()
        pus = np.full(K, -1, dtype=np.int64)
        mvs, cs, mus, pvs = pus.copy(), pus.copy(), pus.copy(), pus.copy()
        hascoll = np.zeros(K, dtype=bool)
        bad = np.zeros(K, dtype=bool)
        da, db = deg[a], deg[b]
        for d in range(D):
            for side, e, f, dg in ((0, a, b, da), (1, b, a, db)):
                valid = dg > d
                oid, seg = OID[e, d], SEG[e, d]
                on_l = valid & (oid == f)
                l_ = dx * (OY[e, d] - ay)
                r_ = dy * (OX[e, d] - ax)
                dd = l_ - r_
                bnd = _ORIENT_BOUND * (np.abs(l_) + np.abs(r_))
                pos_, neg_ = dd > bnd, dd < -bnd
                rest = valid & ~on_l
                bad |= rest & ~(pos_ | neg_)
                plus = rest & (pos_ if plus_pos else neg_)
                minus = rest & (neg_ if plus_pos else pos_)
                if side == 0:
                    cpu += plus
                    cmu += minus
                    pus = np.where(plus, seg, pus)
                    mus = np.where(minus, seg, mus)
                    cs = np.where(on_l & ~hascoll, seg, cs)
                    hascoll |= on_l
                else:
                    cpv += plus
                    cmv += minus
                    mvs = np.where(minus, seg, mvs)
                    pvs = np.where(plus, seg, pvs)
        bad |= (cpu >= 2) | (cmv >= 2)
        mus[cmu >= 2] = -2                    # several: swap2 filters by incidence
        pvs[cpv >= 2] = -2
        fl = ((cpu > 0).astype(np.int64) | ((cmu > 0) << 1) | ((cpv > 0) << 2)
              | ((cmv > 0) << 3) | (hascoll.astype(np.int64) << 4))
        fl[bad] = -1
        return (fl[o].tolist(), pus[o].tolist(), mvs[o].tolist(), cs[o].tolist(),
                mus[o].tolist(), pvs[o].tolist())

    def _sorted_check(self, S, seq, grp, XY):
        """Exact check that ``seq`` (endpoint ids) is in radial order around S with the
        group ids ``grp`` (equal ids = collinear with S, consecutive; increasing ids = a
        sigma-CCW turn). Float filter, exact sign when uncertain."""
        if len(seq) < 2:
            return True
        a, b = seq[:-1], seq[1:]
        ga, gb = grp[a], grp[b]
        Sx, Sy = S
        l_ = (XY[a, 0] - Sx) * (XY[b, 1] - Sy)
        r_ = (XY[a, 1] - Sy) * (XY[b, 0] - Sx)
        d = self.sc.sigma * (l_ - r_)
        bnd = _ORIENT_BOUND * (np.abs(l_) + np.abs(r_))
        sure = np.where(d > bnd, 1, np.where(d < -bnd, -1, 2))
        want = np.where(gb == ga + 1, 1, np.where(gb == ga, 0, 9))
        if np.any(want == 9):
            return False
        P = self.sc.endpoints
        for k in np.flatnonzero(sure != want).tolist():
            if sure[k] != 2:
                return False
            o = self.sc.sigma * orient2d_exact_sign(S, P[int(a[k])], P[int(b[k])])
            if o != want[k]:
                return False
        return True

    def _radial_rank(self, S, XY):
        """Exact radial group id (sigma-CCW from +d around S, collinear rays share an id)
        of every ray, as an array over endpoint ids (-1 for non-rays)."""
        rays = np.array(self.rays, dtype=np.int64)
        sig = self.sc.sigma
        dx, dy = self.S1[0] - self.S0[0], self.S1[1] - self.S0[1]
        vx, vy = XY[rays, 0] - S[0], XY[rays, 1] - S[1]
        ang = np.arctan2(sig * (dx * vy - dy * vx), dx * vx + dy * vy)
        srt = rays[np.argsort(ang, kind="stable")]
        P = self.sc.endpoints
        g = np.full(len(P), -1, dtype=np.int64)
        if len(srt) == 0:
            return g
        a, b = srt[:-1], srt[1:]
        l_ = (XY[a, 0] - S[0]) * (XY[b, 1] - S[1])
        r_ = (XY[a, 1] - S[1]) * (XY[b, 0] - S[0])
        d = sig * (l_ - r_)
        bnd = _ORIENT_BOUND * (np.abs(l_) + np.abs(r_))
        step = np.where(d > bnd, 1, np.where(d < -bnd, -1, 2))
        for k in np.flatnonzero(step == 2).tolist():
            step[k] = sig * orient2d_exact_sign(S, P[int(a[k])], P[int(b[k])])
        if np.any(step < 0):       # float angles misordered: exact comparison sort
            def cmp(x, y):
                o = sig * orient2d(S, P[x], P[y])
                return -1 if o > 0 else (1 if o < 0 else 0)
            srt = np.array(sorted(srt.tolist(), key=cmp_to_key(cmp)), dtype=np.int64)
            step = np.array([sig * orient2d(S, P[x], P[y])
                             for x, y in zip(srt[:-1].tolist(), srt[1:].tolist())], dtype=np.int64)
        g[srt] = np.concatenate(([0], np.cumsum(step)))
        self._g1 = g
        return g

    def _events_batch(self, ev):
        """Step 3, batch form: every swap in exact order (see _swap_events)."""
        EA, EB, multi, codes = ev
        if codes is not None:
            FL, PUS, MVS, CS, MUS, PVS = codes
        order, pos = self.order, self.pos
        K = len(EA)
        bounds = sorted(multi) + [K]
        k = 0
        self._swap2 = swap2 = self._make_swap2()
        for nxt in bounds:
            self.events += nxt - k
            self.swaps += nxt - k
            if codes is None:
                for a, b in zip(EA[k:nxt], EB[k:nxt]):
                    i = pos[a]
                    # a precedes b (initial order) until their single swap
                    if i + 1 != pos[b]:
                        raise AssertionError(f"swap event ({a}, {b}) of non-adjacent rays")
                    swap2(i, None)
            else:
                for a, b, fl, pus, mvs, cs, mus, pvs in zip(
                        EA[k:nxt], EB[k:nxt], FL[k:nxt], PUS[k:nxt], MVS[k:nxt], CS[k:nxt],
                        MUS[k:nxt], PVS[k:nxt]):
                    i = pos[a]
                    if i + 1 != pos[b]:
                        raise AssertionError(f"swap event ({a}, {b}) of non-adjacent rays")
                    swap2(i, None, fl, pus, mvs, cs, mus, pvs)
            if nxt == K:
                break
            ln, groups = multi[nxt]
            for s_exact, pairs in groups:
                self._batch_group(pairs, s_exact)
            k = nxt + ln
        self._last_blocks = []
        if K:
            g1 = self._g1.tolist()
            seq = order[1:-1]
            if any(g1[x] > g1[y] for x, y in zip(seq, seq[1:])):
                raise AssertionError("final radial order disagrees with source1's")
            self._g1l = g1

    def _batch_group(self, pairs, s_exact):
        """Pairs collinear at one exact parameter: chain adjacent ones into blocks."""
        order, pos = self.order, self.pos
        starts = {}
        for a, b in pairs:
            pa, pb = pos[a], pos[b]
            if abs(pa - pb) == 1:
                i0 = min(pa, pb)
                starts[i0] = (order[i0], order[i0 + 1])
        blocks = []
        used = set()
        total = 0
        for i0 in sorted(starts):
            if i0 in used:
                continue
            j = i0
            while j in starts:
                used.add(j)
                j += 1
            m = j + 1 - i0
            blocks.append((i0, m))
            total += m * (m - 1) // 2
        if total != len(pairs):
            raise AssertionError("simultaneous swap events do not form collinear blocks")
        for i0, m in blocks:
            if m == 2:
                self.events += 1
                self.swaps += 1
                self._swap2(i0, s_exact)
            else:
                self._process_block(i0, m, starts[i0], s_exact)

    def _make_swap2(self):
        """The two-ray swap (block m = 2) as a closure over the sweep
        state: :meth:`_process_block` with _block / _deposit_block / _inner_stacks_after
        inlined and specialised; same predicates, same results. ``swap2(i, s_exact)``
        exchanges u = order[i] and v = order[i+1] (the caller counts the event).

        Stack insertion ("is segment X of C nearer to p* than u / v?") uses the position
        tau of X's crossing along L (u at 0, v at 1): X is nearer than point e iff
        sign(orient(X, e)) != sign((X.b - X.a) x (u - v)) -- the general code's test
        orient(X, e) != orient(X, p*) with the constructed point p* replaced by the
        direction of L, equivalent because every X of C crosses L beyond p* (tau > tau*).
        When X's line misses the closed source, orient(X, p*) is the certified common
        sign of orient(X, S0) and orient(X, S1), precomputed.
        """
        order, stacks, pos = self.order, self.stacks, self.pos
        P = self.sc.endpoints
        inc_xy, inc_set = self.inc_xy, self._inc_set
        marker, not_fv, deposits, seg_xy = self.marker, self.not_fv, self.deposits, self.seg_xy
        S0, S1 = self.S0, self.S1
        sort2 = self._sort2
        BND = _ORIENT_BOUND
        tok2 = _TOK2
        msig = -self.sc.sigma
        segq = self._seg_q
        graz = bool(self.graz)
        graz_receivers = self._graz_receivers
        recs = self.line_recs
        ever_top = self.ever_top

        def tokens2(key):
            tt = tok2.get(key)
            if tt is None:
                info = [(0, key[0], key[1], key[2]), (1, key[3], key[4], key[5])]
                cl = {0} if key[6] else set()
                t1 = local_tokens(info, cl, "p1", "all", None)
                t2 = local_tokens(info, cl, "p2", "all", None)
                tt = tok2[key] = (t1, t2) if t1 != t2 else False
            return tt

        def deposit2(X, tt, u, v, L0, L1, p2sign, s_exact):
            lab = (u, v)
            t1 = tuple((k_, None if x is None else lab[x]) for k_, x in tt[0])
            t2 = tuple((k_, None if x is None else lab[x]) for k_, x in tt[1])
            a, b = seg_xy[X]
            a_side = "p2" if orient2d(L0, L1, a) == p2sign else "p1"
            t = _line_seg_param(L0, L1, a, b)
            if s_exact is None:
                s_exact = _LazyS(L0, L1, S0, S1)
            deposits.append(Deposit(X, t, lab, lab, t1, t2, a_side, s_exact, L0=L0, L1=L1))
            return s_exact

        def graz2(C, u, v, L0, L1, p2sign, key, s_exact):
            B = {"L0": L0, "L1": L1, "pstar": ("event", u, v)}
            for g, nb in graz_receivers(B, C, (u, v)):
                if nb == 2:
                    tt = tokens2(key)
                    if tt:
                        s_exact = deposit2(g, tt, u, v, L0, L1, p2sign, s_exact)

        def swap2(i, s_exact, fl=-1, pus=-1, mvs=-1, cs=-1, mus=-2, pvs=-2):
            u = order[i]
            v = order[i + 1]
            L0 = P[u]
            L1 = P[v]
            ux, uy = L0
            vx, vy = L1
            dx = vx - ux
            dy = vy - uy
            # u precedes v in the radial order until they swap, once: sigma *
            # orient(S1, u, v) < 0, so the S1 side of L is -sigma
            p2sign = msig
            # edges at u and v: S1 side (plus) / S0 side (minus) of L, or on L (coll)
            if fl >= 0:          # classified in advance (_edge_codes)
                hpu = (fl & 1) != 0
                mu_n = fl & 2
                pv_n = fl & 4
                hmv = (fl & 8) != 0
                pu = [pus] if hpu else []
                mv = [mvs] if hmv else []
                collseg = cs if fl & 16 else None
                if collseg is not None:
                    pu.append(collseg)
                # the edges to take out of stacks[i] (ids known when single per side)
                if mus == -2 or pvs == -2:
                    rm = None
                elif mus >= 0:
                    rm = (mus, pvs) if pvs >= 0 else (mus,)
                else:
                    rm = (pvs,) if pvs >= 0 else ()
            else:
                collseg = None
                pu = []
                mv = []
                rm = []
                mu_n = pv_n = 0
                for seg, other, oxy in inc_xy[u]:
                    if other == v:
                        if collseg is None:
                            collseg = seg
                        continue
                    l_ = dx * (oxy[1] - uy)
                    r_ = dy * (oxy[0] - ux)
                    d_ = l_ - r_
                    if abs(d_) > BND * (abs(l_) + abs(r_)):
                        lr = 1 if d_ > 0 else -1
                    else:
                        lr = orient2d(L0, L1, oxy)
                        if lr == 0:
                            continue
                    if lr == p2sign:
                        pu.append((seg, oxy, lr))
                    else:
                        mu_n += 1
                        rm.append(seg)
                for seg, other, oxy in inc_xy[v]:
                    if other == u:
                        continue
                    l_ = dx * (oxy[1] - uy)
                    r_ = dy * (oxy[0] - ux)
                    d_ = l_ - r_
                    if abs(d_) > BND * (abs(l_) + abs(r_)):
                        lr = 1 if d_ > 0 else -1
                    else:
                        lr = orient2d(L0, L1, oxy)
                        if lr == 0:
                            continue
                    if lr == p2sign:
                        pv_n += 1
                        rm.append(seg)
                    else:
                        mv.append((seg, oxy, lr))
                hpu = bool(pu)
                hmv = bool(mv)
                if len(pu) == 1:
                    pu = [pu[0][0]]
                elif pu:
                    pu = sort2(u, pu)
                if len(mv) == 1:
                    mv = [mv[0][0]]
                elif mv:
                    mv = sort2(v, mv)
                if collseg is not None:
                    pu.append(collseg)
            # C = stacks[i] without the edges at u and v. Before the swap region i holds
            # exactly u's S0-side edges, v's S1-side edges and the edge uv: taken out in
            # place (stacks[i] is replaced by the updated list anyway)
            st = stacks[i]
            C = st
            if st:
                if rm is None:
                    C = [x for x in st if x not in inc_set[u] and x not in inc_set[v]]
                else:
                    try:
                        if collseg is not None:
                            st.remove(collseg)
                        for x in rm:
                            st.remove(x)
                    except ValueError:        # not as expected: filter by incidence
                        C = [x for x in st if x not in inc_set[u] and x not in inc_set[v]]
            if not C:
                recs.append(((u, v), None, -1, 2))
                new = pu + mv
                if graz:
                    graz2(C, u, v, L0, L1, p2sign, (hpu, mu_n > 0, marker[u], pv_n > 0, hmv,
                                                   marker[v], collseg is not None), s_exact)
            else:
                nC = len(C)
                wcache = {}
                # u: binary search over C
                lo, hi = 0, nC
                while lo < hi:
                    mid = (lo + hi) >> 1
                    sg = C[mid]
                    sax, say, ex, ey, sw = segq[sg]
                    if not sw:
                        l_ = ey * dx
                        r_ = ex * dy
                        d_ = l_ - r_
                        if abs(d_) > BND * (abs(l_) + abs(r_)):
                            sw = 1 if d_ > 0 else -1
                        else:
                            sa, sb = seg_xy[sg]
                            sw = cross_diff_sign(sa, sb, L1, L0)
                            if sw == 0:
                                sw = orient_at_line_point(sa, sb, L0, L1, S0, S1)
                        wcache[sg] = sw
                    l_ = ex * (uy - say)
                    r_ = ey * (ux - sax)
                    d_ = l_ - r_
                    if abs(d_) > BND * (abs(l_) + abs(r_)):
                        oe = 1 if d_ > 0 else -1
                    else:
                        sa, sb = seg_xy[sg]
                        oe = orient2d_exact_sign(sa, sb, L0)
                    if oe != sw:
                        lo = mid + 1
                    else:
                        hi = mid
                i_u = lo
                # v: nearer than u implies nearer than v (C is ordered along L)
                hi = nC
                while lo < hi:
                    mid = (lo + hi) >> 1
                    sg = C[mid]
                    sax, say, ex, ey, sw = segq[sg]
                    if not sw:
                        sw = wcache.get(sg, 0)
                    if not sw:
                        l_ = ey * dx
                        r_ = ex * dy
                        d_ = l_ - r_
                        if abs(d_) > BND * (abs(l_) + abs(r_)):
                            sw = 1 if d_ > 0 else -1
                        else:
                            sa, sb = seg_xy[sg]
                            sw = cross_diff_sign(sa, sb, L1, L0)
                            if sw == 0:
                                sw = orient_at_line_point(sa, sb, L0, L1, S0, S1)
                    l_ = ex * (vy - say)
                    r_ = ey * (vx - sax)
                    d_ = l_ - r_
                    if abs(d_) > BND * (abs(l_) + abs(r_)):
                        oe = 1 if d_ > 0 else -1
                    else:
                        sa, sb = seg_xy[sg]
                        oe = orient2d_exact_sign(sa, sb, L1)
                    if oe != sw:
                        lo = mid + 1
                    else:
                        hi = mid
                i_v = lo
                recs.append(((u, v), None, C[0], 2 if i_v == 0 else (1 if i_u == 0 else 0)))
                # deposit on X = C[0] only when both points are nearer than X (n = 2;
                # n = 1 gives equal local structures on both sides, n = 0 none)
                key = None
                if i_u == 0 and i_v == 0:
                    key = (hpu, mu_n > 0, marker[u], pv_n > 0, hmv, marker[v],
                           collseg is not None)
                    tt = tokens2(key)
                    if tt:
                        s_exact = deposit2(C[0], tt, u, v, L0, L1, p2sign, s_exact)
                if graz:
                    if key is None:
                        key = (hpu, mu_n > 0, marker[u], pv_n > 0, hmv, marker[v],
                               collseg is not None)
                    graz2(C, u, v, L0, L1, p2sign, key, s_exact)
                c0 = C[0]
                if mv:
                    C[i_v:i_v] = mv
                if pu:
                    C[i_u:i_u] = pu
                new = C
                # fully visible (below a top): C[1:] already were below C[0] in stacks[i]
                top = new[0]
                if top != c0:
                    not_fv[c0] = True
                for x in pu:
                    if x != top:
                        not_fv[x] = True
                for x in mv:
                    if x != top:
                        not_fv[x] = True
            stacks[i] = new
            if new:
                ever_top[new[0]] = True
            if not C and len(new) > 1:
                for x in new[1:]:
                    not_fv[x] = True
            order[i] = v
            order[i + 1] = u
            pos[v] = i
            pos[u] = i + 1

        return swap2

    def _sort2(self, e, edges):
        """_sort_group with the two-edge case inlined (same comparisons as sorted())."""
        if len(edges) == 2:
            x0, x1 = edges
            if orient2d(self.sc.endpoints[e], x0[1], x1[1]) * x1[2] > 0:
                return [x1[0], x0[0]]
            return [x0[0], x1[0]]
        return self._sort_group(e, edges)

    def _s_now_exact(self):
        if self._s_now_cache is None:
            a, b = self.s_now_pair
            P = self.sc.endpoints
            self._s_now_cache = line_source_param_exact(P[a], P[b], self.S0, self.S1)
        return self._s_now_cache

    def _process_block(self, i, m, pair, s_exact):
        order, stacks, pos = self.order, self.stacks, self.pos
        P = self.sc.endpoints
        pts = order[i:i + m]          # nearest first before p*
        self.events += 1
        self.swaps += m * (m - 1) // 2
        inc_ids = set()
        for e in pts:
            for seg, _ in self.inc[e]:
                inc_ids.add(seg)
        C = [sgid for sgid in stacks[i] if sgid not in inc_ids]
        u, v = pair
        B = self._block(pts, C, ("event", u, v), P[pts[0]], P[pts[-1]])
        B["pstar"] = ("event", u, v)
        self._deposit_block(B, C, "all", s_exact if s_exact is not None
                            else (lambda: line_source_param_exact(P[u], P[v], self.S0, self.S1)))
        inner = self._inner_stacks_after(B, C)
        for r in range(m):
            e = pts[m - 1 - r]
            order[i + r] = e
            pos[e] = i + r
        for r in range(m - 1):
            stacks[i + r] = inner[r]
            self._check_tops(inner[r])
        self._last_blocks = self._last_blocks + [(i, m)]

    def _final(self):
        """Step 4: lines through source1 (order just before source1)."""
        S1 = self.S1
        P = self.sc.endpoints
        order, stacks = self.order, self.stacks
        sig = self.sc.sigma
        i = 1
        n = len(order)
        g1 = self._g1l        # exact radial groups around source1 (batch mode) or None
        while i < n - 1:
            j = i + 1
            if g1 is not None:
                gi = g1[order[i]]
                while j < n - 1 and g1[order[j]] == gi:
                    j += 1
            else:
                while j < n - 1 and orient2d(S1, P[order[i]], P[order[j]]) == 0:
                    j += 1
            pts = order[i:j]
            m = len(pts)
            if m == 1:
                self._src1(pts[0], stacks[i - 1], S1, "lt")
                i = j
                continue
            inc_ids = set()
            for e in pts:
                for seg, _ in self.inc[e]:
                    inc_ids.add(seg)
            C = [s for s in stacks[i - 1] if s not in inc_ids]
            L0, L1 = (S1, P[pts[0]]) if m == 1 else (P[pts[0]], P[pts[-1]])
            B = self._block(pts, C, ("src", S1), L0, L1)
            B["pstar"] = ("src", S1)
            self._deposit_block(B, C, "lt", 1)
            i = j

    def _horizon(self):
        """Segments crossing the source line (outside the source): a point tagged
        ("source0", "source1") where they leave the emit side."""
        for sid in self.clipped:
            a, b = self.seg_xy[sid]
            t = _line_seg_param(self.S0, self.S1, a, b)
            sg = self.sc.segments[sid]
            a_side = "in" if self.cls[sg.a_id] > 0 else "out"
            self.deposits.append(Deposit(sid, t, ("source0", "source1"), (), (), (), a_side,
                                         None, horizon=True, L0=self.S0, L1=self.S1))


def _line_seg_param(L0, L1, a, b) -> float:
    oa = (L1[0] - L0[0]) * (a[1] - L0[1]) - (L1[1] - L0[1]) * (a[0] - L0[0])
    ob = (L1[0] - L0[0]) * (b[1] - L0[1]) - (L1[1] - L0[1]) * (b[0] - L0[0])
    return oa / (oa - ob)


def _cross_height(L0, L1, a, b, Oa, Ob):
    """(value, error bound) of orient(S0, S1, L ∩ ab) = (A Ob - B Oa) / (A - B), with
    A, B = orient(L0, L1, a / b) and (Oa, Ob) the filtered orient(S0, S1, a / b) (orient
    is affine in its last point); None when the float denominator is not certain."""
    A, eA = orient2d_val(L0, L1, a)
    Bv, eB = orient2d_val(L0, L1, b)
    oa, ea = Oa
    ob, eb = Ob
    D = A - Bv
    eD = eA + eB + _EPS * abs(D)
    if not abs(D) > 2.0 * eD:
        return None
    p1 = A * ob
    p2 = Bv * oa
    N = p1 - p2
    eN = (eA * abs(ob) + abs(A) * eb + eA * eb + eB * abs(oa) + abs(Bv) * ea + eB * ea
          + 4 * _EPS * (abs(p1) + abs(p2)))
    v = N / D
    return v, 2.0 * ((eN + abs(v) * eD) / (abs(D) - eD) + 2 * _EPS * abs(v)) + 1e-300


def _cross_order(B, sw, g, X):
    """-1 if segment g crosses line L nearer to p* than segment X (both cross L)."""
    L0, L1 = B["L0"], B["L1"]
    ov = sw.src_orient
    segs = sw.sc.segments
    sg, sx = segs[g], segs[X]
    vg = _cross_height(L0, L1, sg.a, sg.b, ov[sg.a_id], ov[sg.b_id])
    if vg is not None:
        vx = _cross_height(L0, L1, sx.a, sx.b, ov[sx.a_id], ov[sx.b_id])
        if vx is not None and abs(vg[0] - vx[0]) > vg[1] + vx[1]:
            # heights are sigma * these values
            return -1 if sw.sc.sigma * (vg[0] - vx[0]) < 0 else 1

    def crossing(seg):
        a, b = sw.seg_xy[seg]
        A = orient2d_exact(L0, L1, a)
        Bv = orient2d_exact(L0, L1, b)
        t = A / (A - Bv)
        return (Fraction(a[0]) + t * (Fraction(b[0]) - Fraction(a[0])),
                Fraction(a[1]) + t * (Fraction(b[1]) - Fraction(a[1])))
    S0, S1 = sw.S0, sw.S1
    hg = sw.sc.sigma * orient2d_exact(S0, S1, crossing(g))
    hx = sw.sc.sigma * orient2d_exact(S0, S1, crossing(X))
    return -1 if hg < hx else 1


def local_tokens(info, coll, side, domain, src):
    """The local structure of the visible source near p* for a viewpoint just beside the
    line, on side 'p1' (S0 side) or 'p2' (S1 side).

    ``info``: block points nearest-to-source first, as (label, blocks_above, blocks_below,
    marker) -- "above" = source parameters greater than the point's threshold (edges on
    the S1 side). ``coll``: indices q with a blocking edge on L between points q, q+1.
    ``domain``: 'all' (p* inside the source), 'gt' (p* = source0: only s > 0), 'lt'
    (p* = source1: only s < 1). Returns a tuple of ('s'|'e', label) tokens in increasing s;
    label None means the piece continues beyond the local neighbourhood.
    """
    n = len(info)
    # rank of point j in increasing-s threshold order
    if side == "p1":
        rank = list(range(n))
    else:
        rank = [n - 1 - j for j in range(n)]
    by_rank = [0] * n
    for j in range(n):
        by_rank[rank[j]] = j

    def vis(k):
        for j in range(n):
            below = rank[j] < k
            if below and info[j][1]:
                return False
            if not below and info[j][2]:
                return False
        for q in coll:
            if (rank[q] < k) != (rank[q + 1] < k):
                return False
        return True

    if domain == "all":
        k_first, k_last, lab_first, lab_last = 0, n, None, None
    elif domain == "gt":
        lab_first, lab_last = src, None
        k_first, k_last = (n, n) if side == "p2" else (0, n)
    else:
        lab_first, lab_last = None, src
        k_first, k_last = (0, n) if side == "p2" else (0, 0)
    toks = []
    prev = vis(k_first)
    if prev:
        toks.append(("s", lab_first))
    for k in range(k_first + 1, k_last + 1):
        j = by_rank[k - 1]
        lab = info[j][0]
        cur = vis(k)
        if prev and not cur:
            toks.append(("e", lab))
        elif cur and not prev:
            toks.append(("s", lab))
        elif cur and prev and info[j][3]:
            toks.append(("e", lab))
            toks.append(("s", lab))
        prev = cur
    if prev:
        toks.append(("e", lab_last))
    return tuple(toks)
