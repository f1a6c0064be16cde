# SPDX-License-Identifier: GPL-3.0-or-later
"""Optional refinement inside the cells of the discontinuity mesh.

The discontinuity mesh puts vertices only on discontinuity curves (paper §1): inside a cell
the irradiance is smooth but not linear, and linear interpolation over a large lit face
misses its variation. Following Lischinski, Tampieri & Greenberg ("Discontinuity meshing
for accurate radiosity", 1992), each output triangle is tested against the exact
evaluator and split where interpolation is worse than a target, *without ever crossing a
discontinuity*: the cells stay as they are and only get finer inside.

One round: every output triangle is sampled at its centroid and at three points near its
edge midpoints (``0.8 mid + 0.2 centroid``: inside the triangle, so a D0 jump along an
edge never counts); the exact form factor there is compared with the linear interpolation
of the triangle's corner values (corners shaded as the add-on shades them,
``core.shading.corner_sample_points``). A triangle whose error exceeds
``max_error * F_max`` (``F_max`` = the largest corner value of the scene) and whose longest
edge exceeds ``min_edge`` gets its *medial triangle* (the three segments joining its edge
midpoints) added as refinement lines on its original face; the arrangement is rebuilt
with the discontinuity curves and all refinement lines (``core.arrangement.split_mesh``,
which keeps the mesh conforming: a midpoint on an edge shared with a neighbour splits the
neighbour too). Rounds repeat until no triangle is marked, ``rounds`` is reached, or the
vertex budget would be exceeded.

Refinement lines are not discontinuities: they are kept in ``MeshResult.refinement``, not
in the curves, and the written curves object never shows them. Off by default: faces with
no curves then keep their input vertices exactly.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["RefinementLine", "RefinementStats", "refine_mesh"]


@dataclass(frozen=True, eq=False)
class RefinementLine:
    """A segment on ``receiver = (mesh, face)`` that the arrangement splits along (it has
    the two attributes ``split_mesh`` reads from a curve)."""

    points: np.ndarray
    receiver: tuple

    def segments(self) -> np.ndarray:
        """(1, 2, 3), like :meth:`core.curves.Curve.segments`."""
        return np.asarray(self.points, dtype=np.float64).reshape(1, 2, 3)


@dataclass
class RefinementStats:
    max_error: float
    rounds: int = 0
    lines: int = 0
    marked: list = field(default_factory=list)  # triangles marked per round
    worst: list = field(default_factory=list)  # largest relative error seen per round
    stopped: str = ""
    seconds: float = 0.0
    lines_by_mesh: dict = field(default_factory=dict)  # mesh id -> [RefinementLine]


def _positions(mesh, sub):
    pos = np.asarray(sub.vertex_position, dtype=np.float64).copy()
    o = np.asarray(sub.vertex_origin)
    pos[o >= 0] = mesh.vertices[o[o >= 0]]
    return pos


def _fan(sub):
    """Fan triangles of the output polygons: (T, 3) corner indices and their face."""
    off = np.asarray(sub.face_offsets)
    tris, faces = [], []
    for f in range(len(off) - 1):
        a, b = int(off[f]), int(off[f + 1])
        for k in range(a + 1, b - 1):
            tris.append((a, k, k + 1))
            faces.append(f)
    return np.array(tris, dtype=np.int64).reshape(-1, 3), np.array(faces, dtype=np.int64)


def _triangle_errors(scene, ev, mid, sub, d0, radius):
    """Per fan triangle of ``sub``: (corner index triples, output face, relative-to-nothing
    absolute error, corner F values)."""
    from .shading import corner_sample_points

    mesh = scene.meshes[mid]
    pos = _positions(mesh, sub)
    tri, tf = _fan(sub)
    if not len(tri):
        return tri, tf, np.zeros(0), np.zeros(0), pos
    snap = 1e-7 * scene.scale
    cpts = corner_sample_points(pos, sub, d0, radius=radius, snap=snap)
    fo = np.asarray(sub.face_origin)
    cn = mesh.face_normals()[fo[sub.corner_face()]]
    Fc = ev.evaluate(cpts, cn).form_factor
    vid = np.asarray(sub.face_indices)[tri]
    P = pos[vid]  # (T, 3, 3)
    cen = P.mean(axis=1)
    mids = 0.5 * (P + np.roll(P, -1, axis=1))  # edge k: corner k -> k+1
    near = 0.8 * mids + 0.2 * cen[:, None, :]
    X = np.concatenate([cen[:, None, :], near], axis=1).reshape(-1, 3)
    N = np.repeat(mesh.face_normals()[fo[tf]], 4, axis=0)
    exact = ev.evaluate(X, N).form_factor.reshape(-1, 4)
    f = Fc[tri]  # (T, 3)
    interp_c = f.mean(axis=1)
    fm = 0.5 * (f + np.roll(f, -1, axis=1))
    interp_n = 0.8 * fm + 0.2 * interp_c[:, None]
    err = np.max(np.abs(np.concatenate([interp_c[:, None], interp_n], axis=1) - exact), axis=1)
    return tri, tf, err, Fc, pos


def refine_mesh(scene, result, max_error: float, *, rounds: int = 6, min_edge_rel: float = 2e-3,
                max_vertices: int | None = None, evaluator=None, progress=None):
    """Refine ``result`` (a :class:`core.pipeline.MeshResult`) in place inside its cells
    until linear interpolation is within ``max_error`` (relative to the scene's largest
    corner value) at the test points of every triangle (module docstring). Returns the
    :class:`RefinementStats` (also stored as ``result.refinement``)."""
    from .arrangement import DEFAULT_RELATIVE_TOL, split_mesh
    from .curves import CurveKind
    from .visibility import Evaluator

    if not (max_error > 0 and np.isfinite(max_error)):
        raise ValueError(f"refine: max_error must be a positive number, got {max_error}")
    t0 = time.perf_counter()
    st = RefinementStats(max_error=float(max_error))
    ev = evaluator or Evaluator(scene)
    radius = max(scene.scale, float(max(np.abs(m.vertices).max() for m in scene.meshes if len(m.vertices))))
    min_edge = min_edge_rel * scene.scale
    tol = DEFAULT_RELATIVE_TOL * scene.scale
    lines: dict = {mid: [] for mid in result.subdivisions}
    d0 = {}
    for mid in result.subdivisions:
        segs = [c.points[[i, i + 1]] for c in result.curves.for_mesh(mid) if c.kind == CurveKind.D0
                for i in range(len(c.points) - 1)]
        d0[mid] = np.array(segs).reshape(-1, 2, 3)
    for rnd in range(rounds):
        per = {}
        fmax = 0.0
        for mid, sub in result.subdivisions.items():
            per[mid] = _triangle_errors(scene, ev, mid, sub, d0[mid], radius)
            if len(per[mid][3]):
                fmax = max(fmax, float(per[mid][3].max()))
        if fmax <= 0:
            st.stopped = "no light reaches the receivers"
            break
        marked_total, worst = 0, 0.0
        new = {}
        for mid, (tri, tf, err, Fc, pos) in per.items():
            if not len(tri):
                continue
            rel = err / fmax
            worst = max(worst, float(rel.max()))
            sub = result.subdivisions[mid]
            vid = np.asarray(sub.face_indices)[tri]
            P = pos[vid]
            longest = np.max(np.linalg.norm(P - np.roll(P, -1, axis=1), axis=2), axis=1)
            mark = np.flatnonzero((rel > max_error) & (longest > min_edge))
            marked_total += len(mark)
            fo = np.asarray(sub.face_origin)
            for t in mark.tolist():
                m = 0.5 * (P[t] + np.roll(P[t], -1, axis=0))
                face = (mid, int(fo[tf[t]]))
                new.setdefault(mid, []).extend(
                    RefinementLine(np.array([m[k], m[(k + 1) % 3]]), face) for k in range(3))
        st.marked.append(marked_total)
        st.worst.append(worst)
        if not marked_total:
            st.stopped = "every triangle within the target or at the smallest size"
            break
        if max_vertices is not None:
            have = sum(len(s.vertex_position) for s in result.subdivisions.values())
            if have + 3 * marked_total > max_vertices:
                st.stopped = "vertex budget"
                break
        for mid, add in new.items():
            lines[mid].extend(add)
            mesh = scene.meshes[mid]
            cur = list(result.curves.for_mesh(mid)) + lines[mid]
            result.subdivisions[mid], result.split_stats[mid] = split_mesh(mesh, mid, cur, tol=tol, fallback=True)
        st.rounds = rnd + 1
        st.lines = sum(len(v) for v in lines.values())
        if progress is not None:
            progress("refining", rnd + 1, rounds)
    else:
        st.stopped = "round limit"
    st.seconds = time.perf_counter() - t0
    st.lines_by_mesh = lines
    result.refinement = st
    result.seconds["refining"] = st.seconds
    return st
