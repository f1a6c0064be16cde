# SPDX-License-Identifier: GPL-3.0-or-later
"""Where the light's plane cuts an occluder: the *cut* and its VE / EV events.

Seen from a point ``x`` in front of the light, only the part of an occluder in front of
the light's plane can hide the light (a segment from ``x`` to the light lies in front of
the plane). An occluder that the plane cuts therefore hides, from every ``x``, a region
bounded in part by its *cut*: the section of its faces by the plane, which lies in the
light's plane and so projects onto itself. The cut's pieces inside the light are fixed
features of every backprojection, like the light's own boundary (the evaluator's pierce
lines, ``Feature('occluder', m, f, -1)``):

* a *cut edge*: the segment where face ``f`` crosses the plane, clipped to the light
  polygon (tag ``("cut-edge", m, f)``), an edge of the visible region like a light edge;
* a *cut vertex*: where an occluder edge ``(a, b)`` crosses the plane inside the light
  (``("cut-vertex", m, a, b)``), or where a cut edge crosses the light's boundary, on light
  edge ``i`` (``("cut-light", m, f, i)``), a vertex of it like a light vertex.

So an occluder edge whose projection crosses a cut vertex is a VE event with the cut
vertex as the light vertex, and an occluder vertex whose projection crosses a cut edge is
an EV event with the cut edge as the light edge (``wedges.py`` builds and
``cast_wedge.py`` casts them like the light's own). Without them the cells on the two sides
of such an event were one cell (a box through the plane of a tilted light, the other box's
edge passing over a cut vertex). EEE events with a cut edge are not generated (a known
limitation).

A face counts as cut when its vertices lie more than ``tol`` on both sides of the plane,
the rule of the wedge finder's clipping (``wedges.py``).
"""

from __future__ import annotations

import numpy as np

from ..scene import Scene
from ..visibility import light_frame

__all__ = ["light_cut", "LightCut"]


class LightCut:
    """The cut's features inside the light: ``vertices`` ``[(tag, point)]`` (VE pivots) and
    ``edges`` ``[(tag, (2, 3) segment)]`` (EV light segments)."""

    def __init__(self, vertices, edges):
        self.vertices = vertices
        self.edges = edges


def _clip_to_light(p, q, L2):
    """Parameters ``(t0, t1, edge0, edge1)`` of the part of segment ``p q`` (2D, light
    frame) inside the convex light polygon ``L2`` (CCW), with the light edge each end lies
    on (-1: inside); ``None`` when it misses."""
    t0, t1, e0, e1 = 0.0, 1.0, -1, -1
    d = q - p
    k = len(L2)
    for i in range(k):
        a, b = L2[i], L2[(i + 1) % k]
        ed = b - a
        # inside: cross(ed, x - a) >= 0
        num = ed[0] * (p[1] - a[1]) - ed[1] * (p[0] - a[0])
        den = ed[0] * d[1] - ed[1] * d[0]
        if den == 0.0:
            if num < 0.0:
                return None
            continue
        t = -num / den
        if den > 0.0:  # entering
            if t > t0:
                t0, e0 = t, i
        else:
            if t < t1:
                t1, e1 = t, i
        if t0 >= t1:
            return None
    return t0, t1, e0, e1


def light_cut(scene: Scene, tol: float) -> LightCut:
    """The cut of every occluder by the light's plane, inside the light (module docstring)."""
    light = scene.light
    dL = light.offset
    # the light's vertices run counter-clockwise about its (Newell) normal, so in this
    # frame (u x v = nL) the polygon is CCW, as the clipping needs
    (o, u, v, nL), L2 = light_frame(light)
    verts: dict = {}
    edges = []
    for m, mesh in scene.occluders():
        if not mesh.face_count:
            continue
        h = mesh.vertices @ nL - dL
        if not (h.max() > tol and h.min() < -tol):
            continue
        off, idx = mesh.face_offsets.tolist(), mesh.face_indices.tolist()
        normals = mesh.face_normals()
        for f in range(mesh.face_count):
            fv = idx[off[f]:off[f + 1]]
            hf = h[fv]
            if not (hf.max() > tol and hf.min() < -tol):
                continue
            # the crossings of the face's boundary with the plane, along the cut line
            cross = []
            for j in range(len(fv)):
                a, b = fv[j], fv[(j + 1) % len(fv)]
                ha, hb = float(h[a]), float(h[b])
                if (ha > tol and hb < -tol) or (ha < -tol and hb > tol):
                    X = mesh.vertices[a] + (ha / (ha - hb)) * (mesh.vertices[b] - mesh.vertices[a])
                    cross.append(((min(a, b), max(a, b)), X))
            if len(cross) < 2:
                continue
            line = np.cross(normals[f], nL)
            cross.sort(key=lambda c: float(c[1] @ line))
            for (ea, A), (eb, B) in zip(cross[0::2], cross[1::2]):
                p = np.array([(A - o) @ u, (A - o) @ v])
                q = np.array([(B - o) @ u, (B - o) @ v])
                got = _clip_to_light(p, q, L2)
                if got is None:
                    continue
                t0, t1, e0, e1 = got
                if (t1 - t0) * np.linalg.norm(B - A) <= tol:
                    continue
                P0, P1 = A + t0 * (B - A), A + t1 * (B - A)
                edges.append((("cut-edge", int(m), int(f)), np.array([P0, P1])))
                for t, e, edge_key, X in ((t0, e0, ea, A), (t1, e1, eb, B)):
                    if e < 0:
                        verts[("cut-vertex", int(m), *map(int, edge_key))] = X
                    else:
                        verts[("cut-light", int(m), int(f), int(e))] = A + t * (B - A)
    return LightCut(sorted(verts.items()), edges)



def cut_point(scene: Scene, tag: tuple):
    """The point of a cut vertex tag (``("cut-vertex", m, a, b)``: where edge ``ab`` crosses
    the light's plane; ``("cut-light", m, f, i)``: where face ``f``'s plane crosses light
    edge ``i``), or ``None`` for another tag."""
    light = scene.light
    nL, dL = light.normal, light.offset
    if tag[0] == "cut-vertex":
        V = scene.meshes[int(tag[1])].vertices
        A, B = V[int(tag[2])], V[int(tag[3])]
        ha, hb = float(A @ nL - dL), float(B @ nL - dL)
        return A + (ha / (ha - hb)) * (B - A) if ha != hb else None
    if tag[0] == "cut-light":
        mesh = scene.meshes[int(tag[1])]
        n = mesh.face_normals()[int(tag[2])]
        c = float(n @ mesh.face_points(int(tag[2])).mean(axis=0))
        k = len(light.vertices)
        a, b = light.vertices[int(tag[3])], light.vertices[(int(tag[3]) + 1) % k]
        den = float(n @ (b - a))
        return a + ((c - float(n @ a)) / den) * (b - a) if den != 0.0 else None
    return None
