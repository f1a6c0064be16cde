# SPDX-License-Identifier: GPL-3.0-or-later
"""The extension package: Blender's own validator and builder accept it, the zip holds
exactly the extension files, and the installed copy works (relative imports under
``bl_ext.<repo>.discontinuity_mesh``)."""

from __future__ import annotations

import glob
import json
import os
import subprocess
import sys
import textwrap
import zipfile

import pytest

pytest.importorskip("bpy")

from conftest import ROOT  # noqa: E402

sys.path.insert(0, os.path.join(ROOT, "tools"))
import build_extension  # noqa: E402


@pytest.fixture(scope="module")
def built_zip(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    r = subprocess.run([sys.executable, os.path.join(ROOT, "tools", "build_extension.py"), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    zips = glob.glob(str(out / "*.zip"))
    assert len(zips) == 1
    return zips[0]


def test_validate_accepts_source_tree():
    r = subprocess.run([sys.executable, build_extension.find_blender_ext(), "validate", ROOT],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Success" in r.stdout


def test_manifest_fields():
    import tomllib

    with open(os.path.join(ROOT, "blender_manifest.toml"), "rb") as fh:
        m = tomllib.load(fh)
    assert m["schema_version"] == "1.0.0" and m["id"] == "discontinuity_mesh"
    assert m["name"] == "Discontinuity Mesh" and m["blender_version_min"] == "4.2.0"
    assert m["license"] == ["SPDX:GPL-3.0-or-later"] and set(m["tags"]) == {"Lighting", "Mesh"}


def test_zip_holds_exactly_the_extension_files(built_zip):
    with zipfile.ZipFile(built_zip) as z:
        names = set(z.namelist())
        assert z.testzip() is None
    expected = {"blender_manifest.toml", "__init__.py"}
    expected |= {os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(ROOT, "addon", "*.py"))}
    expected |= {os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(ROOT, "core", "**", "*.py"), recursive=True)}
    assert names == expected
    for bad in ("tests/", "benchmarks/", "sample_scenes/", "tools/", ".venv/", ".ci/", "out/", "dist/"):
        assert not any(n.startswith(bad) for n in names)
    for bad in ("Makefile", "pytest.ini", "requirements-dev.txt", "__pycache__", ".pyc", ".blend"):
        assert not any(bad in n for n in names)


INSTALL_AND_RUN = textwrap.dedent(
    """
    import json, sys
    import bpy
    zip_path, repo_dir = sys.argv[1], sys.argv[2]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.preferences.extensions.repos.new(
        name="DM Test", module="dm_test", custom_directory=repo_dir, source="USER")
    assert bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo="dm_test", enable_on_install=True) == {"FINISHED"}
    op_module = bpy.types.OBJECT_OT_discontinuity_mesh.__module__
    # A tiny scene: a floor under a square light.
    light = bpy.data.objects.new("L", bpy.data.lights.new("L", "AREA"))
    light.location = (0, 0, 2)
    light.data.energy = 100
    me = bpy.data.meshes.new("Floor")
    me.from_pydata([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], [], [(0, 1, 2, 3)])
    floor = bpy.data.objects.new("Floor", me)
    for o in (light, floor):
        bpy.context.scene.collection.objects.link(o)
        o.select_set(True)
    bpy.context.view_layer.objects.active = light
    result = bpy.ops.object.discontinuity_mesh()
    out = bpy.data.objects["Floor DM"].data.attributes["DirectLight"]
    print("RESULT " + json.dumps({
        "result": sorted(result),
        "op_module": op_module,
        "values": [tuple(d.color) for d in out.data],
        "top_level": sorted(m for m in sys.modules if m in ("core", "addon", "discontinuity_mesh")),
    }))
    """
)


def test_installed_zip_runs_operator(built_zip, tmp_path):
    script = tmp_path / "install_and_run.py"
    script.write_text(INSTALL_AND_RUN)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))  # keep real prefs untouched
    env.pop("PYTHONPATH", None)
    r = subprocess.run([sys.executable, str(script), built_zip, str(tmp_path / "repo")], capture_output=True,
                       text=True, timeout=300, cwd=str(tmp_path), env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("RESULT "))
    res = json.loads(line[len("RESULT "):])
    assert res["result"] == ["FINISHED"]
    assert res["op_module"].startswith("bl_ext.dm_test.discontinuity_mesh.addon")
    assert res["top_level"] == []  # nothing from the source tree was imported
    assert len(res["values"]) == 4 and all(v[0] > 0 and v[3] == 1 for v in res["values"])
    assert (tmp_path / "repo" / "discontinuity_mesh" / "blender_manifest.toml").exists()
