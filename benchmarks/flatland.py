# SPDX-License-Identifier: GPL-3.0-or-later
"""Flatland sweep benchmark (paper §2.1 reports 2 s for 100 segments on a 166 MHz PC).

``python -m benchmarks.flatland`` runs random scenes of n = 10, 100, 1000, 10000 segments
(one short segment per cell of a sqrt(n) x sqrt(n) grid, so none intersect, random
orientation; the source, of length a quarter of the grid width, hangs above it).
Reports rays, events (distinct lines swept over), swaps, discontinuity points, cells and
wall time of the full mesh (sweep + backprojections) and of the sweep alone, and of the
exact oracle (subsampled: all segments for n <= 10, 5 segments for n = 100, skipped above).
Writes benchmarks/results/flatland.md and flatland.png.
"""
from __future__ import annotations

import math
import os
import random
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from core import flatland  # noqa: E402
from core.flatland.sweep import Sweep  # noqa: E402
from core.flatland.oracle import Oracle  # noqa: E402


def bench_scene(n: int, seed: int = 1) -> flatland.FlatlandScene:
    rng = random.Random(seed)
    g = max(1, math.ceil(math.sqrt(n)))
    cells = rng.sample(range(g * g), n)
    segs = []
    for c in cells:
        i, j = divmod(c, g)
        cx, cy = i + 0.5, j + 0.5
        a = rng.uniform(0, math.pi)
        r = rng.uniform(0.1, 0.45)
        dx, dy = r * math.cos(a), r * math.sin(a)
        segs.append([(cx - dx, cy - dy), (cx + dx, cy + dy)])
    W = float(g)
    src = ((W * 0.375, W * 1.25), (W * 0.625, W * 1.25))
    return flatland.FlatlandScene(source=src, emit="right", polylines=segs)


def run(ns=(10, 100, 1000, 10000), repeat=3):
    rows = []
    for n in ns:
        sc = bench_scene(n)
        best = best_sweep = float("inf")
        for _ in range(repeat if n <= 1000 else 1):
            t0 = time.perf_counter()
            Sweep(sc).run()
            best_sweep = min(best_sweep, time.perf_counter() - t0)
            t0 = time.perf_counter()
            mesh = flatland.compute(sc)
            best = min(best, time.perf_counter() - t0)
        oracle_t, oracle_note = None, "skipped"
        if n <= 100:
            o = Oracle(sc)
            lines = o.candidate_lines()
            segs = list(range(n)) if n <= 10 else list(range(5))
            t0 = time.perf_counter()
            for s in segs:
                o.discontinuities(s, lines)
            oracle_t = time.perf_counter() - t0
            oracle_note = "all segments" if n <= 10 else f"{len(segs)} of {n} segments"
        rows.append(dict(n=n, rays=mesh.rays, events=mesh.events, swaps=mesh.swaps,
                         points=mesh.discontinuity_points, cells=mesh.cells, t_sweep=best_sweep,
                         t_mesh=best, t_oracle=oracle_t, oracle_note=oracle_note))
        print(rows[-1], flush=True)
    return rows


def write(rows):
    lines = ["# Flatland discontinuity mesh benchmark", "",
             "Random scenes (see benchmarks/flatland.py). Times: best of 3 (1 for n = 10000), "
             "CPython, one core.", "",
             "| n segments | rays | events | swaps | disc. points | cells | sweep (s) | mesh (s) | "
             "oracle (s) | oracle coverage |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        o = f"{r['t_oracle']:.3f}" if r["t_oracle"] is not None else "-"
        lines.append(f"| {r['n']} | {r['rays']} | {r['events']} | {r['swaps']} | {r['points']} | "
                     f"{r['cells']} | {r['t_sweep']:.4f} | {r['t_mesh']:.4f} | {o} | "
                     f"{r['oracle_note']} |")
    lines += ["", "Paper (§2.1): 2 s for 100 segments (C, 166 MHz Pentium). Goal: <= 20 ms for "
              "100 segments, growth close to (n + k) log n."]
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    with open(os.path.join(HERE, "results", "flatland.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ns = [r["n"] for r in rows]
    ax.loglog(ns, [r["t_sweep"] for r in rows], "o-", label="sweep (§2.1)")
    ax.loglog(ns, [r["t_mesh"] for r in rows], "s-", label="mesh (sweep + backprojections)")
    on = [(r["n"], r["t_oracle"]) for r in rows if r["t_oracle"] is not None]
    if on:
        ax.loglog(*zip(*on), "^--", label="oracle (subsampled, see table)")
    nk = [(r["n"] + r["events"]) * math.log(max(r["n"], 2)) for r in rows]
    scale = rows[-1]["t_mesh"] / nk[-1]
    ax.loglog(ns, [x * scale for x in nk], ":", color="gray", label="(n + k) log n, scaled")
    ax.set_xlabel("segments n")
    ax.set_ylabel("wall time (s)")
    ax.set_title("Flatland discontinuity mesh")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(HERE, "results", "flatland.png"), dpi=110)


if __name__ == "__main__":
    ns = tuple(int(x) for x in sys.argv[1:]) or (10, 100, 1000, 10000)
    write(run(ns))
