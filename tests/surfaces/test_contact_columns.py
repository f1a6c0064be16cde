"""D0 footprints of triangulated columns on one large floor triangle (peer scene 'temple').

The temple's columns are triangulated boxes joined into one mesh with the roof; each bottom
is two triangles coincident with the floor, which is a single triangle whose vertices are
far from every column, and the columns of a row have collinear sides. Every footprint must
come out whole, each side once: by hand, the rectangle of each column; by brute force, the
columns' solid (ray parity, tests/surfaces/test_contact.py) sampled just above the floor
changes only next to a curve, and flips across every curve.

(The 1.5% of the peer's temple segments that benchmarks/peer_agreement.py judged "missed"
lie 0.3-2.3e-3 inside these footprints, up to 1.6e-4 x the diameter from them: the peer's own
footprints are displaced; see tests/pipeline/test_peer_agreement.py.)
"""

import numpy as np
import pytest

from core.curves import CurveKind
from core.scene import Light, Mesh, Scene
from core.surfaces.contact import find_contact_curves
from core.surfaces.d1 import coplanarity_tolerance
from test_contact import assert_segments, inside_closed, rotation, seg_dist, triangles

# Temple-like column rows: footprint 0.07814 x 0.1, height 0.57019, rows at x0 = +-0.78023.
X0, WIDTH, DEPTH, HEIGHT = -0.78023, 0.07814, 0.1, 0.57019
ZS = (-1.3, -0.8, -0.3, 0.2, 0.7)
TRI_BOX = [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5],
           [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]]


def footprints():
    out = []
    for x0 in (X0, -X0 - WIDTH):
        for y0 in ZS:
            out.append((x0, y0, x0 + WIDTH, y0 + DEPTH))
    return out


def columns_scene(rot=None, f32=False):
    """Floor z = 0 (one triangle), all columns in one mesh (receiver and occluder, like the
    temple's 'Generic' group), light above."""
    def mv(p):
        p = np.asarray(p, dtype=float)
        if rot is not None:
            p = p @ rot.T
        return p.astype(np.float32).astype(float) if f32 else np.round(p, 6)  # OBJ: 6 decimals

    floor = Mesh.from_faces("floor", mv([[3.93, 3.51, 0.0], [-4.52, 1.89, 0.0], [1.11, -4.62, 0.0]]), [[0, 1, 2]])
    v, f = [], []
    for x0, y0, x1, y1 in footprints():
        k = len(v)
        v += [[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0],
              [x0, y0, HEIGHT], [x1, y0, HEIGHT], [x1, y1, HEIGHT], [x0, y1, HEIGHT]]
        f += [[k + i for i in t] for t in TRI_BOX]
    cols = Mesh.from_faces("Generic", mv(v), f)
    return Scene(Light(mv([[-0.5, 0.5, 6.5], [0.5, 0.5, 6.5], [0.5, -0.5, 6.5]])[::-1]), [floor, cols])


def test_bottoms_face_the_floor_and_are_coincident():
    sc = columns_scene()
    cols = sc.meshes[1]
    n = cols.face_normals()
    bottoms = [k for k in range(cols.face_count) if np.all(cols.face_points(k)[:, 2] == 0.0)]
    assert len(bottoms) == 2 * len(footprints())
    assert np.allclose(n[bottoms], [0, 0, -1])


def test_every_footprint_is_whole_on_the_floor_by_hand():
    sc = columns_scene()
    floor = [c for c in find_contact_curves(sc) if c.receiver == (0, 0)]
    assert all(c.kind == CurveKind.D0 for c in floor)
    expected = []
    for x0, y0, x1, y1 in footprints():
        c = [(x0, y0, 0.0), (x1, y0, 0.0), (x1, y1, 0.0), (x0, y1, 0.0)]
        expected += [(c[i], c[(i + 1) % 4]) for i in range(4)]
    assert_segments(floor, expected, atol=1e-6)


@pytest.mark.parametrize("seed", [None, 0, 1])
def test_footprints_against_ray_parity(seed):
    rot = None if seed is None else rotation(np.random.default_rng(seed))
    sc = columns_scene(rot, f32=seed is not None)
    R = np.eye(3) if rot is None else rot
    tol = coplanarity_tolerance(sc)
    floor = [c for c in find_contact_curves(sc) if c.receiver == (0, 0)]
    tris = triangles(sc.meshes[1])
    direction = R @ np.array([0.3141, 0.2718, 0.9102])
    direction /= np.linalg.norm(direction)
    lift = R @ np.array([0.0, 0.0, 1e-3])  # just above the floor, inside a column's solid

    def solid(xy):
        return inside_closed(np.c_[xy, np.zeros(len(xy))] @ R.T + lift, tris, direction)

    # Soundness: every curve lies on the floor and the solid flips across its middle.
    for c in floor:
        local = c.points @ R
        assert np.abs(local[:, 2]).max() <= 2 * tol
        m = local.mean(axis=0)
        d = (local[1] - local[0]) / np.linalg.norm(local[1] - local[0])
        side = np.array([-d[1], d[0]])
        assert solid(np.array([m[:2] + 1e-4 * side, m[:2] - 1e-4 * side])).tolist() in ([True, False], [False, True])
    # Completeness: a grid over each column's neighbourhood; wherever the solid changes
    # between neighbouring samples, a floor curve passes within h/2.
    h = 0.004
    changes = 0
    for x0, y0, x1, y1 in footprints():
        xs = np.arange(x0 - 0.02, x1 + 0.02, h) + 0.3 * h
        ys = np.arange(y0 - 0.02, y1 + 0.02, h) + 0.4 * h
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        st = solid(np.stack([X.ravel(), Y.ravel()], axis=1)).reshape(X.shape)
        P = np.stack([X, Y, np.zeros_like(X)], axis=-1)
        for a, b in (((slice(None, -1), slice(None)), (slice(1, None), slice(None))),
                     ((slice(None), slice(None, -1)), (slice(None), slice(1, None)))):
            diff = st[a] != st[b]
            mids = 0.5 * (P[a][diff] + P[b][diff]) @ R.T
            changes += len(mids)
            dist = np.min([seg_dist(mids, c.points[0], c.points[1]) for c in floor], axis=0)
            assert dist.max() <= 0.5 * h + 2 * tol, dist.max()
    assert changes >= len(footprints()) * 2 * (WIDTH + DEPTH) / h * 0.9
