# SPDX-License-Identifier: GPL-3.0-or-later
"""Reading the area light (shapes, world transform, units) and the job's chunking,
cancellation and clean-up."""

from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import add_area_light, add_plane, scene_fingerprint, select  # noqa: E402


def read_light(obj, segments=32):
    from discontinuity_mesh.addon.read_scene import light_from_object

    return light_from_object(obj, bpy.context.evaluated_depsgraph_get(), bpy.context.scene, segments)


@pytest.mark.parametrize("shape, size, size_y, area", [
    ("SQUARE", 2.0, None, 4.0),
    ("RECTANGLE", 2.0, 0.5, 1.0),
    ("DISK", 2.0, None, math.pi),
    ("ELLIPSE", 2.0, 0.5, math.pi * 0.25),
])
def test_shapes_area_and_radiance(empty_scene, dm, shape, size, size_y, area):
    obj = add_area_light(shape=shape, size=size, size_y=size_y, energy=40.0, scale=(1.5, 2.0, 1.0))
    light = read_light(obj, segments=24)
    A = area * 3.0  # object scale 1.5 x 2
    assert light.area == pytest.approx(A, rel=1e-12)  # same-area polygon for disks
    np.testing.assert_allclose(light.radiance, 40.0 / (math.pi * A), rtol=1e-12)
    assert len(light.vertices) == (24 if shape in {"DISK", "ELLIPSE"} else 4)
    np.testing.assert_allclose(light.normal, (0, 0, -1), atol=1e-12)


def test_disk_polygon_is_regular_and_area_preserving(empty_scene, dm):
    n, r = 32, 0.5
    obj = add_area_light(shape="DISK", size=2 * r, location=(0, 0, 0))
    v = read_light(obj, segments=n).vertices
    R = np.linalg.norm(v[:, :2], axis=1)
    # Regular n-gon of area pi r^2: (n/2) R^2 sin(2 pi / n) = pi r^2.
    expected_R = r * math.sqrt(2 * math.pi / (n * math.sin(2 * math.pi / n)))
    np.testing.assert_allclose(R, expected_R, rtol=1e-12)
    assert expected_R / r - 1 == pytest.approx(0.00322, abs=1e-5)  # documented: 0.32 % outside
    assert 1 - expected_R * math.cos(math.pi / n) / r == pytest.approx(0.00160, abs=1e-5)  # 0.16 % inside


def test_world_transform_and_mirroring(empty_scene, dm):
    """Rotated, mirrored light: polygon in world space, emitting along M @ (0, 0, -1)."""
    obj = add_area_light(shape="RECTANGLE", size=2.0, size_y=1.0, location=(1, 2, 3),
                         rotation=(0.5, -0.3, 1.1), scale=(-1, 1, 1))
    bpy.context.view_layer.update()
    M = np.array(obj.matrix_world, dtype=np.float64)
    light = read_light(obj)
    emit = M[:3, :3] @ (0, 0, -1)
    np.testing.assert_allclose(light.normal, emit / np.linalg.norm(emit), atol=1e-12)
    np.testing.assert_allclose(light.centroid, (1, 2, 3), atol=1e-12)
    local = np.array([[-1, -0.5, 0], [-1, 0.5, 0], [1, 0.5, 0], [1, -0.5, 0]])
    world = local @ M[:3, :3].T + M[:3, 3]
    got = {tuple(np.round(p, 9)) for p in light.vertices}
    assert got == {tuple(np.round(p, 9)) for p in world}


def test_film_exposure_and_colour(empty_scene, dm):
    obj = add_area_light(energy=10.0, color=(1.0, 0.5, 0.0), exposure=-1.0)
    empty_scene.cycles.film_exposure = 3.0
    np.testing.assert_allclose(read_light(obj).radiance, 10 / math.pi * 0.5 * 3 * np.array([1, 0.5, 0]), rtol=1e-6)


def _scene_two_floors():
    light = add_area_light(location=(0, 0, 2), energy=100)
    a = add_plane("A", 1.0)
    b = add_plane("B", 1.0, location=(3, 0, 0))
    select([a, b, light], active=light)
    return light, a, b


def _start(light, receivers, chunk_size):
    from discontinuity_mesh.addon import job as jobmod

    return jobmod.start(bpy.context.scene, bpy.context.view_layer, bpy.context.evaluated_depsgraph_get(),
                        light, receivers, 32, chunk_size=chunk_size)


def test_chunks_and_progress(empty_scene, dm):
    light, a, b = _scene_two_floors()
    job = _start(light, [a, b], chunk_size=3)
    seen = []
    job.run(progress=lambda done, total: seen.append((done, total)))
    assert seen[-1] == (8, 8) and all(t == 8 for _, t in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
    ref = _start(light, [a, b], chunk_size=1000)
    ref.run()
    for x, y in zip(job.items, ref.items):
        np.testing.assert_array_equal(x["values"], y["values"])


def test_one_evaluation_per_distinct_point_and_the_same_value_at_every_corner(empty_scene, dm):
    """The job evaluates each distinct (shading point, normal) once (the corners around a
    vertex share both) and gives every corner the value the evaluator gives that corner
    alone."""
    from conftest import add_box

    light = add_area_light(location=(0, 0, 2), energy=100)
    floor = add_plane("Floor", 2.0)
    box = add_box("Box", lo=(-0.3, -0.3, 0.4), hi=(0.3, 0.3, 0.8))
    select([floor, box, light], active=light)
    job = _start(light, [floor, box], chunk_size=64)
    job.run()
    corners = sum(len(it["points"]) for it in job.items)
    assert job.total == sum(len(np.unique(np.hstack([it["points"], it["normals"]]), axis=0)) for it in job.items)
    assert job.total < 0.6 * corners
    for it in job.items:
        one = np.array([job.evaluator.evaluate(p[None], n[None]).bake_value[0]
                        for p, n in zip(it["points"], it["normals"])])
        np.testing.assert_array_equal(it["values"], one)


def test_cancel_leaves_scene_unchanged(empty_scene, dm):
    """A cancelled run (the modal operator's Esc drops the job) changes nothing."""
    light, a, b = _scene_two_floors()
    before = scene_fingerprint()
    job = _start(light, [a, b], chunk_size=2)
    assert not job.step()
    assert 0 < job.done < job.total
    del job
    assert scene_fingerprint() == before


def test_failed_write_removes_everything(empty_scene, dm, monkeypatch):
    from discontinuity_mesh.addon import job as jobmod
    from discontinuity_mesh.addon.errors import DMError

    light, a, b = _scene_two_floors()
    before = scene_fingerprint()
    job = _start(light, [a, b], chunk_size=100)
    job.run()
    real = jobmod.build_mesh
    calls = []

    def flaky(*args, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("disk full")
        return real(*args, **kw)

    monkeypatch.setattr(jobmod, "build_mesh", flaky)
    with pytest.raises(DMError, match="nothing was changed"):
        job.finish(bpy.context.scene)
    assert scene_fingerprint() == before
