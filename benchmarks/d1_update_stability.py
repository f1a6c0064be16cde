# SPDX-License-Identifier: GPL-3.0-or-later
"""Stability of the D1 updates (§4): chains (§4.1) vs symbolic (§4.3/4.4).

    python -m benchmarks.d1_update_stability [--k 3 4 ...] [--p 3 6 ...]

Configurations: a convex k-gon occluder face in the vertical plane x = 0.1, which cuts a
square light, above a floor grid; its vertices perturbed out of the plane by relative
10^-p (p = 3..15) and the exact (degenerate-free, planar) one; and (§4.2) an axis-aligned
box whose edges are coplanar with light edges, yawed by 10^-p. For every D1 crossing of the
built mesh, the update from the brute-force backprojection beside the edge on one side is
judged against the brute-force backprojection on the other side: ok / wrong / failed
(raised). Writes ``benchmarks/results/d1_update_stability.md``.
"""

from __future__ import annotations

import argparse
import collections
import math
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
RESULTS = os.path.join(ROOT, "benchmarks", "results")


def config(k, p, seed=0):
    from core.scene import Light, Mesh, Scene

    light = Light(np.array([[-0.4, -0.4, 3.0], [-0.4, 0.4, 3.0], [0.4, 0.4, 3.0], [0.4, -0.4, 3.0]]))
    n = 4
    xs = np.linspace(-2, 2, n + 1)
    Vf = np.array([(x, y, 0.0) for y in xs for x in xs])
    Ff = [[j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i]
          for j in range(n) for i in range(n)]
    ang = 2 * math.pi * (np.arange(k) + 0.25) / k
    P = np.stack([np.full(k, 0.1), 0.3 * np.cos(ang), 1.5 + 0.3 * np.sin(ang)], axis=1)
    if p is not None:
        rng = np.random.default_rng(seed)
        P[:, 0] += 10.0 ** (-p) * rng.standard_normal(k)
    return Scene(light, [Mesh.from_faces("Floor", Vf, Ff, occluder=False),
                         Mesh.from_faces("Gon", P, [list(range(k))], receiver=False)])


def config_edges(p):
    """§4.2: an axis-aligned box under the square light (its horizontal edges coplanar with
    light edges: edge / light-edge D1 surfaces), yawed by 10^-p rad (None: exact)."""
    from core.scene import Light, Mesh, Scene

    light = Light(np.array([[-0.4, -0.4, 3.0], [-0.4, 0.4, 3.0], [0.4, 0.4, 3.0], [0.4, -0.4, 3.0]]))
    n = 4
    xs = np.linspace(-2, 2, n + 1)
    Vf = np.array([(x, y, 0.0) for y in xs for x in xs])
    Ff = [[j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i]
          for j in range(n) for i in range(n)]
    c, h = np.array([0.15, 0.05, 1.2]), np.array([0.3, 0.2, 0.1])
    Vb = np.array([[c[0] + sx * h[0], c[1] + sy * h[1], c[2] + sz * h[2]]
                   for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)])
    Fb = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    if p is not None:
        t = 10.0 ** (-p)
        R = np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
        Vb = (Vb - c) @ R.T + c
    return Scene(light, [Mesh.from_faces("Floor", Vf, Ff, occluder=False),
                         Mesh.from_faces("Box", Vb, Fb, receiver=False)])


def judge(scene, method):
    import core.propagate as P
    from core.backprojection3d import FeatureTable, canonical
    from core.pipeline import build_mesh
    from core.visibility import Evaluator

    mr = build_mesh(scene)
    ev = Evaluator(scene)
    table = FeatureTable(scene, ev.tol)
    geo = P._Geo(scene, table)
    cnt = collections.Counter()
    for mid, sub in mr.subdivisions.items():
        g = P._Graph(scene, mid, sub, mr.curves.for_mesh(mid), 1e-6 * scene.scale)
        for a, lst in g.adj.items():
            for b, fa, fb, key in lst:
                cs = g.curves_on(key, [fa, fb])
                if len(cs) != 1 or cs[0].kind.name != "D1" or g.origin[fa] != g.origin[fb]:
                    continue
                n = g.fn[g.origin[fa]]
                # probes beside the edge, outside the evaluator's plane tolerance (1e-6 R):
                # the update rule is judged, not the mesh's cells
                p0, q0 = g.pos[key[0]], g.pos[key[1]]
                xs = 0.5 * (p0 + q0)
                side = np.cross(n, q0 - p0)
                side /= np.linalg.norm(side)
                if (g.centroid[fb] - xs) @ side < 0:
                    side = -side
                ta = P._brute(ev, xs - 1e-5 * scene.scale * side, n)
                tb = P._brute(ev, xs + 1e-5 * scene.scale * side, n)
                try:
                    res, _ = P._update(scene, g, table, geo, ta, a, b, fa, fb, key, method, 1e-9 * scene.scale)
                    cnt["ok" if canonical(res) == tb else "wrong"] += 1
                except (P.UpdateError, ZeroDivisionError, FloatingPointError):
                    cnt["failed"] += 1
    return cnt


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--k", type=int, nargs="*", default=list(range(3, 13)))
    ap.add_argument("--p", type=int, nargs="*", default=list(range(3, 16)))
    a = ap.parse_args(argv)
    lines = ["# D1 update stability: chains (§4.1) vs symbolic (§4.3/4.4), and §4.2", "",
             "Per configuration: every crossing of a D1 curve (output edge on one D1 curve only) updated from the "
             "brute-force backprojection just on one side (1e-5 of the scene size from the edge, outside the "
             "evaluator's plane tolerance) and judged against brute force just on the other side: ok / wrong / "
             "failed (raised). 'exact' = no perturbation. Faces: a convex k-gon in a vertical plane cutting the "
             "light, vertices perturbed out of the plane by 10^-p (relative). §4.2: an axis-aligned box whose "
             "edges are coplanar with light edges, yawed by 10^-p rad; the two-edge update is the same in both "
             "modes (the sliver arrangement, core/propagate.update_two_edges).", "",
             "| config | perturbation | D1 crossings | chains ok/wrong/failed | symbolic ok/wrong/failed |",
             "|---|---|---|---|---|"]
    cell = lambda c: f"{c['ok']}/{c['wrong']}/{c['failed']}"  # noqa: E731
    configs = [(f"k={k}", lambda p, k=k: config(k, p)) for k in a.k] + [("4.2 box", config_edges)]
    for label, make in configs:
        for p in [None] + a.p:
            sc = make(p)
            r = {m: judge(sc, m) for m in ("chains", "symbolic")}
            tot = sum(r["chains"].values())
            lines.append(f"| {label} | {'exact' if p is None else f'1e-{p}'} | {tot} | {cell(r['chains'])} | {cell(r['symbolic'])} |")
            print(lines[-1], flush=True)
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "d1_update_stability.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
