# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: finding and casting D1 surfaces (paper §3) on the sample and peer scenes.

    python -m benchmarks.d1 [--budget SECONDS] [names...]

For each scene: candidates examined (face planes, light-edge x edge pairs, parallel edge
pairs), D1 surfaces found, surfaces that cast curves, segments cast, and the time of each
phase. For the peer scenes (Olbrich's mesher: EV/VE segments only, no D1) it reports the
correspondence: the fraction of our D1 length lying on the peer's segments (which appear
there as bundles of nearly coincident EV/VE segments, since the peer has no D1 class) and
the number of peer segments in those bundles, within 1e-4 x the scene diameter.
Writes ``benchmarks/results/d1.md``.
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

from core.cast import cast_d1_surfaces  # noqa: E402
from core.surfaces.d1 import find_d1_surfaces  # noqa: E402

PEER_DIR = os.path.join(ROOT, "..", "shared", "peer-scenes", "olbrich-discontinuitymesh")
SAMPLE_DIR = os.path.join(ROOT, "sample_scenes")
RESULTS = os.path.join(ROOT, "benchmarks", "results")


def sample_scenes():
    import bpy  # noqa: F401  (the bpy module reads the .blend files)

    import cycles_bake as cb

    for path in sorted(glob.glob(os.path.join(SAMPLE_DIR, "*.blend"))):
        bpy.ops.wm.open_mainfile(filepath=path)
        yield os.path.basename(path)[:-6], cb.core_scene(), None


def peer_scenes():
    from peer_scenes import load_obj, read_lines

    for path in sorted(glob.glob(os.path.join(PEER_DIR, "*.obj"))):
        name = os.path.basename(path)[:-4]
        scene, _ = load_obj(path)
        lines = path[:-4] + ".lines"
        yield name, scene, (read_lines(lines) if os.path.exists(lines) else None)


def correspondence(curves, peer, eps):
    """(fraction of our D1 length within eps of peer segments, peer segments within eps of
    our D1 curves)."""
    from peer_scenes import covered_fraction

    if not curves or peer is None or not len(peer):
        return None, 0
    ours = np.array([c.points[[0, -1]] for c in curves])
    frac = covered_fraction(ours, peer, eps)
    near = 0
    for seg in peer:
        mid = 0.5 * (seg[0] + seg[1])
        d = ours[:, 1] - ours[:, 0]
        t = np.clip(np.einsum("ij,ij->i", mid - ours[:, 0], d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
        if np.min(np.linalg.norm(mid - (ours[:, 0] + t[:, None] * d), axis=1)) <= eps:
            near += 1
    return frac, near


def run(names=None, budget=60.0):
    rows = []
    sources = [("sample", sample_scenes()), ("peer", peer_scenes())]
    for origin, gen in sources:
        for name, scene, peer in gen:
            if names and name not in names:
                continue
            faces = sum(m.face_count for m in scene.meshes)
            st = {}
            t0 = time.perf_counter()
            surfaces = find_d1_surfaces(scene, stats=st)
            t_find = time.perf_counter() - t0
            # Scenes whose cast would exceed the budget are cast on a prefix of surfaces and
            # marked, so the whole table stays within minutes.
            t0 = time.perf_counter()
            curves, with_curves, done = [], 0, 0
            for k in range(len(surfaces)):
                c, _ = cast_d1_surfaces(scene, surfaces[k:k + 1])
                curves += c
                with_curves += bool(c)
                done += 1
                if time.perf_counter() - t0 > budget:
                    break
            t_cast = time.perf_counter() - t0
            eps = 1e-4 * scene.scale
            # Only D1 curves through a light edge have EV/VE counterparts in the peer (the EV
            # wedges of the light edge with the occluder edge's vertices and the VE wedges of
            # its end vertices with the occluder edge all lie in the D1 plane). Face planes
            # and pairs of occluder edges are events the peer does not model at all.
            light = [c for c in curves if any(g[0] == "light-edge" for g in c.generators)]
            faces_d1 = [c for c in curves if c not in light and any(g[0] == "face" for g in c.generators)]
            frac, near = correspondence(light, peer, eps)
            rows.append(dict(origin=origin, name=name, faces=faces, **st, found=len(surfaces),
                             cast=done, with_curves=with_curves,
                             segments=len(curves), t_find=t_find, t_cast=t_cast,
                             length=sum(c.length for c in light), frac=frac, near=near,
                             n_light=len(light), n_face=len(faces_d1),
                             n_pair=len(curves) - len(light) - len(faces_d1),
                             peer_segments=0 if peer is None else len(peer)))
            r = rows[-1]
            print(f"{origin:6s} {name:32s} faces={faces:5d} found={r['found']:3d} segs={r['segments']:4d} "
                  f"find={t_find:.2f}s cast={t_cast:.2f}s" + ("" if frac is None else f" on-peer={frac:.2f} near={near}"),
                  flush=True)
    return rows


def table(rows) -> str:
    head = ("| origin | scene | faces | face planes | light-edge pairs | parallel pairs | D1 found | cast | "
            "with curves | segments | find s | cast s | D1 length | on peer EV/VE | peer segs in bundles |")
    out = [head, "|" + "|".join(["---"] * 15) + "|"]
    for r in rows:
        cast = f"{r['cast']}" + ("" if r["cast"] == r["found"] else " (budget)")
        frac = "—" if r["frac"] is None else f"{100 * r['frac']:.0f}%"
        out.append(f"| {r['origin']} | {r['name']} | {r['faces']} | {r['face_planes']} | {r['light_edge_pairs']} | "
                   f"{r['parallel_pairs']} | {r['found']} | {cast} | {r['with_curves']} | "
                   f"{r['segments']} ({r['n_light']} / {r['n_face']} / {r['n_pair']}) | "
                   f"{r['t_find']:.3f} | {r['t_cast']:.3f} | {r['length']:.3g} | {frac} | "
                   f"{r['near']}/{r['peer_segments']} |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*")
    ap.add_argument("--budget", type=float, default=60.0, help="seconds of casting per scene")
    args = ap.parse_args(argv)
    rows = run(args.names or None, args.budget)
    md = table(rows)
    print(md)
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "d1.md"), "w") as fh:
        fh.write("# D1 surfaces: candidates, surfaces, segments, time\n\n")
        fh.write(__doc__.split("\n\n", 2)[2] if __doc__.count("\n\n") >= 2 else "")
        fh.write("\n\n" + md + "\n")


if __name__ == "__main__":
    main()
