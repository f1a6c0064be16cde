# SPDX-License-Identifier: GPL-3.0-or-later
"""Small vector helpers shared by the geometry modules."""

from __future__ import annotations

import numpy as np

__all__ = ["cross"]


def cross(a, b):
    """``np.cross`` of 3-vectors along the last axis, broadcast, by components: the same
    products and differences (so the same bits), without ``np.cross``'s per-call overhead,
    which dominates on the small arrays of per-curve loops."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
