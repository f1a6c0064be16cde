# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless command line.

    python addon/cli.py INPUT.blend --out OUTPUT.blend [--light NAME]
        [--receivers A,B,...] [--png PREVIEW.png] [--stats STATS.json] [--curves]
        [--disk-segments N] [--refine EPS] [--shading evaluate|propagate]

    blender -b INPUT.blend --python addon/cli.py -- --out OUTPUT.blend ...

Both do the same: the only area light (or ``--light``) lights every mesh object except
outputs of an earlier run (or the ``--receivers``); every visible mesh occludes unless
excluded; "<name> DM" copies with the ``DirectLight`` attribute are added and the file is
saved to ``--out``. ``--stats``
writes ``{"receivers": {name: {"input_faces", "output_vertices", "output_triangles",
"seconds": {phase: s}, "shading", and with ``--shading propagate`` "fallbacks" and
"propagation"}}, "seconds": total}``; ``--png`` renders a Workbench preview.
Errors print one line to stderr and exit with status 2.

Run as a script, this file first loads the repository root as the package
``discontinuity_mesh`` (so every module keeps its relative imports) and then calls
:func:`main` from inside that package.
"""

import sys

PACKAGE = "discontinuity_mesh"
EXIT_ERROR = 2


def _parser():
    import argparse

    p = argparse.ArgumentParser(prog="addon/cli.py", description="Discontinuity Mesh: bake exact direct light.")
    p.add_argument("input", nargs="?", help="input .blend (omit when Blender already opened it)")
    p.add_argument("--out", required=True, help="output .blend")
    p.add_argument("--light", help="name of the area light (default: the only area light)")
    p.add_argument("--receivers", help="comma-separated receiver object names (default: all mesh objects)")
    p.add_argument("--png", help="write a PNG preview of the result")
    p.add_argument("--stats", help="write timing and size statistics as JSON")
    p.add_argument("--curves", action="store_true",
                   help='also write the discontinuity curves as "<name> DM curves" edge objects')
    p.add_argument("--disk-segments", type=int, default=None, help="polygon sides for disk/ellipse lights")
    p.add_argument("--refine", type=float, default=None, metavar="EPS",
                   help="also refine inside cells until interpolation is within EPS of the brightest value")
    p.add_argument("--shading", choices=("evaluate", "propagate"), default="evaluate",
                   help="evaluate: the exact evaluator at every corner; propagate: backprojections "
                        "propagated from cell to cell (paper §2.2, §4), same values; --stats then "
                        "reports each receiver's fallbacks")
    return p


def _fail(msg: str) -> int:
    sys.stderr.write(f"discontinuity_mesh: error: {msg}\n")
    sys.stderr.flush()
    return EXIT_ERROR


def _lookup(scene, view_layer, name):
    from .errors import DMError

    obj = view_layer.objects.get(name)
    if obj is None:
        if scene.objects.get(name) is not None:
            raise DMError(f"Object '{name}' is not in view layer '{view_layer.name}'")
        raise DMError(f"No object named '{name}' in scene '{scene.name}'")
    return obj


def _choose_light(scene, view_layer, name):
    from .errors import DMError

    if name:
        return _lookup(scene, view_layer, name)
    lights = [o for o in view_layer.objects if o.type == "LIGHT" and o.data.type == "AREA"]
    if not lights:
        raise DMError(f"Scene '{scene.name}' has no area light")
    if len(lights) > 1:
        names = ", ".join(sorted(o.name for o in lights))
        raise DMError(f"Scene '{scene.name}' has several area lights ({names}); choose one with --light")
    return lights[0]


def _choose_receivers(scene, view_layer, names):
    from .errors import DMError

    if names is None:
        # Every mesh object, except the outputs of an earlier run.
        return [o for o in view_layer.objects if o.type == "MESH" and "dm_source" not in o]
    out = []
    for n in (s.strip() for s in names.split(",")):
        if not n:
            continue
        obj = _lookup(scene, view_layer, n)
        if obj.type != "MESH":
            raise DMError(f"Receiver '{n}' is not a mesh object")
        out.append(obj)
    return out


def run(args) -> int:
    """Run the job on the open file (bpy.context.scene) as ``args`` asks."""
    import json
    import os

    import bpy

    from . import job as jobmod
    from . import properties
    from .errors import DMError

    if not hasattr(bpy.types.Object, "dm_exclude_occluder"):
        properties.register()
    scene = bpy.context.scene
    view_layer = bpy.context.view_layer
    try:
        light = _choose_light(scene, view_layer, args.light)
        receivers = _choose_receivers(scene, view_layer, args.receivers)
        if not receivers:
            raise DMError(f"Scene '{scene.name}' has no mesh objects to receive light")
        segments = args.disk_segments if args.disk_segments is not None else getattr(
            scene, "dm_disk_segments", properties.DEFAULT_DISK_SEGMENTS
        )
        if args.refine is not None and not (0.0 < args.refine < 1.0):
            raise DMError(f"--refine must be between 0 and 1 (exclusive), got {args.refine}")
        job = jobmod.start(scene, view_layer, bpy.context.evaluated_depsgraph_get(), light, receivers, segments,
                           write_curves=args.curves, refine=args.refine, shading=args.shading)
        job.run()
        objects, stats, warnings = job.finish(scene)
    except DMError as e:
        return _fail(str(e))
    for w in warnings:
        sys.stderr.write(f"discontinuity_mesh: warning: {w}\n")
    out = os.path.abspath(args.out)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=out, copy=True)
    if args.stats:
        with open(args.stats, "w", encoding="utf-8") as fh:
            json.dump(stats, fh, indent=2)
    if args.png:
        from .preview import render_preview

        png = os.path.abspath(args.png)
        os.makedirs(os.path.dirname(png), exist_ok=True)
        originals = [scene.objects[n] for n in stats["receivers"] if n in scene.objects]
        render_preview(scene, objects, originals, png)
    print(jobmod.summary(objects, stats))
    return 0


def main(argv=None) -> int:
    """Entry point (also works inside Blender with arguments after ``--``)."""
    import os

    import bpy

    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    args = _parser().parse_args(argv)
    if args.input:
        if not os.path.isfile(args.input):
            return _fail(f"input file not found: {args.input}")
        same = bpy.data.filepath and os.path.samefile(bpy.data.filepath, args.input)
        if not same:
            try:
                bpy.ops.wm.open_mainfile(filepath=os.path.abspath(args.input))
            except RuntimeError as e:
                return _fail(f"cannot open {args.input}: {str(e).strip().splitlines()[-1]}")
    elif not bpy.data.filepath:
        return _fail("no input .blend given")
    return run(args)


def _bootstrap():
    """Load the repository root as package ``discontinuity_mesh`` and return this module
    as a member of it."""
    import importlib
    import importlib.util
    import os

    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    # Running a script puts addon/ first on sys.path; its module names must not shadow others.
    sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != here]
    if PACKAGE not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            PACKAGE, os.path.join(root, "__init__.py"), submodule_search_locations=[root]
        )
        module = importlib.util.module_from_spec(spec)
        sys.modules[PACKAGE] = module
        spec.loader.exec_module(module)
    return importlib.import_module(PACKAGE + ".addon.cli")


if __name__ == "__main__":
    _code = _bootstrap().main()
    sys.stdout.flush()
    sys.exit(_code)
