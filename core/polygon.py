# SPDX-License-Identifier: GPL-3.0-or-later
"""Small 2D convex-polygon kernels used per point by the exact evaluator.

Polygons are Python lists of ``(x, y)`` tuples, counter-clockwise (CCW). The polygons
are tiny (a handful of vertices), so plain Python floats beat numpy's per-call overhead.

* :func:`subtract` — convex ``A`` minus convex ``B`` as up to ``len(B)`` disjoint convex
  pieces, by splitting ``A`` with ``B``'s edge lines in turn (the part outside each line
  is a piece; the rest goes on; what is left at the end lies inside ``B``).
* :func:`clip_segment` — the parameter interval of a segment inside a convex polygon's
  open interior (Cyrus–Beck), used to build the boundary of the visible region.

Tolerance: a vertex within ``eps`` (a length) of a splitting line counts as *on* it and is
never split off, so no sliver thinner than ``eps`` is created and coincident edges (shared
edges of adjacent occluders, occluder edges lying on the light boundary) do not split.
"""

from __future__ import annotations

import math

__all__ = ["signed_area", "edge_lines", "split", "subtract", "clip_segment", "ccw"]


def signed_area(poly) -> float:
    """Shoelace area (> 0 for CCW)."""
    a = 0.0
    m = len(poly)
    for i in range(m):
        x0, y0 = poly[i]
        x1, y1 = poly[(i + 1) % m]
        a += x0 * y1 - x1 * y0
    return 0.5 * a


def ccw(poly):
    """``poly`` as a CCW list (reversed if its area is negative)."""
    return poly if signed_area(poly) >= 0 else poly[::-1]


def edge_lines(poly):
    """Unit inward lines ``(a, b, c)`` of a CCW polygon's edges: ``a x + b y + c`` is the
    signed distance, positive inside. Zero-length edges are skipped."""
    out = []
    m = len(poly)
    for i in range(m):
        x0, y0 = poly[i]
        x1, y1 = poly[(i + 1) % m]
        dx, dy = x1 - x0, y1 - y0
        ln = math.hypot(dx, dy)
        if ln == 0.0:
            continue
        a, b = -dy / ln, dx / ln
        out.append((a, b, -(a * x0 + b * y0)))
    return out


def split(poly, line, eps):
    """Split convex CCW ``poly`` by ``line`` into ``(inside, outside)`` (either may be
    ``None``); ``inside`` is where ``a x + b y + c > 0``."""
    a, b, c = line
    f = [a * x + b * y + c for x, y in poly]
    has_in = has_out = False
    side = []
    for v in f:
        if v > eps:
            side.append(1)
            has_in = True
        elif v < -eps:
            side.append(-1)
            has_out = True
        else:
            side.append(0)
    if not has_out:
        return poly, None
    if not has_in:
        return None, poly
    ins, outs = [], []
    m = len(poly)
    for i in range(m):
        si = side[i]
        p = poly[i]
        if si >= 0:
            ins.append(p)
        if si <= 0:
            outs.append(p)
        j = i + 1 if i + 1 < m else 0
        sj = side[j]
        if si * sj < 0:
            t = f[i] / (f[i] - f[j])
            q = poly[j]
            x = (p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]))
            ins.append(x)
            outs.append(x)
    return ins, outs


def _separated(a_poly, b_lines, eps) -> bool:
    for a, b, c in b_lines:
        if all(a * x + b * y + c <= eps for x, y in a_poly):
            return True
    return False


def subtract(A, B, B_lines, A_lines, eps):
    """Convex ``A`` minus convex ``B`` (both CCW) as a list of disjoint convex pieces.

    ``B_lines``/``A_lines`` are :func:`edge_lines` of ``B``/``A`` (passed in because
    callers reuse them). Returns ``[A]`` itself when the two are separated.
    """
    if _separated(A, B_lines, eps) or _separated(B, A_lines, eps):
        return [A]
    out = []
    R = A
    for line in B_lines:
        ins, outs = split(R, line, eps)
        if outs is not None and len(outs) >= 3:
            out.append(outs)
        if ins is None or len(ins) < 3:
            return out
        R = ins
    return out


def clip_segment(p, q, lines, eps):
    """Parameter interval ``(t0, t1)`` of segment ``p + t (q - p)``, ``0 <= t <= 1``, lying
    in the open interior of the convex polygon with inward unit ``lines``; ``None`` if
    empty. A segment lying on an edge line (both ends within ``eps`` of it) is not
    inside; otherwise the crossing parameters are exact (no ``eps`` shrinking)."""
    t0, t1 = 0.0, 1.0
    for a, b, c in lines:
        f0 = a * p[0] + b * p[1] + c
        f1 = a * q[0] + b * q[1] + c
        if abs(f0) <= eps and abs(f1) <= eps:
            return None  # on the edge line: not in the open interior
        if f0 <= 0.0 and f1 <= 0.0:
            return None
        if f0 >= 0.0 and f1 >= 0.0:
            continue
        t = f0 / (f0 - f1)
        if f0 < 0.0:
            if t > t0:
                t0 = t
        else:
            if t < t1:
                t1 = t
        if t0 >= t1:
            return None
    return t0, t1
