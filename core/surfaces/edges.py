# SPDX-License-Identifier: GPL-3.0-or-later
"""Edge topology of the occluders: unique edges with their incident faces.

Finding critical surfaces (D1 here, EV/VE wedges later) starts from the scene's edges.
An edge of mesh ``m`` is the unordered vertex pair ``(a, b)``, ``a < b``; it knows every
face corner that runs along it. For each incident face we keep the *interior direction*
``w = n_f x (q - p)`` normalised, where ``p -> q`` is the edge in that face's winding.
``w`` lies in the face plane, is perpendicular to the edge and points into the face.
It does not depend on how the face is oriented (flipping the winding flips both ``n_f``
and ``q - p``), so silhouette tests built on it are immune to inconsistent normals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scene import Mesh

__all__ = ["EdgeTable", "edge_table", "incidence_reach"]


@dataclass(frozen=True, eq=False)
class EdgeTable:
    """Unique edges of one mesh (arrays aligned on the edge index)."""

    mesh: int  # object id
    verts: np.ndarray  # (E, 2) vertex indices, a < b
    p: np.ndarray  # (E, 3) position of verts[:, 0]
    q: np.ndarray  # (E, 3) position of verts[:, 1]
    face_offsets: np.ndarray  # (E + 1,) CSR into the incidence arrays
    faces: np.ndarray  # (I,) incident face index
    corners: np.ndarray  # (I,) corner (edge index within the face) of that incidence
    interior: np.ndarray  # (I, 3) unit interior direction w of the face at this edge

    @property
    def count(self) -> int:
        return len(self.verts)

    def valence(self) -> np.ndarray:
        return np.diff(self.face_offsets)

    def incidences(self, e: int) -> slice:
        return slice(int(self.face_offsets[e]), int(self.face_offsets[e + 1]))


def edge_table(mesh: Mesh, mesh_id: int) -> EdgeTable:
    """Build the :class:`EdgeTable` of ``mesh`` (vectorised; O(C log C) in the corners)."""
    off = mesh.face_offsets
    idx = mesh.face_indices
    ncorner = len(idx)
    face_of_corner = np.repeat(np.arange(mesh.face_count), np.diff(off))
    corner_in_face = np.arange(ncorner) - off[face_of_corner]
    nxt = np.arange(ncorner) + 1
    nxt[off[1:] - 1] = off[:-1]
    v0 = idx
    v1 = idx[nxt]
    lo = np.minimum(v0, v1)
    hi = np.maximum(v0, v1)
    keep = lo != hi  # a corner repeated in a face gives no edge
    lo, hi, v0, v1 = lo[keep], hi[keep], v0[keep], v1[keep]
    fidx, cidx = face_of_corner[keep], corner_in_face[keep]
    order = np.lexsort((hi, lo))
    lo, hi, v0, v1, fidx, cidx = (x[order] for x in (lo, hi, v0, v1, fidx, cidx))
    new = np.ones(len(lo), dtype=bool)
    new[1:] = (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])
    starts = np.flatnonzero(new)
    offsets = np.append(starts, len(lo)).astype(np.int64)
    verts = np.stack([lo[starts], hi[starts]], axis=1)

    normals = mesh.face_normals()
    pts = mesh.vertices
    d = pts[v1] - pts[v0]  # edge in the face's own winding
    w = np.cross(normals[fidx], d)
    wl = np.linalg.norm(w, axis=1)
    ok = wl > 0
    w[ok] /= wl[ok, None]
    return EdgeTable(
        mesh=mesh_id,
        verts=verts,
        p=pts[verts[:, 0]],
        q=pts[verts[:, 1]],
        face_offsets=offsets,
        faces=fidx,
        corners=cidx,
        interior=w,
    )


def incidence_reach(mesh: Mesh, t: EdgeTable) -> np.ndarray:
    """(I,) how far each incident face reaches from its edge along its interior direction
    (the scale of the silhouette tests: a face tilted by a tiny angle but reaching far
    counts as leaving the plane)."""
    inc_edge = np.repeat(np.arange(t.count), t.valence())
    reach = np.empty(len(t.faces))
    for j, (f, e) in enumerate(zip(t.faces.tolist(), inc_edge.tolist())):
        reach[j] = float(np.max((mesh.face_points(f) - t.p[e]) @ t.interior[j]))
    return reach
