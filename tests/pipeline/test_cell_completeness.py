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


_BOX_FACES = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]


def _square_light(nL, u, c, s):
    """A square light of half side ``s`` centred at ``c`` facing ``nL`` (``u`` is turned
    into the plane), its vertices counter-clockwise about ``nL``."""
    import numpy as np

    from core.scene import Light

    u = np.cross(nL, u)
    u /= np.linalg.norm(u)
    v = np.cross(nL, u)
    L = np.array([c - s * u - s * v, c + s * u - s * v, c + s * u + s * v, c - s * u + s * v])
    if np.cross(L[1] - L[0], L[2] - L[0]) @ nL < 0:
        L = L[::-1]
    return Light(L)


def _tilted_normal(tilt, az):
    import math

    import numpy as np

    return np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), -math.cos(tilt)])


def _random_rotation(rng):
    """The rotation of a random unit quaternion (four normal draws)."""
    import numpy as np

    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _floor():
    import numpy as np

    from core.scene import Mesh

    return Mesh.from_faces("Floor", np.array([[-4, -4, 0], [4, -4, 0], [4, 4, 0], [-4, 4, 0.0]]), [[0, 1, 2, 3]],
                           occluder=False)


def _box(name, c0, h0, R):
    """A box of half sizes ``h0`` turned by ``R`` about its centre ``c0``."""
    import numpy as np

    from core.scene import Mesh

    V = np.array([[sx * h0[0], sy * h0[1], sz * h0[2]] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)])
    return Mesh.from_faces(name, V @ R.T + c0, _BOX_FACES)


def _two_boxes_under_a_tilted_light(seed):
    """A random scene: a tilted square light (its plane often cuts a box), a floor, two
    rotated boxes clear of the floor and of each other (bounding spheres apart)."""
    import math

    import numpy as np

    from core.scene import Scene

    rng = np.random.default_rng(seed)
    nL = _tilted_normal(rng.uniform(0.2, 1.2), rng.uniform(0, 2 * math.pi))
    c, s = np.array([0, 0, rng.uniform(1.5, 3.0)]), rng.uniform(0.2, 0.6)
    light = _square_light(nL, [0, 0, 1.0], c, s)
    meshes = [_floor()]
    placed = []
    while len(placed) < 2:
        c0 = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8), rng.uniform(0.4, 1.6)])
        h0 = rng.uniform(0.1, 0.4, 3)
        R = _random_rotation(rng)
        r0 = np.linalg.norm(h0)
        if c0[2] - r0 <= 0.01 or any(np.linalg.norm(c0 - c1) <= r0 + r1 for c1, r1 in placed):
            continue
        placed.append((c0, r0))
        meshes.append(_box(f"Box{len(placed)}", c0, h0, R))
    return Scene(light, meshes)


@pytest.mark.parametrize("seed", [0, 1, 6, 12, 22, 26, 27, 29])
def test_random_boxes_under_a_tilted_light_do_not_leak(seed):
    """Random scenes of two boxes under a tilted light, with no cell leaking round a gap.
    Seeds 1, 12, 22, 26, 27 (the light's plane cuts a box) leaked round missing events of
    the cut (VE of its vertices, EV of its edges: core/surfaces/light_cut.py) and round
    ends clipped at the light plane (VE, EEV and EEE ends moved onto the exact ones);
    seeds 6 and 29 round EEE arcs stopping short of the two VE curves of a light vertex
    (eee._to_generator_ends on a grazing floor) or of the floor's border
    (eee._to_face_boundary)."""
    scene = _two_boxes_under_a_tilted_light(seed)
    assert _cell_leaks(scene, build_mesh(scene)) == []


def _three_boxes_on_and_over_a_floor(seed):
    """A random scene: a square light tilted by up to 0.8 rad, three boxes clear of each
    other and of the light, each either resting on the floor (turned about the vertical)
    or floating (rotated at random)."""
    import math

    import numpy as np

    from core.scene import Scene

    rng = np.random.default_rng(seed)
    nL = _tilted_normal(rng.uniform(0.0, 0.8), rng.uniform(0, 2 * math.pi))
    c = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(2.0, 3.0)])
    light = _square_light(nL, [1.0, 0, 0] if abs(nL[0]) < 0.9 else [0, 1.0, 0], c, rng.uniform(0.2, 0.6))
    top = light.vertices[:, 2].min()
    meshes = [_floor()]
    placed = []
    for _ in range(200):
        if len(placed) == 3:
            break
        h0 = rng.uniform(0.1, 0.35, 3)
        if rng.random() < 0.5:
            t = rng.uniform(0, math.pi)
            R = np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
            c0 = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), h0[2]])
        else:
            R = _random_rotation(rng)
            c0 = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.5, 1.6)])
            if c0[2] - np.linalg.norm(h0) <= 0.01:
                continue
        r0 = np.linalg.norm(h0)
        if any(np.linalg.norm(c0 - c1) <= r0 + r1 for c1, r1 in placed) or c0[2] + r0 >= top - 0.05:
            continue
        placed.append((c0, r0))
        meshes.append(_box(f"Box{len(placed)}", c0, h0, R))
    return Scene(light, meshes)


@pytest.mark.parametrize("seed", [0, 5, 23, 70])
def test_random_boxes_on_and_over_a_floor_do_not_leak(seed):
    """Seed 23 raised ZeroDivisionError in the flatland mesher of a D1 plane: a box corner
    resting on the floor lay exactly as far from the source's line as the receiving cell's
    point (core/flatland: the ray runs parallel to the source and the visible piece
    reaches the source's end). On seed 70 an EEE arc runs from the floor onto the side of a
    box standing on it; the two pieces' shared end was the mean of their ends, off both
    planes and 1.6e-5 from the contact curve (eee._on_shared_line puts it on the line
    where the planes meet)."""
    scene = _three_boxes_on_and_over_a_floor(seed)
    assert _cell_leaks(scene, build_mesh(scene)) == []
