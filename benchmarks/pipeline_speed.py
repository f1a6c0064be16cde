# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark (issue 6, "Speed"): the pipeline's time per phase, beside the peer's.

    python -m benchmarks.pipeline_speed [--repeat N] [--no-shade] [--json OUT] [--before JSON]
                                        [--core-root DIR] [--wall] [scene ...]
    python -m benchmarks.pipeline_speed --render AFTER.json ... --before BEFORE.json

Scenes: the peer's (D. Olbrich's C++ mesher) ``man``, ``waffle``, ``temple`` and
``eight-cubes`` (``tools/peer_scenes.load_obj``: the largest light of the file) with the
peer's measured times on this machine (meshing and shading), plus the sample scenes
(``sample_scenes/*.blend``, every mesh receiving and occluding) unless scene names are
given (``p:<peer name>`` or ``s:<sample name>``).

Per scene, each phase is timed on its own (best of ``--repeat`` runs):

* finding: ``d1 find`` (``surfaces/d1.find_d1_surfaces``), ``wedge find``
  (``surfaces/wedges.find_wedges``: EV, VE, EEV, D1 absorption);
* casting: ``D1 cast`` (``cast.cast_d1_surfaces``, flatland), ``wedge cast``
  (``cast_wedge.cast_wedges``), ``other`` (D0 contact, light plane, HVE);
  ``EEE`` (``surfaces/eee``, when the tree has it) apart;
* ``splitting``: snapping and splitting inside ``pipeline.build_mesh`` (from its last
  casting progress report to its end);
* ``mesh total``: ``pipeline.build_mesh`` end to end (finding + casting + snapping +
  splitting), timed separately (so it is not the sum of the columns above, which are
  re-run on their own);
* ``mesh w/o EEE``, ``splitting w/o EEE``: the same without the EEE curves (when the
  tree has them), i.e. what the pipeline cost before EEE surfaces were added;
* ``shade``: the exact evaluator at every output corner's shading point
  (``benchmarks.mesh_error.dm_corner_points``, what the add-on shades), unless ``--no-shade``.

``--json OUT`` saves the numbers; ``--before JSON`` adds a "before" column from such a file
(made with ``--core-root`` pointing at an older checkout of the repository, whose ``core``
is then imported instead of this one). Writes ``benchmarks/results/pipeline_speed.md``
unless ``--json`` is given alone.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: CPU seconds = wall seconds alone

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PEER_DIR = os.path.join(ROOT, "..", "shared", "peer-scenes", "olbrich-discontinuitymesh")
PEER_SECONDS = {"man": 8.0, "waffle": 83.5, "temple": 0.67, "eight-cubes": 0.23}
WALL = False
PHASES = ["d1 find", "wedge find", "D1 cast", "wedge cast", "other", "EEE", "splitting", "mesh total",
          "splitting w/o EEE", "mesh w/o EEE", "shade"]


def _setup_path(core_root):
    root = os.path.abspath(core_root or ROOT)
    for p in (os.path.join(ROOT, "tools"), ROOT, root):
        if p in sys.path:
            sys.path.remove(p)
        sys.path.insert(0, p)


def load(name):
    """(scene, faces) for ``p:<peer>`` or ``s:<sample>``."""
    kind, base = name.split(":", 1)
    if kind == "p":
        from peer_scenes import load_obj

        scene = load_obj(os.path.join(PEER_DIR, base + ".obj"))[0]
    else:
        import bpy

        import cycles_bake as cb

        bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_scenes", base + ".blend"))
        scene = cb.core_scene()
    return scene


def _best(fn, repeat):
    """Best of ``repeat`` runs, in CPU seconds of this process (``--wall``: wall seconds).
    CPU time is what a shared machine can measure reliably; numpy here runs one thread."""
    best, out = None, None
    clock = time.perf_counter if WALL else time.process_time
    for _ in range(repeat):
        t0 = clock()
        out = fn()
        dt = clock() - t0
        best = dt if best is None else min(best, dt)
    return best, out


def measure(scene, repeat=1, shade=True) -> dict:
    from core.cast import cast_d1_surfaces
    from core.cast_wedge import cast_wedges
    from core.pipeline import build_mesh, light_plane_curves
    from core.slicing import FaceGrid
    from core.surfaces.contact import find_contact_curves
    from core.surfaces.d1 import coplanarity_tolerance, find_d1_surfaces
    from core.surfaces.wedges import find_wedges

    tol = coplanarity_tolerance(scene)
    r = {"faces": int(sum(m.face_count for m in scene.meshes))}
    r["d1 find"], d1 = _best(lambda: find_d1_surfaces(scene, tol=tol), repeat)
    r["wedge find"], wedges = _best(lambda: find_wedges(scene, d1_surfaces=d1, tol=tol), repeat)
    r["wedges"] = len(wedges)
    r["d1 surfaces"] = len(d1)
    r["D1 cast"], _ = _best(lambda: cast_d1_surfaces(scene, d1, tol=tol), repeat)
    r["wedge cast"], _ = _best(lambda: cast_wedges(scene, wedges, grid=FaceGrid(scene), tol=tol), repeat)

    def other():
        from core.surfaces.horizon import find_horizon_curves

        find_contact_curves(scene, tol=tol)
        light_plane_curves(scene, FaceGrid(scene), tol)
        find_horizon_curves(scene, tol)

    r["other"], _ = _best(other, repeat)
    try:
        from core.surfaces.eee import find_eee_curves
    except ImportError:
        r["EEE"] = None
    else:
        r["EEE"], _ = _best(lambda: find_eee_curves(scene, tol), repeat)
    marks = {}
    clock = time.perf_counter if WALL else time.process_time

    def progress(phase, done, total):
        marks[phase] = clock()

    def run_mesh():
        marks.clear()
        marks["start"] = clock()
        out = build_mesh(scene, progress=progress)
        marks["end"] = clock()
        return out

    r["mesh total"], mr = _best(run_mesh, repeat)
    # the pipeline's own phases in the same clock (last progress report of each phase)
    r["splitting"] = marks["end"] - marks.get("casting", marks.get("finding", marks["start"]))
    r["pipeline seconds"] = {k: float(v) for k, v in mr.seconds.items()}
    from core import pipeline

    r["mesh w/o EEE"] = r["splitting w/o EEE"] = None
    if "EEE" in pipeline.ALL_KINDS:
        kinds = tuple(k for k in pipeline.ALL_KINDS if k != "EEE")
        r["mesh w/o EEE"], _ = _best(lambda: build_mesh(scene, kinds=kinds, progress=progress), repeat)
        r["splitting w/o EEE"] = clock() - marks.get("casting", marks.get("finding", 0.0))
    r["shade"] = None
    if shade:
        import numpy as np

        from benchmarks.mesh_error import dm_corner_points
        from core.visibility import evaluate

        def run_shade():
            n = 0
            for _pos, pts, nrm in dm_corner_points(scene, mr).values():
                if len(pts):
                    evaluate(scene, np.asarray(pts), np.asarray(nrm))
                    n += len(pts)
            return n

        r["shade"], r["corners"] = _best(run_shade, 1)
    return r


def _f(x):
    return "" if x is None else (f"{x:.3f}" if x < 10 else f"{x:.1f}")


def table(results, before=None) -> list:
    before = before or {}
    head = "| scene | faces | wedges | " + " | ".join(
        f"{p} (before → after)" if before else p for p in PHASES) + " | mesh + shade | peer (mesh + shade) |"
    lines = [head, "|" + "---|" * (len(PHASES) + 5)]
    for name, r in results.items():
        b = before.get(name, {})
        cells = []
        for p in PHASES:
            cells.append(f"{_f(b.get(p))} → {_f(r.get(p))}" if before else _f(r.get(p)))
        total = r["mesh total"] + (r.get("shade") or 0.0)
        peer = PEER_SECONDS.get(name.split(":", 1)[1]) if name.startswith("p:") else None
        lines.append(f"| {name} | {r['faces']} | {r['wedges']} | " + " | ".join(cells)
                     + f" | {_f(total)} | {_f(peer)} |")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenes", nargs="*")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--no-shade", action="store_true")
    ap.add_argument("--json")
    ap.add_argument("--before")
    ap.add_argument("--core-root")
    ap.add_argument("--wall", action="store_true", help="wall-clock seconds instead of CPU seconds")
    ap.add_argument("--render", nargs="+", metavar="JSON",
                    help="no measuring: merge these --json files (in order) and write the table")
    a = ap.parse_args(argv)
    global WALL
    WALL = a.wall
    _setup_path(a.core_root)
    names = a.scenes or ([f"p:{n}" for n in PEER_SECONDS]
                         + [f"s:{os.path.basename(p)[:-6]}" for p in
                            sorted(glob.glob(os.path.join(ROOT, "sample_scenes", "*.blend")))])
    results = {}
    if a.render:
        for path in a.render:
            with open(path) as fh:
                for name, r in json.load(fh).items():  # later files fill in / override fields
                    results.setdefault(name, {}).update({k: v for k, v in r.items() if v is not None})
    for name in ([] if a.render else names):
        scene = load(name)
        results[name] = measure(scene, a.repeat, shade=not a.no_shade)
        r = results[name]
        print(name, " ".join(f"{p}={_f(r.get(p))}" for p in PHASES), flush=True)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(results, fh, indent=1)
    before = None
    if a.before:
        with open(a.before) as fh:
            before = json.load(fh)
    lines = table(results, before)
    print("\n".join(lines))
    if not a.json or a.before:
        out = os.path.join(ROOT, "benchmarks", "results", "pipeline_speed.md")
        with open(out, "w") as fh:
            fh.write("# Pipeline speed (issue 6)\n\n")
            fh.write(f"`python -m benchmarks.pipeline_speed {' '.join(argv or sys.argv[1:])}`\n\n")
            fh.write(f"{'Wall' if WALL else 'CPU'} seconds per phase (module docstring of "
                     "`benchmarks/pipeline_speed.py`); the peer's times are its meshing and shading "
                     "measured on this machine.\n\n")
            fh.write("\n".join(lines) + "\n")
        print("wrote", out)


if __name__ == "__main__":
    main()
