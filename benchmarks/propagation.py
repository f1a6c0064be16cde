# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: backprojections by propagation (core/propagate.py) on sample and peer scenes.

    python -m benchmarks.propagation [--budget SECONDS] [--method symbolic|chains] [--out FILE] [names...]

Per scene and receiver: cells, seeds, re-seeds, fallbacks (cheap check and, separately,
after the batched brute-force verification), cells whose propagated backprojection
differs from the evaluator's, worst relative corner difference, and the speed ratio of
brute-force per-corner shading to propagation + shading. Writes
``benchmarks/results/propagation.md``.
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "tools"))

PEER_DIR = os.path.join(ROOT, "..", "shared", "peer-scenes", "olbrich-discontinuitymesh")
SAMPLE_DIR = os.path.join(ROOT, "sample_scenes")
RESULTS = os.path.join(ROOT, "benchmarks", "results")
PEER_TIMES = {"man": 8.0, "waffle": 83.5, "temple": 0.67, "eight-cubes": 0.23}


def scenes(names):
    import bpy  # noqa: F401

    import cycles_bake as cb
    from peer_scenes import load_obj

    for path in sorted(glob.glob(os.path.join(SAMPLE_DIR, "*.blend"))):
        name = os.path.basename(path)[:-6]
        if names and name not in names:
            continue
        bpy.ops.wm.open_mainfile(filepath=path)
        yield "sample", name, cb.core_scene()
    for path in sorted(glob.glob(os.path.join(PEER_DIR, "*.obj"))):
        name = os.path.basename(path)[:-4]
        if names and name not in names:
            continue
        try:
            scene, _ = load_obj(path)
        except Exception as e:  # noqa: BLE001
            print(f"{name}: cannot load ({e})")
            continue
        yield "peer", name, scene


def classify(scene, mr, prf, ev, method):
    """Cause of every fallback of a 'full' propagation: an update that failed is re-done
    from brute force just beside the shared edge (1e-7 and 1e-5 of the scene size, the
    latter outside the evaluator's plane tolerance for face-plane D1 crossings): if it is
    right there, the update rule is fine and the cell is not one region (an EEE event the
    mesh lacks, or curves off by the snapping tolerance): 'cell not uniform'; otherwise the
    rule itself: 'update <kind>'. 'verify': the cell passed every check but differs from
    brute force at its centroid."""
    from core.backprojection3d import canonical
    from core.d1_update import UpdateError
    from core.propagate import _Geo, _Graph, _update

    geo = _Geo(scene, prf.table)
    graphs = {}
    out = {}
    for mid, a, b, kind, where in prf.log:
        name = kind.split(":")[0]
        if where is None:
            key = "verify (cell differs at its centroid)"
        else:
            if mid not in graphs:
                graphs[mid] = _Graph(scene, mid, mr.subdivisions[mid], mr.curves.for_mesh(mid), 1e-6 * scene.scale)
            g = graphs[mid]
            fa, fb, e = where
            p, q = g.pos[e[0]], g.pos[e[1]]
            n = g.fn[int(g.origin[fb])]
            side = np.cross(n, q - p)
            side /= max(np.linalg.norm(side), 1e-300)
            xs = 0.5 * (p + q)
            if (g.centroid[fb] - xs) @ side < 0:
                side = -side
            good = False
            for off in (1e-7, 1e-5):
                X = np.array([xs - off * scene.scale * side, xs + off * scene.scale * side])
                r = ev.evaluate(X, np.array([n, n]), backprojection=True)
                ta, tb = r.backprojections[0].topology(), r.backprojections[1].topology()
                try:
                    res, _ = _update(scene, g, prf.table, geo, ta, a, b, fa, fb, e, method, 1e-9 * scene.scale)
                except (UpdateError, ZeroDivisionError, FloatingPointError):
                    continue
                if isinstance(res, list) and canonical(res) == tb:
                    good = True
                    break
            key = "cell not uniform" if good else f"update {name}"
        out[key] = out.get(key, 0) + 1
    return out


def _best_of(fn, short=1.0, reps=3):
    """``(seconds, result)`` of ``fn()``: the best of ``reps`` runs when one takes less than
    ``short`` seconds (times of a few milliseconds are mostly noise), else of one."""
    t0 = time.perf_counter()
    out = fn()
    best = time.perf_counter() - t0
    if best < short:
        for _ in range(reps - 1):
            t0 = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t0)
    return best, out


def run_one(scene, method):
    from core.pipeline import build_mesh
    from core.propagate import _positions, propagate, shade
    from core.visibility import Evaluator, distinct_rows

    t0 = time.perf_counter()
    mr = build_mesh(scene)
    t_mesh = time.perf_counter() - t0
    ev = Evaluator(scene)
    t0 = time.perf_counter()
    pr = propagate(scene, mr, method=method, evaluator=ev, verify="check")
    t_prop = time.perf_counter() - t0
    t_shade, vals = _best_of(lambda: shade(scene, pr, mr.subdivisions))
    # shading from the cycles alone (every corner, no brute-force corners): the speed of
    # Lambert's integral over the polygons implied by the propagated backprojections
    from core.backprojection3d import grouped_form_factors

    inputs = {mid: (_positions(scene.meshes[mid], sub)[sub.face_indices],
                    scene.meshes[mid].face_normals()[sub.face_origin[sub.corner_face()]])
              for mid, sub in mr.subdivisions.items()}

    def cycles_only():
        for mid, sub in mr.subdivisions.items():
            rp = pr.receivers[mid]
            X = inputs[mid][0]
            cell = np.asarray(sub.face_cell)[sub.corner_face()]
            uc, inv = np.unique(cell, return_inverse=True)
            objs = [rp.cells.get(int(c)) for c in uc]
            Nc = np.array([rp.cell_normal[int(c)] for c in uc]).reshape(-1, 3)[inv]
            _grp, rep = distinct_rows(X, Nc)  # once per distinct (point, normal), as shade and evaluate do
            grouped_form_factors(objs, inv[rep], X[rep], Nc[rep], pr.table, check_eps=1e-9 * scene.scale)

    t_cyc, _ = _best_of(cycles_only)
    prf = propagate(scene, mr, method=method, evaluator=ev, verify="full")
    valsf = shade(scene, prf, mr.subdivisions)
    causes = classify(scene, mr, prf, ev, method)
    t_brute, brute = _best_of(lambda: {mid: ev.evaluate(*inputs[mid]).bake_value for mid in mr.subdivisions})
    rows = []
    for mid, sub in mr.subdivisions.items():
        E = brute[mid]
        scale = max(float(E.max()), 1e-300) if len(E) else 1.0
        d = float(np.max(np.abs(E - valsf[mid]))) / scale if len(E) else 0.0
        d0 = float(np.max(np.abs(E - vals[mid]))) / scale if len(E) else 0.0
        s = pr.receivers[mid].stats
        sf = prf.receivers[mid].stats
        rows.append((mid, scene.meshes[mid].name, s["cells"], s["seeds"], s["reseeds"], s["fallbacks"],
                     sf["fallbacks"], d0, d, len(E), s.get("corner_fallbacks", 0)))
    return t_mesh, t_prop, t_shade, t_cyc, t_brute, rows, causes


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=float, default=120.0, help="skip scenes once this many seconds are spent")
    ap.add_argument("--method", default="symbolic")
    ap.add_argument("--out", default=os.path.join(RESULTS, "propagation.md"))
    ap.add_argument("names", nargs="*", help="scene names (default: every sample and peer scene)")
    a = ap.parse_args(argv)
    from core.scene import Scene

    lines = ["# Propagated backprojections vs brute force", "",
             f"`python -m benchmarks.propagation --method {a.method}` (2 CPUs shared with other jobs: times are "
             "noisy). Fallbacks: 'check' = updates rejected by the cheap consistency check (the cell is then "
             "seeded by brute force); 'full' = also cells differing from the evaluator in a batched verification "
             "(cells the mesh does not quite separate: beside EEE polylines, within their chordal band, or a missed "
             "event). Re-seeds are brute-force "
             "seeds by design (contact curves, folds of the receiver, D1 planes with several generators). "
             "Corner diff: max |ours - evaluator| / max value over the receiver's corners. Speed: per-corner "
             "brute force (`Evaluator.evaluate` at every output corner: one evaluation per distinct point and normal, "
             "best of 3 runs when one takes under a second, like shade and the cycles; "
             "i.e. per vertex and face, since session 6) over shading alone (`shade`, the same merging) and over "
             "propagation (verify='check') + shading; 'ratio cycles' = over shading every distinct corner point from "
             "the cycles alone (Lambert's integral over the implied polygons, no brute-force corner); corner fb = corners "
             "`shade` evaluates by brute force (on contact / face-plane D1 curves, where the evaluator's own-face "
             "rule differs from the cell's limit, and on every D1 curve; in fallback or suspect cells; where the "
             "cycles fail the per-corner check, incl. an edge running past its segment's end).", "",
             "| origin | scene | faces | mesh s | receiver | cells | seeds | reseeds | fallbacks check | fallbacks full "
             "| corner diff check | corner diff full | corners | corner fb | brute s | prop s | shade s | ratio cycles "
             "| ratio shade | ratio prop+shade | peer s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    spent = 0.0
    notes = []
    for origin, name, scene in scenes(a.names):
        if spent > a.budget:
            lines.append(f"| {origin} | {name} | — | skipped (budget) |||||||||||||||||||")
            continue
        if not isinstance(scene, Scene):
            continue
        t0 = time.perf_counter()
        try:
            t_mesh, t_prop, t_shade, t_cyc, t_brute, rows, causes = run_one(scene, a.method)
        except Exception as e:  # noqa: BLE001
            lines.append(f"| {origin} | {name} | — | failed: {type(e).__name__}: {e} ||||||||||||||||||")
            print(name, "failed", e)
            continue
        spent += time.perf_counter() - t0
        faces = sum(m.face_count for m in scene.meshes)
        for j, (mid, mname, cells, seeds, reseeds, fb, fbf, d0, d, nc, cfb) in enumerate(rows):
            lead = (f"| {origin} | {name} | {faces} | {t_mesh:.2f} |" if j == 0 else "| | | | |")
            tail = (f" {t_brute:.3f} | {t_prop:.3f} | {t_shade:.3f} | {t_brute / t_cyc:.1f} | {t_brute / t_shade:.1f} | "
                    f"{t_brute / (t_prop + t_shade):.2f} | {PEER_TIMES.get(name, '—')} |" if j == 0 else " | | | | | | |")
            lines.append(f"{lead} {mname} | {cells} | {seeds} | {reseeds} | {fb} | {fbf} | {d0:.1e} | {d:.1e} | {nc} "
                         f"| {cfb} |" + tail)
        if causes:
            notes.append(f"- {name}: " + ", ".join(f"{k} x{v}" for k, v in sorted(causes.items(), key=lambda kv: -kv[1])))
        print(name, "done", f"{time.perf_counter() - t0:.1f}s", flush=True)
    if notes:
        lines += ["", "Fallback causes ('full' run; 'verify' = the cell differs from brute force although every "
                  "update into it passed the check; 'error' = the update could not be applied):", ""] + notes
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
