# SPDX-License-Identifier: GPL-3.0-or-later
"""The operator end to end, in-process with the bpy module.

Oracles: the hand-derived form factor of a parallel rectangle (units, to 1e-9), and the
core Evaluator fed with world geometry computed here independently of the add-on (face
normals by Newell's formula from world positions, smooth normals as the average of the
adjacent face normals, the light polygon written down from the light's parameters).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import (  # noqa: E402
    add_area_light,
    add_box,
    add_mesh,
    add_plane,
    corner_colors,
    scene_fingerprint,
    select,
)
from core.scene import Light, Mesh, Scene  # noqa: E402


def corner_ff(a, b):
    """Form factor from a point (normal towards the light) to an a x b rectangle parallel
    to its tangent plane at unit height, the point below one corner of the rectangle
    (a, b in units of the height). Derived from Lambert's contour integral over the four
    edges; two edges pass over the foot point and contribute 0. Odd in a and in b."""
    sa, sb = np.sqrt(1 + a * a), np.sqrt(1 + b * b)
    return (a / sa * np.arctan(b / sa) + b / sb * np.arctan(a / sb)) / (2 * np.pi)


def parallel_rect_ff(px, py, x0, x1, y0, y1, h):
    """Inclusion-exclusion over the four corner rectangles."""
    f = lambda x, y: corner_ff((x - px) / h, (y - py) / h)  # noqa: E731
    return f(x1, y1) - f(x0, y1) - f(x1, y0) + f(x0, y0)


def world_corners(obj):
    """(points, flat normals) per corner, computed here from the object's data."""
    me = obj.data
    M = np.array(obj.matrix_world, dtype=np.float64)
    co = np.array([tuple(v.co) for v in me.vertices], dtype=np.float64)
    w = co @ M[:3, :3].T + M[:3, 3]
    pts, nrm = [], []
    flip = -1.0 if np.linalg.det(M[:3, :3]) < 0 else 1.0
    for p in me.polygons:
        vi = list(p.vertices)
        loop = w[vi]
        n = np.zeros(3)
        for i in range(len(loop)):
            n += np.cross(loop[i], loop[(i + 1) % len(loop)])
        n = flip * n / np.linalg.norm(n)
        for v in vi:
            pts.append(w[v])
            nrm.append(n)
    return np.array(pts), np.array(nrm)


def core_mesh(obj, receiver=False):
    me = obj.data
    M = np.array(obj.matrix_world, dtype=np.float64)
    co = np.array([tuple(v.co) for v in me.vertices], dtype=np.float64)
    w = co @ M[:3, :3].T + M[:3, 3]
    return Mesh.from_faces(obj.name, w, [list(p.vertices) for p in me.polygons], receiver=receiver)


def square_light(center, half, radiance):
    """Horizontal square light emitting downwards: CCW seen from below."""
    cx, cy, cz = center
    v = [(cx - half, cy - half, cz), (cx - half, cy + half, cz), (cx + half, cy + half, cz), (cx + half, cy - half, cz)]
    return Light(np.array(v), radiance)


def run(**kw):
    return bpy.ops.object.discontinuity_mesh(**kw)


# ----------------------------------------------------------------------------- units


@pytest.mark.parametrize(
    "normalize, exposure, color, film",
    [(True, 0.0, (1, 1, 1), 1.0), (False, 0.0, (1, 1, 1), 1.0), (True, 1.5, (1.0, 0.5, 0.25), 2.0)],
)
def test_units_parallel_rectangle_closed_form(empty_scene, dm, normalize, exposure, color, film):
    """Unoccluded floor under a parallel RECTANGLE light with object scale: E/pi = L*F
    with L = P/(pi A) (A = world area) or P/pi, times colour, 2**exposure, film exposure."""
    from discontinuity_mesh.addon import job as jobmod

    P, sx, sy, scale_x, h = 250.0, 2.0, 1.0, 1.5, 1.5
    light = add_area_light(location=(0.25, -0.5, h), scale=(scale_x, 1, 1), shape="RECTANGLE", size=sx, size_y=sy,
                           energy=P, color=color, exposure=exposure, normalize=normalize)
    empty_scene.cycles.film_exposure = film
    # A 4x4 grid of quads; all coordinates are exact in float32.
    n = 5
    xs = np.linspace(-2, 2, n)
    verts = [(x, y, 0.0) for y in xs for x in xs]
    faces = [(j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i) for j in range(n - 1) for i in range(n - 1)]
    floor = add_mesh("Floor", verts, faces)
    select([floor, light], active=light)

    A = sx * scale_x * sy
    L = (P / (math.pi * A) if normalize else P / math.pi) * np.array(color) * 2.0**exposure * film
    pts, _ = world_corners(floor)
    hx, hy = sx * scale_x / 2, sy / 2
    F = parallel_rect_ff(pts[:, 0], pts[:, 1], 0.25 - hx, 0.25 + hx, -0.5 - hy, -0.5 + hy, h)
    expected = F[:, None] * L[None, :]

    job = jobmod.start(empty_scene, bpy.context.view_layer, bpy.context.evaluated_depsgraph_get(), light, [floor], 32)
    job.run()
    got = job.items[0]["values"]
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=0)

    assert run() == {"FINISHED"}
    stored = corner_colors(bpy.data.objects["Floor DM"])
    np.testing.assert_allclose(stored[:, :3], expected, rtol=2**-23, atol=0)
    assert np.all(stored[:, 3] == 1.0)


# ----------------------------------------------------------------------------- output


def _decorated_receiver():
    """A floor in a child collection, with a material, two UV maps and custom
    corner/face/point attributes, plus an Array modifier (2 copies)."""
    coll = bpy.data.collections.new("Props")
    bpy.context.scene.collection.children.link(coll)
    floor = add_plane("Floor", 1.0, collection=coll)
    me = floor.data
    mat = bpy.data.materials.new("FloorMat")
    me.materials.append(mat)
    uv1 = me.uv_layers.new(name="UVA")
    uv2 = me.uv_layers.new(name="UVB")
    uv1.data.foreach_set("uv", np.array([0, 0, 1, 0, 1, 1, 0, 1], dtype=np.float32))
    uv2.data.foreach_set("uv", np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8], dtype=np.float32))
    me.uv_layers.active = uv2
    uv1.active_render = True
    a = me.attributes.new("wear", "FLOAT", "CORNER")
    a.data.foreach_set("value", np.array([0.5, 1.5, 2.5, 3.5], dtype=np.float32))
    b = me.attributes.new("tag", "INT", "FACE")
    b.data.foreach_set("value", np.array([7], dtype=np.int32))
    c = me.attributes.new("heat", "FLOAT", "POINT")
    c.data.foreach_set("value", np.array([1, 2, 3, 4], dtype=np.float32))
    mod = floor.modifiers.new("Array", "ARRAY")
    mod.count = 2
    return floor, coll, mat


def test_output_object_attribute_and_originals_untouched(empty_scene, dm):
    light = add_area_light(location=(0, 0, 2), energy=100)
    floor, coll, mat = _decorated_receiver()
    before = scene_fingerprint()
    select([floor, light], active=light)
    assert run() == {"FINISHED"}

    out = bpy.data.objects["Floor DM"]
    me = out.data
    # Same collections, transform, materials; the evaluated mesh (Array applied: 2 quads).
    assert [c.name for c in out.users_collection] == ["Props"]
    assert np.allclose(np.array(out.matrix_world), np.array(floor.matrix_world))
    assert list(me.materials) == [mat]
    assert len(me.polygons) == 2 and len(me.vertices) == 8
    assert out.modifiers[:] == []
    # The attribute: CORNER, FLOAT_COLOR, named DirectLight, active and render colour.
    attr = me.attributes["DirectLight"]
    assert (attr.domain, attr.data_type) == ("CORNER", "FLOAT_COLOR")
    ca = me.color_attributes
    assert ca.active_color_name == "DirectLight" and ca.active_color.name == "DirectLight"
    assert ca[ca.render_color_index].name == "DirectLight"
    # UV maps and custom attributes copied exactly, active/render UV kept.
    eval_me = floor.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh()
    try:
        for name in ("UVA", "UVB"):
            a = np.array([tuple(d.uv) for d in eval_me.uv_layers[name].data])
            b = np.array([tuple(d.uv) for d in me.uv_layers[name].data])
            assert np.array_equal(a, b)
        for name in ("wear", "tag", "heat"):
            a = [d.value for d in eval_me.attributes[name].data]
            b = [d.value for d in me.attributes[name].data]
            assert a == b and me.attributes[name].domain == eval_me.attributes[name].domain
        assert [tuple(v.co) for v in me.vertices] == [tuple(v.co) for v in eval_me.vertices]
    finally:
        floor.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh_clear()
    assert me.uv_layers.active.name == "UVB"
    assert me.uv_layers["UVA"].active_render
    # The output never occludes a later run; the original is untouched.
    assert out.dm_exclude_occluder and not floor.dm_exclude_occluder
    after = scene_fingerprint()
    for key in ("vertices", "attributes"):
        for name, value in before[key].items():
            assert after[key][name] == value
    assert floor.modifiers[0].count == 2
    assert sorted(set(after["objects"]) - set(before["objects"])) == ["Floor DM"]


def test_values_match_core_evaluator_with_occluder(empty_scene, dm):
    """Shadowed floor: per-corner values equal the core Evaluator on world geometry
    built independently here (a rotated, translated box casts the shadow)."""
    from core.visibility import Evaluator

    light = add_area_light(location=(0.2, 0.1, 2.0), size=0.8, energy=300)
    n = 9
    xs = np.linspace(-2, 2, n)
    verts = [(x, y, 0.0) for y in xs for x in xs]
    faces = [(j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i) for j in range(n - 1) for i in range(n - 1)]
    floor = add_mesh("Floor", verts, faces)
    box = add_box("Box", location=(0.1, 0.0, 0.3), rotation=(0, 0, 0.4))
    select([floor, light], active=light)
    assert run() == {"FINISHED"}

    scene = Scene(square_light((0.2, 0.1, 2.0), 0.4, 300 / (math.pi * 0.64)), [core_mesh(floor, True), core_mesh(box)])
    out = bpy.data.objects["Floor DM"]
    assert len(out.data.vertices) > len(floor.data.vertices)  # split along the shadow's curves
    pts, nrm = world_corners(out)
    ref = Evaluator(scene).evaluate(pts, nrm).bake_value
    got = corner_colors(out)[:, :3]
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-7 * ref.max())
    assert ref.min() < 0.5 * ref.max()  # the box really shadows some corners


def test_excluded_occluder_casts_no_shadow(empty_scene, dm):
    light = add_area_light(location=(0, 0, 2), energy=100)
    floor = add_plane("Floor", 0.2)
    blocker = add_plane("Blocker", 2.0, z=1.0)
    select([floor, light], active=light)
    assert run() == {"FINISHED"}
    shadowed = corner_colors(bpy.data.objects["Floor DM"])[:, :3]
    blocker.dm_exclude_occluder = True
    assert run() == {"FINISHED"}
    lit = corner_colors(bpy.data.objects["Floor DM.001"])[:, :3]
    assert np.all(lit > 1.0)
    # Fully shadowed up to the evaluator's round-off (light minus occluder).
    assert np.max(np.abs(shadowed)) <= 1e-12 * lit.max()
    # A hidden object does not occlude either.
    blocker.dm_exclude_occluder = False
    blocker.hide_set(True)
    assert run() == {"FINISHED"}
    np.testing.assert_array_equal(corner_colors(bpy.data.objects["Floor DM.002"])[:, :3], lit)
    # Nor does one that cannot shadow in a render.
    blocker.hide_set(False)
    for attr in ("hide_render", "visible_shadow"):
        setattr(blocker, attr, attr == "hide_render")
        assert run() == {"FINISHED"}
        setattr(blocker, attr, attr != "hide_render")
    np.testing.assert_array_equal(corner_colors(bpy.data.objects["Floor DM.003"])[:, :3], lit)
    np.testing.assert_array_equal(corner_colors(bpy.data.objects["Floor DM.004"])[:, :3], lit)
    assert run() == {"FINISHED"}  # restored: shadowed again
    assert np.max(np.abs(corner_colors(bpy.data.objects["Floor DM.005"])[:, :3])) <= 1e-12 * lit.max()


def test_smooth_normals_are_corner_normals(empty_scene, dm):
    """A smooth-shaded roof of two quads meeting at 90 degrees: the corners on the ridge
    use the average of the two face normals; flat shading uses the face normals."""
    from core.visibility import Evaluator

    light = add_area_light(location=(0, 0, 3), size=1.0, energy=100)
    v = [(-1, -1, 0), (0, -1, 1), (0, 1, 1), (-1, 1, 0), (1, -1, 0), (1, 1, 0)]
    f = [(0, 1, 2, 3), (1, 4, 5, 2)]
    results = {}
    for smooth in (False, True):
        roof = add_mesh(f"Roof{int(smooth)}", v, f, smooth=smooth)
        select([roof, light], active=light)
        assert run() == {"FINISHED"}
        results[smooth] = corner_colors(bpy.data.objects[f"Roof{int(smooth)} DM"])[:, :3]
        roof.hide_set(True)
        bpy.data.objects[f"Roof{int(smooth)} DM"].hide_set(True)
    scene = Scene(square_light((0, 0, 3), 0.5, 100 / math.pi), [Mesh.from_faces("r", np.array(v, float), f)])
    s2 = 1 / math.sqrt(2)
    face_n = np.array([(-s2, 0, s2), (s2, 0, s2)])
    corners = [i for face in f for i in face]
    pts = np.array(v, float)[corners]
    flat_n = np.repeat(face_n, 4, axis=0)
    ridge = {1, 2}
    smooth_n = np.array([(0, 0, 1.0) if c in ridge else flat_n[k] for k, c in enumerate(corners)])
    ev = Evaluator(scene)
    np.testing.assert_allclose(results[False], ev.evaluate(pts, flat_n).bake_value, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(results[True], ev.evaluate(pts, smooth_n).bake_value, rtol=1e-6, atol=1e-9)
    assert not np.allclose(results[False], results[True])


def test_negative_scale_keeps_normals_outward(empty_scene, dm):
    """A mirrored (scale -1 in x) floor gets the same light as the unmirrored one, by
    symmetry of the setup; a flipped normal would give 0."""
    light = add_area_light(location=(0, 0, 2), energy=100)
    a = add_plane("A", 1.0)
    b = add_plane("B", 1.0, scale=(-1, 1, 1))
    b.dm_exclude_occluder = a.dm_exclude_occluder = True
    select([a, b, light], active=light)
    assert run() == {"FINISHED"}
    va = corner_colors(bpy.data.objects["A DM"])[:, :3]
    vb = corner_colors(bpy.data.objects["B DM"])[:, :3]
    assert np.all(va > 0)
    # Corner k of B sits at the mirror image of corner k of A; the setup is x-symmetric.
    np.testing.assert_allclose(vb, va, rtol=1e-6)
    assert np.linalg.det(np.array(bpy.data.objects["B DM"].matrix_world)[:3, :3]) < 0


def test_light_emits_along_local_minus_z(empty_scene, dm):
    light = add_area_light(location=(0, 0, 2), rotation=(math.pi, 0, 0), energy=100)  # now emits upwards
    floor = add_plane("Floor", 1.0)
    select([floor, light], active=light)
    assert run() == {"FINISHED"}
    assert np.all(corner_colors(bpy.data.objects["Floor DM"])[:, :3] == 0)


def test_non_manifold_receiver_and_nonplanar_occluder_accepted(empty_scene, dm):
    """Non-manifold receivers are fine (three faces on one edge, a loose edge); a
    non-planar n-gon on a pure occluder is accepted (triangulated as Blender draws it)."""
    light = add_area_light(location=(0, 0, 3), energy=100)
    v = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (5, 5, 5), (6, 5, 5)]
    f = [(0, 1, 2, 3), (0, 4, 1), (0, 1, 5)]
    fin = add_mesh("Fin", v, f)
    fin.data.edges.add(1)
    fin.data.edges[-1].vertices = (6, 7)
    fin.data.update()
    add_mesh("Warped", [(-3, -3, 2), (-2, -3, 2), (-2, -2, 2.3), (-3, -2, 2)], [(0, 1, 2, 3)])
    select([fin, light], active=light)
    assert run() == {"FINISHED"}
    out = bpy.data.objects["Fin DM"].data
    assert len(out.polygons) >= 3 and len(out.vertices) >= 8
    co = [tuple(v.co) for v in out.vertices]
    loose = {(co[e.vertices[0]], co[e.vertices[1]]) for e in out.edges}
    assert ((5, 5, 5), (6, 5, 5)) in loose or ((6, 5, 5), (5, 5, 5)) in loose  # the loose edge is kept


def test_invoke_in_background_runs_straight_through(empty_scene, dm):
    light = add_area_light(location=(0, 0, 2), energy=100)
    floor = add_plane("Floor", 1.0)
    select([floor, light], active=light)
    assert bpy.ops.object.discontinuity_mesh("INVOKE_DEFAULT") == {"FINISHED"}
    assert "Floor DM" in bpy.data.objects


def test_only_selected_light_need_not_be_active(empty_scene, dm):
    light = add_area_light(location=(0, 0, 2), energy=100)
    floor = add_plane("Floor", 1.0)
    select([floor, light], active=floor)
    assert run() == {"FINISHED"}
    assert "Floor DM" in bpy.data.objects


def test_operator_options_and_panels(dm):
    op = bpy.types.OBJECT_OT_discontinuity_mesh
    assert {"REGISTER", "UNDO"} <= set(op.bl_options)
    assert hasattr(bpy.types, "DATA_PT_discontinuity_mesh")
    assert bpy.types.VIEW3D_PT_discontinuity_mesh.bl_category == "Discontinuity Mesh"
    assert bpy.types.DATA_PT_discontinuity_mesh.bl_context == "data"


def disk_ff(h, d, r):
    """Point at height h below a parallel disk of radius r, offset d from its axis
    (normal towards the disk): the classic closed form."""
    return 0.5 * (1 - (h * h + d * d - r * r) / np.sqrt((h * h + d * d + r * r) ** 2 - 4 * r * r * d * d))


def test_disk_light_against_closed_form(empty_scene, dm):
    """DISK light, same-area 32-gon: unoccluded E/pi within the documented 3e-6 of the
    true disk at heights >= r; a coarse 8-gon is visibly worse (the setting is used)."""
    P, r, h = 80.0, 0.5, 1.0
    light = add_area_light(location=(0, 0, h), shape="DISK", size=2 * r, energy=P)
    n = 7
    xs = np.linspace(-1.5, 1.5, n)
    verts = [(x, y, 0.0) for y in xs for x in xs]
    faces = [(j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i) for j in range(n - 1) for i in range(n - 1)]
    grid = add_mesh("Grid", verts, faces)
    select([grid, light], active=light)
    pts, _ = world_corners(grid)
    expected = P / (math.pi * math.pi * r * r) * disk_ff(h, np.hypot(pts[:, 0], pts[:, 1]), r)
    errors = {}
    for segments in (32, 8):
        assert run(disk_segments=segments) == {"FINISHED"}
        got = corner_colors(bpy.data.objects[grid.name + " DM" + ("" if segments == 32 else ".001")])[:, 0]
        errors[segments] = np.max(np.abs(got / expected - 1))
    assert errors[32] < 3e-6
    assert errors[8] > 1e-5


def test_parented_receiver_keeps_world_transform(empty_scene, dm):
    """A receiver under a rotated, non-uniformly scaled parent (a sheared frame): the
    output has exactly the receiver's world matrix, and the values see world geometry."""
    from core.visibility import Evaluator

    parent = bpy.data.objects.new("Rig", None)
    empty_scene.collection.objects.link(parent)
    parent.rotation_euler = (0.0, 0.0, 0.7)
    parent.scale = (2.0, 0.5, 1.0)
    light = add_area_light(location=(0, 0, 2), energy=100)
    floor = add_plane("Floor", 0.5, rotation=(0.0, 0.0, 0.3), location=(0.2, 0.1, 0.0))
    floor.parent = parent
    bpy.context.view_layer.update()
    select([floor, light], active=light)
    assert run() == {"FINISHED"}
    bpy.context.view_layer.update()
    out = bpy.data.objects["Floor DM"]
    np.testing.assert_allclose(np.array(out.matrix_world), np.array(floor.matrix_world), atol=1e-6)
    pts, nrm = world_corners(floor)
    scene = Scene(square_light((0, 0, 2), 0.5, 100 / math.pi), [core_mesh(floor, True)])
    np.testing.assert_allclose(corner_colors(out)[:, :3], Evaluator(scene).evaluate(pts, nrm).bake_value, rtol=1e-6)


def test_output_keeps_a_translated_rotated_receivers_transform(empty_scene, dm):
    """Regression: the output object must sit exactly where the receiver is (a nested list
    assigned to matrix_world is read column-major, which once dropped the translation)."""
    light = add_area_light(location=(0.5, 0.2, 3.0), energy=100)
    floor = add_plane("Floor", 1.0, location=(0.7, -0.3, 0.25), rotation=(0.1, -0.2, 0.3))
    select([floor, light], active=light)
    assert run() == {"FINISHED"}
    out = bpy.data.objects["Floor DM"]
    np.testing.assert_allclose(np.array(out.matrix_world), np.array(floor.matrix_world), atol=1e-6)
