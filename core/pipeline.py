# SPDX-License-Identifier: GPL-3.0-or-later
"""The discontinuity mesh pipeline: find and cast every critical surface, split, shade.

Phases (each timed; ``progress(phase, done, total)`` is called as they go and may raise
:class:`Cancelled`):

1. **finding**: D1 surfaces (``surfaces/d1.py``, §3; plus the light's own plane), EV/VE wedges (``surfaces/wedges.py``;
   wedges lying in a D1 plane are absorbed by it, never emitted twice);
2. **casting**: the visible part of each surface on the receivers: D1 by flatland meshing
   (``cast.py``, §3.1), EV/VE by a 1D visibility sweep in the wedge plane
   (``cast_wedge.py``); D0 contact curves (``surfaces/contact.py``), HVE curves
   (``surfaces/horizon.py``) and EEE conics (``surfaces/eee.py``: lines meeting three
   edges, traced on the receivers by ray casting) are found directly;
3. **splitting**: every receiving face is cut along its curves (``arrangement.py``),
   conforming across shared edges; faces without curves are left alone;
4. **shading** (by the caller, e.g. the add-on): the exact evaluator at every output corner.

"Skip what a scene doesn't need": faces that no surface reaches get no vertices; wedges
and D1 planes are culled by silhouette and light-side tests before any casting.
Core knows nothing of Blender.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .cast import cast_d1_surfaces
from .cast_wedge import cast_wedges
from .curves import CurveKind
from .scene import Scene
from .shading import _dist_to_segments
from .slicing import FaceGrid, slice_scene
from .surfaces.contact import find_contact_curves
from .surfaces.d1 import coplanarity_tolerance, find_d1_surfaces
from .surfaces.wedges import find_wedges
from .vectors import cross

__all__ = ["ALL_KINDS", "Cancelled", "CurveResult", "MeshResult", "find_curves", "build_mesh"]

ALL_KINDS = ("D0", "D1", "EV", "VE", "EEV", "HVE", "EEE")


class Cancelled(Exception):
    """Raised by a progress callback to stop the pipeline."""


@dataclass
class CurveResult:
    curves: list
    seconds: dict = field(default_factory=dict)  # phase -> seconds
    d1_surfaces_found: int = 0
    d1_failures: list = field(default_factory=list)
    wedges_found: int = 0
    wedges_absorbed: int = 0
    faces_tested: int = 0
    snapped: dict = field(default_factory=dict)  # mesh id -> (k, 3) points endpoints were snapped onto
    eee_stats: dict = field(default_factory=dict)  # surfaces/eee.py counters
    endpoint_snapping: dict = field(default_factory=dict)  # mesh id -> "exact" or "merging" (build_mesh)

    def for_mesh(self, mesh_id: int) -> list:
        return [c for c in self.curves if c.receiver[0] == mesh_id]

    def receiver_stats(self, mesh_id: int) -> dict:
        """Counts for one receiver: curves per kind, D1 surfaces with curves on it."""
        mine = self.for_mesh(mesh_id)
        counts = {k.name: 0 for k in CurveKind}
        for c in mine:
            counts[c.kind.name] += 1
        d1 = [c for c in mine if c.kind == CurveKind.D1]
        return {
            "curves": counts,
            "d1_surfaces_found": self.d1_surfaces_found,
            "d1_surfaces_cast": len({c.surface for c in d1}),
            "d1_segments_cast": len(d1),
            "wedges_found": self.wedges_found,
            "wedges_absorbed_by_d1": self.wedges_absorbed,
            "eee_surfaces_cast": len({c.surface for c in mine if c.kind == CurveKind.EEE}),
        }


@dataclass
class MeshResult:
    curves: CurveResult
    subdivisions: dict  # mesh id -> Subdivision (with face_cell)
    split_stats: dict  # mesh id -> arrangement.SplitStats
    seconds: dict = field(default_factory=dict)
    refinement: object = None  # core.refine.RefinementStats when refined


def _noop(phase, done, total):
    return None


def light_plane_curves(scene: Scene, grid: FaceGrid, tol: float) -> list:
    """Curves where the light's own plane crosses receiving faces.

    The light's plane is the face plane of the light itself (case (b) of §1 with the
    light as the face): just in front of it the light is seen edge-on and F grows like
    the height, behind it F = 0, so the first derivative jumps (D1). Tagged with the
    generator ``("light-plane",)``."""
    from .curves import Curve

    light = scene.light
    sl = slice_scene(scene, light.normal, light.offset, tol, grid=grid)
    out = []
    for seg in sl.segments:
        if seg.face >= 0 and scene.meshes[seg.mesh].receiver and np.linalg.norm(seg.q - seg.p) > tol:
            out.append(Curve(CurveKind.D1, np.array([seg.p, seg.q]), (seg.mesh, seg.face), (("light-plane",),)))
    return out


def find_curves(scene: Scene, *, kinds=ALL_KINDS, progress=None) -> CurveResult:
    """Every discontinuity curve of the requested kinds on the scene's receivers."""
    kinds = set(kinds)
    unknown = kinds - set(ALL_KINDS)
    if unknown:
        raise ValueError(f"unknown curve kinds {sorted(unknown)}; choose from {ALL_KINDS}")
    tol = coplanarity_tolerance(scene)
    res = CurveResult(curves=[])
    report = progress or _noop

    t0 = time.perf_counter()
    # D1 planes are needed to absorb wedges even when D1 curves are not requested.
    need_d1 = bool(kinds & {"D1", "EV", "VE", "EEV"})
    surfaces = find_d1_surfaces(scene, tol=tol) if need_d1 else []
    res.d1_surfaces_found = len(surfaces)
    wedges = []
    if kinds & {"EV", "VE", "EEV"}:
        wst: dict = {}
        wedges = find_wedges(scene, d1_surfaces=surfaces, tol=tol, stats=wst,
                             kinds=kinds & {"EV", "VE", "EEV"})
        res.wedges_found = len(wedges)
        res.wedges_absorbed = int(wst.get("absorbed", 0))
    res.seconds["finding"] = time.perf_counter() - t0
    report("finding", 1, 1)

    t0 = time.perf_counter()
    grid = FaceGrid(scene)
    if "D0" in kinds:
        res.curves.extend(find_contact_curves(scene, tol=tol))
    if "D1" in kinds:
        res.curves.extend(light_plane_curves(scene, grid, tol))
    if "HVE" in kinds:
        from .surfaces.horizon import find_horizon_curves

        res.curves.extend(find_horizon_curves(scene, tol))
    if "EEE" in kinds:
        from .surfaces.eee import find_eee_curves

        t1 = time.perf_counter()
        res.curves.extend(find_eee_curves(scene, tol, stats=res.eee_stats))
        res.seconds["eee"] = time.perf_counter() - t1
    if "D1" in kinds and surfaces:
        curves, st = cast_d1_surfaces(scene, surfaces, tol=tol)
        res.curves.extend(curves)
        res.d1_failures = st.failures
        res.faces_tested += st.faces_tested
    report("casting", 1, 3)
    if wedges:
        def wedge_progress(done, total):
            report("casting", done, total)
            return True

        res.curves.extend(cast_wedges(scene, wedges, grid=grid, tol=tol, progress=wedge_progress))
    if "EEE" in kinds and res.eee_stats.get("curves"):
        from .surfaces.eee import drop_shadowed_duplicates

        eee = [c for c in res.curves if c.kind == CurveKind.EEE]
        rest = [c for c in res.curves if c.kind != CurveKind.EEE]
        kept = drop_shadowed_duplicates(eee, rest, 0.2 * tol)
        res.eee_stats["dropped_duplicates"] = len(eee) - len(kept)
        res.curves = rest + kept
    res.seconds["casting"] = time.perf_counter() - t0
    report("casting", 1, 1)
    return res


def snap_endpoints(curves: list, tol: float, moved: dict | None = None, *, pinned=None,
                   exact: float = 0.0) -> list:
    """Merge curve endpoints closer than ``tol`` (a few coplanarity tolerances), per receiving
    mesh, onto one representative: a D0 endpoint if the cluster has one, else the first in
    kind order (EEE last: their ends are found numerically).
    Moving an endpoint turns its segment by up to ``tol`` at that end: the stated price of
    a conforming mesh without slivers (keeping both points makes triangles a few 1e-7 R
    thin, which Blender cannot even give a normal). The cell oracle allows topology
    changes within ``tol`` of a mesh curve for this reason. ``moved`` (optional dict)
    collects, per receiving mesh, the points an endpoint was moved onto (shading from
    propagated backprojections evaluates the corners there exactly, core/propagate.py).

    Casting keeps clear of generators by ``tol`` (a VE curve from a box's vertical edge
    starts ``tol`` from the box's corner on the floor, where the D0 footprint has its
    corner); without this, the arrangement would keep both points and make slivers.

    *Exact ends* (``pinned``: the test of :func:`exact_end_test`) are never moved but onto
    another exact end within ``exact`` (the arrangement's own snap distance: the same point
    reached by two curves, or one curve's two pieces on the faces of a mesh edge); an
    inexact end still snaps onto them. Exact are the ends where casting clips a curve to its receiving face's
    boundary, a wedge's own ends, a generator vertex's projection from the light
    (:func:`exact_end_test`; ``pinned.batch`` finds them all), and the ends of non-EEE curves
    lying on another such curve (where a wedge is occluded by the edge whose wedge that
    curve is: a T-junction). Such ends of different curves are distinct events, however
    close: VE curves of a torus's neighbouring silhouette edges cross a floor tile's edge
    1e-5 of the scene apart, and a torus vertex's projection lies 1.4e-4 from it; merging
    them turned curves off their wedge planes, and cells beside them were not one region."""
    from .curves import Curve

    # exact ends first (they are never moved but by ``exact``); then D0 first and EEE
    # last: their ends are located numerically along a traced conic, while the other kinds'
    # ends are exact intersections, so an EEE end moves onto them
    fixed = _ends_on_other_curves(curves, exact) | pinned.batch(curves) if pinned is not None else set()
    ends = [(i, k, (i, k) in fixed) for i, c in enumerate(curves) for k in (0, len(c.points) - 1)]
    ends.sort(key=lambda e: (not e[2], curves[e[0]].kind == CurveKind.EEE, int(curves[e[0]].kind), e[0], e[1]))
    reps: dict = {}
    h = 2.0 * tol
    pts_of = {i: c.points.copy() for i, c in enumerate(curves)}
    # every end's grid cell at once: each end is looked up once, before it can move
    P_end = np.array([curves[i].points[k] for i, k, _ in ends]).reshape(-1, 3)
    G = np.floor(P_end / h)
    keys = G.astype(np.int64).tolist()
    # a point within tol (half a cell) lies in the end's cell or, per axis, in the one
    # neighbour on the side of the cell's half the end is in: 8 of the 27 cells (visited
    # in the order of the 27, so ties resolve as before)
    upper = (P_end / h - G >= 0.5).tolist()
    offsets = [(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)]
    near = {}
    for ux in (False, True):
        for uy in (False, True):
            for uz in (False, True):
                near[ux, uy, uz] = [o for o in offsets if all(
                    d == 0 or (d == 1) == u for d, u in zip(o, (ux, uy, uz)))]
    for (i, k, is_fixed), key, up in zip(ends, keys, upper):
        c = curves[i]
        pts = pts_of[i]
        p = pts[k]
        rec = c.receiver[0]
        best, bestd = None, tol
        for dx, dy, dz in near[tuple(up)]:
            for q, q_fixed in reps.get((rec, key[0] + dx, key[1] + dy, key[2] + dz), ()):
                dd = float(np.linalg.norm(q - p))
                if is_fixed and (not q_fixed or dd > exact):
                    continue
                if dd <= bestd:
                    best, bestd = q, dd
        if best is None:
            reps.setdefault((rec, *key), []).append((p.copy(), is_fixed))
        elif bestd > 0:
            pts[k] = best
            if moved is not None:
                moved.setdefault(rec, []).append(best.copy())
    out = []
    for i, c in enumerate(curves):
        pts = pts_of[i]
        # a curve between two exact ends is a real piece however short (a VE curve's piece
        # across the corner of a floor tile); one shorter than ``tol`` with an inexact end is
        # what casting left beside a generator it stopped short of
        keep = exact if (i, 0) in fixed and (i, len(pts) - 1) in fixed else tol
        if np.any(pts != c.points) and np.linalg.norm(pts[-1] - pts[0]) > keep:
            c = Curve(c.kind, pts, c.receiver, c.generators, c.surface)
        if c.length > keep:
            out.append(c)
    return out


def _ends_near_segments(curves: list, ids: list, dist: float, targets: list | None = None):
    """For the ends of curves ``ids`` (all on one receiving face): the nearest point on a
    segment of another of the curves ``targets`` (default ``ids``) within ``4 dist``, away
    from that segment's ends by ``dist``. Returns ``{(i, k): (distance, point)}`` for the
    ends that have one (all ends x all segments at once, in blocks, in the face's plane)."""
    targets = ids if targets is None else targets
    segs = [sg for i in targets for sg in curves[i].segments()]
    if not segs:
        return {}
    owner = np.concatenate([np.full(len(curves[i].points) - 1, i) for i in targets])
    S = np.array(segs)
    A3, D3 = S[:, 0], S[:, 1] - S[:, 0]
    # a 2D frame of the face's plane (the curves lie in it)
    smp = D3[:: max(1, len(D3) // 32)]
    C = np.cross(smp[:, None, :], smp[None, :, :]).reshape(-1, 3)
    n = C[int(np.argmax(np.einsum("ij,ij->i", C, C)))]
    if np.linalg.norm(n) == 0:
        n = np.cross(D3[0], [1.0, 0.0, 0.0] if abs(D3[0][0]) < 0.9 * np.linalg.norm(D3[0]) else [0.0, 1.0, 0.0])
    n = n / np.linalg.norm(n)
    e1 = D3[np.argmax(np.linalg.norm(D3, axis=1))]
    e1 = e1 - (e1 @ n) * n
    e1 = e1 / np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    o = A3[0]
    A = np.stack([(A3 - o) @ e1, (A3 - o) @ e2], axis=1)
    D = np.stack([D3 @ e1, D3 @ e2], axis=1)
    DD = np.einsum("ij,ij->i", D, D)
    live = DD > 0
    L = np.sqrt(DD)
    Linv = np.where(live, 1.0 / np.where(live, L, 1.0), 0.0)
    ends = [(i, k) for i in ids for k in (0, len(curves[i].points) - 1)]
    P3 = np.array([curves[i].points[k] for i, k in ends])
    P = np.stack([(P3 - o) @ e1, (P3 - o) @ e2], axis=1)
    eo = np.array([i for i, _ in ends])
    off_plane = np.abs((P3 - o) @ n)
    out = {}
    # only (end, segment) pairs with the end inside the segment's box grown by 4 dist can
    # qualify (a cheap superset test first); per end the nearest qualifying segment, the
    # first of equals (as an argmin over all segments would take)
    r4 = 4 * dist
    lo = np.minimum(A, A + D) - r4
    hi = np.maximum(A, A + D) + r4
    # ends in blocks along s, each against the segments whose box spans its s range
    by_s = np.argsort(P[:, 0], kind="stable")
    blk = 256
    for b0 in range(0, len(P), blk):
        rows = by_s[b0:b0 + blk]
        p, oi = P[rows], eo[rows]
        segs_in = np.flatnonzero((lo[:, 0] <= p[-1, 0]) & (hi[:, 0] >= p[0, 0]) & live)
        if not len(segs_in):
            continue
        bl, bh = lo[segs_in], hi[segs_in]
        box = (p[:, None, 0] >= bl[None, :, 0]) & (p[:, None, 0] <= bh[None, :, 0])
        box &= (p[:, None, 1] >= bl[None, :, 1]) & (p[:, None, 1] <= bh[None, :, 1])
        box &= owner[segs_in][None] != oi[:, None]
        pr, ps = np.nonzero(box)
        if not len(pr):
            continue
        ps = segs_in[ps]
        rx = p[pr, 0] - A[ps, 0]
        ry = p[pr, 1] - A[ps, 1]
        along = (rx * D[ps, 0] + ry * D[ps, 1]) * Linv[ps]
        perp = np.abs(rx * D[ps, 1] - ry * D[ps, 0]) * Linv[ps]
        ok = (along > dist) & (L[ps] - along > dist) & (perp <= r4)
        pr, ps, along, perp = pr[ok], ps[ok], along[ok], perp[ok]
        order = np.lexsort((ps, perp, pr))
        first = order[np.unique(pr[order], return_index=True)[1]]
        for q in first.tolist():
            e, jj = int(rows[pr[q]]), int(ps[q])
            x = A3[jj] + (along[q] * Linv[jj]) * D3[jj]
            out[ends[e]] = (float(np.hypot(perp[q], off_plane[e] - abs((A3[jj] - o) @ n))), x)
    return out


def _ends_on_other_curves(curves: list, dist: float) -> set:
    """``(curve index, point index)`` of the ends of non-EEE curves lying within ``dist`` of
    the segment of another non-EEE curve on the same receiving face, away from that
    segment's ends (EEE polylines are chords of conics, not exact)."""
    by_face: dict = {}
    for i, c in enumerate(curves):
        if c.kind != CurveKind.EEE:
            by_face.setdefault(tuple(c.receiver), []).append(i)
    out = set()
    for ids in by_face.values():
        if len(ids) < 2:
            continue
        for key, (d, _x) in _ends_near_segments(curves, ids, dist).items():
            if d <= dist:
                out.add(key)
    return out


def exact_end_test(scene: Scene, dist: float, contact: float = 0.0):
    """``pinned(curve, point)`` for :func:`snap_endpoints`: is ``point`` within ``dist`` of an
    edge of the curve's receiving face (casting clips curves there), or of a projection of
    its EV / VE wedge's occluder vertex from a light vertex of the wedge (the wedge's own
    ends, where it meets the neighbouring wedges of the same vertex)? Not for a vertex
    within ``contact`` of the receiving plane: there casting stops short of the generator
    and the curves of the contact zone are merged by snapping (a box resting a tolerance
    above the floor)."""
    from .surfaces.d1 import coplanarity_tolerance

    faces: dict = {}
    normals: dict = {}
    light = scene.light
    n = len(light.vertices)
    ctol = coplanarity_tolerance(scene)  # the wedge finder's clipping distance

    nat_cache: dict = {}

    def natural(c):
        key = (c.kind, c.generators, c.receiver)
        if key not in nat_cache:
            nat_cache[key] = _natural(c)
        return nat_cache[key]

    def _natural(c):
        gens = c.generators
        lv, ov = [], []
        cut_src = []
        for g in gens:
            if g[0] == "light-vertex":
                lv.append(int(g[1]))
            elif g[0] in ("cut-vertex", "cut-light"):
                cut_src.append(source_point(g))
            elif g[0] == "light-edge":
                lv.extend([int(g[1]), (int(g[1]) + 1) % n])
            elif g[0] == "vertex":
                ov.append(scene.meshes[int(g[1])].vertices[int(g[2])])
            elif g[0] == "edge":
                V = scene.meshes[int(g[1])].vertices
                ov.extend([V[int(g[2])], V[int(g[3])]])
        if c.kind == CurveKind.EEV:  # only where its edge crosses the light plane
            return np.array([x for _xc, x in light_plane(c)]).reshape(-1, 3)
        if c.kind not in (CurveKind.EV, CurveKind.VE):
            return np.zeros((0, 3))
        out = []
        src = list(scene.light.vertices[lv]) + [p for p in cut_src if p is not None]
        if src and ov:
            nrm, off, _, _ = face(c.receiver)
            ov = [v for v in ov if abs(float(nrm @ v) - off) > contact]
            out = [project(s, v, nrm, off) for s in src for v in ov]
        out.extend(x for _xc, x in light_plane(c))
        return np.array([x for x in out if x is not None]).reshape(-1, 3)

    def project(s, v, nrm, off):
        """The point where the ray from ``s`` through ``v`` meets the receiving plane."""
        den = float(nrm @ (v - s))
        return s + (off - float(nrm @ s)) / den * (v - s) if abs(den) > 1e-300 else None

    lp_cache: dict = {}
    heights: dict = {}  # mesh -> heights of its vertices in front of the light plane
    src_cache: dict = {}

    def source_point(tag):
        """The point of a VE pivot tag: a light vertex, or a vertex of the light plane's cut
        of an occluder (``surfaces/light_cut.py``; ``None`` where undefined)."""
        if tag not in src_cache:
            if tag[0] == "light-vertex":
                src_cache[tag] = light.vertices[int(tag[1])]
            else:
                from .surfaces.light_cut import cut_point

                src_cache[tag] = cut_point(scene, tag)
        return src_cache[tag]

    def light_plane(c):
        """``[(x_clip, x)]`` for a VE curve whose edge crosses the light plane (its pivot a
        light vertex or a vertex of the plane's cut of an occluder, in the plane too), or an
        EEV curve whose edge does (its rays run from the edge's points through the vertex:
        the last one from the crossing): the
        wedge finder clips the edge where it is one tolerance in front of the plane
        (``surfaces/wedges.py``), so casting ends the curve at ``x_clip``, the receiver
        point seen from the light vertex through that clipped end; the exact end ``x`` is
        seen through the edge's crossing with the plane. Both rays lie in the plane, so
        ``x`` is on the light-plane curve (:func:`light_plane_curves`) and that is where
        the curve must end (a grazing edge puts ``x_clip`` several tolerances off it,
        4.3 on ``cube-light``, and the cells on both sides of the curve would join
        around the gap)."""
        if len(c.generators) != 2:
            return ()
        if c.kind == CurveKind.VE and c.generators[0][0] in ("light-vertex", "cut-vertex", "cut-light"):
            src, (_, m, a, b) = c.generators
        elif c.kind == CurveKind.EEV and c.generators[0][0] == "vertex" and c.generators[1][0] == "edge":
            src, (_, m, a, b) = c.generators  # seen from the edge's points through the vertex
        else:
            return ()
        m, a, b = int(m), int(a), int(b)
        h = heights.get(m)
        if h is None:
            h = heights[m] = (scene.meshes[m].vertices @ light.normal - light.offset).tolist()
        hA, hB = h[a], h[b]
        if not ((hA < ctol) != (hB < ctol) and hA * hB < 0.0):
            return ()
        key = (c.generators, c.receiver)
        if key in lp_cache:
            return lp_cache[key]
        V = scene.meshes[m].vertices
        A, B = V[a], V[b]
        if hA > hB:
            A, B, hA, hB = B, A, hB, hA  # A behind, B in front
        nrm, off, _, _ = face(c.receiver)
        e_clip = A + (ctol - hA) / (hB - hA) * (B - A)
        e_cross = A + (0.0 - hA) / (hB - hA) * (B - A)
        if src[0] == "vertex":  # EEV: the ray from the edge's end through the vertex
            Vx = scene.meshes[int(src[1])].vertices[int(src[2])]
            xc, x = project(e_clip, Vx, nrm, off), project(e_cross, Vx, nrm, off)
        else:
            s_pt = source_point(src)
            if s_pt is None:
                lp_cache[key] = []
                return []
            xc, x = project(s_pt, e_clip, nrm, off), project(s_pt, e_cross, nrm, off)
        out = [(xc, x)] if xc is not None and x is not None else []
        lp_cache[key] = out
        return out

    def face(receiver):
        m, f = int(receiver[0]), int(receiver[1])
        if (m, f) not in faces:
            mesh = scene.meshes[m]
            if m not in normals:
                normals[m] = mesh.face_normals()
            P = mesh.face_points(f)
            nrm = normals[m][f]
            faces[(m, f)] = (nrm, float(nrm @ P.mean(axis=0)), P, np.roll(P, -1, axis=0))
        return faces[(m, f)]

    def on_boundary(c, p) -> bool:
        _, _, A, B = face(c.receiver)
        return bool(_dist_to_segments(np.asarray(p)[None], A, B)[0] <= dist)

    def pinned(c, p) -> bool:
        if on_boundary(c, p):
            return True
        q = natural(c)
        return bool(len(q) and float(np.min(np.linalg.norm(q - p, axis=1))) <= dist)

    def batch(curves) -> set:
        """``(i, k)`` of every pinned end of ``curves`` (per face, vectorised)."""
        by_face: dict = {}
        for i, c in enumerate(curves):
            by_face.setdefault(tuple(c.receiver), []).append(i)
        out = set()
        for rec, ids in by_face.items():
            _, _, A, B = face(rec)
            ends = [(i, k) for i in ids for k in (0, len(curves[i].points) - 1)]
            P = np.array([curves[i].points[k] for i, k in ends])
            bd = _dist_to_segments(P, A, B)
            for r, (i, k) in enumerate(ends):
                if bd[r] <= dist:
                    out.add((i, k))
                    continue
                q = natural(curves[i])
                if len(q) and float(np.min(np.linalg.norm(q - P[r], axis=1))) <= dist:
                    out.add((i, k))
        return out

    pinned.on_boundary = on_boundary
    pinned.natural = natural
    pinned.light_plane = light_plane
    pinned.batch = batch
    return pinned


def to_natural_ends(curves: list, pinned, radius: float) -> list:
    """Move EV / VE curve ends lying within ``radius`` of one of their wedge's own ends (a
    generator vertex's projection from a light vertex of the wedge, ``pinned.natural``)
    onto it. Casting places such ends up to a fraction of a coplanarity tolerance off the
    exact point when the light is tilted (2e-5 on ``tetrahedra``); the exact point is where
    the neighbouring wedges of the vertex meet, and :func:`snap_endpoints` keeps exact ends
    apart, so the end must be the exact point itself. ``radius`` is one coplanarity
    tolerance: an end farther off is another event (a torus silhouette edge's visible part
    starting 3.8 tolerances from its vertex's projection). A VE end where casting stopped at
    the wedge finder's clip of an edge crossing the light plane moves onto the light-plane
    curve (``pinned.light_plane``). The curve then passes through the exact point, so
    corners there need no exact evaluation (not recorded as *moved*)."""
    from .curves import Curve

    out = list(curves)
    for i, c in enumerate(curves):
        if c.kind not in (CurveKind.EV, CurveKind.VE, CurveKind.EEV):
            continue
        q = pinned.natural(c)
        if not len(q):
            continue
        lp = pinned.light_plane(c)
        P = c.points
        changed = False
        for k in (0, len(P) - 1):
            d = np.linalg.norm(q - P[k], axis=1)
            j = int(np.argmin(d))
            to = q[j] if 0.0 < d[j] <= radius else None
            for xc, x in lp:  # clipped at the light plane: onto the curve there
                if 0.0 < np.linalg.norm(x - P[k]) and np.linalg.norm(xc - P[k]) <= radius:
                    to = x
            if to is not None:
                if not changed:
                    P = P.copy()
                    changed = True
                P[k] = to  # onto the exact point: not recorded in ``moved``
        if changed and np.linalg.norm(P[-1] - P[0]) > radius:
            out[i] = Curve(c.kind, P, c.receiver, c.generators, c.surface)
    return out


def snap_to_contact_vertices(curves: list, scene: Scene, tol: float, radius: float,
                             moved: dict | None = None) -> list:
    """Move curve ends onto the *contact vertices* of their generators, within ``radius``.

    A generator vertex (of an EV / EEV wedge) or an end of a generator edge (VE, EEV, a
    two-edge D1 plane) that lies on the receiving face's plane (within ``tol``) is on every
    one of its critical surfaces, so their curves pass through it; casting stops a
    tolerance short of generators (module docstring of ``snap_endpoints``), which would
    leave a gap at the point, and the cells on the two sides of the curves would join
    around their ends (a slanted riser of the peer scene ``well`` standing on its step).
    For another mesh the D0 footprint supplies such an endpoint; a receiver's own vertex
    (self-contact, faces of one mesh meeting along an edge) has no contact curve, hence
    this rule. EEE curves have their own (``eee._to_contact_vertices``)."""
    from .curves import Curve

    out = list(curves)
    normals = {}
    for i, c in enumerate(curves):
        if c.kind in (CurveKind.D0, CurveKind.EEE):
            continue
        pts = []
        for g in c.generators:
            if g[0] == "vertex":
                pts.append(scene.meshes[int(g[1])].vertices[int(g[2])])
            elif g[0] == "edge":
                V = scene.meshes[int(g[1])].vertices
                pts.extend([V[int(g[2])], V[int(g[3])]])
        if not pts:
            continue
        m, f = c.receiver
        if (m, f) not in normals:
            mesh = scene.meshes[m]
            n = mesh.face_normals()[f]
            n = n / max(float(np.linalg.norm(n)), 1e-300)
            normals[(m, f)] = (n, float(n @ mesh.face_points(f).mean(axis=0)))
        n, d = normals[(m, f)]
        P = c.points.copy()
        changed = False
        for v in pts:
            if abs(float(n @ v) - d) > tol:
                continue
            for k in (0, len(P) - 1):
                dist = float(np.linalg.norm(P[k] - v))
                if 0.0 < dist <= radius:
                    P[k] = v
                    changed = True
                    if moved is not None:
                        moved.setdefault(m, []).append(np.array(v, dtype=np.float64))
        if changed and np.linalg.norm(P[-1] - P[0]) > tol:
            out[i] = Curve(c.kind, P, c.receiver, c.generators, c.surface)
    return out


def close_t_junctions(curves: list, dist: float, moved: dict | None = None, *, on_boundary=None) -> list:
    """Move a curve end lying within ``dist`` of another curve's segment on the same
    receiving face (but not at that segment's ends) onto the segment: a *T-junction*.

    A curve that stops where it is occluded by a face ends on that face's plane, so on the
    other curve that plane traces (its D1 curve); with non-planar faces (a torus's quads)
    and float32 vertices the two computations differ by a few 1e-8 of the scene. The float32
    CDT keeps an end it does not see on the segment (its snap distance is half the
    arrangement's tolerance) and the cells on the two sides of the ending curve join through
    the gap, a sliver 3e-7 wide. ``dist`` is a few arrangement tolerances: the distance the
    arrangement merges points anyway, far below the endpoint snapping's. Moved ends are
    recorded in ``moved`` like snapped ones. An EEE arc's end moves onto the other kinds'
    segments (the end is located numerically; on ``disk_torus`` one stopped 7e-7 beside the
    junction of a face-plane D1 curve and two EV curves, and the cells on its two sides
    joined round the gap), but no end moves onto an EEE polyline (chords of conics; their
    crossings are pinned by ``eee_crossings.py``). Ends on the
    face's boundary (``on_boundary(curve, point)``) stay: a curve crossing another one just
    beside a tile's edge must still reach that edge. A wedge's own end (a vertex's projection, on a D1
    curve through that vertex in exact arithmetic) may move: by at most ``dist``."""
    from .curves import Curve

    by_face: dict = {}
    for i, c in enumerate(curves):
        by_face.setdefault(tuple(c.receiver), []).append(i)
    out = list(curves)
    for rec, ids in by_face.items():
        targets = [i for i in ids if curves[i].kind != CurveKind.EEE]
        if len(ids) < 2 or not targets:
            continue
        near = _ends_near_segments(curves, ids, dist, targets)
        for i in ids:
            pts = curves[i].points
            changed = False
            for k in (0, len(pts) - 1):
                hit = near.get((i, k))
                if hit is None or not 0.0 < hit[0] <= dist:
                    continue
                if on_boundary is not None and on_boundary(curves[i], pts[k]):
                    continue
                if not changed:
                    pts = pts.copy()
                    changed = True
                pts[k] = hit[1]
                if moved is not None:
                    moved.setdefault(rec[0], []).append(hit[1].copy())
            if changed:
                c = out[i]
                out[i] = Curve(c.kind, pts, c.receiver, c.generators, c.surface)
    return out


def _douglas_peucker(p: np.ndarray, eps: float) -> np.ndarray:
    """The points of polyline ``p`` Douglas-Peucker keeps at distance ``eps`` (a stack of
    index ranges instead of recursion; the same distances, so the same points)."""
    if len(p) <= 2:
        return p
    keep = np.zeros(len(p), dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, len(p) - 1)]
    while stack:
        lo, hi = stack.pop()
        if hi - lo < 2:
            continue
        a = p[lo]
        u = p[hi] - a
        L = float(np.linalg.norm(u))
        w = p[lo + 1:hi] - a
        if L > 0:
            d = np.linalg.norm(cross(w, u), axis=1) / L
        else:
            d = np.linalg.norm(w, axis=1)
        i = int(np.argmax(d))
        if d[i] <= eps:
            continue
        keep[lo + 1 + i] = True
        stack.append((lo + 1 + i, hi))
        stack.append((lo, lo + 1 + i))
    return p[keep]


def simplify_polylines(curves: list, eps: float) -> list:
    """Drop the interior points of polyline curves (EEE conic arcs) that lie within ``eps``
    (the arrangement's snap distance) of the chord of their neighbours (Douglas-Peucker):
    they add vertices but no shape, and runs of nearly collinear points close together make
    slivers that the float32 CDT cannot triangulate (a whole receiving face was left
    unsplit on a torus whose EEE arcs are straight)."""
    from .curves import Curve

    out = []
    for c in curves:
        if len(c.points) > 2:
            q = _douglas_peucker(c.points, eps)
            if len(q) < len(c.points):
                c = Curve(c.kind, q, c.receiver, c.generators, c.surface)
        out.append(c)
    return out


def build_mesh(scene: Scene, *, kinds=ALL_KINDS, progress=None, refine: float | None = None,
               evaluator=None) -> MeshResult:
    """Curves, then every receiver split along them (phases 1-3 of the module docstring).
    ``refine``: optional target for refinement inside the cells (``core/refine.py``), the
    largest interpolation error relative to the brightest corner; ``None`` = no vertex
    where no curve is. ``evaluator``: an existing :class:`core.visibility.Evaluator` for
    the refinement to reuse."""
    from .arrangement import DEFAULT_RELATIVE_TOL, split_mesh

    curves = find_curves(scene, kinds=kinds, progress=progress)
    # Casting stays ``tol`` clear of generators along two directions at once, so an endpoint
    # can sit up to ~1.5 tol from the point it stands for: merge within 4 tol.
    base_moved: dict = {}
    ctol = coplanarity_tolerance(scene)
    base = snap_to_contact_vertices(curves.curves, scene, ctol, 4.0 * ctol, base_moved)
    fine = DEFAULT_RELATIVE_TOL * scene.scale
    has_eee = any(c.kind == CurveKind.EEE for c in base)
    variants: dict = {}

    def variant(mode):
        """(curves with pinned EEE crossings, without, moved) for a snapping mode: 'exact'
        (exact ends kept apart, T-junctions closed) or 'merging' (every end within the
        snapping distance merged: the rule before exact ends, kept for receivers whose
        arrangement fails with the exact ends)."""
        if mode not in variants:
            moved = {m: list(v) for m, v in base_moved.items()}
            if mode == "exact":
                pinned = exact_end_test(scene, fine, 4.0 * ctol)
                cs = to_natural_ends(base, pinned, ctol)
                cs = snap_endpoints(cs, 4.0 * ctol, moved, pinned=pinned, exact=fine)
                cs = simplify_polylines(cs, fine)
                cs = close_t_junctions(cs, 8.0 * fine, moved, on_boundary=pinned.on_boundary)
            else:
                cs = snap_endpoints(base, 4.0 * ctol, moved)
                cs = simplify_polylines(cs, fine)
            pinned_cs = cs
            if has_eee:
                from .surfaces.eee_crossings import pin_crossings

                pinned_cs = pin_crossings(cs, scene, ctol, fine, stats=curves.eee_stats)
            by_mesh: dict = {}
            for c, u in zip(pinned_cs, cs):
                by_mesh.setdefault(c.receiver[0], []).append((c, u))
            variants[mode] = (by_mesh, moved)
        return variants[mode]

    report = progress or _noop
    t0 = time.perf_counter()
    subs, stats = {}, {}
    receivers = scene.receivers()
    tol = DEFAULT_RELATIVE_TOL * scene.scale
    reverted = []
    final: list = []
    snapped: dict = {}
    for k, (mid, mesh) in enumerate(receivers):
        best = None
        # exact ends first; a receiver whose arrangement fails on some face (slivers the float32
        # CDT cannot triangulate) is split again without the pinned EEE crossings, then with
        # the merging snapping; the first without failures, else the fewest, is kept
        for mode in ("exact", "merging"):
            by_mesh, moved = variant(mode)
            pairs = by_mesh.get(mid, [])
            for use_pins in ((True, False) if any(c is not u for c, u in pairs) else (True,)):
                cs = [c if use_pins else u for c, u in pairs]
                sub, st = split_mesh(mesh, mid, cs, tol=tol, fallback=True)
                if best is None or len(st.faces_failed) < len(best[1].faces_failed):
                    best = (sub, st, cs, mode, use_pins, moved)
                if not st.faces_failed:
                    break
            if not best[1].faces_failed:
                break
        sub, st, cs, mode, use_pins, moved = best
        subs[mid], stats[mid] = sub, st
        final.extend(cs)
        if mid in moved:
            snapped[mid] = moved[mid]
        curves.endpoint_snapping[mid] = mode
        if not use_pins:
            reverted.append(mid)
        report("splitting", k + 1, len(receivers))
    curves.curves = final
    curves.snapped = {m: np.array(v) for m, v in snapped.items()}
    if reverted:
        curves.eee_stats["pins_reverted"] = reverted
    seconds = dict(curves.seconds)
    seconds["splitting"] = time.perf_counter() - t0
    result = MeshResult(curves, subs, stats, seconds)
    if refine is not None:
        from .refine import refine_mesh

        refine_mesh(scene, result, float(refine), evaluator=evaluator, progress=progress)
    return result
