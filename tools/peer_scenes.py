# SPDX-License-Identifier: GPL-3.0-or-later
"""Load the peer's OBJ+MTL test scenes into a core Scene and compare critical segments.

Peer scenes: ``<name>.obj`` + ``<name>.mtl`` + ``<name>.lines`` (one critical segment per
line, ``x0 y0 z0 x1 y1 z1``). Light faces are those whose material has ``Ke > 0``; they
become the :class:`core.scene.Light` (several coplanar light faces whose union is one
convex polygon are merged; otherwise the largest light polygon is used and the others are
reported in ``notes``). Every ``o``/``g`` group of non-light faces becomes one mesh.

Usage::

    .venv/bin/python tools/peer_scenes.py [DIR] [name ...]

prints, per scene, the wedges found/cast, timings, and the fraction of the peer's segment
length that lies within ``1e-4 * scene diameter`` of our EV/VE (+ D1, when
``core.cast`` is available) curves.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from core.scene import Light, Mesh, Scene  # noqa: E402

DEFAULT_DIR = os.path.join(ROOT, "..", "shared", "peer-scenes", "olbrich-discontinuitymesh")


def _read_mtl(path):
    emit = {}
    cur = None
    if not os.path.exists(path):
        return emit
    with open(path) as fh:
        for line in fh:
            t = line.split()
            if not t:
                continue
            if t[0] == "newmtl":
                cur = t[1] if len(t) > 1 else ""
                emit[cur] = 0.0
            elif t[0] == "Ke" and cur is not None:
                emit[cur] = max(float(x) for x in t[1:4])
    return emit


def _newell(p):
    w = np.roll(p, -1, axis=0)
    return np.cross(p, w).sum(axis=0)


def _merge_light(polys, normal):
    """Merge coplanar light polygons into one convex polygon when their union is convex."""
    pts = np.concatenate(polys)
    n = normal / np.linalg.norm(normal)
    u = pts[1] - pts[0] if len(pts) > 1 else np.array([1.0, 0, 0])
    u = np.cross(n, np.cross(u, n))
    if np.linalg.norm(u) == 0:
        return None
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    c = pts.mean(axis=0)
    if np.max(np.abs((pts - c) @ n)) > 1e-4 * np.ptp(pts, axis=0).max():  # OBJ: 6 decimals
        return None
    xy = np.stack([(pts - c) @ u, (pts - c) @ v], axis=1)
    hull = _hull2d(xy)
    area = sum(0.5 * np.linalg.norm(_newell(p)) for p in polys)
    h = xy[hull]
    harea = 0.5 * abs(np.sum(h[:, 0] * np.roll(h[:, 1], -1) - np.roll(h[:, 0], -1) * h[:, 1]))
    if abs(harea - area) > 1e-4 * harea:
        return None
    return c + h[:, :1] * u + h[:, 1:] * v  # CCW about n (u x v = n)


def _hull2d(xy):
    order = sorted(range(len(xy)), key=lambda i: (xy[i, 0], xy[i, 1]))

    def cross(o, a, b):
        return (xy[a, 0] - xy[o, 0]) * (xy[b, 1] - xy[o, 1]) - (xy[a, 1] - xy[o, 1]) * (xy[b, 0] - xy[o, 0])

    lower, upper = [], []
    for i in order:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= 1e-12:
            lower.pop()
        lower.append(i)
    for i in reversed(order):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= 1e-12:
            upper.pop()
        upper.append(i)
    return np.array(lower[:-1] + upper[:-1])


def light_groups(polys):
    """Split light polygons into convex lights: coplanar pieces that touch are merged when
    their union is one convex polygon; everything else stays a light of its own."""
    groups = []  # list of lists of polygon indices
    for i, p in enumerate(polys):
        n = _newell(p)
        n = n / np.linalg.norm(n)
        d = float(n @ p.mean(axis=0))
        placed = False
        for g in groups:
            q = polys[g[0]]
            m = _newell(q)
            m = m / np.linalg.norm(m)
            if m @ n > 1 - 1e-6 and abs(float(m @ q.mean(axis=0)) - d) < 1e-4 * (1 + abs(d)):
                cand = [polys[k] for k in g] + [p]
                if _merge_light(cand, m) is not None:
                    g.append(i)
                    placed = True
                    break
        if not placed:
            groups.append([i])
    out = []
    for g in groups:
        merged = _merge_light([polys[k] for k in g], _newell(polys[g[0]])) if len(g) > 1 else polys[g[0]]
        out.append(merged)
    return out


def load_obj_lights(path):
    """Like :func:`load_obj`, but returns ``(scene, lights)`` with every convex light of the
    file (a cube light has six, 'four-lights' four); ``scene.light`` is the first."""
    scene, _ = load_obj(path)
    return scene, [Light(p) for p in light_groups(_light_polys(path))]


def _light_polys(path):
    """The light faces of an OBJ file, each oriented to emit along its file normals."""
    V, N, _, light_faces = _parse(path)
    return [_oriented(V, N, vi, ni) for vi, ni in light_faces]


def _oriented(V, N, vi, ni):
    p = V[vi]
    if ni and _newell(p) @ N[ni].sum(axis=0) < 0:
        p = p[::-1]
    return p


def _parse(path):
    """``(vertices, normals, groups, light_faces)`` of an OBJ file with its MTL: ``groups``
    maps each o/g name to its non-emissive faces (vertex index lists); ``light_faces`` are
    (vertex indices, normal indices) of faces whose material has Ke > 0."""
    base = os.path.dirname(path)
    verts, normals = [], []
    groups = {}
    light_faces = []
    emit = {}
    mat = None
    group = "default"
    with open(path) as fh:
        for line in fh:
            t = line.split()
            if not t:
                continue
            if t[0] == "v":
                verts.append([float(x) for x in t[1:4]])
            elif t[0] == "vn":
                normals.append([float(x) for x in t[1:4]])
            elif t[0] == "mtllib":
                emit.update(_read_mtl(os.path.join(base, " ".join(t[1:]))))
            elif t[0] == "usemtl":
                mat = t[1] if len(t) > 1 else None
            elif t[0] in ("o", "g"):
                group = " ".join(t[1:]) or "default"
            elif t[0] == "f":
                vi, ni = [], []
                for c in t[1:]:
                    parts = c.split("/")
                    k = int(parts[0])
                    vi.append(k - 1 if k > 0 else len(verts) + k)
                    if len(parts) >= 3 and parts[2]:
                        k = int(parts[2])
                        ni.append(k - 1 if k > 0 else len(normals) + k)
                if emit.get(mat, 0.0) > 0:
                    light_faces.append((vi, ni))
                else:
                    groups.setdefault(group, []).append(vi)
    V = np.array(verts, dtype=np.float64)
    N = np.array(normals, dtype=np.float64) if normals else np.zeros((0, 3))
    return V, N, groups, light_faces


def load_obj(path):
    """Return ``(scene, notes)`` for an OBJ file with its MTL (module docstring)."""
    V, N, groups, light_faces = _parse(path)
    notes = []
    if not light_faces:
        raise ValueError(f"{path}: no face with an emissive (Ke > 0) material")
    polys = [_oriented(V, N, vi, ni) for vi, ni in light_faces]
    light_pts = None
    if len(polys) > 1:
        light_pts = _merge_light(polys, _newell(polys[0]))
        if light_pts is None:
            notes.append(f"{len(polys)} light faces that are not one convex polygon: using the largest")
    if light_pts is None:
        light_pts = max(polys, key=lambda p: np.linalg.norm(_newell(p)))
    light = Light(light_pts)
    meshes = []
    for name, faces in groups.items():
        used = sorted({i for f in faces for i in f})
        remap = {v: k for k, v in enumerate(used)}
        meshes.append(Mesh.from_faces(name, V[used], [[remap[i] for i in f] for f in faces]))
    return Scene(light, meshes), notes


def read_lines(path):
    rows = []
    with open(path) as fh:
        for line in fh:
            t = line.split()
            if len(t) >= 6:
                rows.append([float(x) for x in t[:6]])
    return np.array(rows, dtype=np.float64).reshape(-1, 2, 3)


def covered_fraction(peer_segments, our_segments, eps, samples=64):
    """Fraction of the total length of ``peer_segments`` (P, 2, 3) lying within ``eps`` of
    the union of ``our_segments`` (Q, 2, 3), by sampling each peer segment uniformly."""
    if not len(peer_segments):
        return 1.0
    lengths = np.linalg.norm(peer_segments[:, 1] - peer_segments[:, 0], axis=1)
    if not len(our_segments):
        return 0.0
    a = our_segments[:, 0]
    d = our_segments[:, 1] - our_segments[:, 0]
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    t = (np.arange(samples) + 0.5) / samples
    covered = 0.0
    for seg, length in zip(peer_segments, lengths):
        x = seg[0] + t[:, None] * (seg[1] - seg[0])  # (S, 3)
        r = x[:, None, :] - a[None, :, :]
        lam = np.clip(np.einsum("sqj,qj->sq", r, d) / dd, 0.0, 1.0)
        dist = np.linalg.norm(r - lam[..., None] * d[None], axis=2).min(axis=1)
        covered += length * np.mean(dist <= eps)
    return covered / lengths.sum()


def run(directory, names):
    from core.cast_wedge import cast_wedges
    from core.slicing import FaceGrid
    from core.surfaces.d1 import find_d1_surfaces
    from core.surfaces.wedges import find_wedges

    try:
        from core.cast import cast_d1_surfaces
    except Exception:  # the D1 caster may not exist yet
        cast_d1_surfaces = None
    for name in names:
        scene, notes = load_obj(os.path.join(directory, name + ".obj"))
        peer = read_lines(os.path.join(directory, name + ".lines"))
        t0 = time.perf_counter()
        d1 = find_d1_surfaces(scene)
        t1 = time.perf_counter()
        fs = {}
        wedges = find_wedges(scene, d1_surfaces=d1, stats=fs)
        t2 = time.perf_counter()
        cs = {}
        curves = cast_wedges(scene, wedges, grid=FaceGrid(scene), stats=cs)
        t3 = time.perf_counter()
        d1_curves = []
        d1_note = "no D1 caster"
        if cast_d1_surfaces is not None:
            try:
                d1_curves, _ = cast_d1_surfaces(scene, d1)
                d1_note = f"{len(d1_curves)} D1 curves"
            except Exception as e:  # report, do not fail the comparison
                d1_note = f"D1 caster failed: {type(e).__name__}: {e}"
        t4 = time.perf_counter()
        eps = 1e-4 * scene.scale
        ours = np.array([s for c in curves for s in c.segments()]).reshape(-1, 2, 3)
        both = np.array([s for c in curves + d1_curves for s in c.segments()]).reshape(-1, 2, 3)
        f_wedge = covered_fraction(peer, ours, eps)
        f_all = covered_fraction(peer, both, eps)
        # Reverse: fraction of our EV/VE length near the peer's segments.
        f_rev = covered_fraction(ours, peer, eps) if len(ours) else float("nan")
        faces = sum(m.face_count for m in scene.meshes)
        print(f"{name}: {faces} faces, {len(scene.light.vertices)}-gon light; "
              f"{fs['silhouettes']} silhouette wedges, {fs['absorbed']} absorbed by D1, "
              f"{fs['wedges']} cast -> {cs['curves']} EV/VE curves ({cs['wedges_with_curves']} wedges hit); "
              f"{d1_note}")
        print(f"    peer segments {len(peer)}: covered by EV/VE {f_wedge:.3f}, by EV/VE+D1 {f_all:.3f}; "
              f"our EV/VE length near peer {f_rev:.3f}")
        print(f"    time: D1 find {t1 - t0:.3f}s, wedge find {t2 - t1:.3f}s, wedge cast {t3 - t2:.3f}s, "
              f"D1 cast {t4 - t3:.3f}s" + (f"; notes: {notes}" if notes else ""))


if __name__ == "__main__":
    args = sys.argv[1:]
    directory = DEFAULT_DIR
    if args and os.path.isdir(args[0]):
        directory, args = args[0], args[1:]
    run(directory, args or ["cube", "adjacent", "eight-cubes"])
