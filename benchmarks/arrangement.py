# SPDX-License-Identifier: GPL-3.0-or-later
"""Timing of core/arrangement.split_mesh on a grid floor.

    .venv/bin/python benchmarks/arrangement.py [n] [curves] [seed]

Two workloads on an n x n quad floor (default 40 x 40, 200 curves):

* ``local``: every curve is a short random segment/polyline inside one face (the face's
  bounding box), as a producer that already cut its curves per face would emit them;
* ``lines``: long random lines across the floor, each given to every face it may cross
  (so every such face clips it; copies on adjacent faces meet on shared edges).
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from core.arrangement import split_mesh  # noqa: E402
from core.curves import Curve  # noqa: E402
from core.scene import Mesh  # noqa: E402


def grid(n: int) -> Mesh:
    xs = np.arange(n + 1, dtype=np.float64)
    V = np.array([(x, y, 0.0) for y in xs for x in xs])
    F = [[j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i] for j in range(n) for i in range(n)]
    return Mesh.from_faces("floor", V, F)


def local_curves(n, count, rng):
    out = []
    for _ in range(count):
        f = int(rng.integers(n * n))
        x0, y0 = f % n, f // n
        k = int(rng.integers(2, 5))
        pts = np.column_stack([x0 + rng.uniform(-0.2, 1.2, k), y0 + rng.uniform(-0.2, 1.2, k), np.zeros(k)])
        out.append(Curve(1, pts, (0, f)))
    return out


def long_lines(n, count, rng):
    out = []
    for _ in range(count):
        a, b = rng.uniform(0, n, 2), rng.uniform(0, n, 2)
        d = b - a
        ln = np.linalg.norm(d)
        if ln == 0:
            continue
        b = a + d / ln * min(ln, 8.0)  # lines up to 8 faces long
        pts = np.array([(*a, 0.0), (*b, 0.0)])
        lo, hi = np.floor(np.minimum(a, b)).astype(int), np.floor(np.maximum(a, b)).astype(int)
        for j in range(max(lo[1], 0), min(hi[1], n - 1) + 1):
            for i in range(max(lo[0], 0), min(hi[0], n - 1) + 1):
                out.append(Curve(1, pts, (0, j * n + i)))
    return out


def main(argv):
    n = int(argv[1]) if len(argv) > 1 else 40
    count = int(argv[2]) if len(argv) > 2 else 200
    seed = int(argv[3]) if len(argv) > 3 else 0
    mesh = grid(n)
    for name, make in (("local", local_curves), ("lines", long_lines)):
        rng = np.random.default_rng(seed)
        curves = make(n, count, rng)
        t = time.perf_counter()
        sub, st = split_mesh(mesh, 0, curves)
        dt = time.perf_counter() - t
        sub.validate(np.diff(mesh.face_offsets), len(mesh.vertices))
        print(
            f"{name:6s} {n}x{n} floor, {count} curves -> {len(curves)} face curves: {dt * 1e3:8.1f} ms; "
            f"faces split {st.faces_split}, touched {st.faces_touched}, vertices added {st.vertices_added}, "
            f"triangles {st.triangles}, cells {st.cells}, output faces {sub.face_count}"
        )


if __name__ == "__main__":
    main(sys.argv)
