# SPDX-License-Identifier: GPL-3.0-or-later
"""Read Blender data into the Blender-free scene model (:mod:`core.scene`).

Everything Blender-specific about the input is decided here:

* **Meshes** are the evaluated meshes (modifiers applied, via the depsgraph) in world
  space: ``x_world = M @ x_local`` in float64 from Blender's float32 local coordinates.
  Face and corner order is Blender's, so face ``f`` / corner ``e`` of a core mesh is face
  ``f`` / corner ``e`` of the Blender mesh. With a negative-determinant matrix (mirroring
  scale) the world-space winding of a face is therefore reversed relative to its normal;
  core treats occluders as two-sided and never uses receiver winding (receiver normals
  are passed explicitly), so this is harmless.
* **Receiver normals** are Blender's corner normals (``Mesh.corner_normals``) mapped by
  the inverse transpose of ``M`` and normalised. For flat-shaded faces this is the face
  normal, for smooth-shaded faces the smooth (vertex) normal, and custom split normals
  are honoured -- i.e. the normal Blender shades with. The inverse transpose keeps normals
  on the correct side under negative scale.
* **The light** is an AREA light; its polygon is built in world space and ordered
  counter-clockwise seen from the lit side (the side of the light's local -Z axis).

Refusals raise :class:`addon.errors.DMError` with a one-line message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.scene import Light, Mesh, Scene, SceneError
from .errors import DMError
from .properties import is_excluded

#: A face is planar when every corner lies within this fraction of the face's size of
#: its mean plane (plus float32 rounding of the coordinates, see :func:`nonplanar_faces`).
PLANARITY_TOLERANCE = 1e-5
_FLOAT32_EPS = 2.0**-23

# data_type -> (foreach field, components, numpy dtype)
ATTRIBUTE_FIELDS = {
    "FLOAT": ("value", 1, np.float32),
    "INT": ("value", 1, np.int32),
    "BOOLEAN": ("value", 1, bool),
    "INT8": ("value", 1, np.int32),
    "FLOAT2": ("vector", 2, np.float32),
    "FLOAT_VECTOR": ("vector", 3, np.float32),
    "FLOAT_COLOR": ("color", 4, np.float32),
    "BYTE_COLOR": ("color_srgb", 4, np.float32),
    "QUATERNION": ("value", 4, np.float32),
    "FLOAT4X4": ("value", 16, np.float32),
    "INT16_2D": ("value", 2, np.int32),
    "INT32_2D": ("value", 2, np.int32),
}
#: Attribute types written as weighted sums; all others take the heaviest corner's value.
INTERPOLABLE = {"FLOAT", "FLOAT2", "FLOAT_VECTOR", "FLOAT_COLOR", "BYTE_COLOR"}


@dataclass
class AttributeData:
    name: str
    domain: str
    data_type: str
    values: np.ndarray  # (count, components)


@dataclass
class MeshSnapshot:
    """Everything needed from one evaluated mesh object, copied out of Blender so the
    result can be written later even if the scene changed meanwhile."""

    object_name: str
    matrix: np.ndarray  # (4, 4) float64 world matrix
    vertices: np.ndarray  # (V, 3) float32 local coordinates, exactly as Blender stores them
    face_offsets: np.ndarray  # (F + 1,) int64
    face_indices: np.ndarray  # (C,) int64 corner -> vertex
    edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    corner_normals: np.ndarray | None = None  # (C, 3) float32 local
    attributes: list = field(default_factory=list)
    materials: list = field(default_factory=list)
    slot_links: list = field(default_factory=list)  # [(link, material)] per object slot
    uv_active: str | None = None
    uv_render: str | None = None
    collections: list = field(default_factory=list)  # collection names; None = scene collection
    parent: tuple | None = None  # (parent object name, parent_type, parent_bone, matrix_parent_inverse, matrix_basis)

    @property
    def face_count(self) -> int:
        return len(self.face_offsets) - 1

    @property
    def corner_count(self) -> int:
        return len(self.face_indices)

    def world_vertices(self) -> np.ndarray:
        return to_world(self.matrix, self.vertices)

    def world_normals(self, local_normals: np.ndarray) -> np.ndarray:
        return normals_to_world(self.matrix, local_normals)


def to_world(matrix: np.ndarray, points) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return p @ matrix[:3, :3].T + matrix[:3, 3]


def normals_to_world(matrix: np.ndarray, normals) -> np.ndarray:
    """Map local normals by the inverse transpose of the 3x3 part and normalise."""
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    it = np.linalg.inv(matrix[:3, :3]).T
    w = n @ it.T
    length = np.linalg.norm(w, axis=1)
    ok = length > 0
    w[ok] /= length[ok, None]
    return w


def _np_matrix(m) -> np.ndarray:
    return np.array([list(row) for row in m], dtype=np.float64)


def _foreach(coll, attr, count, comps, dtype):
    buf = np.zeros(count * comps, dtype=dtype)
    if count:
        coll.foreach_get(attr, buf)
    return buf.reshape(count, comps) if comps > 1 else buf.reshape(count, 1)


def _collection_key(coll):
    """Name of a collection in ``bpy.data.collections``; None for a scene's master collection."""
    import bpy

    found = bpy.data.collections.get(coll.name)
    return coll.name if found is not None and found == coll else None


def snapshot_object(obj, depsgraph, *, full: bool = True) -> MeshSnapshot:
    """Copy the evaluated mesh of ``obj`` (modifiers applied). ``full`` also copies the
    attributes, normals, materials and UV settings needed to write an output copy."""
    eval_obj = obj.evaluated_get(depsgraph)
    me = eval_obj.to_mesh()
    try:
        V, F, C, E = len(me.vertices), len(me.polygons), len(me.loops), len(me.edges)
        verts = _foreach(me.vertices, "co", V, 3, np.float32)
        starts = _foreach(me.polygons, "loop_start", F, 1, np.int32).ravel().astype(np.int64)
        totals = _foreach(me.polygons, "loop_total", F, 1, np.int32).ravel().astype(np.int64)
        corner_verts = _foreach(me.loops, "vertex_index", C, 1, np.int32).ravel().astype(np.int64)
        # Blender keeps corners of a face contiguous, but not necessarily in face order.
        order = np.concatenate([np.arange(s, s + t) for s, t in zip(starts, totals)]) if F else np.zeros(0, np.int64)
        offsets = np.zeros(F + 1, dtype=np.int64)
        offsets[1:] = np.cumsum(totals)
        snap = MeshSnapshot(
            object_name=obj.name,
            matrix=_np_matrix(eval_obj.matrix_world),
            vertices=verts,
            face_offsets=offsets,
            face_indices=corner_verts[order],
        )
        if not full:
            return snap
        if not np.array_equal(order, np.arange(C)):
            raise DMError(f"'{obj.name}': unexpected corner order in the evaluated mesh")
        snap.edges = _foreach(me.edges, "vertices", E, 2, np.int32).astype(np.int64)
        snap.corner_normals = _foreach(me.corner_normals, "vector", C, 3, np.float32)
        counts = {"POINT": V, "EDGE": E, "FACE": F, "CORNER": C}
        for a in me.attributes:
            if a.is_internal or a.name == "position" or a.data_type not in ATTRIBUTE_FIELDS:
                continue
            if a.domain not in counts:
                continue
            fld, comps, dtype = ATTRIBUTE_FIELDS[a.data_type]
            vals = _foreach(a.data, fld, counts[a.domain], comps, dtype)
            snap.attributes.append(AttributeData(a.name, a.domain, a.data_type, vals))
        # The evaluated mesh points at evaluated copies; keep the original datablocks.
        snap.materials = [m.original if m is not None else None for m in me.materials]
        snap.collections = [_collection_key(c) for c in obj.users_collection]
        if obj.parent is not None:
            snap.parent = (obj.parent.name, obj.parent_type, obj.parent_bone,
                           obj.matrix_parent_inverse.copy(), obj.matrix_basis.copy())
        snap.slot_links = [(s.link, s.material) for s in obj.material_slots]
        if me.uv_layers.active is not None:
            snap.uv_active = me.uv_layers.active.name
        for uv in me.uv_layers:
            if uv.active_render:
                snap.uv_render = uv.name
        return snap
    finally:
        eval_obj.to_mesh_clear()


def nonplanar_faces(snap: MeshSnapshot) -> np.ndarray:
    """Indices of faces with more than three corners that are not planar.

    Planarity is affine-invariant, so it is tested on the local float32 coordinates. A
    face is planar when every corner lies within ``PLANARITY_TOLERANCE * size`` of the
    plane through the corner centroid with the Newell normal, where ``size`` is the face's
    bounding-box diagonal, plus ``8 * 2**-23 * max|coordinate|`` for float32 rounding.
    """
    off = snap.face_offsets
    sizes = np.diff(off)
    if not np.any(sizes > 3):
        return np.zeros(0, dtype=np.int64)
    v = snap.vertices.astype(np.float64)[snap.face_indices]
    starts = off[:-1]
    nxt = np.arange(len(v)) + 1
    nxt[off[1:] - 1] = starts
    w = v[nxt]
    newell = np.add.reduceat(np.cross(v, w), starts, axis=0)
    length = np.linalg.norm(newell, axis=1)
    n = np.zeros_like(newell)
    ok = length > 0
    n[ok] = newell[ok] / length[ok, None]
    centroid = np.add.reduceat(v, starts, axis=0) / sizes[:, None]
    face_of_corner = np.repeat(np.arange(len(sizes)), sizes)
    dist = np.abs(np.einsum("ij,ij->i", v - centroid[face_of_corner], n[face_of_corner]))
    maxdist = np.maximum.reduceat(dist, starts)
    diag = np.linalg.norm(np.maximum.reduceat(v, starts, axis=0) - np.minimum.reduceat(v, starts, axis=0), axis=1)
    mag = np.maximum.reduceat(np.max(np.abs(v), axis=1), starts)
    tol = PLANARITY_TOLERANCE * diag + 8.0 * _FLOAT32_EPS * mag
    bad = (sizes > 3) & ok & (maxdist > tol)
    return np.nonzero(bad)[0]


def _triangulated_faces(obj, depsgraph, snap: MeshSnapshot, faces: np.ndarray):
    """CSR faces of ``snap`` with the given faces replaced by Blender's own triangulation
    (what the renderer draws for a non-planar n-gon)."""
    eval_obj = obj.evaluated_get(depsgraph)
    me = eval_obj.to_mesh()
    try:
        me.calc_loop_triangles()
        T = len(me.loop_triangles)
        tri_verts = _foreach(me.loop_triangles, "vertices", T, 3, np.int32).astype(np.int64)
        tri_face = _foreach(me.loop_triangles, "polygon_index", T, 1, np.int32).ravel()
    finally:
        eval_obj.to_mesh_clear()
    bad = np.zeros(snap.face_count, dtype=bool)
    bad[faces] = True
    out = [list(snap.face_indices[snap.face_offsets[f] : snap.face_offsets[f + 1]]) for f in np.nonzero(~bad)[0]]
    out += [list(t) for t, f in zip(tri_verts, tri_face) if bad[f]]
    return out


# --------------------------------------------------------------------------- light


def light_polygon_local(data, segments: int):
    """Local-space polygon of an area light (z = 0), ordered so its Newell normal is the
    local -Z axis, and the true local area of the light shape.

    SQUARE and RECTANGLE are exact. DISK and ELLIPSE become a regular ``segments``-gon
    (the ellipse's affine image of a regular polygon) scaled to the same area as the
    ellipse: circumradius ``r * sqrt(2 pi / (n sin(2 pi / n)))``. The emitted power is then
    unchanged (the radiance uses the true area, which the polygon has) and only the
    outline differs from what Cycles samples: for n = 32 the vertices lie 0.32 % of the
    radius outside the circle and the edge midpoints 0.16 % inside it.

    Effect on unoccluded E/pi for a receiver parallel to a disk of radius r (measured
    against the closed-form disk form factor, n = 32): below 3e-6 relative at heights
    >= r, 9e-6 at 0.5 r, and up to 4e-3 at 0.1 r just below the rim; it falls as ~1/n^4
    away from the rim (n = 64: 1.5e-7 at height r, 7e-5 at 0.1 r). In penumbrae the
    shadow outline follows the polygon, so shadow boundaries can move by up to ~0.3 % of
    r times (receiver-occluder distance / occluder-light distance).
    """
    shape = data.shape
    sx = float(data.size)
    sy = float(data.size_y) if shape in {"RECTANGLE", "ELLIPSE"} else sx
    if sx <= 0 or sy <= 0:
        raise DMError(f"Light '{data.name}' has zero size")
    if shape in {"SQUARE", "RECTANGLE"}:
        hx, hy = sx / 2, sy / 2
        # Clockwise seen from +Z, so counter-clockwise seen from the lit side (-Z).
        pts = [(-hx, -hy), (-hx, hy), (hx, hy), (hx, -hy)]
        return np.array([(x, y, 0.0) for x, y in pts]), sx * sy
    if shape in {"DISK", "ELLIPSE"}:
        n = int(segments)
        if n < 3:
            raise DMError("Disk segments must be at least 3")
        k = math.sqrt(2.0 * math.pi / (n * math.sin(2.0 * math.pi / n)))
        theta = -2.0 * math.pi * np.arange(n) / n
        pts = np.stack([k * sx / 2 * np.cos(theta), k * sy / 2 * np.sin(theta), np.zeros(n)], axis=1)
        return pts, math.pi * sx * sy / 4.0
    raise DMError(f"Light '{data.name}' has an unsupported shape {shape}")


def film_exposure(scene) -> float:
    cycles = getattr(scene, "cycles", None)
    return float(getattr(cycles, "film_exposure", 1.0)) if cycles is not None else 1.0


def check_light_object(obj) -> None:
    """Refuse anything but an AREA light with spread 180 degrees."""
    if obj is None or obj.type != "LIGHT":
        raise DMError("No light: make an area light the active object (or select exactly one light)")
    data = obj.data
    if data.type != "AREA":
        raise DMError(f"Light '{obj.name}' is a {data.type.lower()} light; only area lights are supported")
    if data.spread < math.pi * (1.0 - 1e-6):
        raise DMError(
            f"Light '{obj.name}' has a spread of {math.degrees(data.spread):.1f}\N{DEGREE SIGN}; "
            "only a spread of 180\N{DEGREE SIGN} (a Lambertian emitter) is supported"
        )


def light_from_object(obj, depsgraph, scene, segments: int) -> Light:
    """World-space :class:`core.scene.Light` for an AREA light object.

    Radiance ``L = P / (pi A) * colour * 2**exposure * film_exposure`` with ``A`` the
    world-space area of the true light shape (``size``/``size_y`` times object scale);
    with ``normalize`` off, ``L = P / pi * ...``. ``film_exposure`` is Cycles' film
    exposure (1 when Cycles is absent)."""
    check_light_object(obj)
    eval_obj = obj.evaluated_get(depsgraph)
    data = eval_obj.data
    M = _np_matrix(eval_obj.matrix_world)
    local, local_area = light_polygon_local(data, segments)
    world = to_world(M, local)
    area_scale = float(np.linalg.norm(np.cross(M[:3, 0], M[:3, 1])))
    area = local_area * area_scale
    if not area > 0:
        raise DMError(f"Light '{obj.name}' has zero area (check its scale)")
    emit = M[:3, :3] @ np.array([0.0, 0.0, -1.0])
    try:
        light = Light(world)
        if float(light.normal @ emit) < 0:
            light = Light(world[::-1].copy())
    except SceneError as e:
        raise DMError(f"Light '{obj.name}': {e}") from None
    power = float(data.energy)
    if power < 0:
        raise DMError(f"Light '{obj.name}' has negative power")
    scale = (power / (math.pi * area)) if getattr(data, "normalize", True) else power / math.pi
    scale *= 2.0 ** float(data.exposure) * film_exposure(scene)
    radiance = scale * np.array(data.color, dtype=np.float64)
    return Light(light.vertices, radiance)


# --------------------------------------------------------------------------- selection


def pick_light(active, selected):
    """The active object if it is a light, else the only selected light."""
    if active is not None and active.type == "LIGHT":
        return active
    lights = [o for o in selected if o.type == "LIGHT"]
    if len(lights) == 1:
        return lights[0]
    if len(lights) > 1:
        raise DMError("Several lights are selected: make the area light the active object")
    raise DMError("No light: make an area light the active object (or select exactly one light)")


def pick_receivers(selected):
    recv = [o for o in selected if o.type == "MESH"]
    if not recv:
        raise DMError("No receivers: select the mesh objects that should receive the light")
    return recv


# --------------------------------------------------------------------------- scene


@dataclass
class ReceiverInput:
    obj_name: str
    mesh_id: int  # index in scene.meshes
    snapshot: MeshSnapshot
    read_seconds: float = 0.0


@dataclass
class Prepared:
    scene: Scene
    light_name: str
    receivers: list  # [ReceiverInput]
    occluder_names: list


def occluder_objects(view_layer):
    """Every visible mesh object not excluded by the user. Visible means shown in the
    viewport (``visible_get``) and also able to shadow in a render (not ``hide_render``,
    ``visible_shadow`` on), so the result matches what Cycles would shadow with."""
    return [
        o
        for o in view_layer.objects
        if o.type == "MESH"
        and o.visible_get(view_layer=view_layer)
        and not o.hide_render
        and getattr(o, "visible_shadow", True)
        and not is_excluded(o)
    ]


def prepare(bpy_scene, view_layer, depsgraph, light_obj, receiver_objs, segments: int) -> Prepared:
    """Read the light, the receivers and all occluders into a core :class:`Scene`.

    Refuses (DMError): a non-area light, spread < 180 degrees, no receivers, a receiver
    without faces, a receiver with a non-planar n-gon (named with its face index), and
    coordinates outside the range core supports. Non-manifold meshes are fine: every face
    is an independent polygon (receiving on its front, occluding on both sides).
    Non-planar n-gons of occluders that are not receivers are replaced by Blender's own
    triangulation of them (what the renderer draws).
    """
    import time

    light = light_from_object(light_obj, depsgraph, bpy_scene, segments)
    if not receiver_objs:
        raise DMError("No receivers: select the mesh objects that should receive the light")
    occluders = occluder_objects(view_layer)
    occ_names = {o.name for o in occluders}
    recv_names = [o.name for o in receiver_objs]
    meshes = []
    receivers = []
    try:
        for obj in receiver_objs:
            if obj.type != "MESH":
                raise DMError(f"Receiver '{obj.name}' is not a mesh object")
            t0 = time.perf_counter()
            snap = snapshot_object(obj, depsgraph, full=True)
            if snap.face_count == 0:
                raise DMError(f"Receiver '{obj.name}' has no faces")
            bad = nonplanar_faces(snap)
            if len(bad):
                more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
                raise DMError(
                    f"Receiver '{obj.name}': face {int(bad[0])} is a non-planar n-gon{more}; "
                    "triangulate it or make it planar"
                )
            mesh = Mesh(
                obj.name, snap.world_vertices(), snap.face_offsets, snap.face_indices,
                receiver=True, occluder=obj.name in occ_names,
            )
            receivers.append(ReceiverInput(obj.name, len(meshes), snap, time.perf_counter() - t0))
            meshes.append(mesh)
        for obj in occluders:
            if obj.name in recv_names:
                continue
            snap = snapshot_object(obj, depsgraph, full=False)
            if snap.face_count == 0:
                continue
            bad = nonplanar_faces(snap)
            if len(bad):
                mesh = Mesh.from_faces(obj.name, snap.world_vertices(), _triangulated_faces(obj, depsgraph, snap, bad),
                                       receiver=False, occluder=True)
            else:
                mesh = Mesh(obj.name, snap.world_vertices(), snap.face_offsets, snap.face_indices,
                            receiver=False, occluder=True)
            meshes.append(mesh)
    except SceneError as e:
        raise DMError(str(e)) from None
    return Prepared(Scene(light, meshes), light_obj.name, receivers, sorted(occ_names))
