# SPDX-License-Identifier: GPL-3.0-or-later
"""``--curves`` and the curve counts in ``--stats`` (D1 issue), through the real CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import add_area_light, add_box, add_plane  # noqa: E402
from test_cli import cli  # noqa: E402


@pytest.fixture
def box_blend(empty_scene, tmp_path):
    """Unit box on a floor under a parallel 2x2 light at height 3 (the analytic case of
    tests/cast/test_cast_d1.py, built through Blender)."""
    add_area_light("Area", location=(0.0, 0.0, 3.0), size=2.0, energy=100)
    add_plane("Floor", half=5.0)
    add_box("Box", lo=(-0.5, -0.5, 0.0), hi=(0.5, 0.5, 1.0))
    path = tmp_path / "box.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_curves_object_and_d1_stats(box_blend, tmp_path):
    out, stats = tmp_path / "out.blend", tmp_path / "s.json"
    r = cli(box_blend, "--out", out, "--stats", stats, "--curves", "--receivers", "Floor")
    assert r.returncode == 0, r.stderr
    st = json.loads(stats.read_text())["receivers"]["Floor"]
    # Hand count (tests/cast): 8 face-plane segments + 4 edge-edge segments on the floor,
    # from 4 face planes and 4 edge/light-edge planes.
    assert st["d1_segments_cast"] == 12
    assert st["d1_surfaces_cast"] == 8
    assert st["curves"]["D1"] == 12
    assert st["d1_surfaces_found"] >= 8
    assert set(st["seconds"]) >= {"finding", "casting", "splitting", "shading"}

    bpy.ops.wm.open_mainfile(filepath=str(out))
    obj = bpy.data.objects["Floor DM curves"]
    me = obj.data
    assert len(me.polygons) == 0
    kinds = np.zeros(len(me.edges), dtype=np.int32)
    me.attributes["kind"].data.foreach_get("value", kinds)
    assert me.attributes["kind"].domain == "EDGE"
    # 12 D1 (kind 1), the 4 footprint edges (D0, kind 0), and the EV/VE wedges that are not
    # absorbed by D1 planes: each light edge with the near top corners (8 EV), each light
    # vertex with the four vertical edges (8 VE).
    assert np.bincount(kinds, minlength=4).tolist() == [4, 12, 8, 8]
    assert st["curves"] == {"D0": 4, "D1": 12, "EV": 8, "VE": 8, "EEE": 0, "EEV": 0, "HVE": 0}  # a convex box: no EEV, no EEE
    co = np.array([tuple(v.co) for v in me.vertices])
    e = np.array([tuple(ed.vertices) for ed in me.edges])
    d1 = co[e[kinds == 1]]
    # Every edge-edge D1 line lies at |x| or |y| = 1.25 (similar triangles, see tests/cast).
    assert np.isclose(np.abs(d1[:, :, :2]).max(), 1.25, atol=1e-6)
    # EV of light edge y=1 (z=3) through the near top corner (y=.5, z=1): the plane meets the
    # floor at y = .5 - (1 - .5)/2 = .25 (similar triangles); likewise on every side.
    ev = co[e[kinds == 2]]
    assert np.all(np.isclose(np.abs(ev[:, 0, :2]), 0.25, atol=1e-6).any(axis=1))
    assert "Floor DM" in bpy.data.objects
