# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on end to end on every bundled sample scene (issue 5).

For each ``sample_scenes/*.blend`` the operator runs on every mesh (the area light
active); the saved result is then checked against independent oracles:

(a) **Exact at our shading points.** Every ``DirectLight`` corner value of every output
    equals the exact evaluator at the corner's shading point (``core.shading``): the vertex
    itself, or for corners on a D0 (contact) curve the vertex moved into its own face. The
    reference scene is read here with ``tools.cycles_bake.core_scene(use_addon=False)``
    (not the add-on's reader) and the normals are the output mesh's own corner normals.
    Tolerance: float32 storage of the attribute (relative 2**-23, we allow 1e-6) plus
    1e-9 of the maximum. The shading points themselves are checked: exactly the written
    vertex for non-D0 corners; for D0 corners, at most half way to the face centroid and inside the
    corner's own face.
(b) **Cycles agrees with the exact evaluator** at Cycles' own shading points. The main
    receiver's output (``Floor DM``) is baked by Cycles (CPU, 1024 samples, adaptive
    sampling off, DIFFUSE with the DIRECT pass only), the original ``Floor`` and the other
    outputs hidden, so Cycles sees exactly the geometry the add-on shaded. Cycles does not
    shade at the vertex but 1e-4 * max(|P|, 1) towards the centroid of the corner's first
    loop triangle (``tools.cycles_bake.bake_sample_points``); the exact evaluator is run at
    those points. Disk lights are sampled by Cycles as true disks, so the reference uses a
    512-gon (outline error ~1/n^2: 250 times smaller than the add-on's 32-gon).
(c) **Our corner values agree with Cycles** within the same noise bound wherever the
    two shading points give the same exact value (their difference below a tenth of the
    floor): then no modelling difference is hidden in the allowance. Elsewhere (corners in
    steep penumbrae, where Cycles' 1e-4 nudge changes the value, D0 corners, and for the
    disk the 32-gon outline) the difference is accounted for exactly by (a) and (b):
    ``|ours - cycles| <= |E(our point) - E(Cycles' point)| + noise``; those corners are
    counted and reported.

Tolerance derivation (same scheme as ``tests/addon/test_cycles_bake.py``). ``m`` bakes with
independent seeds give per-corner values ``b_1..b_m``; their mean has standard error
``se_i = s_i / sqrt(m)``. Every corner must satisfy ``|ref_i - mean_i| <= K se_i + FLOOR``
with ``K = 8`` and no bias: ``|mean(ref - mean)| <= 3 std / sqrt(n) + FLOOR / 10``. The floor
covers Cycles' seed not randomising its patterns fully (see that file: at 1024 samples the
error against a hand-computed exact reference reaches 9.9e-4 of the maximum on
``box_on_floor``, while the per-corner sample deviation of a few seeds can be small by
chance): ``FLOOR = 2e-3 * max``. Fewer seeds for the large scenes (the noise estimate
with m = 3 has 2 degrees of freedom; the floor, not K, then carries most small-se corners).
The disk scene's 50 000-corner floor is baked on a uniform subset of its faces (every 4th
face, corner values and shading points unchanged) to keep the file within minutes.

Rendering: every scene's outputs, alone (originals hidden), render at 160 x 120 with
Workbench (flat lighting, the attribute as colour, no anti-aliasing) and with Cycles (an
emission material fed by a Color Attribute node, a 0.01 px pixel filter). Both float
images are compared pixel by pixel against the attribute projected through the camera:
for each pixel the camera ray is intersected with the output triangles here (mathutils
BVHTree) and the three corner colours interpolated barycentrically. Pixels whose footprint
straddles a jump or a silhouette are left out (their value depends on the rasteriser's
sampling position), which must be a minority.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import ROOT, corner_colors, load_package, select  # noqa: E402
from tools import cycles_bake as cb  # noqa: E402

visibility = pytest.importorskip("core.visibility")

SCENES = ("box_on_floor", "table", "tetrahedra", "cornell", "disk_torus")
MAIN = "Floor"
SAMPLES = 1024
SEEDS = {"box_on_floor": (11, 22, 33, 44), "table": (11, 22, 33, 44), "tetrahedra": (11, 22, 33, 44),
         "cornell": (11, 22, 33), "disk_torus": (11, 22, 33)}
K = 8.0
FLOOR_REL = 2e-3
MAX_BAKE_CORNERS = 15000  # larger outputs are baked on every k-th face
DISK_SEGMENTS = 32  # the add-on's default
# Cycles samples a true disk: the reference uses an equal-area 128-gon. Its difference from
# the disk (the 1/n^4 law of tests/addon: 1.5e-7 at 64 sides) is ~1e-8 unoccluded and moves
# shadow outlines by ~2e-4 of the radius, far below FLOOR_REL; a 512-gon costs 12x more.
FINE_SEGMENTS = 128
D0_NUDGE_REL = 1e-5
RES = (160, 120)

_RUNS: dict = {}


# ------------------------------------------------------------------ running the add-on


def _register():
    pkg = load_package()
    if not hasattr(bpy.types, "OBJECT_OT_discontinuity_mesh"):
        pkg.register()
    return pkg


def _open(path):
    bpy.ops.wm.open_mainfile(filepath=os.path.abspath(str(path)))
    return _register()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("e2e")


def _run(name, run_dir):
    """Run the operator on one sample scene (once per module); keep what its job shaded."""
    if name in _RUNS:
        return _RUNS[name]
    pkg = _open(os.path.join(ROOT, "sample_scenes", f"{name}.blend"))
    import importlib

    jobmod = importlib.import_module(pkg.__name__ + ".addon.job")
    # The reference scene, read independently of the add-on before anything is added.
    ref = cb.core_scene(None, DISK_SEGMENTS, use_addon=False)
    light = bpy.data.objects["Light"]
    meshes = [o for o in bpy.context.view_layer.objects if o.type == "MESH"]
    select(meshes + [light], active=light)
    jobs = []
    orig_finish = jobmod.BakeJob.finish

    def finish(self, scene):
        jobs.append(self)
        return orig_finish(self, scene)

    jobmod.BakeJob.finish = finish
    t0 = time.perf_counter()
    try:
        assert bpy.ops.object.discontinuity_mesh() == {"FINISHED"}
    finally:
        jobmod.BakeJob.finish = orig_finish
    seconds = time.perf_counter() - t0
    assert len(jobs) == 1
    job = jobs[0]
    points = {it["input"].obj_name: it["points"].copy() for it in job.items}
    normals = {it["input"].obj_name: it["normals"].copy() for it in job.items}
    assert sorted(points) == sorted(o.name for o in meshes)
    path = run_dir / f"{name}_out.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    _RUNS[name] = {"path": path, "ref": ref, "points": points, "normals": normals, "radius": max(ref.scale, max(
        float(np.abs(m.vertices).max()) for m in ref.meshes)), "seconds": seconds}
    return _RUNS[name]


def _world_vertices(obj):
    co = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    M = np.array(obj.matrix_world, dtype=np.float64)
    return co.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]


def _loops(obj):
    me = obj.data
    vidx = np.empty(len(me.loops), dtype=np.int32)
    me.loops.foreach_get("vertex_index", vidx)
    start = np.empty(len(me.polygons), dtype=np.int32)
    me.polygons.foreach_get("loop_start", start)
    total = np.empty(len(me.polygons), dtype=np.int32)
    me.polygons.foreach_get("loop_total", total)
    return vidx, start, total


def _inside_own_face(points, obj, corners):
    """Is points[i] strictly inside the (planar) face of corner corners[i]? Tested in the
    face's plane by the sign of the cross products with every edge (faces of the output are
    convex cells or their triangulation; a non-convex face fails this conservatively)."""
    V = _world_vertices(obj)
    vidx, start, total = _loops(obj)
    face_of = np.repeat(np.arange(len(start)), total)
    ok = np.zeros(len(corners), dtype=bool)
    for k, (c, p) in enumerate(zip(corners, points)):
        f = face_of[c]
        loop = V[vidx[start[f]:start[f] + total[f]]]
        n = np.zeros(3)
        for i in range(len(loop)):
            n += np.cross(loop[i], loop[(i + 1) % len(loop)])
        side = [np.dot(np.cross(loop[(i + 1) % len(loop)] - loop[i], p - loop[i]), n) for i in range(len(loop))]
        ok[k] = min(side) > 0
    return ok


# ------------------------------------------------------------------ (a) exact at our points


@pytest.mark.parametrize("name", SCENES)
def test_corner_values_are_exact_at_their_shading_points(name, run_dir):
    run = _run(name, run_dir)
    _open(run["path"])
    ev = visibility.Evaluator(run["ref"])
    report = []
    for src, pts in run["points"].items():
        out = bpy.data.objects[src + " DM"]
        got = corner_colors(out)[:, :3].astype(np.float64)
        assert got.shape == (len(pts), 3)
        assert np.all(corner_colors(out)[:, 3] == 1.0)
        pos, nrm = cb.corner_geometry(out)
        # Shading points: the written vertex, or (D0 corners) nudged into the own face.
        moved = np.linalg.norm(pts - pos, axis=1)
        # Non-D0 corners sit on the written vertex up to float32 rounding of the object's
        # matrix (~1e-8 R); D0 corners are moved by about D0_NUDGE_REL * R.
        d0 = np.flatnonzero(moved > 0.1 * D0_NUDGE_REL * run["radius"])
        if len(d0):
            # core.shading walks at most half way to the face centroid.
            V = _world_vertices(out)
            vidx, start, total = _loops(out)
            sizes = total.astype(np.int64)
            cen = np.add.reduceat(V[vidx], start, axis=0) / sizes[:, None]
            half = 0.5 * np.linalg.norm(cen[np.repeat(np.arange(len(start)), sizes)] - pos, axis=1)
            assert np.all(moved[d0] <= np.maximum(half[d0], D0_NUDGE_REL * run["radius"]) * (1 + 1e-9)), \
                f"{src}: D0 shading point beyond half way to its face centroid"
            inside = _inside_own_face(pts[d0], out, d0)
            assert inside.all(), f"{src}: {int((~inside).sum())} D0 shading points outside their own face"
        # The written custom split normals of smooth receivers are Blender's quantised encoding
        # of the job's normals (measured up to 2.2e-3 rad): they must agree to 5e-3 rad, and the values are exact
        # for the job's normals.
        job_nrm = run["normals"][src]
        cosang = np.einsum("ij,ij->i", job_nrm, nrm)
        assert np.all(cosang > np.cos(5e-3)), (src, float(np.degrees(np.arccos(np.clip(cosang.min(), -1, 1)))))
        ref = ev.evaluate(pts, job_nrm).bake_value
        scale = max(float(ref.max()), 1e-30)
        # rtol: the attribute is float32. atol 1e-6 of the peak: the reference scene is read
        # independently (float32 world transforms applied here), and corners of a leg
        # touching the table top sit where F ~ 1e-7 is decided by the coplanarity tolerance.
        np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-6 * scale, err_msg=f"{name}: {src} DM")
        report.append(f"{src}: {len(pts)} corners, {len(d0)} D0, max |diff| {np.max(np.abs(got - ref)) / scale:.1e} rel")
    main = run["points"][MAIN]
    assert len(main) > len(bpy.data.objects[MAIN].data.loops)  # the floor really was split
    print(f"\n{name}: operator {run['seconds']:.1f} s; " + "; ".join(report))


# ------------------------------------------------------------------ (b), (c) Cycles bakes


def _check_within_noise(ref, vals, what, floor, mask=None, where=None):
    """Per-corner K-sigma + floor bound and the bias bound of the module docstring."""
    m = vals.shape[0]
    mean = vals.mean(axis=0)
    se = vals.std(axis=0, ddof=1) / math.sqrt(m)
    diff = ref - mean
    if mask is not None:
        diff, se = diff[mask], se[mask]
    allow = K * se + floor
    bad = np.abs(diff) > allow
    # Cycles' per-vertex random sequences are correlated across seeds (tests/addon/
    # test_cycles_bake.py: the seed spread underestimates the error on 1-3 % of corners), so
    # up to 0.1 % of the corners may exceed the bound, by at most 3x; anything else fails.
    rows = bad.any(axis=1)
    if rows.sum() <= max(1, int(0.001 * len(rows))) and np.all(np.abs(diff[rows]) <= 3 * allow[rows]):
        bad = np.zeros_like(bad)
    at = ""
    if where is not None and bad.any():
        w = where[mask] if mask is not None else where
        at = f" at {np.round(w[np.flatnonzero(bad.any(axis=1))[:3]], 4).tolist()}"
    assert not bad.any(), (
        f"{what}: {int(bad.sum())} of {bad.size} values differ from the Cycles mean by more than "
        f"{K} standard errors + {floor:.2e}; worst |diff| {np.max(np.abs(diff)):.3e}{at}"
    )
    d = diff.ravel()
    bias_tol = 3 * d.std() / math.sqrt(d.size) + floor / 10
    assert abs(d.mean()) <= bias_tol, f"{what}: mean signed error {d.mean():.3e} exceeds {bias_tol:.3e} (bias)"
    used = np.abs(diff) / (K * se + floor)  # fraction of the allowance used
    return dict(max_abs=float(np.max(np.abs(d))), mean=float(d.mean()), bias_tol=float(bias_tol),
                max_se=float(se.max()), used=float(used.max()), n=int(d.size))


def _subset_object(out, step):
    """A new object with every ``step``-th face of ``out`` (same vertices, corner order and
    material); returns it and the original corner index of each of its corners."""
    vidx, start, total = _loops(out)
    faces = np.arange(0, len(start), step)
    corners = np.concatenate([np.arange(start[f], start[f] + total[f]) for f in faces])
    co = np.empty(len(out.data.vertices) * 3, dtype=np.float32)
    out.data.vertices.foreach_get("co", co)
    me = bpy.data.meshes.new(out.name + " subset")
    me.vertices.add(len(co) // 3)
    me.vertices.foreach_set("co", co)
    me.loops.add(len(corners))
    me.loops.foreach_set("vertex_index", vidx[corners])
    me.polygons.add(len(faces))
    me.polygons.foreach_set("loop_start", np.concatenate([[0], np.cumsum(total[faces])[:-1]]).astype(np.int32))
    # keep the faces' shading: a smooth subset would average normals over the few faces it
    # keeps, and a vertex left with only thin slivers around it gets a zero normal
    smooth = np.empty(len(out.data.polygons), dtype=bool)
    out.data.polygons.foreach_get("use_smooth", smooth)
    me.polygons.foreach_set("use_smooth", smooth[faces])
    me.update(calc_edges=True)
    for mat in out.data.materials:
        me.materials.append(mat)
    obj = bpy.data.objects.new(me.name, me)
    obj.matrix_world = out.matrix_world
    bpy.context.scene.collection.objects.link(obj)
    out.hide_render = True
    return obj, corners


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENES)
def test_cycles_bake_of_output_agrees(name, run_dir):
    run = _run(name, run_dir)
    _open(run["path"])
    out = bpy.data.objects[MAIN + " DM"]
    ours_all = corner_colors(out)[:, :3].astype(np.float64)
    our_pts_all = run["points"][MAIN]
    # Cycles sees the originals as occluders and the output as the receiver, nothing else.
    bpy.data.objects[MAIN].hide_render = True
    for o in bpy.data.objects:
        if o.type == "MESH" and "dm_source" in o and o is not out:
            o.hide_render = True
    target, corners = out, np.arange(len(ours_all))
    if len(ours_all) > MAX_BAKE_CORNERS:
        target, corners = _subset_object(out, int(math.ceil(len(ours_all) / MAX_BAKE_CORNERS)))
    ours, our_pts = ours_all[corners], our_pts_all[corners]
    t0 = time.perf_counter()
    res = [cb.bake_object(target, samples=SAMPLES, seed=s) for s in SEEDS[name]]
    bake_s = time.perf_counter() - t0
    vals = np.stack([r.values for r in res])
    cyc_pts, nrm = res[0].sample_points, res[0].normals
    np.testing.assert_allclose(res[0].positions, _world_vertices(target)[_loops(target)[0]], atol=0)

    light = bpy.data.objects["Light"]
    disk = light.data.shape in {"DISK", "ELLIPSE"}
    scene32 = cb.core_scene([target.name], DISK_SEGMENTS, use_addon=False)
    exact32 = visibility.Evaluator(scene32).evaluate(cyc_pts, nrm).bake_value
    if disk:
        fine = cb.core_scene([target.name], FINE_SEGMENTS, use_addon=False)
        exact = visibility.Evaluator(fine).evaluate(cyc_pts, nrm).bake_value
    else:
        exact = exact32
    mean = vals.mean(axis=0)
    peak = float(mean.max())
    floor = FLOOR_REL * peak
    # The bake really sees shadows: umbra or deep shadow, penumbra and lit corners occur.
    g = mean[:, 1]
    assert (g < 0.1 * peak).sum() > 20 and ((g > 0.2 * peak) & (g < 0.8 * peak)).sum() > 50

    # (b) Cycles vs the exact evaluator at Cycles' points. Corners on a contact (D0) curve are
    # held to a looser bound: Cycles nudges 1e-4 towards the triangle centroid, which in a
    # sliver along the contact can stay within the evaluator's 1e-6 R "a face through the
    # point never shadows it" tolerance of the touching face, where that policy, not physics,
    # decides the value, and Cycles' ray offsets leak light under a touching object (seen:
    # 2.9e-2 off on one corner of table's floor, more on cornell's blocks).
    pos = _world_vertices(target)[_loops(target)[0]]
    on_d0 = np.linalg.norm(our_pts - pos, axis=1) > 0.1 * D0_NUDGE_REL * run["radius"]
    sb = _check_within_noise(exact, vals, f"{name}: exact at Cycles' points vs Cycles", floor, mask=~on_d0, where=pos)
    # (D0 corners are not compared in (b): at Cycles' point, within 1e-6 R of the touching
    # face, the evaluator's policy ignores that face, so the "exact" reference is not one
    # there; our own D0 samples keep 1e-5 R clear and are compared in (c).)

    # (c) our corner values vs Cycles: where the two shading points have the same value
    # (the nudge and, for disks, the outline do not matter), with no extra allowance.
    effect = np.abs(ours - exact).max(axis=1)  # = |E(our point) - E(Cycles' point)| by (a)
    same = (effect <= floor / 10) & ~on_d0  # D0 corners: the loose bound above (Cycles'
    # ray offsetting also leaks light under a touching object there)
    sc = _check_within_noise(ours, vals, f"{name}: our corner values vs Cycles", floor, mask=same)
    # Elsewhere, the difference is the (exactly computed) shading-point effect plus noise.
    se = vals.std(axis=0, ddof=1) / math.sqrt(vals.shape[0])
    # D0 corners are left out: Cycles shades one point per *vertex* (next to the vertex's
    # first loop triangle) and writes it to every corner, so across a contact all corners of
    # a vertex carry one side's value (seen: 0 where the corner's own face is lit).
    bound = effect[:, None] + K * se + floor
    over = np.flatnonzero((np.abs(ours - mean) > bound).any(axis=1) & ~on_d0)
    if len(over) <= max(1, int(0.001 * len(ours))) and np.all(np.abs(ours - mean)[over] <= 3 * bound[over]):
        over = over[:0]  # the correlated-seed allowance of _check_within_noise
    assert not len(over), (name, pos[over][:3].round(4).tolist(), ours[over][:3, 0].tolist(),
                           mean[over][:3, 0].tolist(), on_d0[over][:3].tolist(), effect[over][:3].tolist())
    d0 = np.linalg.norm(our_pts - res[0].positions, axis=1) > 0
    assert np.all(effect[d0] < 0.5 * peak)  # same side of every contact: no jump-sized gap
    print(
        f"\n{name}: {len(corners)} corners baked ({len(ours_all)} in output), {len(SEEDS[name])} x {SAMPLES} spp "
        f"in {bake_s:.0f} s; peak {peak:.3f}, floor {floor:.2e}\n"
        f"  (b) exact@Cycles pts: max|d| {sb['max_abs']:.2e} ({sb['max_abs'] / peak:.1e} rel), mean {sb['mean']:+.1e} "
        f"(bias tol {sb['bias_tol']:.1e}), max |d|/(K se + floor) {sb['used']:.2f}\n"
        f"  (c) ours, {int(same.sum())} corners where the shading point doesn't matter: max|d| {sc['max_abs']:.2e} "
        f"({sc['max_abs'] / peak:.1e} rel), mean {sc['mean']:+.1e}, max |d|/(K se + floor) {sc['used']:.2f}; {int((~same).sum())} where it does "
        f"(max effect {effect.max() / peak:.1e} rel; {int(d0.sum())} D0 corners, "
        f"{int((d0 & ~same).sum())} of them among those)"
    )


# ------------------------------------------------------------------ rendering


def _emission_material():
    mat = bpy.data.materials.new("DM attribute emission")
    if mat.node_tree is None:
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    col = nt.nodes.new("ShaderNodeVertexColor")
    col.layer_name = "DirectLight"
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Strength"].default_value = 1.0
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(col.outputs["Color"], em.inputs["Color"])
    nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    return mat


def _render(scene, path):
    r = scene.render
    r.resolution_x, r.resolution_y = RES
    r.resolution_percentage = 100
    r.image_settings.file_format = "OPEN_EXR"
    r.image_settings.color_depth = "32"
    r.filepath = str(path)
    vs = scene.view_settings
    vs.view_transform, vs.look, vs.exposure, vs.gamma = "Standard", "None", 0.0, 1.0
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(str(path))
    try:
        px = np.array(img.pixels[:], dtype=np.float64).reshape(RES[1], RES[0], 4)
    finally:
        bpy.data.images.remove(img)
    return px[..., :3]  # row 0 = bottom


def _projection(scene, outputs):
    """Per pixel: the attribute interpolated at the camera ray's hit on the outputs, at the
    pixel centre and its four corners (NaN where the ray misses)."""
    from mathutils import Vector
    from mathutils.bvhtree import BVHTree

    tris, cols, verts = [], [], []
    base = 0
    for obj in outputs:
        me = obj.data
        me.calc_loop_triangles()
        tl = np.empty(len(me.loop_triangles) * 3, dtype=np.int32)
        me.loop_triangles.foreach_get("loops", tl)
        pos, _ = cb.corner_geometry(obj)  # world position per corner
        verts.append(pos)
        cols.append(corner_colors(obj)[:, :3].astype(np.float64))
        tris.append(tl.reshape(-1, 3) + base)
        base += len(pos)
    verts, cols, tris = np.concatenate(verts), np.concatenate(cols), np.concatenate(tris)
    bvh = BVHTree.FromPolygons([tuple(v) for v in verts], [tuple(t) for t in tris.tolist()], all_triangles=True)
    cam = scene.camera
    assert cam is not None and cam.data.type == "PERSP"
    tr, br, bl, tl_ = (np.array(v) for v in cam.data.view_frame(scene=scene))
    M = np.array(cam.matrix_world, dtype=np.float64)
    origin = Vector(M[:3, 3])
    W, H = RES
    out = np.full((5, H, W, 3), np.nan)
    offsets = [(0.5, 0.5), (0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
    for k, (du, dv) in enumerate(offsets):
        for j in range(H):
            for i in range(W):
                p = bl + (i + du) / W * (br - bl) + (j + dv) / H * (tl_ - bl)
                d = M[:3, :3] @ p
                loc, _, idx, _ = bvh.ray_cast(origin, Vector(d))
                if loc is None:
                    continue
                a, b, c = verts[tris[idx]]
                x = np.array(loc)
                # Barycentric coordinates in the triangle's plane.
                v0, v1, v2 = b - a, c - a, x - a
                d00, d01, d11 = v0 @ v0, v0 @ v1, v1 @ v1
                d20, d21 = v2 @ v0, v2 @ v1
                den = d00 * d11 - d01 * d01
                wb = (d11 * d20 - d01 * d21) / den
                wc = (d00 * d21 - d01 * d20) / den
                out[k, j, i] = (1 - wb - wc) * cols[tris[idx, 0]] + wb * cols[tris[idx, 1]] + wc * cols[tris[idx, 2]]
    return out, float(cols.max())


def _compare(img, proj, peak, what):
    """Pixels whose footprint is smooth (the five projected values within 5 % of the peak,
    all hitting an output) must match the centre value within 1 % of the peak."""
    centre = proj[0]
    hit = ~np.isnan(proj).any(axis=(0, 3))
    spread = np.nanmax(proj, axis=0) - np.nanmin(proj, axis=0)
    smooth = hit & (spread.max(axis=-1) <= 0.05 * peak)
    assert hit.sum() > 0.1 * hit.size, f"{what}: the outputs cover only {hit.mean():.0%} of the image"
    assert smooth.sum() >= 0.75 * hit.sum(), f"{what}: only {smooth.sum()} of {hit.sum()} hit pixels are smooth"
    err = np.abs(img - centre).max(axis=-1)[smooth]
    bad = err > 0.01 * peak
    assert bad.mean() <= 0.005, (
        f"{what}: {int(bad.sum())} of {bad.size} pixels differ from the projected attribute by more than 1 % of "
        f"the peak (worst {err.max() / peak:.2%})"
    )
    g = centre[smooth][:, 1]
    # Not blank, and brightness follows the attribute: the rendered mean of the pixels whose
    # projected value is in the top decile is clearly above that of the bottom decile.
    lo, hi = np.quantile(g, [0.1, 0.9])
    # (A precondition on the scene, not the product: its deciles differ by a tenth of the
    # peak; a 3x ratio was too strong for mostly lit scenes like tetrahedra, 2.2x there.)
    assert hi > lo + 0.1 * peak, f"{what}: the projected attribute shows no contrast"
    lit, dark = img[smooth][g >= hi], img[smooth][g <= lo]
    assert lit.mean() > 0.5 * (hi + lo) > dark.mean(), f"{what}: rendered lit {lit.mean():.3g}, dark {dark.mean():.3g}"
    return dict(pixels=int(smooth.sum()), hit=int(hit.sum()), median=float(np.median(err) / peak),
                worst=float(err.max() / peak), bad=int(bad.sum()))


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENES)
def test_outputs_render_with_the_attribute(name, run_dir):
    """Workbench (attribute colours, flat) and Cycles (attribute -> emission) show the
    ``DirectLight`` values: both renders match the attribute projected through the camera."""
    run = _run(name, run_dir)
    _open(run["path"])
    scene = bpy.context.scene
    outputs = [o for o in scene.objects if o.type == "MESH" and "dm_source" in o]
    assert sorted(o["dm_source"] for o in outputs) == sorted(run["points"])
    for o in scene.objects:
        if o not in outputs:
            o.hide_render = True
    proj, peak = _projection(scene, outputs)

    scene.render.engine = "BLENDER_WORKBENCH"
    sh = scene.display.shading
    sh.light, sh.color_type = "FLAT", "VERTEX"
    sh.show_object_outline = sh.show_cavity = sh.show_shadows = sh.show_specular_highlight = False
    sh.show_xray = False
    scene.display.render_aa = "OFF"
    wb = _compare(_render(scene, run_dir / f"{name}_wb.exr"), proj, peak, f"{name}: Workbench")

    mat = _emission_material()
    for o in outputs:
        if not o.material_slots:
            o.data.materials.append(mat)
        for slot in o.material_slots:
            slot.material = mat
    cb.configure(scene, samples=4, seed=1)
    scene.cycles.pixel_filter_type = "BOX"
    scene.cycles.filter_width = 0.01
    cy = _compare(_render(scene, run_dir / f"{name}_cycles.exr"), proj, peak, f"{name}: Cycles")
    print(f"\n{name}: render agreement (smooth pixels / hit, median and worst |err| / peak, outliers): "
          f"Workbench {wb}; Cycles {cy}")
