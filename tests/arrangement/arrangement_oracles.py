# SPDX-License-Identifier: GPL-3.0-or-later
"""Independent oracles for core/arrangement.py (written from the definitions, sharing no
code with the module under test), and small mesh builders."""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from core.arrangement import FACE_RELATIVE_EPS
from core.curves import Curve
from core.scene import Mesh


# ------------------------------------------------------------------------ mesh builders


def grid(n: int, m: int | None = None, size: float = 1.0, origin=(0.0, 0.0), z: float = 0.0) -> Mesh:
    """n x m quads of side ``size`` in the plane z, counter-clockwise seen from +z."""
    m = n if m is None else m
    xs = origin[0] + size * np.arange(n + 1)
    ys = origin[1] + size * np.arange(m + 1)
    V = np.array([(x, y, z) for y in ys for x in xs], dtype=np.float64)
    faces = [
        [j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i]
        for j in range(m)
        for i in range(n)
    ]
    return Mesh.from_faces("grid", V, faces)


def box(lo=(0, 0, 0), hi=(1, 1, 1)) -> Mesh:
    """Closed axis-aligned box, outward normals."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    V = np.array(
        [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0), (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)],
        dtype=np.float64,
    )
    F = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    return Mesh.from_faces("box", V, F)


# ------------------------------------------------------------------- geometry helpers


def newell(P):
    w = np.roll(P, -1, axis=0)
    n = np.array(
        [
            np.sum((P[:, 1] - w[:, 1]) * (P[:, 2] + w[:, 2])),
            np.sum((P[:, 2] - w[:, 2]) * (P[:, 0] + w[:, 0])),
            np.sum((P[:, 0] - w[:, 0]) * (P[:, 1] + w[:, 1])),
        ]
    )
    return n / np.linalg.norm(n)


def plane_basis(n):
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def polygon_contains(poly2, x, margin):
    """True if x is inside the polygon or within ``margin`` of its boundary."""
    A, B = poly2, np.roll(poly2, -1, axis=0)
    for a, b in zip(A, B):
        e = b - a
        t = np.clip(np.dot(x - a, e) / np.dot(e, e), 0, 1)
        if np.linalg.norm(x - (a + t * e)) <= margin:
            return True
    inside = False
    for a, b in zip(A, B):
        if (a[1] > x[1]) != (b[1] > x[1]):
            xc = a[0] + (x[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            if x[0] < xc:
                inside = not inside
    return inside


def clip_to_polygon(poly2, p, q):
    """Parts [(t0, t1)] of segment p->q inside the closed polygon (boundary included):
    split at every proper crossing with an edge and at every corner lying on the
    segment, keep sub-intervals whose midpoint is inside or on the boundary (to 1e-12
    relative)."""
    d = q - p
    size = float(np.max(np.ptp(poly2, axis=0)))
    ts = [0.0, 1.0]
    A, B = poly2, np.roll(poly2, -1, axis=0)
    dd = float(d @ d)
    for a, b in zip(A, B):
        e = b - a
        den = d[0] * e[1] - d[1] * e[0]
        if abs(den) > 1e-9 * np.sqrt(dd * (e @ e)):
            t = ((a[0] - p[0]) * e[1] - (a[1] - p[1]) * e[0]) / den
            u = ((a[0] - p[0]) * d[1] - (a[1] - p[1]) * d[0]) / den
            if 0 < t < 1 and 0 <= u <= 1:
                ts.append(t)
        t = float((a - p) @ d) / dd
        if 0 < t < 1 and np.linalg.norm(p + t * d - a) <= 1e-12 * size:
            ts.append(t)
    ts = sorted(ts)
    out = []
    for t0, t1 in zip(ts[:-1], ts[1:]):
        if t1 - t0 < 1e-15:
            continue
        mid = p + 0.5 * (t0 + t1) * d
        if polygon_contains(poly2, mid, 1e-12 * size):
            if out and abs(out[-1][1] - t0) < 1e-15:
                out[-1] = (out[-1][0], t1)
            else:
                out.append((t0, t1))
    return out


# ---------------------------------------------------------------- subdivision access


def output_positions(mesh, sub):
    pos = np.asarray(sub.vertex_position, dtype=np.float64).copy()
    keep = sub.vertex_origin >= 0
    pos[keep] = mesh.vertices[sub.vertex_origin[keep]]
    return pos


def output_faces(sub):
    return [sub.face_indices[sub.face_offsets[i] : sub.face_offsets[i + 1]] for i in range(sub.face_count)]


def corner_weights(sub, c):
    a, b = sub.weight_offsets[c], sub.weight_offsets[c + 1]
    return sub.weight_corner[a:b], sub.weight_value[a:b]


def edge_faces(faces):
    """Undirected edge -> list of output faces, and directed edge -> count."""
    und, dire = defaultdict(list), defaultdict(int)
    for fi, f in enumerate(faces):
        k = len(f)
        for i in range(k):
            a, b = int(f[i]), int(f[(i + 1) % k])
            und[(min(a, b), max(a, b))].append(fi)
            dire[(a, b)] += 1
    return und, dire


def components_euler(nverts, faces):
    """Sorted list of (V - E + F) of the connected components of a polygon set."""
    parent = list(range(nverts))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for f in faces:
        for v in f[1:]:
            ra, rb = find(int(f[0])), find(int(v))
            if ra != rb:
                parent[ra] = rb
    und, _ = edge_faces(faces)
    V, E, F = defaultdict(set), defaultdict(int), defaultdict(int)
    for f in faces:
        r = find(int(f[0]))
        F[r] += 1
        V[r].update(int(v) for v in f)
    for (a, b) in und:
        E[find(a)] += 1
    return sorted(len(V[r]) - E[r] + F[r] for r in F)


# ------------------------------------------------------------------------ the oracles


def check_subdivision(mesh, mesh_id, curves, sub, tol, *, closed=False, rel=1e-9):
    """Run every structural and geometric oracle; raises AssertionError with a reason.

    ``tol`` is the snap distance used; ``rel`` the relative precision demanded for exact
    quantities (positions on the surface, weights)."""
    scale = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    exact = rel * scale
    sizes = np.diff(mesh.face_offsets)
    sub.validate(sizes, len(mesh.vertices))
    assert sub.face_cell is not None and len(sub.face_cell) == sub.face_count
    pos = output_positions(mesh, sub)
    faces = output_faces(sub)
    fnorm = mesh.face_normals()

    # original vertices keep their index; new vertices are new
    n0 = len(mesh.vertices)
    assert np.array_equal(sub.vertex_origin[:n0], np.arange(n0))
    assert np.all(sub.vertex_origin[n0:] == -1)

    # one-hot weights at original vertices; weights reproduce positions
    cf = sub.corner_face()
    for c in range(sub.corner_count):
        of = sub.face_origin[cf[c]]
        corners = mesh.face(of)
        wk, wv = corner_weights(sub, c)
        v = sub.face_indices[c]
        if sub.vertex_origin[v] >= 0:
            assert len(wk) == 1 and wv[0] == 1.0, f"corner {c}: original vertex with weights {wk} {wv}"
            assert corners[wk[0]] == sub.vertex_origin[v], f"corner {c}: one-hot on the wrong corner"
        p = wv @ mesh.vertices[corners[wk]]
        assert np.linalg.norm(p - pos[v]) <= exact, f"corner {c}: weights give {p}, vertex is {pos[v]}"

    # every output vertex lies on its origin face (plane and polygon)
    for i, f in enumerate(faces):
        of = sub.face_origin[i]
        P = mesh.face_points(of)
        n = newell(P)
        u, w = plane_basis(n)
        poly2 = np.stack([(P - P[0]) @ u, (P - P[0]) @ w], axis=1)
        for v in f:
            x = pos[v]
            assert abs((x - P[0]) @ n) <= exact, f"vertex {v} off the plane of face {of}"
            x2 = np.array([(x - P[0]) @ u, (x - P[0]) @ w])
            assert polygon_contains(poly2, x2, exact), f"vertex {v} outside face {of}"
        # orientation and area: every output polygon turns like its origin face
        Q = pos[f]
        nn = np.cross(Q - Q[0], np.roll(Q, -1, axis=0) - Q[0]).sum(axis=0) * 0.5
        area = float(nn @ fnorm[of])
        # degenerate = some corner closer to the opposite side than a fraction of the snap
        # distance (the splitter never keeps points that close apart)
        longest = max(np.linalg.norm(np.roll(Q, -1, axis=0) - Q, axis=1))
        height = 2 * area / longest
        assert height > 0.05 * tol, f"output face {i} (of {of}) degenerate or flipped: height {height}"
        # no repeated vertex in a polygon
        assert len(set(int(x) for x in f)) == len(f), f"output face {i} repeats a vertex"

    # faces keep their material/smooth via face_origin: every original face is covered,
    # area preserved per origin face
    for of in range(mesh.face_count):
        P = mesh.face_points(of)
        a0 = 0.5 * np.cross(P, np.roll(P, -1, axis=0)).sum(axis=0) @ fnorm[of]
        outs = np.nonzero(sub.face_origin == of)[0]
        assert len(outs) >= 1, f"face {of} lost"
        a1 = 0.0
        for i in outs:
            Q = pos[faces[i]]
            a1 += 0.5 * np.cross(Q, np.roll(Q, -1, axis=0)).sum(axis=0) @ fnorm[of]
        assert abs(a1 - a0) <= 1e-9 * max(abs(a0), scale * scale * 1e-6), f"face {of}: area {a0} -> {a1}"

    # manifoldness, orientation, conformity
    und_in, _ = edge_faces([mesh.face(f) for f in range(mesh.face_count)])
    und, dire = edge_faces(faces)
    assert max(dire.values()) == 1, "an output edge is used twice in the same direction"
    assert max(len(v) for v in und.values()) <= max(2, max(len(v) for v in und_in.values()))
    if closed:
        bad = [e for e, fs in und.items() if len(fs) != 2]
        assert not bad, f"closed input but output edges {bad[:5]} are not shared by exactly 2 faces"

    # boundary kept as a point set: every output boundary edge lies on an input boundary
    # edge, and the lengths add up
    in_b = [e for e, fs in und_in.items() if len(fs) == 1]
    out_b = [e for e, fs in und.items() if len(fs) == 1]
    len_in = sum(np.linalg.norm(mesh.vertices[a] - mesh.vertices[b]) for a, b in in_b)
    len_out = 0.0
    for a, b in out_b:
        pa, pb = pos[a], pos[b]
        len_out += np.linalg.norm(pb - pa)
        ok = False
        for c, d in in_b:
            pc, pd = mesh.vertices[c], mesh.vertices[d]
            e = pd - pc
            ee = e @ e
            ta, tb = (pa - pc) @ e / ee, (pb - pc) @ e / ee
            da = np.linalg.norm(pa - (pc + ta * e))
            db = np.linalg.norm(pb - (pc + tb * e))
            if da <= exact and db <= exact and -1e-12 <= ta <= 1 + 1e-12 and -1e-12 <= tb <= 1 + 1e-12:
                ok = True
                break
        assert ok, f"output boundary edge {a}-{b} is not on the input boundary"
    assert abs(len_in - len_out) <= 1e-9 * max(len_in, 1.0), f"boundary length {len_in} -> {len_out}"

    # Euler characteristic per connected component
    chi_in = components_euler(len(mesh.vertices), [mesh.face(f) for f in range(mesh.face_count)])
    chi_out = components_euler(len(pos), faces)
    assert chi_in == chi_out, f"Euler characteristics {chi_in} -> {chi_out}"

    check_curves(mesh, mesh_id, curves, sub, pos, faces, tol)
    check_cells(mesh, mesh_id, curves, sub, pos, faces, tol)


def clipped_curve_parts(mesh, mesh_id, curves):
    """[(origin face, a3, b3)]: every curve segment clipped to its face (3D ends)."""
    parts = []
    for c in curves:
        if c.receiver[0] != mesh_id:
            continue
        f = c.receiver[1]
        P = mesh.face_points(f)
        n = newell(P)
        u, w = plane_basis(n)
        poly2 = np.stack([(P - P[0]) @ u, (P - P[0]) @ w], axis=1)
        for p3, q3 in c.segments():
            p3 = p3 - ((p3 - P[0]) @ n) * n
            q3 = q3 - ((q3 - P[0]) @ n) * n
            p = np.array([(p3 - P[0]) @ u, (p3 - P[0]) @ w])
            q = np.array([(q3 - P[0]) @ u, (q3 - P[0]) @ w])
            for t0, t1 in clip_to_polygon(poly2, p, q):
                parts.append((f, p3 + t0 * (q3 - p3), p3 + t1 * (q3 - p3)))
    return parts


def check_cells(mesh, mesh_id, curves, sub, pos, faces, tol):
    """Cells (paper §1: regions of a face separated by curves) recomputed geometrically.

    Output faces of one origin face are joined across a shared edge unless the edge lies
    on one of that face's clipped curve parts (both ends and the midpoint within a
    distance ``m``). Within the snap distance "on the curve" is ambiguous, so two
    partitions are made: ``fine`` with ``m = 20`` snap distances (ambiguous edges
    separate) and ``coarse`` with ``m = 0.1`` snap distance, where edges within the snap
    distance of the face boundary also join (ambiguous edges join).
    ``face_cell`` must lie between them: every fine region inside one cell, every cell
    inside one coarse region. No cell may span two origin faces. (The snap distance on a
    face is the documented ``max(tol, FACE_RELATIVE_EPS * radius)``.)"""
    parts = defaultdict(list)
    for of, a, b in clipped_curve_parts(mesh, mesh_id, curves):
        parts[of].append((a, b))
    cell = np.asarray(sub.face_cell)
    owner = {}
    for i, c in enumerate(cell.tolist()):
        assert owner.setdefault(c, int(sub.face_origin[i])) == int(sub.face_origin[i]), f"cell {c} spans two faces"
    by_face = defaultdict(list)
    for i in range(len(faces)):
        by_face[int(sub.face_origin[i])].append(i)
    for of, outs in by_face.items():
        P = mesh.face_points(of)
        radius = float(np.max(np.linalg.norm(P - P.mean(axis=0), axis=1)))
        snap = max(tol, FACE_RELATIVE_EPS * radius)
        shared = []  # (face i, face j, distance of the edge from the nearest curve part)
        edge_owner = {}
        for i in outs:
            f = faces[i]
            for j in range(len(f)):
                e = (min(int(f[j]), int(f[(j + 1) % len(f)])), max(int(f[j]), int(f[(j + 1) % len(f)])))
                if e not in edge_owner:
                    edge_owner[e] = i
                    continue
                probe = [pos[e[0]], 0.5 * (pos[e[0]] + pos[e[1]]), pos[e[1]]]
                best = np.inf
                for a, b in parts[of]:
                    d = b - a
                    dist = max(np.linalg.norm(x - a - np.clip((x - a) @ d / (d @ d), 0, 1) * d) for x in probe)
                    best = min(best, dist)
                # distance of the edge from the face boundary (parts of curves within the
                # snap distance of the boundary count as the boundary)
                bd = 0.0
                for x in probe:
                    bx = np.inf
                    for c0, c1 in zip(P, np.roll(P, -1, axis=0)):
                        d = c1 - c0
                        bx = min(bx, np.linalg.norm(x - c0 - np.clip((x - c0) @ d / (d @ d), 0, 1) * d))
                    bd = max(bd, bx)
                shared.append((i, edge_owner[e], best if bd > snap else np.inf, best))

        def regions(m, strict):
            parent = {i: i for i in outs}

            def find(x):
                while parent[x] != x:
                    x = parent[x]
                return x

            for i, j, dist_inner, dist in shared:
                if (dist if strict else dist_inner) > m:
                    parent[find(i)] = find(j)
            return {i: find(i) for i in outs}

        fine, coarse = regions(20 * snap, True), regions(0.1 * snap, False)
        cell_of_fine, coarse_of_cell = {}, {}
        for i in outs:
            c = int(cell[i])
            assert cell_of_fine.setdefault(fine[i], c) == c, f"face {of}: a region free of curves is split into cells"
            assert coarse_of_cell.setdefault(c, coarse[i]) == coarse[i], f"face {of}: a cell crosses a curve"


def check_curves(mesh, mesh_id, curves, sub, pos, faces, tol, factor=20.0):
    """Every clipped curve segment is a union of output edges (up to ``factor * tol``),
    and no output face of that origin face has a curve through its interior."""
    m = factor * tol
    by_face = defaultdict(list)
    for i, f in enumerate(faces):
        by_face[int(sub.face_origin[i])].append(i)
    for of, a, b in clipped_curve_parts(mesh, mesh_id, curves):
        L = np.linalg.norm(b - a)
        if L <= 2 * m:
            continue
        d = (b - a) / L
        # coverage: intervals of output edges lying along the segment
        iv = []
        seen = set()
        for i in by_face[of]:
            f = faces[i]
            k = len(f)
            for j in range(k):
                e = (int(f[j]), int(f[(j + 1) % k]))
                if e in seen:
                    continue
                seen.add(e)
                pa, pb = pos[e[0]], pos[e[1]]
                ta, tb = (pa - a) @ d, (pb - a) @ d
                da = np.linalg.norm(pa - a - ta * d)
                db = np.linalg.norm(pb - a - tb * d)
                if da <= m and db <= m:
                    lo, hi = min(ta, tb), max(ta, tb)
                    if hi > -m and lo < L + m:
                        iv.append((lo, hi))
        iv.sort()
        reach = 0.0
        for lo, hi in iv:
            if lo > reach + m:
                break
            reach = max(reach, hi)
        assert reach >= L - m, f"face {of}: curve segment {a}->{b} not covered by output edges (to {reach} of {L})"
        # no output polygon crosses it: the part of the segment strictly inside a
        # polygon (by more than m from its edges) must be empty. Output polygons are
        # triangles (convex) where curves are.
        for i in by_face[of]:
            f = faces[i]
            if len(f) != 3:
                continue
            T = pos[f]
            nrm = np.cross(T[1] - T[0], T[2] - T[0])
            nrm /= np.linalg.norm(nrm)
            t0, t1 = 0.0, L
            for j in range(3):
                e = T[(j + 1) % 3] - T[j]
                inward = np.cross(nrm, e)
                inward /= np.linalg.norm(inward)
                # signed distance along the segment: s(t) = (a + t d - T[j]) . inward > m
                s0 = (a - T[j]) @ inward
                ds = d @ inward
                if abs(ds) < 1e-300:
                    if s0 <= m:
                        t0, t1 = 1.0, 0.0
                    continue
                tc = (m - s0) / ds
                if ds > 0:
                    t0 = max(t0, tc)
                else:
                    t1 = min(t1, tc)
            assert t1 - t0 <= 0, f"face {of}: output triangle {i} is crossed by curve segment {a}->{b}"


def random_lines_on(mesh_faces_box, rng, count, lo, hi, z=0.0, polyline=False):
    """``count`` random segments (or 3-point polylines) with ends in the box lo..hi."""
    out = []
    for _ in range(count):
        k = 3 if polyline else 2
        pts = np.column_stack([rng.uniform(lo[0], hi[0], k), rng.uniform(lo[1], hi[1], k), np.full(k, z)])
        out.append(pts)
    return out


def curves_on_grid(mesh, polylines, kind=1, mesh_id=0):
    """One Curve per (polyline, face whose bounding box it overlaps): the arrangement
    clips it to the face."""
    out = []
    V = mesh.vertices
    fb_lo = np.array([V[mesh.face(f)].min(axis=0) for f in range(mesh.face_count)])
    fb_hi = np.array([V[mesh.face(f)].max(axis=0) for f in range(mesh.face_count)])
    for pts in polylines:
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        hit = np.all(fb_lo[:, :2] <= hi[:2], axis=1) & np.all(fb_hi[:, :2] >= lo[:2], axis=1)
        for f in np.nonzero(hit)[0]:
            out.append(Curve(kind, pts, (mesh_id, int(f))))
    return out


# ------------------------------------------------------------------ random cases


def rand_rot(rng):
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(Q) < 0:
        Q[:, 0] *= -1
    return Q


def random_case(seed):
    """(mesh, curves, closed) of a random stress case. ``seed % 5``: 0 and 2 a quad grid,
    1 a randomly triangulated grid (curves: random lines, lines between grid vertices and
    half-vertices (through corners, along edges), lines within 1e-7..1e-5 of grid
    vertices, stars through one point; some 3-point polylines), 3 a closed box with
    random chords extended past the faces, 4 an L-shaped hexagon with a square
    neighbour. Grids are sometimes rotated into a general plane; curves are sometimes
    rounded to float32."""
    rng = np.random.default_rng(seed)
    kind = seed % 5
    n = int(rng.integers(2, 5))
    closed = False
    if kind in (0, 1, 2):
        m = grid(n)
        if kind == 1:
            tris = []
            for f in range(m.face_count):
                a, b, c, d = m.face(f)
                tris += [[a, b, c], [a, c, d]] if rng.uniform() < 0.5 else [[a, b, d], [b, c, d]]
            m = Mesh.from_faces("t", m.vertices, tris)
        lines = []
        for _ in range(int(rng.integers(3, 12))):
            mode = rng.integers(0, 4)
            if mode == 0:
                a, b = rng.uniform(-0.5, n + 0.5, 2), rng.uniform(-0.5, n + 0.5, 2)
            elif mode == 1:
                a, b = rng.integers(0, n + 1, 2) * 1.0, rng.integers(0, n + 1, 2) * 1.0
            elif mode == 2:
                a = rng.integers(0, n + 1, 2) + rng.normal(0, 1e-7, 2)
                b = rng.integers(0, n + 1, 2) + rng.normal(0, 1e-5, 2)
            else:
                a, b = np.array([n / 2 + 0.3, n / 2 - 0.2]), rng.uniform(-0.5, n + 0.5, 2)
            if np.linalg.norm(a - b) < 1e-3:
                continue
            if rng.uniform() < 0.3:
                mid = 0.5 * (a + b) + rng.normal(0, 0.3, 2)
                pts = np.array([(*a, 0), (*mid, 0), (*b, 0)])
            else:
                pts = np.array([(*a, 0), (*b, 0)])
            lines.append(pts)
        curves = curves_on_grid(m, lines)
    elif kind == 3:
        m = box((0, 0, 0), tuple(rng.uniform(0.5, 2, 3)))
        curves = []
        for f in range(m.face_count):
            P = m.face_points(f)
            for _ in range(int(rng.integers(0, 4))):
                pts = rng.dirichlet(np.ones(4) * 0.5, 2) @ P
                d = pts[1] - pts[0]
                curves.append(Curve(1, np.array([pts[0] - 0.3 * d, pts[1] + 0.3 * d]), (0, f)))
        closed = True
    else:
        P2 = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2), (3, 0), (3, 1)], dtype=np.float64)
        m = Mesh.from_faces("L", np.column_stack([P2, np.zeros(8)]), [[0, 1, 2, 3, 4, 5], [1, 6, 7, 2]])
        curves = []
        for _ in range(int(rng.integers(2, 10))):
            a, b = rng.uniform(-0.3, 3.1, 2), rng.uniform(-0.3, 2.3, 2)
            pts = np.array([(*a, 0), (*b, 0)])
            curves += [Curve(1, pts, (0, 0)), Curve(1, pts, (0, 1))]
    if kind != 3 and rng.uniform() < 0.5:
        Q, sh = rand_rot(rng), rng.uniform(-5, 5, 3)
        m = Mesh("r", m.vertices @ Q.T + sh, m.face_offsets, m.face_indices)
        curves = [Curve(1, c.points @ Q.T + sh, c.receiver) for c in curves]
    if rng.uniform() < 0.3:
        curves = [Curve(1, c.points.astype(np.float32).astype(np.float64), c.receiver) for c in curves]
    return m, curves, closed
