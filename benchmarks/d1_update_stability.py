# SPDX-License-Identifier: GPL-3.0-or-later
"""Stability of the D1 updates (§4): chains (§4.1) vs symbolic (§4.3/4.4).

    python -m benchmarks.d1_update_stability [--k 3 4 ...] [--p 3 6 ...]

Configurations: a convex k-gon occluder face in the vertical plane x = 0.1, which cuts a
square light, above a floor grid; its vertices perturbed out of the plane by relative
10^-p (p = 3..15) and the exact (degenerate-free, planar) one. For every D1 crossing of the
built mesh, the update from the brute-force backprojection of one side is judged against
the brute-force backprojection of the other side: ok / wrong / failed (raised). The
two-coplanar-edge case (§4.2) is not measured: that update is not implemented (see
core/d1_update.py). Writes ``benchmarks/results/d1_update_stability.md``.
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
                ta = P._brute(ev, g.centroid[fa], n)
                tb = P._brute(ev, g.centroid[fb], n)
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
    lines = ["# D1 update stability: chains (§4.1) vs symbolic (§4.3/4.4)", "",
             "Per configuration: D1 crossings judged against brute force, as ok / wrong / failed. "
             "'exact' = no perturbation. §4.2 (two coplanar edges) not measured (not implemented).", "",
             "| k | perturbation | D1 crossings | chains ok/wrong/failed | symbolic ok/wrong/failed |", "|---|---|---|---|---|"]
    for k in a.k:
        for p in [None] + a.p:
            sc = config(k, p)
            r = {m: judge(sc, m) for m in ("chains", "symbolic")}
            tot = sum(r["chains"].values())
            cell = lambda c: f"{c['ok']}/{c['wrong']}/{c['failed']}"  # noqa: E731
            lines.append(f"| {k} | {'exact' if p is None else f'1e-{p}'} | {tot} | {cell(r['chains'])} | {cell(r['symbolic'])} |")
            print(lines[-1], flush=True)
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "d1_update_stability.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
