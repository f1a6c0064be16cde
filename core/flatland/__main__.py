# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m core.flatland SCENE.json``: print the flatland discontinuity mesh as JSON.

Input::

    {"source": [[x0,y0],[x1,y1]], "emit": "left"|"right",
     "polygons": [[[x,y],...],...], "polylines": [[[x,y],...],...],
     "grazing": [[[x,y],...],...],          # optional: non-blocking segments
     "points": [[x,y],...]}

"left"/"right" are the sides of the directed line source[0] -> source[1].

Output::

    {"endpoints": [[x,y], ...],              # endpoint id -> coordinates
     "point_obstacles": [id, ...],
     "events": int, "swaps": int,
     "segments": [{"id", "a", "b", "a_id", "b_id", "kind", "blocking", "fully_visible",
                   "points": [{"t", "xy", "pairs": [[u, v], ...]}],
                   "cells": [{"t0", "t1", "backprojection": [[s0, s1, d0, d1], ...]}]}]}

Segments: polygon edges in order (edge i: vertex i -> i+1, cyclic), then polyline
pieces, then grazing pieces. Endpoint ids: distinct input vertices in input order
(polygons, polylines, grazing, points). t in [0, 1] along a -> b; s in [0, 1] along the
source (0 at source[0]); pieces are evaluated at the cell midpoint; a delimiter is an
endpoint id or "source0"/"source1". Malformed input: exit status 2 and one line on
stderr naming the problem.
"""
from __future__ import annotations

import json
import sys

from . import FlatlandError, FlatlandScene, compute


def mesh_to_json(mesh) -> dict:
    sc = mesh.scene
    segs = []
    for s in mesh.segments:
        segs.append({
            "id": s.id, "a": list(s.a), "b": list(s.b), "a_id": s.a_id, "b_id": s.b_id,
            "kind": s.kind, "blocking": s.blocking, "fully_visible": s.fully_visible,
            "points": [{"t": p.t, "xy": list(p.xy), "pairs": [list(x) for x in p.pairs]}
                       for p in s.points],
            "cells": [{"t0": c.t0, "t1": c.t1,
                       "backprojection": [[pc.s0, pc.s1, pc.d0, pc.d1] for pc in c.pieces]}
                      for c in s.cells],
        })
    return {"endpoints": [list(p) for p in sc.endpoints], "point_obstacles": list(sc.point_ids),
            "events": mesh.events, "swaps": mesh.swaps, "segments": segs}


def scene_from_json(data) -> FlatlandScene:
    if not isinstance(data, dict):
        raise FlatlandError("scene must be a JSON object")
    unknown = set(data) - {"source", "emit", "polygons", "polylines", "points", "grazing"}
    if unknown:
        raise FlatlandError(f"unknown key(s): {', '.join(sorted(unknown))}")
    if "source" not in data:
        raise FlatlandError("missing 'source'")
    for k in ("polygons", "polylines", "grazing", "points"):
        if not isinstance(data.get(k, []), list):
            raise FlatlandError(f"'{k}' must be a list")
    return FlatlandScene(source=data["source"], emit=data.get("emit", "left"),
                         polygons=data.get("polygons", []), polylines=data.get("polylines", []),
                         points=data.get("points", []), grazing=data.get("grazing", []))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m core.flatland SCENE.json", file=sys.stderr)
        return 2
    try:
        with open(argv[0], encoding="utf-8") as f:
            data = json.load(f)
    except OSError as e:
        print(f"cannot read {argv[0]}: {e.strerror}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"invalid JSON: {e}", file=sys.stderr)
        return 2
    try:
        scene = scene_from_json(data)
    except FlatlandError as e:
        print(str(e), file=sys.stderr)
        return 2
    json.dump(mesh_to_json(compute(scene)), sys.stdout, allow_nan=False)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
