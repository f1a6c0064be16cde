# SPDX-License-Identifier: GPL-3.0-or-later
"""Flatland sweep benchmark (paper §2.1 reports 2 s for 100 segments on a 166 MHz PC).

``python -m benchmarks.flatland [n ...] [--old OLD_SWEEP.py] [--before REV]`` runs two random scene families
of n = 10, 100, 1000, 10000 segments:

* ``terrain``: one polyline of n segments (a random walk in height, like a mesh sliced by
  a plane) under a source a fifth of its width long; k (events) grows about linearly.
* ``scatter``: one short segment of random orientation per cell of a sqrt(n) x sqrt(n)
  grid (none intersect), source a quarter of the width; nearly every pair of endpoints
  defines a line through the source, so k ~ n^2 / 6 (n = 10000 would be ~1.7e7 events:
  skipped).
Reports rays, events (distinct lines swept over), swaps, discontinuity points, cells and
wall time of the full mesh (sweep + backprojections) and of the sweep alone (with its
cost per event and its event-queue mode), and of the exact oracle (subsampled: all
segments for n <= 10, 5 segments for n = 100, skipped above), and the full mesh with
``seeding="direct"``. With ``--old``, an earlier sweep module is timed interleaved with the
current one and its results compared; with ``--before REV``, the full ``compute`` of git
revision REV (its core/flatland materialised as a separate package) likewise.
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


def terrain_scene(n: int, seed: int = 1) -> flatland.FlatlandScene:
    rng = random.Random(seed)
    W = float(n)
    pts = [(0.0, 0.0)]
    for i in range(1, n + 1):
        y = max(-0.05 * W, min(0.05 * W, pts[-1][1] + rng.uniform(-1.5, 1.5)))
        pts.append((i * W / n, y))
    return flatland.FlatlandScene(source=((0.4 * W, 0.3 * W), (0.6 * W, 0.3 * W)),
                                  emit="right", polylines=[pts])


GOAL_S = 0.020      # issue 3: full compute of 100 segments

# where the scatter n = 100 time goes (process time, best of 30 per phase, measured with
# temporary timers; written into the results by hand, rerun when the code changes)
PROFILE_NOTE = ("A process-time split of the default run (best of 30 per phase, temporary "
                "timers, after the constant-factor pass of issue 3's last milliseconds; the "
                "machine shared with other jobs) gives: the sweep ~6.4 ms (1735 swaps ~4.6 "
                "ms; the initial / final radial orders and the batch event queue the rest), "
                "grouping the deposits into points (exact t) and the seeder's arrays ~1.3 ms, "
                "the Propagator's per-scene tables (line rows, record index, endpoint "
                "partners) and the lines around each u ~1.7 ms, the walks u->w ~2.2 ms (4 "
                "batched numpy calls for the 58 links), the updates along the walks ~1.5 ms, "
                "the turns around u ~0.85 ms, the direct seeds of the segments no link "
                "reaches (8 visibility computations, 25 dark segments) ~1.2 ms, cell-to-cell "
                "fills ~1.0 ms, candidate links ~0.5 ms, the output cells ~0.7 ms: constant "
                "factors of Python code, none dominant.")
BEFORE_REV = None   # set by --before


def load_old_sweep(path):
    """An earlier core/flatland/sweep.py (e.g. ``git show e507315:core/flatland/sweep.py``)
    as a module next to the current one, for an interleaved before/after timing."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("core.flatland._sweep_before", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def load_before(rev):
    """``core/flatland`` (with ``core/predicates.py``) of git revision ``rev`` as a separate
    package ``core_before_<rev>`` (materialised in a temp dir), for an interleaved
    before/after timing of the full ``compute``."""
    import importlib
    import subprocess
    import tempfile
    root = os.path.dirname(HERE)
    name = "core_before_" + "".join(c for c in rev if c.isalnum())
    tmp = tempfile.mkdtemp(prefix="flatland_before_")
    pkg = os.path.join(tmp, name)
    os.makedirs(os.path.join(pkg, "flatland"))
    open(os.path.join(pkg, "__init__.py"), "w").close()
    files = subprocess.run(["git", "-C", root, "ls-tree", "--name-only", rev, "core/flatland/"],
                           capture_output=True, text=True, check=True).stdout.split()
    for f in files + ["core/predicates.py"]:
        src = subprocess.run(["git", "-C", root, "show", f"{rev}:{f}"], capture_output=True,
                             text=True, check=True).stdout
        with open(os.path.join(pkg, f[len("core/"):]), "w") as fh:
            fh.write(src)
    sys.path.insert(0, tmp)
    return importlib.import_module(name + ".flatland")


def _same_mesh(a, b):
    """Identical meshes: points (exact t, pairs), cells (bounds, tokens, pieces), flags."""
    key = lambda m: [([(p.t_exact, p.pairs) for p in s.points],
                      [(c.t0, c.t1, c.tokens, [(q.s0, q.s1, q.d0, q.d1) for q in c.pieces])
                       for c in s.cells], s.fully_visible) for s in m.segments]
    return key(a) == key(b)


def _same(r_old, r_new):
    key = lambda d: (d.seg, d.t, d.tag, d.line, d.tokens_p1, d.tokens_p2, d.a_side, d.s_star)
    return (r_old.events == r_new.events and r_old.swaps == r_new.swaps
            and r_old.fully_visible == r_new.fully_visible
            and [key(d) for d in r_old.deposits] == [key(d) for d in r_new.deposits])


def run(ns=(10, 100, 1000, 10000), repeat=5, old=None, before=None):
    rows = []
    for family, n in [("terrain", n) for n in ns] + [("scatter", n) for n in ns if n <= 1000]:
        sc = terrain_scene(n) if family == "terrain" else bench_scene(n)
        best = best_sweep = best_old = best_before = best_direct = float("inf")
        cpu = {"sweep": float("inf"), "mesh": float("inf"), "before": float("inf")}
        same = None
        same_mesh = None
        reps = repeat if n * (10 if family == "scatter" else 1) <= 1000 else 2
        if n <= 100:
            reps *= 20      # small scenes: more runs, the minimum is less disturbed by load
        for _ in range(reps):
            t0, c0 = time.perf_counter(), time.process_time()
            sw = Sweep(sc)
            res = sw.run()
            best_sweep = min(best_sweep, time.perf_counter() - t0)
            cpu["sweep"] = min(cpu["sweep"], time.process_time() - c0)
            if old is not None:
                t0 = time.perf_counter()
                res_old = old.Sweep(sc).run()
                best_old = min(best_old, time.perf_counter() - t0)
                same = _same(res_old, res) if same is None else same and _same(res_old, res)
            t0, c0 = time.perf_counter(), time.process_time()
            mesh = flatland.compute(sc)
            best = min(best, time.perf_counter() - t0)
            cpu["mesh"] = min(cpu["mesh"], time.process_time() - c0)
            t0 = time.perf_counter()
            flatland.compute(sc, seeding="direct")
            best_direct = min(best_direct, time.perf_counter() - t0)
            if before is not None:
                t0, c0 = time.perf_counter(), time.process_time()
                mesh_b = before.compute(sc)
                best_before = min(best_before, time.perf_counter() - t0)
                cpu["before"] = min(cpu["before"], time.process_time() - c0)
                if same_mesh is None:
                    same_mesh = _same_mesh(mesh_b, mesh)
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
        rows.append(dict(family=family, n=n, rays=mesh.rays, events=mesh.events, swaps=mesh.swaps,
                         points=mesh.discontinuity_points, cells=mesh.cells, t_sweep=best_sweep,
                         t_mesh=best, t_oracle=oracle_t, oracle_note=oracle_note, mode=sw.mode,
                         t_old=best_old if old is not None else None, same=same,
                         t_before=best_before if before is not None else None,
                         same_mesh=same_mesh, t_direct=best_direct, cpu=cpu,
                         seeds=(mesh.fully_visible_seeds, mesh.propagated_seeds,
                                mesh.direct_seeds)))
        print(rows[-1], flush=True)
    return rows


def write(rows):
    lines = ["# Flatland discontinuity mesh benchmark", "",
             "Random scenes (see benchmarks/flatland.py). Times: best of 100 for n <= 100, of 5 for "
             "terrain n = 1000, of 2 for terrain n = 10000 and scatter n = 1000 (wall clock, "
             "CPython, one core of a shared 2-core machine with other jobs running: single runs "
             "can be inflated up to 2x by the load; the interleaved before/after columns share "
             "it; *CPU* columns: process time, best of the same runs). *sweep* = §2.1 alone (core/flatland/sweep.py), *mesh* = the "
             "full `flatland.compute` (sweep + §2.2 backprojections), each timed separately. "
             "µs/event = sweep time / events k (it includes the O(n) steps 1, 2, 4, so it is "
             "inflated where k is small). *queue*: the sweep's event-queue form "
             "(batch = precomputed inversion list, kinetic = heap; see the sweep's docstring).", "",
             "*mesh (direct)*: the same with `seeding=\"direct\"` (every seed by the direct "
             "visibility computation; the default propagates, §2.2). *seeds*: fully visible / "
             "propagated / direct seeds of the default run.", "",
             "| scenes | n segments | rays | events k | swaps | disc. points | cells | sweep (s) | "
             "µs/event | queue | mesh (s) | mesh (direct) (s) | seeds | oracle (s) | "
             "oracle coverage |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---|---:|---|"]
    for r in rows:
        o = f"{r['t_oracle']:.3f}" if r["t_oracle"] is not None else "-"
        upe = f"{r['t_sweep'] * 1e6 / r['events']:.1f}" if r["events"] else "-"
        sd = "/".join(str(x) for x in r["seeds"])
        lines.append(f"| {r['family']} | {r['n']} | {r['rays']} | {r['events']} | {r['swaps']} | {r['points']} | "
                     f"{r['cells']} | {r['t_sweep']:.4f} | {upe} | {r['mode']} | {r['t_mesh']:.4f} | "
                     f"{r['t_direct']:.4f} | {sd} | {o} | {r['oracle_note']} |")
    lines += ["", "scatter, n = 10000: skipped: k would be about 1.7e7 events (about 1.5 min of "
              "sweep at the per-event cost above, more for the backprojections), and its ~1e8 "
              "candidate pairs exceed the batch queue's limit, so the slower kinetic heap would run."]
    if any(r["t_old"] is not None for r in rows):
        lines += ["", "Before / after the batch event queue and the inlined swaps (the sweep of commit "
                  "e507315, timed interleaved with the current one in this run; `same` = identical "
                  "deposits, fully-visible flags, events and swaps):", "",
                  "| scenes | n | sweep before (s) | µs/event before | sweep now (s) | µs/event now | "
                  "speed-up | same |", "|---|---:|---:|---:|---:|---:|---:|---|"]
        for r in rows:
            if r["t_old"] is None or not r["events"]:
                continue
            lines.append(f"| {r['family']} | {r['n']} | {r['t_old']:.4f} | "
                         f"{r['t_old'] * 1e6 / r['events']:.1f} | {r['t_sweep']:.4f} | "
                         f"{r['t_sweep'] * 1e6 / r['events']:.1f} | x{r['t_old'] / r['t_sweep']:.1f} | "
                         f"{'yes' if r['same'] else 'NO'} |")
    if any(r.get("t_before") is not None for r in rows):
        lines += ["", f"Mesh before / after (the full `compute` of commit {BEFORE_REV}, timed "
                  "interleaved with the current one in this run; "
                  "`same` = identical points, cells, tokens, pieces and fully-visible flags):", "",
                  "| scenes | n | events k | mesh before (s) | mesh now (s) | speed-up | "
                  "CPU before (s) | CPU now (s) | CPU sweep now (s) | "
                  "mesh now / ((n + k) log2 n) (µs) | same |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
        for r in rows:
            if r.get("t_before") is None:
                continue
            nk = (r["n"] + r["events"]) * math.log2(max(r["n"], 2))
            lines.append(f"| {r['family']} | {r['n']} | {r['events']} | {r['t_before']:.4f} | "
                         f"{r['t_mesh']:.4f} | x{r['t_before'] / r['t_mesh']:.1f} | "
                         f"{r['cpu']['before']:.4f} | {r['cpu']['mesh']:.4f} | "
                         f"{r['cpu']['sweep']:.4f} | "
                         f"{r['t_mesh'] * 1e6 / nk:.2f} | {'yes' if r['same_mesh'] else 'NO'} |")
    goal = []
    for fam in ("terrain", "scatter"):
        r = next((r for r in rows if r["family"] == fam and r["n"] == 100), None)
        if r:
            c = r.get("cpu") or {}
            # judged on process time (best of the runs): wall time includes the other
            # jobs' share of this shared machine
            met = "met" if min(r["t_mesh"], c.get("mesh", float("inf"))) <= GOAL_S else "NOT met"
            cp = (f"; process time {c['mesh'] * 1000:.1f} ms, sweep {c['sweep'] * 1000:.1f} ms"
                  if c.get("mesh", float("inf")) < float("inf") else "")
            goal.append(f"{fam}: {met} (full compute {r['t_mesh'] * 1000:.1f} ms: sweep "
                        f"{r['t_sweep'] * 1000:.1f} ms, §2.2 backprojections the other "
                        f"{(r['t_mesh'] - r['t_sweep']) * 1000:.1f} ms{cp})")
    lines += ["", "Paper (§2.1): 2 s for 100 segments (C, 166 MHz Pentium). Goal (issue 3): <= 20 ms "
              "for the full compute of 100 segments, growth close to (n + k) log n."]
    if goal:
        lines += ["", "Goal for n = 100: " + "; ".join(goal) + "."]
        r = next((r for r in rows if r["family"] == "scatter" and r["n"] == 100), None)
        if r:
            lines += ["", f"Where the scatter n = 100 time goes: the sweep {r['t_sweep'] * 1000:.1f} "
                      f"ms; with every seed computed directly the full compute takes "
                      f"{r['t_direct'] * 1000:.1f} ms, so the propagation of "
                      f"{r['seeds'][1]} seeds (Figure 7 links, the default) costs "
                      f"{(r['t_mesh'] - r['t_direct']) * 1000:.1f} ms more than seeding them "
                      "directly. " + PROFILE_NOTE]
    sc_rows = [r for r in rows if r["family"] == "scatter" and r["events"] >= 1000]
    if len(sc_rows) >= 2:
        lines += ["", "Growth: on scatter the sweep's cost per event stays about constant ("
                  + ", ".join(f"{r['t_sweep'] * 1e6 / r['events']:.1f} µs at k = {r['events']}"
                              for r in sc_rows)
                  + "), consistent with (n + k) log n: the batch queue is an O(k log k) numpy "
                  "sort, each swap a binary search in one region's stack plus in-place list "
                  "edits (a few entries in these scenes; linear in the stack size at worst)."]
    if any(r.get("t_before") is not None for r in rows):
        lines += ["", "Growth of the full mesh: the last column of the before/after table "
                  "(µs per (n + k) log2 n) stays within a small band from n = 100 to the "
                  "largest scenes. What made the §2.2 phase super-linear before: case vi "
                  "(is the line free from the source up to z?) searched, per line, every "
                  "blocking segment in an x-window (O(n) per line, O(n k) in all); now the "
                  "sweep records each line's first blocking segment X beyond its endpoints "
                  "(`Sweep.line_recs`) and the test is one comparison with X, the walks only "
                  "look at the lines a walk can cross (two endpoints nearer than X), and "
                  "segments sharing an endpoint are linked by a turn around it (vertex links) "
                  "instead of being seeded directly. Still above linear on terrain n = 10000: "
                  "the direct seeds of the segments no link reaches (their lines cross the "
                  "source, or unreachable components; each a numpy pass over the blocking "
                  "segments near its view triangle) and the walks' candidate lines: each "
                  "link's rows are now found by binary search (rows sorted by least x / "
                  "least y) instead of a pass over every endpoint and row, but the slice "
                  "still holds the rows whose box lies in the link's box (source, u, w), "
                  "a constant fraction of them on terrain (the box spans the source's "
                  "width), so that stage stays linear per link in the worst case."]
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    with open(os.path.join(HERE, "results", "flatland.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(9.5, 4.8))
    for fam, col in (("terrain", "C0"), ("scatter", "C1")):
        rs = [r for r in rows if r["family"] == fam]
        if not rs:
            continue
        ns = [r["n"] for r in rs]
        ax.loglog(ns, [r["t_sweep"] for r in rs], "o-", color=col, label=f"{fam}: sweep (§2.1)")
        ob = [(r["n"], r["t_old"]) for r in rs if r.get("t_old") is not None]
        if ob:
            ax.loglog(*zip(*ob), "x-", color=col, alpha=0.4, label=f"{fam}: sweep before (e507315)")
        ax.loglog(ns, [r["t_mesh"] for r in rs], "s--", color=col,
                  label=f"{fam}: mesh (sweep + backprojections)")
        bb = [(r["n"], r["t_before"]) for r in rs if r.get("t_before") is not None]
        if bb:
            ax.loglog(*zip(*bb), "s:", color=col, alpha=0.4,
                      label=f"{fam}: mesh before ({BEFORE_REV})")
        on = [(r["n"], r["t_oracle"]) for r in rs if r["t_oracle"] is not None]
        if on:
            ax.loglog(*zip(*on), "^:", color=col, label=f"{fam}: oracle (subsampled)")
        nk = [(r["n"] + r["events"]) * math.log(max(r["n"], 2)) for r in rs]
        scale = rs[-1]["t_sweep"] / nk[-1]
        ax.loglog(ns, [x * scale for x in nk], ":", color="gray", alpha=0.7,
                  label=f"{fam}: (n + k) log n, scaled to sweep")
    ax.set_xlabel("segments n")
    ax.set_ylabel("wall time (s)")
    ax.set_title("Flatland discontinuity mesh")
    ax.legend(fontsize=7.5, loc="center left", bbox_to_anchor=(1.02, 0.5))
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(HERE, "results", "flatland.png"), dpi=110)


if __name__ == "__main__":
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", nargs="*", type=int, help="scene sizes (default 10 100 1000 10000)")
    ap.add_argument("--old", help="an earlier sweep.py to time interleaved (before/after table), "
                    "e.g. from `git show e507315:core/flatland/sweep.py > /tmp/sweep_e507315.py`")
    ap.add_argument("--before", help="a git revision whose full compute is timed interleaved "
                    "(mesh before/after table), e.g. b36c0ef")
    args = ap.parse_args()
    BEFORE_REV = args.before
    write(run(tuple(args.n) or (10, 100, 1000, 10000),
              old=load_old_sweep(args.old) if args.old else None,
              before=load_before(args.before) if args.before else None))
