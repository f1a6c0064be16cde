# SPDX-License-Identifier: GPL-3.0-or-later
"""Write discontinuity curves as a mesh of edges, so a person can look at them.

One object per receiver, "<name> DM curves", in world space (identity transform), with an
integer EDGE attribute ``kind`` (core.curves.CurveKind: 0 = D0, 1 = D1, 2 = EV, 3 = VE,
5 = EEV).
"""

from __future__ import annotations

import bpy
import numpy as np

CURVES_SUFFIX = " DM curves"


def build_curves_object(name: str, curves) -> bpy.types.Object:
    """A new (unlinked) object holding ``curves`` as edges with the ``kind`` attribute."""
    verts, edges, kinds = [], [], []
    for c in curves:
        base = len(verts)
        verts.extend(map(tuple, c.points))
        for i in range(len(c.points) - 1):
            edges.append((base + i, base + i + 1))
            kinds.append(int(c.kind))
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, edges, [])
    attr = me.attributes.new("kind", "INT", "EDGE")
    if kinds:
        attr.data.foreach_set("value", np.asarray(kinds, dtype=np.int32))
    me.update()
    return bpy.data.objects.new(name, me)
