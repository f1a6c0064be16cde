# SPDX-License-Identifier: GPL-3.0-or-later
"""Flatland input model and validation (paper §2: a source segment and polygons).

A :class:`FlatlandScene` holds a source segment emitting to one side of the directed line
source[0] -> source[1], simple polygons, open polylines (isolated segments are 2-vertex
polylines), *grazing* polylines (non-blocking segments that still receive a mesh, e.g.
D1 generator edges) and point obstacles (zero-length; block nothing but appear in the
backprojection).

Endpoint ids: the distinct input vertices numbered in input order (polygons' vertices,
then polylines', then grazing polylines', then points). Identical coordinates get one
id (shared endpoints). Segment ids: polygon edges in order (edge i runs vertex i -> i+1
cyclically), then polyline pieces, then grazing pieces.

Rejected (``FlatlandError``, exit code 2 in the CLI): non-finite coordinates, a
zero-length source, polygons with < 3 vertices or zero-length edges, self-intersecting
polygons, segments of different objects that cross or touch away from a shared
endpoint, point obstacles lying on a segment, and anything touching the closed source
segment (an endpoint on it or a segment crossing it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..predicates import orient2d, segment_intersection_kind


class FlatlandError(ValueError):
    """Malformed flatland input; the message names the problem."""


@dataclass
class Segment:
    id: int
    a_id: int
    b_id: int
    a: tuple
    b: tuple
    kind: str          # 'polygon' | 'polyline' | 'grazing'
    obj: int           # index of the polygon / polyline in its list
    blocking: bool


@dataclass
class FlatlandScene:
    source: tuple
    emit: str = "left"
    polygons: list = field(default_factory=list)
    polylines: list = field(default_factory=list)
    points: list = field(default_factory=list)
    grazing: list = field(default_factory=list)

    def __post_init__(self):
        self._build()

    # ------------------------------------------------------------------ building
    def _build(self):
        def pt(p, what):
            try:
                x, y = float(p[0]), float(p[1])
                if len(p) != 2:
                    raise TypeError
            except (TypeError, ValueError, IndexError):
                raise FlatlandError(f"{what}: expected a point [x, y], got {p!r}") from None
            if not (math.isfinite(x) and math.isfinite(y)):
                raise FlatlandError(f"{what}: coordinate is NaN or infinite")
            return (x + 0.0, y + 0.0)

        if self.emit not in ("left", "right"):
            raise FlatlandError(f"emit must be 'left' or 'right', got {self.emit!r}")
        try:
            s0, s1 = self.source
        except (TypeError, ValueError):
            raise FlatlandError("source: expected two points [[x0,y0],[x1,y1]]") from None
        s0, s1 = pt(s0, "source"), pt(s1, "source")
        if s0 == s1:
            raise FlatlandError("zero-length source")
        self.s0, self.s1 = s0, s1
        self.sigma = 1 if self.emit == "left" else -1

        self.endpoints: list[tuple] = []
        index: dict[tuple, int] = {}

        def eid(p):
            if p not in index:
                index[p] = len(self.endpoints)
                self.endpoints.append(p)
            return index[p]

        self.segments: list[Segment] = []
        for k, poly in enumerate(self.polygons):
            vs = [pt(p, f"polygon {k}") for p in poly]
            if len(vs) < 3:
                raise FlatlandError(f"polygon {k}: needs at least 3 vertices")
            ids = [eid(v) for v in vs]
            for i in range(len(vs)):
                j = (i + 1) % len(vs)
                if vs[i] == vs[j]:
                    raise FlatlandError(f"polygon {k}: zero-length edge at vertex {i}")
                self.segments.append(Segment(len(self.segments), ids[i], ids[j], vs[i], vs[j],
                                             "polygon", k, True))
        for kind, lst, blocking in (("polyline", self.polylines, True),
                                    ("grazing", self.grazing, False)):
            for k, line in enumerate(lst):
                vs = [pt(p, f"{kind} {k}") for p in line]
                if len(vs) < 2:
                    raise FlatlandError(f"{kind} {k}: needs at least 2 vertices")
                ids = [eid(v) for v in vs]
                for i in range(len(vs) - 1):
                    if vs[i] == vs[i + 1]:
                        raise FlatlandError(f"{kind} {k}: zero-length segment at vertex {i}")
                    self.segments.append(Segment(len(self.segments), ids[i], ids[i + 1], vs[i],
                                                 vs[i + 1], kind, k, blocking))
        self.point_ids = []
        for k, p in enumerate(self.points):
            self.point_ids.append(eid(pt(p, f"point {k}")))
        self._validate()

    # ---------------------------------------------------------------- validation
    def _validate(self):
        s0, s1 = self.s0, self.s1
        # nothing may touch the closed source segment
        for e, p in enumerate(self.endpoints):
            if orient2d(s0, s1, p) == 0 and _between(s0, s1, p):
                raise FlatlandError(f"endpoint {e} {list(p)} lies on the source segment")
        for sg in self.segments:
            if segment_intersection_kind(sg.a, sg.b, s0, s1) != "none":
                raise FlatlandError(f"segment {sg.id} touches or crosses the source segment")
        segs = self.segments
        # uniform grid over bounding boxes: candidate pairs only
        if not segs:
            return
        xs = [c for sg in segs for c in (sg.a[0], sg.b[0])]
        ys = [c for sg in segs for c in (sg.a[1], sg.b[1])]
        x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
        g = max(1, int(math.sqrt(len(segs))))
        wx = (x1 - x0) / g or 1.0
        wy = (y1 - y0) / g or 1.0

        def cells(p, q):
            i0 = min(g - 1, int((min(p[0], q[0]) - x0) / wx))
            i1 = min(g - 1, int((max(p[0], q[0]) - x0) / wx))
            j0 = min(g - 1, int((min(p[1], q[1]) - y0) / wy))
            j1 = min(g - 1, int((max(p[1], q[1]) - y0) / wy))
            return [(i, j) for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)]

        grid: dict = {}
        for sg in segs:
            for c in cells(sg.a, sg.b):
                grid.setdefault(c, []).append(sg.id)
        checked = set()
        for bucket in grid.values():
            for ii in range(len(bucket)):
                for jj in range(ii + 1, len(bucket)):
                    i, j = bucket[ii], bucket[jj]
                    key = (i, j) if i < j else (j, i)
                    if key in checked:
                        continue
                    checked.add(key)
                    self._check_pair(segs[key[0]], segs[key[1]])
        for k, e in enumerate(self.point_ids):
            p = self.endpoints[e]
            for sg in segs:
                if e in (sg.a_id, sg.b_id):
                    continue
                if orient2d(sg.a, sg.b, p) == 0 and _between(sg.a, sg.b, p):
                    raise FlatlandError(f"point {k} lies on segment {sg.id}")

    def _check_pair(self, s, t):
        # disjoint bounding boxes: no contact (exact float comparisons)
        if (max(s.a[0], s.b[0]) < min(t.a[0], t.b[0]) or max(t.a[0], t.b[0]) < min(s.a[0], s.b[0])
                or max(s.a[1], s.b[1]) < min(t.a[1], t.b[1])
                or max(t.a[1], t.b[1]) < min(s.a[1], s.b[1])):
            return
        kind = segment_intersection_kind(s.a, s.b, t.a, t.b)
        if kind == "none":
            return
        shared = {s.a_id, s.b_id} & {t.a_id, t.b_id}
        if kind == "touch" and shared:
            # touching only at the shared endpoint (not overlapping, not a second contact)
            if len(shared) == 1:
                (c,) = shared
                o = s.b_id if s.a_id == c else s.a_id
                w = t.b_id if t.a_id == c else t.a_id
                P = self.endpoints
                # collinear and on the same side of c means overlap
                if orient2d(P[c], P[o], P[w]) != 0 or not _same_dir(P[c], P[o], P[w]):
                    return
            elif s.kind != "polygon" or t.kind != "polygon":
                return
        same_obj = s.kind == t.kind == "polygon" and s.obj == t.obj
        if same_obj:
            raise FlatlandError(f"self-intersecting polygon {s.obj} (edges {s.id} and {t.id})")
        raise FlatlandError(f"segments {s.id} and {t.id} intersect")


def _between(a, b, p) -> bool:
    """p (collinear with a, b) lies on the closed segment ab."""
    return (min(a[0], b[0]) <= p[0] <= max(a[0], b[0])
            and min(a[1], b[1]) <= p[1] <= max(a[1], b[1]))


def _same_dir(c, o, w) -> bool:
    """o and w (collinear with c) lie on the same ray from c."""
    return (o[0] - c[0]) * (w[0] - c[0]) + (o[1] - c[1]) * (w[1] - c[1]) > 0
