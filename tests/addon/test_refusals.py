# SPDX-License-Identifier: GPL-3.0-or-later
"""Every refusal: a clear one-line message, and the scene exactly as it was."""

from __future__ import annotations

import math

import pytest

bpy = pytest.importorskip("bpy")

from conftest import add_area_light, add_mesh, add_plane, scene_fingerprint, select  # noqa: E402


def refused(match):
    """Run the operator, expect an ERROR report matching ``match``, and an unchanged scene."""
    before = scene_fingerprint()
    with pytest.raises(RuntimeError, match=match) as info:
        bpy.ops.object.discontinuity_mesh()
    message = str(info.value).strip()
    assert "\n" not in message
    assert scene_fingerprint() == before
    return message


def test_no_light(empty_scene, dm):
    floor = add_plane("Floor")
    select([floor], active=floor)
    refused(r"No light")


@pytest.mark.parametrize("kind", ["POINT", "SUN", "SPOT"])
def test_wrong_light_type(empty_scene, dm, kind):
    light = add_area_light("Lamp", light_type=kind)
    floor = add_plane("Floor")
    select([floor, light], active=light)
    msg = refused(r"only area lights")
    assert "'Lamp'" in msg and kind.lower() in msg


def test_spread_below_180(empty_scene, dm):
    light = add_area_light(spread=math.radians(120))
    floor = add_plane("Floor")
    select([floor, light], active=light)
    msg = refused(r"spread")
    assert "120.0" in msg


def test_several_lights_none_active(empty_scene, dm):
    a, b = add_area_light("A"), add_area_light("B")
    floor = add_plane("Floor")
    select([floor, a, b], active=floor)
    refused(r"Several lights")


def test_no_receivers(empty_scene, dm):
    light = add_area_light()
    add_plane("Floor")
    select([light], active=light)
    refused(r"No receivers")


def test_empty_mesh(empty_scene, dm):
    light = add_area_light()
    empty = add_mesh("Empty", [(0, 0, 0), (1, 0, 0)], [])
    select([empty, light], active=light)
    refused(r"Receiver 'Empty' has no faces")


def test_nonplanar_ngon(empty_scene, dm):
    light = add_area_light()
    floor = add_plane("Floor")
    # Face 1 is a quad with one corner lifted by 1e-3 of its size: not planar.
    v = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (3, 0, 0), (3, 1, 1e-3), (2, 1, 0)]
    warped = add_mesh("Warped", v, [(0, 1, 2, 3), (4, 5, 6, 7)])
    select([floor, warped, light], active=light)
    msg = refused(r"Receiver 'Warped': face 1 is a non-planar n-gon")
    assert "more" not in msg


def test_planar_within_float32_tolerance_is_accepted(empty_scene, dm):
    """A quad far from its local origin whose lift is float32 noise is planar (1e-4 is
    above the relative tolerance 1e-5 * size but within float32 rounding of 1000)."""
    light = add_area_light(location=(1000.5, 0.5, 2))
    v = [(1000, 0, 0), (1001, 0, 0), (1001, 1, 1e-4), (1000, 1, 0)]  # ~2 float32 ulps of 1000
    quad = add_mesh("Quad", v, [(0, 1, 2, 3)])
    select([quad, light], active=light)
    assert bpy.ops.object.discontinuity_mesh() == {"FINISHED"}


def test_huge_coordinates(empty_scene, dm):
    light = add_area_light()
    far = add_plane("Far", location=(2e7, 0, 0))
    select([far, light], active=light)
    refused(r"exceed the supported range")


def test_zero_size_light(empty_scene, dm):
    light = add_area_light(scale=(0, 1, 1))
    floor = add_plane("Floor")
    select([floor, light], active=light)
    refused(r"zero area|zero size")


def test_edit_mode_refused(empty_scene, dm):
    light = add_area_light()
    floor = add_plane("Floor")
    select([floor, light], active=floor)
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        with pytest.raises(RuntimeError, match="Object Mode"):
            bpy.ops.object.discontinuity_mesh()
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    assert "Floor DM" not in bpy.data.objects
