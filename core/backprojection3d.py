# SPDX-License-Identifier: GPL-3.0-or-later
"""Symbolic backprojections: cyclic sequences of generators, evaluated anywhere in a cell.

Representation (Ghali & Stewart 1996, §1 and §2.2). A cell's backprojection is a tuple of
*cycles*; each cycle is a tuple of :class:`core.visibility.Feature` (the evaluator's
vocabulary: ``('light', -1, -1, i)`` light edge ``i``, ``('occluder', m, f, e)`` an occluder
edge named after the lowest-numbered face using it, ``e >= corners`` a triangulation
diagonal, ``e = -1`` the line where face ``f`` pierces the light plane, and ``('horizon',
-1, -1, -1)`` the receiver's own tangent plane). Cycles run with the visible light on
their left (outer CCW, holes CW, as seen from the point).

The vertices between consecutive generators are implied: each generator is a *line* on the
light plane (a light edge's own line; for an occluder edge ``PQ`` the trace of the plane
through ``x``, ``P``, ``Q``; for the horizon the trace of the tangent plane; for a pierce
line the trace of the face plane), and the vertex between ``g_j`` and ``g_{j+1}`` is the
intersection of their lines: a light vertex, the projection of an occluder vertex, or an
apparent edge-edge crossing. Hence the visible polygon at any ``x`` costs O(size): lines in
homogeneous coordinates, one cross product per vertex, and Lambert's contour integral
(:func:`core.lambert.edge_terms`) over its edges, vectorised over many points at once.

:class:`FeatureTable` maps every feature the evaluator can emit to its geometry (built
from :func:`core.culling.build_parts`, whose feature numbering defines the names).
:func:`grouped_form_factors` shades many points, each through its cell's cycles, in one
numpy pass over all (point, generator) pairs of all cells, with a per-point validity
check (:func:`_grouped_form_factors_reference` is the same computation through the generic
helpers below, kept as the tests' oracle); :func:`consistent` is the cheap local validity
check used by the propagation (every edge of the polygon must run in the direction that
keeps the visible side on its left).
"""

from __future__ import annotations

from itertools import chain

import numpy as np

from .culling import build_parts
from .lambert import _INV_2PI, edge_terms
from .scene import Scene
from .visibility import HORIZON, Feature
from .visibility import light_frame as visibility_light_frame

__all__ = ["FeatureTable", "CellBackprojection", "canonical", "light_frame"]

# feature kinds in the table
_LIGHT, _SEG, _HORIZON, _PIERCE = 0, 1, 2, 3


def light_frame(scene: Scene):
    """The evaluator's light-plane frame ``(o, u, v, nL)`` and the light in 2D."""
    return visibility_light_frame(scene.light)


def _canonical_cycle(seq: tuple) -> tuple:
    n = len(seq)
    return min(tuple(seq[i:] + seq[:i]) for i in range(n)) if n else seq


def canonical(cycles) -> tuple:
    """Same canonical form as :meth:`core.visibility.Backprojection.topology`."""
    return tuple(sorted(_canonical_cycle(tuple(c)) for c in cycles))


class FeatureTable:
    """Geometry of every backprojection feature of a scene (module docstring)."""

    def __init__(self, scene: Scene, tol: float):
        self.scene = scene
        (self.o, self.u, self.v, self.nL), self.L2 = light_frame(scene)
        self.k = len(self.L2)
        self.tol = tol
        parts = build_parts(scene, scene.light.vertices, tol)
        self.parts = parts
        self.index: dict = {}
        kind, P, Q, W1, W2, line = [], [], [], [], [], []

        def add(f, kd, p=None, q=None, w1=None, w2=None, ln=None):
            self.index[f] = len(kind)
            kind.append(kd)
            z = np.zeros(3)
            P.append(z if p is None else p)
            Q.append(z if q is None else q)
            W1.append(z if w1 is None else w1)
            W2.append(z if w2 is None else w2)
            line.append(z if ln is None else ln)

        for i in range(self.k):
            a, b = self.L2[i], self.L2[(i + 1) % self.k]
            add(Feature("light", -1, -1, i), _LIGHT, ln=np.cross([a[0], a[1], 1.0], [b[0], b[1], 1.0]))
        add(HORIZON, _HORIZON)
        fm, ff, fe = parts.feat_mesh, parts.feat_face, parts.feat_edge
        second: dict = {}
        for p in range(parts.size):
            c = int(parts.count[p])
            vs = parts.verts[p]
            for j in range(c):
                t = int(parts.tags[p, j])
                f = Feature("occluder", int(fm[t]), int(ff[t]), int(fe[t]))
                w = vs[(j + 2) % c]
                if f not in self.index:
                    add(f, _SEG, vs[j], vs[(j + 1) % c], w, w)
                else:
                    second.setdefault(f, w)
            t = int(parts.pierce[p])
            f = Feature("occluder", int(fm[t]), int(ff[t]), -1)
            if f not in self.index:
                nrm, off = parts.normal[p], parts.offset[p]
                add(f, _PIERCE, ln=np.array([nrm @ self.u, nrm @ self.v, nrm @ self.o - off]))
        for f, w in second.items():
            W2[self.index[f]] = w
        self.kind = np.array(kind, dtype=np.int64)
        self.P = np.array(P)
        self.Q = np.array(Q)
        self.W1 = np.array(W1)
        self.W2 = np.array(W2)
        self.line = np.array(line)
        self.features = list(self.index)

    def ids(self, feats) -> np.ndarray:
        return np.array([self.index[f] for f in feats], dtype=np.int64)

    # ------------------------------------------------------------------ lines
    def lines(self, fid: np.ndarray, X: np.ndarray, Nrm: np.ndarray) -> np.ndarray:
        """Homogeneous 2D lines ``(a, b, c)`` (``a s + b t + c = 0`` in light coordinates)
        of features ``fid`` (M,) seen from points ``X`` (M, 3) with normals ``Nrm``."""
        kd = self.kind[fid]
        out = self.line[fid].copy()
        ox = self.o - X
        seg = kd == _SEG
        if np.any(seg):
            N = np.cross(self.P[fid[seg]] - X[seg], self.Q[fid[seg]] - X[seg])
            out[seg] = np.stack([N @ self.u, N @ self.v, np.einsum("ij,ij->i", N, ox[seg])], axis=1)
        hz = kd == _HORIZON
        if np.any(hz):
            n = Nrm[hz]
            out[hz] = np.stack([n @ self.u, n @ self.v, np.einsum("ij,ij->i", n, ox[hz])], axis=1)
        return out

    def visible_sides(self, fid: np.ndarray, X: np.ndarray, Nrm: np.ndarray, lines: np.ndarray) -> np.ndarray:
        """(M,) +1 / -1: the sign of ``lines`` on the visible side of each feature, or 0
        when unknown (pierce lines, edge-on faces)."""
        kd = self.kind[fid]
        out = np.zeros(len(fid))
        lt = kd == _LIGHT
        if np.any(lt):
            # light interior (the centroid, origin of the frame) has value c
            out[lt] = np.sign(lines[lt, 2])
        hz = kd == _HORIZON
        out[hz] = 1.0  # (y - x) . n > 0 above the horizon
        seg = kd == _SEG
        if np.any(seg):
            # N . (W - x) = N . D for D = W - P (N is normal to P - x and Q - x): the
            # sign tells on which side of the plane (x, P, Q) the face lies next to the
            # edge, whatever the heights of W (points of the face next to the edge
            # project with a positive factor: the line's sign there is the same)
            N = np.cross(self.P[fid[seg]] - X[seg], self.Q[fid[seg]] - X[seg])
            best = np.zeros(int(seg.sum()))
            score = np.full(int(seg.sum()), -1.0)
            for W in (self.W1, self.W2):
                w = W[fid[seg]]
                val = np.einsum("ij,ij->i", N, w - X[seg])
                sc = np.abs(val)
                better = sc > score
                best = np.where(better, -np.sign(val), best)
                score = np.maximum(score, sc)
            out[seg] = np.where(score > 0, best, 0.0)
        return out


def cycle_arrays(cycles, table: FeatureTable):
    """Flattened slot arrays of a cycle set: feature id per slot, next slot, prev slot."""
    fid, nxt, prv = [], [], []
    base = 0
    for c in cycles:
        m = len(c)
        fid.extend(table.index[f] for f in c)
        nxt.extend(base + (j + 1) % m for j in range(m))
        prv.extend(base + (j - 1) % m for j in range(m))
        base += m
    return np.array(fid, dtype=np.int64), np.array(nxt, dtype=np.int64), np.array(prv, dtype=np.int64)


def implied_vertices(table: FeatureTable, fid, nxt):
    """Slots whose vertex is known symbolically (module docstring): ``(kind (S,), point
    (S, 3))`` with kind 1 where consecutive occluder edges share an endpoint (the vertex is
    that point's projection), 2 where consecutive light edges meet (the light vertex, its 2D
    coordinates in ``point[:, :2]``), 0 for apparent crossings (line intersection)."""
    S = len(fid)
    kind = np.zeros(S, dtype=np.int8)
    pt = np.zeros((S, 3))
    if S == 0:
        return kind, pt
    ka, kb = table.kind[fid], table.kind[fid[nxt]]
    seg = (ka == _SEG) & (kb == _SEG)
    if np.any(seg):
        Pa, Qa = table.P[fid], table.Q[fid]
        Pb, Qb = table.P[fid[nxt]], table.Q[fid[nxt]]
        for A in (Pa, Qa):
            for B in (Pb, Qb):
                hit = seg & (kind == 0) & np.all(A == B, axis=1) & (fid != fid[nxt])
                kind[hit] = 1
                pt[hit] = A[hit]
    lt = (ka == _LIGHT) & (kb == _LIGHT)
    if np.any(lt):
        fe = table.__dict__.get("_fedge")
        if fe is None:
            fe = table._fedge = np.array([f.edge for f in table.features], dtype=np.int64)
        ia = fe[fid[lt]]
        ib = fe[fid[nxt][lt]]
        ok = ib == (ia + 1) % table.k
        rows = np.nonzero(lt)[0][ok]
        kind[rows] = 2
        pt[rows, :2] = table.L2[ib[ok]]
    return kind, pt


def _set_implied(table: FeatureTable, V, vk, vp, X):
    """Put the vertices known symbolically (:func:`implied_vertices` ``kind``/``point``
    ``vk``, ``vp``) into ``V`` (S, 2), in place: the projection from ``X`` (S, 3) of a
    shared occluder vertex, a light vertex's coordinates. Where consecutive occluder edges
    are collinear (two faces' edges along one line) their lines' crossing is undefined,
    and this is the only vertex there is."""
    occ = np.nonzero(vk == 1)[0]
    if len(occ):
        P3 = vp[occ]
        x = X[occ]
        hx = (x - table.o) @ table.nL
        hp = (P3 - table.o) @ table.nL
        with np.errstate(divide="ignore", invalid="ignore"):
            y = x + (P3 - x) * (hx / (hx - hp))[:, None] - table.o
        V[occ, 0] = y @ table.u
        V[occ, 1] = y @ table.v
    lv = np.nonzero(vk == 2)[0]
    if len(lv):
        V[lv] = vp[lv, :2]


def polygon_points(table: FeatureTable, fid, nxt, X, Nrm):
    """Vertices (S, 2) of every slot: slot j's vertex ends its edge (line j x line j+1)."""
    Ls = table.lines(fid, X, Nrm)
    H = np.cross(Ls, Ls[nxt])
    with np.errstate(divide="ignore", invalid="ignore"):
        V = H[:, :2] / H[:, 2:3]
    return V, Ls


class CellBackprojection:
    """The backprojection of one cell: ``cycles`` of features (module docstring)."""

    __slots__ = ("cycles", "table", "_arr", "source")

    def __init__(self, cycles, table: FeatureTable, source: str = "propagated"):
        self.cycles = tuple(tuple(c) for c in cycles)
        self.table = table
        self._arr = None
        self.source = source

    def topology(self) -> tuple:
        return canonical(self.cycles)

    @property
    def size(self) -> int:
        return sum(len(c) for c in self.cycles)

    def arrays(self):
        if self._arr is None:
            fid, nxt, prv = cycle_arrays(self.cycles, self.table)
            self._arr = (fid, nxt, prv) + implied_vertices(self.table, fid, nxt)
        return self._arr

    def form_factor(self, points, normals) -> np.ndarray:
        """F at ``points`` (N, 3) with unit ``normals`` (N, 3), all in this cell."""
        X = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        Nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        Nrm = Nrm / np.linalg.norm(Nrm, axis=1)[:, None]
        return form_factors([self] * len(X), X, Nrm)


def form_factors(bps, X, Nrm, table: FeatureTable | None = None) -> np.ndarray:
    """F for each point ``X[i]`` (normal ``Nrm[i]``, unit) from backprojection ``bps[i]``
    (a :class:`CellBackprojection` or None; repeated objects are grouped), vectorised."""
    N = len(X)
    if N == 0:
        return np.zeros(0)
    uniq: dict = {}
    group = np.empty(N, dtype=np.int64)
    objs = []
    for i, bp in enumerate(bps):
        key = id(bp)
        j = uniq.get(key)
        if j is None:
            j = uniq[key] = len(objs)
            objs.append(bp)
        group[i] = j
    if table is None:
        table = next((bp.table for bp in objs if bp is not None), None)
        if table is None:
            return np.zeros(N)
    return grouped_form_factors(objs, group, X, Nrm, table)


def _gff_tables(table: FeatureTable):
    """Per-feature data of :func:`grouped_form_factors`, built once per table (light frame
    ``(u, v, nL)`` at ``o``: coordinates ``(s, t, h)``, ``h`` the height below the light):
    occluder edges' ``P, Q`` (world) and their heights (8, F) and the points ``W1, W2``
    beside them (6, F); the constant lines of light edges and pierce lines (3, F); their
    visible side (1, F) and that side times the unit line normal (2, F); each light edge's
    end vertex (2, F) and whether it counts as outside the light (the reference's test, on
    the exact light vertex); feature kinds, light edge indices, and integer ids of the
    occluder edges' endpoints (equal id = equal point)."""
    cache = table.__dict__.get("_gff")
    if cache is not None:
        return cache
    kind = table.kind
    F = len(kind)
    Fr = np.stack([table.u, table.v, table.nL])
    # world coordinates, as the reference: N = (P - x) x (Q - x) cancels when x is near
    # the line PQ, and rounding the points into the frame first would be amplified there
    hP, hQ = (table.P - table.o) @ table.nL, (table.Q - table.o) @ table.nL
    pq = np.vstack([table.P.T, table.Q.T, hP, hQ])
    w12 = np.vstack([table.W1.T, table.W2.T])
    side = np.where(kind == _LIGHT, np.sign(table.line[:, 2]), np.where(kind == _HORIZON, 1.0, 0.0))
    Lc = table.line.T
    with np.errstate(invalid="ignore"):
        g = Lc[:2] / np.maximum(np.sqrt(Lc[0] * Lc[0] + Lc[1] * Lc[1]), 1e-300)
    fedge = np.array([f.edge for f in table.features], dtype=np.int64)
    L2, k = table.L2, table.k
    light = kind == _LIGHT
    lvert = np.zeros((2, F))
    lvert[:, light] = L2[(fedge[light] + 1) % k].T
    Ed = np.roll(L2, -1, axis=0) - L2
    lens = np.hypot(Ed[:, 0], Ed[:, 1])
    slack = 1e-7 * float(np.max(lens))
    lout = _outside(lvert, L2, Ed, lens, slack) & light
    # exact point equality as integer ids (+ 0.0 folds -0.0 onto 0.0, like ==)
    pts = np.vstack([table.P, table.Q]) + 0.0
    _, vid = np.unique(pts, axis=0, return_inverse=True)
    vid = vid.reshape(-1)
    cls = np.choose(kind, [_C_LIGHT_X, _C_SEG_X, _C_HORIZON, _C_PIERCE]).astype(np.int64)
    cache = table._gff = dict(cls=cls, pq=np.ascontiguousarray(pq), w12=np.ascontiguousarray(w12),
                              Lc=np.ascontiguousarray(Lc), side=side, sg=np.ascontiguousarray(side * g),
                              lvert=lvert, lout=lout, kind=kind, fedge=fedge, vidP=vid[:F], vidQ=vid[F:],
                              frame=Fr, Ed=Ed, lens=lens, slack=slack)
    return cache


def _gff_empty(N, chk):
    return (np.zeros(N), np.ones(N, dtype=bool)) if chk else np.zeros(N)


def _outside(V, L2, Ed, lens, slack):
    """(M,) True where the points ``V`` (2, M) lie outside the light polygon by more than
    ``slack`` (the reference's test: signed distances to every light edge's line)."""
    val = Ed[:, 0:1] * (V[1][None, :] - L2[:, 1:2])
    val -= Ed[:, 1:2] * (V[0][None, :] - L2[:, 0:1])
    val /= lens[:, None]
    return (val < -slack).any(axis=0)


# slot classes of grouped_form_factors, in their order along the (point, slot) arrays
_C_SEG_P, _C_SEG_Q, _C_SEG_X, _C_LIGHT_X, _C_HORIZON, _C_PIERCE, _C_LIGHT_V = range(7)


def grouped_form_factors(objs, group, X, Nrm, table: FeatureTable, check_eps: float | None = None):
    """F at points ``X`` (N, 3) (unit normals ``Nrm``), point ``i`` seeing the light through
    backprojection ``objs[group[i]]`` (None or no cycles: 0).

    All (point, generator) pairs at once, with no Python loop over cells, cycles or points
    (Ghali & Stewart 1996, §1: the visible polygon is implied by the cyclic sequence of
    generators; §2.2: one backprojection per cell, valid at all its points). The cycles of
    all groups are flattened into one array of generator ids with cycle offsets (next /
    previous slot); every slot is repeated for the points of its group (``np.repeat``),
    the pairs ordered by slot class (occluder edges ending on a shared vertex, the other
    occluder edges, light edges ending on an apparent crossing, horizon, pierce lines,
    light edges ending on a light vertex) so each class's work is done on one contiguous
    slice. Per pair, in light-frame coordinates ``(s, t, h)`` (origin the light's centroid):
    the generator's line on the light plane (constant for light edges and pierce lines; for
    an occluder edge ``PQ`` the trace of the plane through ``x``, ``P``, ``Q``; for the
    horizon that of the tangent plane), the vertex ending the slot's edge (the crossing of
    consecutive lines, or where known symbolically the projection of a shared occluder
    vertex or the light vertex), and Lambert's edge term (:mod:`core.lambert`; the edges
    lie in the light plane, so the cross product has a closed form, and the receiver normal
    enters linearly: its three components multiply three per-point sums, ``np.bincount``).

    With ``check_eps`` it returns ``(F, valid)``: ``valid[i]`` is False where the polygon is
    not a valid visible region at ``X[i]`` (an edge running against its generator's visible
    side by more than ``check_eps``, the test of :func:`consistent`; a vertex outside the
    light or undefined; an occluder-edge slot's edge running past the projection of its own
    segment, :func:`_beyond_segment`): the cycles do not hold there, e.g. an EEE event
    inside the cell, which the mesh does not contain.

    Same outputs as :func:`_grouped_form_factors_reference` (the formulation with the
    generic helpers, kept as the tests' oracle) up to rounding. Many points go in blocks of
    about ``_GFF_BLOCK`` pairs (points taken group by group), which bounds the memory
    (~200 bytes per pair)."""
    N = len(X)
    if N > _GFF_SPLIT and objs:
        group = np.asarray(group, dtype=np.int64)
        X = np.asarray(X, dtype=np.float64)
        Nrm = np.asarray(Nrm, dtype=np.float64)
        sizes = np.fromiter((sum(map(len, bp.cycles)) if bp is not None else 0 for bp in objs),
                            dtype=np.int64, count=len(objs))
        per = sizes[group]
        if int(per.sum()) > 2 * _GFF_BLOCK:
            order = np.argsort(group, kind="stable")
            cum = np.cumsum(per[order])
            cut = np.unique(np.searchsorted(cum, np.arange(_GFF_BLOCK, int(cum[-1]), _GFF_BLOCK)))
            F = np.zeros(N)
            valid = np.ones(N, dtype=bool)
            for idx in np.split(order, cut):
                if not len(idx):
                    continue
                ug, gi = np.unique(group[idx], return_inverse=True)
                r = _grouped_block([objs[g] for g in ug.tolist()], gi, X[idx], Nrm[idx], table, check_eps)
                if check_eps is None:
                    F[idx] = r
                else:
                    F[idx], valid[idx] = r
            return F if check_eps is None else (F, valid)
    return _grouped_block(objs, group, X, Nrm, table, check_eps)


_GFF_SPLIT = 16384  # points beyond which grouped_form_factors may go in blocks
_GFF_BLOCK = 1 << 18  # (point, slot) pairs per block


def _grouped_block(objs, group, X, Nrm, table: FeatureTable, check_eps: float | None):
    """:func:`grouped_form_factors` on one block of points."""
    N = len(X)
    chk = check_eps is not None
    if N == 0 or not objs:
        return _gff_empty(N, chk)
    cyc = [bp.cycles if bp is not None else () for bp in objs]
    flat = list(chain.from_iterable(cyc))
    if not flat:
        return _gff_empty(N, chk)
    G = len(cyc)
    ncyc = np.fromiter(map(len, cyc), dtype=np.int64, count=G)
    clen = np.fromiter(map(len, flat), dtype=np.int64, count=len(flat))
    cum = np.zeros(len(clen) + 1, dtype=np.int64)
    np.cumsum(clen, out=cum[1:])
    S = int(cum[-1])
    cfid = np.fromiter(map(table.index.__getitem__, chain.from_iterable(flat)), dtype=np.int64, count=S)
    co = np.zeros(G + 1, dtype=np.int64)
    np.cumsum(ncyc, out=co[1:])
    sizes = cum[co[1:]] - cum[co[:-1]]  # slots per group
    tb = _gff_tables(table)
    fkind, fedge, vidP, vidQ = tb["kind"], tb["fedge"], tb["vidP"], tb["vidQ"]
    # ---- group slots: next / previous slot of the same cycle, symbolic vertices, class
    cs0, ce = cum[:-1], cum[1:] - 1  # first / last slot of each cycle
    if not clen.all():
        cs0, ce = cs0[clen > 0], ce[clen > 0]
    gnxt = np.arange(1, S + 1)
    gnxt[ce] = cs0
    gprv = np.arange(-1, S - 1)
    gprv[cs0] = ce
    fa, fb = cfid, cfid[gnxt]
    ka, kb = fkind[fa], fkind[fb]
    cls = tb["cls"][fa]  # the class when the vertex is a crossing
    seg2 = np.nonzero((ka == _SEG) & (kb == _SEG) & (fa != fb))[0]
    if seg2.size:  # as implied_vertices: the slot's own P (else Q) shared with the next edge
        pa, qa, pb, qb = vidP[fa[seg2]], vidQ[fa[seg2]], vidP[fb[seg2]], vidQ[fb[seg2]]
        cls[seg2] = np.where((pa == pb) | (pa == qb), _C_SEG_P,
                             np.where((qa == pb) | (qa == qb), _C_SEG_Q, _C_SEG_X))
    cls[(ka == _LIGHT) & (kb == _LIGHT) & (fedge[fb] == (fedge[fa] + 1) % table.k)] = _C_LIGHT_V
    # ---- (point, slot) pairs, ordered by class, then slot, then point
    group = np.asarray(group, dtype=np.int64)
    ng = np.bincount(group, minlength=G)
    sgrp = np.repeat(np.arange(G), sizes)  # group of each slot
    cnt = ng[sgrp]  # points per slot
    so = np.argsort(cls, kind="stable")
    cs = cnt[so]
    T = int(cs.sum())
    if T == 0:
        return _gff_empty(N, chk)
    jb = np.cumsum(cs) - cs  # first pair of each (sorted) slot
    jbase = np.empty(S, dtype=np.int64)
    jbase[so] = jb
    bounds = np.zeros(8, dtype=np.int64)
    np.cumsum(np.bincount(cls, weights=cnt, minlength=7).astype(np.int64), out=bounds[1:])
    b1, b2, b3, b4, b5, b6 = bounds[1:7].tolist()
    corder = np.argsort(group, kind="stable")
    cstart = np.cumsum(ng) - ng
    # per pair: point (own), next and previous pair of its cycle, generator id
    rows = np.empty((4, S), dtype=np.int64)
    rows[0] = cstart[sgrp[so]]
    rows[1] = jbase[gnxt[so]]
    rows[2] = jbase[gprv[so]]
    rows[:3] -= jb
    rows[3] = cfid[so]
    rows = rows.repeat(cs, axis=1)
    rows[:3] += np.arange(T)
    own = corder.take(rows[0])
    nxt, prv, fid = rows[1], rows[2], rows[3]
    del rows
    # ---- per point: light-frame position (normals enter per point, at the end)
    Fr = tb["frame"]
    o, UV = table.o, Fr[:2]
    X = np.asarray(X, dtype=np.float64)
    Nrm = np.asarray(Nrm, dtype=np.float64)
    xf = np.ascontiguousarray(((X - o) @ Fr.T).T)
    Lc = tb["Lc"]
    # (arrays are released as soon as they are spent: the peak memory is what costs)
    with np.errstate(all="ignore"):
        # generator lines (a s + b t + c = 0) of the pairs before the light-vertex class
        # (FeatureTable.lines in this frame; the others are constant, read when needed)
        L = np.empty((3, b6))
        L[:, b3:] = Lc.take(fid[b3:b6], axis=1)
        V = np.empty((2, T))
        if b3:
            pq = tb["pq"].take(fid[:b3], axis=1)
            xw = X.T.take(own[:b3], axis=1)  # world
            A, B = pq[0:3] - xw, pq[3:6] - xw
            Ns = _cross3(A, B)  # normal of the plane through x, P, Q
            L[:2, :b3] = UV @ Ns
            L[2, :b3] = _dot3(Ns, o[:, None] - xw)
            # projections of the edge's endpoints from x onto the light plane
            hs = xf[2].take(own[:b3])
            tP = hs / (hs - pq[6])
            tQ = hs / (hs - pq[7])
            A *= tP
            A += xw
            A -= o[:, None]
            B *= tQ
            B += xw
            B -= o[:, None]
            eP = UV @ A
            eQ = UV @ B
            del A, B
            V[:, :b1] = eP[:, :b1]
            V[:, b1:b2] = eQ[:, b1:b2]
            if chk:
                # past its own segment (_beyond_segment): where the ends project properly
                lim = 1e-12 * np.maximum(np.abs(hs), 1e-300)
                ok = np.isfinite(tP) & np.isfinite(tQ) & (tP > 0) & (tQ > 0)
                ok &= (np.abs(hs - pq[6]) > lim) & (np.abs(hs - pq[7]) > lim)
                del lim
                eQ -= eP  # the projected segment's direction
                dd = eQ[0] * eQ[0] + eQ[1] * eQ[1]
                ok &= dd > 0
                lnv = np.sqrt(np.where(ok, dd, 1.0))
                del dd
                # visible sides (FeatureTable.visible_sides): the face next to an occluder
                # edge lies on the side of sign N . (W - x), W its points beside the edge
                w12 = tb["w12"].take(fid[:b3], axis=1)
                v1 = _dot3(Ns, w12[0:3] - xw)
                v2 = _dot3(Ns, w12[3:6] - xw)
                del w12
                # the larger |N . (W - x)| decides (W1 on ties); none: unknown (0), also
                # where either is undefined (as the reference's running maximum)
                a1, a2 = np.abs(v1), np.abs(v2)
                side = np.where(a2 > a1, v2, v1)
                np.sign(side, out=side)
                np.negative(side, out=side)
                side[~(np.maximum(a1, a2) > 0)] = 0.0
                del v1, v2, a1, a2
            del pq, xw, Ns, tP, tQ, hs
        if b5 > b4:  # horizon: the tangent plane's trace
            nh = Nrm.T.take(own[b4:b5], axis=1)
            xh = X.T.take(own[b4:b5], axis=1)
            L[:2, b4:b5] = UV @ nh
            L[2, b4:b5] = _dot3(nh, o[:, None] - xh)
            del nh, xh
        # the vertex ending each slot's edge
        if b6 > b2:  # apparent crossings: this line x the next one
            nx = nxt[b2:b6]
            Ln = np.where(nx < b6, L.take(np.minimum(nx, b6 - 1), axis=1), Lc.take(fid.take(nx), axis=1))
            Hc = _cross3(L[:, b2:b6], Ln)
            V[:, b2:b6] = Hc[:2] / Hc[2]
            del Ln, Hc, nx
        V[:, b6:] = tb["lvert"].take(fid[b6:], axis=1)
        if chk:
            # visible side times the unit line normal: along an edge d, side (d x g) < 0
            # runs against the visible side
            sg = np.empty((2, T))
            sg[:, b6:] = tb["sg"].take(fid[b6:], axis=1)
            if b6:
                sg[:, :b6] = L[:2] / np.maximum(np.sqrt(L[0] * L[0] + L[1] * L[1]), 1e-300)
                if b3:
                    sg[:, :b3] *= side
                    del side
                sg[:, b3:b6] *= tb["side"].take(fid[b3:b6])
        del L
        # every vertex of a visible polygon lies in the light: one far outside (or
        # undefined) is the crossing of (nearly) coincident consecutive lines (x on or
        # next to a D1 plane): both edges lie on (almost) one line, the next vertex
        # replaces it (symbolic vertices are exact)
        outside = np.empty(T, dtype=bool)
        outside[:b6] = _outside(V[:, :b6], table.L2, tb["Ed"], tb["lens"], tb["slack"])
        outside[b6:] = tb["lout"].take(fid[b6:])
        del fid
        fin = np.isfinite(V[0]) & np.isfinite(V[1])
        bad = ~fin
        bad[b2:b6] |= outside[b2:b6]
        for _ in range(4):
            bi = np.nonzero(bad)[0]
            if not bi.size:
                break
            V[:, bi] = V[:, nxt[bi]]
            fin = np.isfinite(V[0]) & np.isfinite(V[1])
            bad = ~fin
        del bad, nxt
        a = V.take(prv, axis=1)
        if chk:
            badslot = ~fin
            badslot |= outside
            del outside
            if b3:
                # either end of the edge past the segment's projected ends (by check_eps)
                fa_ = fin.take(prv[:b3])
                for W, fw in ((a[:, :b3], fa_), (V[:, :b3], fin[:b3])):
                    sw = ((W[0] - eP[0]) * eQ[0] + (W[1] - eP[1]) * eQ[1]) / lnv
                    badslot[:b3] |= ok & fw & ((sw < -check_eps) | (sw > lnv + check_eps))
                del fa_, sw, eP, eQ, ok, lnv
        del prv, fin
        d = V - a
        del V
        if chk:
            along = d[0] * sg[1]
            along -= d[1] * sg[0]
            badslot |= along < -check_eps
            del along, sg
        # Lambert's edge terms (core.lambert.edge_terms): r0 = a - x = (sa, ta, -h),
        # e = (d_s, d_t, 0), c = r0 x e = (h d_t, -h d_s, sa d_t - ta d_s); the term is
        # w (n . c), w = -theta / (2 pi |c|), so F = h (n_s S_t - n_t S_s) + n_h S_c with
        # per-point sums S_t, S_s, S_c of w d_t, w d_s, w c_h
        x = xf.take(own, axis=1)
        sa = a[0] - x[0]
        ta = a[1] - x[1]
        hh = x[2] * x[2]
        del a, x
        c2 = sa * d[1]
        c2 -= ta * d[0]
        s = d[0] * d[0]
        s += d[1] * d[1]
        s *= hh
        s += c2 * c2
        np.sqrt(s, out=s)
        sa *= sa + d[0]
        ta *= ta + d[1]
        sa += ta
        sa += hh
        del ta, hh
        w = np.arctan2(s, sa)
        del sa
        np.divide(w, s, out=w, where=s > 0)
        w[s == 0] = 0.0
        del s
        w *= -_INV_2PI
        d *= w
        c2 *= w
        del w
        bt = ~np.isfinite(d[0] + d[1] + c2)  # as the reference: a non-finite term is 0
        if bt.any():
            d[:, bt] = 0.0
            c2[bt] = 0.0
        Sd0 = np.bincount(own, weights=d[0], minlength=N)
        Sd1 = np.bincount(own, weights=d[1], minlength=N)
        Sc = np.bincount(own, weights=c2, minlength=N)
        del d, c2
        nf = Nrm @ Fr.T
        F = xf[2] * (nf[:, 0] * Sd1 - nf[:, 1] * Sd0) + nf[:, 2] * Sc
        F[~np.isfinite(F)] = 0.0
    if not chk:
        return F
    valid = np.ones(N, dtype=bool)
    valid[own[badslot]] = False
    return F, valid


def _cross3(a, b):
    """Cross products of component rows ``a``, ``b`` (3, M) (``np.cross``'s arithmetic)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


def _dot3(a, b):
    """Dot products of component rows ``a``, ``b`` (3, M)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _grouped_form_factors_reference(objs, group, X, Nrm, table: FeatureTable, check_eps: float | None = None):
    """Reference (oracle) implementation of :func:`grouped_form_factors`, kept for the tests
    (tests/core/test_grouped_form_factors.py): same outputs, computed with the generic
    helpers (:meth:`FeatureTable.lines`, :func:`polygon_points`, :func:`implied_vertices`,
    :meth:`FeatureTable.visible_sides`, :func:`_beyond_segment`).

    F at points ``X`` (N, 3) (unit normals ``Nrm``), point ``i`` seeing the light through
    backprojection ``objs[group[i]]`` (None or no cycles: 0). All points of all groups at
    once: each group's slot arrays (generator per slot, next, previous) are expanded to its
    points with ``np.repeat``, then the polygon vertices (intersections of consecutive
    generator lines at each point) and Lambert's edge terms are computed in one pass.

    With ``check_eps`` it returns ``(F, valid)``: ``valid[i]`` is False where the polygon is
    not a valid visible region at ``X[i]`` (an edge running against its generator's visible
    side by more than ``check_eps``, the test of :func:`consistent`): the cycles do not hold
    there, e.g. an EEE event inside the cell, which the mesh does not contain."""
    N = len(X)
    F = np.zeros(N)
    if N == 0 or not objs:
        return (F, np.ones(N, dtype=bool)) if check_eps is not None else F
    # slot arrays of every group at once (one pass over the generators, numpy for the rest)
    clen = [len(c) for bp in objs if bp is not None for c in bp.cycles]
    sizes = np.array([sum(len(c) for c in bp.cycles) if bp is not None else 0 for bp in objs], dtype=np.int64)
    if not clen:
        return (F, np.ones(N, dtype=bool)) if check_eps is not None else F
    index = table.index
    cfid = np.fromiter((index[f] for bp in objs if bp is not None for c in bp.cycles for f in c),
                       dtype=np.int64, count=int(sizes.sum()))
    clen = np.array(clen, dtype=np.int64)
    cst = np.concatenate([[0], np.cumsum(clen)[:-1]])
    cid = np.repeat(np.arange(len(clen)), clen)
    pos = np.arange(len(cfid))
    st, ln = cst[cid], clen[cid]
    gnxt = st + (pos - st + 1) % ln
    gprv = st + (pos - st - 1) % ln
    cvk, cvp = implied_vertices(table, cfid, gnxt)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    # per-group local next / previous
    oid = np.repeat(np.arange(len(objs)), sizes)
    cnxt = gnxt - starts[oid]
    cprv = gprv - starts[oid]
    per = sizes[group]  # slots per point
    T = int(per.sum())
    if T == 0:
        return (F, np.ones(N, dtype=bool)) if check_eps is not None else F
    own = np.repeat(np.arange(N), per)
    pbase = np.concatenate([[0], np.cumsum(per)[:-1]])  # first slot of each point
    local = np.arange(T) - pbase[own]
    gidx = starts[group][own] + local
    fid = cfid[gidx]
    nxt = pbase[own] + cnxt[gidx]
    prv = pbase[own] + cprv[gidx]
    Xs, Ns = X[own], Nrm[own]
    V, Ls = polygon_points(table, fid, nxt, Xs, Ns)
    vk = cvk[gidx]
    _set_implied(table, V, vk, cvp[gidx], Xs)
    # Every vertex of a visible polygon lies in the light: one far outside (or undefined)
    # is an intersection of (nearly) coincident consecutive lines (x on or next to a D1
    # plane); both edges lie on (almost) one line, so the next vertex replaces it.
    L2 = table.L2
    k = len(L2)
    with np.errstate(invalid="ignore"):
        Ed = np.roll(L2, -1, axis=0) - L2
        lens = np.hypot(Ed[:, 0], Ed[:, 1])
        slack = 1e-7 * float(np.max(lens))
        val = (Ed[None, :, 0] * (V[:, 1:2] - L2[None, :, 1]) - Ed[None, :, 1] * (V[:, 0:1] - L2[None, :, 0])) / lens
        outside = np.any(val < -slack, axis=1)
    bad = ~np.all(np.isfinite(V), axis=1) | (outside & (vk == 0))  # symbolic vertices are exact
    for _ in range(4):
        if not np.any(bad):
            break
        V[bad] = V[nxt[bad]]
        bad = ~np.all(np.isfinite(V), axis=1)
    a = V[prv]
    d = V - a
    o, u, v = table.o, table.u, table.v
    r0 = (o - Xs) + a[:, :1] * u + a[:, 1:] * v
    e = d[:, :1] * u + d[:, 1:] * v
    t = edge_terms(r0, e, Ns)
    t = np.where(np.isfinite(t), t, 0.0)
    F = np.bincount(own, weights=t, minlength=N)
    if check_eps is None:
        return F
    side = table.visible_sides(fid, Xs, Ns, Ls)
    g = Ls[:, :2] / np.maximum(np.linalg.norm(Ls[:, :2], axis=1), 1e-300)[:, None]
    along = side * (d[:, 0] * g[:, 1] - d[:, 1] * g[:, 0])
    # a vertex of the visible region lies in the light (before the replacement above)
    badslot = (along < -check_eps) | ~np.all(np.isfinite(V), axis=1) | outside
    badslot |= _beyond_segment(table, fid, Xs, a, V, check_eps)
    valid = np.bincount(own, weights=badslot.astype(np.float64), minlength=N) == 0
    return F, valid


def _beyond_segment(table: FeatureTable, fid, X, a, b, eps: float) -> np.ndarray:
    """(S,) True where the polygon edge ``a -> b`` (2D, light frame) of an occluder-edge slot
    runs past the projection of that edge's own segment (by more than ``eps``): the cycles
    then do not hold at ``X`` (e.g. a vertex moved across a curve by endpoint snapping, or
    an event inside the cell). Edges with an end at or below the point's level (projection
    at infinity) are not judged."""
    out = np.zeros(len(fid), dtype=bool)
    seg = np.nonzero(table.kind[fid] == _SEG)[0]
    if not len(seg):
        return out
    x = X[seg]
    P, Q = table.P[fid[seg]], table.Q[fid[seg]]
    hx = (x - table.o) @ table.nL
    ends = []
    ok = np.ones(len(seg), dtype=bool)
    for E in (P, Q):
        he = (E - table.o) @ table.nL
        den = hx - he
        with np.errstate(divide="ignore", invalid="ignore"):
            t = hx / den
        ok &= np.isfinite(t) & (np.abs(den) > 1e-12 * np.maximum(np.abs(hx), 1e-300)) & (t > 0)
        y = x + (E - x) * np.where(np.isfinite(t), t, 0.0)[:, None] - table.o
        ends.append(np.stack([y @ table.u, y @ table.v], axis=1))
    d = ends[1] - ends[0]
    dd = np.einsum("ij,ij->i", d, d)
    ok &= dd > 0
    ln = np.sqrt(np.where(ok, dd, 1.0))
    for W in (a[seg], b[seg]):
        s = np.einsum("ij,ij->i", W - ends[0], d) / ln  # distance along the projected segment
        with np.errstate(invalid="ignore"):
            past = (s < -eps) | (s > ln + eps)
        out[seg] |= ok & np.all(np.isfinite(W), axis=1) & past
    return out


def consistent(cycles, table: FeatureTable, x, n, eps: float) -> bool:
    """Cheap local validity of ``cycles`` at point ``x`` (normal ``n``): at least 3
    generators per cycle, finite vertices, and every edge running (up to ``eps``) in the
    direction that keeps its generator's visible side on the left."""
    if not cycles:
        return True
    if any(len(c) < 3 for c in cycles):
        return False
    try:
        fid, nxt, prv = cycle_arrays(cycles, table)
    except KeyError:
        return False
    S = len(fid)
    X = np.broadcast_to(np.asarray(x, dtype=np.float64), (S, 3))
    Nn = np.broadcast_to(np.asarray(n, dtype=np.float64), (S, 3))
    V, Ls = polygon_points(table, fid, nxt, X, Nn)
    vk, vp = implied_vertices(table, fid, nxt)
    _set_implied(table, V, vk, vp, X)
    if not np.all(np.isfinite(V)):
        return False
    side = table.visible_sides(fid, X, Nn, Ls)
    d = V - V[prv]
    # direction keeping the positive side of (a, b) on the left is (b, -a)
    g = Ls[:, :2] / np.maximum(np.linalg.norm(Ls[:, :2], axis=1), 1e-300)[:, None]
    along = side * (d[:, 0] * g[:, 1] - d[:, 1] * g[:, 0])
    if np.any(along < -eps):
        return False
    # the light's own polygon bounds everything: vertices must lie in the light (+eps)
    L2 = table.L2
    k = len(L2)
    for i in range(k):
        a, b = L2[i], L2[(i + 1) % k]
        ed = b - a
        ln = np.hypot(ed[0], ed[1])
        val = (ed[0] * (V[:, 1] - a[1]) - ed[1] * (V[:, 0] - a[0])) / ln
        if np.any(val < -eps * 10):
            return False
    return True
