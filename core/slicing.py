# SPDX-License-Identifier: GPL-3.0-or-later
"""Slicing the scene by a plane: the two-dimensional scene of a cast (paper §3.1).

Casting a planar surface runs the flatland mesher in the plane, on the intersections of the
plane with the scene's faces (the *potential discontinuity segments*). Candidate faces come
from a uniform grid over face bounding boxes, as in [DF94]: only faces in cells the plane
crosses are intersected.

Classification of a face against the plane, with the tolerance ``tol`` of
``core.surfaces.d1`` (a vertex within ``tol`` of the plane is *on* it):

* the face crosses the plane: each piece of ``face ∩ plane`` is a **blocking** segment,
  tagged with its ``(mesh, face)``;
* the face lies in the plane: it is **coplanar** (a D1 generator of case (b)); it blocks no
  ray of the plane (rays graze it) and is reported separately;
* the face touches the plane along an edge or at a vertex only: it contributes nothing by
  itself. An edge lying in the plane blocks only when its incident faces lie on both sides
  (the solid passes through the plane along the edge); otherwise it is a **grazing** edge,
  non-blocking, reported separately (generators of case (a) are such edges).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .scene import Scene

__all__ = ["SliceSegment", "PlaneSlice", "FaceGrid", "slice_scene"]


@dataclass(frozen=True, eq=False)
class SliceSegment:
    """A blocking piece of ``face ∩ plane`` in 3D, with the face it lies on."""

    p: np.ndarray
    q: np.ndarray
    mesh: int
    face: int


@dataclass(eq=False)
class PlaneSlice:
    segments: list = field(default_factory=list)  # SliceSegment
    coplanar_faces: list = field(default_factory=list)  # (mesh, face)
    grazing_edges: dict = field(default_factory=dict)  # (mesh, a, b) -> (p, q)
    faces_tested: int = 0


class FaceGrid:
    """Uniform grid over the bounding boxes of all faces of a scene (built once)."""

    def __init__(self, scene: Scene, cells_per_axis: int | None = None):
        boxes_lo, boxes_hi, ids = [], [], []
        for mid, mesh in enumerate(scene.meshes):
            if not mesh.face_count:
                continue
            pts = mesh.vertices[mesh.face_indices]
            starts = mesh.face_offsets[:-1]
            boxes_lo.append(np.minimum.reduceat(pts, starts, axis=0))
            boxes_hi.append(np.maximum.reduceat(pts, starts, axis=0))
            ids.append(np.stack([np.full(mesh.face_count, mid), np.arange(mesh.face_count)], axis=1))
        if not ids:
            self.ids = np.zeros((0, 2), dtype=np.int64)
            self.cells = {}
            self.lo = np.zeros(3)
            self.size = np.ones(3)
            self.shape = np.ones(3, dtype=np.int64)
            return
        lo = np.concatenate(boxes_lo)
        hi = np.concatenate(boxes_hi)
        self.ids = np.concatenate(ids)
        n = len(self.ids)
        res = cells_per_axis or max(1, min(64, int(round(n ** (1 / 3)))))
        self.lo = lo.min(axis=0)
        extent = np.maximum(hi.max(axis=0) - self.lo, 1e-12)
        self.shape = np.full(3, res, dtype=np.int64)
        self.size = extent / res
        c0 = np.clip(np.floor((lo - self.lo) / self.size).astype(np.int64), 0, res - 1)
        c1 = np.clip(np.floor((hi - self.lo) / self.size).astype(np.int64), 0, res - 1)
        self.cells: dict = {}
        for i in range(n):
            for x in range(c0[i, 0], c1[i, 0] + 1):
                for y in range(c0[i, 1], c1[i, 1] + 1):
                    for z in range(c0[i, 2], c1[i, 2] + 1):
                        self.cells.setdefault((x, y, z), []).append(i)

    def faces_near_plane(self, n: np.ndarray, d: float, tol: float) -> np.ndarray:
        """Indices (into ``ids``) of faces in grid cells the plane ``n.x = d`` meets."""
        if not self.cells:
            return np.zeros(0, dtype=np.int64)
        keys = np.array(list(self.cells.keys()), dtype=np.int64)
        corner0 = self.lo + keys * self.size
        # The plane meets a box when its signed distances at the corners are not all of
        # one sign: test the extreme corners along n.
        half = 0.5 * self.size
        centre = corner0 + half
        radius = np.abs(n) @ half
        dist = centre @ n - d
        hit = np.abs(dist) <= radius + tol
        out = set()
        for k in map(tuple, keys[hit]):
            out.update(self.cells[k])
        return np.fromiter(sorted(out), dtype=np.int64, count=len(out))


def slice_scene(scene: Scene, n: np.ndarray, d: float, tol: float, grid: FaceGrid | None = None,
                meshes=None) -> PlaneSlice:
    """Intersect the plane ``n.x = d`` with the scene's faces (see the module docstring).

    ``meshes`` restricts the slice to those object ids (default: all).
    """
    n = np.asarray(n, dtype=np.float64)
    out = PlaneSlice()
    if grid is None:
        grid = FaceGrid(scene)
    cand = grid.faces_near_plane(n, d, tol)
    allowed = None if meshes is None else set(meshes)
    edge_sides: dict = {}  # (mesh, a, b) -> set of sides of faces containing that edge
    edge_pts: dict = {}
    for mid, f in grid.ids[cand]:
        mid, f = int(mid), int(f)
        if allowed is not None and mid not in allowed:
            continue
        mesh = scene.meshes[mid]
        loop = mesh.face(f)
        pts = mesh.vertices[loop]
        s = pts @ n - d
        out.faces_tested += 1
        sign = np.where(s > tol, 1, np.where(s < -tol, -1, 0))
        if np.all(sign == 0):
            out.coplanar_faces.append((mid, f))
            continue
        k = len(loop)
        side = 1 if np.any(sign > 0) else -1
        if np.any(sign > 0) and np.any(sign < 0):
            side = 0
        # Edges of this face lying in the plane: remember from which side this face leaves.
        for i in range(k):
            j = (i + 1) % k
            if sign[i] == 0 and sign[j] == 0:
                key = (mid, *sorted((int(loop[i]), int(loop[j]))))
                edge_sides.setdefault(key, set()).add(side)
                edge_pts[key] = (pts[i], pts[j])
        if side != 0:
            continue  # touches only: nothing blocks by itself
        for p, q in _crossing_pieces(pts, s, sign, n):
            out.segments.append(SliceSegment(p, q, mid, f))
    for key, sides in edge_sides.items():
        p, q = edge_pts[key]
        if 1 in sides and -1 in sides:
            out.segments.append(SliceSegment(p, q, key[0], -1))  # the solid passes through here
        else:
            out.grazing_edges[key] = (p, q)
    return out


def _crossing_pieces(pts, s, sign, n):
    """Pieces of a planar polygon's intersection with the plane (face crosses it).

    Crossing points are where an edge changes strict sign, or a vertex on the plane between
    vertices of opposite signs; they are sorted along the intersection line and paired
    (even-odd rule), which is exact for convex faces and for simple non-convex ones.
    """
    k = len(pts)
    # Symbolic rule for vertices on the plane: give them the sign of the previous nonzero
    # vertex, so that a touching vertex does not count as a crossing.
    eff = sign.copy()
    nz = np.flatnonzero(sign)
    last = sign[nz[-1]]
    for i in range(k):
        if sign[i] == 0:
            eff[i] = last
        else:
            last = sign[i]
    crossings = []
    for i in range(k):
        j = (i + 1) % k
        if eff[i] != eff[j]:
            if sign[j] == 0:
                crossings.append(pts[j])
            elif sign[i] == 0:
                crossings.append(pts[i])
            else:
                t = s[i] / (s[i] - s[j])
                crossings.append(pts[i] + t * (pts[j] - pts[i]))
    if len(crossings) < 2:
        return []
    c = np.array(crossings)
    axis = c[np.argmax(np.linalg.norm(c - c[0], axis=1))] - c[0]
    if not np.any(axis):
        return []
    order = np.argsort((c - c[0]) @ axis)
    c = c[order]
    return [(c[i], c[i + 1]) for i in range(0, len(c) - 1, 2)]
