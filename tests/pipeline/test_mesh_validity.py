"""Mesh validity of the complete pipeline's output (the issue's "Mesh validity" list), on the
sample scenes and peer scenes, with the independent oracles of tests/arrangement:
no new non-manifold edges, no degenerate or flipped triangles, boundary and Euler
characteristic kept per component, new vertices on the original surface to 1e-9 relative,
UVs (weights) at original corners unchanged, every curve covered by output edges."""

import glob
import os
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "tests", "arrangement"))
sys.path.insert(0, os.path.join(ROOT, "tools"))

from arrangement_oracles import check_subdivision  # noqa: E402
from core.pipeline import build_mesh  # noqa: E402

PEER = os.path.join(ROOT, "..", "shared", "peer-scenes", "olbrich-discontinuitymesh")
SAMPLES = sorted(os.path.basename(p)[:-6] for p in glob.glob(os.path.join(ROOT, "sample_scenes", "*.blend")))


def _check(scene):
    result = build_mesh(scene)
    assert not any(st.faces_failed for st in result.split_stats.values())
    for mid, sub in result.subdivisions.items():
        mesh = scene.meshes[mid]
        curves = [c for c in result.curves.curves if c.receiver[0] == mid]
        check_subdivision(mesh, mid, curves, sub, result.split_stats[mid].tol)
    return result


@pytest.mark.slow
@pytest.mark.parametrize("name", ["box_on_floor", "tetrahedra"])  # the oracles are O(n^2) Python
def test_sample_scene_output_is_valid(name):
    import bpy

    import cycles_bake as cb

    bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_scenes", name + ".blend"))
    result = _check(cb.core_scene())
    assert sum(st.vertices_added for st in result.split_stats.values()) > 0


@pytest.mark.parametrize("name", ["cube", "two-cubes", "penetrating-cube", "contact-shadow-d0-coincident",
                                  "coplanar", "triangle-four-square", "shadow-creep-bug"])
def test_peer_scene_output_is_valid(name):
    from peer_scenes import load_obj

    _check(load_obj(os.path.join(PEER, name + ".obj"))[0])


PEER_ALL = sorted(os.path.basename(p)[:-4] for p in glob.glob(os.path.join(PEER, "*.obj")))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["man", "waffle", "temple", "coplanar", "three-spheres", "well"])
def test_every_receiving_face_is_split(name):
    """No face left unsplit (``SplitStats.faces_failed``) on the large peer scenes: the
    arrangement's fallback leaves a face whole, and a whole floor under ``man`` had one
    cell and values off by 100% (EEE crossing knots making slivers: build_mesh then splits
    that receiver without them, ``eee_stats['pins_reverted']``)."""
    from peer_scenes import load_obj

    if name not in PEER_ALL:
        pytest.skip("peer scenes not available")
    result = build_mesh(load_obj(os.path.join(PEER, name + ".obj"))[0])
    failed = {m: st.faces_failed for m, st in result.split_stats.items() if st.faces_failed}
    assert not failed, (failed, {m: st.notes[:2] for m, st in result.split_stats.items() if st.notes})
