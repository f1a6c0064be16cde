# SPDX-License-Identifier: GPL-3.0-or-later
"""Why did propagation fall back? Replay each failed update from brute force (a diagnostic).

    python tools/propagation_replay.py SCENE [--kind VE] [--match chain] [--show 3]

``SCENE``: a peer model (``../shared/peer-scenes/olbrich-discontinuitymesh/SCENE.obj``) or a
sample scene (``s:NAME``). The scene is meshed and propagated with ``verify='full'``; for
every logged failure (``Propagation.log``) across a shared edge whose curves include
``--kind`` and whose message contains ``--match``, the evaluator's backprojections just on
either side of the edge's midpoint (1e-7 of the scene off it) are computed, and the update
rule (``core.propagate._update``) is applied to the one on cell a's side. Each failure is
then one of:

* ``input == brute`` True, rule ``right``: the rule is fine from a correct input; the
  propagated cycles of cell a were replaced later (verify='full' found them wrong), or the
  check at cell b's centroid rejected a correct result (a cell that is not one region);
* ``input == brute`` True, rule ``wrong`` / ``error``: the update rule itself fails there;
* ``input == brute`` False: cell a's cycles differ from brute force beside the edge (an
  earlier wrong update, or cell a is not one region).

Counts of each, and the first ``--show`` rule failures with their topologies."""

from __future__ import annotations

import argparse
import collections
import os
import re
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in (os.path.join(ROOT, "tools"), ROOT):
    if p not in sys.path:
        sys.path.insert(0, p)

import numpy as np  # noqa: E402


def _load(name):
    if name.startswith("s:"):
        import bpy

        import cycles_bake as cb

        bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_scenes", name[2:] + ".blend"))
        return cb.core_scene()
    from peer_scenes import load_obj

    return load_obj(os.path.join(ROOT, "..", "shared", "peer-scenes", "olbrich-discontinuitymesh", name + ".obj"))[0]


def _short(topology):
    return [[(f.kind[0], f.mesh, f.face, f.edge) for f in cyc] for cyc in topology]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("--kind", default=None, help="curve kind on the edge (EV, VE, EEV, EEE, D1, HVE)")
    ap.add_argument("--match", default="", help="substring of the logged failure")
    ap.add_argument("--show", type=int, default=3)
    a = ap.parse_args(argv)
    import bpy  # noqa: F401  (mathutils)

    from core import propagate as P
    from core.backprojection3d import canonical
    from core.pipeline import build_mesh
    from core.visibility import Evaluator

    scene = _load(a.scene)
    mr = build_mesh(scene)
    ev = Evaluator(scene)
    pr = P.propagate(scene, mr, evaluator=ev, verify="full")
    geo = P._Geo(scene, pr.table)
    graphs = {m: P._Graph(scene, m, mr.subdivisions[m], mr.curves.for_mesh(m), 1e-6 * scene.scale)
              for m in mr.subdivisions}
    off = 1e-7 * scene.scale
    counts = collections.Counter()
    shown = 0
    for mid, a_cell, b_cell, kind, info in pr.log:
        if info is None or a.match not in kind:
            continue
        g = graphs[mid]
        fa, fb, key = info
        curves = g.curves_on(key, [fa, fb])
        if a.kind is not None and not any(c.kind.name == a.kind for c in curves):
            continue
        p, q = g.pos[key[0]], g.pos[key[1]]
        nrm = g.fn[int(g.origin[fb])]
        side = np.cross(nrm, q - p)
        side /= np.linalg.norm(side)
        xs = 0.5 * (p + q)
        if (g.centroid[fb] - xs) @ side < 0:
            side = -side
        r = ev.evaluate(np.array([xs - off * side, xs + off * side]), np.array([nrm, nrm]), backprojection=True)
        before, after = r.backprojections[0].topology(), r.backprojections[1].topology()
        same_in = canonical(pr.receivers[mid].cells[a_cell].cycles) == canonical(before)
        try:
            res, _ = P._update(scene, g, pr.table, geo, before, a_cell, b_cell, fa, fb, key, "symbolic",
                               1e-9 * scene.scale)
            out = ("right" if canonical(res) == canonical(after) else "wrong") if isinstance(res, list) else str(res)
        except Exception as e:  # the rule's own error, as propagation met it
            out = "error: " + re.sub(r"\(.*", "(...)", str(e))[:60]
        counts[(same_in, out)] += 1
        if shown < a.show and same_in and out != "right":
            shown += 1
            print(f"mesh {mid} cell {a_cell} -> {b_cell}:", [(c.kind.name, c.generators) for c in curves], out)
            print("  before", _short(before))
            print("  after ", _short(after))
    for (same_in, out), n in counts.most_common():
        print(f"{n:6d}  input == brute {same_in!s:5}  rule {out}")


if __name__ == "__main__":
    main()
