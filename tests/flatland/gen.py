# SPDX-License-Identifier: GPL-3.0-or-later
"""Random flatland scene generators shared by tests and benchmarks."""
from __future__ import annotations

import random

from core.flatland import FlatlandError, FlatlandScene


def random_grid_scene(rng: random.Random, n_objs=3, grid=6, allow_points=True):
    """Small integer-grid scene (degenerate on purpose: collinear triples, shared
    endpoints, endpoints on the source line). Returns a valid FlatlandScene or None."""
    emit = rng.choice(["left", "right"])
    y_src = grid
    x0 = rng.randint(0, grid // 2)
    x1 = rng.randint(x0 + 1, grid)
    src = ((x0, y_src), (x1, y_src)) if emit == "right" else ((x1, y_src), (x0, y_src))
    if rng.random() < 0.3:
        src = (src[1], src[0])
        emit = "left" if emit == "right" else "right"
    pts = lambda: (rng.randint(-2, grid + 2), rng.randint(-1, grid + 1))
    polygons, polylines, points, grazing = [], [], [], []
    for _ in range(n_objs):
        r = rng.random()
        if r < 0.25:
            polygons.append([pts() for _ in range(3)])
        elif r < 0.75:
            polylines.append([pts() for _ in range(rng.choice([2, 2, 3]))])
        elif r < 0.9 and allow_points:
            points.append(pts())
        else:
            grazing.append([pts(), pts()])
    try:
        return FlatlandScene(source=src, emit=emit, polygons=polygons, polylines=polylines,
                             points=points, grazing=grazing)
    except FlatlandError:
        return None


def random_float_scene(rng: random.Random, n_segs=4):
    src = ((rng.uniform(-1, 0), 3.0), (rng.uniform(1, 2), 3.0 + rng.uniform(-0.5, 0.5)))
    segs = []
    for _ in range(n_segs):
        x, y = rng.uniform(-2, 3), rng.uniform(-1, 2.5)
        segs.append([(x, y), (x + rng.uniform(-1, 1), y + rng.uniform(-1, 1))])
    try:
        return FlatlandScene(source=src, emit="right", polylines=segs)
    except FlatlandError:
        return None
