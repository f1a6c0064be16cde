# SPDX-License-Identifier: GPL-3.0-or-later
"""core.subdivision and addon.write_mesh: split faces slot in with every attribute.

A quad is split by hand into a fan of four triangles around a new centre vertex (the
shape a later face-splitting stage produces); the expected attribute values are written
down from the definition (weighted sums, heaviest corner, origin face / vertex).
"""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import add_mesh  # noqa: E402
from core import subdivision  # noqa: E402
from core.scene import Mesh  # noqa: E402


def test_identity_is_consistent():
    m = Mesh.from_faces("m", np.eye(3).tolist() + [[1, 1, 1]], [[0, 1, 2], [0, 2, 3, 1]])
    s = subdivision.identity(m)
    s.validate(np.diff(m.face_offsets), len(m.vertices))
    assert s.face_count == 2 and s.triangle_count == 3
    assert np.array_equal(s.face_indices, m.face_indices)
    assert np.array_equal(s.weight_corner, [0, 1, 2, 0, 1, 2, 3])
    assert np.array_equal(s.dominant_corner(), [0, 1, 2, 0, 1, 2, 3])


def test_validate_rejects_bad_weights():
    m = Mesh.from_faces("m", np.eye(3), [[0, 1, 2]])
    s = subdivision.identity(m)
    s.weight_value = s.weight_value * 0.5
    with pytest.raises(ValueError, match="sum to 1"):
        s.validate([3], 3)
    s = subdivision.identity(m)
    s.weight_corner = s.weight_corner + 1
    with pytest.raises(ValueError, match="outside the origin face"):
        s.validate([3], 3)


def _fan(world_center):
    return subdivision.Subdivision(
        vertex_origin=np.array([0, 1, 2, 3, -1]),
        vertex_position=np.vstack([np.zeros((4, 3)), world_center]),
        face_offsets=np.array([0, 3, 6, 9, 12]),
        face_indices=np.array([0, 1, 4, 1, 2, 4, 2, 3, 4, 3, 0, 4]),
        face_origin=np.zeros(4, dtype=np.int64),
        weight_offsets=np.array([0, 1, 2, 6, 7, 8, 12, 13, 14, 18, 19, 20, 24]),
        weight_corner=np.array([0, 1, 0, 1, 2, 3, 1, 2, 0, 1, 2, 3, 2, 3, 0, 1, 2, 3, 3, 0, 0, 1, 2, 3]),
        weight_value=np.array([1, 1, .25, .25, .25, .25, 1, 1, .25, .25, .25, .25,
                               1, 1, .25, .25, .25, .25, 1, 1, .25, .25, .25, .25]),
    )


def test_split_face_interpolates_every_attribute(empty_scene, dm):
    from discontinuity_mesh.addon.read_scene import snapshot_object
    from discontinuity_mesh.addon.write_mesh import build_mesh

    obj = add_mesh("Q", [(0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0)], [(0, 1, 2, 3)],
                   location=(1, 2, 3), rotation=(0.3, 0.2, 0.1), scale=(1, 2, -1))
    me = obj.data
    me.materials.append(bpy.data.materials.new("M0"))
    me.materials.append(bpy.data.materials.new("M1"))
    me.polygons[0].material_index = 1
    me.polygons[0].use_smooth = False
    uv = me.uv_layers.new(name="UVMap")
    uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float32)
    uv.data.foreach_set("uv", uvs.ravel())
    ids = me.attributes.new("ids", "INT", "CORNER")
    ids.data.foreach_set("value", np.array([10, 20, 30, 40], dtype=np.int32))
    heat = me.attributes.new("heat", "FLOAT", "POINT")
    heat.data.foreach_set("value", np.array([1, 2, 3, 6], dtype=np.float32))
    col = me.color_attributes.new("Paint", "BYTE_COLOR", "CORNER")
    paint_in = np.array([[0.0, 0.2, 0.6, 1.0], [0.4, 0.2, 0.6, 1.0], [0.8, 0.2, 0.6, 1.0], [0.4, 0.6, 0.2, 1.0]])
    col.data.foreach_set("color_srgb", paint_in.astype(np.float32).ravel())
    me.update()

    dg = bpy.context.evaluated_depsgraph_get()
    snap = snapshot_object(obj, dg)
    M = np.array(obj.matrix_world, dtype=np.float64)
    center_world = M[:3, :3] @ np.array([1.0, 1.0, 0.0]) + M[:3, 3]
    sub = _fan(center_world)
    sub.validate(np.diff(snap.face_offsets), len(snap.vertices))
    colors = np.arange(36, dtype=np.float64).reshape(12, 3) / 36
    out, warnings = build_mesh(snap, sub, colors, "Q split")
    try:
        assert warnings == []
        assert not out.validate(verbose=False)  # nothing needed fixing
        assert len(out.vertices) == 5 and len(out.polygons) == 4 and len(out.edges) == 8
        co = np.array([tuple(v.co) for v in out.vertices])
        assert np.array_equal(co[:4], [tuple(v.co) for v in me.vertices])  # bit-exact
        np.testing.assert_allclose(co[4], (1, 1, 0), atol=1e-6)
        assert [p.material_index for p in out.polygons] == [1] * 4
        assert [p.use_smooth for p in out.polygons] == [False] * 4
        assert [m.name for m in out.materials] == ["M0", "M1"]
        got_uv = np.array([tuple(d.uv) for d in out.uv_layers["UVMap"].data])
        centre = uvs.mean(axis=0)
        exp_uv = np.array([uvs[0], uvs[1], centre, uvs[1], uvs[2], centre, uvs[2], uvs[3], centre, uvs[3], uvs[0], centre])
        np.testing.assert_allclose(got_uv, exp_uv, atol=1e-7)
        # Integers take the heaviest corner; on a tie (the centre) the first listed, corner 0.
        assert [d.value for d in out.attributes["ids"].data] == [10, 20, 10, 20, 30, 10, 30, 40, 10, 40, 10, 10]
        assert [d.value for d in out.attributes["heat"].data] == [1, 2, 3, 6, 3.0]
        paint = np.array([tuple(d.color_srgb) for d in out.color_attributes["Paint"].data])
        np.testing.assert_allclose(paint[[0, 1, 4, 7]], paint_in, atol=0.5 / 255)  # corners keep their bytes
        np.testing.assert_allclose(paint[[2, 5, 8, 11]], [paint_in.mean(axis=0)] * 4, atol=1 / 255)
        dl = np.array([tuple(d.color) for d in out.attributes["DirectLight"].data])
        np.testing.assert_allclose(dl[:, :3], colors, rtol=1e-7)
        assert np.all(dl[:, 3] == 1)
        assert out.color_attributes.active_color_name == "DirectLight"
    finally:
        bpy.data.meshes.remove(out)
