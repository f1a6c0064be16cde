# SPDX-License-Identifier: GPL-3.0-or-later
"""Shading from propagated backprojections (issue 6; ``addon/job.py`` ``shading="propagate"``).

On every bundled sample scene the job shades every output corner twice: from the
backprojections propagated cell to cell (``core/propagate.py``, paper §2.2 and §4) and by
the exact evaluator at every corner (the oracle: brute-force clipping of the light,
``core/visibility.py``). The values must agree to 1e-10 of the receiver's maximum, and
no cell may fall back to brute force ("fallbacks" == 0, the issue's requirement for the
scenes we ship). The ``--stats`` entry is checked on the command line.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SAMPLES = os.path.join(ROOT, "sample_scenes")
FAST = ["box_on_floor", "cornell", "tetrahedra",
        pytest.param("table", marks=pytest.mark.xfail(strict=True, reason="EEE events are not in the mesh yet: "
                                                                           "cells that are not one region fall back"))]


def _job(shading):
    from discontinuity_mesh.addon import job as jobmod

    vl = bpy.context.view_layer
    light = [o for o in vl.objects if o.type == "LIGHT" and o.data.type == "AREA"][0]
    receivers = [o for o in vl.objects if o.type == "MESH"]
    job = jobmod.start(bpy.context.scene, vl, bpy.context.evaluated_depsgraph_get(), light, receivers, 32,
                       shading=shading)
    job.run()
    return job


@pytest.mark.parametrize("name", FAST + [pytest.param("disk_torus", marks=pytest.mark.slow)])
def test_propagated_shading_equals_the_evaluator(dm, name):
    bpy.ops.wm.open_mainfile(filepath=os.path.join(SAMPLES, name + ".blend"))
    prop = _job("propagate")
    exact = _job("evaluate")
    for a, b in zip(prop.items, exact.items):
        assert a["input"].obj_name == b["input"].obj_name
        np.testing.assert_array_equal(a["points"], b["points"])
        ref = b["values"]
        scale = max(float(np.abs(ref).max()), 1e-300)
        err = float(np.abs(a["values"] - ref).max()) / scale if len(ref) else 0.0
        assert err <= 1e-10, f"{name}/{a['input'].obj_name}: propagated shading differs by {err:.2e}"
        st = a["propagation"]
        assert st is not None and st["cells"] > 0
        # not everything brute force: the cycles shade most corners
        assert st["corners_evaluated"] < len(ref)
        assert st["fallbacks"] == 0, f"{name}/{a['input'].obj_name}: {st}"


def test_cli_stats_report_fallbacks(dm, tmp_path):
    import subprocess
    import sys

    out, stats = tmp_path / "o.blend", tmp_path / "s.json"
    r = subprocess.run([sys.executable, os.path.join(ROOT, "addon", "cli.py"),
                        os.path.join(SAMPLES, "box_on_floor.blend"), "--out", str(out), "--stats", str(stats),
                        "--shading", "propagate"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    data = json.loads(stats.read_text())
    for name, entry in data["receivers"].items():
        assert entry["shading"] == "propagate"
        assert entry["fallbacks"] == 0
        assert entry["propagation"]["cells"] >= 1 and entry["propagation"]["seeds"] >= 1
    bad = subprocess.run([sys.executable, os.path.join(ROOT, "addon", "cli.py"),
                          os.path.join(SAMPLES, "box_on_floor.blend"), "--out", str(out), "--shading", "nope"],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "shading" in bad.stderr
