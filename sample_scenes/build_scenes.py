# SPDX-License-Identifier: GPL-3.0-or-later
"""Build the bundled sample scenes reproducibly: ``python sample_scenes/build_scenes.py``.

Runs with the ``bpy`` module (the project venv) or inside Blender
(``blender -b -P sample_scenes/build_scenes.py``). Every scene is built from an empty
file with explicit vertex data (no operators whose defaults could drift), so rebuilding
gives the same geometry. Files are saved compressed next to this script.

Common to all scenes:

* exactly one AREA light named ``Light`` (spread 180 degrees, ``normalize`` on, power in W,
  white, exposure 0), emitting along its local -Z;
* every mesh uses the material ``White`` (Principled BSDF, base colour 1, roughness 1,
  specular IOR level 0, so a DIFFUSE bake sees a white Lambertian surface);
* a camera ``Camera`` framing the scene; world background black with strength 0 (the
  area light is the only light, as the Cycles bake oracle assumes);
* Cycles engine on the CPU; film exposure 1 (Cycles' film exposure is a linear factor).

Scenes and their mesh object names (world units are metres, Z up, floor at z = 0):

``box_on_floor.blend``
    ``Floor`` 4 x 4 grid of 20 x 20 quads; ``Box`` 1 x 1 x 1 axis-aligned cube standing on
    the floor at the origin; RECTANGLE light 1.5 x 1.0 at z = 3, parallel to the floor,
    edges parallel to the box edges, 200 W.
``table.blend``
    ``Floor`` 4 x 4, 20 x 20 quads; ``TableTop`` slab 1.2 x 0.8 x 0.06 (top at z = 0.78);
    legs ``LegFL``, ``LegFR``, ``LegBL``, ``LegBR`` (0.06 x 0.06 x 0.72); RECTANGLE light
    1.2 x 0.6 at (0.6, -0.4, 2.4) tilted 25 degrees about X and 10 degrees about Y, 150 W.
``tetrahedra.blend``
    ``Floor`` 4 x 4, 20 x 20 quads; ``Tetra1`` .. ``Tetra3`` regular tetrahedra (edge 0.7)
    at random rotations (``random.Random(1996)``) hovering 0.25 - 0.9 above the floor;
    RECTANGLE light 1.4 x 0.9 at z = 3.2 slightly tilted (no plane coplanar with another), 200 W.
``cornell.blend``
    Room 2 x 2 x 2 (open front, -Y side): ``Floor`` (20 x 20 quads), ``Ceiling``,
    ``BackWall``, ``LeftWall``, ``RightWall`` (8 x 8 quads each, normals facing inwards);
    ``ShortBlock`` 0.6 cube rotated -17 degrees, ``TallBlock`` 0.6 x 0.6 x 1.2 rotated
    20 degrees; SQUARE light 0.5 x 0.5 at z = 1.98 (0.02 below the ceiling) facing down, 60 W.
``disk_torus.blend``
    ``Floor`` 4 x 4, 20 x 20 quads; ``Torus`` (major radius 0.6, minor 0.2, 24 x 12
    segments, smooth shaded) centred 0.6 above the floor, tilted 20 degrees; DISK light of
    diameter 1.0 at z = 2.5 facing down, 150 W.
"""

from __future__ import annotations

import math
import os
import random
import sys

import bpy
from mathutils import Euler, Matrix, Vector

HERE = os.path.dirname(os.path.abspath(__file__))


# ---------------------------------------------------------------- geometry helpers


def grid(nx, ny, sx, sy):
    """Vertices and quads of an sx x sy grid centred at the origin in the XY plane, +Z up."""
    verts = [
        (-sx / 2 + sx * i / nx, -sy / 2 + sy * j / ny, 0.0) for j in range(ny + 1) for i in range(nx + 1)
    ]
    faces = []
    for j in range(ny):
        for i in range(nx):
            a = j * (nx + 1) + i
            faces.append((a, a + 1, a + nx + 2, a + nx + 1))
    return verts, faces


def cuboid(sx, sy, sz):
    """Axis-aligned box with its bottom centre at the origin; outward normals."""
    x, y = sx / 2, sy / 2
    verts = [(-x, -y, 0), (x, -y, 0), (x, y, 0), (-x, y, 0), (-x, -y, sz), (x, -y, sz), (x, y, sz), (-x, y, sz)]
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    return verts, faces


def tetrahedron(edge):
    """Regular tetrahedron centred at the origin; outward normals."""
    s = edge / (2 * math.sqrt(2))
    verts = [(s, s, s), (s, -s, -s), (-s, s, -s), (-s, -s, s)]
    faces = [(0, 1, 2), (0, 3, 1), (0, 2, 3), (1, 3, 2)]
    return verts, faces


def torus(major, minor, nu, nv):
    verts, faces = [], []
    for i in range(nu):
        u = 2 * math.pi * i / nu
        for j in range(nv):
            v = 2 * math.pi * j / nv
            r = major + minor * math.cos(v)
            verts.append((r * math.cos(u), r * math.sin(u), minor * math.sin(v)))
    for i in range(nu):
        for j in range(nv):
            a = i * nv + j
            b = ((i + 1) % nu) * nv + j
            c = ((i + 1) % nu) * nv + (j + 1) % nv
            d = i * nv + (j + 1) % nv
            faces.append((a, b, c, d))
    return verts, faces


# ---------------------------------------------------------------- scene helpers


def reset():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 128
    scene.cycles.film_exposure = 1.0  # a linear factor (default 1), not stops
    scene.render.resolution_x = 640
    scene.render.resolution_y = 480
    world = bpy.data.worlds.new("World")
    scene.world = world
    world.color = (0.0, 0.0, 0.0)
    nt = world.node_tree
    if nt is None:  # Blender < 5: node trees are opt-in
        world.use_nodes = True
        nt = world.node_tree
    bg = next((n for n in nt.nodes if n.type == "BACKGROUND"), None)
    if bg is not None:
        bg.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
        bg.inputs["Strength"].default_value = 0.0
    mat = bpy.data.materials.new("White")
    if mat.node_tree is None:
        mat.use_nodes = True
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Base Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    bsdf.inputs["Roughness"].default_value = 1.0
    bsdf.inputs["Specular IOR Level"].default_value = 0.0
    mat.diffuse_color = (1.0, 1.0, 1.0, 1.0)
    return scene, mat


def add_mesh(name, verts, faces, mat, *, location=(0, 0, 0), rotation=(0, 0, 0), smooth=False, flip=False):
    if flip:
        faces = [tuple(reversed(f)) for f in faces]
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(map(float, v)) for v in verts], [], [tuple(f) for f in faces])
    me.validate()
    me.update()
    for p in me.polygons:
        p.use_smooth = smooth
    me.materials.append(mat)
    ob = bpy.data.objects.new(name, me)
    ob.location = location
    ob.rotation_euler = rotation
    bpy.context.scene.collection.objects.link(ob)
    return ob


def add_light(shape, size, size_y, power, location, rotation=(0, 0, 0)):
    light = bpy.data.lights.new("Light", "AREA")
    light.shape = shape
    light.size = size
    if shape in {"RECTANGLE", "ELLIPSE"}:
        light.size_y = size_y
    light.energy = power
    light.spread = math.pi
    light.normalize = True
    light.color = (1.0, 1.0, 1.0)
    light.exposure = 0.0
    ob = bpy.data.objects.new("Light", light)
    ob.location = location
    ob.rotation_euler = rotation
    bpy.context.scene.collection.objects.link(ob)
    return ob


def add_camera(location, target, lens=35.0):
    cam = bpy.data.cameras.new("Camera")
    cam.lens = lens
    ob = bpy.data.objects.new("Camera", cam)
    ob.location = location
    direction = Vector(target) - Vector(location)
    ob.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.scene.camera = ob
    return ob


def add_floor(mat, size=4.0, n=20):
    v, f = grid(n, n, size, size)
    return add_mesh("Floor", v, f, mat)


def save(name):
    path = os.path.join(HERE, name)
    bpy.context.view_layer.update()
    bpy.ops.wm.save_as_mainfile(filepath=path, compress=True, check_existing=False)
    return path


# ---------------------------------------------------------------- the scenes


def build_box_on_floor():
    scene, mat = reset()
    add_floor(mat)
    add_mesh("Box", *cuboid(1.0, 1.0, 1.0), mat)
    add_light("RECTANGLE", 1.5, 1.0, 200.0, (0.0, 0.0, 3.0))
    add_camera((4.5, -5.5, 4.5), (0.0, 0.0, 0.3))
    return save("box_on_floor.blend")


def build_table():
    scene, mat = reset()
    add_floor(mat)
    add_mesh("TableTop", *cuboid(1.2, 0.8, 0.06), mat, location=(0, 0, 0.72))
    for name, x, y in (("LegFL", -0.54, -0.34), ("LegFR", 0.54, -0.34), ("LegBL", -0.54, 0.34), ("LegBR", 0.54, 0.34)):
        add_mesh(name, *cuboid(0.06, 0.06, 0.72), mat, location=(x, y, 0.0))
    add_light("RECTANGLE", 1.2, 0.6, 150.0, (0.6, -0.4, 2.4), (math.radians(25), math.radians(10), 0.0))
    add_camera((3.8, -4.6, 3.2), (0.0, 0.0, 0.4))
    return save("table.blend")


def build_tetrahedra():
    scene, mat = reset()
    add_floor(mat)
    rng = random.Random(1996)
    spots = [(-0.8, -0.3, 0.5), (0.5, -0.6, 0.9), (0.2, 0.7, 0.65)]
    for k, (x, y, z) in enumerate(spots, start=1):
        rot = (rng.uniform(0, 2 * math.pi), rng.uniform(0, 2 * math.pi), rng.uniform(0, 2 * math.pi))
        add_mesh(f"Tetra{k}", *tetrahedron(0.7), mat, location=(x, y, z), rotation=rot)
    add_light("RECTANGLE", 1.4, 0.9, 200.0, (0.15, 0.1, 3.2), (math.radians(4.0), math.radians(-3.0), math.radians(17.0)))
    add_camera((4.5, -5.0, 4.0), (0.0, 0.0, 0.4))
    return save("tetrahedra.blend")


def build_cornell():
    scene, mat = reset()
    v, f = grid(20, 20, 2.0, 2.0)
    add_mesh("Floor", v, f, mat)
    v, f = grid(8, 8, 2.0, 2.0)
    # Ceiling faces down; walls face into the room (the room is x, y in [-1, 1], z in [0, 2]).
    add_mesh("Ceiling", v, f, mat, location=(0, 0, 2.0), rotation=(math.pi, 0, 0))
    add_mesh("BackWall", v, f, mat, location=(0, 1.0, 1.0), rotation=(math.pi / 2, 0, 0))
    add_mesh("LeftWall", v, f, mat, location=(-1.0, 0, 1.0), rotation=(0, math.pi / 2, 0))
    add_mesh("RightWall", v, f, mat, location=(1.0, 0, 1.0), rotation=(0, -math.pi / 2, 0))
    add_mesh("ShortBlock", *cuboid(0.6, 0.6, 0.6), mat, location=(0.35, -0.35, 0.0), rotation=(0, 0, math.radians(-17)))
    add_mesh("TallBlock", *cuboid(0.6, 0.6, 1.2), mat, location=(-0.35, 0.35, 0.0), rotation=(0, 0, math.radians(20)))
    add_light("SQUARE", 0.5, 0.5, 60.0, (0.0, 0.0, 1.98))
    add_camera((0.0, -4.2, 1.0), (0.0, 0.0, 1.0), lens=32.0)
    return save("cornell.blend")


def build_disk_torus():
    scene, mat = reset()
    add_floor(mat)
    add_mesh("Torus", *torus(0.6, 0.2, 24, 12), mat, location=(0, 0, 0.6), rotation=(math.radians(20), 0, 0), smooth=True)
    add_light("DISK", 1.0, 1.0, 150.0, (0.0, 0.0, 2.5))
    add_camera((4.0, -4.5, 3.8), (0.0, 0.0, 0.4))
    return save("disk_torus.blend")


BUILDERS = {
    "box_on_floor": build_box_on_floor,
    "table": build_table,
    "tetrahedra": build_tetrahedra,
    "cornell": build_cornell,
    "disk_torus": build_disk_torus,
}


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--" in argv:  # blender -b -P build_scenes.py -- names...
        argv = argv[argv.index("--") + 1 :]
    names = argv or list(BUILDERS)
    for name in names:
        if name not in BUILDERS:
            raise SystemExit(f"unknown scene '{name}'; choose from {', '.join(BUILDERS)}")
        path = BUILDERS[name]()
        me_corners = sum(len(o.data.loops) for o in bpy.data.objects if o.type == "MESH")
        me_verts = sum(len(o.data.vertices) for o in bpy.data.objects if o.type == "MESH")
        print(f"{os.path.relpath(path)}: {me_verts} vertices, {me_corners} corners, {os.path.getsize(path)} bytes")


if __name__ == "__main__":
    main()
