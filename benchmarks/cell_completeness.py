# SPDX-License-Identifier: GPL-3.0-or-later
"""Cell completeness (issue 5's key test) on the peer scenes the test suite leaves out.

    python -m benchmarks.cell_completeness [--faces N] [scene ...]

tests/pipeline/test_cell_completeness.py runs the oracle (tests/pipeline/cellcheck.py:
every output cell has one backprojection topology at five random interior points; mixed
cells must be explained by EEE, the evaluator's plane band, the contact zone or the snap
distance) on every sample scene and 27 of the 29 peer scenes. This runs it on the two
slow ones, ``man`` and ``waffle`` (or any given; several lights are checked one by one),
on a random subset of ``N`` output faces per receiver, and writes
``benchmarks/results/cell_completeness.md``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
for p in (ROOT, os.path.join(ROOT, "tools"), os.path.join(ROOT, "tests", "pipeline")):
    if p not in sys.path:
        sys.path.insert(0, p)

from cellcheck import check_cells  # noqa: E402
from core.pipeline import build_mesh  # noqa: E402
from core.scene import Scene  # noqa: E402
from peer_scenes import DEFAULT_DIR, load_obj_lights  # noqa: E402

RESULTS = os.path.join(HERE, "results")
LEFT_OUT = ["man", "waffle"]  # the test suite runs every other peer scene


def run(name, faces, seed=1):
    base, lights = load_obj_lights(os.path.join(DEFAULT_DIR, name + ".obj"))
    rows = []
    for li, light in enumerate(lights):
        scene = Scene(light, base.meshes)
        t0 = time.perf_counter()
        result = build_mesh(scene)
        t1 = time.perf_counter()
        st = check_cells(scene, result, per_face=5, max_faces=faces, seed=seed, horizon=False)
        t2 = time.perf_counter()
        rows.append({"scene": name, "light": li, "lights": len(lights),
                     "output_faces": sum(s.face_count for s in result.subdivisions.values()),
                     "mesh_s": t1 - t0, "check_s": t2 - t1,
                     **{k: v for k, v in st.items() if k != "unexplained"},
                     "unexplained": len(st["unexplained"]),
                     "first": [(m, f, [round(float(c), 5) for c in x]) for m, f, x, *_ in st["unexplained"][:2]]})
        print(rows[-1], flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--faces", type=int, default=200, help="output faces checked per receiver")
    ap.add_argument("scenes", nargs="*", default=LEFT_OUT)
    a = ap.parse_args(argv)
    rows = []
    t0 = time.perf_counter()
    for name in a.scenes:
        rows += run(name, a.faces)
    keys = ["faces", "points", "mixed", "eee", "band", "contact", "snapping", "evaluator", "unexplained"]
    lines = ["# Cell completeness on the peer scenes left out of the test suite", "",
             f"`python -m benchmarks.cell_completeness --faces {a.faces}` ({time.perf_counter() - t0:.0f} s on 2 shared "
             "CPUs). Per light of each scene: output faces of the mesh, then the oracle's counters over a random "
             f"subset of at most {a.faces} output faces per receiver (tests/pipeline/cellcheck.py; no horizon "
             "allowance).", "",
             "| scene | light | output faces | mesh s | check s | " + " | ".join(keys) + " |",
             "|" + "---|" * (5 + len(keys))]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['light'] + 1}/{r['lights']} | {r['output_faces']} | {r['mesh_s']:.1f} | "
                     f"{r['check_s']:.1f} | " + " | ".join(str(r[k]) for k in keys) + " |")
    bad = [r for r in rows if r["unexplained"]]
    lines += ["", "Unexplained mixed cells: " + ("none." if not bad else
                                                 "; ".join(f"{r['scene']} light {r['light'] + 1}: {r['first']}"
                                                           for r in bad))]
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "cell_completeness.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return rows


if __name__ == "__main__":
    main()
