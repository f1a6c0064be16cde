# SPDX-License-Identifier: GPL-3.0-or-later
"""core.vectors.cross against numpy's own cross product (bitwise, broadcast shapes)."""

import numpy as np

from core.vectors import cross


def test_cross_equals_numpy_bitwise():
    rng = np.random.default_rng(0)
    for sa, sb in [((5, 3), (5, 3)), ((4, 1, 3), (4, 7, 3)), ((3,), (6, 3)), ((6, 3), (3,)), ((3,), (3,))]:
        a = rng.normal(size=sa) * 10.0 ** rng.uniform(-8, 8, size=sa)
        b = rng.normal(size=sb)
        assert np.array_equal(cross(a, b), np.cross(a, b)), (sa, sb)
