# SPDX-License-Identifier: GPL-3.0-or-later
"""Face splitting along discontinuity curves (core/arrangement.py), checked by the
independent oracles of arrangement_oracles.py."""

import numpy as np
import pytest

from core.arrangement import ArrangementError, mean_value_weights, split_mesh, split_receivers
from core.curves import Curve
from core.scene import Light, Mesh, Scene
from core.subdivision import identity

from arrangement_oracles import (
    box,
    check_subdivision,
    curves_on_grid,
    grid,
    output_faces,
    output_positions,
    random_case,
    random_lines_on,
)


def run(mesh, curves, *, mesh_id=0, tol=None, closed=False):
    sub, st = split_mesh(mesh, mesh_id, curves, tol=tol)
    check_subdivision(mesh, mesh_id, curves, sub, st.tol, closed=closed)
    return sub, st


def C(points, face, mesh=0, kind=1):
    return Curve(kind, np.asarray(points, dtype=np.float64), (mesh, face))


# ------------------------------------------------------------------ trivial & errors


def test_no_curves_is_identity():
    m = grid(3)
    sub, st = split_mesh(m, 0, [])
    ref = identity(m)
    for name in ("vertex_origin", "face_offsets", "face_indices", "face_origin", "weight_offsets", "weight_corner"):
        assert np.array_equal(getattr(sub, name), getattr(ref, name)), name
    assert np.array_equal(sub.weight_value, ref.weight_value)
    assert np.array_equal(sub.face_cell, np.arange(m.face_count))
    assert st.vertices_added == 0 and st.faces_split == 0 and st.cells == m.face_count


def test_curves_of_other_meshes_are_ignored():
    m = grid(2)
    sub, st = split_mesh(m, 3, [C([(0.1, 0.5, 0), (0.9, 0.5, 0)], 0, mesh=0)])
    assert st.curves_used == 0 and st.vertices_added == 0 and sub.face_count == 4


def test_bad_input():
    m = grid(2)
    with pytest.raises(ValueError, match="face 7"):
        split_mesh(m, 0, [C([(0, 0, 0), (1, 1, 0)], 7)])
    with pytest.raises(ValueError, match="tol"):
        split_mesh(m, 0, [], tol=0.0)


def test_subdivision_face_cell_is_optional_and_validated():
    m = grid(2)
    ref = identity(m)
    assert ref.face_cell is None
    ref.validate(np.diff(m.face_offsets), len(m.vertices))
    ref.face_cell = np.zeros(3, dtype=np.int64)
    with pytest.raises(ValueError, match="face_cell"):
        ref.validate(np.diff(m.face_offsets), len(m.vertices))


# ---------------------------------------------------------------------- hand cases


def test_one_crossing_line_two_cells():
    """A line across the unit square from (0, .25) to (1, .75): two trapezoids of area
    1/2 each, two new vertices on the two boundary edges (shared with no one)."""
    m = grid(1)
    sub, st = run(m, [C([(-0.5, 0.0, 0), (1.5, 1.0, 0)], 0)])
    assert st.vertices_added == 2 and st.cells == 2 and st.faces_split == 1
    pos = output_positions(m, sub)
    new = pos[len(m.vertices):]
    assert sorted(map(tuple, np.round(new, 12))) == [(0.0, 0.25, 0.0), (1.0, 0.75, 0.0)]
    faces = output_faces(sub)
    area = {0: 0.0, 1: 0.0}
    for f, c in zip(faces, sub.face_cell):
        Q = pos[f]
        area[int(c)] += 0.5 * np.cross(Q[1] - Q[0], Q[2] - Q[0])[2]
    assert sorted(area.values()) == pytest.approx([0.5, 0.5], abs=1e-14)


def test_faces_without_curves_unchanged():
    """A curve inside one face, touching nothing: only that face changes, and no vertex
    is added anywhere else."""
    m = grid(3)
    sub, st = run(m, [C([(1.2, 1.2, 0), (1.6, 1.7, 0), (1.8, 1.3, 0)], 4)])
    assert st.vertices_added == 3 and st.faces_split == 1 and st.faces_touched == 0
    faces = output_faces(sub)
    for f in range(m.face_count):
        outs = np.nonzero(sub.face_origin == f)[0]
        if f == 4:
            assert all(len(faces[i]) == 3 for i in outs)
        else:
            assert len(outs) == 1 and np.array_equal(faces[outs[0]], m.face(f))
    # a dangling curve does not separate: face 4 is one cell
    assert len(set(sub.face_cell[sub.face_origin == 4].tolist())) == 1
    assert st.cells == m.face_count


def test_curve_ending_on_shared_edge_splits_the_neighbour_polygon():
    """A curve on face 0 ending at the middle of the edge it shares with face 1: face 1
    has no curves, so it stays one (untriangulated) polygon, but with the new vertex in
    its boundary (no T-junction)."""
    m = grid(2)
    sub, st = run(m, [C([(0.3, 0.5, 0), (1.0, 0.5, 0)], 0)])
    assert st.faces_touched == 1 and st.vertices_added == 2
    faces = output_faces(sub)
    (i1,) = np.nonzero(sub.face_origin == 1)[0]
    assert len(faces[i1]) == 5
    pos = output_positions(m, sub)
    assert any(np.allclose(pos[v], (1.0, 0.5, 0.0), atol=1e-15) for v in faces[i1] if v >= len(m.vertices))
    # its weights on the new corner are the two linear edge weights (1/2, 1/2)
    c = sub.face_offsets[i1] + [k for k, v in enumerate(faces[i1]) if v >= len(m.vertices)][0]
    a, b = sub.weight_offsets[c], sub.weight_offsets[c + 1]
    assert sorted(sub.weight_value[a:b]) == pytest.approx([0.5, 0.5], abs=1e-15)


def test_curve_crossing_shared_edges_is_conforming():
    """The same long line is given to every face it crosses: points on shared edges are
    one vertex each, used by both faces."""
    m = grid(4)
    line = np.array([(0.0, 0.3, 0), (4.0, 3.1, 0)])
    curves = curves_on_grid(m, [line])
    sub, st = run(m, curves)
    # every output edge strictly inside the grid is shared by exactly two faces
    faces = output_faces(sub)
    pos = output_positions(m, sub)
    from arrangement_oracles import edge_faces

    und, _ = edge_faces(faces)
    for (a, b), fs in und.items():
        mid = 0.5 * (pos[a] + pos[b])
        interior = 1e-9 < mid[0] < 4 - 1e-9 and 1e-9 < mid[1] < 4 - 1e-9
        if interior:
            assert len(fs) == 2, (a, b, fs)


def test_curve_overlapping_a_mesh_edge():
    """A curve lying along part of the edge x = 1 (shared by faces 0 and 1) and then
    turning into face 0: its ends on the edge become vertices of both faces; the part on
    the edge adds no interior edge."""
    m = grid(2)
    curves = [C([(1.0, 0.2, 0), (1.0, 0.7, 0), (0.4, 0.9, 0)], 0)]
    sub, st = run(m, curves)
    pos = output_positions(m, sub)
    on_edge = [v for v in range(len(m.vertices), len(pos)) if abs(pos[v][0] - 1.0) < 1e-15]
    assert sorted(round(pos[v][1], 12) for v in on_edge) == [0.2, 0.7]
    faces = output_faces(sub)
    for i in np.nonzero(sub.face_origin == 1)[0]:
        assert set(on_edge) <= set(faces[i].tolist())
    # a curve exactly on a whole face edge changes nothing
    sub, st = run(m, [C([(1.0, 0.0, 0), (1.0, 1.0, 0)], 0)])
    assert st.vertices_added == 0


def test_closed_curve_inside_a_face_keeps_its_interior():
    """A closed curve strictly inside a face bounds a region that stays part of the face
    (the CDT's 'inside with holes' type would drop it; the area oracle would catch it):
    two cells, the inner one of area 0.3 * 0.4."""
    m = grid(1)
    loop = [(0.3, 0.3, 0), (0.6, 0.3, 0), (0.6, 0.7, 0), (0.3, 0.7, 0), (0.3, 0.3, 0)]
    sub, st = run(m, [C(loop, 0)])
    assert st.cells == 2 and st.vertices_added == 4
    pos = output_positions(m, sub)
    area = {}
    for f, c in zip(output_faces(sub), sub.face_cell):
        Q = pos[f]
        area[int(c)] = area.get(int(c), 0.0) + 0.5 * np.cross(Q[1] - Q[0], Q[2] - Q[0])[2]
    assert sorted(area.values()) == pytest.approx([0.12, 0.88], abs=1e-14)


def test_curves_meeting_at_a_point():
    """Three curves ending at the same interior point (bitwise): one vertex there."""
    m = grid(1)
    p = (0.4, 0.45, 0)
    curves = [C([(0, 0, 0), p], 0), C([p, (1, 0.2, 0)], 0), C([(0.5, 1, 0), p], 0)]
    sub, st = run(m, curves)
    pos = output_positions(m, sub)
    assert st.vertices_added == 3  # p, (1, .2) and (.5, 1); (0, 0) is a corner
    assert np.sum(np.all(np.abs(pos - np.array(p)) < 1e-15, axis=1)) == 1
    assert st.cells == 3


def test_curve_ending_exactly_on_a_vertex():
    m = grid(2)
    # the diagonal of face 0 from corner (0,0) to corner (1,1), then on into face 3
    curves = curves_on_grid(m, [np.array([(0.0, 0.0, 0), (2.0, 2.0, 0)])])
    sub, st = run(m, curves)
    assert st.vertices_added == 0
    assert st.faces_split == 2  # faces 0 and 3; faces 1 and 2 only touch a corner
    assert st.cells == 6


def test_nearly_coincident_points_float32():
    """Curves meeting at a point and ending on an edge, each rounded to float32
    separately (as if read from Blender): within the snap distance they still meet, and
    no sliver triangle appears."""
    m = grid(2, size=3.7, origin=(10.3, -4.1))
    rng = np.random.default_rng(5)
    p = np.array([11.3, -2.7, 0.0])
    ends = [np.array([10.3 + 3.7, -4.1 + 1.234567891, 0.0]), np.array([10.9, -4.1, 0.0]), np.array([10.5, -1.2, 0.0])]
    curves = []
    for e in ends:
        pts = np.array([p + rng.normal(0, 1, 3) * 0, e]).astype(np.float32).astype(np.float64)
        pts[:, 2] = 0.0
        curves.append(C(pts, 0))
    # the point perturbed by one float32 ulp in two different directions
    p2 = np.nextafter(np.float32(p[0]), np.float32(100)).astype(np.float64)
    curves.append(C([(p2, p[1], 0.0), (10.35, -3.0, 0.0)], 0))
    sub, st = run(m, curves)
    pos = output_positions(m, sub)
    near = np.linalg.norm(pos[:, :2] - p[:2], axis=1) < 1e-5
    assert np.sum(near) == 1, "the meeting point was not merged"
    # the end on the shared edge x = 14.0 is one vertex, shared with face 1
    faces = output_faces(sub)
    (i1,) = np.nonzero(sub.face_origin == 1)[0]
    assert len(faces[i1]) == 5


def test_float32_rounded_random_grid():
    """Random lines rounded to float32 per face (so copies of one line on adjacent faces
    differ by float32 rounding); the mesh must stay conforming."""
    rng = np.random.default_rng(11)
    m = grid(5, size=0.7, origin=(3.0, 3.0))
    lines = random_lines_on(None, rng, 12, (3.0, 3.0), (6.5, 6.5))
    curves = []
    for c in curves_on_grid(m, lines):
        pts = c.points.astype(np.float32).astype(np.float64)
        curves.append(C(pts, c.receiver[1]))
    run(m, curves)


# ---------------------------------------------------------------- random sweeps


@pytest.mark.parametrize("seed", range(6))
def test_random_curves_on_grid_floor(seed):
    rng = np.random.default_rng(seed)
    m = grid(6, size=1.0)
    lines = random_lines_on(None, rng, 10, (-0.5, -0.5), (6.5, 6.5), polyline=seed % 2 == 1)
    # plus some short curves inside single faces and some axis-aligned ones on edges
    for _ in range(5):
        c = rng.uniform(0.5, 5.5, 2)
        d = rng.normal(0, 0.3, 2)
        lines.append(np.array([(*(c - d), 0.0), (*(c + d), 0.0)]))
    lines.append(np.array([(2.0, 0.5, 0.0), (2.0, 4.5, 0.0)]))
    lines.append(np.array([(0.0, 3.0, 0.0), (6.0, 3.0, 0.0)]))
    curves = curves_on_grid(m, lines)
    sub, st = run(m, curves)
    assert st.faces_split > 0


@pytest.mark.parametrize("seed", range(3))
def test_line_arrangement_cell_count_closed_form(seed):
    """n lines crossing a convex face completely, in general position, make
    1 + n + I cells, I the number of their intersections inside the face (each line
    adds one region per piece it is cut into)."""
    rng = np.random.default_rng(100 + seed)
    m = grid(1, size=2.0)
    n = 7
    curves, segs = [], []
    for _ in range(n):
        a = np.array([0.0, rng.uniform(0.1, 1.9)])
        b = np.array([2.0, rng.uniform(0.1, 1.9)])
        if rng.uniform() < 0.5:
            a, b = a[::-1].copy(), b[::-1].copy()
        # extend beyond the face so that clipping is exercised
        d = b - a
        pa, pb = a - 0.3 * d, b + 0.3 * d
        curves.append(C([(*pa, 0), (*pb, 0)], 0))
        segs.append((a, b))
    I = 0
    for i in range(n):
        for j in range(i + 1, n):
            (a, b), (c, d) = segs[i], segs[j]
            M = np.column_stack([b - a, c - d])
            t, u = np.linalg.solve(M, c - a)
            if 0 < t < 1 and 0 < u < 1:
                I += 1
    sub, st = run(m, curves)
    assert st.cells == 1 + n + I


def test_tilted_grid_in_3d():
    """The same construction on a grid rotated into a general plane."""
    rng = np.random.default_rng(3)
    flat = grid(4, size=0.5)
    lines = random_lines_on(None, rng, 6, (-0.2, -0.2), (2.2, 2.2))
    curves_flat = curves_on_grid(flat, lines)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(Q) < 0:
        Q[:, 0] *= -1
    shift = np.array([1.0, -2.0, 0.5])
    m = Mesh("tilted", flat.vertices @ Q.T + shift, flat.face_offsets, flat.face_indices)
    curves = [C(c.points @ Q.T + shift, c.receiver[1]) for c in curves_flat]
    run(m, curves)


# --------------------------------------------------------------- other face shapes


def test_triangle_faces_barycentric():
    """A triangulated grid: weights are barycentric (3 entries at most per corner)."""
    q = grid(3)
    tris = []
    for f in range(q.face_count):
        a, b, c, d = q.face(f)
        tris += [[a, b, c], [a, c, d]]
    m = Mesh.from_faces("tris", q.vertices, tris)
    rng = np.random.default_rng(2)
    curves = curves_on_grid(m, random_lines_on(None, rng, 6, (-0.2, -0.2), (3.2, 3.2)))
    sub, st = run(m, curves)
    assert np.all(np.diff(sub.weight_offsets) <= 3)


def lshape(z_tilt=0.3):
    """A planar, non-convex L-shaped hexagon (tilted), with a square neighbour."""
    P2 = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2), (3, 0), (3, 1)], dtype=np.float64)
    V = np.column_stack([P2, z_tilt * P2[:, 0] + 0.1 * P2[:, 1]])
    return Mesh.from_faces("L", V, [[0, 1, 2, 3, 4, 5], [1, 6, 7, 2]])


def test_nonconvex_ngon():
    m = lshape()
    rng = np.random.default_rng(7)
    lines = []
    for _ in range(8):
        a, b = rng.uniform(-0.3, 2.3, 2), rng.uniform(-0.3, 2.3, 2)
        lines.append((a, b))
    curves = []
    for a, b in lines:
        pts = np.array([(a[0], a[1], 0.0), (b[0], b[1], 0.0)])
        pts[:, 2] = 0.3 * pts[:, 0] + 0.1 * pts[:, 1]
        curves.append(C(pts, 0))
    # one that crosses the notch (leaves and re-enters the L) and one through face 1
    pts = np.array([(0.5, 1.5, 0), (1.8, 0.5, 0)], dtype=np.float64)
    pts[:, 2] = 0.3 * pts[:, 0] + 0.1 * pts[:, 1]
    curves.append(C(pts, 0))
    pts = np.array([(1.5, 0.2, 0), (2.7, 0.9, 0)], dtype=np.float64)
    pts[:, 2] = 0.3 * pts[:, 0] + 0.1 * pts[:, 1]
    curves.append(C(pts, 0))
    curves.append(C(pts, 1))
    sub, st = run(m, curves)
    assert st.faces_split == 2


def test_closed_box_keeps_euler_characteristic():
    """A plane cutting a box gives one curve per side face, from edge to edge; plus random
    curves on every face. The output is closed (every edge shared by two faces), with
    Euler characteristic 2."""
    m = box((0, 0, 0), (1, 2, 1.5))
    z = 0.6
    curves = []
    for f in range(m.face_count):
        P = m.face_points(f)
        if np.ptp(P[:, 2]) > 0:  # side faces: the slice z = 0.6 (plus a tilt)
            lo, hi = P.min(axis=0), P.max(axis=0)
            a = np.array([lo[0], lo[1], z])
            b = np.array([hi[0], hi[1], z + 0.1 * (hi[0] - lo[0])])
            curves.append(C([a - 0.1 * (b - a), b + 0.1 * (b - a)], f))
    rng = np.random.default_rng(9)
    for f in range(m.face_count):
        P = m.face_points(f)
        for _ in range(3):
            w = rng.dirichlet(np.ones(4), 2)
            curves.append(C(w @ P, f))
    sub, st = run(m, curves, closed=True)
    assert st.faces_split == 6


# ------------------------------------------------------------------ mean value coords


def test_mean_value_coordinates_properties():
    rng = np.random.default_rng(0)
    poly = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], dtype=np.float64)
    # linear precision inside a non-convex polygon: sum w_i v_i == x, sum w_i == 1
    x = rng.uniform(0, 2, (400, 2))
    x = x[~((x[:, 0] > 1) & (x[:, 1] > 1))]
    W = mean_value_weights(poly, x)
    assert np.allclose(W.sum(axis=1), 1, atol=1e-12)
    assert np.allclose(W @ poly, x, atol=1e-12)
    # one-hot at corners, linear on edges
    assert np.array_equal(mean_value_weights(poly, poly), np.eye(6))
    W = mean_value_weights(poly, np.array([(0.5, 0.0), (1.0, 1.5)]))
    assert W[0] == pytest.approx([0.75, 0.25, 0, 0, 0, 0], abs=1e-15)
    assert W[1] == pytest.approx([0, 0, 0, 0.5, 0.5, 0], abs=1e-15)
    # a convex polygon: all positive inside
    sq = np.array([(0, 0), (1, 0), (1, 1), (0, 1)], dtype=np.float64)
    assert np.all(mean_value_weights(sq, rng.uniform(0.01, 0.99, (100, 2))) > 0)
    # triangle: barycentric
    tri = np.array([(0, 0), (3, 0), (0, 2)], dtype=np.float64)
    assert mean_value_weights(tri, np.array([(1.0, 0.5)]))[0] == pytest.approx([1 - 1 / 3 - 0.25, 1 / 3, 0.25])


def test_uvs_interpolate_with_the_weights():
    """Attach a UV map that is an affine function of position on the planar grid: the
    weights must reproduce that affine UV at every output corner (they are exact linear
    interpolants), and original corners keep theirs bit for bit."""
    m = grid(3)
    rng = np.random.default_rng(4)
    curves = curves_on_grid(m, random_lines_on(None, rng, 5, (-0.2, -0.2), (3.2, 3.2)))
    sub, _ = split_mesh(m, 0, curves)
    Auv = np.array([[0.3, -0.1], [0.2, 0.5]])
    uv_in = m.vertices[m.face_indices][:, :2] @ Auv.T + 0.25
    owner = np.repeat(sub.face_origin[sub.corner_face()], np.diff(sub.weight_offsets))
    src = m.face_offsets[owner] + sub.weight_corner
    uv_out = np.add.reduceat(uv_in[src] * sub.weight_value[:, None], sub.weight_offsets[:-1], axis=0)
    pos = output_positions(m, sub)
    assert np.allclose(uv_out, pos[sub.face_indices][:, :2] @ Auv.T + 0.25, atol=1e-12)
    keep = sub.vertex_origin[sub.face_indices] >= 0
    single = np.diff(sub.weight_offsets) == 1
    assert np.all(single[keep])
    assert np.array_equal(uv_out[keep], uv_in[src[sub.weight_offsets[:-1]]][keep])


def test_split_receivers_whole_scene():
    light = Light.rectangle([0, 0, 5], [0.5, 0, 0], [0, 0.5, 0])
    floor = grid(2)
    occ = box((0.2, 0.2, 1), (0.8, 0.8, 1.5))
    occ = Mesh("occ", occ.vertices, occ.face_offsets, occ.face_indices, receiver=False)
    sc = Scene(light, [floor, occ])
    res = split_receivers(sc, [C([(0.2, 0.3, 0), (1.5, 0.4, 0)], 0, mesh=0), C([(0.2, 0.3, 0), (1.5, 0.4, 0)], 1, mesh=0)])
    assert set(res) == {0}
    sub, st = res[0]
    assert st.tol == pytest.approx(1e-7 * sc.scale)
    check_subdivision(floor, 0, [], sub, st.tol)


def test_curve_passing_within_snap_distance_of_another_end():
    """Two curves leave the shared edge x = 1 at points 3e-6 apart, almost along it: the
    second passes 7.5e-8 from the first one's end (less than the snap distance), so the
    triangulation routes it through that end; every oracle still holds."""
    m = grid(2)
    curves = [C([(1.0, 0.5, 0), (0.99, 0.9, 0)], 0), C([(1.0, 0.500003, 0), (0.99, 0.1, 0)], 0)]
    sub, st = run(m, curves)
    faces = output_faces(sub)
    (i1,) = np.nonzero(sub.face_origin == 1)[0]
    pos = output_positions(m, sub)
    on_edge = sorted(float(pos[v][1]) for v in faces[i1] if v >= len(m.vertices))
    assert on_edge == [0.5, 0.500003]


def test_intersection_near_a_shared_edge_is_shared():
    """A random case (float32-rounded curves nearly along grid lines) where two curves
    cross closer to a face edge than the snap distance: the crossing is snapped onto the
    edge, the neighbour gets it too, and every oracle holds."""
    m, curves, closed = random_case(941)
    sub, st = run(m, curves, closed=closed)
    assert any("snapped to face boundaries" in n for n in st.notes)


def test_curve_points_off_the_plane_are_projected():
    """Curve points 1e-3 above the floor: the split vertices lie on the floor, and the
    distance is reported."""
    m = grid(2)
    sub, st = run(m, [C([(0.2, 0.3, 1e-3), (1.7, 0.6, -1e-3)], 0), C([(0.2, 0.3, 1e-3), (1.7, 0.6, -1e-3)], 1)])
    assert st.max_off_plane == pytest.approx(1e-3, rel=1e-9)
    pos = output_positions(m, sub)
    assert np.all(np.abs(pos[:, 2]) <= 1e-15)


def test_non_planar_quad_uses_weighted_positions():
    """A twisted quad (one corner 0.05 off the plane of the others): new interior
    vertices are the weighted sums of the corners (so attributes and positions agree),
    points on edges lie on the 3D edges, and the split stays conforming."""
    V = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0.05), (0, 1, 0), (2, 0, 0), (2, 1, 0.05)], dtype=np.float64)
    m = Mesh.from_faces("twist", V, [[0, 1, 2, 3], [1, 4, 5, 2]])
    curves = [C([(0.2, 0.1, 0), (0.7, 0.9, 0)], 0), C([(0.1, 0.8, 0), (1.2, 0.3, 0)], 0)]
    sub, st = split_mesh(m, 0, curves)
    sub.validate(np.diff(m.face_offsets), len(m.vertices))
    pos = output_positions(m, sub)
    cf = sub.corner_face()
    for c in range(sub.corner_count):
        corners = m.face(sub.face_origin[cf[c]])
        a, b = sub.weight_offsets[c], sub.weight_offsets[c + 1]
        p = sub.weight_value[a:b] @ m.vertices[corners[sub.weight_corner[a:b]]]
        assert np.linalg.norm(p - pos[sub.face_indices[c]]) <= 1e-12
    # the crossing with the shared edge 1-2 (z from 0 to 0.05) is on that 3D edge
    e = [v for v in range(len(V), len(pos)) if abs(pos[v][0] - 1.0) < 1e-12]
    assert len(e) == 1 and np.allclose(pos[e[0]], (1.0, 0.39, 0.0195), atol=2e-3)
    P1, P2 = V[1], V[2]
    t = (pos[e[0]] - P1) @ (P2 - P1) / ((P2 - P1) @ (P2 - P1))
    assert np.linalg.norm(P1 + t * (P2 - P1) - pos[e[0]]) <= 1e-15
    (i1,) = np.nonzero(sub.face_origin == 1)[0]
    assert e[0] in output_faces(sub)[i1]


@pytest.mark.slow
def test_large_grid_floor_many_curves():
    """A 16 x 16 floor with 60 random lines and polylines crossing many faces."""
    rng = np.random.default_rng(77)
    m = grid(16, size=0.5, origin=(-4.0, -4.0))
    lines = random_lines_on(None, rng, 40, (-4.5, -4.5), (4.5, 4.5))
    lines += random_lines_on(None, rng, 20, (-4.5, -4.5), (4.5, 4.5), polyline=True)
    sub, st = run(m, curves_on_grid(m, lines))
    assert st.faces_split > 100


def test_fallback_leaves_a_failing_face_unsplit_but_conforming(monkeypatch):
    """If a face's arrangement fails, the default raises; with fallback=True the face stays
    one polygon that still holds the boundary points its neighbours use."""
    import core.arrangement as arr

    real = arr._triangulate_face

    def failing(f, *a, **kw):
        if f == 0:
            raise ArrangementError("face 0: forced")
        return real(f, *a, **kw)

    monkeypatch.setattr(arr, "_triangulate_face", failing)
    m = grid(2)
    line = np.array([(0.0, 0.3, 0), (2.0, 0.8, 0)])
    curves = curves_on_grid(m, [line])
    with pytest.raises(ArrangementError, match="forced"):
        split_mesh(m, 0, curves)
    sub, st = split_mesh(m, 0, curves, fallback=True)
    assert st.faces_failed == [0] and any("forced" in n for n in st.notes)
    check_subdivision(m, 0, [c for c in curves if c.receiver[1] != 0], sub, st.tol)
    faces = output_faces(sub)
    (i0,) = np.nonzero(sub.face_origin == 0)[0]
    assert len(faces[i0]) == 6  # 4 corners + where the line enters and leaves face 0
