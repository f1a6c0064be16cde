# SPDX-License-Identifier: GPL-3.0-or-later
"""D2 (EV / VE) backprojection updates as local reconnection of *ports*.

Ghali & Stewart §2.2 list four flatland cases for crossing a discontinuity line (one
endpoint replaces the other; a segment appears or disappears); in 3D the same events are
[GM90, DF94]'s: on the light plane, a *vertex* ``P`` of the visible region's arrangement
passes over a *line* ``l``:

* EV (light edge ``i`` x occluder vertex ``V``): ``P`` = projection of ``V`` with its cone
  ``C`` (union of the projected face corners at ``V``), ``l`` = light edge ``i`` with the
  light ``H`` on its left; the local visible region is ``H \\ C``.
* VE (light vertex ``j`` x occluder edge ``e``): ``P`` = the light vertex with its cone
  ``C`` (the light's corner), ``l`` = the projected edge with the occluder ``H`` on its
  left; the local visible region is ``C \\ H``.

The local model puts ``P`` at unit distance from ``l`` on side ``s`` and the other geometry
(ray directions, ``l``'s direction) at the crossing, so it is exact for an infinitesimal
crossing. Its boundary is a set of *chains* from in-ports to out-ports (the pieces that
run off to infinity). Crossing flips ``s``; the active ports stay the same and only their
pairing and the generators between them change. The update finds the old chains in the
cycles (consecutive generators; ties broken by distance to ``P``), cuts the cycles there
and reconnects them with the new chains, which inserts, removes or replaces a vertex or an
edge, and splits or merges cycles (a hole meeting the outer boundary) as needed.

Degenerate rays (parallel to ``l``, as in the jittered D1 decompositions of §4.2/4.4) are
given by a direction and a symbolic tilt: see :func:`local_chains`.
"""

from __future__ import annotations

import math

import numpy as np

from .visibility import Feature

__all__ = ["local_chains", "apply_chains", "UpdateError", "tilt_parallel"]

TWO_PI = 2.0 * math.pi


class UpdateError(Exception):
    """A symbolic update could not be applied (the caller falls back)."""


def _norm(a):
    a = math.fmod(a, TWO_PI)
    return a + TWO_PI if a < 0 else a


def _in_arcs(theta, arcs):
    for a0, a1, _, _ in arcs:
        w = _norm(a1 - a0)
        if _norm(theta - a0) <= w:
            return True
    return False


def tilt_parallel(arcs, side, meets, tol=1e-7, tilt=1e-9):
    """§4.2's jitter, symbolically: rays of ``arcs`` within ``tol`` rad of l's direction
    (0 or pi) whose feature is in ``meets`` lie along the D1 plane's other generator at x*.
    In the jittered configuration such a ray meets l far away (outside the infinitesimal
    local model) or never; ``meets[feature](side) -> bool`` says which, and the ray is
    tilted by ``tilt`` towards l (meeting it at distance ~1/tilt) or away from it."""

    def sn(a, f):
        k = round(a / math.pi)
        if f not in meets or abs(a - k * math.pi) >= tol:
            return a
        toward = meets[f](side)
        sgn = -side if toward else side  # sign of sin(angle)
        base = k * math.pi
        return base + (sgn * tilt if k % 2 == 0 else -sgn * tilt)

    return [(sn(a0, f0), sn(a1, f1), f0, f1) for a0, a1, f0, f1 in arcs]


def local_chains(arcs, ell, side, mode):
    """Chains of the local model (module docstring).

    ``arcs``: CCW arcs ``(theta0, theta1, feature0, feature1)`` of the cone at ``P`` in a
    frame where ``l`` runs along +x with ``H`` on its left (y > 0); ``feature0`` bounds the
    arc's start ray, ``feature1`` its end ray. ``side``: +1 if ``P`` is in ``H``. ``mode``:
    ``'EV'`` (region ``H \\ C``) or ``'VE'`` (region ``C \\ H``).

    Returns ``{in_port: (features, out_port)}``; ports are ``(feature, tag)`` with tag
    ``'-'``/``'+'`` for the two ends of ``l`` and ``'r0'``/``'r1'`` for arc rays.
    """
    s = float(side)
    P = (0.0, s)
    pieces = []  # (start, end, feature, start_port, end_port); points or None

    def in_C(q):
        dx, dy = q[0] - P[0], q[1] - P[1]
        if dx * dx + dy * dy < 1e-24:
            return None
        return _in_arcs(math.atan2(dy, dx), arcs)

    def in_H(q):
        return q[1] > 0.0

    # crossings of the arc rays with l
    rays = []  # (theta, feature, role)
    for a0, a1, f0, f1 in arcs:
        rays.append((a0, f0, "r0"))
        rays.append((a1, f1, "r1"))
    xs = []
    ray_cross = {}
    for idx, (th, f, role) in enumerate(rays):
        sy = math.sin(th)
        if abs(sy) < 1e-12:  # parallel to l (a D1 decomposition): never meets it
            continue
        if s * sy < 0.0:
            r = -s / sy
            xc = r * math.cos(th)
            ray_cross[idx] = (xc, r)
            xs.append(xc)
    xs = sorted(set(xs))
    ell_feat = ell
    # pieces of l
    bounds = [-math.inf] + xs + [math.inf]
    for a, b in zip(bounds[:-1], bounds[1:]):
        if a == -math.inf and b == math.inf:
            m = 0.0
        elif a == -math.inf:
            m = b - 1.0 - abs(b)
        elif b == math.inf:
            m = a + 1.0 + abs(a)
        else:
            m = 0.5 * (a + b)
        c = in_C((m, 0.0))
        keep = (not c) if mode == "EV" else bool(c)
        if not keep:
            continue
        pa = None if a == -math.inf else (a, 0.0)
        pb = None if b == math.inf else (b, 0.0)
        if mode == "EV":  # H on the left: along +x
            pieces.append((pa, pb, ell_feat, (ell_feat, "-") if pa is None else None,
                           (ell_feat, "+") if pb is None else None, None))
        else:  # H on the right: along -x
            pieces.append((pb, pa, ell_feat, (ell_feat, "+") if pb is None else None,
                           (ell_feat, "-") if pa is None else None, None))
    # pieces of rays (angle recorded for the pairing at P)
    for idx, (th, f, role) in enumerate(rays):
        c, sn = math.cos(th), math.sin(th)
        if idx in ray_cross:
            xc, r = ray_cross[idx]
            segs = [(0.0, r), (r, math.inf)]
        else:
            segs = [(0.0, math.inf)]
        for r0, r1 in segs:
            rm = 0.5 * (r0 + r1) if r1 != math.inf else r0 + 1.0 + r0
            q = (P[0] + rm * c, P[1] + rm * sn)
            keep = in_H(q) if mode == "EV" else not in_H(q)
            if not keep:
                continue
            p0 = P if r0 == 0.0 else (ray_cross[idx][0], 0.0)
            p1 = None if r1 == math.inf else (ray_cross[idx][0], 0.0)
            port = (f, role)
            # EV: C on the right; a start ray has C on its left walking outward: inward.
            # VE: C on the left; a start ray: outward.
            outward = (role == "r1") if mode == "EV" else (role == "r0")
            if outward:
                pieces.append((p0, p1, f, None, port if p1 is None else None, th if r0 == 0.0 else None))
            else:
                pieces.append((p1, p0, f, port if p1 is None else None, None, th if r0 == 0.0 else None))

    def key(p):
        return None if p is None else (round(p[0], 9), round(p[1], 9))

    starts = {}
    for i, pc in enumerate(pieces):
        if pc[0] is not None:
            starts.setdefault(key(pc[0]), []).append(i)
    chains = {}
    used = set()
    for i, pc in enumerate(pieces):
        if pc[0] is not None:
            continue
        feats = [pc[2]]
        in_port = pc[3]
        cur = i
        used.add(i)
        guard = 0
        while pieces[cur][1] is not None:
            guard += 1
            if guard > 4 * len(pieces) + 4:
                raise UpdateError("local model: chain does not close")
            endp = pieces[cur][1]
            cands = [j for j in starts.get(key(endp), []) if j not in used]
            if not cands:
                raise UpdateError("local model: dangling chain")
            if len(cands) > 1:
                back = pieces[cur][5]  # incoming along a ray into P: reversed = the ray angle
                if back is None:
                    raise UpdateError("local model: ambiguous vertex")
                cands.sort(key=lambda j: ((back - pieces[j][5]) % TWO_PI) or TWO_PI)
            cur = cands[0]
            used.add(cur)
            if pieces[cur][2] != feats[-1]:
                feats.append(pieces[cur][2])
        chains[in_port] = (tuple(feats), pieces[cur][4])
    # closed local loops (a light corner peeking past an edge, an occluder corner wholly
    # inside the light): pieces not reached from a port
    loops = []
    for i in range(len(pieces)):
        if i in used:
            continue
        feats = [pieces[i][2]]
        used.add(i)
        cur = i
        guard = 0
        while True:
            guard += 1
            if guard > 4 * len(pieces) + 4:
                raise UpdateError("local model: loop does not close")
            endp = pieces[cur][1]
            cands = [j for j in starts.get(key(endp), []) if j not in used]
            if not cands:
                break
            cur = cands[0]
            used.add(cur)
            if pieces[cur][2] != feats[-1]:
                feats.append(pieces[cur][2])
        while len(feats) > 1 and feats[0] == feats[-1]:
            feats.pop()
        loops.append(tuple(feats))
    return chains, loops


def _rot_eq(a, b):
    n = len(a)
    return n == len(b) and any(tuple(a[i:] + a[:i]) == tuple(b) for i in range(n))


def apply_chains(cycles, old, new, locate):
    """Replace the old chains by the new ones in ``cycles``.

    ``old``/``new``: ``(chains, loops)`` from :func:`local_chains`; the chains
    ``{in_port: (features, out_port)}`` have equal port sets; old closed loops must be
    cycles of their own and are removed, new ones are added.
    ``locate(cycle_index, start, length)`` -> a score (smaller = nearer the event) used to
    choose among several occurrences of a chain. Returns the new list of cycles; raises
    :class:`UpdateError` if an old chain is absent.
    """
    old, old_loops = old
    new, new_loops = new
    cycles = [tuple(c) for c in cycles]
    for lp in old_loops:
        hit = [i for i, c in enumerate(cycles) if _rot_eq(tuple(c), tuple(lp))]
        if not hit:
            raise UpdateError(f"closed chain {lp} not in the backprojection")
        del cycles[hit[0]]
    extra = [tuple(lp) for lp in new_loops]
    if not old and not new:
        return cycles + extra
    ins_old = set(old)
    ins_new = set(new)
    outs_old = {v[1] for v in old.values()}
    outs_new = {v[1] for v in new.values()}
    if ins_old != ins_new or outs_old != outs_new:
        raise UpdateError("ports differ between the two sides")
    cycles = [tuple(c) for c in cycles]
    occ = {}  # in_port -> (ci, start, length)
    taken = set()
    # longest chains first: they are the most specific
    for ip in sorted(old, key=lambda p: -len(old[p][0])):
        feats = old[ip][0]
        m = len(feats)
        cands = []
        for ci, c in enumerate(cycles):
            n = len(c)
            if m == n + 1 and feats[0] == feats[-1]:
                for st in range(n):
                    if all(c[(st + j) % n] == feats[j] for j in range(m - 1)):
                        cands.append((ci, st, m))
            elif m <= n:
                for st in range(n):
                    if all(c[(st + j) % n] == feats[j] for j in range(m)):
                        cands.append((ci, st, m))
        cands = [cd for cd in cands if not _overlaps(cd, taken, cycles)]
        if not cands:
            raise UpdateError(f"chain {feats} not in the backprojection")
        if len(cands) > 1:
            cands.sort(key=lambda cd: locate(*cd))
        cd = cands[0]
        occ[ip] = cd
        ci, st, m = cd
        n = len(cycles[ci])
        for j in range(min(m, n)):
            taken.add((ci, (st + j) % n))
    # outside arcs: after each chain, up to the next chain start in the same cycle
    by_cycle = {}
    for ip, (ci, st, m) in occ.items():
        by_cycle.setdefault(ci, []).append((st, m, ip))
    arc_after = {}  # out_port -> (features, next in_port)
    for ci, lst in by_cycle.items():
        c = cycles[ci]
        n = len(c)
        lst.sort()
        for k, (st, m, ip) in enumerate(lst):
            nst, _, nip = lst[(k + 1) % len(lst)]
            end = st + m  # first position after the chain (mod n)
            if m == n + 1:
                feats = ()
            else:
                ln = (nst - end) % n
                if len(lst) == 1:
                    ln = (st - end) % n
                feats = tuple(c[(end + j) % n] for j in range(ln))
            arc_after[old[ip][1]] = (feats, nip)
    out = [c for ci, c in enumerate(cycles) if ci not in by_cycle]
    done = set()
    for ip0 in new:
        if ip0 in done:
            continue
        seq = []
        ip = ip0
        guard = 0
        while ip not in done:
            guard += 1
            if guard > len(new) + 2:
                raise UpdateError("reconnection does not close")
            done.add(ip)
            feats, op = new[ip]
            seq.extend(feats)
            arc, ip = arc_after[op]
            seq.extend(arc)
        # merge consecutive duplicates (cyclically)
        merged = []
        for f in seq:
            if not merged or merged[-1] != f:
                merged.append(f)
        while len(merged) > 1 and merged[0] == merged[-1]:
            merged.pop()
        if len(merged) < 3:
            if len(merged) == 0:
                continue
            raise UpdateError("degenerate cycle after update")
        out.append(tuple(merged))
    return out + extra


def _overlaps(cd, taken, cycles):
    ci, st, m = cd
    n = len(cycles[ci])
    # the port features at the ends may be shared with a neighbouring chain (length-1
    # chains of the same line); interior positions may not
    if m <= 2:
        inner = range(m)
    else:
        inner = range(1, m - 1)
    return any((ci, (st + j) % n) in taken for j in inner)


# ---------------------------------------------------------------------------- D1 (§4)
def d1_case(generators, method) -> str:
    """Which §4 method applies to a D1 curve with these generator tags: ``'4.1'`` (face,
    chains), ``'4.3'`` / ``'4.4'`` (triangle / convex k-gon, symbolic) or ``'4.2'`` (two
    separate coplanar edges)."""
    faces = [g for g in generators if g[0] == "face"]
    if faces:
        return "4.1" if method == "chains" else "4.3/4.4"
    return "4.2"


def _face_data(ctx, m, f):
    geo = ctx.geo
    mesh = geo.scene.meshes[m]
    vids = [int(v) for v in mesh.face(f)]
    pts = mesh.vertices[vids]
    n = len(vids)
    nrm = geo.face_normal(m, f)
    E = np.roll(pts, -1, axis=0) - pts
    turn = np.einsum("ij,j->i", np.cross(E, np.roll(E, -1, axis=0)), nrm)
    convex = bool(np.all(turn >= -1e-12 * float(np.max(np.ptp(pts, axis=0))) ** 2))
    names = [geo.edge_name(m, vids[j], vids[(j + 1) % n]) for j in range(n)]
    return vids, pts, names, convex


FAR = Feature("far", -1, -1, -1)  # a clip edge of the face that projects beyond the light


def _clip_face(ctx, m, f, vids, pts, names):
    """The part of face ``f`` that can occlude x*: in front of the light plane (``h >=
    0``; the cut is the face's pierce line, feature edge ``-1``) and nearer the light than
    x* (``h < h(x*)``; the cut projects to infinity: :data:`FAR`). Returns
    ``(vids, pts, names)`` with ``vids[j] = -1`` for cut vertices."""
    geo = ctx.geo
    hx = geo.h(ctx.xs)
    hs = np.array([geo.h(p) for p in pts])
    top = hx * (1.0 - 1e-7)
    if np.all(hs >= 0.0) and np.all(hs < top):
        return vids, pts, names
    cuts = [(0.0, 1.0, Feature("occluder", m, f, -1)), (top, -1.0, FAR)]
    V = [(vids[j], pts[j], names[j]) for j in range(len(vids))]  # name = edge j -> j+1
    for level, sgn, cut_name in cuts:
        if not V:
            break
        out = []
        k = len(V)
        for j in range(k):
            va, pa, na = V[j]
            vb, pb, _ = V[(j + 1) % k]
            da, db = sgn * (geo.h(pa) - level), sgn * (geo.h(pb) - level)
            ina, inb = da >= 0, db >= 0
            if ina:
                out.append((va, pa, na))
            if ina != inb:
                w = da / (da - db)
                q = pa + w * (pb - pa)
                # entering: the new vertex starts edge na; leaving: it starts the cut
                out.append((-1, q, na if not ina else cut_name))
        V = out
    if len(V) < 3:
        return None  # no part of the face is between x* and the light
    return [v[0] for v in V], np.array([v[1] for v in V]), [v[2] for v in V]


def _lambda_params(ctx, pts):
    """Central projections of the face's vertices through x* onto the light plane, as
    parameters along their common line lambda (§4: at x* the face is seen edge-on)."""
    geo = ctx.geo
    P = np.array([geo.proj(ctx.xs, p) for p in pts])
    d = P[np.argmax(np.linalg.norm(P - P[0], axis=1))] - P[0]
    ln = float(np.linalg.norm(d))
    if ln == 0:
        raise UpdateError("face projects to a point")
    d = d / ln
    return (P - P[0]) @ d, P[0], d


def _line_at(ctx, feat):
    fid = ctx.table.ids([feat])
    X = np.asarray(ctx.xs, dtype=np.float64)[None, :]
    Nn = np.asarray(ctx.n, dtype=np.float64)[None, :]
    return ctx.table.lines(fid, X, Nn)[0]


def _meet_t(ctx, feat, origin, d):
    """lambda-parameter where ``feat``'s line (at x*) meets lambda."""
    l = _line_at(ctx, feat)
    # points origin + t d: l . (o + t d, 1) = 0
    a = l[0] * d[0] + l[1] * d[1]
    if abs(a) <= 1e-14 * max(abs(l[0]) + abs(l[1]), 1e-300):
        raise UpdateError("neighbour of the run is parallel to the D1 line")
    return -(l[0] * origin[0] + l[1] * origin[1] + l[2]) / a


def _ends_before(tv, t, toward, inc):
    """Does a chain edge ending at value ``tv`` end before the point ``t + toward * 0+``
    (symbolic tie), in the direction of the chain (increasing if ``inc``)?"""
    if inc:
        return tv < t or (tv == t and toward > 0)
    return tv > t or (tv == t and toward < 0)


def _find_edge_binary(chain_t, chain_edges, t, toward):
    """§4.1: the edge of a monotone chain (vertex parameters ``chain_t``) containing the
    point just on the ``toward`` side of t (binary search, O(log n)); a t at or beyond an
    end of the chain (a neighbour meeting the face at its extreme vertex) takes the end
    edge."""
    inc = chain_t[-1] >= chain_t[0]
    lo, hi = 0, len(chain_edges) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if _ends_before(chain_t[mid + 1], t, toward, inc):
            lo = mid + 1
        else:
            hi = mid
    return chain_edges[lo]


def _find_edge_radial(order_edges, order_t, t, toward):
    """The same edge by a walk along the chain (O(k), the symbolic mode's order)."""
    inc = order_t[-1] >= order_t[0]
    for i, e in enumerate(order_edges):
        if not _ends_before(order_t[i + 1], t, toward, inc):
            return e
    return order_edges[-1]


def _shared_vertex(ctx, feat, m, vids):
    """The index in ``vids`` of an endpoint of occluder edge ``feat`` that is a vertex of
    the face (so the two meet on lambda exactly there), or None."""
    if feat.kind != "occluder" or feat.mesh != m or feat.edge < 0:
        return None
    mesh = ctx.geo.scene.meshes[m]
    fv = mesh.face(feat.face)
    if feat.edge >= len(fv):
        return None
    a, b = int(fv[feat.edge]), int(fv[(feat.edge + 1) % len(fv)])
    hit = [j for j, v in enumerate(vids) if v >= 0 and v in (a, b)]
    return hit[0] if len(hit) == 1 else None


def _update_face(cycles, ctx, m, f, method, gen_feats):
    vids, pts, names, convex = _face_data(ctx, m, f)
    if convex:
        clipped = _clip_face(ctx, m, f, vids, pts, names)
        if clipped is None:
            # the face lies wholly beyond x* (or behind the light plane): seen edge-on from
            # x* it hides nothing on either side, so with no other generator in the plane
            # the backprojection does not change
            if gen_feats:
                raise UpdateError("face does not occlude x*, other generators in its plane")
            return cycles
        vids, pts, names = clipped
    n = len(vids)
    if not convex:
        method = "chains"  # §4.1 for non-convex faces (chains computed per run below)
        raise UpdateError("non-convex face: not supported (falls back)")
    tpar, origin, d = _lambda_params(ctx, pts)
    imin, imax = int(np.argmin(tpar)), int(np.argmax(tpar))
    idx_of = {nm: j for j, nm in enumerate(names)}
    Fset = set(names)
    U = [(imin + j) % n for j in range((imax - imin) % n)]  # edges imin -> imax
    D = [(imax + j) % n for j in range((imin - imax) % n)]  # edges imax -> imin
    chain_of = {e: ("U" if e in U else "D") for e in range(n)}

    def chain_arrays(ch):
        es = U if ch == "U" else D
        ts = [tpar[es[0]]] + [tpar[(e + 1) % n] for e in es]
        return ts, es

    if method == "symbolic":
        # apex t': the vertex most distant from the receiver's plane (§4.4)
        dist = np.abs((pts - ctx.xs) @ ctx.n)
        apex = int(np.argmax(dist))

    span = float(np.max(tpar) - np.min(tpar))
    tol_t = 1e-7 * span

    def locate(ch, t, toward):
        ts, es = chain_arrays(ch)
        if t < min(ts[0], ts[-1]) - tol_t or t > max(ts[0], ts[-1]) + tol_t:
            raise UpdateError("run end beyond the face")
        if method == "chains":
            return _find_edge_binary(ts, es, t, toward)
        return _find_edge_radial(es, ts, t, toward)

    def meet(feat):
        sv = _shared_vertex(ctx, feat, m, vids)
        if sv is not None:
            return float(tpar[sv])
        return _meet_t(ctx, feat, origin, d)

    out = []
    for c in cycles:
        m_ = len(c)
        inF = [ft in Fset for ft in c]
        if all(inF):
            # the whole face alone bounds a hole: seen from the other side of its plane
            # its edges come in the reverse cyclic order
            if set(c) != Fset or len(c) != n:
                raise UpdateError("cycle made of part of the face only")
            out.append(tuple(reversed(c)))
            continue
        if not any(inF):
            out.append(c)
            continue
        # rotate so that position 0 is not in F
        r0 = inF.index(False)
        cc = list(c[r0:] + c[:r0])
        fl = inF[r0:] + inF[:r0]
        new = []
        j = 0
        while j < m_:
            if not fl[j]:
                new.append(cc[j])
                j += 1
                continue
            k = j
            while k < m_ and fl[k]:
                k += 1
            run = cc[j:k]
            prev_f, next_f = cc[j - 1], cc[k % m_]
            if prev_f in gen_feats or next_f in gen_feats:
                raise UpdateError("run bounded by another generator of the D1 plane")
            t0 = meet(prev_f)
            t1 = meet(next_f)
            e_first, e_last = idx_of[run[0]], idx_of[run[-1]]
            if len(run) >= 2:
                fwd = (idx_of[run[1]] - e_first) % n == 1
            else:
                fwd = (tpar[(e_first + 1) % n] - tpar[e_first]) * (t1 - t0) > 0
            # directions along lambda of the run's first and last edges, as walked
            d_first = tpar[(e_first + 1) % n] - tpar[e_first]
            d_last = tpar[(e_last + 1) % n] - tpar[e_last]
            if not fwd:
                d_first, d_last = -d_first, -d_last
            opp = {"U": "D", "D": "U"}
            s_edge = locate(opp[chain_of[e_first]], t0, 1.0 if d_first > 0 else -1.0)
            e_edge = locate(opp[chain_of[e_last]], t1, -1.0 if d_last > 0 else 1.0)
            step = -1 if fwd else 1
            seq = [s_edge]
            e = s_edge
            guard = 0
            while e != e_edge:
                e = (e + step) % n
                seq.append(e)
                guard += 1
                if guard > n:
                    raise UpdateError("chain walk does not end")
            if any(names[e] == FAR for e in seq):
                raise UpdateError("replacement chain runs beyond x*'s level")
            new.extend(names[e] for e in seq)
            j = k
        # merge duplicates
        merged = []
        for ft in new:
            if not merged or merged[-1] != ft:
                merged.append(ft)
        while len(merged) > 1 and merged[0] == merged[-1]:
            merged.pop()
        out.append(tuple(merged))
    return out


def _gen_features(ctx, generators):
    geo = ctx.geo
    out = set()
    for g in generators:
        if g[0] == "light-edge":
            out.add(Feature("light", -1, -1, g[1]))
        elif g[0] == "edge":
            out.add(geo.edge_name(g[1], g[2], g[3]))
    return out


def update_d1(cycles, ctx, generators, method):
    """Update across a D1 curve (§4); raises :class:`UpdateError` where not applicable."""
    faces = [g for g in generators if g[0] == "face"]
    others = _gen_features(ctx, generators)
    if faces:
        if len(faces) > 1:
            raise UpdateError("several faces in one D1 plane")
        _, m, f = faces[0]
        return _update_face(cycles, ctx, m, f, method, others)
    return _update_edges(cycles, ctx, generators, method)


def _update_edges(cycles, ctx, generators, method):
    raise UpdateError("two-edge D1 update (4.2) not available here")


# ---------------------------------------------------------------------------- §4.2 sliver
def sliver_chains(segments, visible, far):
    """Chains of the boundary of a planar region given by ``visible(p)``, from a soup of
    labelled ``segments`` ``[(p0, p1, feature)]`` (the only places the boundary can run;
    each is split at every crossing with the others). A boundary piece is kept, oriented
    with the region on its left; pieces are joined at shared endpoints; ``far(p)`` marks
    endpoints outside the model (ports). Returns ``(chains, loops)`` as
    :func:`local_chains` does, ports being ``(feature, 'far')``."""
    segs = [(np.asarray(a, float), np.asarray(b, float), f) for a, b, f in segments]
    pieces = []
    for i, (a, b, f) in enumerate(segs):
        d = b - a
        ts = [0.0, 1.0]
        for j, (c, e, _) in enumerate(segs):
            if i == j:
                continue
            g = e - c
            den = d[0] * g[1] - d[1] * g[0]
            if den == 0.0:
                continue
            w = c - a
            t = (w[0] * g[1] - w[1] * g[0]) / den
            u = (w[0] * d[1] - w[1] * d[0]) / den
            if 0.0 < t < 1.0 and -1e-12 <= u <= 1.0 + 1e-12:
                ts.append(t)
        ts = sorted(set(ts))
        L = float(np.hypot(d[0], d[1]))
        if L == 0.0:
            continue
        nrm = np.array([-d[1], d[0]]) / L
        for t0, t1 in zip(ts[:-1], ts[1:]):
            if t1 - t0 < 1e-12:
                continue
            p0, p1 = a + t0 * d, a + t1 * d
            mid = 0.5 * (p0 + p1)
            dl = 1e-8 * (1.0 + abs(float(mid @ nrm)))  # across the piece: its own scale
            lv, rv = visible(mid + dl * nrm), visible(mid - dl * nrm)
            if lv and not rv:
                pieces.append((p0, p1, f))
            elif rv and not lv:
                pieces.append((p1, p0, f))

    def key(p):
        return (round(float(p[0]), 7), round(float(p[1]), 7))

    starts = {}
    for i, pc in enumerate(pieces):
        starts.setdefault(key(pc[0]), []).append(i)
    used = set()
    chains, loops = {}, []

    def walk(i):
        feats = [pieces[i][2]]
        used.add(i)
        cur = i
        while True:
            endp = pieces[cur][1]
            if far(endp):
                return feats, (pieces[cur][2], "far")
            cands = [j for j in starts.get(key(endp), []) if j not in used]
            if not cands:
                return feats, None
            if len(cands) > 1:
                raise UpdateError("two-edge model: ambiguous vertex")
            cur = cands[0]
            used.add(cur)
            if pieces[cur][2] != feats[-1]:
                feats.append(pieces[cur][2])

    for i, pc in enumerate(pieces):
        if far(pc[0]):
            feats, out = walk(i)
            if out is None:
                raise UpdateError("two-edge model: dangling chain")
            ip = (pc[2], "far")
            if ip in chains:
                raise UpdateError("two-edge model: repeated port")
            chains[ip] = (tuple(feats), out)
    for i in range(len(pieces)):
        if i in used:
            continue
        feats, out = walk(i)
        if out is not None:
            raise UpdateError("two-edge model: loop reaches far")
        while len(feats) > 1 and feats[0] == feats[-1]:
            feats.pop()
        loops.append(tuple(feats))
    return chains, loops
