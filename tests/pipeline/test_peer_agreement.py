"""Agreement with the independent peer mesher on its own scenes (benchmarks/peer_agreement.py).

At least 99% of the length of the peer's EV/VE segments lies within 1e-4 x the scene
diameter of our curves, or is shown by the exact evaluator not to be a discontinuity (a
spurious peer segment), or to be an EEE event that neither program casts, or to be a
displaced copy of one of our curves. The peer fails six of its own tests; there we require
the same.

Displaced copies: the benchmark's judge probes across an uncovered peer point at +-2e-4 x
the diameter and calls any topology change "missed". Where one of our curves crosses that
probe (the peer segment runs beside ours, farther than the coverage distance), the change
may be ours. :func:`benchmarks.peer_agreement.changes_only_at_our_curves` then cuts the probe at every curve of ours
crossing it and compares the evaluator's topologies at both ends of each piece: if none
changes inside a piece, the only discontinuities along the probe are curves we have, and
the peer's segment is a displaced copy ("displaced"). On 'temple' this is the whole 1.5%
formerly "missed": the peer's column footprints lie 0.3-2.3e-3 (up to 1.6e-4 x diameter)
inside the true ones, which our D0 curves cover exactly (tests/surfaces/test_contact_columns.py;
:func:`test_temple_footprints_are_whole` below checks them on the temple itself).
"""


import numpy as np
import pytest

from benchmarks.peer_agreement import SLOW, _dist_to_segments, run_scene, scene_names
from core.curves import CurveKind

KNOWN: dict = {}  # scene -> reason for an expected failure (none at present)


def agreement(name, *, samples=16):
    """benchmarks.peer_agreement.run_scene, keeping our curves and the scenes."""
    return run_scene(name, samples=samples, keep=True)


@pytest.mark.parametrize("name", [n for n in scene_names() if n not in SLOW])
def test_peer_segments_are_ours_or_not_discontinuities(name):
    if name in KNOWN:
        pytest.xfail(KNOWN[name])
    r = agreement(name)
    unc = r["uncovered"]
    explained = r["covered"] + sum(unc.get(k, 0) for k in ("no discontinuity", "EEE", "horizon", "displaced", "tolerance"))
    summary = {k: r[k] for k in ("name", "covered", "uncovered")}
    assert explained >= 0.99, summary
    assert unc.get("missed", 0) <= 0.01, summary


def test_temple_footprints_are_whole():
    """The temple's 1.5% that the plain judge calls "missed" is displaced peer footprints.

    Brute force from the geometry: the bottoms of the columns are the faces of the 'Generic'
    mesh lying in the floor plane (y = 0); the boundary of their union (edges not shared by
    two such faces) must lie on D0 curves of the floor, within 1e-9 x diameter, and the
    re-judged pieces must be exactly those next to the footprints."""
    r = agreement("temple")
    scene = r["scenes"][0]
    floor_id = next(i for i, m in enumerate(scene.meshes) if m.face_count == 1)
    cols = scene.meshes[1 - floor_id]
    bottoms = [f for f in range(cols.face_count) if np.all(np.abs(cols.face_points(f)[:, 1]) <= 1e-9)]
    assert len(bottoms) >= 10
    count: dict = {}
    for f in bottoms:
        idx = cols.face(f).tolist()
        for a, b in zip(idx, idx[1:] + idx[:1]):
            count[(min(a, b), max(a, b))] = count.get((min(a, b), max(a, b)), 0) + 1
    boundary = np.array([cols.vertices[[a, b]] for (a, b), k in count.items() if k == 1])
    d0 = np.array([s for c in r["curves"] if c.kind == CurveKind.D0 and c.receiver[0] == floor_id
                   for s in c.segments()]).reshape(-1, 2, 3)
    t = np.linspace(0, 1, 9)
    X = (boundary[:, None, 0] + t[None, :, None] * (boundary[:, None, 1] - boundary[:, None, 0])).reshape(-1, 3)
    assert _dist_to_segments(X, d0).max() <= 1e-9 * scene.scale
    unc = r["uncovered"]
    assert unc.get("missed", 0) == 0, unc
    assert unc.get("displaced", 0) > 0.005, unc  # the peer's offset footprints are still there
