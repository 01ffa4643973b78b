"""Distance-optimal baseline: the exact shortest path on the inflated map (tangent graph).

Inflating a box by ``margin_m`` gives a rounded rectangle: the hull of four discs of radius
``margin_m`` centred on its corners, each contributing only the quarter arc that faces outwards;
inflating a circle gives a disc of radius ``radius_m + margin_m``. The free space for the robot's
centre is the arena shrunk by ``margin_m`` minus these shapes. Its shortest paths are made of
straight segments tangent to the discs (a rounded rectangle's sides are the outer tangents of
its corner discs) and arcs of the discs, so this module builds the exact *tangent graph*:

- nodes: tangent points of every bitangent between discs (and from the start and goal points),
  one node per travel direction (counter-clockwise / clockwise) along the disc;
- edges: tangent segments, and arcs between consecutive tangent points on a disc travelled in
  the node's direction; both kept only when collision-free;
- Dijkstra on edge lengths (networkx's bidirectional search, on plain dicts).

Why exact tangents rather than polygons: a polygon inscribed in the arcs would give a lower bound
that is too low, a circumscribed one an "optimum" longer than some feasible paths; tangents give
the true optimum. The tests accept a segment or arc whose clearance is at least
``margin_m - 1e-9`` m, so round-off can only make the optimum shorter, never longer: it stays a
valid lower bound for any path whose clearance is at least ``margin_m``.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planners.errors import NoPathError
from planners.world import Box, WorldMap, require_free

__all__ = ["TangentPath", "shortest_path", "tangent_path"]

_TOL_M = 1e-9
_TWO_PI = 2.0 * math.pi
_ARC_CHECK_STEP_M = 0.01


@dataclass(frozen=True)
class TangentPath:
    """A shortest path as exact pieces.

    Attributes:
        length_m: exact length (m).
        pieces: ``("line", p, q)`` or ``("arc", centre, radius_m, theta0_rad, dtheta_rad)``
            (``dtheta_rad`` signed, positive counter-clockwise), in travel order.
        start_xy, goal_xy: the end points (m).
    """

    length_m: float
    pieces: tuple[tuple, ...]
    start_xy: NDArray[np.float64]
    goal_xy: NDArray[np.float64]

    def polyline(self, max_angle_step_rad: float = math.radians(5.0)) -> NDArray[np.float64]:
        """Vertices (M, 2): segment ends plus points on each arc at most this angle apart."""
        pts = [self.start_xy]
        for piece in self.pieces:
            if piece[0] == "line":
                pts.append(piece[2])
            else:
                _, c, r, th0, dth = piece
                n = max(1, math.ceil(abs(dth) / max_angle_step_rad - 1e-9))
                th = th0 + dth * np.arange(1, n + 1) / n
                pts.extend(c + r * np.column_stack([np.cos(th), np.sin(th)]))
        out = np.vstack(pts)
        keep = np.ones(len(out), dtype=bool)
        keep[1:] = np.hypot(*np.diff(out, axis=0).T) > 1e-12
        keep[-1] = True
        return out[keep]

    def offset(self, slack_m: float) -> TangentPath | None:
        """The same sequence of wrapped discs, each grown by ``slack_m``, re-tangented.

        A disc is grown by less (half the gap) where the start or the goal is closer than
        ``slack_m`` to it.

        Every arc keeps its disc and turning direction; the connecting segments are recomputed
        as the directed tangents between the grown discs, and a disc the new path no longer
        wraps is dropped. The result is not collision-checked. None if two consecutive grown
        discs admit no such tangent.
        """
        discs = []
        for p in self.pieces:
            if p[0] != "arc":
                continue
            c, r = p[1], p[2]
            # Grow less where the start or the goal is closer than slack_m to the disc, so that
            # the end points stay outside it (tangents from them exist).
            room = min(float(np.hypot(*(self.start_xy - c))), float(np.hypot(*(self.goal_xy - c))))
            grow = max(0.0, min(slack_m, 0.5 * (room - r)))
            discs.append((c, r + grow, 1.0 if p[4] > 0 else -1.0, abs(p[4])))
        for _ in range(len(discs) + 1):
            # Signed radius rho = sigma * r: travel direction d, left normal n, the tangent point
            # on a disc is c - rho n; consecutive discs need (c_b - c_a) . n = rho_b - rho_a.
            circles = [(c, s * r) for c, r, s, _ in discs]
            lines = tangent_chain(self.start_xy, self.goal_xy, circles)
            if lines is None:
                return None
            pieces: list[tuple] = []
            drop = None
            for i, (c, r, s, old) in enumerate(discs):
                a = lines[i][1] - c
                b = lines[i + 1][0] - c
                dth = math.atan2(b[1], b[0]) - math.atan2(a[1], a[0])
                dth = s * (math.remainder(s * dth, _TWO_PI) % _TWO_PI)
                if abs(dth) > old + math.pi:  # the wrap turned negative: disc not touched
                    drop = i
                    break
                pieces.append(("line", lines[i][0], lines[i][1]))
                pieces.append(("arc", c, r, math.atan2(a[1], a[0]), dth))
            if drop is not None:
                del discs[drop]
                continue
            pieces.append(("line", lines[-1][0], lines[-1][1]))
            length = 0.0
            for p in pieces:
                length += float(np.hypot(*(p[2] - p[1]))) if p[0] == "line" else p[2] * abs(p[4])
            return TangentPath(length, tuple(pieces), self.start_xy, self.goal_xy)
        return None  # pragma: no cover


# A box's corner discs: corner (which of x_min/x_max, y_min/y_max) and the start of its quarter
# arc, in the order _discs lists them; the arc's end points' cos/sin worked out once.
_CORNERS = (((1, 1), 0.0), ((0, 1), 0.5 * math.pi), ((0, 0), math.pi), ((1, 0), 1.5 * math.pi))
_CORNER_TRIG = np.array(
    [
        (math.cos(s), math.sin(s), math.cos(s + 0.5 * math.pi), math.sin(s + 0.5 * math.pi))
        for _, s in _CORNERS
    ]
)


def _discs(world: WorldMap, margin_m: float):
    """Centres (C, 2), radii (C,), sector start and width (rad) of the inflated map's discs."""
    centres, radii, lo, width, corner = [], [], [], [], []
    for ob in world.obstacles:
        if isinstance(ob, Box):
            xs, ys = (ob.x_min_m, ob.x_max_m), (ob.y_min_m, ob.y_max_m)
            for k, ((i, j), start) in enumerate(_CORNERS):
                centres.append((xs[i], ys[j]))
                radii.append(margin_m)
                lo.append(start)
                width.append(0.5 * math.pi)
                corner.append(k)
        else:
            centres.append((ob.x_m, ob.y_m))
            radii.append(ob.radius_m + margin_m)
            lo.append(0.0)
            width.append(_TWO_PI)
            corner.append(-1)
    c = np.array(centres, dtype=np.float64).reshape(-1, 2)
    r = np.array(radii, dtype=np.float64)
    lo_a = np.array(lo, dtype=np.float64)
    w_a = np.array(width, dtype=np.float64)
    k = np.array(corner, dtype=np.intp)
    if len(c):
        # A quarter arc is monotone in x and y: its bounding box spans its end points. A corner
        # disc whose quarter arc lies wholly outside the arena shrunk by the margin is dropped.
        trig = _CORNER_TRIG[np.maximum(k, 0)]
        e0x, e0y = c[:, 0] + margin_m * trig[:, 0], c[:, 1] + margin_m * trig[:, 1]
        e1x, e1y = c[:, 0] + margin_m * trig[:, 2], c[:, 1] + margin_m * trig[:, 3]
        inner_hi = (world.width_m - margin_m, world.height_m - margin_m)
        outside = (
            (np.maximum(e0x, e1x) < margin_m - _TOL_M)
            | (np.maximum(e0y, e1y) < margin_m - _TOL_M)
            | (np.minimum(e0x, e1x) > inner_hi[0] + _TOL_M)
            | (np.minimum(e0y, e1y) > inner_hi[1] + _TOL_M)
        )
        keep = (k < 0) | ~outside
        c, r, lo_a, w_a = c[keep], r[keep], lo_a[keep], w_a[keep]
    if len(c):
        # A corner disc whose centre lies strictly inside another obstacle is covered by that
        # obstacle's inflation (every arc point is within margin of it): drop it.
        covered = world.obstacle_clearance(c) < -_TOL_M
        keep = ~covered | (w_a >= _TWO_PI)
        c, r, lo_a, w_a = c[keep], r[keep], lo_a[keep], w_a[keep]
    return c, r, lo_a, w_a


def _in_sector(theta: NDArray, lo: NDArray, width: NDArray) -> NDArray[np.bool_]:
    rel = np.mod(theta - lo + 1e-9, _TWO_PI) - 1e-9
    return (rel <= width + 1e-9) | (width >= _TWO_PI)


def _bitangents(c, r, lo, w, n_points):
    """All candidate tangent segments between discs; the first ``n_points`` discs are points.

    Returns arrays P (S, 2), Q (S, 2), disc index of P and of Q.
    """
    n = len(c)
    ii, jj = np.triu_indices(n, k=1)
    d_vec = c[jj] - c[ii]
    d = np.hypot(d_vec[:, 0], d_vec[:, 1])
    ok = d > 1e-12
    ii, jj, d_vec, d = ii[ok], jj[ok], d_vec[ok], d[ok]
    e = d_vec / d[:, None]
    nrm = np.column_stack([-e[:, 1], e[:, 0]])
    ri, rj = r[ii], r[jj]
    both_points = (ii < n_points) & (jj < n_points)
    out_p, out_q, out_i, out_j = [], [], [], []

    def emit(rows, nu, p, q, nu_j):
        keep = _in_sector(np.arctan2(nu[:, 1], nu[:, 0]), lo[ii[rows]], w[ii[rows]])
        keep &= _in_sector(np.arctan2(nu_j[:, 1], nu_j[:, 0]), lo[jj[rows]], w[jj[rows]])
        out_p.append(p[keep])
        out_q.append(q[keep])
        out_i.append(ii[rows][keep])
        out_j.append(jj[rows][keep])

    # Point to point: the plain segment.
    sel = both_points
    out_p.append(c[ii[sel]])
    out_q.append(c[jj[sel]])
    out_i.append(ii[sel])
    out_j.append(jj[sel])
    # Each kind of tangent is worked out on the pairs that admit it only (the same numbers).
    # External tangents: normal nu with nu.(cj - ci) = ri - rj; points ci + ri nu, cj + rj nu.
    cos_e = (ri - rj) / d
    rows = np.flatnonzero((np.abs(cos_e) < 1.0 - 1e-12) & ~both_points)
    ce, ee, ne = cos_e[rows], e[rows], nrm[rows]
    ci, cj, rri, rrj = c[ii[rows]], c[jj[rows]], ri[rows, None], rj[rows, None]
    sin_e = np.sqrt(np.clip(1.0 - ce**2, 0.0, None))
    for sgn in (1.0, -1.0):
        nu = ce[:, None] * ee + sgn * sin_e[:, None] * ne
        emit(rows, nu, ci + rri * nu, cj + rrj * nu, nu)
    # Internal tangents (both discs of positive radius): nu.(cj - ci) = ri + rj;
    # points ci + ri nu, cj - rj nu.
    cos_i = (ri + rj) / d
    rows = np.flatnonzero((cos_i < 1.0 - 1e-12) & (ri > 0.0) & (rj > 0.0))
    ce, ee, ne = cos_i[rows], e[rows], nrm[rows]
    ci, cj, rri, rrj = c[ii[rows]], c[jj[rows]], ri[rows, None], rj[rows, None]
    sin_i = np.sqrt(np.clip(1.0 - ce**2, 0.0, None))
    for sgn in (1.0, -1.0):
        nu = ce[:, None] * ee + sgn * sin_i[:, None] * ne
        emit(rows, nu, ci + rri * nu, cj - rrj * nu, -nu)
    return (
        np.vstack(out_p),
        np.vstack(out_q),
        np.concatenate(out_i),
        np.concatenate(out_j),
    )


def tangent_path(
    world: WorldMap, start_xy: ArrayLike, goal_xy: ArrayLike, margin_m: float
) -> TangentPath:
    """The exact shortest collision-free path at ``margin_m`` as segments and arcs.

    Raises:
        InvalidEndpointError: start or goal is not free at ``margin_m``.
        NoPathError: start and goal are in different components of the free space.
    """
    if not (isinstance(margin_m, (int, float)) and math.isfinite(margin_m) and margin_m > 0.0):
        raise ValueError(f"margin_m must be a finite number > 0 m, got {margin_m!r}")
    start = require_free(world, "start", start_xy, margin_m)
    goal = require_free(world, "goal", goal_xy, margin_m)
    if np.array_equal(start, goal):
        return TangentPath(0.0, (), start, goal)

    dc, dr, dlo, dw = _discs(world, margin_m)
    c = np.vstack([start, goal, dc])
    r = np.concatenate([[0.0, 0.0], dr])
    lo = np.concatenate([[0.0, 0.0], dlo])
    w = np.concatenate([[_TWO_PI, _TWO_PI], dw])
    p, q, ip, iq = _bitangents(c, r, lo, w, n_points=2)

    # Exact test of the whole segment (its end points included).
    seg_ok = world.segments_free(p, q, margin_m, tol_m=_TOL_M)
    seg_ok &= np.hypot(*(q - p).T) > 1e-12
    p, q, ip, iq = p[seg_ok], q[seg_ok], ip[seg_ok], iq[seg_ok]
    n_seg = len(p)
    direction = q - p
    length = np.hypot(direction[:, 0], direction[:, 1])

    def orient(pt, disc):
        rad = pt - c[disc]
        s = np.sign(rad[:, 0] * direction[:, 1] - rad[:, 1] * direction[:, 0])
        return np.where(r[disc] > 0.0, s, 0.0)

    o_p, o_q = orient(p, ip), orient(q, iq)
    # A start or goal lying exactly on a disc's arc has no tangent to it: join it to the disc
    # directly, with zero-length links for both travel directions.
    t_pt, t_disc, t_o = [], [], []
    for pid, pt in ((0, start), (1, goal)):
        d = np.hypot(*(c[2:] - pt).T)
        ang = np.arctan2(pt[1] - c[2:, 1], pt[0] - c[2:, 0])
        on = (np.abs(d - r[2:]) <= 1e-9 * np.maximum(1.0, r[2:])) & _in_sector(ang, lo[2:], w[2:])
        for disc in (np.flatnonzero(on) + 2).tolist():
            for sigma in (1.0, -1.0):
                t_pt.append(pid)
                t_disc.append(disc)
                t_o.append(sigma)
    if t_pt:
        t_xy = c[np.array(t_pt)]
        p = np.vstack([p, t_xy])
        q = np.vstack([q, t_xy])
        ip = np.concatenate([ip, t_pt])
        iq = np.concatenate([iq, t_disc])
        o_p = np.concatenate([o_p, np.zeros(len(t_pt))])
        o_q = np.concatenate([o_q, t_o])
        length = np.concatenate([length, np.zeros(len(t_pt))])
        n_seg = len(p)
    # Node ids: 0 start, 1 goal; endpoint e of segment s travelled with orientation sigma:
    # 2 + 4 s + 2 e + (sigma < 0).
    seg_ids = np.arange(n_seg)

    def node_id(end, disc, sigma):
        ids = 2 + 4 * seg_ids + 2 * end + (sigma < 0)
        return np.where(disc < 2, disc, ids)

    fwd_u, fwd_v = node_id(0, ip, o_p), node_id(1, iq, o_q)
    bwd_u, bwd_v = node_id(1, iq, -o_q), node_id(0, ip, -o_p)

    graph = _Digraph()
    graph.add(fwd_u.tolist(), fwd_v.tolist(), length.tolist())
    graph.add(bwd_u.tolist(), bwd_v.tolist(), length.tolist())

    # Per-node geometry for arcs and path reconstruction.
    on_disc = np.concatenate([ip, iq])
    pts = np.vstack([p, q])
    ends = np.concatenate([np.zeros(n_seg, np.intp), np.ones(n_seg, np.intp)])
    segs = np.concatenate([seg_ids, seg_ids])
    real = on_disc >= 2
    on_disc, pts, ends, segs = on_disc[real], pts[real], ends[real], segs[real]
    theta = np.arctan2(pts[:, 1] - c[on_disc, 1], pts[:, 0] - c[on_disc, 0])
    rel = np.mod(theta - lo[on_disc] + 1e-9, _TWO_PI) - 1e-9
    # Both travel directions exist at every tangent point (the segment can be run both ways).
    ids_pos = 2 + 4 * segs + 2 * ends
    ids_neg = ids_pos + 1
    node_xy = {}
    for pos, neg, disc, th in zip(
        ids_pos.tolist(), ids_neg.tolist(), on_disc.tolist(), theta.tolist(), strict=True
    ):
        node_xy[pos] = (disc, th, 1.0)
        node_xy[neg] = (disc, th, -1.0)

    # Arcs between consecutive tangent points of each disc (by angle from the sector start),
    # and on a full circle from the last back to the first; per disc in disc order, the
    # consecutive ones first.
    order = np.lexsort((rel, on_disc))
    on_sorted = on_disc[order]
    rr = rel[order]
    same = on_sorted[1:] == on_sorted[:-1]  # pair (i, i + 1) of the sorted points on one disc
    cur = np.flatnonzero(same)
    last = np.flatnonzero(np.append(~same, True))  # each disc's last sorted point
    first = np.concatenate(([0], last[:-1] + 1))
    wrap = (last > first) & (w[on_sorted[last]] >= _TWO_PI) if len(order) else last[:0] > 0
    keys = np.concatenate([cur, last[wrap]])
    arc_from = np.concatenate([cur, last[wrap]])
    arc_to = np.concatenate([cur + 1, first[wrap]])
    drel_all = np.concatenate([rr[cur + 1] - rr[cur], rr[first[wrap]] + _TWO_PI - rr[last[wrap]]])
    arrange = np.argsort(keys, kind="stable")
    arc_from, arc_to, drel_all = arc_from[arrange], arc_to[arrange], drel_all[arrange]
    if len(arc_from):
        a_idx = order[arc_from]
        b_idx = order[arc_to]
        adisc = on_sorted[arc_from]
        alen = r[adisc] * drel_all
        arel0 = rr[arc_from]
        adrel = drel_all
        # Collision check of arc interiors by sampling (the ends are tangent points, already
        # checked); a missed sliver can only shorten the optimum, never lengthen it.
        n_s = np.maximum(np.ceil(alen / _ARC_CHECK_STEP_M).astype(np.intp), 1) + 1
        which = np.repeat(np.arange(len(alen)), n_s)
        frac = (np.arange(int(n_s.sum())) - np.repeat(np.cumsum(n_s) - n_s, n_s)) / np.repeat(
            n_s - 1, n_s
        )
        ang = lo[adisc[which]] + arel0[which] + frac * adrel[which]
        samples = c[adisc[which]] + r[adisc[which], None] * np.column_stack(
            [np.cos(ang), np.sin(ang)]
        )
        bad = world.clearance(samples) < margin_m - _TOL_M
        arc_ok = np.ones(len(alen), dtype=bool)
        arc_ok[which[bad]] = False
        a_idx, b_idx, alen = a_idx[arc_ok], b_idx[arc_ok], alen[arc_ok]
        # Counter-clockwise: a -> b on the "+" nodes; clockwise: b -> a on the "-" nodes.
        graph.add(ids_pos[a_idx].tolist(), ids_pos[b_idx].tolist(), alen.tolist())
        graph.add(ids_neg[b_idx].tolist(), ids_neg[a_idx].tolist(), alen.tolist())

    found = graph.bidirectional_dijkstra(0, 1)
    if found is None:
        raise NoPathError(_no_path_message(margin_m))
    total, route = found

    def xy_of(node: int) -> NDArray[np.float64]:
        if node == 0:
            return start
        if node == 1:
            return goal
        s, rest = divmod(node - 2, 4)
        return p[s] if rest // 2 == 0 else q[s]

    pieces: list[tuple] = []
    for u, v in itertools.pairwise(route):
        gu, gv = node_xy.get(u), node_xy.get(v)
        if (
            gu is not None
            and gv is not None
            and gu[0] == gv[0]
            and gu[2] == gv[2]
            and ((u - 2) // 4 != (v - 2) // 4)
        ):
            disc, th0, sigma = gu
            th1 = gv[1]
            dth = math.remainder(th1 - th0, _TWO_PI)
            if sigma > 0 and dth < 0.0:
                dth += _TWO_PI
            if sigma < 0 and dth > 0.0:
                dth -= _TWO_PI
            if abs(dth) <= 1e-12:
                continue
            last = pieces[-1] if pieces else None
            if (
                last is not None
                and last[0] == "arc"
                and np.array_equal(last[1], c[disc])
                and (last[4] * dth > 0.0)
            ):
                pieces[-1] = ("arc", last[1], last[2], last[3], last[4] + dth)
            else:
                pieces.append(("arc", c[disc].copy(), float(r[disc]), th0, dth))
        else:
            a, b = xy_of(u), xy_of(v)
            if np.hypot(*(b - a)) > 1e-12:
                pieces.append(("line", a.copy(), b.copy()))
    return TangentPath(float(total), tuple(pieces), start, goal)


class _Digraph:
    """Weighted directed graph as plain dicts, with networkx's bidirectional Dijkstra.

    Hand-written because building a networkx DiGraph of the tangent graph's thousands of edges
    costs more than searching it, and scipy's Dijkstra sums a path's length in another order
    (the last bits of the optimum's length would change, and a near-tie between two routes
    could resolve the other way). The search is networkx 3.6's ``bidirectional_dijkstra``
    step for step, on the same neighbour order (edges in insertion order; adding an edge again
    updates its weight in place), so it returns the same route and the same float total.
    """

    def __init__(self) -> None:
        self.succ: dict[int, dict[int, float]] = {}
        self.pred: dict[int, dict[int, float]] = {}

    def add(self, u: list[int], v: list[int], w: list[float]) -> None:
        """Add the edges u[i] -> v[i] of weight w[i] (m)."""
        succ, pred = self.succ, self.pred
        for a, b, weight in zip(u, v, w, strict=True):
            if a not in succ:
                succ[a], pred[a] = {}, {}
            if b not in succ:
                succ[b], pred[b] = {}, {}
            succ[a][b] = weight
            pred[b][a] = weight

    def bidirectional_dijkstra(self, source: int, target: int) -> tuple[float, list[int]] | None:
        """Length and node list of a shortest path, or None when there is none (or an end is
        not a node)."""
        if source not in self.succ or target not in self.succ:
            return None
        if source == target:
            return 0.0, [source]
        dists: list[dict[int, float]] = [{}, {}]
        preds: list[dict[int, int | None]] = [{source: None}, {target: None}]
        fringe: list[list] = [[], []]
        seen: list[dict[int, float]] = [{source: 0}, {target: 0}]
        c = itertools.count()
        heapq.heappush(fringe[0], (0, next(c), source))
        heapq.heappush(fringe[1], (0, next(c), target))
        neighbors = [self.succ, self.pred]
        finaldist = None
        meetnode = None
        direction = 1
        while fringe[0] and fringe[1]:
            direction = 1 - direction
            dist, _, v = heapq.heappop(fringe[direction])
            if v in dists[direction]:
                continue
            dists[direction][v] = dist
            if v in dists[1 - direction]:
                return finaldist, self._path(preds, meetnode)
            for w, cost in neighbors[direction][v].items():
                vw_length = dist + cost
                if w in dists[direction]:
                    continue  # non-negative weights: never shorter
                if w not in seen[direction] or vw_length < seen[direction][w]:
                    seen[direction][w] = vw_length
                    heapq.heappush(fringe[direction], (vw_length, next(c), w))
                    preds[direction][w] = v
                    if w in seen[1 - direction]:
                        finaldist_w = vw_length + seen[1 - direction][w]
                        if finaldist is None or finaldist > finaldist_w:
                            finaldist, meetnode = finaldist_w, w
        return None

    @staticmethod
    def _path(preds: list[dict], meet: int) -> list[int]:
        forward, node = [], meet
        while node is not None:
            forward.append(node)
            node = preds[0][node]
        forward.reverse()
        node = preds[1][meet]
        while node is not None:
            forward.append(node)
            node = preds[1][node]
        return forward


def _no_path_message(margin_m: float) -> str:
    return (
        f"no collision-free path exists between start and goal with the obstacles inflated by "
        f"{margin_m:.3f} m (robot radius + clearance): a passage narrower than "
        f"{2 * margin_m:.3f} m blocks them; lower clearance_m (or the robot radius), or move "
        f"the obstacles"
    )


def shortest_path(
    world: WorldMap, start_xy: ArrayLike, goal_xy: ArrayLike, margin_m: float
) -> tuple[float, NDArray[np.float64]]:
    """Length (m) and polyline (M, 2) of the shortest collision-free path at ``margin_m``.

    The length is exact (tangent segments plus arcs); the polyline has the segment ends and
    points on each arc at most 5 degrees apart (its chords cut the arcs slightly).

    Raises:
        InvalidEndpointError: start or goal is not free at ``margin_m``.
        NoPathError: no collision-free path exists.
    """
    path = tangent_path(world, start_xy, goal_xy, margin_m)
    return path.length_m, path.polyline()


def tangent_chain(
    start: NDArray, goal: NDArray, circles: list[tuple[NDArray, float]]
) -> list[tuple[NDArray, NDArray]] | None:
    """Directed tangent segments start -> circle 1 -> ... -> goal.

    ``circles`` holds (centre, signed radius sigma * rho); the tangent point on a circle is
    ``centre - sigma rho n`` with ``n`` the left normal of the travel direction. None where two
    consecutive circles admit no such tangent.
    """
    chain = [(start, 0.0), *circles, (goal, 0.0)]
    lines = []
    for (ca, ra), (cb, rb) in itertools.pairwise(chain):
        dv = cb - ca
        dist = float(np.hypot(*dv))
        if dist <= 1e-12:
            return None
        k = (rb - ra) / dist
        if abs(k) >= 1.0:
            return None
        e = dv / dist
        n = k * e + math.sqrt(1.0 - k * k) * np.array([-e[1], e[0]])
        lines.append((ca - ra * n, cb - rb * n))
    return lines
