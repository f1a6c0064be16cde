#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Build the installable extension zip with Blender's own builder.

    python tools/build_extension.py --out dist          # validate, then build dist/<id>-<version>.zip

Uses ``addons_core/bl_pkg/cli/blender_ext.py`` from the installed ``bpy`` wheel (or a
Blender binary's copy, given with ``--blender-ext``), run with this Python. What goes in
the zip is declared in ``blender_manifest.toml`` ([build] paths_exclude_pattern): the
manifest, ``__init__.py``, ``addon/`` and ``core/``; no tests, benchmarks, sample scenes
or development files.
"""

from __future__ import annotations

import argparse
import glob
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def find_blender_ext() -> str:
    """Path of blender_ext.py inside the bpy wheel of this Python."""
    import importlib.util

    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("error: the bpy module is not installed; pass --blender-ext PATH")
    for base in spec.submodule_search_locations:
        hits = sorted(glob.glob(os.path.join(base, "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py")))
        if hits:
            return hits[-1]
    raise SystemExit("error: blender_ext.py not found in the bpy wheel; pass --blender-ext PATH")


def run_ext(blender_ext: str, *args: str) -> None:
    cmd = [sys.executable, blender_ext, *args]
    proc = subprocess.run(cmd, cwd=ROOT)
    if proc.returncode != 0:
        raise SystemExit(f"error: {' '.join(cmd[1:3])} failed with status {proc.returncode}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="dist", help="output directory (default: dist)")
    p.add_argument("--blender-ext", help="path of Blender's blender_ext.py")
    args = p.parse_args(argv)
    ext = args.blender_ext or find_blender_ext()
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    run_ext(ext, "validate", ROOT)
    run_ext(ext, "build", "--source-dir", ROOT, "--output-dir", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
