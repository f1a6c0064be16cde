# SPDX-License-Identifier: GPL-3.0-or-later
"""Discontinuity curves: the common currency of every critical-surface kind.

A discontinuity curve is the intersection of a discontinuity surface with a receiving face
(paper §1). Every producer (D0 contact, D1 surfaces, EV/VE/EEV wedges, HVE lines and EEE
quadrics) emits :class:`Curve` objects; the face splitter (``core/arrangement.py``) consumes
them without knowing their kind.

* ``kind``: :class:`CurveKind` (the integer values are the "kind" edge attribute that the
  add-on writes on the curves object: 0 = D0, 1 = D1, 2 = EV, 3 = VE, 4 = EEE: a line
  meeting three edges, ``core/surfaces/eee.py``; 5 = EEV: an occluder vertex and an
  occluder edge, ``core/surfaces/eev.py``; 6 = HVE: a
  horizon vertex of the receiver and an occluder edge, ``core/surfaces/horizon.py``).
* ``points``: an (m, 3) world-space polyline, m >= 2 (line segments have m = 2; the conic
  arcs of EEE surfaces are polylines within the coplanarity tolerance of the exact curve).
* ``receiver``: ``(mesh, face)``, the receiving face the whole polyline lies on.
* ``generators``: a hashable tuple naming the scene features that generate the surface
  (EEE: the three edges, a light edge first when there is one),
  made of :func:`light_edge`, :func:`light_vertex`, :func:`edge`, :func:`vertex` and
  :func:`face` tags, so that curves of the same surface can be grouped and compared.
* ``surface``: the index of the generating surface in its producer's list, or -1.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

__all__ = ["CurveKind", "Curve", "light_edge", "light_vertex", "edge", "vertex", "face"]


class CurveKind(IntEnum):
    D0 = 0  # contact: irradiance itself jumps
    D1 = 1  # first derivative jumps (paper: coplanar edges, or a face plane, meeting the light)
    EV = 2  # light edge x occluder vertex wedge (D2)
    VE = 3  # light vertex x occluder edge wedge (D2)
    EEE = 4  # a line meeting three edges (ruled quadric; surfaces/eee.py)
    EEV = 5  # occluder vertex x occluder edge, rays meeting the light (non-emitter EV, D2)
    HVE = 6  # horizon vertex (receiver plane x light boundary) x occluder edge (surfaces/horizon.py)


def light_edge(i: int) -> tuple:
    return ("light-edge", int(i))


def light_vertex(i: int) -> tuple:
    return ("light-vertex", int(i))


def edge(mesh: int, a: int, b: int) -> tuple:
    """An occluder edge, by its two vertex indices (unordered)."""
    a, b = sorted((int(a), int(b)))
    return ("edge", int(mesh), a, b)


def vertex(mesh: int, v: int) -> tuple:
    return ("vertex", int(mesh), int(v))


def face(mesh: int, f: int) -> tuple:
    return ("face", int(mesh), int(f))


@dataclass(frozen=True, eq=False)
class Curve:
    kind: CurveKind
    points: np.ndarray
    receiver: tuple
    generators: tuple = ()
    surface: int = -1  # index of the generating surface in its producer's list (stats)

    def __post_init__(self):
        pts = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        if len(pts) < 2:
            raise ValueError("a curve needs at least two points")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "kind", CurveKind(self.kind))
        object.__setattr__(self, "receiver", (int(self.receiver[0]), int(self.receiver[1])))

    @property
    def length(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.points, axis=0), axis=1)))

    def segments(self) -> np.ndarray:
        """(m - 1, 2, 3) consecutive point pairs."""
        return np.stack([self.points[:-1], self.points[1:]], axis=1)
