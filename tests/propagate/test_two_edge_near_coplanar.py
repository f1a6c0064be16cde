# SPDX-License-Identifier: GPL-3.0-or-later
"""§4.2 two-edge D1 updates (core.propagate.update_two_edges) for edges that are coplanar
only within the coplanarity tolerance, judged by the evaluator's brute force.

The mesh makes one D1 curve for generators within the tolerance of one plane (and absorbs
their EV / VE wedges, core/surfaces/wedges.py); then the four D2 planes of Lemma 1's jitter
do not pass through the curve but lie within about that tolerance of it. On the torus of
sample_scenes/disk_torus.blend a silhouette edge is parallel to a light edge of the
32-gon disk light only within the tolerance; here a box under a square light, yawed by a
few 1e-5 rad, has the same configuration at every top edge.
"""

from __future__ import annotations

import numpy as np
import pytest

from core.curves import CurveKind
from core.pipeline import build_mesh
from core.surfaces.d1 import coplanarity_tolerance

from tests.propagate.test_propagate import _scene
from tests.propagate.test_updates import _check, _two_edge, local_updates


def _residuals(sc, mr):
    """Distance of each two-edge D1 curve's fourth generator point from the plane of the
    other three, over the coplanarity tolerance."""
    out = []
    L = sc.light.vertices
    for c in mr.curves.for_mesh(0):
        if c.kind != CurveKind.D1 or sorted(g[0] for g in c.generators) != ["edge", "light-edge"]:
            continue
        ed = [g for g in c.generators if g[0] == "edge"][0]
        le = [g for g in c.generators if g[0] == "light-edge"][0]
        A, B = sc.meshes[ed[1]].vertices[[ed[2], ed[3]]]
        C, D = L[le[1]], L[(le[1] + 1) % len(L)]
        n = np.cross(D - C, A - C)
        out.append(abs(float((B - C) @ n)) / np.linalg.norm(n) / coplanarity_tolerance(sc))
    return np.array(out)


@pytest.mark.parametrize("yaw", [1e-5, 3e-5])
def test_two_edge_d1_updates_edges_coplanar_within_tolerance(yaw):
    sc = _scene(yaw)
    mr = build_mesh(sc)
    res = _residuals(sc, mr)
    # the configuration under test: D1 curves of edges that are not exactly coplanar
    assert len(res) >= 8 and np.all(res < 1.0) and np.sum(res > 0.05) >= 8, res
    # probes 1e-5 of the scene off each shared edge: outside the band of the jittered planes
    rows = local_updates(sc, mr, {CurveKind.D1}, 1e-5, keep=_two_edge)
    _check([r for r in rows if "D1" in r[0]], "D1", 40)
