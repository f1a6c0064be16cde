"""D0 contact curves (core/surfaces/contact.py).

Hand-derived cases (lengths and positions worked out on paper), the tolerance policy under
float32 rounding and rigid motions, and a brute-force oracle: on random penetrating scenes,
a ray-parity point-in-volume test written here, sampled densely on every receiving face,
must change only next to an emitted curve, and every emitted curve must lie on both of its
faces with the volume test flipping across it.
"""

import numpy as np
import pytest

from core.curves import CurveKind, face as face_tag
from core.scene import Light, Mesh, Scene, SceneError
from core.surfaces.contact import find_contact_curves
from core.surfaces.d1 import coplanarity_tolerance

BOX_FACES = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
# Face order: 0 bottom (z0), 1 top (z1), 2 y0, 3 x1, 4 y1, 5 x0.


def box(name, lo, hi, rot=None, center=None, **flags):
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], dtype=float)
    if rot is not None:
        c = v.mean(axis=0) if center is None else np.asarray(center, dtype=float)
        v = (v - c) @ np.asarray(rot).T + c
    return Mesh.from_faces(name, v, BOX_FACES, **flags)


def grid_floor(n=1, size=3.0, z=0.0, **flags):
    """Square floor [-size, size]^2 at height z, split into n x n quads (row-major)."""
    xs = np.linspace(-size, size, n + 1)
    v = np.array([[x, y, z] for y in xs for x in xs])
    faces = [[j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i]
             for j in range(n) for i in range(n)]
    return Mesh.from_faces("floor", v, faces, **flags)


def light():
    return Light.rectangle([0, 0, 4], [1, 0, 0], [0, -1, 0])


def rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def transform(scene, R, t, f32=False):
    """The scene moved rigidly (x -> R x + t), optionally rounded to float32."""
    def mv(p):
        p = p @ R.T + t
        return p.astype(np.float32).astype(np.float64) if f32 else p
    meshes = [Mesh(m.name, mv(m.vertices), m.face_offsets, m.face_indices, m.receiver, m.occluder)
              for m in scene.meshes]
    return Scene(Light(mv(scene.light.vertices), scene.light.radiance), meshes)


def total(curves, receiver=None, mesh=None):
    return sum(c.length for c in curves
               if (receiver is None or c.receiver == receiver) and (mesh is None or c.receiver[0] == mesh))


def seg_dist(x, a, b):
    """Distance from points x (n,3) to segment ab."""
    ab = b - a
    t = np.clip(((x - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(x - (a + t[:, None] * ab), axis=1)


def assert_segments(curves, expected, atol):
    """``curves`` are exactly the segments ``expected`` (unordered endpoints), once each."""
    got = [c.points for c in curves]
    assert len(got) == len(expected), (len(got), [g.round(4).tolist() for g in got])
    used = set()
    for a, b in expected:
        a, b = np.asarray(a, float), np.asarray(b, float)
        match = [i for i, g in enumerate(got) if len(g) == 2 and i not in used and (
            (np.allclose(g[0], a, atol=atol) and np.allclose(g[1], b, atol=atol))
            or (np.allclose(g[0], b, atol=atol) and np.allclose(g[1], a, atol=atol)))]
        assert match, f"segment {a} - {b} missing from {[g.round(5).tolist() for g in got]}"
        used.add(match[0])


def square(x0, y0, x1, y1, z=0.0):
    c = [(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)]
    return [(c[i], c[(i + 1) % 4]) for i in range(4)]


# --------------------------------------------------------------------------------------
# Hand-derived cases
# --------------------------------------------------------------------------------------
def test_cube_half_sunk_gives_unit_square_on_floor_and_lines_on_sides():
    scene = Scene(light(), [grid_floor(), box("cube", (-0.5, -0.5, -0.5), (0.5, 0.5, 0.5))])
    curves = find_contact_curves(scene)
    assert all(c.kind == CurveKind.D0 for c in curves)
    floor = [c for c in curves if c.receiver == (0, 0)]
    assert total(floor) == pytest.approx(4.0, abs=1e-12)
    assert_segments(floor, square(-0.5, -0.5, 0.5, 0.5), 1e-12)
    # Each side face of the cube (both meshes are receivers) gets the floor line z=0.
    for f in (2, 3, 4, 5):
        side = [c for c in curves if c.receiver == (1, f)]
        assert len(side) == 1 and side[0].length == pytest.approx(1.0, abs=1e-12)
        assert np.allclose(side[0].points[:, 2], 0.0)
        assert side[0].generators == (face_tag(0, 0),)
    assert not [c for c in curves if c.receiver in ((1, 0), (1, 1))]
    # Generators of the floor curves are the side faces crossing it.
    assert sorted(c.generators for c in floor) == [(face_tag(1, f),) for f in (2, 3, 4, 5)]


def test_rotated_cube_touching_along_an_edge_is_one_segment():
    # Cube rotated 45 degrees about x, lowest edge resting on z = 0 along x in [-0.5, 0.5].
    h = np.sqrt(0.5)
    cube = box("cube", (-0.5, -0.5, -0.5), (0.5, 0.5, 0.5), rot=rot_x(np.pi / 4), center=(0, 0, 0))
    cube = Mesh(cube.name, cube.vertices + [0, 0, h], cube.face_offsets, cube.face_indices, receiver=False)
    assert cube.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-15)
    curves = find_contact_curves(Scene(light(), [grid_floor(occluder=False), cube]))
    assert_segments(curves, [((-0.5, 0, 0), (0.5, 0, 0))], 1e-12)
    assert len(curves[0].generators) == 2  # both faces along the resting edge, merged


def test_box_standing_on_floor_footprint_once():
    scene = Scene(light(), [grid_floor(occluder=False), box("b", (0.3, -0.2, 0), (1.7, 0.9, 0.8), receiver=False)])
    curves = find_contact_curves(scene)
    assert_segments(curves, square(0.3, -0.2, 1.7, 0.9), 1e-12)
    assert total(curves) == pytest.approx(2 * (1.4 + 1.1), abs=1e-12)
    # The bottom face (coincident) and the side face (touching) give the same segment.
    for c in curves:
        assert face_tag(1, 0) in c.generators and len(c.generators) == 2


@pytest.mark.parametrize("seed", range(12))
def test_box_standing_on_floor_after_float32_and_rotation(seed):
    rng = np.random.default_rng(seed)
    n = 1 if seed % 2 == 0 else 4
    yaw = 0.0 if seed < 6 else rng.uniform(0, 2 * np.pi)  # footprint edges cross grid lines
    Z = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    b = box("b", (0.3, -0.2, 0), (1.7, 0.9, 0.8), rot=Z, center=(0, 0, 0), receiver=False)
    scene = Scene(light(), [grid_floor(n, occluder=False), b])
    Rs = rotation(rng)
    t = rng.uniform(-20, 20, size=3)
    moved = transform(scene, Rs, t, f32=True)
    R = Rs @ Z  # the footprint square(...) is yawed by Z, then moved by (Rs, t)
    tol = coplanarity_tolerance(moved)
    curves = find_contact_curves(moved)
    assert total(curves) == pytest.approx(5.0, abs=20 * tol)
    expected = [(np.asarray(a) @ R.T + t, np.asarray(b) @ R.T + t) for a, b in square(0.3, -0.2, 1.7, 0.9)]
    if n == 1:
        assert_segments(curves, expected, 1e-5)
    # Every curve lies on the footprint boundary, and the boundary is fully covered.
    for c in curves:
        d = np.min([seg_dist(c.points, a, b).max() for a, b in expected])
        assert d <= 2 * tol
    for a, b in expected:
        probe = a + np.linspace(0, 1, 101)[:, None] * (b - a)
        best = np.min([seg_dist(probe, c.points[0], c.points[1]) for c in curves], axis=0)
        assert best.max() <= 2 * tol


def test_box_on_grid_lines_marks_each_adjacent_quad():
    # Box bottom exactly covers floor quad [0,1]^2 (face 21 of a 6x6 grid of unit quads).
    # That quad gets its whole boundary; each edge-neighbour gets the shared edge (the jump
    # lies on its boundary); diagonal neighbours touch at a point only and get nothing.
    scene = Scene(light(), [grid_floor(6, occluder=False), box("b", (0, 0, 0), (1, 1, 1), receiver=False)])
    curves = find_contact_curves(scene)
    by = {}
    for c in curves:
        by.setdefault(c.receiver[1], []).append(c)
    assert sorted(by) == [15, 20, 21, 22, 27]
    assert_segments(by[21], square(0, 0, 1, 1), 1e-12)
    assert_segments(by[15], [((0, 0, 0), (1, 0, 0))], 1e-12)
    assert_segments(by[27], [((0, 1, 0), (1, 1, 0))], 1e-12)
    assert_segments(by[20], [((0, 0, 0), (0, 1, 0))], 1e-12)
    assert_segments(by[22], [((1, 0, 0), (1, 1, 0))], 1e-12)


def test_box_covering_a_whole_quad_leaves_it_without_curves():
    # 6x6 unit grid; the box bottom [-0.5, 1.5]^2 contains quad [0,1]^2 (face 21) entirely.
    scene = Scene(light(), [grid_floor(6, occluder=False), box("b", (-.5, -.5, 0), (1.5, 1.5, 1), receiver=False)])
    curves = find_contact_curves(scene)
    assert 21 not in {c.receiver[1] for c in curves}
    assert total(curves) == pytest.approx(8.0, abs=1e-12)  # the footprint, split over 8 quads
    assert len({c.receiver for c in curves}) == 8


def test_point_contact_gives_no_curve():
    # A tetrahedron standing on one vertex; another resting on a face (triangle footprint).
    up = Mesh.from_faces("tip", [[0, 0, 0], [1, 0, 1], [0, 1, 1], [-1, -1, 1]],
                         [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]], receiver=False)
    flat = Mesh.from_faces("flat", [[3, 0, 0], [4, 0, 0], [3, 1, 0], [3.2, 0.2, 1]],
                           [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]], receiver=False)
    curves = find_contact_curves(Scene(light(), [grid_floor(size=5, occluder=False), up, flat]))
    assert_segments(curves, [((3, 0, 0), (4, 0, 0)), ((4, 0, 0), (3, 1, 0)), ((3, 1, 0), (3, 0, 0))], 1e-12)


def test_explicit_tolerance_is_used():
    scene = Scene(light(), [grid_floor(occluder=False), box("b", (-.5, -.5, 0.01), (.5, .5, 1), receiver=False)])
    assert find_contact_curves(scene) == []  # a real 1 cm gap at the default tolerance
    curves = find_contact_curves(scene, tol=0.02)
    assert total(curves) == pytest.approx(4.0, abs=1e-9)


def test_box_across_two_floor_quads_splits_per_face():
    # Floor quads: face 0 = x in [-3, 0], face 1 = x in [0, 3].
    floor = Mesh.from_faces("floor", [[-3, -3, 0], [0, -3, 0], [3, -3, 0], [3, 3, 0], [0, 3, 0], [-3, 3, 0]],
                            [[0, 1, 4, 5], [1, 2, 3, 4]], occluder=False)
    b = box("b", (-0.3, -0.4, 0), (0.7, 0.4, 0.5), receiver=False)
    curves = find_contact_curves(Scene(light(), [floor, b]))
    left = [c for c in curves if c.receiver == (0, 0)]
    right = [c for c in curves if c.receiver == (0, 1)]
    assert_segments(left, [((-0.3, -0.4, 0), (0, -0.4, 0)), ((-0.3, 0.4, 0), (0, 0.4, 0)),
                           ((-0.3, -0.4, 0), (-0.3, 0.4, 0))], 1e-12)
    assert_segments(right, [((0, -0.4, 0), (0.7, -0.4, 0)), ((0, 0.4, 0), (0.7, 0.4, 0)),
                            ((0.7, -0.4, 0), (0.7, 0.4, 0))], 1e-12)
    assert total(curves) == pytest.approx(2 * (1.0 + 0.8), abs=1e-12)  # length conserved


def test_two_boxes_in_contact_each_receive():
    # B's -x face lies in A's +x face (x = 1), B smaller: on A's +x face the footprint
    # square 0.5 x 0.5; on B's four side faces their edge x = 1 (A's face crosses their
    # planes there). B's -x face gets nothing: A's face edges lie outside it.
    a = box("A", (0, 0, 0), (1, 1, 1))
    b = box("B", (1, 0.25, 0.25), (2, 0.75, 0.75))
    curves = find_contact_curves(Scene(light(), [a, b]))
    on_a = [c for c in curves if c.receiver[0] == 0]
    assert {c.receiver for c in on_a} == {(0, 3)}
    sq = [((1, .25, .25), (1, .75, .25)), ((1, .75, .25), (1, .75, .75)),
          ((1, .75, .75), (1, .25, .75)), ((1, .25, .75), (1, .25, .25))]
    assert_segments(on_a, sq, 1e-12)
    on_b = [c for c in curves if c.receiver[0] == 1]
    assert {c.receiver for c in on_b} == {(1, 0), (1, 1), (1, 2), (1, 4)}
    assert_segments(on_b, sq, 1e-12)


def test_two_boxes_penetrating_each_receive():
    a = box("A", (0, 0, 0), (1, 1, 1))
    b = box("B", (0.8, 0.25, 0.25), (1.8, 0.75, 0.75))
    curves = find_contact_curves(Scene(light(), [a, b]))
    assert {c.receiver for c in curves} == {(0, 3), (1, 0), (1, 1), (1, 2), (1, 4)}
    sq = [((1, .25, .25), (1, .75, .25)), ((1, .75, .25), (1, .75, .75)),
          ((1, .75, .75), (1, .25, .75)), ((1, .25, .75), (1, .25, .25))]
    assert_segments([c for c in curves if c.receiver[0] == 0], sq, 1e-12)
    assert_segments([c for c in curves if c.receiver[0] == 1], sq, 1e-12)


def test_receiver_and_occluder_flags():
    fl = grid_floor()
    cube = box("cube", (-0.5, -0.5, -0.5), (0.5, 0.5, 0.5))
    both = find_contact_curves(Scene(light(), [fl, cube]))
    assert {c.receiver[0] for c in both} == {0, 1}
    only_floor = find_contact_curves(Scene(light(), [fl, box("c", (-.5, -.5, -.5), (.5, .5, .5), receiver=False)]))
    assert {c.receiver[0] for c in only_floor} == {0}
    blind = find_contact_curves(Scene(light(), [grid_floor(occluder=False),
                                                box("c", (-.5, -.5, -.5), (.5, .5, .5), occluder=False)]))
    # ... and the floor would receive from the cube, but the cube occludes nothing.
    assert blind == []  # the cube would receive from the floor, but the floor occludes nothing


def test_tolerance_boundary_gap_contact_penetration():
    fl = grid_floor(occluder=False)
    probe = Scene(light(), [fl, box("b", (-.5, -.5, 0), (.5, .5, 1), receiver=False)])
    tol = coplanarity_tolerance(probe)
    for z0, n in ((10 * tol, 0), (0.3 * tol, 4), (-0.3 * tol, 4), (-10 * tol, 4)):
        scene = Scene(light(), [fl, box("b", (-.5, -.5, z0), (.5, .5, z0 + 1), receiver=False)])
        assert coplanarity_tolerance(scene) == pytest.approx(tol, rel=1e-3)
        curves = find_contact_curves(scene)
        assert len(curves) == n, z0
        if n:
            assert total(curves) == pytest.approx(4.0, abs=1e-9)
            assert all(abs(c.points[:, 2]).max() == 0.0 for c in curves)  # projected on the floor


def test_subdivided_box_bottom_emits_no_inner_edge():
    # Bottom split in two coplanar quads at x = 0; front/back faces become pentagons.
    v = np.array([[-.5, -.5, 0], [.5, -.5, 0], [.5, .5, 0], [-.5, .5, 0],
                  [-.5, -.5, 1], [.5, -.5, 1], [.5, .5, 1], [-.5, .5, 1],
                  [0, -.5, 0], [0, .5, 0]], float)
    faces = [[0, 3, 9, 8], [8, 9, 2, 1], [4, 5, 6, 7], [0, 8, 1, 5, 4], [1, 2, 6, 5], [2, 9, 3, 7, 6], [3, 0, 4, 7]]
    b = Mesh.from_faces("b", v, faces, receiver=False)
    curves = find_contact_curves(Scene(light(), [grid_floor(occluder=False), b]))
    assert_segments(curves, square(-.5, -.5, .5, .5), 1e-12)


def test_nonconvex_occluder_face_crossing():
    # One upside-down-U face in the plane y = 0: legs x in [0,1] and [2,3] reach z = -1,
    # the bridge spans z in [1, 2]. The floor meets the legs only: two unit segments.
    u = Mesh.from_faces("U", [[0, 0, -1], [1, 0, -1], [1, 0, 1], [2, 0, 1], [2, 0, -1], [3, 0, -1],
                              [3, 0, 2], [0, 0, 2]], [[0, 1, 2, 3, 4, 5, 6, 7]], receiver=False)
    curves = find_contact_curves(Scene(light(), [grid_floor(size=5, occluder=False), u]))
    assert_segments(curves, [((0, 0, 0), (1, 0, 0)), ((2, 0, 0), (3, 0, 0))], 1e-12)


def test_nonconvex_receiver_face():
    # An L-shaped floor face; a wall plate crossing both arms and the notch between them.
    fl = Mesh.from_faces("L", [[0, 0, 0], [4, 0, 0], [4, 1, 0], [1, 1, 0], [1, 4, 0], [0, 4, 0]],
                         [[0, 1, 2, 3, 4, 5]], occluder=False)
    wall = Mesh.from_faces("wall", [[-1, 3, -1], [5, -1, -1], [5, -1, 1], [-1, 3, 1]], [[0, 1, 2, 3]],
                           receiver=False)
    curves = find_contact_curves(Scene(light(), [fl, wall]))
    # Line x + 1.5 y = 3.5 (through (-1,3) and (5,-1)) inside the L: arm y<=1 gives
    # x in [2, 3.5]; arm x<=1 gives y in [5/3, 7/3]; the notch x,y > 1 is outside.
    assert_segments(curves, [((2, 1, 0), (3.5, 0, 0)), ((0, 7 / 3, 0), (1, 5 / 3, 0))], 1e-12)


def test_same_mesh_faces_never_pair():
    cube = box("cube", (-0.5, -0.5, -0.5), (0.5, 0.5, 0.5))
    assert find_contact_curves(Scene(light(), [cube])) == []


def test_bad_tolerance_is_refused():
    scene = Scene(light(), [grid_floor(), box("b", (-.5, -.5, -.5), (.5, .5, .5))])
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(SceneError, match="tolerance"):
            find_contact_curves(scene, tol=bad)


# --------------------------------------------------------------------------------------
# Brute-force oracle on random penetrating scenes
# --------------------------------------------------------------------------------------
def triangles(mesh):
    out = []
    for f in range(mesh.face_count):
        p = mesh.face_points(f)
        for i in range(1, len(p) - 1):
            out.append((p[0], p[i], p[i + 1]))
    return np.array(out)


def inside_closed(points, tris, direction):
    """Ray parity (Moller-Trumbore) of ``points`` against a closed triangle mesh."""
    count = np.zeros(len(points), dtype=np.int64)
    for v0, v1, v2 in tris:
        e1, e2 = v1 - v0, v2 - v0
        pvec = np.cross(direction, e2)
        det = e1 @ pvec
        if abs(det) < 1e-14:
            continue
        tv = points - v0
        u = (tv @ pvec) / det
        qv = np.cross(tv, e1)
        v = (qv @ direction) / det
        t = (qv @ e2) / det
        count += (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return count % 2 == 1


def face_frame(pts):
    n = np.cross(pts[1] - pts[0], pts[2] - pts[0])
    n /= np.linalg.norm(n)
    e1 = (pts[1] - pts[0]) / np.linalg.norm(pts[1] - pts[0])
    e2 = np.cross(n, e1)
    return pts[0], n, e1, e2


def in_convex(xy, poly, margin):
    """Points strictly inside convex polygon ``poly`` (2D, either orientation) by ``margin``."""
    area = np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    sgn = 1.0 if area > 0 else -1.0
    ok = np.ones(len(xy), dtype=bool)
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        d = b - a
        s = sgn * (d[0] * (xy[:, 1] - a[1]) - d[1] * (xy[:, 0] - a[0])) / np.linalg.norm(d)
        ok &= s > margin
    return ok


def on_face(points, pts, tol):
    """Within tol of the plane and of the convex polygon of face ``pts``."""
    o, n, e1, e2 = face_frame(pts)
    if np.abs((points - o) @ n).max() > tol:
        return False
    xy = np.stack([(points - o) @ e1, (points - o) @ e2], axis=1)
    poly = np.stack([(pts - o) @ e1, (pts - o) @ e2], axis=1)
    return bool(np.all(in_convex(xy, poly, -tol)))


def random_scene(seed):
    rng = np.random.default_rng(seed)
    meshes = [grid_floor(4, size=2.0)]
    for k in range(3):
        size = rng.uniform(0.3, 0.7, size=3)
        c = np.append(rng.uniform(-0.6, 0.6, size=2), rng.uniform(-0.2, 0.2))
        meshes.append(box(f"box{k}", c - size / 2, c + size / 2, rot=rotation(rng)))
    for k in range(2):
        c = np.append(rng.uniform(-0.6, 0.6, size=2), rng.uniform(-0.15, 0.15))
        v = c + rng.normal(scale=0.3, size=(4, 3))
        meshes.append(Mesh.from_faces(f"tet{k}", v, [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]))
    return Scene(light(), meshes)


def volume_status(scene, mid, points, direction):
    """Oracle volume of mesh ``mid``: the closed solid, or for the floor the half-space
    below it (every object lies well within the floor's square)."""
    if mid == 0:
        return points[:, 2] < 0.0
    return inside_closed(points, triangles(scene.meshes[mid]), direction)


@pytest.mark.parametrize("seed", range(8))
def test_oracle_random_penetrations(seed):
    scene = random_scene(seed)
    tol = coplanarity_tolerance(scene)
    curves = find_contact_curves(scene)
    direction = np.array([0.3141, 0.2718, 0.9102])
    direction /= np.linalg.norm(direction)
    by_face = {}
    for c in curves:
        by_face.setdefault(c.receiver, []).append(c)

    # Soundness: every curve lies on its receiving face and on its generating faces, and
    # the generating mesh's volume flips across the curve's midpoint.
    for c in curves:
        rm, rf = c.receiver
        assert on_face(c.points, scene.meshes[rm].face_points(rf), 2 * tol)
        gens = [(g[1], g[2]) for g in c.generators]
        assert all(gm != rm for gm, _ in gens)
        # A merged curve (collinear pieces from several faces) lies on their union.
        for x in c.points[0] + np.linspace(0, 1, 21)[:, None] * (c.points[1] - c.points[0]):
            assert any(on_face(x[None], scene.meshes[gm].face_points(gf), 2 * tol) for gm, gf in gens)
        if c.length > 0.01:
            o, n, _, _ = face_frame(scene.meshes[rm].face_points(rf))
            m = c.points.mean(axis=0)
            side = np.cross(n, c.points[1] - c.points[0])
            side /= np.linalg.norm(side)
            probes = np.array([m + 1e-4 * side, m - 1e-4 * side])
            flips = [gm for gm in {g for g, _ in gens}
                     if len(set(volume_status(scene, gm, probes, direction))) == 2]
            assert flips, f"no volume flips across curve {c.points} on {c.receiver}"

    # Completeness: wherever another mesh's volume changes between two neighbouring
    # samples of a receiving face, a curve generated by that mesh passes within h/2.
    h = 0.01
    changes = 0
    for rm, mesh in enumerate(scene.meshes):
        for rf in range(mesh.face_count):
            pts = mesh.face_points(rf)
            o, n, e1, e2 = face_frame(pts)
            poly = np.stack([(pts - o) @ e1, (pts - o) @ e2], axis=1)
            xs = np.arange(poly[:, 0].min(), poly[:, 0].max(), h)
            ys = np.arange(poly[:, 1].min(), poly[:, 1].max(), h)
            X, Y = np.meshgrid(xs, ys, indexing="ij")
            xy = np.stack([X.ravel(), Y.ravel()], axis=1)
            ok = in_convex(xy, poly, 1e-6).reshape(X.shape)
            P = (o + xy[:, :1] * e1 + xy[:, 1:] * e2).reshape(X.shape + (3,))
            for om in range(len(scene.meshes)):
                if om == rm:
                    continue
                st = np.zeros(X.shape, dtype=bool)
                st[ok] = volume_status(scene, om, P[ok], direction)
                mids = []
                for sl_a, sl_b in (((slice(None, -1), slice(None)), (slice(1, None), slice(None))),
                                   ((slice(None), slice(None, -1)), (slice(None), slice(1, None)))):
                    both = ok[sl_a] & ok[sl_b]
                    diff = both & (st[sl_a] != st[sl_b])
                    mids.append(0.5 * (P[sl_a][diff] + P[sl_b][diff]))
                mids = np.concatenate(mids)
                if not len(mids):
                    continue
                changes += len(mids)
                cand = [c for c in by_face.get((rm, rf), []) if any(g[1] == om for g in c.generators)]
                assert cand, f"volume of mesh {om} changes on face {(rm, rf)} but no curve"
                dist = np.min([seg_dist(mids, c.points[0], c.points[1]) for c in cand], axis=0)
                assert dist.max() <= 0.5 * h + 2 * tol, (rm, rf, om, dist.max())
    assert changes > 100  # the scene really has contacts to check


@pytest.mark.parametrize("seed", range(4))
def test_float32_rotation_keeps_random_curves(seed):
    """Metamorphic: a rigid motion plus float32 rounding moves the curves with the scene."""
    scene = random_scene(100 + seed)
    rng = np.random.default_rng(seed)
    R, t = rotation(rng), rng.uniform(-5, 5, size=3)
    base = find_contact_curves(scene)
    moved = find_contact_curves(transform(scene, R, t, f32=True))
    tol = coplanarity_tolerance(scene)
    key = lambda c: (c.receiver, c.generators)
    assert sorted(map(key, base)) == sorted(map(key, moved))
    for c in base:
        pts = c.points @ R.T + t
        match = [m for m in moved if key(m) == key(c) and (
            np.allclose(m.points, pts, atol=2 * tol) or np.allclose(m.points[::-1], pts, atol=2 * tol))]
        assert match


def test_self_contact_within_one_mesh():
    """A floor and a box joined into ONE mesh (as in the peer's OBJ groups): the footprint is
    still a D0 curve on the floor face, length = perimeter (4 x 0.6), found by pairing faces
    of the same mesh that share no vertex."""
    import numpy as np

    from core.curves import CurveKind
    from core.scene import Light, Mesh, Scene
    from core.surfaces.contact import find_contact_curves

    v = [[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0]]
    lo, hi = -0.3, 0.3
    box = [[lo, lo, 0], [hi, lo, 0], [hi, hi, 0], [lo, hi, 0], [lo, lo, 1], [hi, lo, 1], [hi, hi, 1], [lo, hi, 1]]
    faces = [[0, 1, 2, 3]] + [[4 + a for a in f] for f in
                              [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]]
    mesh = Mesh.from_faces("joined", v + box, faces)
    sc = Scene(Light.rectangle([0, 0, 3], [1, 0, 0], [0, -1, 0]), [mesh])
    curves = [c for c in find_contact_curves(sc) if c.receiver == (0, 0)]
    assert all(c.kind == CurveKind.D0 for c in curves)
    assert abs(sum(c.length for c in curves) - 2.4) < 1e-9
    pts = np.concatenate([c.points for c in curves])
    assert np.allclose(np.abs(pts[:, :2]).max(axis=1), 0.3)
