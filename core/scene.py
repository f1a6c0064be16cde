# SPDX-License-Identifier: GPL-3.0-or-later
"""The scene model: an area light and polygon meshes, in world space, float64.

This is the contract between ``addon`` (which reads Blender data) and every algorithm
in ``core``. It holds no Blender objects.

* :class:`Light` is a convex planar polygon. It is one-sided: it emits along its normal
  ``n = normalize((v1 - v0) x (v2 - v0))``, i.e. its vertices run counter-clockwise seen
  from the lit side. Its radiance ``L`` is linear RGB in W sr^-1 m^-2, with light colour,
  exposure, normalisation and film exposure already folded in by the caller.
* :class:`Mesh` is a vertex array plus faces (n-gons allowed) in CSR form
  (``face_offsets``, ``face_indices``). A mesh may receive light, occlude it, or both.
  Face ``f`` of mesh ``m`` is addressed everywhere as the pair ``(m, f)``; its edge ``e``
  runs from corner ``e`` to corner ``e + 1`` (cyclically).
* :class:`Scene` is one light plus meshes; ``meshes[i]`` has object id ``i``.

Validation raises :class:`SceneError` with a message fit for a user.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

__all__ = ["SceneError", "Light", "Mesh", "Scene"]

#: Largest coordinate magnitude accepted. float64 predicates keep ~1e-16 relative
#: precision, but Blender stores float32; beyond this, float32 spacing exceeds 1 unit.
MAX_COORDINATE = 1.0e7


class SceneError(ValueError):
    """Bad input: the message says what is wrong, in words a user can act on."""


def _as_points(a, what: str) -> np.ndarray:
    arr = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise SceneError(f"{what}: expected an (n, 3) array of points, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SceneError(f"{what}: coordinates must be finite (found NaN or infinity)")
    if arr.size and np.max(np.abs(arr)) > MAX_COORDINATE:
        raise SceneError(
            f"{what}: coordinates up to {np.max(np.abs(arr)):.3g} exceed the supported "
            f"range of {MAX_COORDINATE:.0e}; move the scene nearer the origin or scale it down"
        )
    return arr


@dataclass(frozen=True, eq=False)
class Light:
    """A one-sided convex planar polygon light (see the module docstring)."""

    vertices: np.ndarray
    radiance: np.ndarray = field(default_factory=lambda: np.ones(3))

    def __post_init__(self):
        v = _as_points(self.vertices, "light")
        object.__setattr__(self, "vertices", v)
        rad = np.asarray(self.radiance, dtype=np.float64).reshape(-1)
        if rad.size == 1:
            rad = np.repeat(rad, 3)
        if rad.shape != (3,) or not np.all(np.isfinite(rad)) or np.any(rad < 0):
            raise SceneError("light: radiance must be three finite, non-negative numbers")
        object.__setattr__(self, "radiance", rad)
        if len(v) < 3:
            raise SceneError("light: a polygon light needs at least 3 vertices")
        if self.area <= 0.0:
            raise SceneError("light: the light polygon has zero area")
        # Convex and planar, with a tolerance relative to the light's own size.
        n = self.normal
        size = float(np.max(np.ptp(v, axis=0)))
        off = (v - v[0]) @ n
        if np.max(np.abs(off)) > 1e-6 * size:  # float32 inputs are ~6e-8 off
            raise SceneError("light: the light polygon is not planar")
        k = len(v)
        for i in range(k):
            a, b, c = v[i], v[(i + 1) % k], v[(i + 2) % k]
            if np.dot(np.cross(b - a, c - b), n) < -1e-6 * size * size:
                raise SceneError("light: the light polygon is not convex")

    @property
    def normal(self) -> np.ndarray:
        """Unit emission direction (Newell's normal of the vertex loop)."""
        v = self.vertices
        w = np.roll(v, -1, axis=0)
        nn = np.array(
            [
                np.sum((v[:, 1] - w[:, 1]) * (v[:, 2] + w[:, 2])),
                np.sum((v[:, 2] - w[:, 2]) * (v[:, 0] + w[:, 0])),
                np.sum((v[:, 0] - w[:, 0]) * (v[:, 1] + w[:, 1])),
            ]
        )
        length = np.linalg.norm(nn)
        return nn / length if length > 0 else nn

    @property
    def area(self) -> float:
        v = self.vertices
        w = np.roll(v, -1, axis=0)
        return 0.5 * float(np.linalg.norm(np.cross(v, w).sum(axis=0)))

    @property
    def centroid(self) -> np.ndarray:
        return self.vertices.mean(axis=0)

    @property
    def offset(self) -> float:
        """Plane offset d with the light plane {x : n.x = d}."""
        return float(self.normal @ self.vertices[0])

    @classmethod
    def rectangle(cls, center, u_half, v_half, radiance=1.0) -> "Light":
        """Rectangle centre +- u_half +- v_half, emitting along u_half x v_half."""
        c, u, w = (np.asarray(x, dtype=np.float64) for x in (center, u_half, v_half))
        verts = np.array([c - u - w, c + u - w, c + u + w, c - u + w])
        return cls(verts, radiance)


@dataclass(frozen=True, eq=False)
class Mesh:
    """Polygon mesh in world space; faces in CSR form (see the module docstring)."""

    name: str
    vertices: np.ndarray
    face_offsets: np.ndarray
    face_indices: np.ndarray
    receiver: bool = True
    occluder: bool = True

    def __post_init__(self):
        object.__setattr__(self, "vertices", _as_points(self.vertices, f"mesh '{self.name}'"))
        off = np.ascontiguousarray(np.asarray(self.face_offsets, dtype=np.int64))
        idx = np.ascontiguousarray(np.asarray(self.face_indices, dtype=np.int64))
        object.__setattr__(self, "face_offsets", off)
        object.__setattr__(self, "face_indices", idx)
        if off.ndim != 1 or len(off) < 1 or off[0] != 0 or off[-1] != len(idx):
            raise SceneError(f"mesh '{self.name}': malformed face offsets")
        if np.any(np.diff(off) < 3):
            raise SceneError(f"mesh '{self.name}': every face needs at least 3 corners")
        if idx.size and (idx.min() < 0 or idx.max() >= len(self.vertices)):
            raise SceneError(f"mesh '{self.name}': face refers to a missing vertex")

    @classmethod
    def from_faces(cls, name: str, vertices, faces: Iterable[Sequence[int]], **kw) -> "Mesh":
        faces = [list(f) for f in faces]
        offsets = np.zeros(len(faces) + 1, dtype=np.int64)
        offsets[1:] = np.cumsum([len(f) for f in faces])
        flat = np.fromiter((i for f in faces for i in f), dtype=np.int64, count=int(offsets[-1]))
        return cls(name, vertices, offsets, flat, **kw)

    @property
    def face_count(self) -> int:
        return len(self.face_offsets) - 1

    def face(self, f: int) -> np.ndarray:
        """Vertex indices of face ``f``, in loop order."""
        return self.face_indices[self.face_offsets[f] : self.face_offsets[f + 1]]

    def face_points(self, f: int) -> np.ndarray:
        return self.vertices[self.face(f)]

    def face_normals(self) -> np.ndarray:
        """Unit Newell normals of all faces, (F, 3); zero rows for degenerate faces."""
        v = self.vertices[self.face_indices]
        nxt = np.arange(len(self.face_indices)) + 1
        ends = self.face_offsets[1:]
        starts = self.face_offsets[:-1]
        nxt[ends - 1] = starts  # wrap each loop
        w = self.vertices[self.face_indices[nxt]]
        cross = np.cross(v, w)
        sums = np.add.reduceat(cross, starts, axis=0) if len(starts) else np.zeros((0, 3))
        length = np.linalg.norm(sums, axis=1)
        out = np.zeros_like(sums)
        ok = length > 0
        out[ok] = sums[ok] / length[ok, None]
        return out


@dataclass(eq=False)
class Scene:
    """One light and its meshes. ``meshes[i]`` has object id ``i``."""

    light: Light
    meshes: list = field(default_factory=list)

    @property
    def scale(self) -> float:
        """Scene diameter (bounding-box diagonal of light and meshes): the unit of all
        relative tolerances in ``core``."""
        pts = [self.light.vertices] + [m.vertices for m in self.meshes if len(m.vertices)]
        allp = np.concatenate(pts, axis=0)
        d = float(np.linalg.norm(allp.max(axis=0) - allp.min(axis=0)))
        return d if d > 0 else 1.0

    def occluders(self):
        """(object id, Mesh) for every occluding mesh."""
        return [(i, m) for i, m in enumerate(self.meshes) if m.occluder]

    def receivers(self):
        """(object id, Mesh) for every receiving mesh."""
        return [(i, m) for i, m in enumerate(self.meshes) if m.receiver]
