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
FAST = ["box_on_floor", "cornell", "tetrahedra", "table"]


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
    evaluated = total = 0
    for a, b in zip(prop.items, exact.items):
        assert a["input"].obj_name == b["input"].obj_name
        np.testing.assert_array_equal(a["points"], b["points"])
        ref = b["values"]
        scale = max(float(np.abs(ref).max()), 1e-300)
        err = float(np.abs(a["values"] - ref).max()) / scale if len(ref) else 0.0
        assert err <= 1e-10, f"{name}/{a['input'].obj_name}: propagated shading differs by {err:.2e}"
        st = a["propagation"]
        assert st is not None and st["cells"] > 0
        evaluated += st["corners_evaluated"]
        total += len(ref)
        assert st["fallbacks"] == 0, f"{name}/{a['input'].obj_name}: {st}"
    # not everything brute force: the cycles shade most corners (a receiver can have every
    # corner on a contact curve, e.g. a table leg between the floor and the top)
    assert evaluated < 0.5 * total, (evaluated, total)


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


def test_operator_propagated_equals_per_vertex(empty_scene, dm):
    """The operator's Shading option: a rotated box over a grid floor and a smooth-shaded
    roof (corner normals differ from the faces': those corners are evaluated exactly),
    propagated against per-vertex values."""
    from conftest import add_area_light, add_box, add_mesh, corner_colors, select

    light = add_area_light(location=(0.2, 0.1, 2.0), size=0.8, energy=300)
    n = 7
    xs = np.linspace(-2, 2, n)
    floor = add_mesh("Floor", [(x, y, 0.0) for y in xs for x in xs],
                     [(j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i)
                      for j in range(n - 1) for i in range(n - 1)])
    add_box("Box", location=(0.1, 0.0, 0.3), rotation=(0, 0, 0.4))
    roof = add_mesh("Roof", [(-1, -1, 0.8), (0, -1, 1.2), (0, 1, 1.2), (-1, 1, 0.8)], [(0, 1, 2, 3)], smooth=True,
                    location=(1.2, 0.0, 0.0))
    vals = {}
    for mode in ("EVALUATE", "PROPAGATE"):
        select([floor, roof, light], active=light)
        assert bpy.ops.object.discontinuity_mesh(shading=mode) == {"FINISHED"}
        suffix = "" if mode == "EVALUATE" else ".001"
        vals[mode] = [corner_colors(bpy.data.objects[f"{o} DM{suffix}"])[:, :3] for o in ("Floor", "Roof")]
    for a, b in zip(vals["EVALUATE"], vals["PROPAGATE"]):
        assert a.shape == b.shape
        # stored as float32: equal up to one rounding of the float64 values
        bound = 1e-10 * max(float(a.max()), 1e-300) + 2.0 ** -23 * np.abs(a)
        bad = np.flatnonzero(np.any(np.abs(b - a) > bound, axis=1))
        assert not len(bad), (len(bad), len(a), a[bad[:5], 0], b[bad[:5], 0])
    assert vals["EVALUATE"][0].min() < 0.5 * vals["EVALUATE"][0].max()  # a real shadow
