# SPDX-License-Identifier: GPL-3.0-or-later
"""Irradiance benchmark: ``python -m benchmarks.irradiance [--quick]``.

(i) Evaluator throughput (points per second) against occluder face count on the sample
    scenes, with and without spatial culling (``Evaluator(scene, cull=True/False)``).
    Points are the receiver's corners (Cycles' shading points), repeated to >= 4k points.
(ii) Agreement with Cycles (DIFFUSE bake, DIRECT pass only, CPU, no adaptive sampling) at
    1024 and 4096 samples: RMS and max |ours - Cycles| relative to the mean value, with
    the wall times of the bake and of our evaluation.

Writes ``benchmarks/results/irradiance.md`` (and ``irradiance.png`` when matplotlib is
available). The disk light is a 32-gon of equal area on our side (``tools.cycles_bake``).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import bpy

from core.visibility import Evaluator
from tools import cycles_bake as cb

DISK_SEGMENTS = 32
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RESULTS = os.path.join(HERE, "results")

SCENES = [
    ("box_on_floor", "Floor"),
    ("table", "Floor"),
    ("tetrahedra", "Floor"),
    ("cornell", "Floor"),
    ("disk_torus", "Floor"),
]


def _throughput(scene, pts, nrm, cull, min_seconds=0.5):
    """Points per second of ``Evaluator.evaluate`` (structure built beforehand), on a
    prefix of ``pts`` sized from a 64-point probe so one measurement takes ~min_seconds."""
    ev = Evaluator(scene, cull=cull)
    t0 = time.perf_counter()
    ev.evaluate(pts[:64], nrm[:64])
    probe = max(time.perf_counter() - t0, 1e-6) / 64
    n = int(min(len(pts), max(64, min_seconds / probe)))
    t0 = time.perf_counter()
    ev.evaluate(pts[:n], nrm[:n])
    return n / (time.perf_counter() - t0)


def run(quick=False):
    rows_t, rows_c = [], []
    for name, recv in SCENES:
        bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_scenes", name + ".blend"))
        scene = cb.core_scene([recv], disk_segments=DISK_SEGMENTS)
        obj = bpy.data.objects[recv]
        pts = cb.bake_sample_points(obj)
        nrm = cb.corner_geometry(obj)[1]
        occ_faces = sum(m.face_count for m in scene.meshes if m.occluder)
        reps = max(1, int(np.ceil(4096 / len(pts))))
        P, N = np.tile(pts, (reps, 1)), np.tile(nrm, (reps, 1))
        pps = {c: _throughput(scene, P, N, c, 0.3 if quick else 1.0) for c in (True, False)}
        rows_t.append((name, len(scene.meshes) - 1, occ_faces, len(pts), pps[True], pps[False]))
        print(f"{name:13s} occluder faces {occ_faces:4d}  cull {pps[True]:9.0f} pt/s  no cull {pps[False]:9.0f} pt/s")
        ev = Evaluator(scene)
        t0 = time.perf_counter()
        ours = ev.evaluate(pts, nrm).bake_value
        t_ours = time.perf_counter() - t0
        for spp in (1024,) if quick else (1024, 4096):
            r = cb.bake_object(obj, samples=spp, seed=12345)
            d = ours - r.values
            mean = float(np.mean(r.values))
            rows_c.append((name, len(pts), spp, float(np.sqrt(np.mean(d**2))) / mean, float(np.max(np.abs(d))) / mean,
                           float(np.mean(d)) / mean, r.seconds, t_ours))
            print(f"{'':13s} {spp:5d} spp: rms {rows_c[-1][3]:.2e}  max {rows_c[-1][4]:.2e} (of mean)  "
                  f"Cycles {r.seconds:.2f} s  ours {t_ours:.3f} s")
    return rows_t, rows_c


def write(rows_t, rows_c):
    os.makedirs(RESULTS, exist_ok=True)
    lines = [
        "# Irradiance benchmark",
        "",
        f"`python -m benchmarks.irradiance`, {time.strftime('%Y-%m-%d')}, bpy {bpy.app.version_string}, "
        f"{os.cpu_count()} CPU(s). Receiver: `Floor` of each sample scene; points = its corners at Cycles' "
        "shading points (vertex nudged 1e-4 towards the triangle centroid, see tools/cycles_bake.py).",
        "",
        "## (i) Evaluator throughput",
        "",
        "| scene | occluder objects | occluder faces (incl. receiver) | corners | points/s (cull) | points/s (no cull) | speed-up |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, nobj, nf, nc, a, b in rows_t:
        lines.append(f"| {name} | {nobj} | {nf} | {nc} | {a:,.0f} | {b:,.0f} | {a / b:.2f} |")
    lines += [
        "",
        "## (ii) Agreement with Cycles (DIFFUSE, DIRECT pass only, CPU, one seed)",
        "",
        "Differences relative to the mean bake value of the receiver. The Cycles time is the bake "
        "operator alone; ours is one `Evaluator.evaluate` over all corners (structure already built).",
        "",
        "| scene | corners | samples | RMS diff / mean | max diff / mean | mean diff / mean | Cycles s | ours s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, nc, spp, rms, mx, md, tc, to in rows_c:
        lines.append(f"| {name} | {nc} | {spp} | {rms:.2e} | {mx:.2e} | {md:+.1e} | {tc:.2f} | {to:.3f} |")
    lines += [
        "",
        "The RMS difference falls roughly as 1/sqrt(samples) (Cycles' noise); the disk_torus row "
        "also contains the 32-gon approximation of the disk light on our side.",
        "",
    ]
    path = os.path.join(RESULTS, "irradiance.md")
    with open(path, "w") as f:
        f.write("\n".join(lines))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4))
        nf = [r[2] for r in rows_t]
        ax.plot(nf, [r[4] for r in rows_t], "o", label="cull")
        ax.plot(nf, [r[5] for r in rows_t], "s", label="no cull")
        for r in rows_t:
            ax.annotate(r[0], (r[2], r[4]), fontsize=7)
        ax.set_xlabel("occluder faces")
        ax.set_ylabel("points / s")
        ax.set_yscale("log")
        ax.legend()
        ax.set_title("Evaluator throughput")
        fig.tight_layout()
        fig.savefig(os.path.join(RESULTS, "irradiance.png"), dpi=100)
        plt.close(fig)
    except ImportError:
        pass
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description="Evaluator throughput and agreement with Cycles")
    ap.add_argument("--quick", action="store_true", help="1024 samples only, shorter timing")
    args = ap.parse_args(argv)
    path = write(*run(args.quick))
    print(open(path).read())
    print(f"wrote {os.path.relpath(path)}")


if __name__ == "__main__":
    main()
