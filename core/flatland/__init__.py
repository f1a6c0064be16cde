# SPDX-License-Identifier: GPL-3.0-or-later
"""Discontinuity meshing in flatland (Ghali & Stewart 1996, §2), the engine §3 casts with.

Usage::

    from core import flatland
    mesh = flatland.compute(flatland.FlatlandScene(source=((0, 0), (1, 0)), emit="right",
                                                   polygons=[...], polylines=[...],
                                                   grazing=[...], points=[...]))
    for seg in mesh.segments:
        seg.points      # DiscontinuityPoint(t, xy, pairs, line), sorted by t
        seg.cells       # Cell(t0, t1, pieces=[Piece(s0, s1, d0, d1)], tokens)
        seg.fully_visible
    mesh.events, mesh.swaps

Semantics
---------
* Side: only the open half-plane on the ``emit`` side of the directed line
  source[0]->source[1] receives light; parts of segments on the line or behind it are
  ignored (they neither block nor receive; their cells have an empty backprojection).
* Visibility: a source point p(s) is visible from viewpoint q iff the open segment
  (q, p(s)) meets no blocking segment other than q's own segment. The backprojection is
  the list of positive-length maximal visible intervals of s in [0, 1] ("pieces"), in
  increasing s, each delimited by the endpoint (id) whose projection bounds it, or
  "source0"/"source1". Grazing rays (through an endpoint) are measure zero and never
  matter: this closure convention makes the backprojection constant on open cells.
* Point obstacles and the endpoints of *grazing* segments block nothing; when such a
  point is visible and projects strictly inside a piece, it splits the piece (both parts
  delimited by the point) -- "it appears in the backprojection".
* Discontinuity points: interior points of a segment where the backprojection changes;
  each carries the pair(s) <u v> of the line(s) producing it: (nearest-to-the-source
  endpoint of the collinear run, farthest one), or ("source0"|"source1", endpoint) for
  lines through the source's ends; ``line`` lists every endpoint of the run. A segment
  crossing the source line gets a point there tagged ("source0", "source1").
* Cells: the open intervals between consecutive points; pieces are evaluated at the cell
  midpoint. Adjacent cells always differ (points are deposited only where the local
  structure changes).
* fully_visible: the whole source is visible from every point of the segment.

Counters: ``events`` = lines swept over (blocks of collinear endpoints, §2.1 Step 3),
``swaps`` = adjacent ray exchanges, ``rays`` = emit-side endpoints.

Backprojections (§2.2): seeds are the fully visible segments (whole source; with point
markers, the whole source split by the visible markers). From them the backprojection is
propagated from segment to segment (Figure 7, :class:`backprojection.Propagator`): for a
discontinuity point w of an unknown segment S on a line <v u> (u nearest to w) and a
known segment T at u, the backprojection of T's cell next to u is updated across the
discontinuity lines through u in radial order (turning into T's lit side, never across
u's other blocking edges) until the ray u->w, then -- what the paper's description
leaves out -- across every discontinuity line meeting the free stretch (u, w) (in order
along it), and across the other lines through w on the arrival side; that is the cell
of S beside w. Segments sharing an endpoint u are also linked directly (*vertex links*:
the turn around u from T ends on S, arriving on its lit side; trace seed "vertex").
Along a segment it goes cell to cell. Only segments whose line misses the
closed source take part (elsewhere the two sides see different halves of the source).
Segments no link reaches (no discontinuity point, a line through the source, an
unreachable component: one seed per component) are seeded directly
(backprojection.DirectSeeder: one batched numpy pass, certified float signs, exact
rationals only when ambiguous) and counted in
``FlatlandMesh.direct_seeds`` (``propagated_seeds``, ``fully_visible_seeds``; ``trace``
records each seed's path). ``compute(scene, seeding="direct")`` seeds every segment
that is not fully visible directly (the reference).

For the D1 caster (§3): pass the light's chord in the plane as ``source``, the slices of
the scene faces as ``polygons``/``polylines``, the generator edges as ``grazing`` (they
receive a mesh, block nothing, and their endpoints appear in backprojections) and
vertices the plane only touches as ``points``. Cells with a non-empty backprojection
are the D1 discontinuity segments. Exact positions: ``DiscontinuityPoint.t_exact``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

from .scene import FlatlandError, FlatlandScene, Segment
from .sweep import Sweep, _gc_paused
from .backprojection import (DirectSeeder, Geometry, LazyPoint, WHOLE, direct_tokens,
                             replace_local)
from ..predicates import orient2d_exact

__all__ = ["FlatlandScene", "FlatlandError", "compute", "FlatlandMesh", "SegmentMesh",
           "DiscontinuityPoint", "Cell", "Piece"]


@dataclass
class Piece:
    s0: float
    s1: float
    d0: object
    d1: object


@dataclass
class Cell:
    t0: float
    t1: float
    pieces: list
    tokens: tuple


@dataclass
class DiscontinuityPoint:
    t: float
    xy: tuple
    pairs: list              # [(u, v), ...] generating endpoint pairs
    lines: list              # [tuple of endpoints on the line nearer the source than the point]
    t_exact: Fraction = None


@dataclass
class SegmentMesh:
    id: int
    a: tuple
    b: tuple
    a_id: int
    b_id: int
    kind: str
    blocking: bool
    fully_visible: bool
    points: list = field(default_factory=list)
    cells: list = field(default_factory=list)


@dataclass
class FlatlandMesh:
    scene: FlatlandScene
    segments: list
    events: int
    swaps: int
    rays: int
    discontinuity_points: int
    cells: int
    seeding: str = "propagate"
    direct_seeds: int = 0         # seeds computed by the direct visibility computation
    propagated_seeds: int = 0     # seeds reached by segment-to-segment propagation (§2.2)
    fully_visible_seeds: int = 0  # seeds on fully visible segments (whole source)
    trace: dict = None            # per segment id: how its seed was obtained (debugging)


def _scaled_points(points):
    """{point: (X, Y)} integer coordinates of float points on one common power-of-two
    scale (x = X / D for one D over all of them): exact 2x2 determinants of these points
    by plain integer arithmetic (:func:`_exact_t`)."""
    rat = {}
    for p in points:
        if type(p[0]) is float and type(p[1]) is float and p not in rat:
            rat[p] = (p[0].as_integer_ratio(), p[1].as_integer_ratio())
    if not rat:
        return {}
    D = max(max(rx[1], ry[1]) for rx, ry in rat.values())      # denominators: powers of 2
    return {p: (rx[0] * (D // rx[1]), ry[0] * (D // ry[1])) for p, (rx, ry) in rat.items()}


def _exact_t(dep, a, b, rc=None):
    """Exact parameter along a->b of the deposit's line (scaled-integer arithmetic;
    ``rc``: :func:`_scaled_points` of the scene's points, the common scale cancels)."""
    L0, L1 = dep.L0, dep.L1
    if rc is not None:
        q0, q1, qa, qb = rc.get(L0), rc.get(L1), rc.get(a), rc.get(b)
        if q0 is not None and q1 is not None and qa is not None and qb is not None:
            l0x, l0y = q0
            ex, ey = q1[0] - l0x, q1[1] - l0y
            A = ex * (qa[1] - l0y) - ey * (qa[0] - l0x)
            B = ex * (qb[1] - l0y) - ey * (qb[0] - l0x)
            return Fraction(A, A - B)
    xs = (L0[0], L0[1], L1[0], L1[1], a[0], a[1], b[0], b[1])
    if all(type(x) is float for x in xs):
        r = [x.as_integer_ratio() for x in xs]
        D = max([d for _, d in r])        # denominators are powers of two
        l0x, l0y, l1x, l1y, ax, ay, bx, by = [n * (D // d) for n, d in r]
        ex, ey = l1x - l0x, l1y - l0y
        A = ex * (ay - l0y) - ey * (ax - l0x)
        B = ex * (by - l0y) - ey * (bx - l0x)
        return Fraction(A, A - B)
    A = orient2d_exact(L0, L1, a)
    B = orient2d_exact(L0, L1, b)
    return A / (A - B)


def _group_deposits(deps, a, b, rc):
    """Deposits on segment a->b grouped by exact position (exact rational t, never a
    tolerance), in increasing t, each group in deposit order: sorted by the correctly
    rounded float of t (monotone in t), exact comparisons only inside runs of equal
    floats."""
    if len(deps) == 1:
        return [([deps[0]], _exact_t(deps[0], a, b, rc))]
    items = []
    for d in deps:
        te = _exact_t(d, a, b, rc)
        items.append((te.numerator / te.denominator, te, d))
    items.sort(key=lambda x: x[0])
    groups = []
    i, n = 0, len(items)
    while i < n:
        j = i + 1
        while j < n and items[j][0] == items[i][0]:
            j += 1
        run = items[i:j] if j - i == 1 else sorted(items[i:j], key=lambda x: x[1])
        for _, te, d in run:
            if groups and groups[-1][1] == te:
                groups[-1][0].append(d)
            else:
                groups.append(([d], te))
        i = j
    return groups


def compute(scene: FlatlandScene, seeding: str = "propagate", verify: bool = False,
            link_filter=None) -> FlatlandMesh:
    """Sweep (§2.1) then backprojections (§2.2); see the module docstring.

    ``seeding="propagate"`` (default): fully visible segments are the seeds and the
    backprojection travels from segment to segment around endpoints (Figure 7, with the
    walk from u to w, :class:`backprojection.Propagator`); segments no link reaches are
    seeded directly (counted in ``FlatlandMesh.direct_seeds``). ``seeding="direct"``:
    every segment that is not fully visible is seeded by the direct computation (the
    reference). ``verify=True`` checks every propagated seed against the direct one.
    ``link_filter(target_segment, u, T, line_tag) -> bool`` restricts the links tried
    (tests use it to force a given link); ``FlatlandMesh.trace`` records, per segment,
    how its seed was obtained (link: u, T, the lines crossed turning around u, walking to w
    and turning at w, each with whether it changed the backprojection)."""
    if seeding not in ("propagate", "direct"):
        raise ValueError(f"seeding must be 'propagate' or 'direct', got {seeding!r}")
    # the backprojection phase allocates many small acyclic objects (tokens, rationals):
    # pause the cyclic garbage collector as the sweep does (its generation-2 passes
    # would rescan the whole scene over and over)
    with _gc_paused():
        return _compute(scene, seeding, verify, link_filter)


def _compute(scene, seeding, verify, link_filter):
    sw = Sweep(scene)
    res = sw.run()
    geom = Geometry(scene)
    by_seg: dict = {}
    for d in res.deposits:
        by_seg.setdefault(d.seg, []).append(d)
    blockers = {}
    for sg in scene.segments:
        if sg.blocking and sw.seg_ok[sg.id]:
            g0 = None
            if sw.cls[sg.a_id] <= 0 or sw.cls[sg.b_id] <= 0:
                g0 = sw._line_param_of_segment(sg)
            blockers[sg.id] = (sg.a, sg.b, sg.a_id, sg.b_id, sw.cls[sg.a_id], sw.cls[sg.b_id], g0)
    markers = [e for e, m in enumerate(sw.marker) if m and sw.cls[e] > 0]
    seeder = DirectSeeder(scene, geom, blockers, markers)
    # pass 1: points and dark cells of every segment
    plan = []
    rc = _scaled_points(list(scene.endpoints) + [scene.s0, scene.s1])
    for sg in scene.segments:
        deps = by_seg.get(sg.id, [])
        # group deposits by exact position (exact rational t, never a tolerance)
        groups = _group_deposits(deps, sg.a, sg.b, rc) if deps else []
        fv = bool(res.fully_visible[sg.id]) if sg.blocking else False
        pts = []
        for ds, te in groups:
            t = te.numerator / te.denominator      # = float(te), correctly rounded
            xy = (sg.a[0] + t * (sg.b[0] - sg.a[0]), sg.a[1] + t * (sg.b[1] - sg.a[1]))
            pts.append(DiscontinuityPoint(t, xy, [d.tag for d in ds], [d.line for d in ds], te))
        bounds = [0.0] + [p.t for p in pts] + [1.0]
        emit = [True] * (len(bounds) - 1)
        if not sw.seg_ok[sg.id]:
            emit = [False] * len(emit)
        # horizon handling: cells on the far side of a source-line crossing are dark
        for k, (ds, te) in enumerate(groups):
            for d in ds:
                if d.horizon:
                    if d.a_side == "in":
                        for c in range(k + 1, len(emit)):
                            emit[c] = False
                    else:
                        for c in range(0, k + 1):
                            emit[c] = False
        plan.append((sg, groups, pts, bounds, emit, fv))
    # pass 2: seeds, propagated cell to cell along each segment (§2.2 updates)
    toks_of = [[None] * (len(p[3]) - 1) for p in plan]
    trace: dict = {}

    def midpoint(sid, c):
        sg, bounds = plan[sid][0], plan[sid][3]
        tm = 0.5 * (bounds[c] + bounds[c + 1])
        return (sg.a[0] + tm * (sg.b[0] - sg.a[0]), sg.a[1] + tm * (sg.b[1] - sg.a[1]))

    def fill(sid, c, toks):
        sg, groups, _, _, emit, _ = plan[sid]
        row = toks_of[sid]
        row[c] = toks
        for k in range(c + 1, len(row)):
            if not emit[k] or row[k] is not None:
                break
            row[k] = _cross_group(geom, scene, sg, groups[k - 1], row[k - 1], True)
        for k in range(c - 1, -1, -1):
            if not emit[k] or row[k] is not None:
                break
            row[k] = _cross_group(geom, scene, sg, groups[k], row[k + 1], False)

    def open_cells(sid):
        emit, row = plan[sid][4], toks_of[sid]
        return [c for c in range(len(row)) if emit[c] and row[c] is None
                and (c == 0 or not emit[c - 1] or row[c - 1] is not None)]

    def seed_directly(sids, kind="direct"):
        xs, owns, at = [], [], []
        for sid in sids:
            for c in open_cells(sid):
                xs.append(midpoint(sid, c))
                owns.append(sid)
                at.append((sid, c))
        sd = seeder if kind == "direct" else DirectSeeder(scene, geom, {}, markers)
        for (sid, c), tk in zip(at, sd.tokens_batch(xs, owns)):
            if toks_of[sid][c] is None:
                fill(sid, c, tk)
                trace[sid] = {"seed": kind, "cell": c}
        return len(at)

    n_direct = n_prop = n_fv = 0
    need = [p[0].id for p in plan if any(p[4])]
    fvs = [sid for sid in need if plan[sid][5]]
    if seeding == "direct":
        if markers:
            n_direct += seed_directly(need)
        else:
            for sid in fvs:
                fill(sid, open_cells(sid)[0], WHOLE)
                trace[sid] = {"seed": "whole", "cell": 0}
                n_fv += 1
            n_direct += seed_directly([s for s in need if not plan[s][5]])
    else:
        if markers:
            n_fv += seed_directly(fvs, kind="markers")
        else:
            for sid in fvs:
                c = open_cells(sid)[0]
                fill(sid, c, WHOLE)
                trace[sid] = {"seed": "whole", "cell": c}
                n_fv += 1
        n_direct_, n_prop = _propagate(scene, sw, geom, plan, toks_of, trace, need, fill,
                                       seed_directly, seeder, midpoint, verify, link_filter,
                                       open_cells)
        n_direct += n_direct_
    out = []
    n_pts = n_cells = 0
    for sg, groups, pts, bounds, emit, fv in plan:
        cells = []
        row = toks_of[sg.id]
        for c in range(len(bounds) - 1):
            t0, t1 = bounds[c], bounds[c + 1]
            if not emit[c]:
                cells.append(Cell(t0, t1, [], ()))
                continue
            toks = row[c]
            cells.append(Cell(t0, t1, _pieces(geom, scene, sg, t0, t1, toks), toks))
        # a source-line crossing is a discontinuity only if the lit side sees something
        k = 0
        while k < len(pts):
            if all(d.horizon for d in groups[k][0]) and cells[k].tokens == cells[k + 1].tokens:
                c0, c1 = cells[k], cells[k + 1]
                cells[k:k + 2] = [Cell(c0.t0, c1.t1, _pieces(geom, scene, sg, c0.t0, c1.t1,
                                                             c0.tokens), c0.tokens)]
                del pts[k]
                del groups[k]
                continue
            k += 1
        if not sg.blocking:
            fv = all(strip_markers(c.tokens) == WHOLE for c in cells)
        n_pts += len(pts)
        n_cells += len(cells)
        out.append(SegmentMesh(sg.id, sg.a, sg.b, sg.a_id, sg.b_id, sg.kind, sg.blocking, fv,
                               pts, cells))
    return FlatlandMesh(scene, out, res.events, res.swaps, res.rays, n_pts, n_cells,
                        seeding=seeding, direct_seeds=n_direct, propagated_seeds=n_prop,
                        fully_visible_seeds=n_fv, trace=trace)


def _cross_group(geom, scene, sg, group, toks, forward):
    """Tokens of the next cell along ``sg`` across one group of deposits at a point."""
    ds, te = group
    w = []

    def pos_at_w(tk, dp):
        if not w:
            w.append(LazyPoint(sg.a, sg.b, te))
        return _insert_pos(geom, scene, w[0], tk, dp)
    for d in ds:
        if d.horizon:
            continue
        before = d.a_side if forward else ("p1" if d.a_side == "p2" else "p2")
        toks = tuple(replace_local(list(toks), d, before, pos_at_w))
    return toks


def _propagate(scene, sw, geom, plan, toks_of, trace, need, fill, seed_directly, seeder,
               midpoint, verify, link_filter=None, open_cells=None):
    """Segment-to-segment propagation (§2.2, Figure 7) as a breadth-first search from the
    segments already seeded; returns (direct seeds, propagated seeds)."""
    import itertools
    from collections import deque
    from functools import cmp_to_key
    from .backprojection import Propagator, _Arc
    from ..predicates import orient2d
    P = scene.endpoints
    S0, S1 = sw.S0, sw.S1
    prop = Propagator(sw, geom)
    inc: dict = {}
    for sg in scene.segments:
        if sw.seg_ok[sg.id]:
            inc.setdefault(sg.a_id, []).append(sg)
            inc.setdefault(sg.b_id, []).append(sg)

    misses = {}

    def misses_source(sg):
        m = misses.get(sg.id)
        if m is None:
            m = misses[sg.id] = orient2d(sg.a, sg.b, S0) * orient2d(sg.a, sg.b, S1) > 0
        return m

    # candidate links, indexed by the segment T they start from
    links_by_T: dict = {}
    has_link = set()
    for sid in need:
        sg, groups, pts_, _, emit, fv = plan[sid]
        pts_f = [p.t for p in pts_]
        if fv or not misses_source(sg) and sg.blocking:
            continue
        if not sg.blocking and not misses_source(sg):
            continue
        for k, (ds, te) in enumerate(groups):
            for d in ds:
                if d.horizon:
                    continue
                u = d.line[-1]
                if len(d.line) >= 2:
                    vpt = P[d.line[-2]]
                else:
                    vpt = S0 if d.tag[0] == "source0" else S1
                up = P[u]
                d_w = (vpt, -1)
                for T in inc.get(u, []):
                    if T.id == sid or not misses_source(T):
                        continue
                    if link_filter is not None and not link_filter(sid, u, T.id, d.tag):
                        continue
                    o = T.b if T.a_id == u else T.a
                    rots = ([1 if orient2d(up, o, S0) > 0 else -1] if T.blocking else [1, -1])
                    for rot in rots:
                        arc = _Arc(up, (o, 1), rot)
                        if any(E.blocking and E.id != T.id and
                               arc.strictly_inside((E.b if E.a_id == u else E.a, 1), d_w)
                               for E in inc.get(u, [])):
                            continue
                        sigma = -rot
                        c = k if orient2d(vpt, up, sg.a) == sigma else k + 1
                        if not emit[c]:
                            continue
                        tf = pts_f[k]
                        wx = float(sg.a[0] + tf * (sg.b[0] - sg.a[0]))
                        wy = float(sg.a[1] + tf * (sg.b[1] - sg.a[1]))
                        cost = (wx - up[0]) ** 2 + (wy - up[1]) ** 2
                        links_by_T.setdefault(T.id, []).append(
                            (cost, sid, c, k, d, u, vpt, T, rot, sigma))
                        has_link.add(sid)
    # vertex links: S and T share the endpoint u; turning around u from T (into T's lit
    # side) across the lines through u until S's direction, arriving on S's lit side,
    # gives S's cell next to u (Figure 7's rotation ending on S at u: no walk, no turn
    # at w). Cost 0: tried before the links that walk.
    for sid in need:
        sg, emit, fv = plan[sid][0], plan[sid][4], plan[sid][5]
        if fv or not misses_source(sg):
            continue
        for u, s_oth, c in ((sg.a_id, sg.b, 0), (sg.b_id, sg.a, len(emit) - 1)):
            if not emit[c]:
                continue
            Ts = inc.get(u, [])
            if len(Ts) < 2:
                continue
            up = P[u]
            lit = orient2d(up, s_oth, S0)          # side of S's line holding the source
            d_end = (s_oth, 1)
            for T in Ts:
                if T.id == sid or not misses_source(T):
                    continue
                if link_filter is not None and not link_filter(sid, u, T.id, None):
                    continue
                o = T.b if T.a_id == u else T.a
                rots = ([1 if orient2d(up, o, S0) > 0 else -1] if T.blocking else [1, -1])
                for rot in rots:
                    if lit != -rot:                # arriving on S's side -rot
                        continue
                    arc = _Arc(up, (o, 1), rot)
                    if any(E.blocking and E.id != T.id and E.id != sid and
                           arc.strictly_inside((E.b if E.a_id == u else E.a, 1), d_end)
                           for E in Ts):
                        continue
                    links_by_T.setdefault(T.id, []).append(
                        (0.0, sid, c, None, None, u, s_oth, T, rot, None))
                    has_link.add(sid)
    for lst in links_by_T.values():
        lst.sort(key=lambda x: x[0])

    known_set = set()
    # cells that never get tokens (not emitting): a segment is known when its row holds
    # no other None (fill never crosses into them, no seed or link targets them)
    n_dark = [len(p[4]) - sum(p[4]) for p in plan]

    def known(sid):
        if sid in known_set:
            return True
        if toks_of[sid].count(None) == n_dark[sid]:
            known_set.add(sid)
            return True
        return False

    def run_link(link):
        cost, sid, c, k, d, u, vpt, T, rot, sigma = link
        sg, groups = plan[sid][0], plan[sid][1]
        up = P[u]
        rowT = toks_of[T.id]
        start = rowT[0] if T.a_id == u else rowT[-1]
        if start is None:
            return None
        toks = tuple(start)
        tr = {"seed": "link", "cell": c, "u": u, "T": T.id,
              "line": d.tag if d is not None else None, "point": k,
              "rot": rot, "rotation": [], "walk": [], "at_w": []}
        arc = _Arc(up, ((T.b if T.a_id == u else T.a), 1), rot)
        # the turn ends at the ray u->w (deposit link) or at S's direction (vertex link)
        d_w = (vpt, -1) if k is not None else (vpt, 1)
        if u not in prop._around:
            # batched with the next queued links' endpoints, one link per target segment
            # (once a link seeds a segment, the fill along it usually settles the others)
            us, targets = [u], {sid}
            for ln in itertools.islice(queue, 0, 256):
                if len(us) >= 64:
                    break
                if ln[1] in targets or toks_of[ln[1]][ln[2]] is not None:
                    continue
                targets.add(ln[1])
                us.append(ln[5])
            prop.around_many(us)
        sel = [x for x in prop.around(u) if arc.strictly_inside(x[0], d_w)]
        sel.sort(key=cmp_to_key(lambda a, b: arc.cmp(a[0], b[0])))
        for dr, pts, src in sel:
            def side_of(L0, L1, dr=dr):
                return -rot * dr[1] * _dot(L0, L1, up, dr[0])
            toks, ch = prop.apply(pts, src, toks, side_of, up)
            tr["rotation"].append((pts, src, ch))
        if k is None:
            tr["seed"] = "vertex"
            return toks, tr
        w = w_exact(link)
        for h in walk_of(link, w):
            toks, ch = prop.apply(h.pts, h.src, toks, lambda L0, L1: orient2d(L0, L1, up),
                                  lambda h=h: h.z)
            tr["walk"].append((h.pts, h.src, ch))
        ws = []

        def pos_at_w(tk, dp):
            return _insert_pos(geom, scene, w, tk, dp)
        for d2 in groups[k][0]:
            if d2 is d or d2.horizon:
                continue
            if orient2d(vpt, up, P[d2.line[0]]) != sigma:
                continue
            same = orient2d(d2.L0, d2.L1, up) == orient2d(d2.L0, d2.L1, sg.a)
            before = d2.a_side if same else ("p1" if d2.a_side == "p2" else "p2")
            toks = tuple(replace_local(list(toks), d2, before, pos_at_w))
            ws.append(d2.tag)
        tr["at_w"] = ws
        return toks, tr

    walk_cache: dict = {}

    w_cache: dict = {}

    def w_exact(link):
        sid, k = link[1], link[3]
        got = w_cache.get((sid, k))
        if got is None:
            sg, te = plan[sid][0], plan[sid][1][k][1]
            got = w_cache[(sid, k)] = LazyPoint(sg.a, sg.b, te)
        return got

    def walk_of(link, w):
        """The walk of ``link`` (Propagator.walks, batched: on a miss, the walks of the
        next links in the queue whose cell is still unknown are computed with it)."""
        key = (link[5], link[1], link[3])
        got = walk_cache.get(key)
        if got is None:
            batch, keys = [(link[5], link[6], w)], [key]
            targets = {link[1]}          # one link per target segment (as for around)
            for ln in queue:
                if len(batch) >= 64:
                    break
                if ln[3] is None:          # vertex link: no walk
                    continue
                kk = (ln[5], ln[1], ln[3])
                if kk in walk_cache or kk in keys or ln[1] in targets or \
                        toks_of[ln[1]][ln[2]] is not None:
                    continue
                batch.append((ln[5], ln[6], w_exact(ln)))
                keys.append(kk)
                targets.add(ln[1])
            for kk, res in zip(keys, prop.walks(batch)):
                walk_cache[kk] = res
            got = walk_cache[key]
        return got

    n_direct = n_prop = 0
    # segments no link can reach: seeded directly, in one batch
    lone = [sid for sid in need if not known(sid) and sid not in has_link]
    # blocking segments the sweep never saw on top of a stack are dark from end to end:
    # their cells' backprojections are empty (a direct seed, no visibility computation)
    def seed_lone(sids):
        dark = {sid for sid in sids if not sw.ever_top[sid] and plan[sid][0].blocking}
        n = 0
        for sid in sorted(dark):
            for c in open_cells(sid):
                fill(sid, c, ())
                trace[sid] = {"seed": "direct", "cell": c, "dark": True}
                n += 1
        return n + seed_directly([sid for sid in sids if sid not in dark])
    n_direct += seed_lone(lone)
    # components no link chain reaches from the known segments (even optimistically: a
    # segment counts as reached by any link to it): one direct seed each (the segment
    # opening most links, as when the propagation gets stuck), all in one batch
    reach = {sid for sid in need if known(sid)}
    chosen = []

    def spread(stack):
        while stack:
            for ln in links_by_T.get(stack.pop(), ()):
                if ln[1] not in reach:
                    reach.add(ln[1])
                    stack.append(ln[1])
    spread(list(reach))
    for sid in sorted((s for s in need if s not in reach),
                      key=lambda s: (-len(links_by_T.get(s, [])), s)):
        if sid not in reach:
            chosen.append(sid)
            reach.add(sid)
            spread([sid])
    n_direct += seed_lone(chosen)
    queue = deque()
    for sid in need:
        if known(sid):
            queue.extend(links_by_T.get(sid, []))
    pending = [sid for sid in need if not known(sid)]
    while True:
        while queue:
            link = queue.popleft()
            sid, c = link[1], link[2]
            if toks_of[sid][c] is not None:
                continue
            try:
                got = run_link(link)
            except AssertionError:
                got = None
            if got is None:
                continue
            toks, tr = got
            if verify:
                ref = seeder.tokens(midpoint(sid, c), sid)
                if tuple(ref) != tuple(toks):
                    raise AssertionError(f"propagated seed of segment {sid} cell {c}: "
                                         f"{toks} != direct {ref} (link {tr})")
            fill(sid, c, toks)
            trace[sid] = tr
            n_prop += 1
            if known(sid):
                queue.extend(links_by_T.get(sid, []))
        pending = [sid for sid in pending if not known(sid)]
        if not pending:
            break
        # stuck: seed one segment directly (the one opening most links), then go on
        best = max(pending, key=lambda s: (len(links_by_T.get(s, [])), -s))
        n_direct += seed_directly([best])
        if known(best):
            queue.extend(links_by_T.get(best, []))
    return n_direct, n_prop


def _dot(a0, a1, b0, b1):
    from .backprojection import _dot_sign
    return _dot_sign(a0, a1, b0, b1)


def strip_markers(tokens):
    """Tokens with the splits made by point obstacles / grazing endpoints removed."""
    out = []
    for tk in tokens:
        if tk[0] == "s" and out and out[-1][0] == "e" and out[-1][1] == tk[1]:
            out.pop()
            continue
        out.append(tk)
    return tuple(out)


def _insert_pos(geom, scene, w, toks, dep):
    """Index at which a run appearing at the line's source point s* is inserted."""
    from .backprojection import insert_index
    return insert_index(geom, scene.endpoints, w, toks, dep.s_star)


def _pieces(geom, scene, sg, t0, t1, toks):
    tm = 0.5 * (t0 + t1)
    x = (sg.a[0] + tm * (sg.b[0] - sg.a[0]), sg.a[1] + tm * (sg.b[1] - sg.a[1]))
    P = scene.endpoints
    out = []
    if not toks:
        return out
    gx, hx = geom.gh(x)
    ghc = geom.__dict__.setdefault("_gh_cache", {})

    def proj(e):            # = geom.proj(x, P[e]), (g, h) of x once, of endpoints cached
        g = ghc.get(e)
        if g is None:
            g = ghc[e] = geom.gh(P[e])
        gp, hp = g
        if hp == hx:
            # the endpoint is as far from the source's line as x (a box corner resting on
            # the receiving line of a D1 plane): the ray runs parallel to the source, and
            # the visible piece reaches the source's end on that side
            return 1.0 if gp > gx else 0.0
        return gx + (gp - gx) * hx / (hx - hp)
    for i in range(0, len(toks), 2):
        d0, d1 = toks[i][1], toks[i + 1][1]
        s0 = 0.0 if d0 == "source0" else (1.0 if d0 == "source1" else proj(d0))
        s1 = 0.0 if d1 == "source0" else (1.0 if d1 == "source1" else proj(d1))
        out.append(Piece(float(s0), float(s1), d0, d1))
    return out
