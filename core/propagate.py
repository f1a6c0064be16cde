# SPDX-License-Identifier: GPL-3.0-or-later
"""Backprojections by propagation over the discontinuity mesh (Ghali & Stewart §2.2, §4).

"The backprojection in one cell can be efficiently updated to compute that in adjacent
cells and hence can be propagated to all other cells of the mesh" (§1). Given the mesh of
:func:`core.pipeline.build_mesh`, :func:`propagate` computes every cell's backprojection
(:class:`core.backprojection3d.CellBackprojection`: cycles of generators) and
:func:`shade` evaluates it at every output corner (Lambert's contour integral over the
polygon implied by the generators), the drop-in replacement for per-corner evaluator calls.

Cells and adjacency. The cells of a receiver are ``Subdivision.face_cell``; two cells are
adjacent where output faces of both share an output edge. The edge lies on one or more
curves of its original face (found geometrically: both ends within the snap tolerance of a
curve segment), or on an original mesh edge (the neighbouring face), or both.

Seeds. Brute force (the evaluator with ``backprojection=True``), batched: one call for the
first cell of every connected component of the cell graph, then one call per round for the
cells re-seeded by design or by fallback (below) met while propagating.

Updates, by what the shared edge lies on:

* **EV / VE curve** (D2): the port reconnection of :mod:`core.d1_update` (insert, remove
  or replace a vertex or an edge; split or merge cycles), [GM90, DF94] / §2.2's four cases.
* **EEV curve** (an occluder vertex's projection crossing an occluder edge's): the EV model
  with the edge's *visible* side as the half-plane (:func:`update_eev`); **HVE** (an occluder
  edge crossing a horizon vertex of the receiver's plane): the VE model with the corner
  between the light edge and the horizon (:func:`update_hve`).
* **EEE curve** (the apparent crossing of two edges passing over a third, a light edge
  or an occluder edge): the three visible half-planes' local chain on either side,
  swapped (:func:`update_eee`).
* **D1 curve of a face** (§4): ``'chains'`` (§4.1, upper/lower chains at x*, binary search
  for the chain ends) or ``'symbolic'`` (the same run replacement with the chain ends found
  by a walk in order: the §4.3/§4.4 update; the k - 2 jittered subfaces of Lemma 2 are not
  materialised). The face is clipped to the part between the light's plane and x*'s level;
  a neighbour sharing a vertex with the face meets it exactly there (symbolic). Non-convex
  faces are not handled (fall back).
* **D1 curve of two separate coplanar edges** (§4.2; an occluder edge and a light edge, or
  two occluder edges): :func:`update_two_edges`, the exact arrangement of the sliver next
  to the common line (the limit of Lemma 1's jittered EV surfaces), with other occluders
  crossing it as strips. D1 planes holding more generators (a face with a coplanar light
  edge, three edges): re-seed (counted as ``reseeds``).
* **D1 of the light's plane**: behind it the backprojection is empty; out of it: re-seed.
* **D0 curve** (contact): irradiance itself jumps and occluders touch the receiver: re-seed.
* **Mesh edge** between two original faces: if they are coplanar, nothing changes (the
  horizon is the same plane) except for critical surfaces containing the edge itself, which
  split no face and so are not in the mesh: face-plane D1 surfaces through the edge are
  applied, a light edge's plane through it holding an occluder vertex re-seeds; otherwise,
  if the light is wholly above both planes and neither face can occlude the other (a convex
  fold), nothing changes either; else re-seed (the receiver's own horizon and
  self-occlusion change: counted as ``reseeds``).

Every propagated result is checked cheaply at a point of the new cell
(:func:`core.backprojection3d.consistent`). With ``verify='full'`` every cell is also
compared with the evaluator's backprojection. A rejected update falls back to brute force
for that cell; it is logged and counted in ``fallbacks`` (per receiver, for ``--stats``),
and the cell it came from is marked *suspect* (it may not be one region: EEE events, which
the mesh does not contain, change the topology inside cells).

Shading (:func:`shade`) evaluates every cell's cycles at all its corners at once and checks
them there (edge directions, vertices inside the light); corners of fallback or suspect
cells, corners where the check fails, and corners on contact curves are evaluated by brute
force (``corner_fallbacks``).
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from . import d1_update as d1u
from .backprojection3d import CellBackprojection, FeatureTable, canonical, consistent, grouped_form_factors
from .backprojection3d import cycle_arrays as cycle_arrays_of
from .backprojection3d import polygon_points
from .curves import Curve, CurveKind
from .d1_update import UpdateError
from .scene import Scene, SceneError
from .visibility import HORIZON, Evaluator, Feature, distinct_rows

__all__ = ["Propagation", "ReceiverPropagation", "propagate", "shade", "METHODS"]

log = logging.getLogger(__name__)

METHODS = ("symbolic", "chains")
_NORMAL_CLOSE = 5e-9  # 1 - cos(1e-4 rad): corner normals this close to the cell's use its cycles
_HVE = getattr(CurveKind, "HVE", None)  # horizon-vertex VE curves (core/surfaces/horizon.py)


@dataclass
class ReceiverPropagation:
    mesh: int
    cells: dict  # cell id -> CellBackprojection
    cell_normal: dict  # cell id -> unit normal used for the cell
    stats: dict = field(default_factory=dict)
    d0_vertices: frozenset = frozenset()  # output vertices on D0 curves and face-plane D1 traces
    came_from: dict = field(default_factory=dict)  # cell -> (cell, update kind, (face a, face b, edge)) it was propagated from
    eee_vertices: dict = field(default_factory=dict)  # output vertex on EEE polylines -> their generator lines


@dataclass
class Propagation:
    method: str
    receivers: dict  # mesh id -> ReceiverPropagation
    table: FeatureTable
    evaluator: Evaluator
    seconds: float = 0.0
    log: list = field(default_factory=list)  # (mesh, from cell, to cell, kind, (face a, face b, edge) | None)

    def stats(self) -> dict:
        """Per receiver counters (cells, seeds, updates per kind, fallbacks, seconds)."""
        return {mid: dict(r.stats) for mid, r in self.receivers.items()}


# ---------------------------------------------------------------------------- geometry
class _Geo:
    """Per-scene helpers: light frame, projections, canonical edge names, vertex faces."""

    def __init__(self, scene: Scene, table: FeatureTable):
        self.scene = scene
        self.t = table
        self.o, self.u, self.v, self.nL = table.o, table.u, table.v, table.nL
        self.L2 = table.L2
        self.k = len(self.L2)
        self._names: dict = {}
        self._vfaces: dict = {}
        self._normals: dict = {}

    def h(self, p):
        return float((np.asarray(p) - self.o) @ self.nL)

    def occluder_vertices(self):
        if not hasattr(self, "_overts"):
            vs = [mesh.vertices for _, mesh in self.scene.occluders() if mesh.face_count]
            self._overts = np.concatenate(vs) if vs else np.zeros((0, 3))
        return self._overts

    def occluder_planes(self):
        """Unit normals (F, 3), offsets (F,) and ``(mesh, face)`` of every occluder face
        whose plane cuts the light (a face-plane D1 surface exists)."""
        if not hasattr(self, "_planes"):
            N, D, ids = [], [], []
            lv = self.scene.light.vertices
            tol = self.t.tol
            for m, mesh in self.scene.occluders():
                if not mesh.face_count:
                    continue
                nrm = mesh.face_normals()
                for f in range(mesh.face_count):
                    d = float(nrm[f] @ mesh.vertices[mesh.face(f)[0]])
                    sd = lv @ nrm[f] - d
                    if np.any(sd > tol) and np.any(sd < -tol):
                        N.append(nrm[f])
                        D.append(d)
                        ids.append((m, f))
            self._planes = (np.array(N).reshape(-1, 3), np.array(D), ids)
        return self._planes

    def to2(self, y):
        d = np.asarray(y) - self.o
        return np.array([d @ self.u, d @ self.v])

    def proj(self, x, P):
        """Central projection of P through x onto the light plane, in 2D."""
        hx, hp = self.h(x), self.h(P)
        lam = hx / (hx - hp)
        return self.to2(x + (P - x) * lam)

    def proj_dir(self, x, V, W):
        """2D direction at proj(V) of the projected edge V -> W."""
        hx, hv, hw = self.h(x), self.h(V), self.h(W)
        lam = hx / (hx - hv)
        dlam = hx * (hw - hv) / (hx - hv) ** 2
        d = (W - V) * lam + (V - x) * dlam
        return np.array([d @ self.u, d @ self.v])

    def edge_name(self, m: int, a: int, b: int) -> Feature:
        if m not in self._names:
            mesh = self.scene.meshes[m]
            names = {}
            off, idx = mesh.face_offsets, mesh.face_indices
            for f in range(mesh.face_count):
                n = off[f + 1] - off[f]
                for e in range(n):
                    p, q = int(idx[off[f] + e]), int(idx[off[f] + (e + 1) % n])
                    names.setdefault((min(p, q), max(p, q)), Feature("occluder", m, f, e))
            self._names[m] = names
        return self._names[m][(min(a, b), max(a, b))]

    def vertex_faces(self, m: int, v: int):
        if m not in self._vfaces:
            mesh = self.scene.meshes[m]
            vf = {}
            off, idx = mesh.face_offsets, mesh.face_indices
            for f in range(mesh.face_count):
                n = off[f + 1] - off[f]
                for c in range(n):
                    vf.setdefault(int(idx[off[f] + c]), []).append((f, c, n))
            self._vfaces[m] = vf
            self._normals[m] = mesh.face_normals()
        return self._vfaces[m].get(v, [])

    def face_normal(self, m: int, f: int):
        if m not in self._normals:
            self.vertex_faces(m, -1)
        return self._normals[m][f]


def _cone_at_vertex(geo: _Geo, m: int, v: int, x, theta0: float, tol: float):
    """CCW arcs of the projected faces at occluder vertex v (angles relative to theta0)."""
    mesh = geo.scene.meshes[m]
    V = mesh.vertices[v]
    if geo.h(V) >= geo.h(x) - tol:
        raise UpdateError("vertex not between the point and the light")
    arcs = []
    off, idx = mesh.face_offsets, mesh.face_indices
    for f, c, n in geo.vertex_faces(m, v):
        nf = geo.face_normal(m, f)
        if abs(float(nf @ (x - V))) <= tol:
            continue  # edge-on: does not shadow x
        pv = int(idx[off[f] + (c - 1) % n])
        nv = int(idx[off[f] + (c + 1) % n])
        W1, W2 = mesh.vertices[pv], mesh.vertices[nv]
        turn = float(np.cross(V - W1, W2 - V) @ nf)
        d1 = geo.proj_dir(x, V, W1)
        d2 = geo.proj_dir(x, V, W2)
        a1 = math.atan2(d1[1], d1[0]) - theta0
        a2 = math.atan2(d2[1], d2[0]) - theta0
        f1 = geo.edge_name(m, v, pv)
        f2 = geo.edge_name(m, v, nv)
        cr = d2[0] * d1[1] - d2[1] * d1[0]  # cross(d2, d1) > 0: CCW from d2 to d1 is < pi
        small = (a2, a1, f2, f1) if cr > 0 else (a1, a2, f1, f2)
        if turn >= 0:
            arcs.append(small)
        else:
            arcs.append((small[1], small[0], small[3], small[2]))
    if not arcs:
        raise UpdateError("no face at the vertex projects")
    return _union_arcs(arcs)


class _NotOnSilhouette(UpdateError):
    """The faces at a vertex project all round it from x*: it is not on the silhouette."""


def _union_arcs(arcs):
    """Union of CCW arcs on the circle; raises if it is the whole circle."""
    tw = 2.0 * math.pi
    items = []
    for a0, a1, f0, f1 in arcs:
        s = a0 % tw
        w = (a1 - a0) % tw
        items.append((s, s + w, f0, f1))
    items.sort()
    # find a gap to start from
    merged = []
    for s, e, f0, f1 in items + [(s + tw, e + tw, f0, f1) for s, e, f0, f1 in items]:
        if merged and s <= merged[-1][1] + 1e-15:
            if e > merged[-1][1]:
                merged[-1][1] = e
                merged[-1][3] = f1
        else:
            merged.append([s, e, f0, f1])
    # keep one period: arcs starting in [start, start + 2pi) of the first gap
    if any(e - s >= tw - 1e-12 for s, e, _, _ in merged):
        raise _NotOnSilhouette("vertex is not on the silhouette")
    base = merged[0][0]
    out = []
    for s, e, f0, f1 in merged:
        if s >= base + tw - 1e-15:
            break
        out.append((s, e, f0, f1))
    # an arc crossing the period boundary may overlap the first one
    if len(out) > 1 and out[-1][1] - tw >= out[0][0] - 1e-15:
        s, e, f0, _ = out[-1]
        out[0] = (s, max(e, out[0][1] + tw), f0, out[0][3] if out[0][1] + tw >= e else out[-1][3])
        out.pop()
        if out[0][1] - out[0][0] >= tw - 1e-12:
            raise _NotOnSilhouette("vertex is not on the silhouette")
    return out


# ---------------------------------------------------------------------------- D2 updates
class _Ctx:
    """What an update needs about one crossing."""

    def __init__(self, geo, table, xs, xb, n, tol, eps):
        self.geo, self.table = geo, table
        self.xs, self.xb, self.n = xs, xb, n
        self.tol, self.eps = tol, eps

    def locator(self, cycles, P2):
        """Score of a chain occurrence: distance from P2 to its vertices at x*."""
        cache = {}

        def score(ci, st, m):
            if ci not in cache:
                c = cycles[ci]
                fid = self.table.ids(c)
                nm = len(c)
                nxt = np.array([(j + 1) % nm for j in range(nm)])
                X = np.broadcast_to(self.xs, (nm, 3))
                Nn = np.broadcast_to(self.n, (nm, 3))
                Ls = self.table.lines(fid, X, Nn)
                H = np.cross(Ls, Ls[nxt])
                with np.errstate(divide="ignore", invalid="ignore"):
                    cache[ci] = H[:, :2] / H[:, 2:3]
            W = cache[ci]
            nm = len(W)
            pts = [W[(st - 1 + j) % nm] for j in range(min(m, nm) + 1)]
            best = math.inf
            for a, b in zip(pts[:-1], pts[1:]):
                best = min(best, _pt_seg(P2, a, b))
            return best if math.isfinite(best) else 1e300

        return score


def _pt_seg(p, a, b):
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return math.inf
    d = b - a
    L = float(d @ d)
    t = 0.0 if L == 0 else min(1.0, max(0.0, float((p - a) @ d) / L))
    return float(np.linalg.norm(p - (a + t * d)))


def _beyond(ctx: _Ctx, P, Q, R) -> bool:
    """Is x* measurably off the event plane through ``P, Q, R`` (beyond rounding: 1e-10 of
    the scene), on x_b's side? (See :func:`_to_side`.)"""
    P = np.asarray(P, dtype=np.float64)
    nn = np.cross(np.asarray(Q) - P, np.asarray(R) - P)
    ln = float(np.linalg.norm(nn))
    if ln == 0.0:
        return False
    ds, db = float((ctx.xs - P) @ nn) / ln, float((ctx.xb - P) @ nn) / ln
    return abs(ds) > 1e-10 * ctx.geo.scene.scale and ds * db > 0.0


def _to_side(cycles, old, new, locate, beyond=False):
    """A D2 update (EV, EEV, VE) to the configuration of cell b's side: the local model
    ``new`` is the one at x_b (the side of the event found there exactly), ``old`` the
    other side's; the cycles' ``old`` chains are replaced by the ``new`` ones.

    ``beyond``: x* itself lies off the event's plane, on x_b's side (:func:`_beyond`).
    In an exact mesh the shared edge lies on the plane; it does not where the arrangement
    moved a curve's end (``snap_endpoints`` in core/pipeline.py merges ends within a few
    coplanarity tolerances, turning the segment off its plane by up to that distance):
    the plane then runs beside the shared edge and the crossing of the edge may not cross
    it. If the cycles then already hold the ``new`` configuration (its chains, and not
    the ``old`` ones, or those less specifically: a chain of one feature is found wherever
    that feature is), nothing changes."""
    if beyond:
        def holds(model):
            try:
                d1u.apply_chains(cycles, model, model, locate)
            except UpdateError:
                return False
            return True

        def size(model):
            return sum(len(f) for f, _ in model[0].values()) + sum(len(lp) for lp in model[1])

        if holds(new) and (not holds(old) or size(new) > size(old)):
            return [tuple(c) for c in cycles]
    return d1u.apply_chains(cycles, old, new, locate)


def update_ev(cycles, ctx: _Ctx, i: int, m: int, v: int, meets=None):
    """EV: occluder vertex ``v`` of mesh ``m`` crosses light edge ``i`` (module docstring).
    ``meets``: rays along the light edge in a §4.2 decomposition
    (:func:`core.d1_update.tilt_parallel`)."""
    geo = ctx.geo
    a, b = geo.L2[i], geo.L2[(i + 1) % geo.k]
    t = b - a
    th = math.atan2(t[1], t[0])
    V = geo.scene.meshes[m].vertices[v]
    try:
        arcs = _cone_at_vertex(geo, m, v, ctx.xs, th, ctx.tol)
    except _NotOnSilhouette:
        # seen from x* the vertex's faces cover the whole circle around its projection:
        # an event there, where the light is hidden anyway (the umbra: empty cycles on
        # both sides), changes nothing
        if _hidden(cycles, ctx, geo.proj(ctx.xs, V)):
            return [tuple(c) for c in cycles]
        raise
    PB = geo.proj(ctx.xb, V)
    sB = 1.0 if (t[0] * (PB[1] - a[1]) - t[1] * (PB[0] - a[0])) > 0 else -1.0
    ell = Feature("light", -1, -1, i)
    old, new = _two_models(arcs, ell, sB, "EV", meets)
    P2 = geo.proj(ctx.xs, V)
    lv = geo.scene.light.vertices
    return _to_side(cycles, old, new, ctx.locator(cycles, P2), _beyond(ctx, lv[i], lv[(i + 1) % geo.k], V))


def _two_models(arcs, ell, sB, mode, meets):
    """The local models before (side ``-sB``) and after (``sB``) the crossing."""
    if meets:
        return (d1u.local_chains(d1u.tilt_parallel(arcs, -sB, meets), ell, -sB, mode),
                d1u.local_chains(d1u.tilt_parallel(arcs, sB, meets), ell, sB, mode))
    return d1u.local_chains(arcs, ell, -sB, mode), d1u.local_chains(arcs, ell, sB, mode)


def _cross3(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _edge_line(ctx: _Ctx, x, feat: Feature):
    """(line, occluder sign): homogeneous line of an occluder edge at x and the sign of the
    line on the occluder's side (:meth:`FeatureTable.lines` / ``visible_sides`` for one
    segment feature, in scalar arithmetic)."""
    t = ctx.table
    j = t.index[feat]
    if t.kind[j] != 1:  # not a segment feature
        fid = np.array([j])
        X = np.asarray(x, dtype=np.float64)[None, :]
        Nn = np.asarray(ctx.n, dtype=np.float64)[None, :]
        Ls = t.lines(fid, X, Nn)
        side = t.visible_sides(fid, X, Nn, Ls)[0]
        if side == 0:
            raise UpdateError("edge side unknown")
        return Ls[0], -side
    xl = (float(x[0]), float(x[1]), float(x[2]))
    P, Q = t.P[j], t.Q[j]
    N = _cross3((P[0] - xl[0], P[1] - xl[1], P[2] - xl[2]), (Q[0] - xl[0], Q[1] - xl[1], Q[2] - xl[2]))
    o, u, v = t.o, t.u, t.v
    line = np.array([_dot3(N, u), _dot3(N, v), _dot3(N, (o[0] - xl[0], o[1] - xl[1], o[2] - xl[2]))])
    best, score = 0.0, -1.0
    for W in (t.W1[j], t.W2[j]):
        val = _dot3(N, (W[0] - xl[0], W[1] - xl[1], W[2] - xl[2]))
        if abs(val) > score:
            score, best = abs(val), (-1.0 if val > 0 else 1.0)
    if score <= 0:
        raise UpdateError("edge side unknown")
    return line, -best


def update_eev(cycles, ctx: _Ctx, mv: int, v: int, me: int, a: int, b: int, meets=None):
    """EEV: the projection of occluder vertex ``v`` (mesh ``mv``) crosses the projection of
    occluder edge ``ab`` (mesh ``me``) inside the light.

    Locally the light is the whole plane and the visible region is the complement of the
    vertex's cone ``C`` and the edge's occluder half-plane ``H_E``: ``R = not H_E \\ C``.
    That is the EV model (``H \\ C``, ``H`` on the left of ``l``) with ``H`` the *visible*
    side of the edge, so ``l`` runs with the visible side on its left, exactly as the edge
    runs in a cycle. Depth order is irrelevant (the backprojection is the light minus the
    union of the projections)."""
    geo = ctx.geo
    feat = geo.edge_name(me, a, b)
    ln, occ = _edge_line(ctx, ctx.xs, feat)
    g = -ln[:2] * occ  # gradient pointing into the visible side
    t = np.array([g[1], -g[0]])  # visible side on the left
    th = math.atan2(t[1], t[0])
    arcs = _cone_at_vertex(geo, mv, v, ctx.xs, th, ctx.tol)
    V = geo.scene.meshes[mv].vertices[v]
    lnB, occB = _edge_line(ctx, ctx.xb, feat)
    PB = geo.proj(ctx.xb, V)
    sB = 1.0 if -occB * (lnB[0] * PB[0] + lnB[1] * PB[1] + lnB[2]) > 0 else -1.0
    old, new = _two_models(arcs, feat, sB, "EV", meets)
    P2 = geo.proj(ctx.xs, V)
    Me = geo.scene.meshes[me].vertices
    return _to_side(cycles, old, new, ctx.locator(cycles, P2), _beyond(ctx, V, Me[a], Me[b]))


def _line_visible(ctx: _Ctx, x, feat: Feature):
    """(homogeneous 2D line of ``feat`` seen from ``x``, sign of the line on its visible side)."""
    if feat.kind == "light":
        t = ctx.table
        fid = np.array([t.index[feat]])
        Ls = t.lines(fid, np.asarray(x, dtype=np.float64)[None, :], np.asarray(ctx.n, dtype=np.float64)[None, :])
        side = t.visible_sides(fid, np.asarray(x, dtype=np.float64)[None, :],
                               np.asarray(ctx.n, dtype=np.float64)[None, :], Ls)[0]
        if side == 0:
            raise UpdateError("light edge side unknown")
        return Ls[0], side
    ln, occ = _edge_line(ctx, x, feat)
    return ln, -occ


def _three_lines_chain(lines, feats):
    """The boundary, near the lines' (near-)concurrency point, of the intersection of three
    visible half-planes ``s_i l_i > 0`` (``lines``: three ``(l, s)``): ``('loop', (f, g, h))``
    for a small triangle, ``('chain', feats)`` for an unbounded convex chain of 2 or 3 edges
    (in boundary order, region on the left), or ``('empty', ())``."""
    L = [np.asarray(l, dtype=np.float64) * s for l, s in lines]
    verts = {}
    for i in range(3):
        for j in range(i + 1, 3):
            k = 3 - i - j
            H = np.cross(L[i], L[j])
            if abs(H[2]) <= 1e-300:
                raise UpdateError("EEE: parallel generator lines")
            v = np.array([H[0] / H[2], H[1] / H[2], 1.0])
            if L[k] @ v > 0:
                verts[(i, j)] = v
    # boundary direction of line i with its visible side on the left
    t = [np.array([l[1], -l[0]]) for l in L]

    def before(i, j):  # at their common vertex the boundary turns left from i onto j
        return t[i][0] * t[j][1] - t[i][1] * t[j][0] > 0

    if len(verts) == 3:
        i, j, k = 0, 1, 2
        if not before(i, j):
            i, j = j, i
        return "loop", (feats[i], feats[j], feats[k])
    if len(verts) == 2:
        (a, b), (c, d) = verts
        mid = ({a, b} & {c, d}).pop()
        ends = sorted(({a, b} | {c, d}) - {mid})
        first = ends[0] if before(ends[0], mid) else ends[1]
        last = ends[1] if first == ends[0] else ends[0]
        return "chain", (feats[first], feats[mid], feats[last])
    if len(verts) == 1:
        (a, b), = verts
        return "chain", ((feats[a], feats[b]) if before(a, b) else (feats[b], feats[a]))
    return "empty", ()


def _towards_b(ctx: _Ctx):
    """Unit vector in the receiver's plane across the shared edge of ``ctx``, towards cell b."""
    side = np.cross(ctx.n, ctx.edge_dir)
    side /= np.linalg.norm(side)
    return -side if (ctx.xb - ctx.xs) @ side < 0 else side


def _beside(ctx: _Ctx):
    """Unit vector across the shared edge of ``ctx`` towards cell b, and the largest probe
    distance for :func:`update_eee` (twice the coplanarity tolerance, the bound on the
    polyline's deviation from the exact conic, and a quarter of the way to either centroid)."""
    from .surfaces.d1 import coplanarity_tolerance

    side = _towards_b(ctx)
    d = min(2.0 * coplanarity_tolerance(ctx.geo.scene), 0.25 * float(np.linalg.norm(ctx.xa - ctx.xs)),
            0.25 * float(np.linalg.norm(ctx.xb - ctx.xs)))
    return side, d


def update_eee(cycles, ctx: _Ctx, gens):
    """EEE: the apparent crossing of two generator edges passes over a third (light edges
    or occluder edges, pairwise disjoint; ``core/surfaces/eee.py``). Locally the visible
    region is the intersection of the three edges' visible half-planes (each edge is a
    silhouette through the concurrency point and nothing else is there): a convex region
    whose boundary near the point is a chain ``(a, c)`` (a wedge), ``(a, b, c)`` (its
    corner cut by ``b``), a small triangle, or nothing. The configuration is found on
    either side of the shared edge, at the smallest probe distance (growing by 4 from
    1e-9 of the scene up to :func:`_beside`'s bound) where the two differ: just across the
    exact conic, which the polyline approximates, and the one chain replaced by the other -- the same port
    reconnection as the EV/VE updates. A chain the cycles do not contain is an event
    hidden by other occluders (checked): nothing changes."""
    geo = ctx.geo
    feats = []
    for gtag in gens:
        if gtag[0] == "light-edge":
            feats.append(Feature("light", -1, -1, int(gtag[1])))
        elif gtag[0] == "edge":
            feats.append(geo.edge_name(int(gtag[1]), int(gtag[2]), int(gtag[3])))
        else:
            raise UpdateError(f"EEE generator {gtag!r}")
    if len(feats) != 3 or len(set(feats)) != 3:
        raise UpdateError("EEE needs three distinct generators")
    side, dmax = _beside(ctx)
    d = min(1e-9 * geo.scene.scale, dmax)
    while True:
        # the smallest probe distance at which the two sides differ: just beyond the exact
        # conic (within the polyline's deviation of the edge), short of the configuration's
        # other changes (near a contact vertex the apparent lines turn fast)
        xa, xb = ctx.xs - d * side, ctx.xs + d * side
        ka, ca = _three_lines_chain([_line_visible(ctx, xa, f) for f in feats], feats)
        kb, cb = _three_lines_chain([_line_visible(ctx, xb, f) for f in feats], feats)
        if (ka, ca) != (kb, cb) or d >= dmax:
            break
        d = min(4.0 * d, dmax)
    if (ka, ca) == (kb, cb):
        return list(cycles)  # no change of the local configuration here
    if (ka == "chain") != (kb == "chain") or (ka == "chain" and (ca[0], ca[-1]) != (cb[0], cb[-1])):
        raise UpdateError(f"EEE: {ka} {ca} -> {kb} {cb}")
    l0, _ = _line_visible(ctx, ctx.xs, feats[0])
    l1, _ = _line_visible(ctx, ctx.xs, feats[1])
    H = np.cross(l0, l1)
    P2 = H[:2] / H[2] if abs(H[2]) > 1e-300 else np.zeros(2)

    def model(kind, chain):
        if kind == "loop":
            return {}, [chain]
        if kind == "chain":
            return {(chain[0], "in"): (chain, (chain[-1], "out"))}, []
        return {}, []

    try:
        return d1u.apply_chains(cycles, model(ka, ca), model(kb, cb), ctx.locator(cycles, P2))
    except UpdateError:
        if _hidden(cycles, ctx, P2):
            return list(cycles)
        raise


def _update_corner(cycles, ctx: _Ctx, feat: Feature, Pt, out_dir, out_feat, back_dir, back_feat, meets=None,
                   beyond=False):
    """An occluder edge ``feat`` crosses a corner of the (clipped) light at ``Pt``: its
    outgoing boundary ray ``out_dir`` (feature ``out_feat``) and the reversed incoming one
    ``back_dir`` (``back_feat``); the corner's interior runs CCW from the first to the
    second. The local region is the corner minus the occluder side of the edge."""
    ln, occ = _edge_line(ctx, ctx.xs, feat)
    g = ln[:2] * occ  # gradient pointing into the occluder side
    t = np.array([g[1], -g[0]])  # occluder (positive side) on the left
    th = math.atan2(t[1], t[0])
    arcs = [(math.atan2(out_dir[1], out_dir[0]) - th, math.atan2(back_dir[1], back_dir[0]) - th,
             out_feat, back_feat)]
    lnB, occB = _edge_line(ctx, ctx.xb, feat)
    sB = 1.0 if occB * (lnB[0] * Pt[0] + lnB[1] * Pt[1] + lnB[2]) > 0 else -1.0
    old, new = _two_models(arcs, feat, sB, "VE", meets)
    return _to_side(cycles, old, new, ctx.locator(cycles, Pt), beyond)


def update_ve(cycles, ctx: _Ctx, j: int, m: int, a: int, b: int, meets=None):
    """VE: occluder edge ``ab`` of mesh ``m`` crosses light vertex ``j``."""
    geo = ctx.geo
    k = geo.k
    Lj = geo.L2[j]
    M = geo.scene.meshes[m].vertices
    return _update_corner(cycles, ctx, geo.edge_name(m, a, b), Lj,
                          geo.L2[(j + 1) % k] - Lj, Feature("light", -1, -1, j),
                          geo.L2[(j - 1) % k] - Lj, Feature("light", -1, -1, (j - 1) % k), meets,
                          _beyond(ctx, geo.scene.light.vertices[j], M[a], M[b]))


def update_hve(cycles, ctx: _Ctx, i: int, m: int, a: int, b: int):
    """HVE: occluder edge ``ab`` of mesh ``m`` crosses the horizon vertex on light edge
    ``i`` (where the receiver's tangent plane cuts the light's boundary; the plane is the
    same on both sides of a curve inside one receiving face). A VE update whose corner is
    bounded by light edge ``i`` and the horizon."""
    geo = ctx.geo
    k = geo.k
    A, B = geo.L2[i], geo.L2[(i + 1) % k]
    hz = ctx.table.lines(np.array([ctx.table.index[HORIZON]]), ctx.xs[None, :], ctx.n[None, :])[0]
    li = np.cross([A[0], A[1], 1.0], [B[0], B[1], 1.0])
    Hh = np.cross(li, hz)
    if abs(Hh[2]) <= 1e-300:
        raise UpdateError("horizon parallel to the light edge")
    Pt = Hh[:2] / Hh[2]
    te = B - A
    dh = np.array([hz[1], -hz[0]])  # along the horizon, visible (above) side on the left
    above_b = hz[0] * B[0] + hz[1] * B[1] + hz[2] > 0
    feat = geo.edge_name(m, a, b)
    Li = Feature("light", -1, -1, i)
    if above_b:  # ... horizon -> H -> light edge i
        return _update_corner(cycles, ctx, feat, Pt, te, Li, -dh, HORIZON)
    return _update_corner(cycles, ctx, feat, Pt, dh, HORIZON, -te, Li)


def _in_light(geo, P2, eps):
    L2 = geo.L2
    k = len(L2)
    for i in range(k):
        a, b = L2[i], L2[(i + 1) % k]
        e = b - a
        if e[0] * (P2[1] - a[1]) - e[1] * (P2[0] - a[0]) < -eps * math.hypot(e[0], e[1]):
            return False
    return True


def _wall_at(geo, ctx, m, v, fab, th):
    """The other boundary ray at occluder vertex ``v`` of the cone arc bounded by edge
    ``fab``: ``(feature, sign of its sine relative to direction th)``."""
    arcs = _cone_at_vertex(geo, m, v, ctx.xs, th, ctx.tol)
    for a0, a1, f0, f1 in arcs:
        if f0 == fab:
            return f1, math.copysign(1.0, math.sin(a1))
        if f1 == fab:
            return f0, math.copysign(1.0, math.sin(a0))
    raise UpdateError("D1 edge is not a silhouette at its vertex")


def _sliver_obstacles(ctx: _Ctx, C2, dl, lo, hi, skip_feats, skip_pts):
    """Other occluder parts whose projection at x* crosses the common line of a §4.2 D1
    surface within the parameter range ``(lo, hi)``: ``[(t_in, t_out, f_in, f_out)]``
    (they hide the strip between their two crossings, across the whole sliver). Parts
    bounded by the D1 generators themselves (``skip_feats``) or holding their vertices
    (``skip_pts``) are modelled by the sliver's own walls."""
    t = ctx.table
    parts = t.parts
    if parts.size == 0:
        return []
    geo = ctx.geo
    x = ctx.xs
    hx = geo.h(x)
    Vt = parts.verts
    W = Vt.shape[1]
    cnt = parts.count
    hV = (Vt - t.o) @ t.nL
    ok = np.all(hV < hx - t.tol, axis=1)
    if not np.any(ok):
        return []
    idx = np.nonzero(ok)[0]
    Vt, cnt, hV = Vt[idx], cnt[idx], hV[idx]
    lam = hx / (hx - hV)
    Y = x + (Vt - x) * lam[..., None] - t.o
    Y2 = np.stack([Y @ t.u, Y @ t.v], axis=-1)
    ll = float(dl @ dl)
    sd = dl[0] * (Y2[..., 1] - C2[1]) - dl[1] * (Y2[..., 0] - C2[0])
    j = np.arange(W)[None, :]
    nx = (j + 1) % cnt[:, None]
    sn = np.take_along_axis(sd, nx, axis=1)
    cross = (sd * sn < 0) & (j < cnt[:, None])
    out = []
    skip_pts = [np.asarray(q) for q in skip_pts]
    for r in np.nonzero(cross.sum(axis=1) == 2)[0]:
        p = int(idx[r])
        tags = [Feature("occluder", int(parts.feat_mesh[g]), int(parts.feat_face[g]), int(parts.feat_edge[g]))
                for g in parts.tags[p, :cnt[r]]]
        if any(f in skip_feats for f in tags):
            continue
        if any(np.any(np.all(parts.verts[p, :cnt[r]] == q, axis=1)) for q in skip_pts):
            continue
        ends = []
        for jj in np.nonzero(cross[r])[0]:
            a, b = Y2[r, jj], Y2[r, nx[r, jj]]
            w = sd[r, jj] / (sd[r, jj] - sn[r, jj])
            pt = a + (b - a) * w
            ends.append((float((pt - C2) @ dl) / ll, tags[jj]))
        ends.sort(key=lambda e: e[0])
        (t1, f1), (t2, f2) = ends
        if t2 <= lo or t1 >= hi:
            continue
        out.append((t1, t2, f1, f2))
    # the union of the strips (faces of one object share their crossing edges)
    out.sort(key=lambda e: e[0])
    merged = []
    span = max(hi - lo, 1e-300)
    for t1, t2, f1, f2 in out:
        if merged and t1 <= merged[-1][1] + 1e-12 * span:
            if t2 > merged[-1][1]:
                merged[-1] = (merged[-1][0], t2, merged[-1][2], f2)
        else:
            merged.append((t1, t2, f1, f2))
    return merged


def _two_edge_probes(ctx: _Ctx, pts):
    """Points on either side of the shared edge at which a §4.2 D1 surface of edges ``ab``
    and ``cd`` (``pts`` = 3D ``a, b, c, d``; ``c, d`` a light edge's vertices or an occluder
    edge's) shows the configuration of that side: beyond the four D2 planes ``acd``,
    ``bcd``, ``cab``, ``dab`` of Lemma 1's jitter, whose signs fix it. The mesh has one D1
    curve for generators within the coplanarity tolerance of one plane, so those planes
    need not pass through x* (their traces lie within about that tolerance of the curve):
    a point just next to x* may still be on the far side of some of them. Only the four
    points' projections are evaluated there (no cell membership), so the probes may lie
    beyond the cells' faces."""
    side = _towards_b(ctx)
    xs = ctx.xs
    ts = [0.0]
    A, B, C, D = (np.asarray(p, dtype=np.float64) for p in pts)
    for P, Q, R in ((A, C, D), (B, C, D), (C, A, B), (D, A, B)):
        nn = np.cross(Q - P, R - P)
        den = float(nn @ side)
        if abs(den) > 1e-9 * float(np.linalg.norm(nn)):
            ts.append(-float(nn @ (xs - P)) / den)
    base = 1e-7 * ctx.geo.scene.scale
    return xs - max(-2.0 * min(ts), base) * side, xs + max(2.0 * max(ts), base) * side


def update_two_edges(cycles, ctx: _Ctx, gens):
    """§4.2, Lemma 1: a D1 surface of two separate coplanar edges ``ab`` and ``cd`` (an
    occluder edge and a light edge, or two occluder edges), in constant time.

    At x* the projections of ``ab`` and ``cd`` lie on one line; next to it, on either side,
    the projected ``ab`` line leaves ``cd``'s by an infinitesimal angle, so the change is
    confined to a sliver along the common line. Scaling the distances across the line
    (the limit of §4.2's jittered EV surfaces, whose four crossings in a realizable order
    compose to this), the sliver is an exact small arrangement: the line of ``cd`` (with
    the light, or ``cd``'s occluder, on its side), ``ab``'s line through the offsets of
    ``a`` and ``b`` measured on each side (:func:`_two_edge_probes`: beyond the four
    jittered D2 planes, which for edges coplanar only within the tolerance need not pass
    through x*; exactly coplanar, one side's offsets are the other's negated), and, as
    walls across the sliver, the boundary rays at ``a``, ``b`` (their silhouette
    neighbours) and at ``c``, ``d`` (the adjacent light edges or silhouette neighbours).
    Its boundary chains on the two sides (:func:`core.d1_update.sliver_chains`) are
    exchanged by the port reconnection."""
    geo = ctx.geo
    eds = [g for g in gens if g[0] == "edge"]
    les = [g for g in gens if g[0] == "light-edge"]
    if len(eds) + len(les) != 2 or len(gens) != 2 or len(eds) == 0:
        raise UpdateError(f"D1 of generators {tuple(g[0] for g in gens)}: no two-edge update")
    xs = ctx.xs
    _, m1, a, b = eds[0]
    M1 = geo.scene.meshes[m1].vertices
    A3, B3 = M1[a], M1[b]
    fab = geo.edge_name(m1, a, b)
    k = geo.k
    if les:
        i = les[0][1]
        C2, D2 = geo.L2[i], geo.L2[(i + 1) % k]
        C3, D3 = geo.scene.light.vertices[i], geo.scene.light.vertices[(i + 1) % k]
    else:
        _, m2, c, d = eds[1]
        M2 = geo.scene.meshes[m2].vertices
        C3, D3 = M2[c], M2[d]
        C2, D2 = geo.proj(xs, C3), geo.proj(xs, D3)
        fcd = geo.edge_name(m2, c, d)
    dl = D2 - C2
    ll = float(dl @ dl)
    if ll == 0.0:
        raise UpdateError("edge projects to a point")
    tdir = dl / math.sqrt(ll)
    nleft = np.array([-tdir[1], tdir[0]])
    th = math.atan2(tdir[1], tdir[0])
    ta = float((geo.proj(xs, A3) - C2) @ dl) / ll
    tb = float((geo.proj(xs, B3) - C2) @ dl) / ll

    def offsets(xq):
        """a's and b's offsets from cd's line seen from xq (common scale dropped)."""
        if les:
            Cq, Dq = C2, D2
        else:
            Cq, Dq = geo.proj(xq, C3), geo.proj(xq, D3)
        dq = Dq - Cq
        lq = float(np.hypot(dq[0], dq[1]))

        def off(P):
            w = P - Cq
            return float(dq[0] * w[1] - dq[1] * w[0]) / lq

        ya, yb = off(geo.proj(xq, A3)), off(geo.proj(xq, B3))
        sc = max(abs(ya), abs(yb))
        if sc == 0.0:
            raise UpdateError("edge does not leave the D1 line")
        return ya / sc, yb / sc

    xqa, xqb = _two_edge_probes(ctx, (A3, B3, C3, D3))
    ln, occ = _edge_line(ctx, xs, fab)
    sig_o = 1.0 if float((ln[:2] * occ) @ nleft) > 0 else -1.0
    ra, tau_a = _wall_at(geo, ctx, m1, a, fab, th)
    rb, tau_b = _wall_at(geo, ctx, m1, b, fab, th)
    if tau_a != sig_o or tau_b != sig_o:
        raise UpdateError("reflex silhouette at a D1 edge's vertex")
    Y = 1e6
    lo_ab, hi_ab = min(ta, tb), max(ta, tb)
    walls = []
    if les:
        walls = [((0.0, 0.0), (1.0, 0.0), Feature("light", -1, -1, i)),
                 ((0.0, 0.0), (0.0, Y), Feature("light", -1, -1, (i - 1) % k)),
                 ((1.0, 0.0), (1.0, Y), Feature("light", -1, -1, (i + 1) % k))]

        def lit(p):
            return 0.0 < p[0] < 1.0 and p[1] > 0.0
        sig_c = 0.0
    else:
        lnc, occc = _edge_line(ctx, xs, fcd)
        sig_c = 1.0 if float((lnc[:2] * occc) @ nleft) > 0 else -1.0
        rc, tau_c = _wall_at(geo, ctx, m2, c, fcd, th)
        rd, tau_d = _wall_at(geo, ctx, m2, d, fcd, th)
        if tau_c != sig_c or tau_d != sig_c:
            raise UpdateError("reflex silhouette at a D1 edge's vertex")
        walls = [((0.0, 0.0), (1.0, 0.0), fcd), ((0.0, 0.0), (0.0, sig_c * Y), rc),
                 ((1.0, 0.0), (1.0, sig_c * Y), rd)]

        def lit(p):
            return not (0.0 < p[0] < 1.0 and sig_c * p[1] > 0.0)

    skip = {fab, ra, rb} | ({fcd, rc, rd} if not les else set())
    pts3 = [A3, B3] + ([] if les else [C3, D3])
    obst = _sliver_obstacles(ctx, C2, dl, min(lo_ab, 0.0), max(hi_ab, 1.0), skip, pts3)
    owalls = []
    for t1, t2, f1, f2 in obst:
        owalls += [((t1, -Y), (t1, Y), f1), ((t2, -Y), (t2, Y), f2)]

    def model(xq):
        ua, ub = offsets(xq)
        segs = walls + owalls + [((ta, ua), (tb, ub), fab), ((ta, ua), (ta, ua + sig_o * Y), ra),
                                 ((tb, ub), (tb, ub + sig_o * Y), rb)]

        def yab(t):
            return ua + (t - ta) * (ub - ua) / (tb - ta)

        def vis(p):
            if not lit(p):
                return False
            if any(t1 < p[0] < t2 for t1, t2, _, _ in obst):
                return False
            return not (lo_ab < p[0] < hi_ab and sig_o * (p[1] - yab(p[0])) > 0.0)

        return d1u.sliver_chains(segs, vis, lambda p: abs(p[1]) >= 0.999 * Y)

    old, new = model(xqa), model(xqb)
    lo, hi = max(lo_ab, 0.0), min(hi_ab, 1.0)
    P2 = C2 + dl * (0.5 * (lo + hi))
    return d1u.apply_chains(cycles, old, new, ctx.locator(cycles, P2))


# ---------------------------------------------------------------------------- the mesh graph
def _positions(mesh, sub):
    pos = np.asarray(sub.vertex_position, dtype=np.float64).copy()
    o = np.asarray(sub.vertex_origin)
    m = o >= 0
    pos[m] = mesh.vertices[o[m]]
    return pos


def _on_segment(p, q, a, b, tol):
    d = b - a
    L2 = float(d @ d)
    if L2 == 0:
        return False
    for x in (p, q):
        t = float((x - a) @ d) / L2
        if t < -tol / math.sqrt(L2) or t > 1 + tol / math.sqrt(L2):
            return False
        if np.linalg.norm(x - (a + t * d)) > tol:
            return False
    return True


class _Graph:
    def __init__(self, scene, mid, sub, curves, tol):
        mesh = scene.meshes[mid]
        self.mesh = mesh
        self.mid = mid
        self.pos = _positions(mesh, sub)
        off = np.asarray(sub.face_offsets)
        idx = np.asarray(sub.face_indices)
        self.off, self.idx = off, idx
        F = len(off) - 1
        self.cell = np.asarray(sub.face_cell) if sub.face_cell is not None else np.arange(F)
        self.origin = np.asarray(sub.face_origin)
        cen = np.add.reduceat(self.pos[idx], off[:-1], axis=0) / np.diff(off)[:, None]
        self.centroid = cen
        self.cells = {}
        for f in range(F):
            self.cells.setdefault(int(self.cell[f]), []).append(f)
        edges = {}
        for f in range(F):
            n = off[f + 1] - off[f]
            for j in range(n):
                a, b = int(idx[off[f] + j]), int(idx[off[f] + (j + 1) % n])
                edges.setdefault((min(a, b), max(a, b)), []).append(f)
        self.adj = {}  # cell -> list of (other cell, face here, face there, edge key)
        for key, fs in edges.items():
            for x in range(len(fs)):
                for y in range(len(fs)):
                    fa, fb = fs[x], fs[y]
                    ca, cb = int(self.cell[fa]), int(self.cell[fb])
                    if ca != cb:
                        self.adj.setdefault(ca, []).append((cb, fa, fb, key))
        self.by_face = {}
        for c in curves:
            self.by_face.setdefault(c.receiver[1], []).append(c)
        self.tol = tol
        self.fn = mesh.face_normals()

    def _face_segments(self, f):
        """(A, B, curves) of every curve segment on original face f, as arrays."""
        cache = self.__dict__.setdefault("_segs", {})
        if f not in cache:
            A, B, own = [], [], []
            cs = self.by_face.get(f, [])
            for ci, c in enumerate(cs):
                sg = c.segments()
                A.append(sg[:, 0])
                B.append(sg[:, 1])
                own.append(np.full(len(sg), ci))
            if cs:
                A, B, own = np.concatenate(A), np.concatenate(B), np.concatenate(own)
                D = B - A
                L2 = np.einsum("ij,ij->i", D, D)
                cache[f] = (A, D, np.where(L2 > 0, L2, np.inf), own, cs)
            else:
                cache[f] = None
        return cache[f]

    def curves_on(self, key, faces):
        """Curves of the faces' original faces with the edge ``key`` on one of their
        segments (both ends within the snap tolerance), vectorised per face."""
        memo = self.__dict__.setdefault("_on", {})
        mk = (key, frozenset(int(self.origin[ff]) for ff in faces))
        if mk in memo:
            return list(memo[mk])
        p, q = self.pos[key[0]], self.pos[key[1]]
        out = []
        seen = set()
        # a short edge near a crossing has both ends within the snap tolerance of every
        # curve through the crossing: the ends must lie within a quarter of the edge's
        # length of a segment too (a curve meeting the edge at an angle is that far off),
        # but never need to be closer than a fifth of the tolerance (the arrangement's)
        ell = float(np.linalg.norm(q - p))
        perp = min(self.tol, max(0.2 * self.tol, 0.25 * ell))
        tol2 = perp * perp
        for f in {int(self.origin[ff]) for ff in faces}:
            data = self._face_segments(f)
            if data is None:
                continue
            A, D, L2, own, cs = data
            ok = np.ones(len(A), dtype=bool)
            sl = self.tol / np.sqrt(L2)
            for x in (p, q):
                W = x - A
                t = np.einsum("ij,ij->i", W, D) / L2
                ok &= (t >= -sl) & (t <= 1 + sl)
                R = W - t[:, None] * D
                ok &= np.einsum("ij,ij->i", R, R) <= tol2
            for ci in np.unique(own[ok]):
                c = cs[int(ci)]
                if id(c) not in seen:
                    seen.add(id(c))
                    out.append(c)
        memo[mk] = tuple(out)
        return out


# ---------------------------------------------------------------------------- propagation
def propagate(scene: Scene, mesh_result, *, method: str = "symbolic", evaluator: Evaluator | None = None,
              verify: str = "check", receivers=None, table: FeatureTable | None = None) -> Propagation:
    """Every cell's backprojection by propagation (module docstring).

    ``verify``: ``'check'`` (cheap consistency check of every update, default);
    ``'full'`` (also compare every cell with the evaluator, in one batched call after the
    propagation: catches cells the mesh does not separate, e.g. a missing curve);
    ``'strict'`` (compare every update with the evaluator as it is made, so every update
    starts from a correct backprojection: the diagnostic mode of the tests); ``'none'``.
    ``receivers``: the mesh ids to do (default all); ``table``: the scene's
    :class:`FeatureTable` from an earlier call with the same evaluator (reused).
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose from {METHODS}")
    if verify not in ("none", "check", "full", "strict"):
        raise ValueError(f"verify must be 'none', 'check', 'full' or 'strict', not {verify!r}")
    if not isinstance(scene, Scene):
        raise SceneError("propagate needs a core.scene.Scene")
    t_all = time.perf_counter()
    ev = evaluator if evaluator is not None else Evaluator(scene)
    tol_plane = ev.tol
    if table is None:
        table = FeatureTable(scene, tol_plane)
    geo = _Geo(scene, table)
    snap = 1e-6 * scene.scale
    out = Propagation(method, {}, table, ev)
    for mid, sub in mesh_result.subdivisions.items():
        if receivers is not None and mid not in receivers:
            continue
        t0 = time.perf_counter()
        g = _Graph(scene, mid, sub, mesh_result.curves.for_mesh(mid), snap)
        rp = _propagate_receiver(scene, mid, g, table, geo, ev, method, verify, out.log)
        rp.stats["seconds"] = time.perf_counter() - t0
        out.receivers[mid] = rp
    out.seconds = time.perf_counter() - t_all
    return out


def _brute(ev, x, n):
    r = ev.evaluate(np.asarray(x)[None, :], np.asarray(n)[None, :], backprojection=True)
    return r.backprojections[0].topology()


def _propagate_receiver(scene, mid, g: _Graph, table, geo, ev, method, verify, logbook):
    st = {"cells": len(g.cells), "seeds": 0, "reseeds": 0, "fallbacks": 0, "updates": {},
          "rejected": {}}
    cells: dict = {}
    normals: dict = {}
    eps = 1e-9 * scene.scale
    for c, fs in g.cells.items():
        normals[c] = g.fn[int(g.origin[fs[0]])]

    def bump(d, k):
        d[k] = d.get(k, 0) + 1

    def rep_point(c):
        fs = g.cells[c]
        return g.centroid[fs[0]]

    pending: dict = {}  # cell -> (point, why): brute-force seeds, evaluated in batches
    came_from: dict = {}

    def flush():
        ids = list(pending)
        pts = np.array([pending[c][0] for c in ids])
        nrm = np.array([normals[c] for c in ids])
        r = ev.evaluate(pts, nrm, backprojection=True)
        for c, bp in zip(ids, r.backprojections):
            cells[c] = CellBackprojection(bp.topology(), table, source=pending[c][1])
        pending.clear()
        return ids

    # one seed per connected component of the cell graph, all in one evaluator call
    comp_seen = set()
    for start in sorted(g.cells):
        if start in comp_seen:
            continue
        comp_seen.add(start)
        stack = [start]
        while stack:
            a = stack.pop()
            for b, *_ in g.adj.get(a, []):
                if b not in comp_seen:
                    comp_seen.add(b)
                    stack.append(b)
        pending[start] = (rep_point(start), "seed")
        st["seeds"] += 1
    queue = deque(flush() if pending else [])
    while queue:
        while queue:
            a = queue.popleft()
            for b, fa, fb, key in g.adj.get(a, []):
                if b in cells or b in pending:
                    continue
                xb = g.centroid[fb]
                nb = normals[b]
                try:
                    res, kind = _update(scene, g, table, geo, cells[a].cycles, a, b, fa, fb, key, method, eps)
                except (UpdateError, ZeroDivisionError, FloatingPointError) as e:
                    res, kind = None, f"error: {e}"
                if res == "reseed":
                    pending[b] = (xb, "reseed")
                    st["reseeds"] += 1
                    bump(st["updates"], kind)
                    continue
                ok = res is not None and (verify == "none" or consistent(res, table, xb, nb, eps))
                if ok and verify == "strict":
                    ok = canonical(res) == _brute(ev, xb, nb)
                if ok:
                    cells[b] = CellBackprojection(res, table)
                    came_from[b] = (a, kind, (fa, fb, key))
                    bump(st["updates"], kind)
                    queue.append(b)
                else:
                    st["fallbacks"] += 1
                    bump(st["rejected"], kind.split(":")[0])
                    # the update from a failed: a itself may not be one region (an EEE
                    # event inside it); its corners are shaded by brute force too
                    if cells[a].source == "propagated":
                        cells[a].source = "suspect"
                    logbook.append((mid, a, b, kind, (fa, fb, key)))
                    log.info("propagation fallback on mesh %d cell %d -> %d (%s)", mid, a, b, kind)
                    pending[b] = (xb, "fallback")
        if pending:
            queue.extend(flush())
    if verify == "full" and cells:
        ids = sorted(cells)
        pts = np.array([rep_point(c) for c in ids])
        nrm = np.array([normals[c] for c in ids])
        r = ev.evaluate(pts, nrm, backprojection=True)
        for c, bp in zip(ids, r.backprojections):
            topo = bp.topology()
            if cells[c].topology() != topo:
                st["fallbacks"] += 1
                bump(st["rejected"], "verify")
                logbook.append((mid, -1, c, "verify: differs from brute force", None))
                log.info("propagation fallback on mesh %d cell %d (differs from brute force)", mid, c)
                cells[c] = CellBackprojection(topo, table, source="fallback")
    # vertices where the evaluator's convention differs from the cell's limit: contact (D0)
    # curves, where irradiance itself jumps, and D1 curves: at a face-plane trace the
    # evaluator ignores a face whose plane passes within its tolerance of x, and a vertex
    # the arrangement snapped within its tolerance of any D1 curve may lie just across it,
    # where the first derivative jumps: a difference of the order of that distance, above
    # the 1e-10 agreement (a D2 curve's is of its square)
    d0 = set()
    segs = [sg for c in g.by_face.values() for cv in c
            if cv.kind in (CurveKind.D0, CurveKind.D1)
            for sg in cv.segments()]
    if segs:
        A = np.array([sg[0] for sg in segs])
        d0.update(np.flatnonzero(_near_segments(g.pos, A, np.array([sg[1] for sg in segs]) - A, g.tol)).tolist())
    # and vertices touched by another face (a point contact, an inner corner of the mesh):
    # the evaluator ignores a face whose plane passes within its tolerance of x, while
    # the cells around x are shadowed by it
    d0.update(_touched_vertices(scene, mid, g, ev.tol, geo))
    return ReceiverPropagation(mid, cells, normals, st, frozenset(d0), came_from, _eee_vertices(scene, g))


def _occluder_tree(scene, geo):
    """A BVH of every occluder face, with per face (in the BVH's order) its ``(mesh,
    face)``, unit normal, centroid, and its corners (``offsets`` into ``points``); built
    once per scene."""
    got = geo.__dict__.get("_occluder_tree")
    if got is None:
        from ._mathutils import bvhtree

        verts, polys, owner, N, C, pts, sizes = [], [], [], [], [], [], []
        for m, mesh in scene.occluders():
            base = len(verts)
            verts.extend(mesh.vertices.tolist())
            off, idx = mesh.face_offsets.tolist(), (mesh.face_indices + base).tolist()
            polys.extend(idx[off[f]:off[f + 1]] for f in range(mesh.face_count))
            owner.extend((m, f) for f in range(mesh.face_count))
            N.append(mesh.face_normals())
            P = mesh.vertices[mesh.face_indices]
            C.append(np.add.reduceat(P, mesh.face_offsets[:-1], axis=0) / np.diff(mesh.face_offsets)[:, None])
            pts.append(P)
            sizes.append(np.diff(mesh.face_offsets))
        if polys:
            sizes = np.concatenate(sizes)
            got = dict(tree=bvhtree.BVHTree.FromPolygons(verts, polys),
                       mesh=np.array([o[0] for o in owner]), face=np.array([o[1] for o in owner]),
                       N=np.concatenate(N), C=np.concatenate(C), points=np.concatenate(pts),
                       offsets=np.r_[0, np.cumsum(sizes)], sizes=sizes)
        else:
            got = dict(tree=None)
        geo._occluder_tree = got
    return got


def _touched_vertices(scene, mid, g, tol, geo) -> list:
    """Output vertices where the evaluator's value is not the limit of the cells around
    them: an occluder face reaches the vertex, its plane passes within ``tol`` of it (so
    the evaluator ignores it: "a face through x never shadows x"), and for one of the
    vertex's receiving faces it is neither that face, nor coplanar with it, nor wholly
    behind its plane (where it could not shadow that face's cells either). Examples: a box
    corner resting on another box's face, the lifted corner of a box whose inverted bottom
    face sees the light through the side faces at that corner, an inner corner of the
    mesh itself. A point, so no D0 curve marks it. The faces near each vertex come from a
    BVH (within 2 ``tol``); the tests run on all (vertex, face, own face) triples at once."""
    ot = _occluder_tree(scene, geo)
    tree = ot["tree"]
    if tree is None:
        return []
    from ._mathutils import Vector

    # (vertex, own face) pairs, sorted by vertex
    cf = np.repeat(np.arange(len(g.off) - 1), np.diff(g.off))
    vf = np.unique(np.stack([g.idx, g.origin[cf]], axis=1), axis=0)
    verts = np.unique(vf[:, 0])
    r = 2.0 * tol
    hv, hj = [], []
    for v, x in zip(verts.tolist(), g.pos[verts].tolist()):
        for _l, _n, j, _d in tree.find_nearest_range(Vector(x), r):
            hv.append(v)
            hj.append(j)
    if not hv:
        return []
    hv, hj = np.array(hv), np.array(hj)
    X = g.pos[hv]
    # its plane passes within tol of x
    keep = np.abs(np.einsum("ij,ij->i", X - ot["C"][hj], ot["N"][hj])) <= tol
    hv, hj, X = hv[keep], hj[keep], X[keep]
    if not len(hv):
        return []
    # expand by the vertex's own faces
    first = np.searchsorted(vf[:, 0], hv, side="left")
    cnt = np.searchsorted(vf[:, 0], hv, side="right") - first
    rep = np.repeat(np.arange(len(hv)), cnt)
    own = vf[np.repeat(first, cnt) + (np.arange(len(rep)) - np.repeat(np.cumsum(cnt) - cnt, cnt)), 1]
    tj, X = hj[rep], X[rep]
    nf = g.fn[own]
    ok = ~((ot["mesh"][tj] == mid) & (ot["face"][tj] == own))  # not that face itself
    ok &= np.abs(np.einsum("ij,ij->i", nf, ot["N"][tj])) < 1.0 - 1e-9  # nor coplanar with it
    # nor wholly behind its plane: max over the face's corners of (p - x) . n_f
    k = ot["sizes"][tj]
    tr = np.repeat(np.arange(len(tj)), k)
    pi = np.repeat(ot["offsets"][tj], k) + (np.arange(len(tr)) - np.repeat(np.cumsum(k) - k, k))
    reach = np.einsum("ij,ij->i", ot["points"][pi] - X[tr], nf[tr])
    ok &= np.maximum.reduceat(reach, np.cumsum(k) - k) > tol
    return sorted(set(hv[rep[ok]].tolist()))


def _eee_vertices(scene, g: _Graph) -> dict:
    """Output vertices within the snap tolerance of an EEE polyline -> the generator lines of
    those curves (``core.surfaces.eee_crossings``), for :func:`shade`'s side check."""
    from .surfaces.eee_crossings import generator_lines

    out: dict = {}
    for cs in g.by_face.values():
        for cv in cs:
            if cv.kind != CurveKind.EEE:
                continue
            lines = generator_lines(scene, cv.generators)
            if lines is None:
                continue
            sg = cv.segments()
            lo, hi = cv.points.min(axis=0) - g.tol, cv.points.max(axis=0) + g.tol
            near = np.flatnonzero(np.all((g.pos >= lo) & (g.pos <= hi), axis=1))
            if not len(near):
                continue
            on = _near_segments(g.pos[near], sg[:, 0], sg[:, 1] - sg[:, 0], g.tol)
            for v in near[on].tolist():
                out.setdefault(v, []).append(lines)
    return out


def _near_segments(pos, A, D, tol) -> np.ndarray:
    """(V,) True for the points ``pos`` within ``tol`` of one of the segments ``A + t D``
    (``t`` in [0, 1]), in blocks of at most ~200 000 point-segment pairs."""
    L2 = np.maximum(np.einsum("ij,ij->i", D, D), 1e-300)
    out = np.zeros(len(pos), dtype=bool)
    step = max(1, 200_000 // max(len(A), 1))
    for s0 in range(0, len(pos), step):
        W = pos[s0:s0 + step][:, None, :] - A[None, :, :]
        t = np.clip(np.einsum("vsj,sj->vs", W, D) / L2, 0.0, 1.0)
        R = W - t[..., None] * D[None, :, :]
        out[s0:s0 + step] = np.min(np.einsum("vsj,vsj->vs", R, R), axis=1) <= tol * tol
    return out


def _coplanar(g: _Graph, fa: int, fb: int, tol: float) -> bool:
    oa, ob = int(g.origin[fa]), int(g.origin[fb])
    if oa == ob:
        return True
    na, nb = g.fn[oa], g.fn[ob]
    if float(na @ nb) < 1 - 1e-12:
        return False
    pa = g.mesh.face_points(oa)
    pb = g.mesh.face_points(ob)
    return bool(np.max(np.abs((pb - pa[0]) @ na)) <= tol)


def _side_probe(xs, xb, tol):
    """A second place for an update to take cell b's side of its events when the centroid
    ``xb`` of face ``fb`` fails: a point of the face a short way across the shared edge
    from its midpoint ``xs`` (at most a quarter of the way to the centroid). A large face
    reaching round the end of the curve can put its centroid where the event's generators
    are seen otherwise (contact-shadow: beside a cube's vertical edge standing on the
    floor); near the edge, a curve moved off its plane by endpoint snapping can leave the
    point on the wrong side (so the centroid comes first)."""
    d = float(np.linalg.norm(xb - xs))
    if d == 0.0:
        return xb
    return xs + (xb - xs) * (min(0.25 * d, max(64.0 * tol, 1e-3 * d)) / d)


def _update(scene, g: _Graph, table, geo, cycles, a, b, fa, fb, key, method, eps):
    """The backprojection of cell b from cell a's across the edge ``key``; returns
    ``(cycles | 'reseed' | None, kind)``."""
    xs = 0.5 * (g.pos[key[0]] + g.pos[key[1]])
    xb = g.centroid[fb]
    n = g.fn[int(g.origin[fb])]
    na = g.fn[int(g.origin[fa])]
    tol = table.tol
    oa, ob = int(g.origin[fa]), int(g.origin[fb])
    curves = g.curves_on(key, [fa, fb])
    res = list(cycles)
    kinds = []
    if oa != ob:
        hidden = _curves_along_mesh_edge(scene, g, geo, key, oa, curves, tol)
        if hidden == "reseed":
            return "reseed", "aligned-mesh-edge"
        curves = curves + hidden
    if oa != ob and not _coplanar(g, fa, fb, tol):
        # receiver's own horizon / self-occlusion change (module docstring)
        lv = scene.light.vertices
        above = np.all((lv - xs) @ na > tol) and np.all((lv - xs) @ n > tol)
        pa, pb = g.mesh.face_points(oa), g.mesh.face_points(ob)
        fold = np.all((pb - xs) @ na <= tol) and np.all((pa - xs) @ n <= tol)
        if not (above and fold):
            return "reseed", "mesh-edge"
        kinds.append("mesh-edge")
    if any(c.kind == CurveKind.D0 for c in curves):
        return "reseed", "D0"
    if any(c.kind == CurveKind.D1 and not _d1_handled(c.generators) for c in curves):
        # several generators in one plane (a face with a coplanar light edge, three
        # edges, ...): no symbolic update; re-seeded by design (counted as reseeds)
        return "reseed", "D1-multi"
    if any(c.kind in (CurveKind.EV, CurveKind.VE) and c.generators[0][0] in _CUT_TAGS for c in curves):
        # an event of the light plane's cut of an occluder (surfaces/light_cut.py): no
        # symbolic update; re-seeded by design
        return "reseed", "light-cut"
    if any(c.kind == CurveKind.D1 and ("light-plane",) in c.generators for c in curves):
        # the light's own plane: behind it nothing is lit; coming out of it, re-seed
        if geo.h(xb) <= tol:
            return [], "light-plane"
        return "reseed", "light-plane"
    curves = _without_degenerate_eee(scene, geo, curves, tol)
    if not curves:
        return res, "+".join(kinds) or "mesh-edge"
    # several curves on one edge: try the orders until one is consistent; cell b's side of
    # the events is taken at fb's centroid, and where that fails just across the edge
    import itertools

    last_err = None
    perms = list(itertools.permutations(curves)) if len(curves) <= 3 else [tuple(curves)]
    for probe in (xb, _side_probe(xs, xb, tol)):
        ctx = _Ctx(geo, table, xs, probe, n, tol, eps)
        ctx.xa = g.centroid[fa]
        ctx.edge_dir = g.pos[key[1]] - g.pos[key[0]]
        for perm in perms:
            try:
                cur = res
                for c in perm:
                    cur = _apply_curve(cur, c, ctx, method)
                if len(perms) == 1 or consistent(cur, table, xb, n, eps):
                    return cur, "+".join(kinds + [_kind_name(c, method) for c in perm])
            except UpdateError as e:
                last_err = e
        if last_err is None:
            break
    if last_err is not None:
        raise last_err
    return cur, "+".join(kinds + [_kind_name(c, method) for c in perms[-1]])


def _curves_along_mesh_edge(scene, g, geo, key, face, curves, tol):
    """Critical surfaces containing an original edge of the receiver: their curves run
    along the edge and split no face, so the mesh does not list them. Face-plane D1
    surfaces (an occluder face's plane through the edge, cutting the light) are returned
    as curves; a light edge's plane through the edge holding an occluder vertex (EV /
    edge-light-edge D1 surfaces along it) returns ``'reseed'``. Cached per edge."""
    if "_along" not in g.__dict__:
        g._along = _along_edges(scene, g, geo, tol)
    res = g._along.get(key, ())
    if res == "reseed":
        return res
    have = {c.generators for c in curves}
    p, q = g.pos[key[0]], g.pos[key[1]]
    return [Curve(CurveKind.D1, np.array([p, q]), (g.mid, int(face)), gens) for gens in res if gens not in have]


def _along_edges(scene, g, geo, tol):
    """``key -> 'reseed' | (generators, ...)`` for every original edge of the receiver
    (edges between output faces of different original faces), all at once."""
    keys = sorted({key for lst in g.adj.values() for _, fa, fb, key in lst if g.origin[fa] != g.origin[fb]})
    out = {}
    if not keys:
        return out
    K = np.array(keys)
    P, Q = g.pos[K[:, 0]], g.pos[K[:, 1]]
    lv = scene.light.vertices
    V = geo.occluder_vertices()
    hv = (V - geo.o) @ geo.nL
    for i in range(len(lv)):
        c, d = lv[i], lv[(i + 1) % len(lv)]
        nn = np.cross(d - c, P - c)
        ln = np.linalg.norm(nn, axis=1)
        hit = np.nonzero((ln > 0) & (np.abs(np.einsum("ij,ij->i", nn, Q - c)) <= tol * ln))[0]
        for e in hit:
            front = (hv > tol) & (hv < geo.h(P[e]) - tol)
            if np.any((np.abs((V - c) @ nn[e]) <= tol * ln[e]) & front):
                out[keys[e]] = "reseed"
    N, D, ids = geo.occluder_planes()
    if len(ids):
        on = (np.abs(P @ N.T - D) <= tol) & (np.abs(Q @ N.T - D) <= tol)
        for e, j in zip(*np.nonzero(on)):
            if out.get(keys[e]) == "reseed":
                continue
            m, f = ids[j]
            out[keys[e]] = out.get(keys[e], ()) + ((("face", int(m), int(f)),),)
    return out


def _without_degenerate_eee(scene, geo, curves, tol):
    """Drop EEE curves lying on a D1 curve of the same edge whose plane holds two of the EEE's
    edges: lines meeting two coplanar edges lie in their plane (or pass their crossing), so
    that part of the "quadric" is the D1 surface itself, updated as such (§4)."""
    d1_planes = []
    for c in curves:
        if c.kind == CurveKind.D1:
            for gg in c.generators:
                if gg[0] == "face":
                    nrm = geo.face_normal(gg[1], gg[2])  # unit Newell normal, 0 if degenerate
                    if np.any(nrm):
                        d1_planes.append((nrm, scene.meshes[gg[1]].face_points(gg[2]).mean(axis=0)))
    if not d1_planes:
        return curves
    out = []
    for c in curves:
        if c.kind == CurveKind.EEE:
            ends = [scene.meshes[gg[1]].vertices[[gg[2], gg[3]]] for gg in c.generators if gg[0] == "edge"]
            if any(sum(bool(np.all(np.abs((E - o) @ nrm) <= tol)) for E in ends) >= 2 for nrm, o in d1_planes):
                continue
        out.append(c)
    return out


_CUT_TAGS = ("cut-edge", "cut-vertex", "cut-light")


def _d1_handled(gens) -> bool:
    kinds = sorted(g[0] for g in gens)
    return kinds in (["face"], ["edge", "light-edge"], ["edge", "edge"], ["light-plane"])


def _kind_name(c, method):
    if c.kind == CurveKind.D1:
        return "D1-" + d1u.d1_case(c.generators, method)
    return c.kind.name


def _hidden(cycles, ctx: _Ctx, P2) -> bool:
    """Is the light-plane point ``P2`` strictly outside the visible region of ``cycles`` at
    x* (winding number 0 and farther than a tolerance from every boundary edge)? A D2 event
    there is hidden by other occluders and changes nothing."""
    if not cycles:
        return True
    table = ctx.table
    fid, nxt, prv = cycle_arrays_of(cycles, table)
    S = len(fid)
    X = np.broadcast_to(ctx.xs, (S, 3))
    Nn = np.broadcast_to(ctx.n, (S, 3))
    V, _ = polygon_points(table, fid, nxt, X, Nn)
    if not np.all(np.isfinite(V)):
        return False
    A, B = V[prv], V
    d = B - A
    w = P2 - A
    L2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    t = np.clip(np.einsum("ij,ij->i", w, d) / L2, 0.0, 1.0)
    dist = np.min(np.linalg.norm(w - t[:, None] * d, axis=1))
    scale = float(np.max(np.abs(ctx.geo.L2)))
    if dist <= 1e-9 * scale:
        return False
    # winding number of P2 (outer boundaries CCW, holes CW)
    a0 = np.arctan2(A[:, 1] - P2[1], A[:, 0] - P2[0])
    a1 = np.arctan2(B[:, 1] - P2[1], B[:, 0] - P2[0])
    da = (a1 - a0 + np.pi) % (2 * np.pi) - np.pi
    return abs(float(np.sum(da))) < np.pi


def _covered(ctx: _Ctx, P2, skip_feats, skip_pts) -> bool:
    """Does an occluder part other than the event's own (parts bounded by ``skip_feats`` or
    holding a point of ``skip_pts``) cover the light-plane point ``P2`` strictly, seen from
    x*? Then a D2 event at ``P2`` changes nothing visible."""
    t = ctx.table
    parts = t.parts
    if parts.size == 0:
        return False
    geo = ctx.geo
    x = ctx.xs
    hx = geo.h(x)
    Vt = parts.verts
    W = Vt.shape[1]
    hV = (Vt - t.o) @ t.nL
    # between the light's plane and x* (parts lying in the light's plane do not occlude)
    ok = np.all(hV < hx - t.tol, axis=1) & np.any(hV > t.tol, axis=1)
    if not np.any(ok):
        return False
    idx = np.nonzero(ok)[0]
    Vt, cnt, hV = Vt[idx], parts.count[idx], hV[idx]
    Y = x + (Vt - x) * (hx / (hx - hV))[..., None] - t.o
    Y2 = np.stack([Y @ t.u, Y @ t.v], axis=-1)
    j = np.arange(W)[None, :]
    nx = (j + 1) % cnt[:, None]
    Yn = np.take_along_axis(Y2, nx[..., None], axis=1)
    E = Yn - Y2
    cr = E[..., 0] * (P2[1] - Y2[..., 1]) - E[..., 1] * (P2[0] - Y2[..., 0])
    ln = np.hypot(E[..., 0], E[..., 1])
    margin = 1e-9 * float(np.max(np.abs(geo.L2)))
    valid = j < cnt[:, None]
    pos = np.all(~valid | (cr > margin * ln), axis=1)
    neg = np.all(~valid | (cr < -margin * ln), axis=1)
    for r in np.nonzero(pos | neg)[0]:
        p = int(idx[r])
        tags = {Feature("occluder", int(parts.feat_mesh[g]), int(parts.feat_face[g]), int(parts.feat_edge[g]))
                for g in parts.tags[p, :cnt[r]]}
        if tags & skip_feats:
            continue
        if any(np.any(np.all(parts.verts[p, :cnt[r]] == q, axis=1)) for q in skip_pts):
            continue
        return True
    return False


def _apply_curve(cycles, c, ctx: _Ctx, method):
    """One curve's update. A D2 event whose point another occluder covers (seen from x*)
    changes nothing: the mesh keeps curves whose event is hidden, e.g. behind coplanar
    occluders; this is checked when the update cannot be applied or its result does not
    hold at x*."""
    gens = c.generators
    geo = ctx.geo
    P2, skip_f, skip_p = None, set(), []
    if c.kind in (CurveKind.EV, CurveKind.EEV, CurveKind.VE):
        for gg in gens:
            if gg[0] == "vertex":
                V = geo.scene.meshes[gg[1]].vertices[gg[2]]
                P2 = geo.proj(ctx.xs, V)
                skip_p.append(V)
            elif gg[0] == "edge":
                skip_f.add(geo.edge_name(gg[1], gg[2], gg[3]))
            elif gg[0] == "light-vertex" and c.kind == CurveKind.VE:
                P2 = geo.L2[gg[1]]
    try:
        out = _apply_curve_inner(cycles, c, ctx, method)
    except UpdateError:
        if P2 is not None and _covered(ctx, P2, skip_f, skip_p):
            return list(cycles)
        raise
    if P2 is not None and canonical(out) != canonical(cycles) and _covered(ctx, P2, skip_f, skip_p):
        return list(cycles)
    return out


def _apply_curve_inner(cycles, c, ctx: _Ctx, method):
    gens = c.generators
    if c.kind == CurveKind.EV:
        le = [gg for gg in gens if gg[0] == "light-edge"][0]
        vx = [gg for gg in gens if gg[0] == "vertex"][0]
        return update_ev(cycles, ctx, le[1], vx[1], vx[2])
    if c.kind == CurveKind.VE:
        lv = [gg for gg in gens if gg[0] == "light-vertex"][0]
        ed = [gg for gg in gens if gg[0] == "edge"][0]
        return update_ve(cycles, ctx, lv[1], ed[1], ed[2], ed[3])
    if _HVE is not None and c.kind == _HVE:
        hv = [gg for gg in gens if gg[0] == "horizon-vertex"][0]
        ed = [gg for gg in gens if gg[0] == "edge"][0]
        return update_hve(cycles, ctx, hv[3], ed[1], ed[2], ed[3])
    if c.kind == CurveKind.EEV:
        vx = [gg for gg in gens if gg[0] == "vertex"][0]
        ed = [gg for gg in gens if gg[0] == "edge"][0]
        return update_eev(cycles, ctx, vx[1], vx[2], ed[1], ed[2], ed[3])
    if c.kind == CurveKind.EEE:
        return update_eee(cycles, ctx, gens)
    if c.kind == CurveKind.D1:
        if not any(gg[0] == "face" for gg in gens):
            return update_two_edges(cycles, ctx, gens)
        return d1u.update_d1(cycles, ctx, gens, method)
    raise UpdateError(f"no update for curve kind {c.kind.name}")


# ---------------------------------------------------------------------------- shading
def _across_eee(eee_vertices: dict, sub, pos, X) -> np.ndarray:
    """(C,) True for corners at a vertex of an EEE polyline whose shading point is not
    strictly on its face's side of the exact conic (the sign of the EEE condition,
    ``core.surfaces.eee_crossings``, against the face's centroid). The vertex lies on the
    conic only up to the float32 rounding of the point shaded (and the polyline's chord
    elsewhere); across it, the cell's cycles are not the backprojection there. Near a
    contact vertex the apparent edges turn like 1/distance, so that difference reaches
    1e-8 of the peak (a second-order one elsewhere)."""
    from .surfaces.eee_crossings import condition_rows

    corners = np.asarray(sub.face_indices)
    off = np.asarray(sub.face_offsets)
    cf = sub.corner_face()
    out = np.zeros(len(corners), dtype=bool)
    hit = np.flatnonzero(np.isin(corners, np.fromiter(eee_vertices, dtype=np.int64)))
    if not len(hit):
        return out
    rows = [(k, ln) for k in hit.tolist() for ln in eee_vertices[int(corners[k])]]
    K = np.array([k for k, _ in rows])
    P = np.array([ln[0] for _, ln in rows])
    D = np.array([ln[1] for _, ln in rows])
    sizes = np.diff(off)
    cen = np.add.reduceat(pos[corners], off[:-1], axis=0) / sizes[:, None]
    f_x = condition_rows(P, D, X[K][:, None, :])[:, 0]
    f_c = condition_rows(P, D, cen[cf[K]][:, None, :])[:, 0]
    np.logical_or.at(out, K, f_x * f_c <= 0)
    return out


def _at_points(pos, pts, tol):
    """(V,) True for the rows of ``pos`` within ``tol`` of one of ``pts``: candidates from a
    mathutils kd-tree (single precision, so queried with a generous radius), then the exact
    float64 distance."""
    from ._mathutils import kdtree

    out = np.zeros(len(pos), dtype=bool)
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    if not len(pts) or not len(pos):
        return out
    tree = kdtree.KDTree(len(pos))
    for i, p in enumerate(pos):
        tree.insert(p, i)
    tree.balance()
    r = tol + 1e-6 * float(np.max(np.abs(pos))) + 1e-30
    for p in pts:
        for _co, i, _d in tree.find_range(p, r):
            if np.linalg.norm(pos[i] - p) <= tol:
                out[i] = True
    return out


def _from_neighbour_cells(F, valid, sub, cell, ucell, objs, X, Ncell, rp, table, scene):
    """Shade corners whose own cell's cycles do not hold at their shading point from another
    cell around the same vertex, in place (``F``, ``valid``). The shading point is the
    float32-rounded vertex (Blender's), up to 6e-8 from the exact one: where the vertex
    lies on curves, it is just across one of them, in a neighbouring cell, and the cycles
    check (:func:`core.backprojection3d.grouped_form_factors`) rejects the corner's own
    cell. The cells of the vertex's other corners (same normal; not fallback or suspect
    cells, which may not be one region) are tried in turn, and the first whose cycles pass
    the same check there gives the value; the rest stay invalid (brute force)."""
    fi = np.asarray(sub.face_indices)
    bad = np.flatnonzero(~valid)
    ci = np.searchsorted(ucell, np.asarray(cell, dtype=np.int64))  # corner -> index into objs
    by_vertex: dict = {}
    for k in np.flatnonzero(np.isin(fi, fi[bad])).tolist():
        by_vertex.setdefault(int(fi[k]), set()).add(int(ci[k]))
    cand = {}
    for i in bad.tolist():
        cand[i] = [g for g in sorted(by_vertex.get(int(fi[i]), ())) if g != ci[i] and objs[g] is not None
                   and objs[g].source not in ("fallback", "suspect")
                   and float(Ncell[i] @ rp.cell_normal[int(ucell[g])]) >= 1.0 - _NORMAL_CLOSE]
    r = 0
    while True:
        pc = np.array([i for i, gs in cand.items() if not valid[i] and r < len(gs)], dtype=np.int64)
        if not len(pc):
            return
        pg = np.array([cand[i][r] for i in pc.tolist()], dtype=np.int64)
        Fa, va = grouped_form_factors(objs, pg, X[pc], Ncell[pc], table, check_eps=1e-9 * scene.scale)
        F[pc[va]] = Fa[va]
        valid[pc[va]] = True
        r += 1


def shade(scene: Scene, propagation: Propagation, subdivisions: dict, *, normals: dict | None = None,
          points: dict | None = None, curve_ends: dict | None = None) -> dict:
    """Per receiver ``mid -> (C, 3)`` bake values (``L F``) at every output corner, from the
    propagated backprojections. ``normals`` (optional ``mid -> (C, 3)`` world corner
    normals): the value is for that normal; a corner whose normal is more than ~1e-4 rad off
    its cell's is evaluated by brute force (its horizon may differ from the cell's); the
    count of brute-force corners is the receiver's ``corner_fallbacks`` stat. ``points``
    (optional ``mid -> (C, 3)``): the corners' shading points when they are not exactly the
    output vertices (e.g. positions from float32 data, or moved off a contact curve).
    ``curve_ends`` (optional ``mid -> (k, 3)``, e.g. ``CurveResult.snapped``): corners at
    these points are evaluated by brute force. Endpoint snapping
    (``core.pipeline.snap_endpoints``) moves a curve's end by up to its stated distance,
    so the vertex it was moved onto can lie just beyond the exact curve, where the cell's
    backprojection is not the exact one (a second-order difference in the value)."""
    out = {}
    L = scene.light.radiance
    for mid, rp in propagation.receivers.items():
        sub = subdivisions[mid]
        mesh = scene.meshes[mid]
        pos = _positions(mesh, sub)
        X = pos[np.asarray(sub.face_indices)]
        if points is not None and mid in points:
            X = np.asarray(points[mid], dtype=np.float64).reshape(X.shape)
        cf = sub.corner_face()
        cell = np.asarray(sub.face_cell)[cf] if sub.face_cell is not None else cf
        ucell, inv = np.unique(np.asarray(cell, dtype=np.int64), return_inverse=True)
        objs = [rp.cells.get(int(c)) for c in ucell]
        Ncell = np.array([rp.cell_normal[int(c)] for c in ucell]).reshape(-1, 3)[inv]
        diff = np.zeros(len(X), dtype=bool)
        Nshade = Ncell  # the normal the value is for: the corner's own when given
        if normals is not None and mid in normals:
            # The corner's own normal (e.g. Blender's float32 one) in Lambert's integral when
            # it is within ~1e-4 rad of the cell's: the cycles (and the horizon they imply)
            # are the cell's; farther off, the horizon may differ: brute force below.
            Nc = np.asarray(normals[mid], dtype=np.float64)
            Nc = Nc / np.linalg.norm(Nc, axis=1)[:, None]
            close = np.einsum("ij,ij->i", Nc, Ncell) >= 1.0 - _NORMAL_CLOSE
            diff = ~close
            Nshade = Nc
            Ncell = np.where(close[:, None], Nc, Ncell)
        # corners whose value is the evaluator's, known before any integral:
        # - on contact curves (irradiance jumps) and on face-plane D1 traces: the value at
        #   the point itself follows the evaluator's convention (faces through x never
        #   shadow it), which is not the cell's limit there;
        # - in cells that fell back to brute force (the propagated backprojection was
        #   rejected there: the cell may not be one region, e.g. an EEE event the mesh lacks);
        # - with a normal too far from the cell's; at snapped curve ends; across EEE conics
        fbc = np.array([rp.cells[int(c)].source in ("fallback", "suspect") if int(c) in rp.cells else True
                        for c in ucell])
        static = fbc[inv] | diff
        if rp.d0_vertices:
            static |= np.isin(np.asarray(sub.face_indices), np.fromiter(rp.d0_vertices, dtype=np.int64))
        if curve_ends is not None and mid in curve_ends:
            static |= _at_points(pos, curve_ends[mid], 1e-9 * scene.scale)[np.asarray(sub.face_indices)]
        if rp.eee_vertices:
            static |= _across_eee(rp.eee_vertices, sub, pos, X)
        # the others: one Lambert integral per distinct (shading point, normal), since the
        # corners around a vertex share both; the first such corner's cell gives the value,
        # or when its cycles fail the check there another cell around the vertex
        # (_from_neighbour_cells); where none passes, brute force
        F = np.zeros(len(X))
        valid = np.zeros(len(X), dtype=bool)
        todo = np.flatnonzero(~static)
        if len(todo):
            grp, first = distinct_rows(X[todo], Nshade[todo])
            rep = todo[first]
            Fw = np.zeros(len(X))
            vw = np.ones(len(X), dtype=bool)
            Fw[rep], vw[rep] = grouped_form_factors(objs, inv[rep], X[rep], Ncell[rep], propagation.table,
                                                    check_eps=1e-9 * scene.scale)
            if not vw.all():
                _from_neighbour_cells(Fw, vw, sub, cell, ucell, objs, X, Ncell, rp, propagation.table, scene)
            F[todo], valid[todo] = Fw[rep][grp], vw[rep][grp]
        # points behind / on the light plane get 0 like the evaluator
        h = (X - propagation.table.o) @ propagation.table.nL
        F[h <= propagation.evaluator.tol] = 0.0
        nfb = 0
        on = np.flatnonzero(static | ~valid)
        if len(on):
            F[on] = propagation.evaluator.evaluate(X[on], Nshade[on]).form_factor
            nfb += len(on)
        rp.stats["corner_fallbacks"] = nfb
        out[mid] = F[:, None] * L[None, :]
    return out
