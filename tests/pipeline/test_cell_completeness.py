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


def _cell_leaks(scene, result):
    """Cells (of more than one output face) whose faces lying farther than four coplanarity
    tolerances from every curve of their receiver (beyond endpoint snapping's reach) do not
    all have one backprojection topology at their centroids: the cell joins two regions
    round a gap between curve ends. The face-wise check above cannot see it (each face is
    uniform). Returns ``[(mesh, faces)]``."""
    import collections

    import numpy as np

    from core.propagate import _positions
    from core.shading import _dist_to_segments
    from core.surfaces.d1 import coplanarity_tolerance
    from core.visibility import Evaluator

    ev = Evaluator(scene)
    band = 4.0 * coplanarity_tolerance(scene)
    out = []
    for mid, sub in result.subdivisions.items():
        pos = _positions(scene.meshes[mid], sub)
        off, idx = sub.face_offsets, sub.face_indices
        cen = np.add.reduceat(pos[idx], off[:-1], axis=0) / np.diff(off)[:, None]
        segs = [sg for c in result.curves.for_mesh(mid) for sg in c.segments()]
        if not segs:
            continue
        A = np.array([a for a, _b in segs])
        B = np.array([b for _a, b in segs])
        cells = collections.defaultdict(list)
        for f, c in enumerate(sub.face_cell.tolist()):
            cells[c].append(f)
        far = [f for fs in cells.values() if len(fs) > 1 for f in fs]
        far = [f for f, d in zip(far, _dist_to_segments(cen[far], A, B)) if d > band] if far else []
        if not far:
            continue
        nrm = scene.meshes[mid].face_normals()[sub.face_origin[far]]
        topo = dict(zip(far, (bp.topology() for bp in ev.evaluate(cen[far], nrm, backprojection=True).backprojections)))
        for fs in cells.values():
            if len({topo[f] for f in fs if f in topo}) > 1:
                out.append((mid, fs))
    return out


@pytest.mark.parametrize("name", PEER_FAST + ["cube-light"])
def test_peer_scene_cells_do_not_leak_round_curve_ends(name):
    """Every face of a cell (away from the curves) has the cell's backprojection. On
    'cube-light' (its largest light triangle, tilted: its plane cuts the occluder) the VE
    curves clipped at the light plane ended up to 4 tolerances short of the light-plane
    curve, and the umbra, the penumbra wedges and the lit floor were one cell."""
    from peer_scenes import load_obj

    scene, _ = load_obj(os.path.join(PEER, name + ".obj"))
    assert _cell_leaks(scene, build_mesh(scene)) == []


@pytest.mark.slow
@pytest.mark.parametrize("name", SAMPLES)
def test_sample_scene_cells_do_not_leak_round_curve_ends(name):
    """The same on the sample scenes; on disk_torus an EEE arc stopped 7e-7 beside the
    junction of a face-plane D1 curve and two EV curves (core.pipeline.close_t_junctions
    now closes it)."""
    scene = _sample_scene(name)
    assert _cell_leaks(scene, build_mesh(scene)) == []
