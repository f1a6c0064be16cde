# SPDX-License-Identifier: GPL-3.0-or-later
"""Write an output mesh from a :class:`core.subdivision.Subdivision` of a snapshot.

* Vertices that are original vertices keep their local float32 coordinates bit for bit;
  new vertices come from their world positions through the inverse world matrix.
* Every attribute is carried over: CORNER attributes are interpolated with the
  subdivision's per-corner weights (weighted sums for float types, the heaviest corner's
  value otherwise), FACE attributes (``material_index``, ``sharp_face``, ...) come from
  the origin face, POINT attributes from the origin vertex (new vertices: weighted over
  the origin face's vertices), EDGE attributes from the original edge joining the same
  two original vertices (edges made by splitting get default values).
* Materials, object material-slot links and the active/render UV map are kept.
* The result is stored as the CORNER-domain FLOAT_COLOR attribute ``DirectLight``
  (alpha 1), which becomes the active and the render colour attribute.
"""

from __future__ import annotations

import bpy
import numpy as np

from .read_scene import ATTRIBUTE_FIELDS, INTERPOLABLE, MeshSnapshot, to_world

ATTRIBUTE_NAME = "DirectLight"


def _source_corners(snap: MeshSnapshot, sub) -> np.ndarray:
    """Global original corner index of every weight entry."""
    owner_face = np.repeat(sub.face_origin[sub.corner_face()], np.diff(sub.weight_offsets))
    return snap.face_offsets[owner_face] + sub.weight_corner


def interpolate_corners(values: np.ndarray, snap, sub, interpolable: bool, src=None) -> np.ndarray:
    """(C_out, k) corner values from original corner values (C_in, k)."""
    src = _source_corners(snap, sub) if src is None else src
    if interpolable:
        w = sub.weight_value[:, None]
        out = np.add.reduceat(values[src].astype(np.float64) * w, sub.weight_offsets[:-1], axis=0)
        return out.astype(values.dtype)
    off = sub.weight_offsets
    pick = np.empty(sub.corner_count, dtype=np.int64)
    for c in range(sub.corner_count):
        a, b = off[c], off[c + 1]
        pick[c] = src[a + int(np.argmax(sub.weight_value[a:b]))]
    return values[pick]


def output_corner_normals(snap: MeshSnapshot, sub) -> np.ndarray:
    """Local (unnormalised) corner normals of the output corners."""
    return interpolate_corners(snap.corner_normals.astype(np.float64), snap, sub, True)


def output_local_positions(snap: MeshSnapshot, sub) -> np.ndarray:
    vo = sub.vertex_origin
    co = np.empty((len(vo), 3), dtype=np.float32)
    keep = vo >= 0
    co[keep] = snap.vertices[vo[keep]]
    if np.any(~keep):
        minv = np.linalg.inv(snap.matrix)
        p = np.asarray(sub.vertex_position, dtype=np.float64)[~keep]
        co[~keep] = (p @ minv[:3, :3].T + minv[:3, 3]).astype(np.float32)
    return co


def output_world_positions(snap: MeshSnapshot, sub) -> np.ndarray:
    """World positions of the output vertices as Blender will store them: their float32
    local coordinates (originals exactly as read, new vertices rounded as written) mapped
    by the world matrix in float64. Shading these points makes every corner value exact
    for the vertex as written, which matters next to contacts, where the irradiance
    gradient grows like 1/distance and float32 rounding alone moves values by ~1e-4."""
    return to_world(snap.matrix, output_local_positions(snap, sub))


def _point_values(a, snap, sub, src):
    vo = sub.vertex_origin
    keep = vo >= 0
    out = np.zeros((len(vo),) + a.values.shape[1:], dtype=a.values.dtype)
    out[keep] = a.values[vo[keep]]
    if np.any(~keep):
        # A new vertex takes the weights of the first output corner that uses it.
        corner_vals = interpolate_corners(a.values[snap.face_indices], snap, sub, a.data_type in INTERPOLABLE, src)
        # Assigning in reverse order leaves the first corner of each vertex.
        first = np.full(len(vo), -1, dtype=np.int64)
        first[sub.face_indices[::-1]] = np.arange(sub.corner_count)[::-1]
        new = np.nonzero(~keep & (first >= 0))[0]
        out[new] = corner_vals[first[new]]
    return out


def _edge_values(a, snap, sub, out_edges):
    n = len(snap.vertices) + 1
    orig = snap.edges
    key_in = np.minimum(orig[:, 0], orig[:, 1]) * n + np.maximum(orig[:, 0], orig[:, 1])
    lookup = dict(zip(key_in.tolist(), range(len(orig))))
    vo = sub.vertex_origin
    out = np.zeros((len(out_edges),) + a.values.shape[1:], dtype=a.values.dtype)
    for i, (u, v) in enumerate(out_edges):
        ou, ov = vo[u], vo[v]
        if ou < 0 or ov < 0:
            continue
        j = lookup.get(min(ou, ov) * n + max(ou, ov))
        if j is not None:
            out[i] = a.values[j]
    return out


def _set_attribute(me, name, domain, data_type, values) -> None:
    fld = ATTRIBUTE_FIELDS[data_type][0]
    attr = me.attributes.get(name)
    if attr is None or attr.domain != domain or attr.data_type != data_type:
        if attr is not None:
            me.attributes.remove(attr)
        attr = me.attributes.new(name, data_type, domain)
    attr.data.foreach_set(fld, np.ascontiguousarray(values).ravel())


def build_mesh(snap: MeshSnapshot, sub, colors: np.ndarray, name: str):
    """A new ``bpy.types.Mesh`` for ``sub`` with ``colors`` ((C_out, 3), linear RGB per
    output corner) in the ``DirectLight`` attribute. Returns (mesh, warnings)."""
    warnings = []
    co = output_local_positions(snap, sub)
    me = bpy.data.meshes.new(name)
    try:
        V, F, C = len(co), sub.face_count, sub.corner_count
        me.vertices.add(V)
        me.vertices.foreach_set("co", co.ravel())
        vo = sub.vertex_origin
        inv = np.full(len(snap.vertices), -1, dtype=np.int64)
        inv[vo[vo >= 0]] = np.nonzero(vo >= 0)[0]
        kept = inv[snap.edges] if len(snap.edges) else np.zeros((0, 2), np.int64)
        kept = kept[np.all(kept >= 0, axis=1)] if len(kept) else kept
        me.edges.add(len(kept))
        me.edges.foreach_set("vertices", kept.astype(np.int32).ravel())
        me.loops.add(C)
        me.loops.foreach_set("vertex_index", sub.face_indices.astype(np.int32))
        me.polygons.add(F)
        me.polygons.foreach_set("loop_start", sub.face_offsets[:-1].astype(np.int32))
        me.update(calc_edges=True)
        E = len(me.edges)
        out_edges = np.zeros(E * 2, dtype=np.int32)
        me.edges.foreach_get("vertices", out_edges)
        out_edges = out_edges.reshape(E, 2).astype(np.int64)

        src = _source_corners(snap, sub)
        for a in snap.attributes:
            if a.name == ATTRIBUTE_NAME:
                continue
            if a.domain == "CORNER":
                vals = interpolate_corners(a.values, snap, sub, a.data_type in INTERPOLABLE, src)
            elif a.domain == "FACE":
                vals = a.values[sub.face_origin]
            elif a.domain == "POINT":
                vals = _point_values(a, snap, sub, src)
            elif a.domain == "EDGE":
                vals = _edge_values(a, snap, sub, out_edges)
            else:
                continue
            try:
                _set_attribute(me, a.name, a.domain, a.data_type, vals)
            except (RuntimeError, TypeError, ValueError) as e:
                warnings.append(f"attribute '{a.name}' not copied: {e}")

        for m in snap.materials:
            me.materials.append(m)
        if snap.uv_active and snap.uv_active in me.uv_layers:
            me.uv_layers.active = me.uv_layers[snap.uv_active]
        if snap.uv_render and snap.uv_render in me.uv_layers:
            me.uv_layers[snap.uv_render].active_render = True

        _keep_shading_normals(me, snap, sub, co)

        rgba = np.ones((C, 4), dtype=np.float32)
        rgba[:, :3] = colors
        col = me.color_attributes.new(ATTRIBUTE_NAME, "FLOAT_COLOR", "CORNER")
        col.data.foreach_set("color", rgba.ravel())
        set_active_render_color(me, ATTRIBUTE_NAME)
        me.update()
    except BaseException:
        bpy.data.meshes.remove(me)
        raise
    return me, warnings


def _keep_shading_normals(me, snap, sub, co) -> None:
    """Smooth (or custom) shading survives the split: a new vertex inside a smooth face would
    otherwise get that face's flat normal from Blender, and the corners would no longer be
    shaded with the normals their values were computed for (``output_corner_normals``).
    Where any corner normal differs from its face's normal, the interpolated normals are
    written as custom split normals."""
    nrm = output_corner_normals(snap, sub)
    length = np.linalg.norm(nrm, axis=1)
    if not len(nrm) or np.any(length == 0):
        return
    nrm = nrm / length[:, None]
    P = np.asarray(co, dtype=np.float64)[sub.face_indices]
    nxt = np.arange(len(P)) + 1
    nxt[sub.face_offsets[1:] - 1] = sub.face_offsets[:-1]
    fn = np.add.reduceat(np.cross(P, P[nxt]), sub.face_offsets[:-1], axis=0)
    fl = np.linalg.norm(fn, axis=1)
    fl[fl == 0] = 1.0
    fn = (fn / fl[:, None])[sub.corner_face()]
    if np.all(np.abs(np.einsum("ij,ij->i", nrm, fn)) > 1 - 1e-9):
        return  # flat shading: Blender's own normals are these
    me.normals_split_custom_set(nrm.astype(np.float32).tolist())


def set_active_render_color(me, name: str) -> None:
    ca = me.color_attributes
    ca.active_color = ca[name]
    ca.active_color_name = name
    names = [c.name for c in ca]
    ca.render_color_index = names.index(name)
