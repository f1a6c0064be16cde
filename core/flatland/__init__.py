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

Backprojections (§2.2): seeds are the fully visible segments (whole source) and, for the
other segments, a direct visibility computation at one cell; all seeds of a scene are
computed in one batched numpy pass (backprojection.DirectSeeder: certified float signs,
error-bounded source parameters, exact rationals only for ambiguous signs and near-equal
parameters; segments outside the viewpoint's triangle to the source are culled). Each
seed is propagated cell to cell along its segment with the update rules.
The segment-to-segment propagation around an endpoint u (Figure 7) is available as
:func:`backprojection.line_update` (tested on a Figure-7 scene) but ``compute`` does not
rely on it: rotating around u reproduces the backprojection *next to u*; reaching C_w
further needs every discontinuity line that crosses the stretch of <uv> between u and w,
which the paper's description leaves out.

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
from .sweep import Sweep
from .backprojection import DirectSeeder, Geometry, WHOLE, direct_tokens, replace_local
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


def _exact_t(dep, a, b):
    A = orient2d_exact(dep.L0, dep.L1, a)
    B = orient2d_exact(dep.L0, dep.L1, b)
    return A / (A - B)


def compute(scene: FlatlandScene) -> FlatlandMesh:
    """Sweep (§2.1) then backprojections (§2.2); see the module docstring."""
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
    # pass 1: points, dark cells and the seed viewpoints of every segment
    plan = []
    seeds_x, seeds_own, seeds_at = [], [], []
    for sg in scene.segments:
        deps = by_seg.get(sg.id, [])
        # group deposits by exact position (exact rational t, never a tolerance)
        groups = []
        for d, te in sorted(((d, _exact_t(d, sg.a, sg.b)) for d in deps), key=lambda x: x[1]):
            if groups and groups[-1][1] == te:
                groups[-1][0].append(d)
            else:
                groups.append(([d], te))
        fv = bool(res.fully_visible[sg.id]) if sg.blocking else False
        pts = []
        for ds, te in groups:
            t = float(te)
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
        if not (fv and not markers):
            for c in range(len(emit)):
                if emit[c] and (c == 0 or not emit[c - 1]):
                    tm = 0.5 * (bounds[c] + bounds[c + 1])
                    seeds_x.append((sg.a[0] + tm * (sg.b[0] - sg.a[0]),
                                    sg.a[1] + tm * (sg.b[1] - sg.a[1])))
                    seeds_own.append(sg.id)
                    seeds_at.append((sg.id, c))
        plan.append((sg, groups, pts, bounds, emit, fv))
    seeds = dict(zip(seeds_at, seeder.tokens_batch(seeds_x, seeds_own)))
    # pass 2: seeds propagated cell to cell (§2.2 updates)
    out = []
    n_pts = n_cells = 0
    for sg, groups, pts, bounds, emit, fv in plan:
        cells = []
        toks = None
        for c in range(len(bounds) - 1):
            t0, t1 = bounds[c], bounds[c + 1]
            if not emit[c]:
                toks = None
                cells.append(Cell(t0, t1, [], ()))
                continue
            if toks is None:
                toks = WHOLE if fv and not markers else seeds[(sg.id, c)]
            else:
                ds, te = groups[c - 1]
                w = []

                def pos_at_w(tk, dp, sg=sg, te=te, w=w):
                    if not w:
                        w.append((Fraction(sg.a[0]) + te * (Fraction(sg.b[0]) - Fraction(sg.a[0])),
                                  Fraction(sg.a[1]) + te * (Fraction(sg.b[1]) - Fraction(sg.a[1]))))
                    return _insert_pos(geom, scene, w[0], tk, dp)
                for d in ds:
                    if d.horizon:
                        continue
                    before = d.a_side
                    toks = tuple(replace_local(list(toks), d, before, pos_at_w))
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
    return FlatlandMesh(scene, out, res.events, res.swaps, res.rays, n_pts, n_cells)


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
    s_star = dep.s_star
    P = scene.endpoints
    k = 0
    for i, (kind, lab) in enumerate(toks):
        if lab == "source0":
            v = 0
        elif lab == "source1":
            v = 1
        else:
            v = geom.proj(w, P[lab], exact=True)
        if v < s_star:
            k = i + 1
    return k


def _pieces(geom, scene, sg, t0, t1, toks):
    tm = 0.5 * (t0 + t1)
    x = (sg.a[0] + tm * (sg.b[0] - sg.a[0]), sg.a[1] + tm * (sg.b[1] - sg.a[1]))
    P = scene.endpoints
    out = []
    for i in range(0, len(toks), 2):
        d0, d1 = toks[i][1], toks[i + 1][1]
        s0 = 0.0 if d0 == "source0" else (1.0 if d0 == "source1" else geom.proj(x, P[d0]))
        s1 = 0.0 if d1 == "source0" else (1.0 if d1 == "source1" else geom.proj(x, P[d1]))
        out.append(Piece(float(s0), float(s1), d0, d1))
    return out
