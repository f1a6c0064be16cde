# SPDX-License-Identifier: GPL-3.0-or-later
"""The headless command line, run as a subprocess exactly as documented:
``python addon/cli.py INPUT.blend --out OUTPUT.blend [--light] [--receivers] [--png] [--stats]``."""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import ROOT, add_area_light, add_box, add_mesh, add_plane, corner_colors  # noqa: E402
from core.scene import Light, Mesh, Scene  # noqa: E402

CLI = os.path.join(ROOT, "addon", "cli.py")


def cli(*args):
    return subprocess.run([sys.executable, CLI, *map(str, args)], capture_output=True, text=True, timeout=300)


def _grid(name, n=7, half=2.0):
    xs = np.linspace(-half, half, n)
    verts = [(x, y, 0.0) for y in xs for x in xs]
    faces = [(j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i) for j in range(n - 1) for i in range(n - 1)]
    return add_mesh(name, verts, faces)


@pytest.fixture
def small_blend(empty_scene, tmp_path):
    """Floor + box + square light (and a point light, which must be ignored)."""
    add_area_light("Area", location=(0.3, 0.0, 2.5), size=1.0, energy=200)
    add_area_light("Bulb", location=(0, 3, 3), light_type="POINT")
    _grid("Floor")
    add_box("Box", lo=(-0.4, -0.4, 0.0), hi=(0.4, 0.4, 0.6))
    path = tmp_path / "in.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def _world(obj):
    M = np.array(obj.matrix_world, dtype=np.float64)
    co = np.array([tuple(v.co) for v in obj.data.vertices], dtype=np.float64)
    return co @ M[:3, :3].T + M[:3, 3]


def test_cli_end_to_end(small_blend, tmp_path, dm):
    from core.visibility import Evaluator

    out, png, stats = tmp_path / "o" / "out.blend", tmp_path / "p.png", tmp_path / "s.json"
    r = cli(small_blend, "--out", out, "--png", png, "--stats", stats)
    assert r.returncode == 0, r.stderr
    # Stats JSON shape.
    data = json.loads(stats.read_text())
    assert set(data) == {"receivers", "seconds"} and data["seconds"] > 0
    assert set(data["receivers"]) == {"Floor", "Box"}
    floor_stats = data["receivers"]["Floor"]
    # The floor is split along its discontinuity curves (the box stands on it: D0, D1, EV,
    # VE); the box's faces only get curves along their own edges.
    assert floor_stats["input_faces"] == 36 and floor_stats["output_vertices"] > 49
    assert floor_stats["output_triangles"] > 72
    assert floor_stats["curves"]["D0"] >= 4 and floor_stats["curves"]["EV"] + floor_stats["curves"]["VE"] > 0
    assert data["receivers"]["Box"]["output_triangles"] == 12
    for rec in data["receivers"].values():
        assert all(isinstance(v, float) and v >= 0 for v in rec["seconds"].values())
        assert {"read", "finding", "casting", "splitting", "shading", "write"} <= set(rec["seconds"])
    # PNG written: signature and 800 x 600 from the IHDR chunk.
    head = png.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", head[16:24]) == (800, 600)

    bpy.ops.wm.open_mainfile(filepath=str(out))
    names = sorted(o.name for o in bpy.data.objects)
    assert names == ["Area", "Box", "Box DM", "Bulb", "Floor", "Floor DM"]  # no preview camera left behind
    assert "DirectLight" not in bpy.data.objects["Floor"].data.attributes
    for name in ("Floor DM", "Box DM"):
        me = bpy.data.objects[name].data
        a = me.attributes["DirectLight"]
        assert (a.domain, a.data_type) == ("CORNER", "FLOAT_COLOR")
        assert me.color_attributes.active_color_name == "DirectLight"
        assert me.color_attributes[me.color_attributes.render_color_index].name == "DirectLight"
    assert bpy.context.scene.render.engine != "BLENDER_WORKBENCH"  # preview settings not saved

    # Values against the core Evaluator on independently built world geometry.
    floor, box = bpy.data.objects["Floor"], bpy.data.objects["Box"]
    light = Light(np.array([(-0.2, -0.5, 2.5), (-0.2, 0.5, 2.5), (0.8, 0.5, 2.5), (0.8, -0.5, 2.5)]), 200 / math.pi)
    meshes = [Mesh.from_faces(o.name, _world(o), [list(p.vertices) for p in o.data.polygons]) for o in (floor, box)]
    out_floor = bpy.data.objects["Floor DM"]
    wo = _world(out_floor)
    corner_v = [v for p in out_floor.data.polygons for v in p.vertices]
    pts = wo[corner_v]
    centre = np.repeat([wo[list(p.vertices)].mean(axis=0) for p in out_floor.data.polygons],
                       [len(p.vertices) for p in out_floor.data.polygons], axis=0)
    ref = Evaluator(Scene(light, meshes)).evaluate(pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1))).bake_value
    got = corner_colors(out_floor)[:, :3]
    # Corners on the box's footprint boundary (a D0 curve: irradiance jumps) take the limit
    # from their own face: 0 under the box, the outside value otherwise.
    r = np.max(np.abs(pts[:, :2]), axis=1)
    on_d0 = np.isclose(r, 0.4, atol=1e-6)
    inside = np.max(np.abs(centre[:, :2]), axis=1) < 0.4
    bad = ~on_d0 & ~np.isclose(got, ref, rtol=1e-6, atol=1e-7 * ref.max()).all(axis=1)
    assert not bad.any()
    assert np.all(np.abs(got[on_d0 & inside]) <= 1e-9 * ref.max())
    # Outside, the limit equals the value at the vertex, but next to a contact F varies like
    # d log d, so the one-sided sample (1e-5 R into the face) is compared loosely.
    # At the footprint's corners the limit depends on the direction of approach (each
    # face around the corner sees its own sector), so they are left out here.
    corner = np.all(np.isclose(np.abs(pts[:, :2]), 0.4, atol=1e-6), axis=1)
    out_d0 = on_d0 & ~inside & ~corner
    assert np.all(np.abs(got[out_d0] - ref[out_d0]) <= 0.02 * ref.max()), (got[out_d0][:, 0], ref[out_d0][:, 0])
    assert np.any(on_d0 & inside) and np.any(on_d0 & ~inside)
    assert ref.min() < 0.5 * ref.max()


def test_cli_receivers_and_light_options(small_blend, tmp_path, dm):
    out = tmp_path / "out.blend"
    r = cli(small_blend, "--out", out, "--light", "Area", "--receivers", "Floor")
    assert r.returncode == 0, r.stderr
    bpy.ops.wm.open_mainfile(filepath=str(out))
    assert "Floor DM" in bpy.data.objects and "Box DM" not in bpy.data.objects
    # Running again on the output does not re-bake the outputs.
    out2 = tmp_path / "out2.blend"
    r = cli(out, "--out", out2)
    assert r.returncode == 0, r.stderr
    bpy.ops.wm.open_mainfile(filepath=str(out2))
    assert not any(o.name.endswith("DM DM") for o in bpy.data.objects)


@pytest.mark.parametrize("args, message", [
    (["--light", "Nope"], "No object named 'Nope'"),
    (["--receivers", "Floor,Ghost"], "No object named 'Ghost'"),
    (["--light", "Bulb"], "point light; only area lights"),
    (["--receivers", "Area"], "not a mesh"),
])
def test_cli_errors(small_blend, tmp_path, args, message):
    out = tmp_path / "out.blend"
    r = cli(small_blend, "--out", out, *args)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("discontinuity_mesh:")]
    assert len(lines) == 1 and message in lines[0]
    assert not out.exists()


def test_cli_no_area_light(empty_scene, tmp_path):
    add_plane("Floor")
    path = tmp_path / "dark.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    r = cli(path, "--out", tmp_path / "out.blend")
    assert r.returncode == 2
    assert "has no area light" in r.stderr
    r = cli(tmp_path / "missing.blend", "--out", tmp_path / "out.blend")
    assert r.returncode == 2 and "not found" in r.stderr


BLENDER_STYLE = """
import runpy, sys
import bpy
blend, cli, out = sys.argv[1:4]
bpy.ops.wm.open_mainfile(filepath=blend)
# What `blender -b IN.blend --python addon/cli.py -- --out OUT.blend` leaves in sys.argv.
sys.argv = ["blender", "-b", blend, "--python", cli, "--", "--out", out, "--receivers", "Floor"]
runpy.run_path(cli, run_name="__main__")
"""


def test_cli_blender_binary_style(small_blend, tmp_path):
    """Inside a Blender binary the file is already open and our arguments follow `--`;
    simulated here by opening the file first and running the script as __main__."""
    script = tmp_path / "as_blender.py"
    script.write_text(BLENDER_STYLE)
    out = tmp_path / "out.blend"
    r = subprocess.run([sys.executable, str(script), str(small_blend), CLI, str(out)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    bpy.ops.wm.open_mainfile(filepath=str(out))
    assert "Floor DM" in bpy.data.objects and "Box DM" not in bpy.data.objects


def test_cli_refine(small_blend, tmp_path):
    """--refine adds vertices inside the cells (core/refine.py), reports them in --stats,
    and every written corner is still the exact value; a target outside (0, 1) is refused."""
    plain, fine = tmp_path / "plain.blend", tmp_path / "fine.blend"
    sp, sf = tmp_path / "p.json", tmp_path / "f.json"
    assert cli(small_blend, "--out", plain, "--stats", sp).returncode == 0
    r = cli(small_blend, "--out", fine, "--stats", sf, "--refine", 0.01)
    assert r.returncode == 0, r.stderr
    p, f = json.loads(sp.read_text()), json.loads(sf.read_text())
    assert "refinement" not in p
    ref = f["refinement"]
    assert ref["max_error"] == 0.01 and ref["lines"] > 0 and ref["rounds"] >= 1
    assert f["receivers"]["Box"]["output_vertices"] > p["receivers"]["Box"]["output_vertices"]
    assert f["receivers"]["Floor"]["curves"] == p["receivers"]["Floor"]["curves"]  # the same discontinuities
    for bad in ("0", "1.5", "-0.1"):
        r = cli(small_blend, "--out", tmp_path / "x.blend", "--refine", bad)
        assert r.returncode == 2 and "--refine" in r.stderr and not (tmp_path / "x.blend").exists()
