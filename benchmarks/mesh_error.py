# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark (issue 5, "Error"): how well linearly interpolated corner colours of the
discontinuity mesh reproduce the exact irradiance, against uniform subdivisions.

    python -m benchmarks.mesh_error [--samples N] [--cap VERTICES] [--refine EPS ...] [scene ...]

Writes ``benchmarks/results/mesh_error.md`` and ``mesh_error.png``.

Method, per sample scene (every mesh is a receiver and an occluder, as
``tools/cycles_bake.core_scene`` reads it):

* **Discontinuity mesh (DM)**: ``core.pipeline.build_mesh``; the value of every output
  corner is the exact evaluator at ``core.shading.corner_sample_points`` (one-sided
  limits on D0 curves, exactly what the add-on shades). Normals: the *flat* (Newell)
  normal of the original face, for every corner and every sample, for both methods
  (the torus of ``disk_torus`` is smooth-shaded in Blender; we ignore that here).
* **DM + refine EPS**: the same with ``build_mesh(refine=EPS)`` (``core/refine.py``: the
  cells are split further inside, never across a curve, until interpolation is within
  ``EPS`` of the brightest corner at each triangle's test points).
* **Samples**: ``N`` points uniform by area over all receivers: a triangle of the fan
  triangulation of every output polygon is picked with probability proportional to its
  area, then a uniform random barycentric point in it. The DM's value there is the
  barycentric interpolation of that triangle's three corner values; the exact value is the
  evaluator at the point. Values are the mean over RGB of the bake value ``L F`` (the
  sample scenes' lights are white).
* **Uniform family**, parameter ``h`` (target edge length): every original quad
  ``ABCD`` becomes a bilinear ``mu x mv`` grid, ``mu = max(1, round(max(|AB|, |DC|) / h))``,
  ``mv`` likewise from ``|BC|, |AD|``, each sub-quad fanned from its ``(i, j)`` corner into two
  triangles; every triangle becomes the barycentric ``m x m`` grid (``m`` from its longest
  edge); n-gons are fanned into triangles first. Vertex values are the evaluator *at the
  vertices* (a uniform mesh knows no D0 curves). Vertex count = distinct vertex positions
  per mesh (grid points on shared edges are merged), summed over receivers. Large ``h``
  gives back the input mesh. The same sample points are located in the uniform mesh and
  interpolated the same way; only the vertices of the triangles that contain samples are
  evaluated, which is what makes millions of uniform vertices affordable (the error at the
  samples does not depend on the other vertices).
* **Errors**: ``|interpolated - exact|`` over the samples, RMS and maximum, divided by
  the largest exact sample value of the scene.
* ``h`` is swept down geometrically (vertex count x ~1.6 per step) until the uniform
  RMS is at most the DM's ("vertices to match"), or its vertex count exceeds ``--cap``
  (reported as ``> cap``). "Equal count" is the uniform mesh of the sweep (refined by a
  search over ``h``) whose vertex count is closest to the DM's.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import zlib
from dataclasses import dataclass, field

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)
if os.path.join(ROOT, "tools") not in sys.path:
    sys.path.insert(0, os.path.join(ROOT, "tools"))

SAMPLE_DIR = os.path.join(ROOT, "sample_scenes")
RESULTS = os.path.join(ROOT, "benchmarks", "results")
SCENES = ("box_on_floor", "table", "tetrahedra", "cornell", "disk_torus")
H_STEP = 2.0 ** (-1.0 / 3.0)  # h ratio between sweep steps (vertex count x ~1.6)

__all__ = ["ExactField", "UniformFamily", "SceneResult", "load_scene", "measure", "main"]


# ---------------------------------------------------------------- the value being interpolated


class ExactField:
    """Scalar field ``(X, N) -> (n,)``: mean over RGB of the exact bake value, chunked."""

    def __init__(self, scene, chunk: int = 4096):
        from core.visibility import Evaluator

        self.evaluator = Evaluator(scene)
        self.chunk = int(chunk)
        self.calls = 0

    def __call__(self, X, N) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64).reshape(-1, 3)
        N = np.asarray(N, dtype=np.float64).reshape(-1, 3)
        out = np.empty(len(X))
        for a in range(0, len(X), self.chunk):
            out[a:a + self.chunk] = self.evaluator.evaluate(X[a:a + self.chunk], N[a:a + self.chunk]).bake_value.mean(axis=1)
        self.calls += len(X)
        return out


def load_scene(name: str, receivers=None):
    """The sample scene ``name`` as a core Scene (opens the .blend with bpy); ``receivers``:
    object names that receive (default: every mesh)."""
    import bpy

    import cycles_bake as cb

    path = os.path.join(SAMPLE_DIR, name + ".blend")
    if not os.path.exists(path):
        raise FileNotFoundError(f"no sample scene {path}")
    bpy.ops.wm.open_mainfile(filepath=path)
    return cb.core_scene(receivers)


# ---------------------------------------------------------------- geometry helpers


def fan_triangles(face_offsets) -> tuple[np.ndarray, np.ndarray]:
    """Fan triangulation of CSR polygons: ((T, 3) corner indices, (T,) face of each)."""
    off = np.asarray(face_offsets, dtype=np.int64)
    ntri = np.diff(off) - 2
    face = np.repeat(np.arange(len(ntri)), ntri)
    first = np.cumsum(ntri) - ntri
    i = np.arange(len(face)) - np.repeat(first, ntri) + 1
    a = off[:-1][face]
    return np.stack([a, a + i, a + i + 1], axis=1), face


def barycentric(X, A, B, C) -> np.ndarray:
    """(n, 3) barycentric coordinates of points X in triangles ABC (least squares in the
    triangle's plane; all arrays (n, 3))."""
    e1, e2, r = B - A, C - A, X - A
    d11 = np.einsum("ij,ij->i", e1, e1)
    d12 = np.einsum("ij,ij->i", e1, e2)
    d22 = np.einsum("ij,ij->i", e2, e2)
    r1 = np.einsum("ij,ij->i", r, e1)
    r2 = np.einsum("ij,ij->i", r, e2)
    det = d11 * d22 - d12 * d12
    det = np.where(det == 0, 1e-300, det)
    s = (d22 * r1 - d12 * r2) / det
    t = (d11 * r2 - d12 * r1) / det
    return np.stack([1 - s - t, s, t], axis=1)


def _bilinear(Q, u, v):
    """Points of bilinear patches Q (n, 4, 3) (corners A B C D) at (u, v) (n,)."""
    u = u[:, None]
    v = v[:, None]
    return (1 - u) * (1 - v) * Q[:, 0] + u * (1 - v) * Q[:, 1] + u * v * Q[:, 2] + (1 - u) * v * Q[:, 3]


def inverse_bilinear(Q, X, iterations: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) with ``_bilinear(Q, u, v) ~ X`` (Gauss-Newton; exact after one step for
    parallelograms)."""
    n = len(X)
    u = np.full(n, 0.5)
    v = np.full(n, 0.5)
    for _ in range(iterations):
        r = _bilinear(Q, u, v) - X
        du = (1 - v)[:, None] * (Q[:, 1] - Q[:, 0]) + v[:, None] * (Q[:, 2] - Q[:, 3])
        dv = (1 - u)[:, None] * (Q[:, 3] - Q[:, 0]) + u[:, None] * (Q[:, 2] - Q[:, 1])
        a = np.einsum("ij,ij->i", du, du)
        b = np.einsum("ij,ij->i", du, dv)
        c = np.einsum("ij,ij->i", dv, dv)
        g1 = np.einsum("ij,ij->i", du, r)
        g2 = np.einsum("ij,ij->i", dv, r)
        det = a * c - b * b
        det = np.where(det == 0, 1e-300, det)
        su = (c * g1 - b * g2) / det
        sv = (a * g2 - b * g1) / det
        u, v = u - su, v - sv
        if max(float(np.abs(su).max(initial=0)), float(np.abs(sv).max(initial=0))) < 1e-15:
            break
    return u, v


def _unique_count(P, q) -> int:
    """Number of distinct points of P (n, 3) after rounding to a grid of spacing q."""
    if not len(P):
        return 0
    k = np.round(P / q).astype(np.int64)
    k -= k.min(axis=0)
    span = k.max(axis=0) + 1
    if float(span[0]) * float(span[1]) * float(span[2]) < 2.0 ** 62:
        key = (k[:, 0] * span[1] + k[:, 1]) * span[2] + k[:, 2]
        return int(len(np.unique(key)))
    return int(len(np.unique(k, axis=0)))


# ---------------------------------------------------------------- uniform subdivision family


@dataclass
class _Patches:
    """One receiver's faces as quads and triangles (n-gons fanned)."""

    mesh_id: int
    quads: np.ndarray  # (nq, 4, 3)
    quad_face: np.ndarray  # (nq,)
    tris: np.ndarray  # (nt, 3, 3)
    tri_face: np.ndarray  # (nt,)


class UniformFamily:
    """Uniform subdivisions of a scene's receivers with target edge length ``h`` (see the
    module docstring), and interpolation of a vertex field at fixed sample points."""

    def __init__(self, scene):
        self.scene = scene
        self.q = 1e-7 * scene.scale  # merge distance for counting shared grid points
        self.patches = []
        for mid, mesh in scene.receivers():
            off = np.asarray(mesh.face_offsets)
            sizes = np.diff(off)
            V = mesh.vertices
            fq = np.flatnonzero(sizes == 4)
            quads = V[mesh.face_indices[off[fq][:, None] + np.arange(4)]] if len(fq) else np.zeros((0, 4, 3))
            other = np.flatnonzero(sizes != 4)
            tris_c, tri_f = fan_triangles(np.concatenate([[0], np.cumsum(sizes[other])]))
            if len(other):
                idx = np.concatenate([mesh.face_indices[off[f]:off[f + 1]] for f in other])
                tris = V[idx[tris_c]]
                tri_face = other[tri_f]
            else:
                tris, tri_face = np.zeros((0, 3, 3)), np.zeros(0, dtype=np.int64)
            self.patches.append(_Patches(mid, quads, fq, tris, tri_face))
        edges = [np.linalg.norm(np.roll(p.quads, -1, axis=1) - p.quads, axis=2).ravel() for p in self.patches]
        edges += [np.linalg.norm(np.roll(p.tris, -1, axis=1) - p.tris, axis=2).ravel() for p in self.patches]
        self.longest_edge = float(max((e.max() for e in edges if len(e)), default=1.0))

    @staticmethod
    def _res(length, h):
        return np.maximum(1, np.round(length / h)).astype(np.int64)

    def quad_res(self, p: _Patches, h):
        Q = p.quads
        L = np.linalg.norm(np.roll(Q, -1, axis=1) - Q, axis=2)  # |AB| |BC| |CD| |DA|
        return self._res(np.maximum(L[:, 0], L[:, 2]), h), self._res(np.maximum(L[:, 1], L[:, 3]), h)

    def tri_res(self, p: _Patches, h):
        T = p.tris
        return self._res(np.linalg.norm(np.roll(T, -1, axis=1) - T, axis=2).max(axis=1), h)

    def signature(self, h: float) -> bytes:
        """Identifies the subdivision for ``h`` (equal signatures: identical meshes)."""
        parts = []
        for p in self.patches:
            parts += [*self.quad_res(p, h), self.tri_res(p, h)]
        return b"".join(a.tobytes() for a in parts)

    def vertex_count(self, h: float) -> int:
        """Distinct vertices of the uniform subdivision with target edge length ``h``."""
        total = 0
        for p in self.patches:
            pts = []
            mu, mv = self.quad_res(p, h)
            for a, b in set(zip(mu.tolist(), mv.tolist())):
                sel = np.flatnonzero((mu == a) & (mv == b))
                u, v = np.meshgrid(np.arange(a + 1) / a, np.arange(b + 1) / b, indexing="ij")
                u, v = u.ravel(), v.ravel()
                Q = p.quads[sel]
                w = np.stack([(1 - u) * (1 - v), u * (1 - v), u * v, (1 - u) * v], axis=1)  # (g, 4)
                pts.append(np.einsum("gk,nkj->ngj", w, Q).reshape(-1, 3))
            m = self.tri_res(p, h)
            for a in set(m.tolist()):
                sel = np.flatnonzero(m == a)
                i, j = np.meshgrid(np.arange(a + 1), np.arange(a + 1), indexing="ij")
                keep = (i + j) <= a
                s, t = i[keep] / a, j[keep] / a
                w = np.stack([1 - s - t, s, t], axis=1)
                pts.append(np.einsum("gk,nkj->ngj", w, p.tris[sel]).reshape(-1, 3))
            if pts:
                total += _unique_count(np.concatenate(pts), self.q)
        return total

    def locate(self, mesh_id, face, X):
        """Per sample: patch kind (0 quad, 1 triangle), patch index within its receiver's
        patches, and local coordinates ((u, v) for quads, (s, t) barycentric for triangles).
        Independent of ``h``."""
        n = len(X)
        kind = np.full(n, -1)
        pidx = np.full(n, -1)
        loc = np.zeros((n, 2))
        for p in self.patches:
            mine = np.flatnonzero(mesh_id == p.mesh_id)
            if not len(mine):
                continue
            qpos = np.full(int(max(face[mine].max(), p.quad_face.max(initial=-1))) + 1, -1)
            qpos[p.quad_face] = np.arange(len(p.quad_face))
            fq = qpos[face[mine]]
            isq = fq >= 0
            sq = mine[isq]
            if len(sq):
                u, v = inverse_bilinear(p.quads[fq[isq]], X[sq])
                kind[sq], pidx[sq], loc[sq] = 0, fq[isq], np.stack([u, v], axis=1)
            st = mine[~isq]
            for k in st:  # n-gon / triangle faces: the fan triangle that contains the point best
                cand = np.flatnonzero(p.tri_face == face[k])
                T = p.tris[cand]
                bc = barycentric(np.repeat(X[k][None], len(cand), 0), T[:, 0], T[:, 1], T[:, 2])
                best = int(np.argmax(bc.min(axis=1)))
                kind[k], pidx[k], loc[k] = 1, cand[best], bc[best, 1:]
        if np.any(kind < 0):
            raise ValueError("uniform: some samples lie on no receiver face")
        return kind, pidx, loc

    def interpolation_stencil(self, h, mesh_id, kind, pidx, loc, X):
        """For subdivision ``h``: (n, 3, 3) positions and (n, 3) weights of the three
        vertices whose linear interpolation gives each sample's value."""
        n = len(X)
        P = np.zeros((n, 3, 3))
        W = np.zeros((n, 3))
        for p in self.patches:
            mine = mesh_id == p.mesh_id
            sq = np.flatnonzero(mine & (kind == 0))
            if len(sq):
                mu, mv = self.quad_res(p, h)
                a, b = mu[pidx[sq]], mv[pidx[sq]]
                Q = p.quads[pidx[sq]]
                u, v = loc[sq, 0], loc[sq, 1]
                i = np.clip(np.floor(u * a), 0, a - 1)
                j = np.clip(np.floor(v * b), 0, b - 1)
                c00 = _bilinear(Q, i / a, j / b)
                c10 = _bilinear(Q, (i + 1) / a, j / b)
                c11 = _bilinear(Q, (i + 1) / a, (j + 1) / b)
                c01 = _bilinear(Q, i / a, (j + 1) / b)
                w1 = barycentric(X[sq], c00, c10, c11)
                w2 = barycentric(X[sq], c00, c11, c01)
                first = w1.min(axis=1) >= w2.min(axis=1)
                P[sq] = np.where(first[:, None, None], np.stack([c00, c10, c11], 1), np.stack([c00, c11, c01], 1))
                W[sq] = np.where(first[:, None], w1, w2)
            stt = np.flatnonzero(mine & (kind == 1))
            if len(stt):
                m = self.tri_res(p, h)[pidx[stt]]
                T = p.tris[pidx[stt]]
                s, t = loc[stt, 0] * m, loc[stt, 1] * m
                i = np.clip(np.floor(s), 0, m - 1)
                j = np.clip(np.floor(t), 0, m - 1)
                over = i + j > m - 1  # on the far edge: step back into the last row of cells
                dec_i = over & (i > 0)
                i = np.where(dec_i, i - 1, i)
                j = np.where(over & ~dec_i, j - 1, j)
                a, b = s - i, t - j
                upper = (a + b > 1) & (i + j <= m - 2)
                g = np.where(upper[:, None],
                             np.stack([i + 1, j + 1, i, j + 1, i + 1, j], 1),
                             np.stack([i, j, i + 1, j, i, j + 1], 1)).reshape(-1, 3, 2)
                w = np.where(upper[:, None], np.stack([a + b - 1, 1 - a, 1 - b], 1), np.stack([1 - a - b, a, b], 1))
                bs, bt = g[..., 0] / m[:, None], g[..., 1] / m[:, None]
                P[stt] = (T[:, None, 0] + bs[..., None] * (T[:, None, 1] - T[:, None, 0])
                          + bt[..., None] * (T[:, None, 2] - T[:, None, 0]))
                W[stt] = w
        return P, W

    def interpolate(self, field_fn, h, mesh_id, face, kind, pidx, loc, X, normals):
        """(n,) uniform-mesh interpolated values at the samples (vertices evaluated once each)."""
        P, W = self.interpolation_stencil(h, mesh_id, kind, pidx, loc, X)
        pts = P.reshape(-1, 3)
        nrm = np.repeat(normals, 3, axis=0)
        key = np.concatenate([np.repeat(np.stack([mesh_id, face], 1), 3, axis=0),
                              np.round(pts / self.q).astype(np.int64)], axis=1)
        _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
        vals = field_fn(pts[first], nrm[first])[inv.ravel()].reshape(-1, 3)
        return np.einsum("ij,ij->i", vals, W)


# ---------------------------------------------------------------- the discontinuity mesh side


def _positions(mesh, sub):
    pos = np.asarray(sub.vertex_position, dtype=np.float64).copy()
    o = np.asarray(sub.vertex_origin)
    pos[o >= 0] = mesh.vertices[o[o >= 0]]
    return pos


def dm_corner_points(scene, mr) -> dict:
    """mid -> (positions (V, 3), (C, 3) shading points, (C, 3) normals) of the DM's
    output corners (the add-on's shading points; flat normals of the origin faces)."""
    from core.curves import CurveKind
    from core.shading import corner_sample_points

    radius = max(scene.scale, float(max(np.abs(m.vertices).max() for m in scene.meshes if len(m.vertices))))
    out = {}
    for mid, sub in mr.subdivisions.items():
        mesh = scene.meshes[mid]
        pos = _positions(mesh, sub)
        d0 = [c.points[[i, i + 1]] for c in mr.curves.for_mesh(mid) if c.kind == CurveKind.D0
              for i in range(len(c.points) - 1)]
        snap = mr.split_stats[mid].tol if mid in mr.split_stats else 1e-7 * scene.scale
        pts = corner_sample_points(pos, sub, np.array(d0).reshape(-1, 2, 3), radius=radius, snap=snap)
        nrm = mesh.face_normals()[sub.face_origin[sub.corner_face()]]
        out[mid] = (pos, pts, nrm)
    return out


def sample_dm(scene, mr, corner_pts, n, rng, field_fn):
    """``n`` samples uniform by area over the DM's output faces: (mesh id, original face,
    points, normals, DM-interpolated values, total area). Only the corners of the picked
    triangles are evaluated (the interpolated values depend on nothing else)."""
    mids, faces, tri_pts, tri_corner = [], [], [], []
    for mid, sub in mr.subdivisions.items():
        pos = corner_pts[mid][0]
        tri, tf = fan_triangles(sub.face_offsets)
        corners = np.asarray(sub.face_indices)[tri]
        tri_pts.append(pos[corners])
        tri_corner.append(tri)
        faces.append(np.asarray(sub.face_origin)[tf])
        mids.append(np.full(len(tri), mid))
    T = np.concatenate(tri_pts)
    Tc = np.concatenate(tri_corner)
    F = np.concatenate(faces)
    M = np.concatenate(mids)
    area = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    pick = rng.choice(len(T), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
    X = np.einsum("nk,nkj->nj", w, T[pick])
    vals = np.zeros((n, 3))
    for mid in set(M[pick].tolist()):
        sel = np.flatnonzero(M[pick] == mid)
        c = Tc[pick[sel]]
        need, inv = np.unique(c.ravel(), return_inverse=True)
        _, pts, nrm = corner_pts[mid]
        vals[sel] = field_fn(pts[need], nrm[need])[inv.ravel()].reshape(-1, 3)
    dm = np.einsum("nk,nk->n", w, vals)
    normals = np.zeros((n, 3))
    for mid in set(M.tolist()):
        sel = M[pick] == mid
        normals[sel] = scene.meshes[mid].face_normals()[F[pick][sel]]
    return M[pick], F[pick], X, normals, dm, float(area.sum())


# ---------------------------------------------------------------- measurement


@dataclass
class SceneResult:
    name: str
    receivers: list
    samples: int
    area: float
    dm_vertices: int
    dm_rms: float
    dm_max: float
    eq_vertices: int = 0
    eq_rms: float = float("nan")
    eq_max: float = float("nan")
    match_vertices: int | None = None  # first swept uniform count with RMS <= DM RMS
    match_below: int | None = None  # the previous (not matching) swept count
    cap_hit: int | None = None  # the cap, if reached without matching
    sweep: list = field(default_factory=list)  # (vertices, rms, max, h)
    per_receiver: list = field(default_factory=list)  # (name, samples, DM RMS, input-mesh RMS, equal-count RMS)
    seconds: dict = field(default_factory=dict)
    variant: str = "DM"

    @property
    def wins(self) -> bool:
        return self.dm_rms < self.eq_rms


def _errors(values, exact, norm):
    d = np.abs(values - exact) / norm
    return float(np.sqrt(np.mean(d * d))), float(d.max())


def measure(scene, name="scene", *, samples=10_000, seed=5, cap=4_000_000, budget=120.0, field_fn=None,
            mesh_result=None, log=print) -> SceneResult:
    """The whole measurement for one scene (see the module docstring)."""
    from core.pipeline import build_mesh

    secs = {}
    t0 = time.perf_counter()
    mr = mesh_result if mesh_result is not None else build_mesh(scene)
    secs["build_mesh"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    fn = field_fn if field_fn is not None else ExactField(scene)
    cp = dm_corner_points(scene, mr)
    rng = np.random.default_rng(seed)
    M, F, X, N, dm, area = sample_dm(scene, mr, cp, samples, rng, fn)
    exact = fn(X, N)
    norm = max(float(np.abs(exact).max()), 1e-300)
    dm_rms, dm_max = _errors(dm, exact, norm)
    secs["dm"] = time.perf_counter() - t0
    res = SceneResult(name, [scene.meshes[m].name for m in mr.subdivisions], samples, area,
                      int(sum(len(s.vertex_origin) for s in mr.subdivisions.values())), dm_rms, dm_max)
    log(f"{name}: DM {res.dm_vertices} vertices, RMS {dm_rms:.3e}, max {dm_max:.3e}")

    t0 = time.perf_counter()
    uf = UniformFamily(scene)
    kind, pidx, loc = uf.locate(M, F, X)
    done = {}  # signature -> (vertices, rms, max, h)
    values = {}  # signature -> interpolated sample values

    def run(h):
        sig = uf.signature(h)
        if sig not in done:
            nv = uf.vertex_count(h)
            values[sig] = uf.interpolate(fn, h, M, F, kind, pidx, loc, X, N)
            r, mx = _errors(values[sig], exact, norm)
            done[sig] = (nv, r, mx, h)
            log(f"  uniform h={h:.4g}: {nv} vertices, RMS {r:.3e}, max {mx:.3e}")
        return done[sig]

    def out_of_budget(nv):
        return nv > cap or time.perf_counter() - t0 > budget

    # 1. geometric sweep from the input mesh (huge h) up to the DM's vertex count
    h = 1.01 * uf.longest_edge * 2.0
    while True:
        nv, r, mx, _ = run(h)
        if nv >= res.dm_vertices or out_of_budget(nv):
            break
        h *= H_STEP
    # 2. beyond it, jump to the count a log-log extrapolation of the last two distinct
    #    counts predicts for the DM's RMS (at least x1.3, at most x4 per step) ...
    def matched():
        return [s for s in done.values() if s[1] <= dm_rms]

    while not matched() and not out_of_budget(max(s[0] for s in done.values())):
        pts = sorted(done.values())
        v1, r1, _, h1 = pts[-1]
        prev = [s for s in pts if s[0] < v1]
        slope = math.log(r1 / prev[-1][1]) / math.log(v1 / prev[-1][0]) if prev and r1 > 0 and prev[-1][1] > 0 else 0.0
        target = v1 * (dm_rms / r1) ** (1.0 / slope) * 1.15 if slope < -0.05 else 4.0 * v1
        target = min(max(target, 1.3 * v1), 4.0 * v1)
        run(h1 * math.sqrt(v1 / target))
    # 3. ... and narrow the bracket (last count above the DM's RMS, first at or below it)
    for _ in range(3):
        ok = matched()
        if not ok or out_of_budget(0):
            break
        first = min(ok)
        worse = [s for s in done.values() if s[1] > dm_rms and s[0] < first[0]]
        if not worse or first[0] / max(worse)[0] < 1.3:
            break
        run(math.sqrt(first[3] * max(worse)[3]))
    ok = matched()
    if ok:
        first = min(ok)
        res.match_vertices = first[0]
        worse = [s[0] for s in done.values() if s[1] > dm_rms and s[0] < first[0]]
        res.match_below = max(worse) if worse else None
    else:
        res.cap_hit = max(s[0] for s in done.values())
    # equal count: refine h between the swept values bracketing the DM's count
    sweep = sorted(done.values())
    lo = [s for s in sweep if s[0] <= res.dm_vertices]
    hi = [s for s in sweep if s[0] >= res.dm_vertices]
    if lo and hi and lo[-1][0] != hi[0][0]:
        for hh in np.geomspace(lo[-1][3], hi[0][3], 10)[1:-1]:
            if uf.signature(float(hh)) in done:
                continue
            nv = uf.vertex_count(float(hh))
            if abs(math.log(nv / res.dm_vertices)) < min(abs(math.log(s[0] / res.dm_vertices)) for s in done.values()):
                run(float(hh))
    best = min(done.values(), key=lambda s: abs(math.log(s[0] / res.dm_vertices)))
    res.eq_vertices, res.eq_rms, res.eq_max = best[0], best[1], best[2]
    res.sweep = sorted(done.values())
    by_h = {s[3]: k for k, s in done.items()}
    coarse = values[by_h[max(by_h)]]
    eq = values[by_h[best[3]]]
    for mid in mr.subdivisions:
        sel = M == mid
        if np.any(sel):
            rms = [_errors(v[sel], exact[sel], norm)[0] for v in (dm, coarse, eq)]
            res.per_receiver.append((scene.meshes[mid].name, int(sel.sum()), *rms))
    secs["uniform"] = time.perf_counter() - t0
    res.seconds = secs
    return res


# ---------------------------------------------------------------- report


def _fmt_match(r: SceneResult) -> str:
    if r.match_vertices is not None:
        if r.match_below is None:
            return f"<= {r.match_vertices}"
        return f"{r.match_vertices} (> {r.match_below})"
    return f"> {r.cap_hit}"


def table(results) -> list:
    lines = ["| scene | mesh | receivers | samples | vertices | RMS | max | uniform vertices (equal count) "
             "| uniform RMS | uniform max | uniform vertices to match RMS | wins (RMS) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r.name} | {r.variant} | {len(r.receivers)} | {r.samples} | {r.dm_vertices} | {r.dm_rms:.2e} | "
                     f"{r.dm_max:.2e} | {r.eq_vertices} | {r.eq_rms:.2e} | {r.eq_max:.2e} | {_fmt_match(r)} | "
                     f"{'yes' if r.wins else 'NO'} |")
    return lines


def plot(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict = {}
    for r in results:
        groups.setdefault(r.name, []).append(r)
    n = len(groups)
    cols = min(3, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.8 * rows), squeeze=False)
    for ax, (name, rs) in zip(axes.ravel(), groups.items()):
        sweep = {}
        for r in rs:
            for v, e, m, _ in r.sweep:
                sweep[v] = (e, m)
        sw = np.array([(v, *sweep[v]) for v in sorted(sweep)])
        ax.loglog(sw[:, 0], sw[:, 1], "o-", ms=3, color="C0", label="uniform RMS")
        ax.loglog(sw[:, 0], sw[:, 2], "s--", ms=3, color="C0", alpha=0.5, label="uniform max")
        for k, r in enumerate(rs):
            col = "C3" if r.variant == "DM" else f"C{k + 1}"
            ax.loglog([r.dm_vertices], [r.dm_rms], "*", ms=14, color=col, label=f"{r.variant} RMS")
            ax.loglog([r.dm_vertices], [r.dm_max], "^", ms=9, color=col, alpha=0.6, label=f"{r.variant} max")
        ax.set_title(name)
        ax.set_xlabel("vertices")
        ax.set_ylabel("error / max value")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


READING = ("Reading: the plain DM only adds vertices where discontinuity curves are, and faces no curve reaches "
           "keep their input vertices. On receivers in shadow (the floors) it beats the equal-count uniform mesh "
           "in RMS; on large unshadowed faces (box and block faces, the table top, the tetrahedra) it is just the "
           "input mesh, whose linear interpolation over a whole face misses the smooth variation of F, and where "
           "such faces carry much of the sampled area the plain DM loses overall (see the per-receiver table). "
           "With refinement inside the cells (`--refine`, core/refine.py) the DM keeps every discontinuity and "
           "spends the remaining vertices where the smooth part needs them: it wins against the equal-count "
           "uniform mesh in RMS and by an order of magnitude in max error on every scene.")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--cap", type=int, default=4_000_000, help="largest uniform vertex count tried")
    ap.add_argument("--budget", type=float, default=90.0, help="seconds per scene for the uniform sweep")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--refine", type=float, nargs="*", default=[0.01],
                    help="refinement targets measured besides the plain DM")
    ap.add_argument("scenes", nargs="*", default=list(SCENES))
    a = ap.parse_args(argv)
    from core.pipeline import build_mesh

    t_all = time.perf_counter()
    results = []
    for name in a.scenes:
        scene = load_scene(name)
        for eps in [None] + list(a.refine):
            mr = build_mesh(scene, refine=eps)
            r = measure(scene, name, samples=a.samples, seed=a.seed + zlib.crc32(name.encode()) % 1000, cap=a.cap,
                        budget=a.budget, mesh_result=mr)
            r.variant = "DM" if eps is None else f"DM + refine {eps:g}"
            print(f"{name} [{r.variant}]: " + ", ".join(f"{p} {s:.1f}s" for p, s in r.seconds.items()), flush=True)
            results.append(r)
    total = time.perf_counter() - t_all
    os.makedirs(RESULTS, exist_ok=True)
    plot(results, os.path.join(RESULTS, "mesh_error.png"))
    doc = __doc__.split("\n\n", 3)[3].strip()
    lines = ["# Interpolation error: discontinuity mesh vs uniform subdivision", "",
             f"`python -m benchmarks.mesh_error --samples {a.samples} --cap {a.cap} --budget {a.budget:g} "
             f"--refine {' '.join(f'{e:g}' for e in a.refine)}` "
             f"({total:.0f} s on 2 shared CPUs). Errors are relative to the largest exact value at the samples.", ""]
    lines += table(results)
    lines += ["", READING, "", "![error vs vertices](mesh_error.png)", "", "## Per receiver", "",
              "RMS over the samples on each receiver (same normalisation as above): DM, the input mesh unchanged "
              "(the uniform family's coarsest member), and the equal-count uniform mesh.", "",
              "| scene | receiver | samples | DM RMS | input mesh RMS | uniform (equal count) RMS |",
              "|---|---|---|---|---|---|"]
    for r in results:
        for k, (rn, ns, a1, a2, a3) in enumerate(r.per_receiver):
            lines.append(f"| {r.name + ' (' + r.variant + ')' if k == 0 else ''} | {rn} | {ns} | {a1:.2e} | "
                         f"{a2:.2e} | {a3:.2e} |")
    lines += ["", "## Uniform sweeps", ""]
    for r in results:
        lines.append(f"* **{r.name}**, {r.variant} ({', '.join(r.receivers)}; area {r.area:.2f} m^2): "
                     + "; ".join(f"{v}: {e:.2e}/{m:.2e}" for v, e, m, _ in r.sweep) + " (vertices: RMS/max)")
    lines += ["", "## Method", "", doc, ""]
    with open(os.path.join(RESULTS, "mesh_error.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print("\n".join(table(results)))
    return results


if __name__ == "__main__":
    main()
