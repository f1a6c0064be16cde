"""Noding of 2D segments (core/segments2d.py), checked with exact predicates."""

import random
from fractions import Fraction

from core.predicates import segment_intersection_kind
from core.segments2d import node_segments


def _length(points, pieces, label):
    tot = 0.0
    for i, j, lab in pieces:
        if label in lab:
            (x0, y0), (x1, y1) = points[i], points[j]
            tot += ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5
    return tot


def _assert_noded(points, pieces):
    for x in range(len(pieces)):
        for y in range(x + 1, len(pieces)):
            i, j, _ = pieces[x]
            k, l, _ = pieces[y]
            kind = segment_intersection_kind(points[i], points[j], points[k], points[l])
            shared = {i, j} & {k, l}
            if shared:
                assert kind != "overlap", (pieces[x], pieces[y])
            else:
                assert kind == "none", (kind, points[i], points[j], points[k], points[l])


def test_t_junction_and_overlap_box_on_floor():
    # Floor y=0 from -5..5; box cross-section square on it (bottom overlaps the floor).
    segs = [((-5, 0), (5, 0)), ((-1, 0), (1, 0)), ((1, 0), (1, 2)), ((1, 2), (-1, 2)), ((-1, 2), (-1, 0))]
    labels = ["floor", "bottom", "right", "top", "left"]
    pts, pieces = node_segments(segs, labels, 1e-9)
    _assert_noded(pts, pieces)
    assert abs(_length(pts, pieces, "floor") - 10) < 1e-12
    assert abs(_length(pts, pieces, "bottom") - 2) < 1e-12
    both = [lab for _, _, lab in pieces if lab == frozenset({"floor", "bottom"})]
    assert len(both) == 1  # the overlap is one piece carrying both labels
    assert len(pieces) == 3 + 3  # floor in 3 pieces (one shared), right, top, left


def test_random_segments_are_noded_exactly_and_lengths_kept():
    rng = random.Random(3)
    for trial in range(40):
        segs, labels = [], []
        for k in range(rng.randint(2, 12)):
            if rng.random() < 0.5:  # integer grid: degenerate contacts and overlaps
                a = (rng.randint(0, 4), rng.randint(0, 4))
                b = (rng.randint(0, 4), rng.randint(0, 4))
            else:
                a = (rng.uniform(0, 4), rng.uniform(0, 4))
                b = (rng.uniform(0, 4), rng.uniform(0, 4))
            if a == b:
                continue
            segs.append((tuple(map(float, a)), tuple(map(float, b))))
            labels.append(k)
        pts, pieces = node_segments(segs, labels, 1e-9)
        _assert_noded(pts, pieces)
        for (a, b), lab in zip(segs, labels):
            want = ((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2) ** 0.5
            assert abs(_length(pts, pieces, lab) - want) < 1e-7


def test_batched_split_tests_equal_the_plain_loop():
    """segments2d._pair_splits (all candidate pairs at once in numpy) gives the plain
    loop's split points, in its order, on random segments with planted T-junctions,
    shared endpoints, collinear overlaps, zero-length and near-miss (within eps) cases."""
    from core.segments2d import _candidates, _pair_splits, _split_points

    rng = random.Random(7)
    eps = 1e-9
    for trial in range(60):
        segs = []
        for _ in range(rng.randint(2, 40)):
            a = (rng.uniform(0, 1), rng.uniform(0, 1))
            b = (rng.uniform(0, 1), rng.uniform(0, 1))
            segs.append((a, b))
        for _ in range(10):
            (a, b) = rng.choice(segs)
            t = rng.random()
            p = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
            kind = rng.randrange(5)
            if kind == 0:  # T-junction (up to rounding)
                segs.append((p, (rng.uniform(0, 1), rng.uniform(0, 1))))
            elif kind == 1:  # shared endpoint
                segs.append((a, (rng.uniform(0, 1), rng.uniform(0, 1))))
            elif kind == 2:  # collinear overlap
                u = min(1.0, t + 0.3)
                segs.append((p, (a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]))))
            elif kind == 3:  # zero length
                segs.append((p, p))
            else:  # an end within eps of the segment
                segs.append(((p[0] + 0.5 * eps, p[1]), (rng.uniform(0, 1), rng.uniform(0, 1))))
        pairs = _candidates(segs)
        ref: dict = {}
        for x, y in pairs:
            (a, b), (c, d) = segs[x], segs[y]
            for p in _split_points(a, b, c, d, eps):
                ref.setdefault(x, []).append(p)
            for p in _split_points(c, d, a, b, eps):
                ref.setdefault(y, []).append(p)
        assert _pair_splits(segs, pairs, eps) == ref, trial
