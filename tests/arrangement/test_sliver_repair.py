# SPDX-License-Identifier: GPL-3.0-or-later
"""core/arrangement.py's sliver repair (``_repair_slivers``), against plain facts and
against itself on the plain scan:

* triangulations of bowed chains of nearly collinear points (the float32 CDT's slivers;
  flips cascade along the chain, and without the walk of ``_repair_steps`` a pair of
  slivers on a run of four points swapped back and forth until the step budget ran
  out): every sliver removed, the same area, a manifold edge set, and the heap-and-edge-
  map steps equal to the plain scan's (every step a full argmin and neighbour search);
* two vertices closer than the CDT's merging distance (``_collapse``): merged, the lower
  rank removed, constraint keys moved onto the kept vertex; without ranks, no repair."""

import functools

import numpy as np
import pytest

import core.arrangement as arr
from core._mathutils import geometry  # noqa: F401  (Blender's mathutils: import bpy first)


def _strip(seed, n, wiggle, group=None):
    """A convex polygon: ``n`` points along the x axis, bowed down by at most ``wiggle``,
    and an apex above; triangulated by random recursive splits (any is valid for a convex
    polygon), so most triangles are slivers of the bowed chain, with random interior
    diagonals as constrained (curve) edges. With ``group`` (max size), runs of 3 to
    ``group`` consecutive chain points are triangulated among themselves and the rest is
    a fan from the apex: every sliver is removable, by flips cascading along each run;
    without, slivers span the whole chain and the repair gives up (the error path)."""
    rng = np.random.default_rng(seed)
    x = np.concatenate([[0.0], np.sort(rng.uniform(0.0, 1.0, n - 2)), [1.0]])
    y = -wiggle * 4.0 * x * (1.0 - x)
    xy = np.array(list(zip(x, y)) + [(rng.uniform(0.2, 0.8), 1.0)], dtype=np.float64)
    tri, diag = [], []

    def split(poly):
        if len(poly) == 3:
            tri.append(tuple(poly))
            return
        i, j = sorted(rng.choice(len(poly), 2, replace=False).tolist())
        if j - i < 2 and not (i == 0 and j == len(poly) - 1):
            j = i + 2 if i + 2 < len(poly) else None
            if j is None:
                i, j = 0, 2
        if i == 0 and j == len(poly) - 1:
            i, j = 0, len(poly) - 2
        diag.append((poly[i], poly[j]))
        split(poly[i:j + 1])
        split(poly[j:] + poly[:i + 1])

    if group is None:
        split(list(range(len(xy))))
    else:
        ends, i = [0], 0
        while i < n - 1:
            i = min(n - 1, i + int(rng.integers(2, group)))
            ends.append(i)
        for a, b in zip(ends, ends[1:]):
            if b - a >= 2:
                split(list(range(a, b + 1)))
            tri.append((a, b, n))  # the run's outer side to the apex

    tri = np.array(tri, dtype=np.int64)
    P = xy[tri]
    assert np.all(arr._cross2(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]) > 0)
    nO = len(xy)
    cons = {min(a, b) * nO + max(a, b) for a, b in diag if rng.random() < 0.3}
    return tri, xy, cons


def _run(fn, tri, xy, cons, hmin):
    ck = set(cons)
    try:
        return fn(7, tri, xy, ck, len(xy), hmin), ck, None
    except arr.ArrangementError as e:
        return None, ck, str(e)


def _area(tri, xy):
    P = xy[tri]
    return 0.5 * arr._cross2(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])


def _check_triangulation(out, tri, xy, hmin):
    h, _ = arr._heights(out, xy)
    assert np.all(h > hmin)
    assert abs(_area(out, xy).sum() - _area(tri, xy).sum()) < 1e-12
    e = np.concatenate([out[:, [0, 1]], out[:, [1, 2]], out[:, [2, 0]]])
    assert len({tuple(r) for r in e.tolist()}) == len(e)  # each directed edge once


@pytest.mark.parametrize("seed", range(12))
def test_slivers_of_collinear_runs_are_removed_alike_by_heap_and_scan(seed):
    n = 40 + 20 * seed
    tri, xy, cons = _strip(seed, n, 1e-9, group=None if seed % 4 == 3 else 3 + seed % 5)
    hmin = 1e-7
    h, _ = arr._heights(tri, xy)
    assert np.count_nonzero(h <= hmin) > arr._PLAIN_FLIPS  # the heap path runs
    fast, ck_f, err_f = _run(arr._repair_slivers, tri, xy, cons, hmin)
    ref, ck_r, err_r = _run(functools.partial(arr._repair_slivers, plain_only=True), tri, xy, cons, hmin)
    assert err_f is None and err_r is None
    assert ck_f == ck_r
    assert np.array_equal(fast, ref)
    _check_triangulation(fast, tri, xy, hmin)


def test_few_slivers_stay_on_the_plain_scan():
    tri, xy, cons = _strip(3, 6, 1e-9, group=4)
    fast, ck_f, err_f = _run(arr._repair_slivers, tri, xy, cons, 1e-7)
    ref, ck_r, err_r = _run(functools.partial(arr._repair_slivers, plain_only=True), tri, xy, cons, 1e-7)
    assert err_f is None and err_r is None and ck_f == ck_r
    assert np.array_equal(fast, ref)


def _near_pair(d):
    """A unit square (corners 0-3, boundary) with interior points 4 (an input point) and 5
    (a crossing) ``d`` apart on the diagonal from corner 0 to 2: four triangles on the
    square's sides and two slivers (1, 5, 4), (3, 4, 5) on the pair; (4, 5) and (5, 2)
    constrained (curve edges)."""
    xy = np.array([(0, 0), (1, 0), (1, 1), (0, 1), (0.5, 0.5), (0.5 + 0.6 * d, 0.5 + 0.8 * d)], dtype=np.float64)
    tri = np.array([(0, 1, 4), (1, 2, 5), (2, 3, 5), (3, 0, 4), (1, 5, 4), (3, 4, 5)], dtype=np.int64)
    tri = np.array([t if arr._cross2(xy[t[1]] - xy[t[0]], xy[t[2]] - xy[t[0]]) > 0 else t[[0, 2, 1]] for t in tri])
    nO = len(xy)
    cons = {4 * nO + 5, 2 * nO + 5}
    rank = np.array([2, 2, 2, 2, 1, 0])
    return tri, xy, cons, rank


def test_vertices_closer_than_the_merging_distance_are_merged():
    d, hmin = 1e-9, 1e-8
    tri, xy, cons, rank = _near_pair(d)
    assert np.count_nonzero(arr._heights(tri, xy)[0] <= hmin) == 2
    ck = set(cons)
    out = arr._repair_slivers(7, tri, xy, ck, len(xy), hmin, rank=rank, merge=1e-6)
    assert 5 not in out and 4 in out  # the crossing goes, the input point stays
    assert len(out) == 4
    _check_triangulation(out, tri, xy, hmin)
    assert ck == {2 * len(xy) + 4}  # (5, 2) -> (4, 2); (4, 5) gone
    # without ranks (or beyond the merging distance) flips alone cannot separate them
    with pytest.raises(arr.ArrangementError):
        arr._repair_slivers(7, tri, xy, set(cons), len(xy), hmin)
    with pytest.raises(arr.ArrangementError):
        arr._repair_slivers(7, tri, xy, set(cons), len(xy), hmin, rank=rank, merge=0.5 * d)


def test_two_boundary_points_are_never_merged():
    tri, xy, cons, rank = _near_pair(1e-9)
    with pytest.raises(arr.ArrangementError):
        arr._repair_slivers(7, tri, xy, set(cons), len(xy), 1e-8, rank=np.full(6, 2), merge=1e-6)
