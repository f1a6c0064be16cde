# SPDX-License-Identifier: GPL-3.0-or-later
"""Finding the D2 (EV and VE) discontinuity surfaces: *wedges*.

The paper leaves D2 surfaces to [GM90, SG93, DF94] (§1); they are the planar surfaces on
which one vertex of the occluders' projection crosses one edge of the light (EV) or one
occluder edge crosses one light vertex (VE):

* **EV**: light edge ``i`` (vertices ``a = L_i``, ``b = L_{i+1}``) and occluder vertex ``V``.
  The wedge is the fan of rays from the points of ``ab`` through ``V``, continued beyond ``V``.
  Plane: through ``a, b, V``.
* **VE**: light vertex ``L`` and occluder edge ``PQ``. The wedge is the fan of rays from ``L``
  through the points of ``PQ``, continued beyond ``PQ``. Plane: through ``L, P, Q``.
* Where the light's plane cuts an occluder, the cut's vertices and edges inside the light
  are light vertices and edges too (``light_cut.py``): the same VE and EV wedges with
  them (``Wedge.source`` their tag).

Which features count (silhouette / extremality conditions)
----------------------------------------------------------
A point ``x`` on the wedge plane sees the generator *edge-on*; the backprojection changes
topology across the plane only when the occluder near the generator lies on one side of it:

* EV: the silhouette condition depends on the ray (``silhouette.py``): ``V`` counts where
  one of its incident edges is a silhouette edge along the ray from the light point
  ``y(s)`` through ``V`` (its two faces on one side of the plane of the edge and the ray),
  or it lies on a boundary edge. These parts of the light edge are
  :attr:`Wedge.s_ranges`. For a convex corner this is the classical "all incident edges on
  one side of the plane"; it also keeps saddle and reflex corners, whose outline has a
  corner even when the line through ``V`` passes between solid parts on both sides (a
  window corner seen from below; an L-shaped sheet's reflex vertex).
* VE: the faces incident to ``PQ`` must lie on one side of the plane, tested with their
  interior directions ``w`` (``edges.py``: independent of face winding), scaled by how far
  each face reaches from the edge, exactly as for D1 grazing edges.
* Boundary features of open meshes count like any other (a lone quad's vertex has one
  corner; its edges one face).
* Features behind or on the light plane (distance <= ``tol`` on the emitting side) are
  skipped; an edge crossing the light plane is clipped to its emitting-side part. For EV
  the wedge then lies in the light's emitting half-space (``V`` sees ``ab`` from the front).

Tolerance and D1 absorption
---------------------------
``tol`` defaults to :func:`core.surfaces.d1.coplanarity_tolerance` (a point within ``tol``
of a plane is on it). A wedge whose plane nearly coincides with a D1 surface is the same
discontinuity seen as D1 (Ghali & Stewart §4.2 explain D1 surfaces as limits of four EV
surfaces); it is **absorbed**: a wedge is dropped when *all its generator points*
(``a, b, V`` for EV; ``L, P, Q`` for VE) lie within ``tol`` of the plane of some D1 surface.
So EV/VE and D1 curves are never both emitted for the same plane.

Cost: O(C k) for EV (C face corners, k light vertices) and O(I k) for VE (I edge/face
incidences), vectorised per mesh and light feature.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..curves import CurveKind, edge as edge_tag, light_edge, light_vertex, vertex as vertex_tag
from ..scene import Scene, SceneError
from .d1 import coplanarity_tolerance, find_d1_surfaces, incidence_extents
from .edges import edge_table

__all__ = ["Wedge", "find_wedges"]


@dataclass(frozen=True, eq=False)
class Wedge:
    """One EV or VE wedge (module docstring).

    ``pivot`` is the point every ray of the wedge passes through: ``V`` (EV) or the light
    vertex ``L`` (VE). ``ref`` (2, 3) is the segment the rays sweep: the light edge
    ``(a, b)`` for EV, the (clipped) occluder edge ``(P, Q)`` for VE. ``faces`` are the
    faces of ``mesh`` incident to the occluder feature. The plane is ``normal . x = offset``.
    """

    kind: CurveKind
    light_index: int  # light edge (EV) or light vertex (VE)
    mesh: int
    feature: tuple  # EV: (v,), VE: (a, b) vertex indices
    pivot: np.ndarray
    ref: np.ndarray
    normal: np.ndarray
    offset: float
    faces: tuple
    s_ranges: tuple = ((0.0, 1.0),)  # EV: parts of the light edge where V is a silhouette
    # EEV only (surfaces/eev.py): ``ref`` is the light's chord in the plane, ``pivot`` the
    # occluder vertex; the occluder edge (its part used by this wedge, its faces) and
    # whether it lies beyond V (then the discontinuity starts at the edge).
    edge_mesh: int = -1
    edge: tuple = ()
    edge_points: np.ndarray | None = None
    edge_faces: tuple = ()
    beyond_edge: bool = False
    # a feature of the light plane's cut of an occluder instead of the light's own vertex
    # (VE) or edge (EV): its tag (``light_cut.py``); ``light_index`` is then -1
    source: tuple = ()

    @property
    def generators(self) -> tuple:
        if self.kind == CurveKind.EEV:
            return (vertex_tag(self.mesh, self.feature[0]), edge_tag(self.edge_mesh, *self.edge))
        if self.kind == CurveKind.EV:
            return (self.source or light_edge(self.light_index), vertex_tag(self.mesh, self.feature[0]))
        return (self.source or light_vertex(self.light_index), edge_tag(self.mesh, *self.feature))

    @property
    def generator_points(self) -> np.ndarray:
        """(3, 3): the points spanning the plane (a, b, V), (L, P, Q) or (P, Q, V) for EEV."""
        if self.kind == CurveKind.EEV:
            return np.array([self.edge_points[0], self.edge_points[1], self.pivot])
        if self.kind == CurveKind.EV:
            return np.array([self.ref[0], self.ref[1], self.pivot])
        return np.array([self.pivot, self.ref[0], self.ref[1]])


def _find_ev(scene, mid, mesh, tol, front_h, out, counts, segments=None):
    """EV wedges of one occluder mesh: every vertex in front of the light, every light edge,
    restricted to the s-ranges where the vertex is a silhouette (``silhouette.py``).
    ``segments``: ``[(tag, (a, b))]`` to use instead of the light's edges (the cut edges of
    ``light_cut.py``)."""
    from .silhouette import VertexStars, silhouette_ranges_many

    lv = scene.light.vertices
    k = len(lv)
    if segments is None:
        segments = [((), (lv[i], lv[(i + 1) % k])) for i in range(k)]
    X = mesh.vertices
    used = np.zeros(len(X), dtype=bool)
    used[mesh.face_indices] = True
    cand_v = np.flatnonzero(used & (front_h(X) > tol))
    if not len(cand_v):
        return
    faces_of = {}
    face_of = np.repeat(np.arange(mesh.face_count), np.diff(mesh.face_offsets))
    for c, f in zip(mesh.face_indices.tolist(), face_of.tolist()):
        faces_of.setdefault(c, set()).add(f)
    stars = VertexStars(mesh, mid)
    for i, (tag, (a, b)) in enumerate(segments):
        counts["ev_candidates"] += len(cand_v)
        nrm = np.cross(b - a, X[cand_v] - a)
        ln = np.linalg.norm(nrm, axis=1)
        js = np.flatnonzero(ln > 0)
        all_ranges = silhouette_ranges_many(stars, cand_v[js], X[cand_v[js]], a, b)
        for j, ranges in zip(js.tolist(), all_ranges):
            v = int(cand_v[j])
            if not ranges:
                continue
            n = nrm[j] / ln[j]
            out.append(Wedge(CurveKind.EV, -1 if tag else i, mid, (v,), X[v].copy(), np.array([a, b]),
                             n.copy(), float(n @ X[v]), tuple(sorted(faces_of[v])), tuple(ranges),
                             source=tag))


def _find_ve(scene, mid, mesh, tol, front_h, out, counts, pivots=None):
    """VE wedges of one occluder mesh: every edge (its part in front of the light) and light
    vertex whose plane the edge's faces lie on one side of. ``pivots``: ``[(tag, point)]``
    to use instead of the light's vertices (the cut vertices of ``light_cut.py``)."""
    light = scene.light
    lv = light.vertices
    if pivots is None:
        pivots = [((), p) for p in lv]
    table = edge_table(mesh, mid)
    if not table.count:
        return
    X = mesh.vertices
    hp, hq = front_h(table.p), front_h(table.q)
    cand = np.flatnonzero((hp > tol) | (hq > tol))
    if not len(cand):
        return
    # Clip to the emitting side (h >= tol) where an edge crosses the light plane.
    P = table.p[cand].copy()
    Q = table.q[cand].copy()
    hp, hq = hp[cand], hq[cand]
    lo = hp < tol
    if np.any(lo):
        t = (tol - hp[lo]) / (hq[lo] - hp[lo])
        P[lo] = P[lo] + t[:, None] * (Q[lo] - P[lo])
    lo = hq < tol
    if np.any(lo):
        t = (tol - hq[lo]) / (hp[lo] - hq[lo])
        Q[lo] = Q[lo] + t[:, None] * (P[lo] - Q[lo])
    ok = np.linalg.norm(Q - P, axis=1) > tol
    cand, P, Q = cand[ok], P[ok], Q[ok]
    # Per incidence: interior direction and how far the face reaches along it.
    inc_edge = np.repeat(np.arange(table.count), table.valence())
    reach = incidence_extents(mesh, table)
    sel = np.isin(inc_edge, cand)
    pos_in_cand = np.full(table.count, -1)
    pos_in_cand[cand] = np.arange(len(cand))
    ie = pos_in_cand[inc_edge[sel]]
    W = table.interior[sel]
    R = reach[sel]
    for i, (tag, L) in enumerate(pivots):
        counts["ve_candidates"] += len(cand)
        nrm = np.cross(P - L, Q - L)
        ln = np.linalg.norm(nrm, axis=1)
        good = ln > 0
        ln[~good] = 1.0
        nrm /= ln[:, None]
        r = np.einsum("ij,ij->i", W, nrm[ie]) * R
        has_pos = np.zeros(len(cand), dtype=bool)
        has_neg = np.zeros(len(cand), dtype=bool)
        np.logical_or.at(has_pos, ie, r > tol)
        np.logical_or.at(has_neg, ie, r < -tol)
        # L must not be (nearly) on the edge's line: the plane would be undefined.
        dist = np.linalg.norm(np.cross(Q - P, L - P), axis=1) / np.linalg.norm(Q - P, axis=1)
        sil = good & ~(has_pos & has_neg) & (dist > tol)
        for j in np.flatnonzero(sil).tolist():
            e = int(cand[j])
            a_, b_ = map(int, table.verts[e])
            n = nrm[j]
            faces = tuple(sorted(set(table.faces[table.incidences(e)].tolist())))
            out.append(Wedge(CurveKind.VE, -1 if tag else i, mid, (a_, b_), L.copy(), np.array([P[j], Q[j]]),
                             n.copy(), float(n @ L), faces, source=tag))


def _absorbed(wedges, d1_surfaces, tol) -> np.ndarray:
    """Mask of wedges whose generator points all lie within ``tol`` of some D1 plane."""
    out = np.zeros(len(wedges), dtype=bool)
    if not wedges or not d1_surfaces:
        return out
    N = np.array([s.normal for s in d1_surfaces])  # (S, 3)
    D = np.array([s.offset for s in d1_surfaces])
    G = np.array([w.generator_points for w in wedges])  # (W, 3, 3)
    chunk = max(1, 2_000_000 // max(1, len(d1_surfaces)))
    for s in range(0, len(wedges), chunk):
        g = G[s:s + chunk]
        dist = np.abs(g @ N.T - D)  # (w, 3, S)
        out[s:s + chunk] = np.any(np.all(dist <= tol, axis=1), axis=1)
    return out


def find_wedges(scene: Scene, *, d1_surfaces=None, tol: float | None = None,
                stats: dict | None = None, kinds=("EV", "VE", "EEV")) -> list[Wedge]:
    """Every EV, VE (and EEV, ``surfaces/eev.py``) wedge of ``scene`` of the requested
    ``kinds`` passing the silhouette conditions, minus those absorbed by a D1 surface
    (module docstring).

    ``d1_surfaces``: the D1 surfaces to absorb into; ``None`` computes them with
    :func:`core.surfaces.d1.find_d1_surfaces` (same ``tol``); pass ``[]`` to keep every
    wedge. ``stats`` (optional dict) receives the counters ``ev_candidates``,
    ``ve_candidates``, ``silhouettes``, ``absorbed`` and ``wedges``.
    """
    if not isinstance(scene, Scene):
        raise SceneError("find_wedges needs a core.scene.Scene")
    if tol is None:
        tol = coplanarity_tolerance(scene)
    if tol <= 0:
        raise SceneError(f"find_wedges: tolerance must be positive, got {tol}")
    nL, dL = scene.light.normal, scene.light.offset

    def front_h(pts):
        return pts @ nL - dL

    counts = {"ev_candidates": 0, "ve_candidates": 0, "eev_candidates": 0}
    out: list[Wedge] = []
    kinds = set(kinds)
    from .light_cut import light_cut

    cut = light_cut(scene, tol)  # where the light's plane cuts occluders (none: nothing to do)
    counts["cut_vertices"], counts["cut_edges"] = len(cut.vertices), len(cut.edges)
    for mid, mesh in scene.occluders():
        if not mesh.face_count:
            continue
        if "EV" in kinds:
            _find_ev(scene, mid, mesh, tol, front_h, out, counts)
            if cut.edges:
                _find_ev(scene, mid, mesh, tol, front_h, out, counts, segments=cut.edges)
        if "VE" in kinds:
            _find_ve(scene, mid, mesh, tol, front_h, out, counts)
            if cut.vertices:
                _find_ve(scene, mid, mesh, tol, front_h, out, counts, pivots=cut.vertices)
    if "EEV" in kinds:
        from .eev import find_eev_wedges
        out.extend(find_eev_wedges(scene, tol, front_h, counts))
    if d1_surfaces is None:
        d1_surfaces = find_d1_surfaces(scene, tol=tol)
    absorbed = _absorbed(out, list(d1_surfaces), tol)
    kept = [w for w, a in zip(out, absorbed) if not a]
    if stats is not None:
        stats.update(counts)
        stats["silhouettes"] = len(out)
        stats["absorbed"] = int(np.count_nonzero(absorbed))
        stats["wedges"] = len(kept)
    return kept
