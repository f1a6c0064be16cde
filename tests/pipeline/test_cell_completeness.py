"""The key test of the complete discontinuity mesh (issue: complete mesh): every output cell
has one backprojection topology at random interior points (tests/pipeline/cellcheck.py).

Mixed cells are allowed only where the exact evaluator's topology change is explained by the
evaluator's plane-tolerance band next to a face-plane D1 curve, by the tolerance zone where a
generator touches the receiver, or by endpoint snapping (cellcheck.py); anything else is a
missing discontinuity and fails. The EEE and horizon excuses are off (``eee=False``,
``horizon=False``): the mesh has those curves (core/surfaces/eee.py, core/surfaces/horizon.py).
"""

import glob
import os
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(ROOT, "tools"))

from cellcheck import check_cells  # noqa: E402
from core.pipeline import build_mesh  # noqa: E402

PEER = os.path.join(ROOT, "..", "shared", "peer-scenes", "olbrich-discontinuitymesh")
SAMPLES = sorted(os.path.basename(p)[:-6] for p in glob.glob(os.path.join(ROOT, "sample_scenes", "*.blend")))
# Peer scenes that fit the time budget (the rest: benchmarks/peer_agreement.py).
# "adjacent": the occluder shares an edge with the light; its D1 curves run right up to the
# light-plane curve (core/cast.py keeps generators that reach the source whole in the D1 test).
# "temple" (~20 s): column footprints (D0) on one floor triangle, EEE curves under the roof.
PEER_FAST = ["adjacent", "backface-light", "circle-light", "contact-shadow", "contact-shadow-d0-coincident",
             "coplanar", "cube", "eee-test", "eight-cubes", "four-boxes", "penetrating-cube", "pile-of-boxes",
             "polygon-plane-intersects-light", "shadow-creep-bug", "three-spheres", "triangle-four-square",
             "temple", "triangle-square", "triangles", "two-cubes", "two-triangles", "wall", "cylinders", "well"]
# Scenes with several lights: each light is its own scene.
PEER_MULTI_LIGHT = ["cube-light", "four-lights", "light-split"]
# man and waffle take minutes: benchmarks/cell_completeness.py.


def _sample_scene(name):
    import bpy

    import cycles_bake as cb

    bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_scenes", name + ".blend"))
    return cb.core_scene()


def _assert_complete(scene, max_faces):
    result = build_mesh(scene)
    st = check_cells(scene, result, per_face=5, max_faces=max_faces, seed=1, horizon=False, eee=False)
    assert st["faces"] > 0
    assert not st["unexplained"], (st["mixed"], st["eee"], st["horizon"],
                                   [(m, f, x.tolist()) for m, f, x, *_ in st["unexplained"][:3]])
    return st


@pytest.mark.slow
@pytest.mark.parametrize("name", SAMPLES)
def test_sample_scene_cells_are_complete(name):
    st = _assert_complete(_sample_scene(name), max_faces=300 if name == "disk_torus" else 600)
    assert st["points"] >= 5 * st["faces"]


@pytest.mark.parametrize("name", PEER_FAST)
def test_peer_scene_cells_are_complete(name):
    from peer_scenes import load_obj

    scene, _ = load_obj(os.path.join(PEER, name + ".obj"))
    _assert_complete(scene, max_faces=300)


@pytest.mark.parametrize("name", PEER_MULTI_LIGHT)
def test_peer_multi_light_scene_cells_are_complete(name):
    from peer_scenes import load_obj_lights

    from core.scene import Scene

    base, lights = load_obj_lights(os.path.join(PEER, name + ".obj"))
    for light in lights:
        result = build_mesh(Scene(light, base.meshes))
        st = check_cells(Scene(light, base.meshes), result, per_face=5, max_faces=300, seed=1, horizon=False,
                         eee=False)
        assert not st["unexplained"], [(m, f, x.tolist()) for m, f, x, *_ in st["unexplained"][:3]]
