# SPDX-License-Identifier: GPL-3.0-or-later
"""core/shading.py: the corners' shading points beside contact curves.

``_near_segments_mask`` (a bounding-box filter, then the exact distances) against the plain
all-pairs distance, and ``corner_sample_points`` against its defining rule: corners of
vertices on a contact curve move towards their face's centroid until they are
``D0_NUDGE_REL * radius`` from every contact segment (or half-way), the others stay."""

import numpy as np

from core.shading import D0_NUDGE_REL, _dist_to_segments, _near_segments_mask, corner_sample_points
from core.subdivision import Subdivision


def test_near_mask_equals_the_plain_distance_test():
    rng = np.random.default_rng(3)
    for trial in range(30):
        A = rng.uniform(-1, 1, (rng.integers(1, 30), 3)) * [1, 1, 0.01]
        B = A + rng.normal(0, 0.2, A.shape)
        X = rng.uniform(-3, 3, (400, 3))
        X[:50] = A[rng.integers(0, len(A), 50)] + rng.normal(0, 1e-3, (50, 3))  # some near
        r = 10 ** rng.uniform(-4, -1)
        np.testing.assert_array_equal(_near_segments_mask(X, A, B, r), _dist_to_segments(X, A, B) <= r)


def test_corners_on_a_contact_curve_move_into_their_face():
    # a 4 x 4 grid of unit quads on z = 0, a contact curve along x = 2 (a grid line)
    n = 4
    xs = np.arange(n + 1, dtype=float)
    V = np.array([(x, y, 0.0) for y in xs for x in xs])
    faces = [[j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i]
             for j in range(n) for i in range(n)]
    off = np.concatenate([[0], np.cumsum([len(f) for f in faces])])
    C = int(off[-1])
    sub = Subdivision(vertex_origin=np.arange(len(V)), vertex_position=V, face_offsets=off,
                      face_indices=np.concatenate(faces), face_origin=np.arange(len(faces)),
                      weight_offsets=np.arange(C + 1), weight_corner=np.zeros(C, dtype=np.int64),
                      weight_value=np.ones(C))
    segs = np.array([[(2.0, 0.0, 0.0), (2.0, 4.0, 0.0)]])
    radius = 10.0
    pts = corner_sample_points(V, sub, segs, radius=radius, snap=1e-7)
    corners = np.concatenate(faces)
    on = np.isclose(V[corners][:, 0], 2.0)
    assert np.array_equal(pts[~on], V[corners][~on])
    moved = pts[on] - V[corners][on]
    assert np.all(np.linalg.norm(moved, axis=1) > 0)
    d = _dist_to_segments(pts[on], segs[:, 0], segs[:, 1])
    assert np.all(d >= 0.99 * D0_NUDGE_REL * radius)
