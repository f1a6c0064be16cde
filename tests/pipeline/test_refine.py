"""Optional refinement inside the cells (core/refine.py).

Oracles: the exact evaluator (interpolation error at random points against exact values
at the output corners), the cell-completeness oracle (refinement never mixes cells: the
refined mesh still splits along every discontinuity), the arrangement oracles (validity,
conformity, every discontinuity curve covered by output edges)."""

import os
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(ROOT, "tests", "arrangement"))

from arrangement_oracles import check_subdivision  # noqa: E402
from cellcheck import check_cells  # noqa: E402
from core.pipeline import build_mesh  # noqa: E402
from core.scene import Light, Mesh, Scene  # noqa: E402
from core.visibility import Evaluator  # noqa: E402

BOX_FACES = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]


def _scene():
    s = 3.0
    floor = Mesh.from_faces("floor", [[-s, -s, 0], [s, -s, 0], [s, s, 0], [-s, s, 0]], [[0, 1, 2, 3]])
    c = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0], [-1, -1, 2], [1, -1, 2], [1, 1, 2], [-1, 1, 2]],
                 dtype=float) * [0.4, 0.3, 0.5] + [0.2, -0.1, 0.0]
    box = Mesh.from_faces("box", c, BOX_FACES)
    light = Light.rectangle([0.5, 0.3, 3.0], [0.6, 0, 0.1], [0, -0.5, 0])
    return Scene(light, [floor, box])


def _interpolation_errors(scene, result, n, rng):
    """Relative |linear interpolation of exact corner values - exact| at n random points
    (uniform by area over the output triangles, kept off the triangle edges)."""
    ev = Evaluator(scene)
    tris, corners, normals = [], [], []
    for mid, sub in result.subdivisions.items():
        mesh = scene.meshes[mid]
        pos = np.asarray(sub.vertex_position, dtype=np.float64).copy()
        o = np.asarray(sub.vertex_origin)
        pos[o >= 0] = mesh.vertices[o[o >= 0]]
        off = np.asarray(sub.face_offsets)
        idx = np.asarray(sub.face_indices)
        fn = mesh.face_normals()[np.asarray(sub.face_origin)]
        for f in range(sub.face_count):
            loop = idx[off[f]:off[f + 1]]
            for k in range(1, len(loop) - 1):
                tris.append(pos[[loop[0], loop[k], loop[k + 1]]])
                normals.append(fn[f])
    T = np.array(tris)
    N = np.array(normals)
    area = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    pick = rng.choice(len(T), size=n, p=area / area.sum())
    w = rng.dirichlet([3.0, 3.0, 3.0], size=n)
    X = np.einsum("nk,nkj->nj", w, T[pick])
    # corner values from just inside each triangle (one-sided at D0 edges)
    inner = 0.999 * T[pick] + 0.001 * T[pick].mean(axis=1, keepdims=True)
    Fc = ev.evaluate(inner.reshape(-1, 3), np.repeat(N[pick], 3, axis=0)).form_factor.reshape(-1, 3)
    exact = ev.evaluate(X, N[pick]).form_factor
    return np.abs(np.einsum("nk,nk->n", w, Fc) - exact), float(Fc.max())


def test_refinement_meets_the_target_and_keeps_the_discontinuity_mesh():
    scene = _scene()
    base = build_mesh(scene)
    ref = build_mesh(scene, refine=0.01)
    st = ref.refinement
    assert st.rounds >= 1 and st.lines > 0 and st.worst[0] > 0.01  # there was something to refine
    nb = sum(len(s.vertex_position) for s in base.subdivisions.values())
    nr = sum(len(s.vertex_position) for s in ref.subdivisions.values())
    assert nr > nb
    rng = np.random.default_rng(3)
    eb, fmax = _interpolation_errors(scene, base, 3000, np.random.default_rng(3))
    er, _ = _interpolation_errors(scene, ref, 3000, rng)
    assert np.sqrt(np.mean(er ** 2)) < 0.3 * np.sqrt(np.mean(eb ** 2))
    # the target holds at (almost) every random point, not only at the test points
    assert np.mean(er <= 0.02 * fmax) > 0.99
    assert er.max() <= 0.05 * fmax
    cells = check_cells(scene, ref, per_face=5, max_faces=150, seed=2)
    assert not cells["unexplained"]
    # the discontinuity curves are the same; refinement lines are not curves
    assert len(ref.curves.curves) == len(base.curves.curves)


def test_refined_mesh_is_valid_and_conforming():
    """The arrangement oracles (O(n^2) Python: a coarser target keeps them quick) on a
    refined mesh: validity, conformity across shared edges, every curve and refinement
    line covered by output edges, weights and UVs."""
    scene = _scene()
    ref = build_mesh(scene, refine=0.05)
    assert ref.refinement.lines > 0
    for mid, sub in ref.subdivisions.items():
        used = [c for c in ref.curves.curves if c.receiver[0] == mid] + ref.refinement.lines_by_mesh.get(mid, [])
        check_subdivision(scene.meshes[mid], mid, used, sub, ref.split_stats[mid].tol)


def test_refinement_off_by_default_and_bad_targets():
    scene = _scene()
    assert build_mesh(scene).refinement is None
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError):
            build_mesh(scene, refine=bad)


def test_unlit_receivers_get_nothing():
    """A floor entirely behind the light gets no refinement (F = 0 everywhere)."""
    light = Light.rectangle([0, 0, -1.0], [0.5, 0, 0], [0, -0.5, 0])  # emits -z, floor at z = 0 is behind
    floor = Mesh.from_faces("floor", [[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0]], [[0, 1, 2, 3]])
    ref = build_mesh(Scene(light, [floor]), refine=0.01)
    assert ref.refinement.lines == 0
    assert ref.subdivisions[0].face_count == 1
