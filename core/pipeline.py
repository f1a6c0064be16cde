# SPDX-License-Identifier: GPL-3.0-or-later
"""The discontinuity mesh pipeline: find and cast every critical surface, per receiver.

Phases (each timed, each reporting progress through ``progress(phase, done, total)``):

1. **finding**: D1 surfaces (``surfaces/d1.py``, §3) and, where available, D0 contacts and
   EV/VE wedges;
2. **casting**: each surface's visible part on the receivers (``cast.py`` for D1 by
   flatland meshing, §3.1);

The result is a flat list of :class:`~core.curves.Curve` plus statistics that the add-on
puts into ``--stats``. Core knows nothing of Blender; the callback may raise
:class:`Cancelled` to stop between surfaces.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from .cast import cast_d1_surfaces
from .curves import CurveKind
from .scene import Scene
from .surfaces.d1 import coplanarity_tolerance, find_d1_surfaces

__all__ = ["Cancelled", "CurveResult", "find_curves"]


class Cancelled(Exception):
    """Raised by a progress callback to stop the pipeline."""


@dataclass
class CurveResult:
    curves: list
    seconds: dict = field(default_factory=dict)  # phase -> seconds
    d1_surfaces_found: int = 0
    d1_failures: list = field(default_factory=list)
    faces_tested: int = 0

    def for_mesh(self, mesh_id: int) -> list:
        return [c for c in self.curves if c.receiver[0] == mesh_id]

    def receiver_stats(self, mesh_id: int) -> dict:
        """Counts for one receiver: curves per kind, D1 surfaces with curves on it."""
        mine = self.for_mesh(mesh_id)
        counts = {k.name: 0 for k in CurveKind if k != CurveKind.EEE}
        for c in mine:
            counts[c.kind.name] += 1
        d1 = [c for c in mine if c.kind == CurveKind.D1]
        return {
            "curves": counts,
            "d1_surfaces_found": self.d1_surfaces_found,
            "d1_surfaces_cast": len({c.surface for c in d1}),
            "d1_segments_cast": len(d1),
        }


def find_curves(scene: Scene, *, kinds=("D1",), progress=None) -> CurveResult:
    """Every discontinuity curve of the requested kinds on the scene's receivers."""
    tol = coplanarity_tolerance(scene)
    res = CurveResult(curves=[])
    report = progress or (lambda phase, done, total: None)
    t0 = time.perf_counter()
    surfaces = find_d1_surfaces(scene, tol=tol) if "D1" in kinds else []
    res.d1_surfaces_found = len(surfaces)
    res.seconds["finding"] = time.perf_counter() - t0
    report("finding", 1, 1)
    t0 = time.perf_counter()
    if surfaces:
        curves, st = cast_d1_surfaces(scene, surfaces, tol=tol)
        res.curves.extend(curves)
        res.d1_failures = st.failures
        res.faces_tested += st.faces_tested
    res.seconds["casting"] = time.perf_counter() - t0
    report("casting", 1, 1)
    return res
