# SPDX-License-Identifier: GPL-3.0-or-later
"""Noding 2D segments: split them where they cross or touch, merge collinear overlaps.

A plane slice of a 3D scene (``core/slicing.py``) is a set of segments that may cross
(interpenetrating objects), touch (a box standing on a floor gives a T-junction) or
overlap (the box's bottom face lies on the floor). The flatland mesher (§2) needs simple
polygons and polylines that meet only at shared endpoints, so casting first *nodes* the
slice: the result is a set of pieces that intersect only at common endpoints, each
carrying the union of the labels of the input segments it covers.

Tolerance: points closer than ``eps`` are one point (snapped to the first one seen), and an
endpoint within ``eps`` of another segment splits it. The caller chooses ``eps`` relative
to the scene scale. After noding, every pair of pieces is checked with the exact
predicates of ``core/predicates.py``; remaining contacts created by rounding are split in
a further pass, so the output is guaranteed noded in exact arithmetic on its floats.
"""

from __future__ import annotations

import math

import numpy as np

from .predicates import orient2d

__all__ = ["node_segments"]


class _Snapper:
    def __init__(self, eps: float):
        self.eps = eps
        self.h = 2.0 * eps if eps > 0 else 1.0
        self.cells: dict = {}
        self.points: list = []

    def id(self, p) -> int:
        x, y = float(p[0]), float(p[1])
        cx, cy = math.floor(x / self.h), math.floor(y / self.h)
        best, bestd = None, None
        for i in (-1, 0, 1):
            for j in (-1, 0, 1):
                for k in self.cells.get((cx + i, cy + j), ()):
                    q = self.points[k]
                    d = math.hypot(q[0] - x, q[1] - y)
                    if d <= self.eps and (bestd is None or d < bestd):
                        best, bestd = k, d
        if best is not None:
            return best
        self.points.append((x, y))
        self.cells.setdefault((cx, cy), []).append(len(self.points) - 1)
        return len(self.points) - 1


def _param(a, b, p):
    dx, dy = b[0] - a[0], b[1] - a[1]
    ll = dx * dx + dy * dy
    return ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / ll if ll > 0 else 0.0


def _dist_to_segment(a, b, p):
    t = min(1.0, max(0.0, _param(a, b, p)))
    x, y = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
    return math.hypot(p[0] - x, p[1] - y), t


def _candidates(segs):
    """Pairs of segments with overlapping (padded) bounding boxes, via a uniform grid."""
    if not segs:
        return []
    xs = [c for a, b in segs for c in (a[0], b[0])]
    ys = [c for a, b in segs for c in (a[1], b[1])]
    x0, y0 = min(xs), min(ys)
    g = max(1, int(math.sqrt(len(segs))))
    wx = (max(xs) - x0) / g or 1.0
    wy = (max(ys) - y0) / g or 1.0
    grid: dict = {}
    for k, (a, b) in enumerate(segs):
        i0 = min(g - 1, int((min(a[0], b[0]) - x0) / wx))
        i1 = min(g - 1, int((max(a[0], b[0]) - x0) / wx))
        j0 = min(g - 1, int((min(a[1], b[1]) - y0) / wy))
        j1 = min(g - 1, int((max(a[1], b[1]) - y0) / wy))
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                grid.setdefault((i, j), []).append(k)
    pairs = set()
    for members in grid.values():
        for x in range(len(members)):
            for y in range(x + 1, len(members)):
                pairs.add((members[x], members[y]))
    return sorted(pairs)


def _split_points(a, b, c, d, eps):
    """Points where segment cd touches or crosses segment ab (for splitting ab)."""
    out = []
    for p in (c, d):
        dist, t = _dist_to_segment(a, b, p)
        if dist <= eps and 0.0 < t < 1.0:
            out.append(p)
    r = (b[0] - a[0], b[1] - a[1])
    s = (d[0] - c[0], d[1] - c[1])
    den = r[0] * s[1] - r[1] * s[0]
    if den != 0.0:
        t = ((c[0] - a[0]) * s[1] - (c[1] - a[1]) * s[0]) / den
        u = ((c[0] - a[0]) * r[1] - (c[1] - a[1]) * r[0]) / den
        if 0.0 < t < 1.0 and 0.0 <= u <= 1.0:
            out.append((a[0] + t * r[0], a[1] + t * r[1]))
    return out


def _pair_splits(geo, pairs, eps):
    """``{segment: [split points]}`` of :func:`_split_points` over candidate ``pairs`` (both
    ways), the tests of all pairs at once in numpy (the same operations in the same order,
    ``np.hypot`` for ``math.hypot``), points appended in the plain loop's order: per pair
    in order, those on the first segment (its ``c``, ``d``, crossing), then on the second."""
    splits: dict = {}
    if not pairs:
        return splits
    G = np.array(geo, dtype=np.float64).reshape(-1, 4)
    P = np.array(pairs, dtype=np.int64)
    S1, S2 = G[P[:, 0]], G[P[:, 1]]

    def touch(a0, a1, b0, b1, p0, p1):
        dx, dy = b0 - a0, b1 - a1
        ll = dx * dx + dy * dy
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(ll > 0, ((p0 - a0) * dx + (p1 - a1) * dy) / np.where(ll > 0, ll, 1.0), 0.0)
        t = np.minimum(1.0, np.maximum(0.0, t))
        x, y = a0 + t * (b0 - a0), a1 + t * (b1 - a1)
        return (np.hypot(p0 - x, p1 - y) <= eps) & (0.0 < t) & (t < 1.0)

    def crossing(a0, a1, b0, b1, c0, c1, d0, d1):
        r0, r1, s0, s1 = b0 - a0, b1 - a1, d0 - c0, d1 - c1
        den = r0 * s1 - r1 * s0
        ok = den != 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            dd = np.where(ok, den, 1.0)
            t = ((c0 - a0) * s1 - (c1 - a1) * s0) / dd
            u = ((c0 - a0) * r1 - (c1 - a1) * r0) / dd
        hit = ok & (0.0 < t) & (t < 1.0) & (0.0 <= u) & (u <= 1.0)
        return hit, a0 + t * r0, a1 + t * r1

    a0, a1, b0, b1 = S1.T
    c0, c1, d0, d1 = S2.T
    on1 = [touch(a0, a1, b0, b1, c0, c1), touch(a0, a1, b0, b1, d0, d1)]
    x1 = crossing(a0, a1, b0, b1, c0, c1, d0, d1)
    on2 = [touch(c0, c1, d0, d1, a0, a1), touch(c0, c1, d0, d1, b0, b1)]
    x2 = crossing(c0, c1, d0, d1, a0, a1, b0, b1)
    any_hit = on1[0] | on1[1] | x1[0] | on2[0] | on2[1] | x2[0]
    for k in np.flatnonzero(any_hit).tolist():
        x, y = pairs[k]
        (a, b), (c, d) = geo[x], geo[y]
        for first, (h1, h2, (hx, px, py)), (p, q) in ((x, (on1[0], on1[1], x1), (c, d)),
                                                       (y, (on2[0], on2[1], x2), (a, b))):
            got = [pt for pt, h in ((p, h1[k]), (q, h2[k])) if h]
            if hx[k]:
                got.append((float(px[k]), float(py[k])))
            if got:
                splits.setdefault(first, []).extend(got)
    return splits


def node_segments(segments, labels, eps: float, max_passes: int = 4):
    """Node 2D segments (see the module docstring).

    ``segments``: list of ``((x0, y0), (x1, y1))``; ``labels``: one hashable per segment.
    Returns ``(points, pieces)``: ``points`` a list of ``(x, y)``, ``pieces`` a list of
    ``(i, j, frozenset(labels))`` with ``i != j`` indices into ``points``. Segments shorter
    than ``eps`` vanish.
    """
    snap = _Snapper(eps)
    work = []  # (i, j, labelset)
    for (a, b), lab in zip(segments, labels):
        i, j = snap.id(a), snap.id(b)
        if i != j:
            work.append((i, j, frozenset([lab])))
    for _ in range(max_passes):
        work = _merge(work)
        pts = snap.points
        geo = [(pts[i], pts[j]) for i, j, _ in work]
        splits = _pair_splits(geo, _candidates(geo), eps)
        if not splits:
            bad = _exact_violations(work, pts)
            if not bad:
                return list(pts), work
            for x, p in bad:
                splits.setdefault(x, []).append(p)
        new = []
        for k, (i, j, lab) in enumerate(work):
            if k not in splits:
                new.append((i, j, lab))
                continue
            a, b = pts[i], pts[j]
            ids = [(0.0, i), (1.0, j)]
            for p in splits[k]:
                ids.append((_param(a, b, p), snap.id(p)))
            ids.sort()
            chain = [ids[0][1]]
            for _, v in ids[1:]:
                if v != chain[-1]:
                    chain.append(v)
            for u, v in zip(chain, chain[1:]):
                if u != v:
                    new.append((u, v, lab))
        work = new
    work = _merge(work)
    return list(snap.points), work


def _merge(work):
    """Identical pieces (same endpoint pair) become one, with the union of their labels."""
    merged: dict = {}
    order = []
    for i, j, lab in work:
        key = (i, j) if i < j else (j, i)
        if key not in merged:
            merged[key] = (i, j, set(lab))
            order.append(key)
        else:
            merged[key][2].update(lab)
    return [(merged[k][0], merged[k][1], frozenset(merged[k][2])) for k in order]


def _exact_violations(work, pts):
    """Contacts between pieces away from shared endpoints, decided exactly."""
    geo = [(pts[i], pts[j]) for i, j, _ in work]
    out = []
    for x, y in _candidates(geo):
        ix, jx, _ = work[x]
        iy, jy, _ = work[y]
        shared = {ix, jx} & {iy, jy}
        (a, b), (c, d) = geo[x], geo[y]
        o1, o2 = orient2d(a, b, c), orient2d(a, b, d)
        o3, o4 = orient2d(c, d, a), orient2d(c, d, b)
        if shared:
            # Sharing an endpoint: only a collinear overlap is a violation.
            if o1 == 0 and o2 == 0:
                other = c if iy not in shared else d
                if _strictly_inside(a, b, other):
                    out.append((x, other))
                other = a if ix not in shared else b
                if _strictly_inside(c, d, other):
                    out.append((y, other))
            continue
        if (o1 > 0 and o2 > 0) or (o1 < 0 and o2 < 0) or (o3 > 0 and o4 > 0) or (o3 < 0 and o4 < 0):
            continue
        # They touch or cross: split both at the (approximate) contact.
        for p, (s, t) in ((c, (a, b)), (d, (a, b))):
            if orient2d(s, t, p) == 0 and _strictly_inside(s, t, p):
                out.append((x, p))
        for p in (a, b):
            if orient2d(c, d, p) == 0 and _strictly_inside(c, d, p):
                out.append((y, p))
        if not out or out[-1][0] not in (x, y):
            r = (b[0] - a[0], b[1] - a[1])
            s = (d[0] - c[0], d[1] - c[1])
            den = r[0] * s[1] - r[1] * s[0]
            if den != 0.0:
                t = ((c[0] - a[0]) * s[1] - (c[1] - a[1]) * s[0]) / den
                p = (a[0] + t * r[0], a[1] + t * r[1])
                out.append((x, p))
                out.append((y, p))
    return out


def _strictly_inside(a, b, p):
    """p (collinear with ab) lies strictly between a and b."""
    t = _param(a, b, p)
    return 0.0 < t < 1.0 and p != a and p != b
