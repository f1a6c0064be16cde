# SPDX-License-Identifier: GPL-3.0-or-later
"""Lambert's contour integral: the exact point-to-polygon form factor.

For a receiving point ``x`` with unit normal ``n`` and a planar region bounded by
directed edges ``p_i -> q_i`` (all vertices relative to ``x``: ``r0 = p - x``,
``r1 = q - x``), the differential form factor is (Lambert 1760; [NN85], [BRW89]; the
"simple contour integral" of Ghali & Stewart 1996, §1)::

    F = 1/(2 pi) * sum_i  theta_i * n . (r1_i x r0_i) / |r1_i x r0_i|,
    theta_i = angle(r0_i, r1_i) = atan2(|r0_i x r1_i|, r0_i . r1_i).

**Sign convention.** Edges run *counter-clockwise as seen from x* (the region is on
the left of each edge for a viewer at ``x`` looking at it). Then a region facing the
receiver gets ``F > 0``; ``F`` is ``(1/pi) * integral cos(theta_x) d(omega)``, the share of
the receiver's cosine-weighted hemisphere covered by the region (``F <= 1``). Reversed
loops (holes) contribute negatively, so a region with holes is the sum over all of its
boundary loops (outer CCW, holes CW, as seen from ``x``).

**Numerics.** Each term is evaluated as ``(theta/s) * n.(r1 x r0)`` with
``c = r0 x r1 = r0 x (q - p)`` (the edge vector enters directly, so a tiny edge far
from ``x`` keeps full relative precision instead of suffering the cancellation of
``r0 x r1``), ``s = |c|`` and ``theta = atan2(s, r0.r1)``. ``theta/s`` needs no series:
``atan2`` is correctly rounded near 0, so ``theta/s -> 1/(r0.r1)`` smoothly. An edge
collinear with ``x`` (``s == 0``: zero length, or pointing at/away from ``x``) contributes
exactly 0, never NaN. Nothing is clamped: an edge passing *through* ``x`` (``theta = pi``)
is a genuine singularity and is the caller's business (the evaluator never produces one:
all its edges lie on the light plane at distance ``> tol`` from ``x``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["edge_terms", "loop_form_factor", "polygon_form_factor"]

_INV_2PI = 1.0 / (2.0 * np.pi)


def edge_terms(r0: np.ndarray, e: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Per-edge contributions to ``F`` (already divided by ``2 pi``).

    ``r0`` (..., 3): edge start minus ``x``; ``e`` (..., 3): edge vector ``q - p``;
    ``n`` (..., 3): unit receiver normal. All broadcast together. Sum the result over
    the edges of CCW-seen-from-x loops to get ``F``.
    """
    r0 = np.asarray(r0, dtype=np.float64)
    e = np.asarray(e, dtype=np.float64)
    c = np.cross(r0, e)  # = r0 x r1
    s = np.sqrt(np.einsum("...i,...i->...", c, c))
    d = np.einsum("...i,...i->...", r0, r0 + e)  # r0 . r1
    theta = np.arctan2(s, d)
    ratio = np.divide(theta, s, out=np.zeros_like(s), where=s > 0)
    # n . (r1 x r0) = - n . c
    return -_INV_2PI * ratio * np.einsum("...i,...i->...", n, c)


def loop_form_factor(x, n, verts) -> np.ndarray:
    """``F`` of closed vertex loops ``verts`` (..., V, 3) (vertex V-1 joins vertex 0)
    for points ``x`` (..., 3) with unit normals ``n`` (..., 3); CCW seen from ``x``."""
    verts = np.asarray(verts, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    r0 = verts - x[..., None, :]
    e = np.roll(verts, -1, axis=-2) - verts
    return edge_terms(r0, e, n[..., None, :]).sum(axis=-1)


def polygon_form_factor(x, n, verts) -> np.ndarray:
    """Alias of :func:`loop_form_factor` for a single polygon (no visibility, no
    horizon clipping: the polygon must lie wholly above the receiver's tangent plane)."""
    return loop_form_factor(x, n, verts)
