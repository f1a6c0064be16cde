# SPDX-License-Identifier: GPL-3.0-or-later
"""D2 updates (EV, VE, EEV) bring the cycles to the configuration of cell b's side
(core.propagate._to_side), judged by the evaluator's brute force.

The arrangement merges curve ends within a few coplanarity tolerances
(core/pipeline.py ``snap_endpoints``), which turns a segment off its wedge plane by up to
that distance: on sample_scenes/disk_torus.blend (a 32- or 64-gon light, torus silhouette
edges nearly parallel to light edges) such segments carry VE curves whose plane runs beside
the shared edge, so both cells next to the edge are on one side of it and the
backprojection does not change there. Here that is made directly: every shared edge on one
EV / VE curve is moved off the curve's plane by a few 1e-6 of the scene (as a snapped end
moves it), and updated from brute force just beside the moved edge. Moved to cell b's side
of the plane, nothing changes (before the fix: 'chain not in the backprojection', or an
EV notch inserted twice); moved to cell a's side, the event is crossed inside cell b.
"""

from __future__ import annotations

import numpy as np
import pytest

from core import propagate as P
from core.backprojection3d import FeatureTable, canonical
from core.curves import CurveKind
from core.d1_update import UpdateError
from core.pipeline import build_mesh
from core.visibility import Evaluator

from tests.propagate.test_updates import _two_boxes, edge_frame


def _moved_edge_rows(sc, mr, kinds, shift, probe=1e-7):
    """``(kind, expected, ours)`` for shared edges on one curve of ``kinds`` (and nothing
    else): the edge's midpoint moved by ``shift`` (relative to the scene size) across it,
    towards cell b if positive; the cycles just on cell a's side of the moved point are
    updated; expected: brute force just beyond the moved point if it is on b's side of the
    plane, else just beyond the unmoved one."""
    ev = Evaluator(sc)
    table = FeatureTable(sc, ev.tol)
    geo = P._Geo(sc, table)
    R = sc.scale
    out = []
    for mid, sub in mr.subdivisions.items():
        g = P._Graph(sc, mid, sub, mr.curves.for_mesh(mid), 1e-6 * R)
        jobs, X, N = [], [], []
        for a in sorted(g.adj):
            for b, fa, fb, key in g.adj[a]:
                curves = g.curves_on(key, [fa, fb])
                if len(curves) != 1 or curves[0].kind not in kinds or g.origin[fa] != g.origin[fb]:
                    continue
                p, q = g.pos[key[0]], g.pos[key[1]]
                n = g.fn[int(g.origin[fb])]
                xs, side = edge_frame(g, fb, key)
                if (g.centroid[fb] - xs) @ side < 10 * abs(shift) * R or (xs - g.centroid[fa]) @ side < 10 * abs(shift) * R:
                    continue
                xm = xs + shift * R * side
                jobs.append((g, fa, fb, q - p, xm, curves[0]))
                X += [xm - probe * R * side, (xm if shift > 0 else xs) + probe * R * side]
                N += [n, n]
        if not jobs:
            continue
        r = ev.evaluate(np.array(X), np.array(N), backprojection=True)
        for j, (g, fa, fb, edge, xm, c) in enumerate(jobs):
            ta, tb = r.backprojections[2 * j].topology(), r.backprojections[2 * j + 1].topology()
            if (ta == tb) != (shift > 0):
                continue  # another curve within the shift, or a hidden event
            ctx = P._Ctx(geo, table, xm, g.centroid[fb], g.fn[int(g.origin[fb])], table.tol, 1e-9 * R)
            ctx.xa, ctx.edge_dir = g.centroid[fa], edge
            try:
                res = canonical(P._apply_curve(ta, c, ctx, "symbolic"))
            except UpdateError as e:
                res = f"error: {e}"
            out.append((c.kind.name, tb, res))
    return out


@pytest.mark.parametrize("scene", ["two_boxes", "random11"])
@pytest.mark.parametrize("towards", ["b", "a"])
def test_d2_update_beside_a_moved_edge(scene, towards):
    from tests.surfaces.test_wedges import random_scene

    sc = _two_boxes() if scene == "two_boxes" else random_scene(11, 3)
    rows = _moved_edge_rows(sc, build_mesh(sc), {CurveKind.EV, CurveKind.VE}, 3e-6 if towards == "b" else -3e-6)
    assert len(rows) >= 30 and {"EV", "VE"} <= {r[0] for r in rows}, len(rows)
    bad = [r for r in rows if r[2] != r[1]]
    assert not bad, (len(bad), len(rows), bad[:2])


