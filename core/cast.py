# SPDX-License-Identifier: GPL-3.0-or-later
"""Casting D1 surfaces by flatland meshing (paper §3.1).

For each D1 surface (``core/surfaces/d1.py``) the scene is sliced by its plane
(``core/slicing.py``), the slice is noded (``core/segments2d.py``) and handed to the flatland
mesher (``core/flatland``) with

* the **source**: the plane's chord of the light (a light edge when the plane contains one),
  emitting to the side of the chord where the light emits;
* **blocking segments**: the pieces of faces crossing the plane (receivers and occluders);
* **grazing segments** (non-blocking): the generators. A generating occluder edge lies in
  the plane and its faces stay on one side, so rays of the plane pass it without being
  blocked; a face lying in the plane is represented by its boundary edges. Their endpoints
  split backprojection pieces (flatland's point-obstacle rule), so inside one piece a ray
  either crosses a generator or does not.

What the flatland semantics mean for each kind of surface (the D1 test of a cell):

* **two edges** (light edge + occluder edge, or two occluder edges): a cell of a receiving
  segment lies on the D1 curve when some visible piece of its backprojection is reached by
  rays that cross two generators, counting the source itself when it is a light edge
  (§3: "a ray ... intersects one edge, then the other edge, then the light source ...
  without intersecting the interior of any object"). One generator alone gives no
  discontinuity: its shadow edge sweeps the light smoothly.
* **a face**: the cell lies on the D1 curve when rays of a visible piece cross the face
  (they graze it: the face's upper and lower chains, §4.1, project onto the same line).

The test is evaluated with the ray to the middle of each piece from the middle of the
cell; within a cell and a piece the crossing set is constant (above). The flatland gets
every segment a few tolerances clear of the source segment, but the test uses each
generator's full extent: an occluder edge or face touching the light (an edge from a light
vertex) is crossed by rays through that gap too, so D1 curves run right up to the
light-plane curve. Consecutive D1 cells
are merged and output as 3D :class:`~core.curves.Curve` segments of kind D1 on the
receiving face, tagged with the generators their rays cross. Receiving pieces that are
themselves generators (a floor under a face's bottom edge) are contact, not D1: skipped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import flatland
from .curves import Curve, CurveKind, edge as edge_tag, face as face_tag, light_edge
from .scene import Scene
from .segments2d import node_segments
from .slicing import FaceGrid, slice_scene
from .surfaces.d1 import D1Surface, coplanarity_tolerance

__all__ = ["CastStats", "cast_d1_surface", "cast_d1_surfaces"]



@dataclass
class CastStats:
    surfaces: int = 0
    surfaces_with_curves: int = 0
    faces_tested: int = 0
    flatland_segments: int = 0
    flatland_events: int = 0
    curves: int = 0
    failures: list = field(default_factory=list)  # (surface index, message)


class _Frame:
    """2D coordinates in a plane: origin ``o``, axes ``e1`` (along the chord) and
    ``e2 = n x e1`` (so that (e1, e2, n) is right-handed)."""

    def __init__(self, surface: D1Surface):
        self.o = surface.chord[0]
        e1 = surface.chord[1] - surface.chord[0]
        self.length = float(np.linalg.norm(e1))
        self.e1 = e1 / self.length
        self.e2 = np.cross(surface.normal, self.e1)

    def to2d(self, p) -> tuple:
        d = np.asarray(p, dtype=np.float64) - self.o
        return (float(d @ self.e1), float(d @ self.e2))

    def to3d(self, xy) -> np.ndarray:
        return self.o + xy[0] * self.e1 + xy[1] * self.e2


def _seg_hits(p, q, a, b) -> bool:
    """Closed segments pq and ab intersect (floating point; used on piece middles, which
    are away from every degenerate position by construction)."""
    def orient(u, v, w):
        return (v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0])

    d1, d2 = orient(p, q, a), orient(p, q, b)
    d3, d4 = orient(a, b, p), orient(a, b, q)
    if ((d1 > 0 and d2 > 0) or (d1 < 0 and d2 < 0)) or ((d3 > 0 and d4 > 0) or (d3 < 0 and d4 < 0)):
        return False
    return True


def cast_d1_surface(scene: Scene, surface: D1Surface, *, tol: float | None = None,
                    grid: FaceGrid | None = None, stats: CastStats | None = None,
                    index: int = -1) -> list:
    """Cast one D1 surface; returns its D1 :class:`Curve` segments on receiving faces."""
    if tol is None:
        tol = coplanarity_tolerance(scene)
    stats = stats if stats is not None else CastStats()
    # Noding uses the coplanarity tolerance itself: features closer than it are the same
    # feature (a box standing on a floor touches it; after float32 rounding it may hover or
    # sink by ~1e-7, which must not create a gap that rays pass through).
    eps = tol
    fr = _Frame(surface)
    n_light = scene.light.normal
    sigma = 1.0 if float(n_light @ fr.e2) > 0 else -1.0
    emit = "left" if sigma > 0 else "right"
    sl = slice_scene(scene, surface.normal, surface.offset, tol, grid=grid)
    stats.faces_tested += sl.faces_tested

    segs, labels = [], []
    gaps: dict = {}  # generator label -> 2D pieces cut off next to the source (see add)

    def add(p, q, label):
        a, b = fr.to2d(p), fr.to2d(q)
        # Keep the part on the emitting side (the flatland ignores the rest). A segment may
        # end on the source line beside the source (exactly, so that D1 curves meet the
        # light-plane curve), but must keep ``lim`` clear of the source segment itself,
        # which the flatland refuses to touch.
        ya, yb = sigma * a[1], sigma * b[1]
        lim = 4.0 * eps
        if ya <= 0 and yb <= 0:
            return
        if ya < 0 or yb < 0:
            t = ya / (ya - yb)
            c = (a[0] + t * (b[0] - a[0]), 0.0)
            a, b = (c, b) if ya < 0 else (a, c)
            ya, yb = max(ya, 0.0), max(yb, 0.0)
        for k, (pt, y) in enumerate(((a, ya), (b, yb))):
            if y < lim and -lim <= pt[0] <= fr.length + lim:
                other, yo = (b, yb) if k == 0 else (a, ya)
                t = (lim - y) / (yo - y) if yo > lim else 1.0
                c = (pt[0] + t * (other[0] - pt[0]), pt[1] + t * (other[1] - pt[1]))
                if label[0] != "block":
                    # A generator reaching the source (an occluder edge from a light vertex,
                    # a face touching the light) keeps its full extent in the D1 test of
                    # _d1_tags: rays through the cut-off gap cross it too. Otherwise the D1
                    # curve stops short of the light plane where the receiver's rays to the
                    # source all pass through the gap (peer scene 'adjacent').
                    gaps.setdefault(label, []).append((pt, c))
                if yo <= lim:
                    return
                a, b = (c, b) if k == 0 else (a, c)
                ya, yb = sigma * a[1], sigma * b[1]
        segs.append((a, b))
        labels.append(label)

    for s in sl.segments:
        add(s.p, s.q, ("block", s.mesh, s.face))
    generators: dict = {}  # label -> curve generator tag
    for key, (p, q) in sl.grazing_edges.items():
        if key in surface.edges:
            add(p, q, ("edge", *key))
            generators[("edge", *key)] = edge_tag(*key)
    coplanar = set(sl.coplanar_faces) | set(surface.faces)
    for mid, f in sorted(coplanar):
        pts = scene.meshes[mid].face_points(f)
        for i in range(len(pts)):
            add(pts[i], pts[(i + 1) % len(pts)], ("face", mid, f))
        generators[("face", mid, f)] = face_tag(mid, f)
    if not generators:
        return []
    points, pieces = node_segments(segs, labels, eps)
    blocking = [(i, j, lab) for i, j, lab in pieces if any(lb[0] == "block" for lb in lab)]
    grazing = [(i, j, lab) for i, j, lab in pieces if not any(lb[0] == "block" for lb in lab)]
    if not blocking:
        return []
    fscene = flatland.FlatlandScene(
        source=((0.0, 0.0), (fr.length, 0.0)),
        emit=emit,
        polylines=[[points[i], points[j]] for i, j, _ in blocking],
        grazing=[[points[i], points[j]] for i, j, _ in grazing],
    )
    # Direct seeding: the batched seed computation is ~10x faster than the Figure-7
    # propagation in CPython, and tests/flatland/test_propagation.py proves the two equal.
    mesh = flatland.compute(fscene, seeding="direct")
    stats.flatland_segments += len(mesh.segments)
    stats.flatland_events += mesh.events

    # Generator geometry in 2D, per generator label.
    gen_geo: dict = {}
    for i, j, lab in pieces:
        for lb in lab:
            if lb in generators:
                gen_geo.setdefault(lb, []).append((points[i], points[j]))
    for lb, geo in gaps.items():
        if lb in generators:
            gen_geo.setdefault(lb, []).extend(geo)
    source_is_generator = [light_edge(i) for i in sorted(surface.light_edges)]
    # Which light edge is the source: the chord is a light edge when one lies in the plane.
    out = []
    for k, (i, j, lab) in enumerate(blocking):
        receivers = [(lb[1], lb[2]) for lb in lab if lb[0] == "block" and lb[2] >= 0
                     and scene.meshes[lb[1]].receiver]
        if not receivers or any(lb in generators for lb in lab):
            continue
        seg = mesh.segments[k]
        a, b = points[i], points[j]
        run = None  # (t0, t1, tags)
        runs = []
        for cell in seg.cells:
            tags = _d1_tags(cell, a, b, fr.length, gen_geo, generators, source_is_generator)
            if tags and run is not None and run[1] == cell.t0:
                run = (run[0], cell.t1, run[2] | tags)
            else:
                if run is not None:
                    runs.append(run)
                run = (cell.t0, cell.t1, tags) if tags else None
        if run is not None:
            runs.append(run)
        for t0, t1, tags in runs:
            p0 = fr.to3d((a[0] + t0 * (b[0] - a[0]), a[1] + t0 * (b[1] - a[1])))
            p1 = fr.to3d((a[0] + t1 * (b[0] - a[0]), a[1] + t1 * (b[1] - a[1])))
            gens = tuple(sorted(tags))
            for rec in receivers:
                out.append(Curve(CurveKind.D1, np.array([p0, p1]), rec, gens, index))
    stats.curves += len(out)
    return out


def _d1_tags(cell, a, b, length, gen_geo, generators, source_tags):
    """Generator tags of a D1 cell, or an empty set (see the module docstring)."""
    if not cell.pieces:
        return set()
    tm = 0.5 * (cell.t0 + cell.t1)
    x = (a[0] + tm * (b[0] - a[0]), a[1] + tm * (b[1] - a[1]))
    found = set()
    for piece in cell.pieces:
        s = 0.5 * (piece.s0 + piece.s1)
        y = (s * length, 0.0)
        crossed = [lb for lb, geo in gen_geo.items() if any(_seg_hits(x, y, p, q) for p, q in geo)]
        faces = [lb for lb in crossed if lb[0] == "face"]
        edges = [lb for lb in crossed if lb[0] == "edge"]
        if faces or len(edges) + len(source_tags) >= 2:
            found.update(generators[lb] for lb in crossed)
            found.update(source_tags)
    return found


def cast_d1_surfaces(scene: Scene, surfaces, *, tol: float | None = None):
    """Cast every surface; returns ``(curves, stats)``. A surface whose slice the flatland
    mesher refuses is skipped and recorded in ``stats.failures``."""
    if tol is None:
        tol = coplanarity_tolerance(scene)
    grid = FaceGrid(scene)
    stats = CastStats(surfaces=len(surfaces))
    curves = []
    for k, s in enumerate(surfaces):
        try:
            got = cast_d1_surface(scene, s, tol=tol, grid=grid, stats=stats, index=k)
        except flatland.FlatlandError as e:
            stats.failures.append((k, str(e)))
            continue
        if got:
            stats.surfaces_with_curves += 1
        curves.extend(got)
    return curves, stats
