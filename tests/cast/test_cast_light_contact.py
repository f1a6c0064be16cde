"""D1 casting where an occluder touches the light (core/cast.py; peer scene 'adjacent').

A plate hangs off the light's bottom edge (they share the edge). The D1 plane of the light
edge L2->L0 and the plate edge L0->P (they meet at the light vertex L0) crosses the floor along
a line that must run right up to the light's plane: the flatland source is the light edge,
and the plate edge starts on it. Casting keeps segments a few tolerances clear of the
source; the D1 test must still count rays passing through that cut-off gap as crossing the
plate edge, or the curve stops short of the light-plane curve and leaves a cell with two
topologies.

Hand geometry: L0 = (1, 0, 1), L2 = (0, 0, 2), P = (0, 1, 1) span the plane x + y + z = 2,
which meets the floor z = 0 in front of the light plane y = 0 along x + y = 2, ending at
(2, 0, 0) on the light-plane line. Oracles: that hand value, and the exact evaluator's
derivative jump (tests/cast/test_cast_d1.py) a few tolerances from the end.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_cast_d1 import is_kink, kink  # noqa: E402

from core.cast import cast_d1_surfaces  # noqa: E402
from core.curves import CurveKind, edge as edge_tag, light_edge  # noqa: E402
from core.scene import Light, Mesh, Scene  # noqa: E402
from core.surfaces.d1 import coplanarity_tolerance, find_d1_surfaces  # noqa: E402
from core.visibility import Evaluator  # noqa: E402

L0, L1, L2, P = (1.0, 0.0, 1.0), (-1.0, 0.0, 1.0), (0.0, 0.0, 2.0), (0.0, 1.0, 1.0)


def scene(rot=None, f32=False):
    def mv(p):
        p = np.asarray(p, dtype=float)
        if rot is not None:
            p = p @ rot.T
        return p.astype(np.float32).astype(float) if f32 else p

    light = Light(mv([L0, L1, L2]))  # emits toward +y (CCW seen from +y)
    floor = Mesh.from_faces("floor", mv([[-4, -4, 0], [4, -4, 0], [4, 4, 0], [-4, 4, 0]]), [[0, 1, 2, 3]])
    plate = Mesh.from_faces("plate", mv([L0, P, L1]), [[0, 1, 2]], receiver=False)
    return Scene(light, [floor, plate])


def floor_curves_of(sc, gen):
    curves, stats = cast_d1_surfaces(sc, find_d1_surfaces(sc))
    assert not stats.failures
    return [c for c in curves if c.kind == CurveKind.D1 and c.receiver[0] == 0 and gen in c.generators]


def test_light_emits_forward_and_plate_shares_its_edge():
    sc = scene()
    assert np.allclose(sc.light.normal, [0, 1, 0])
    # The plate's vertices L0, L1 are light vertices: it touches the light along an edge.
    assert {tuple(v) for v in sc.meshes[1].vertices} & {tuple(v) for v in sc.light.vertices} == {L0, L1}


@pytest.mark.parametrize("seed", [None, 0, 1])
def test_d1_curve_of_edge_from_a_light_vertex_reaches_the_light_plane(seed):
    rot = None
    if seed is not None:
        q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
        rot = q * np.sign(np.diag(r))
        if np.linalg.det(rot) < 0:
            rot[:, 0] *= -1
    sc = scene(rot, f32=seed is not None)
    tol = coplanarity_tolerance(sc)
    R = np.eye(3) if rot is None else rot
    # The plate edge L0 -> P is mesh 1's vertices 0 -> 1.
    got = floor_curves_of(sc, edge_tag(1, 0, 1))
    assert got, "no D1 curve of the plate edge on the floor"
    assert all(light_edge(2) in c.generators for c in got)  # light edge 2 = L2 -> L0
    # Every point lies on x + y = 2 (in the unrotated frame) on the floor.
    pts = np.concatenate([c.points for c in got]) @ R
    assert np.allclose(pts[:, 0] + pts[:, 1], 2.0, atol=10 * tol)
    assert np.allclose(pts[:, 2], 0.0, atol=10 * tol)
    # The union reaches the light-plane line y = 0 at (2, 0, 0): formerly ~6 tol short.
    end = pts[np.argmin(pts[:, 1])]
    # (float32 rounding moves the exact end by ~1e-7.)
    assert np.linalg.norm(end - [2.0, 0.0, 0.0]) <= (1e-2 if seed is not None else 1e-6) * tol, end
    # And it is a true D1 curve there: the evaluator's derivative jump across it at 8 tol
    # from the light plane (inside the gap that the old cast left).
    ev = Evaluator(sc)
    d = np.array([-1.0, 1.0, 0.0]) / np.sqrt(2)
    w = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    n = np.array([0.0, 0.0, 1.0])
    x0 = np.array([2.0, 0.0, 0.0]) + 8 * tol * np.sqrt(2) * d
    k1, k2, _ = kink(ev, x0 @ R.T, w @ R.T, n @ R.T, 0.5 * tol)
    assert is_kink(k1, k2), (k1, k2)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_floor_cells_next_to_the_touching_plate_have_one_topology(seed):
    """The cell oracle (tests/pipeline/cellcheck.py) on the whole pipeline: no mixed cell is
    left between the D1 curves' ends and the light-plane curve."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "pipeline"))
    from cellcheck import check_cells

    from core.pipeline import build_mesh

    sc = scene()
    st = check_cells(sc, build_mesh(sc), per_face=20, seed=seed)
    assert st["faces"] >= 4
    assert not st["unexplained"], [(m, f, x.tolist()) for m, f, x, *_ in st["unexplained"]]
