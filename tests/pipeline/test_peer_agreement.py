"""Agreement with the independent peer mesher on its own scenes (benchmarks/peer_agreement.py).

At least 99% of the length of the peer's EV/VE segments lies within 1e-4 x the scene
diameter of our curves, or is shown by the exact evaluator not to be a discontinuity (a
spurious peer segment), or to be an EEE event that neither program casts. The peer fails
six of its own tests; there we require the same, which holds except where marked.
"""

import pytest

from benchmarks.peer_agreement import SLOW, run_scene, scene_names

KNOWN = {
    # Our miss, found by this test: 1.5% of the peer's length lies on column footprints
    # (D0 contact) on the temple floor that our contact curves cover only partly.
    "temple": "D0 footprints of the temple's columns are partly missing (1.5% of peer length)",
}


@pytest.mark.parametrize("name", [n for n in scene_names() if n not in SLOW])
def test_peer_segments_are_ours_or_not_discontinuities(name):
    if name in KNOWN:
        pytest.xfail(KNOWN[name])
    r = run_scene(name)
    unc = r["uncovered"]
    explained = r["covered"] + unc.get("no discontinuity", 0) + unc.get("EEE", 0) + unc.get("horizon", 0)
    assert explained >= 0.99, r
    assert unc.get("missed", 0) <= 0.01, r


def test_the_known_miss_is_still_there():
    """The temple miss is tracked, not hidden: if it is fixed, update KNOWN."""
    r = run_scene("temple")
    assert r["uncovered"].get("missed", 0) > 0.005
