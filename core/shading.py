# SPDX-License-Identifier: GPL-3.0-or-later
"""Where each output corner is shaded.

A corner's value is the exact irradiance at its vertex (paper §1: within a cell the
irradiance is a contour integral over the backprojection). On a D0 (contact) curve the
irradiance itself jumps, and the CORNER domain lets the corners on either side carry
different values: each such corner takes the one-sided limit *from its own face*. We
evaluate it at the vertex moved towards its output face's centroid until it is ``D0_NUDGE_REL * R``
away from every D0 curve (``R = max(scene.scale, |coordinates|)``), which is ten times the
evaluator's coplanarity tolerance (1e-6 R: nearer than that a face through the point is
ignored, as the point's own face must be) and small enough that the value differs from
the limit by about |grad F| * 1e-5 R. All other corners are evaluated exactly at their
vertex.
"""

from __future__ import annotations

import numpy as np

__all__ = ["D0_NUDGE_REL", "corner_sample_points"]

D0_NUDGE_REL = 1e-5


def _dist_to_segments(X, A, B, chunk=2048):
    """(len(X),) distance of each point to the nearest segment A[i]B[i]."""
    out = np.full(len(X), np.inf)
    if not len(A):
        return out
    d = B - A
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    for s in range(0, len(X), chunk):
        x = X[s:s + chunk]
        r = x[:, None, :] - A[None]
        t = np.clip(np.einsum("pqj,qj->pq", r, d) / dd, 0.0, 1.0)
        dist = np.linalg.norm(r - t[..., None] * d[None], axis=2)
        out[s:s + chunk] = dist.min(axis=1)
    return out


def _near_segments_mask(X, A, B, r):
    """(len(X),) ``_dist_to_segments(X, A, B) <= r``, computed only for the points inside
    the segments' bounding box grown by ``r`` (the others are farther than ``r`` from every
    segment): contact curves cover a small part of a large receiver."""
    out = np.zeros(len(X), dtype=bool)
    if not len(A) or not len(X):
        return out
    lo = np.minimum(A.min(axis=0), B.min(axis=0)) - r
    hi = np.maximum(A.max(axis=0), B.max(axis=0)) + r
    cand = np.flatnonzero(np.all((X >= lo) & (X <= hi), axis=1))
    if len(cand):
        out[cand] = _dist_to_segments(X[cand], A, B) <= r
    return out


def corner_sample_points(positions, sub, d0_segments, *, radius: float, snap: float):
    """(C, 3) shading points of the output corners of ``sub`` (a core Subdivision).

    ``positions``: (V, 3) world positions of the output vertices; ``d0_segments``: (k, 2, 3)
    D0 curve segments on this receiver; ``snap``: the distance within which a vertex lies on
    a curve (the arrangement's snap tolerance); ``radius``: R of the module docstring.
    """
    P = np.asarray(positions, dtype=np.float64)
    corners = sub.face_indices
    pts = P[corners].copy()
    segs = np.asarray(d0_segments, dtype=np.float64).reshape(-1, 2, 3)
    if not len(segs):
        return pts
    on = _near_segments_mask(P, segs[:, 0], segs[:, 1], 4.0 * snap)
    hit = np.flatnonzero(on[corners])
    if not len(hit):
        return pts
    sizes = np.diff(sub.face_offsets)
    face_of = np.repeat(np.arange(sub.face_count), sizes)
    centroid = np.add.reduceat(P[corners], sub.face_offsets[:-1], axis=0) / sizes[:, None]
    toward = centroid[face_of[hit]] - pts[hit]
    dist = np.linalg.norm(toward, axis=1)
    ok = dist > 0
    hit, toward, dist = hit[ok], toward[ok], dist[ok]
    u = toward / dist[:, None]
    nudge = D0_NUDGE_REL * radius
    # Walk towards the centroid until the point is ``nudge`` away from every D0 curve (a
    # corner of a long thin triangle along the curve needs more than ``nudge`` of walk),
    # never beyond half the way to the centroid.
    # (a point far enough, or half-way, stays so: only the others are measured again)
    step = np.minimum(nudge, 0.5 * dist)
    active = np.arange(len(hit))
    for _ in range(20):
        cand = pts[hit[active]] + u[active] * step[active, None]
        short = (_dist_to_segments(cand, segs[:, 0], segs[:, 1]) < 0.99 * nudge) & (step[active] < 0.5 * dist[active])
        if not np.any(short):
            break
        active = active[short]
        step[active] = np.minimum(2.0 * step[active], 0.5 * dist[active])
    pts[hit] += u * step[:, None]
    return pts
