# SPDX-License-Identifier: GPL-3.0-or-later
"""How each original face of a receiver maps to output polygons (Blender-free).

A discontinuity mesh (Ghali & Stewart 1996, sections 1 and 5) splits every receiving
face along the curves where illumination loses smoothness. The Blender layer writes the
result back without knowing how it was computed; this module is the contract between
the two. A :class:`Subdivision` says, for every original face, which output polygons
replace it:

* output vertices: ``vertex_origin[i]`` is the original vertex index the output vertex
  *is* (its local coordinates are then copied bit for bit), or ``-1`` for a new vertex,
  whose world position is ``vertex_position[i]``;
* output faces in CSR form (``face_offsets``, ``face_indices`` over output vertices),
  grouped by original face: ``face_origin`` is non-decreasing;
* for every output corner, interpolation weights over the corners *of its origin face*
  (CSR ``weight_offsets``; ``weight_corner`` is the corner's position 0..n-1 within the
  origin face, ``weight_value`` the weight; weights of one corner sum to 1). Every
  interpolable corner attribute (UV maps, colours, normals) is the weighted sum; other
  attributes take the value of the heaviest corner;
* optionally ``face_cell``: the discontinuity-mesh cell (paper §1) of every output face,
  an id numbered over the whole mesh, or ``None`` when unknown (e.g. :func:`identity`).

:func:`identity` is the trivial subdivision (every face maps to itself); it is what the
add-on writes until the face-splitting stage lands.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Subdivision", "identity"]


@dataclass(eq=False)
class Subdivision:
    """Per-original-face description of output polygons (see the module docstring)."""

    vertex_origin: np.ndarray  # (V,) int64, original vertex index or -1
    vertex_position: np.ndarray  # (V, 3) float64 world positions (used where origin == -1)
    face_offsets: np.ndarray  # (F + 1,) int64
    face_indices: np.ndarray  # (C,) int64, output vertex per output corner
    face_origin: np.ndarray  # (F,) int64, original face index, non-decreasing
    weight_offsets: np.ndarray  # (C + 1,) int64
    weight_corner: np.ndarray  # (W,) int64, corner position within the origin face
    weight_value: np.ndarray  # (W,) float64
    face_cell: np.ndarray | None = None  # (F,) int64 cell id per output face, optional

    @property
    def face_count(self) -> int:
        return len(self.face_offsets) - 1

    @property
    def corner_count(self) -> int:
        return len(self.face_indices)

    @property
    def triangle_count(self) -> int:
        """Triangles of a fan triangulation of every output polygon."""
        return int(np.sum(np.diff(self.face_offsets) - 2))

    def corner_face(self) -> np.ndarray:
        """(C,) output face index of every output corner."""
        return np.repeat(np.arange(self.face_count), np.diff(self.face_offsets))

    def dominant_corner(self) -> np.ndarray:
        """(C,) for every output corner, the origin-face corner position with the largest
        weight (ties: the first)."""
        out = np.empty(self.corner_count, dtype=np.int64)
        off = self.weight_offsets
        for c in range(self.corner_count):
            a, b = off[c], off[c + 1]
            out[c] = self.weight_corner[a + int(np.argmax(self.weight_value[a:b]))]
        return out

    def validate(self, original_face_sizes: np.ndarray, original_vertex_count: int) -> None:
        """Raise ValueError if this is not a consistent description of a mesh with faces
        of the given sizes and that many vertices."""
        sizes = np.asarray(original_face_sizes, dtype=np.int64)
        V = len(self.vertex_origin)
        if self.vertex_position.shape != (V, 3):
            raise ValueError("subdivision: vertex_position must be (V, 3)")
        if np.any(self.vertex_origin >= original_vertex_count) or np.any(self.vertex_origin < -1):
            raise ValueError("subdivision: vertex origin out of range")
        off = self.face_offsets
        if off[0] != 0 or off[-1] != len(self.face_indices) or np.any(np.diff(off) < 3):
            raise ValueError("subdivision: malformed output faces")
        if self.face_indices.size and (self.face_indices.min() < 0 or self.face_indices.max() >= V):
            raise ValueError("subdivision: output face refers to a missing vertex")
        if len(self.face_origin) != self.face_count or np.any(np.diff(self.face_origin) < 0):
            raise ValueError("subdivision: face_origin must be one non-decreasing entry per face")
        if self.face_origin.size and (self.face_origin.min() < 0 or self.face_origin.max() >= len(sizes)):
            raise ValueError("subdivision: face origin out of range")
        w = self.weight_offsets
        if len(w) != self.corner_count + 1 or w[0] != 0 or w[-1] != len(self.weight_corner) or np.any(np.diff(w) < 1):
            raise ValueError("subdivision: every output corner needs at least one weight")
        owner = np.repeat(self.face_origin[self.corner_face()], np.diff(w))
        if np.any(self.weight_corner < 0) or np.any(self.weight_corner >= sizes[owner]):
            raise ValueError("subdivision: weight refers to a corner outside the origin face")
        sums = np.add.reduceat(self.weight_value, w[:-1]) if len(w) > 1 else np.zeros(0)
        if not np.allclose(sums, 1.0, rtol=0, atol=1e-9):
            raise ValueError("subdivision: corner weights must sum to 1")
        if self.face_cell is not None:
            cell = np.asarray(self.face_cell)
            if cell.shape != (self.face_count,) or (cell.size and cell.min() < 0):
                raise ValueError("subdivision: face_cell must be one non-negative id per output face")


def identity(mesh) -> Subdivision:
    """The trivial subdivision of ``mesh`` (anything with ``vertices`` (n, 3),
    ``face_offsets`` and ``face_indices`` in CSR form, e.g. :class:`core.scene.Mesh`):
    every face maps to itself, every vertex to itself, every corner to itself."""
    off = np.asarray(mesh.face_offsets, dtype=np.int64)
    idx = np.asarray(mesh.face_indices, dtype=np.int64)
    verts = np.asarray(mesh.vertices, dtype=np.float64).reshape(-1, 3)
    F = len(off) - 1
    C = len(idx)
    sizes = np.diff(off)
    local = np.arange(C, dtype=np.int64) - np.repeat(off[:-1], sizes)
    return Subdivision(
        vertex_origin=np.arange(len(verts), dtype=np.int64),
        vertex_position=verts.copy(),
        face_offsets=off.copy(),
        face_indices=idx.copy(),
        face_origin=np.arange(F, dtype=np.int64),
        weight_offsets=np.arange(C + 1, dtype=np.int64),
        weight_corner=local,
        weight_value=np.ones(C, dtype=np.float64),
    )
