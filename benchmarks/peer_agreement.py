# SPDX-License-Identifier: GPL-3.0-or-later
"""Agreement with an independent mesher (D. Olbrich's C++ program, 2008) on its 29 scenes.

    python -m benchmarks.peer_agreement [names...]

For each scene: the fraction of the length of the peer's ``.lines`` segments (EV/VE only)
lying within 1e-4 x the scene diameter of our curves (all kinds, every light of the file:
a cube light has six convex faces, each cast as a light of its own). Every uncovered piece
is judged by the exact evaluator, which knows nothing of either mesher: at the piece's
middle we probe across it (2e-4 x diameter to each side, in the receiving face) and
compare backprojection topologies:

* ``no discontinuity``: the same on both sides: the peer's segment is spurious;
* ``EEE``: the change is explained by a line meeting three edges (quadric surfaces, which
  neither program casts);
* ``horizon``: the change involves the receiver's own horizon (clipped-light vertices);
* ``displaced``: the probe crosses one of our curves and the topology changes only there
  (:func:`changes_only_at_our_curves`): the peer's segment runs beside a discontinuity we
  have, farther than the coverage distance (the temple's column footprints);
* ``tolerance``: the change lies within ten coplanarity tolerances of an occluder edge:
  the generator lies within tolerance of the receiver there (the base of 'wall' lifts off the
  floor by less than 1e-4 near its corner), where our policy treats it as touching and
  casting stays a tolerance clear of it; or the receiving face lies within ten tolerances of
  the wedge plane of the changing features (on 'man' a face whose vertices are all within
  5e-4 of a VE plane: slicing counts a vertex 1.3e-4 off the plane as on it, and the trace
  that would cross the face is lost);
* ``missed``: a real change we did not mesh.

Writes ``benchmarks/results/peer_agreement.md``.
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in (ROOT, os.path.join(ROOT, "tools"), os.path.join(ROOT, "tests", "pipeline")):
    if p not in sys.path:
        sys.path.insert(0, p)

from core.pipeline import find_curves  # noqa: E402
from core.scene import Scene  # noqa: E402
from core.visibility import Evaluator  # noqa: E402

PEER_DIR = os.path.join(ROOT, "..", "shared", "peer-scenes", "olbrich-discontinuitymesh")
RESULTS = os.path.join(ROOT, "benchmarks", "results")
#: The peer fails these of its own tests (shared/README.md).
PEER_FAILS = {"coplanar", "four-boxes", "pile-of-boxes", "temple", "well", "contact-shadow-d0-coincident"}
SLOW = {"man", "waffle"}


def scene_names():
    return sorted(os.path.basename(p)[:-4] for p in glob.glob(os.path.join(PEER_DIR, "*.obj")))


def _dist_to_segments(X, segs):
    A, B = segs[:, 0], segs[:, 1]
    d = B - A
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    r = X[:, None, :] - A[None]
    t = np.clip(np.einsum("pqj,qj->pq", r, d) / dd, 0.0, 1.0)
    return np.linalg.norm(r - t[..., None] * d[None], axis=2).min(axis=1)


def _face_at(scene, x, tol):
    """(mesh, face, unit normal) of a receiving face containing x (within tol), or None."""
    best = None
    for mid, mesh in scene.receivers():
        nrm = mesh.face_normals()
        for f in range(mesh.face_count):
            pts = mesh.face_points(f)
            n = nrm[f]
            dist = abs((x - pts[0]) @ n)
            if dist > tol:
                continue
            inside = True
            for i in range(len(pts)):
                a, b = pts[i], pts[(i + 1) % len(pts)]
                if np.cross(b - a, x - a) @ n < -tol * np.linalg.norm(b - a):
                    inside = False
                    break
            if inside and (best is None or dist < best[3]):
                best = (mid, f, n, dist)
    return best


def _face_in_wedge_plane(scene, face_pts, x, feats, tol) -> bool:
    """Does the receiving face lie within ``10 tol`` of a VE or EV plane through ``x`` made
    of the changing features (a light vertex of two changing light edges and an occluder
    edge, or a light edge and an endpoint of an occluder edge)? Then slicing by that plane
    (vertices within ``tol`` count as on it) is ill-conditioned on this face: its trace can
    sweep across the face for a sub-tolerance tilt."""
    from cellcheck import _edge_of

    lv = scene.light.vertices
    k = len(lv)
    occ = [_edge_of(scene, f) for f in feats if f.kind == "occluder"]
    occ = [e for e in occ if e is not None]
    light_edges = sorted({f.edge for f in feats if f.kind == "light"})
    planes = []
    for e in occ:
        for i in range(k):
            planes.append((lv[i], e[0], e[1]))
        for i in light_edges:
            for v in e:
                planes.append((lv[i], lv[(i + 1) % k], v))
    for a, b, c in planes:
        n = np.cross(b - a, c - a)
        ln = np.linalg.norm(n)
        if ln <= 0:
            continue
        n /= ln
        if abs((x - a) @ n) <= tol and np.all(np.abs((face_pts - a) @ n) <= 10 * tol):
            return True
    return False


def judge(scenes, evaluators, x, seg_dir, delta, tol):
    """Classify a peer point not covered by our curves (module docstring)."""
    from cellcheck import contact_explains, eee_explains, horizon_ve_explains, near_occluder_edge

    from core.surfaces.d1 import coplanarity_tolerance

    hit = _face_at(scenes[0], x, tol)
    if hit is None:
        return "off surface"
    _, _, n, _ = hit
    w = np.cross(n, seg_dir)
    w /= np.linalg.norm(w)
    pa, pb = x - delta * w, x + delta * w
    for sc, ev in zip(scenes, evaluators):
        e = ev.evaluate(np.array([pa, pb]), np.array([n, n]), backprojection=True)
        ta, tb = (tuple(c for c in b.topology() if len(c) >= 3) for b in e.backprojections)
        if ta == tb:
            continue
        feats = {f for cyc in ta + tb for f in cyc}
        if any(f.kind == "horizon" for f in feats) and horizon_ve_explains(sc, x, n, feats, 2 * delta):
            return "horizon"
        if eee_explains(sc, x, feats, 2 * delta):
            return "EEE"
        ct = coplanarity_tolerance(sc)
        if contact_explains(sc, x, feats, ct) or near_occluder_edge(sc, x, 10 * ct) or _face_in_wedge_plane(
                sc, sc.meshes[hit[0]].face_points(hit[1]), x, feats, 10 * ct):
            return "tolerance"
        return "missed"
    return "no discontinuity"


def _topology(ev, p, n):
    e = ev.evaluate(p[None], n[None], backprojection=True)
    return tuple(c for c in e.backprojections[0].topology() if len(c) >= 3)


def changes_only_at_our_curves(scenes, evaluators, ours, x, seg_dir, delta, tol):
    """Is every topology change along the probe ``x +- delta w`` (``w`` across the peer
    segment, in the receiving face) at a curve of ours? (module docstring). Pieces between
    crossings are probed ``delta / 8`` inside their ends (clear of the evaluator's plane
    tolerance band next to a face-plane curve); pieces shorter than that are skipped."""
    hit = _face_at(scenes[0], x, tol)
    if hit is None:
        return False
    n = hit[2]
    w = np.cross(n, seg_dir)
    w /= np.linalg.norm(w)
    d = np.cross(w, n)
    A, B = ours[:, 0] - x, ours[:, 1] - x
    flat = (np.abs(A @ n) <= tol) & (np.abs(B @ n) <= tol)
    va, vb = A @ d, B @ d
    cross = flat & (va * vb < 0)
    t = va[cross] / (va[cross] - vb[cross])
    u = (A @ w)[cross] + t * ((B @ w)[cross] - (A @ w)[cross])
    cuts = np.unique(np.concatenate([[-delta, delta], u[np.abs(u) < delta]]))
    if len(cuts) == 2:
        return False  # no curve of ours across the probe: the change is not ours
    m = delta / 8
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        if hi - lo <= 2 * m:
            continue
        a, b = x + (lo + (m if lo > -delta else 0)) * w, x + (hi - (m if hi < delta else 0)) * w
        for ev in evaluators:
            if _topology(ev, a, n) != _topology(ev, b, n):
                return False
    return True


def run_scene(name, *, samples=16, keep=False):
    """Coverage of the peer's segments by our curves, the rest judged (module docstring);
    ``keep``: also return our ``curves`` and the ``scenes`` (one per light)."""
    from peer_scenes import load_obj_lights, read_lines

    path = os.path.join(PEER_DIR, name + ".obj")
    base, lights = load_obj_lights(path)
    scenes = [Scene(light, base.meshes) for light in lights]
    t0 = time.perf_counter()
    curves = []
    for sc in scenes:
        curves += find_curves(sc).curves
    seconds = time.perf_counter() - t0
    peer = read_lines(path[:-4] + ".lines")
    diam = max(sc.scale for sc in scenes)
    eps = 1e-4 * diam
    ours = np.array([s for c in curves for s in c.segments()]).reshape(-1, 2, 3)
    out = {"name": name, "lights": len(lights), "peer": len(peer), "ours": len(ours), "seconds": seconds,
           "covered": 1.0, "uncovered": {}}
    if keep:
        out["curves"], out["scenes"] = curves, scenes
    if not len(peer):
        return out
    lengths = np.linalg.norm(peer[:, 1] - peer[:, 0], axis=1)
    total = lengths.sum()
    t = (np.arange(samples) + 0.5) / samples
    evaluators = [Evaluator(sc) for sc in scenes]
    covered = 0.0
    for seg, length in zip(peer, lengths):
        X = seg[0] + t[:, None] * (seg[1] - seg[0])
        near = _dist_to_segments(X, ours) <= eps if len(ours) else np.zeros(len(X), bool)
        covered += length * near.mean()
        if near.all() or length <= 0:
            continue
        d = (seg[1] - seg[0]) / length
        # Judge the middle sample of each uncovered run.
        k = int(np.flatnonzero(~near)[len(np.flatnonzero(~near)) // 2])
        verdict = judge(scenes, evaluators, X[k], d, 2 * eps, 2 * eps)
        if verdict == "missed" and changes_only_at_our_curves(scenes, evaluators, ours, X[k], d, 2 * eps, 2 * eps):
            verdict = "displaced"
        out["uncovered"][verdict] = out["uncovered"].get(verdict, 0.0) + length * (~near).mean() / total
    out["covered"] = covered / total
    return out


def table(rows) -> str:
    kinds = ["no discontinuity", "EEE", "horizon", "displaced", "tolerance", "missed", "off surface"]
    head = "| scene | peer passes its test | lights | peer segs | our segs | covered | " + " | ".join(
        f"uncovered: {k}" for k in kinds) + " | our time s |"
    lines = [head, "|" + "|".join(["---"] * (7 + len(kinds))) + "|"]
    for r in rows:
        unc = [f"{100 * r['uncovered'].get(k, 0):.2f}%" for k in kinds]
        lines.append(f"| {r['name']} | {'no' if r['name'] in PEER_FAILS else 'yes'} | {r['lights']} | {r['peer']} | "
                     f"{r['ours']} | {100 * r['covered']:.2f}% | " + " | ".join(unc) + f" | {r['seconds']:.2f} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*")
    args = ap.parse_args(argv)
    rows = []
    for name in args.names or scene_names():
        r = run_scene(name)
        rows.append(r)
        print(f"{name:32s} covered={100 * r['covered']:.2f}% {r['uncovered']} ({r['seconds']:.1f}s)", flush=True)
    md = table(rows)
    print(md)
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "peer_agreement.md"), "w") as fh:
        fh.write("# Agreement with the peer mesher\n\n" + __doc__.split("\n\n", 2)[2] + "\n\n" + md + "\n")


if __name__ == "__main__":
    main()
