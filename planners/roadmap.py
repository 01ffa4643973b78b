"""The paper's off-line planner (section IV, steps 1-6) plus an optional shortcutting step.

Steps as built here (world frame, metres; ``margin = robot_radius_m + clearance_m``):

1. ``node_count`` random nodes, uniform over the arena, kept where their clearance >= margin.
2. Between each node and its nearest neighbours (``neighbor_count``, raised like
   ``2 e ln K`` for large K so big roadmaps stay connected) that see each other,
   ``edge_control_points`` control points evenly spaced on the joining segment.
3. Each edge is the clamped cubic B-spline of those control points; a B-spline lies in the
   convex hull of its control points, so a collinear control polygon gives exactly the segment,
   and the edge is kept when the segment is collision-free (an exact closed-form test).
4. Start and goal joined to their nearest reachable (visible) nodes.
5. Dijkstra (scipy.sparse.csgraph) on edge lengths. If start and goal are not connected, nodes
   are added (the count doubled, up to ``max_node_count``) and steps 2-5 repeated; the notes
   say so.
6. The route's control points concatenated into one clamped cubic B-spline from start to goal.

Shortcutting (``shortcut=True``, the default; ``False`` reproduces the paper). Greedy node
skipping on the random-node route leaves it well above optimal, because the random nodes are
not where the optimum bends (numbers in ``docs/design-notes.md``); so the shortcut uses the
visibility-graph corners instead. The route is replaced by
the exact shortest path (:mod:`planners.visibility`) with every wrapped disc grown by
``hug_slack_m`` (or, if that is not free, the exact shortest path of the map inflated by
``margin + hug_slack_m``; then a third and a tenth of the slack). Control points go along it:
every ``control_spacing_m`` on segments and on each arc's circumscribed polygon (so the control
polygon is never inside a disc). The spline, which cuts its control polygon's corners by well
under the slack, hugs the optimum from the safe side: C2, clearance >= margin, length within
about 1-2 % of optimal. If all of that fails, the Dijkstra route pulled taut by greedy node
skipping is used, then the paper's. A route from the exact optimum does not use the roadmap
(steps 1-5), so it is built only on first access to the plan's roadmap fields, from a copy of
the random generator's state at the call (the same roadmap as building it at once).

Smoothing (``sharpness_1pm2``, default 250 1/m^2; with shortcutting only). Before the hug above
is tried, the exact optimum's corners are replaced by clothoid - arc - clothoid transitions
(:mod:`planners.smoothing`) built at 3/4 of the sharpness bound, around the optimum's discs
grown by ``hug_slack_m`` (the hug's own slack, so both routes keep the same clearance), and the
result is interpolated by a uniform clamped cubic B-spline with a knot every centimetre (or a
third of the shortest clothoid). That spline must pass the dense clearance check and have
|dcurvature/ds| <= the bound on the check samples; else the slack is relaxed as for the hug (a
third, a tenth) or the sharpness lowered (once per slack), and after that the unsmoothed hug is
used (the notes say so). The hug's spline is C2 too, but its curvature ramps from 0 to 1/r
within a few centimetres wherever a segment meets an arc (sharpness 3500-7300 1/m^2 on paper-s1
and three benchmark maps).

Every final spline is sampled every ``check_step_m`` (<= 1 mm) of arc and must have clearance
>= margin (less a 1e-9 m round-off allowance). Where it does not, control points are inserted
next to the offending spans, which pulls the curve onto its control polygon (collision-free),
and it is checked again, up to ``max_repairs`` times.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, field, fields, replace
from functools import cached_property

import networkx as nx
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from planners import validation
from planners.bspline import arc_length, clamped_cubic, curvature_derivative, dense_samples
from planners.errors import NoPathError, PlanningError
from planners.smoothing import fit_spline_control_points, smooth_corners
from planners.trajectory import ReferenceTrajectory
from planners.visibility import TangentPath, tangent_path
from planners.world import WorldMap, require_free

__all__ = ["Plan", "PlannerParams", "RoadmapEdge", "plan"]

# Round-off allowance of the final dense check: a spline lying exactly on a segment whose
# clearance is exactly the margin (e.g. a goal placed exactly at the margin from a wall) must not
# fail on the last bit of a float.
_CHECK_TOL_M = 1e-9


@dataclass(frozen=True)
class PlannerParams:
    """Settings of :func:`plan` (lengths in metres).

    Attributes:
        node_count: random nodes placed first (step 1; the paper used 9), >= 1.
        robot_radius_m: robot body radius (Khepera IV: 0.070 m), > 0.
        clearance_m: extra distance kept from obstacles and walls, >= 0.
        shortcut: True (default) adds the shortcutting step; False reproduces the paper.
        max_node_count: bound for the automatic node-count increase, >= node_count.
        neighbor_count: neighbours each node tries to join (step 2), >= 1.
        edge_control_points: control points per roadmap edge, both nodes included, >= 4.
        hug_slack_m: extra inflation of the path the shortcut spline hugs, and of the discs the
            smoothed route's corners turn around (m), > 0: clearance beyond the margin that a
            tracker's lag at a corner may use without entering it.
        control_spacing_m: control-point spacing along straight pieces (shortcut), > 0.
        max_repairs: rounds of control-point insertion allowed per spline, >= 0.
        check_step_m: arc-length step of the final collision check, in (0, 0.001].
        sharpness_1pm2: bound on the route's sharpness |dcurvature/ds| (1/m^2), > 0, or None.
            With shortcutting, the route is smoothed with clothoid transitions so that its
            curvature is continuous and changes at most this fast (see
            :mod:`planners.smoothing`); None keeps the unsmoothed hug of the optimum (its
            curvature ramps within a few centimetres at every arc). Ignored without
            shortcutting (the paper's route is left as the paper builds it). Default 250: the
            largest sharpness a Khepera IV (wheel base 0.1054 m) can follow at the reference's
            0.15 m/s cruise speed within the reference's 0.3 m/s^2 wheel-acceleration bound
            (0.3 / (0.0527 x 0.15^2) = 253), so the speed profile need not slow down for it;
            and sharp enough that the transitions fit between the two corners of a 0.05 m wall
            end at the 0.12 m margin (at 150 they overlap there, the corners merge and the
            grid-maze routes grow to 1.011 x the optimum).
        smooth_knot_spacing_m: knot spacing of the smoothed route's B-spline (m), > 0.
        exact_optimum: True (default) computes the exact shortest path first (the shortcut
            hugs it; ``Plan.ratio`` compares against it); False skips that step, which grows
            fast with the obstacle count (a replan around many seen points): the shortcut is
            then the roadmap route pulled taut, and the plan's optimum fields are nan/empty.
    """

    node_count: int = 9
    robot_radius_m: float = 0.07
    clearance_m: float = 0.05
    shortcut: bool = True
    max_node_count: int = 1152
    neighbor_count: int = 8
    edge_control_points: int = 5
    hug_slack_m: float = 0.01
    control_spacing_m: float = 0.1
    max_repairs: int = 12
    check_step_m: float = 0.001
    sharpness_1pm2: float | None = 250.0
    smooth_knot_spacing_m: float = 0.01
    exact_optimum: bool = True

    def __post_init__(self) -> None:
        validation.integer("node_count", self.node_count, minimum=1)
        validation.integer("max_node_count", self.max_node_count, minimum=1)
        if self.max_node_count < self.node_count:
            raise ValueError(
                f"max_node_count must be >= node_count={self.node_count}, got {self.max_node_count}"
            )
        validation.integer("neighbor_count", self.neighbor_count, minimum=1)
        validation.integer("edge_control_points", self.edge_control_points, minimum=4)
        validation.integer("max_repairs", self.max_repairs, minimum=0)
        if not isinstance(self.shortcut, bool):
            raise ValueError(f"shortcut must be a bool, got {self.shortcut!r}")
        if self.sharpness_1pm2 is not None:
            object.__setattr__(
                self,
                "sharpness_1pm2",
                validation.finite(
                    "sharpness_1pm2",
                    self.sharpness_1pm2,
                    minimum=0,
                    exclusive_minimum=True,
                    unit="1/m^2, or None",
                ),
            )
        if not isinstance(self.exact_optimum, bool):
            raise ValueError(f"exact_optimum must be a bool, got {self.exact_optimum!r}")
        for name in (
            "robot_radius_m",
            "hug_slack_m",
            "control_spacing_m",
            "smooth_knot_spacing_m",
        ):
            object.__setattr__(
                self,
                name,
                validation.finite(
                    name, getattr(self, name), minimum=0, exclusive_minimum=True, unit="m"
                ),
            )
        object.__setattr__(
            self,
            "clearance_m",
            validation.finite("clearance_m", self.clearance_m, minimum=0, unit="m"),
        )
        object.__setattr__(
            self,
            "check_step_m",
            validation.finite(
                "check_step_m",
                self.check_step_m,
                minimum=0,
                maximum=0.001,
                exclusive_minimum=True,
                unit="m",
            ),
        )

    @property
    def margin_m(self) -> float:
        """Inflation of obstacles and walls: robot radius + clearance (m)."""
        return self.robot_radius_m + self.clearance_m

    def scaled(self, factor: float) -> PlannerParams:
        """These settings with every length but ``check_step_m`` multiplied by ``factor`` (and
        the sharpness, 1/m^2, divided by its square)."""
        f = float(factor)
        sharp = None if self.sharpness_1pm2 is None else self.sharpness_1pm2 / (f * f)
        return replace(
            self,
            sharpness_1pm2=sharp,
            **{
                fl.name: getattr(self, fl.name) * f
                for fl in fields(self)
                if fl.name.endswith("_m") and fl.name != "check_step_m"
            },
        )


@dataclass(frozen=True, eq=False)
class RoadmapEdge:
    """One roadmap edge (steps 2-3): a clamped cubic B-spline between nodes ``u`` and ``v``.

    Attributes:
        u, v: node ids (rows of ``Plan.nodes``).
        control_points: (edge_control_points, 2) control points from node u to node v (m).
        length_m: curve length (m).
    """

    u: int
    v: int
    control_points: NDArray[np.float64]
    length_m: float

    def spline(self) -> BSpline:
        """The edge curve (parameter u in [0, 1])."""
        return clamped_cubic(self.control_points)


@dataclass(frozen=True, eq=False)
class Plan:
    """The result of :func:`plan`.

    The roadmap (``nodes``, ``edge_pairs``, ``edge_lengths_m``, ``route``, ``edges``,
    ``graph``) is built on first access where the route did not need it (see :func:`plan`).

    Attributes:
        control_points: (N, 2) control points of the final clamped cubic B-spline (step 6).
        waypoints: (M, 2) the collision-free polyline the control points were placed along.
        length_m: length of the final spline (m).
        optimal_length_m: length of the exact shortest path at the same margin (m).
        optimal_path: (P, 2) polyline of that shortest path (arcs sampled every 5 degrees).
        ratio: length_m / optimal_length_m.
        min_clearance_m: smallest clearance of the final spline on the check samples (m).
        max_sharpness_1pm2: largest |dcurvature/ds| of the final spline on the check samples
            (1/m^2).
        method: "paper", "smoothed" (shortcut to the shortest path with clothoid corners),
            "visibility" (shortcut to the hugged shortest path) or "roadmap-shortcut" (Dijkstra
            route pulled taut).
        notes: what was done (node counts raised, shortcut, repairs, ...).
        params: the settings used.
        start_xy, goal_xy: end points (m).
    """

    control_points: NDArray[np.float64]
    waypoints: NDArray[np.float64]
    length_m: float
    optimal_length_m: float
    optimal_path: NDArray[np.float64]
    ratio: float
    min_clearance_m: float
    max_sharpness_1pm2: float
    method: str
    notes: tuple[str, ...]
    params: PlannerParams
    start_xy: NDArray[np.float64]
    goal_xy: NDArray[np.float64]
    _roadmap: _LazyRoadmap = field(repr=False)

    @property
    def nodes(self) -> NDArray[np.float64]:
        """(K, 2) roadmap nodes (m); row 0 is the start, row K-1 the goal."""
        return self._roadmap.get().nodes

    @property
    def edge_pairs(self) -> NDArray[np.intp]:
        """(E, 2) node ids of the roadmap edges, rows sorted."""
        return self._roadmap.get().pairs

    @property
    def edge_lengths_m(self) -> NDArray[np.float64]:
        """(E,) lengths of the roadmap edges (m)."""
        return self._roadmap.get().lengths

    @property
    def route(self) -> tuple[int, ...]:
        """Dijkstra route as node ids from 0 (start) to K-1 (goal); empty if the roadmap
        never connected them (possible only with ``shortcut=True``)."""
        return self._roadmap.get().route

    @cached_property
    def edges(self) -> tuple[RoadmapEdge, ...]:
        """Every roadmap edge with its control points and length (built on first access)."""
        n = self.params.edge_control_points
        frac = np.linspace(0.0, 1.0, n)[:, None]
        out = []
        for (u, v), length in zip(
            self.edge_pairs.tolist(), self.edge_lengths_m.tolist(), strict=True
        ):
            a, b = self.nodes[u], self.nodes[v]
            cp = a + frac * (b - a)
            cp[-1] = b
            cp.setflags(write=False)
            out.append(RoadmapEdge(u, v, cp, length))
        return tuple(out)

    @cached_property
    def graph(self) -> nx.Graph:
        """The roadmap as a networkx Graph over node ids: edge attribute ``weight`` = length
        (m), node attribute ``xy`` (built on first access)."""
        graph = nx.Graph()
        graph.add_nodes_from(
            (n, {"xy": (float(x), float(y))}) for n, (x, y) in enumerate(self.nodes.tolist())
        )
        graph.add_weighted_edges_from(
            zip(
                self.edge_pairs[:, 0].tolist(),
                self.edge_pairs[:, 1].tolist(),
                self.edge_lengths_m.tolist(),
                strict=True,
            )
        )
        return graph

    def spline(self) -> BSpline:
        """The final clamped cubic B-spline from start to goal."""
        return clamped_cubic(self.control_points)

    def trajectory(
        self,
        speed_mps: float = 0.15,
        max_accel_mps2: float = 0.5,
        max_yaw_rate_radps: float = 3.0,
        samples_per_m: int = 200,
        max_wheel_accel_mps2: float | None = None,
        wheel_base_m: float | None = None,
    ) -> ReferenceTrajectory:
        """The reference trajectory along the final spline (see ReferenceTrajectory)."""
        return ReferenceTrajectory.from_control_points(
            self.control_points,
            speed_mps,
            max_accel_mps2,
            max_yaw_rate_radps,
            samples_per_m,
            max_wheel_accel_mps2,
            wheel_base_m,
        )


# ---------------------------------------------------------------------- roadmap (steps 1-5)
def _sample_free(
    world: WorldMap, count: int, margin: float, rng: np.random.Generator
) -> NDArray[np.float64]:
    """``count`` uniform random points with clearance >= margin (step 1)."""
    lo = np.array([margin, margin])
    hi = np.array([world.width_m - margin, world.height_m - margin])
    if np.any(hi <= lo):
        raise NoPathError(
            f"the arena {world.width_m} x {world.height_m} m has no room for the robot at margin "
            f"{margin:.3f} m: lower clearance_m or the robot radius"
        )
    got: list[NDArray[np.float64]] = []
    have = 0
    for _ in range(200):
        batch = rng.uniform(lo, hi, size=(max(2 * (count - have), 32), 2))
        batch = batch[world.clearance(batch) >= margin]
        got.append(batch[: count - have])
        have += len(got[-1])
        if have >= count:
            return np.vstack(got)
    raise NoPathError(
        f"could not place {count} random nodes in free space at margin {margin:.3f} m (the free "
        f"area is tiny): lower clearance_m"
    )


@dataclass
class _Roadmap:
    nodes: NDArray[np.float64]
    pairs: NDArray[np.intp]
    lengths: NDArray[np.float64]
    route: tuple[int, ...]
    candidates: int


def _distinct(values: NDArray[np.int64]) -> NDArray[np.int64]:
    """``np.unique`` of a 1-D integer array (sorted, distinct) by one sort."""
    s = np.sort(values)
    keep = np.ones(len(s), dtype=bool)
    keep[1:] = s[1:] != s[:-1]
    return s[keep]


class _RoadmapBuilder:
    """Steps 2-5 over a node set that grows between rounds, keeping what earlier rounds tested.

    Node ids: 0 the start, 1..count the random nodes, count + 1 the goal. The random nodes keep
    their ids when more are added, so the exact segment test of each pair of random nodes, and
    of the start and of the goal towards each node, is done once and looked up afterwards
    (:meth:`WorldMap.segments_free` answers each segment on its own: the same booleans as
    testing every round's candidates afresh). Start and goal test their nodes nearest first
    and stop once they know their k nearest visible ones. A round that leaves start and goal
    disconnected needs only that answer (connected components of the free edges); Dijkstra
    runs on the final round only. The roadmap is the one built from scratch on the final
    nodes, bit for bit.
    """

    def __init__(
        self, world: WorldMap, start: NDArray, goal: NDArray, params: PlannerParams
    ) -> None:
        self.world, self.start, self.goal, self.params = world, start, goal, params
        self.margin = params.margin_m
        # A pair (a, b), a < b, of node ids as one integer a * base + b: sorts as (a, b) does.
        self.base = params.max_node_count + 2
        self.tested_codes = np.empty(0, dtype=np.int64)  # random-node pairs tested, sorted
        self.tested_free = np.empty(0, dtype=bool)
        # Per end (start, goal): is the segment from it to node slot s free (1), blocked (0) or
        # not tested yet (-1); slot i is random node id i, slot base - 1 the goal (for the
        # start), slot 0 the start (for the goal).
        self.end_state = [np.full(self.base, -1, dtype=np.int8) for _ in range(2)]

    def _untested_pairs(self, codes: NDArray[np.int64]) -> NDArray[np.int64]:
        """The random-node pairs of ``codes`` (sorted, distinct) not tested yet."""
        tested = self.tested_codes
        if not len(tested):
            return codes
        return codes[tested[np.minimum(np.searchsorted(tested, codes), len(tested) - 1)] != codes]

    def _keep_pairs(self, new: NDArray[np.int64], free: NDArray[np.bool_]) -> None:
        merged = np.concatenate([self.tested_codes, new])
        order = np.argsort(merged, kind="stable")
        self.tested_codes = merged[order]
        self.tested_free = np.concatenate([self.tested_free, free])[order]

    def _end_order(self, which: int, nodes: NDArray) -> tuple[NDArray, NDArray]:
        """End ``which``'s (0 start, 1 goal) other node ids nearest first, and their slots."""
        k_all = len(nodes)
        end = 0 if which == 0 else k_all - 1
        others = np.delete(np.arange(k_all), end)
        order = others[np.argsort(np.hypot(*(nodes[others] - nodes[end]).T), kind="stable")]
        return order, np.where(order == k_all - 1, self.base - 1, order)

    def _undecided(self, which: int, slots: NDArray, k: int) -> NDArray[np.intp]:
        """Positions in ``slots`` not tested yet, or none when the k nearest visible are
        known (they come before the first untested one)."""
        known = self.end_state[which][slots]
        unknown = np.flatnonzero(known < 0)
        if len(unknown) and int(np.count_nonzero(known[: unknown[0]] == 1)) < k:
            return unknown
        return unknown[:0]

    def _test(self, segments: list[tuple[NDArray, NDArray]]) -> list[NDArray[np.bool_]]:
        """One exact segment test for several batches of segments (a[i], b[i])."""
        sizes = [len(a) for a, _ in segments]
        if not sum(sizes):
            return [np.zeros(0, dtype=bool) for _ in sizes]
        free = self.world.segments_free(
            np.vstack([a for a, _ in segments]), np.vstack([b for _, b in segments]), self.margin
        )
        return np.split(free, np.cumsum(sizes)[:-1])

    def build(self, random_nodes: NDArray, final: bool) -> _Roadmap:
        """Steps 2-5 on ``random_nodes``; Dijkstra only when start and goal are connected or
        on the ``final`` round (else ``route`` is empty)."""
        params = self.params
        nodes = np.vstack([self.start, random_nodes, self.goal])
        k_all = len(nodes)
        start_id, goal_id = 0, k_all - 1
        k = min(k_all - 1, max(params.neighbor_count, math.ceil(2.0 * math.e * math.log(k_all))))
        tree = cKDTree(nodes)
        _, nbr = tree.query(nodes, k=k + 1)
        nbr = np.asarray(nbr).reshape(k_all, -1)
        i = np.repeat(np.arange(k_all), nbr.shape[1] - 1)
        j = nbr[:, 1:].reshape(-1)
        mid = (i != start_id) & (i != goal_id) & (j != start_id) & (j != goal_id)
        i, j = i[mid], j[mid]
        codes = _distinct(np.minimum(i, j).astype(np.int64) * self.base + np.maximum(i, j))
        a, b = np.divmod(codes, self.base)
        codes = codes[a != b]
        candidates = len(codes)
        # The untested candidate pairs and each end's first batch of nodes (nearest first,
        # until its k nearest visible are known) in one segment test.
        new = self._untested_pairs(codes)
        ends_xy = (self.start, self.goal)
        orders = [self._end_order(which, nodes) for which in (0, 1)]
        batches = [self._undecided(which, slots, k)[: 2 * k] for which, (_, slots) in
                   enumerate(orders)]  # fmt: skip
        a, b = np.divmod(new, self.base)
        results = self._test(
            [(nodes[a], nodes[b])]
            + [
                (np.repeat(ends_xy[which][None], len(batch), 0), nodes[order[batch]])
                for which, ((order, _), batch) in enumerate(zip(orders, batches, strict=True))
            ]
        )
        if len(new):
            self._keep_pairs(new, results[0])
        codes = codes[self.tested_free[np.searchsorted(self.tested_codes, codes)]]
        # Step 4: start and goal keep their k nearest visible nodes.
        ends = []
        for which, end in enumerate((start_id, goal_id)):
            candidates += k_all - 1
            order, slots = orders[which]
            state = self.end_state[which]
            state[slots[batches[which]]] = results[1 + which]
            size = 8 * k
            while len(batch := self._undecided(which, slots, k)[:size]):
                (free,) = self._test(
                    [(np.repeat(ends_xy[which][None], len(batch), 0), nodes[order[batch]])]
                )
                state[slots[batch]] = free
                size *= 4  # few visible nodes (a dead end of a maze): few calls all the same
            near = order[state[slots] == 1][:k]
            ends.append(np.minimum(near, end) * self.base + np.maximum(near, end))
        codes = _distinct(np.concatenate([codes, *ends]))
        pairs = np.column_stack(np.divmod(codes, self.base)).astype(np.intp)
        lengths = np.hypot(*(nodes[pairs[:, 1]] - nodes[pairs[:, 0]]).T)
        adjacency = coo_matrix((lengths, (pairs[:, 0], pairs[:, 1])), shape=(k_all, k_all))
        if not final:
            _, labels = connected_components(adjacency, directed=False)
            if labels[start_id] != labels[goal_id]:
                return _Roadmap(nodes, pairs, lengths, (), candidates)
        # Step 5. Random nodes make ties between routes of equal length improbable, so the
        # route is the one networkx's Dijkstra finds too.
        _, previous = dijkstra(
            adjacency.tocsr(), directed=False, indices=start_id, return_predecessors=True
        )
        route: list[int] = []
        if previous[goal_id] >= 0:
            route.append(goal_id)
            while route[-1] != start_id:
                route.append(int(previous[route[-1]]))
            route.reverse()
        return _Roadmap(nodes, pairs, lengths, tuple(route), candidates)


def _grow_roadmap(
    world: WorldMap,
    start: NDArray,
    goal: NDArray,
    params: PlannerParams,
    rng: np.random.Generator,
    notes: list[str],
) -> _Roadmap:
    """Steps 1-5, with the node count doubled while start and goal stay disconnected."""
    margin = params.margin_m
    count = params.node_count
    random_nodes = _sample_free(world, count, margin, rng)
    builder = _RoadmapBuilder(world, start, goal, params)
    while True:
        roadmap = builder.build(random_nodes, final=count >= params.max_node_count)
        if roadmap.route or count >= params.max_node_count:
            break
        new_count = min(2 * count, params.max_node_count)
        notes.append(
            f"roadmap with {count} random nodes left start and goal disconnected; "
            f"raised node count to {new_count}"
        )
        random_nodes = np.vstack(
            [random_nodes, _sample_free(world, new_count - count, margin, rng)]
        )
        count = new_count
    notes.append(
        f"roadmap: {count} random nodes, {len(roadmap.pairs)} of {roadmap.candidates} candidate "
        f"edges collision-free"
    )
    if roadmap.route:
        pairs = map(tuple, roadmap.pairs.tolist())
        weight = dict(zip(pairs, roadmap.lengths.tolist(), strict=True))
        route_len = float(
            sum(weight[min(a, b), max(a, b)] for a, b in itertools.pairwise(roadmap.route))
        )
        notes.append(
            f"Dijkstra route: {len(roadmap.route)} nodes, polygon length {route_len:.4f} m"
        )
    for arr in (roadmap.nodes, roadmap.pairs, roadmap.lengths):
        arr.setflags(write=False)
    return roadmap


class _LazyRoadmap:
    """A plan's roadmap: built already, or built on first :meth:`get` from a copy of the
    random generator's state at the call (the same nodes as building it then)."""

    def __init__(
        self,
        built: _Roadmap | None = None,
        recipe: tuple[WorldMap, NDArray, NDArray, PlannerParams, np.random.Generator] | None = None,
    ) -> None:
        self._built, self._recipe = built, recipe

    def get(self) -> _Roadmap:
        if self._built is None:
            world, start, goal, params, rng = self._recipe
            self._built = _grow_roadmap(world, start, goal, params, rng, [])
            self._recipe = None
        return self._built


# ---------------------------------------------------------------------- spline fitting
@dataclass
class _Fit:
    control_points: NDArray[np.float64]
    spline: BSpline
    rounds: int
    inserted: int
    min_clearance_m: float
    check_u: NDArray[np.float64]  # the parameters of the dense check's samples
    max_sharpness_1pm2: float | None = None  # on those samples, where already computed


def _fit_spline(
    world: WorldMap, control_points: NDArray, margin: float, params: PlannerParams
) -> _Fit | None:
    """Check the spline of ``control_points`` densely; insert points where it collides."""
    cp = np.asarray(control_points, dtype=np.float64)
    start_count = len(cp)
    for rounds in range(params.max_repairs + 1):
        spline = clamped_cubic(cp)
        u, pts = dense_samples(spline, params.check_step_m)
        clr = world.clearance(pts)
        bad = clr < margin - _CHECK_TOL_M
        if not bad.any():
            return _Fit(cp, spline, rounds, len(cp) - start_count, float(clr.min()), u)
        if rounds == params.max_repairs:
            return None
        # Span i of a uniform clamped cubic is shaped by control points i..i+3: halve the three
        # control-polygon edges between them.
        spans = len(cp) - 3
        span = np.clip(np.floor(u[bad] * spans).astype(np.intp), 0, spans - 1)
        mark = np.zeros(len(cp) - 1, dtype=bool)
        for off in range(3):
            mark[span + off] = True
        where = np.flatnonzero(mark)
        cp = np.insert(cp, where + 1, 0.5 * (cp[where] + cp[where + 1]), axis=0)
    return None  # pragma: no cover


# The smoothed route is built at this fraction of the sharpness bound: the cubic B-spline that
# stores it overshoots its clothoids' sharpness where a clothoid meets a line or an arc (measured
# 12-25 % with 1 cm knots on the built-in and benchmark maps).
_SHARPNESS_DESIGN = 0.75


def _smoothed_fit(
    world: WorldMap, optimum: TangentPath, margin: float, params: PlannerParams, notes: list[str]
) -> tuple[_Fit, NDArray] | None:
    """The optimum with clothoid corners (:mod:`planners.smoothing`) as a checked B-spline.

    The corners turn around the optimum's discs grown by ``hug_slack_m``, the same slack the
    unsmoothed hug keeps, so that switching smoothing on changes the route's curvature and not
    its clearance (the slack is what a tracker's corner-cutting lag may use up without entering
    the margin). Where that spline is not clear (a grown disc reaches into a passage's other
    side), the slack is relaxed as for the hug: a third, then a tenth. Where its sharpness
    exceeds the bound (the cubic overshoots its clothoids where they meet lines or arcs), the
    route is rebuilt at 0.8 times the design sharpness, once per slack. None (with a note) when
    no attempt passes.
    """
    bound = float(params.sharpness_1pm2)
    slacks = (params.hug_slack_m, params.hug_slack_m / 3.0, params.hug_slack_m / 10.0)
    for slack in slacks:
        design = _SHARPNESS_DESIGN * bound
        for _ in range(2):
            route = smooth_corners(optimum, design, slack)
            if route is None:
                notes.append(
                    f"smoothing (slack {slack * 1e3:.2f} mm): clothoid transitions of sharpness "
                    f"{design:.1f} 1/m^2 do not fit between the corners (or the start/goal)"
                )
                break
            spirals = [p.length_m for p in route.pieces if p.sharpness_1pm2 != 0.0]
            spacing = min([params.smooth_knot_spacing_m, *(length / 3.0 for length in spirals)])
            cp = fit_spline_control_points(route, spacing)
            cp[0], cp[-1] = optimum.start_xy, optimum.goal_xy  # exactly, not to the last bit
            spline = clamped_cubic(cp)
            u, pts = dense_samples(spline, params.check_step_m)
            clr = world.clearance(pts)
            if clr.min() < margin - _CHECK_TOL_M:
                notes.append(
                    f"smoothing (slack {slack * 1e3:.2f} mm): spline {margin - clr.min():.2e} m "
                    f"inside the margin"
                )
                break
            sharp = float(np.abs(curvature_derivative(spline, u)).max())
            if sharp > bound:
                notes.append(
                    f"smoothing (slack {slack * 1e3:.2f} mm): spline sharpness {sharp:.1f} > "
                    f"{bound:.1f} 1/m^2 when built at {design:.1f}; rebuilt at 0.8 x"
                )
                design *= 0.8
                continue
            corners = sum(1 for p in route.pieces if p.curvature0_1pm == 0.0 and p.sharpness_1pm2)
            merged = sum(1 for p in optimum.pieces if p[0] == "arc") - corners
            notes.append(
                f"smoothing: clothoid corners of sharpness {design:.1f} 1/m^2 (bound "
                f"{bound:.1f}) around the optimum's discs grown by {slack * 1e3:.2f} mm"
                + (f", {merged} corner pairs merged" if merged > 0 else "")
                + f"; {len(cp)} control points {spacing * 1e3:.1f} mm of arc apart"
            )
            fit = _Fit(cp, spline, 0, 0, float(clr.min()), u, sharp)
            return fit, route.dense(params.control_spacing_m)[1]
    notes.append("smoothing: no attempt passed the clearance and sharpness checks; unsmoothed")
    return None


def _at_least_four(points: NDArray) -> NDArray:
    """Insert midpoints of the longest legs until the polyline has >= 4 points."""
    pts = np.asarray(points, dtype=np.float64)
    while len(pts) < 4:
        legs = np.hypot(*np.diff(pts, axis=0).T)
        k = int(np.argmax(legs))
        pts = np.insert(pts, k + 1, 0.5 * (pts[k] + pts[k + 1]), axis=0)
    return pts


def _hug_points(path: TangentPath, params: PlannerParams) -> NDArray:
    """Control points along a path of segments and arcs, never inside its discs.

    Segments get a point every ``control_spacing_m``; each arc is replaced by its circumscribed
    polygon (corners where the tangents at every 10 degrees or less meet, at radius
    ``r / cos(step / 2)``), so the whole polyline is at least ``r`` from each disc centre.
    """
    pts = [path.start_xy]
    for piece in path.pieces:
        if piece[0] == "line":
            a, b = piece[1], piece[2]
            n = max(1, math.ceil(float(np.hypot(*(b - a))) / params.control_spacing_m))
            pts.extend(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
        else:
            _, c, r, th0, dth = piece
            n = max(1, math.ceil(abs(dth) / math.radians(10.0)))
            step = dth / n
            th = th0 + step * (np.arange(n) + 0.5)
            corner = r / math.cos(0.5 * step)
            pts.extend(c + corner * np.column_stack([np.cos(th), np.sin(th)]))
            pts.append(c + r * np.array([math.cos(th0 + dth), math.sin(th0 + dth)]))
    out = np.vstack(pts)
    keep = np.ones(len(out), dtype=bool)
    keep[1:] = np.hypot(*np.diff(out, axis=0).T) > 1e-9
    out = out[keep]
    out[-1] = path.goal_xy
    return _at_least_four(out)


def _taut(world: WorldMap, points: NDArray, margin: float) -> NDArray:
    """Greedy shortcut of a collision-free polyline: from each kept vertex jump to the farthest
    later vertex it sees."""
    out = [0]
    i = 0
    n = len(points)
    while i < n - 1:
        later = np.arange(i + 1, n)
        ok = world.segments_free(np.repeat(points[i][None], len(later), 0), points[later], margin)
        j = int(later[np.flatnonzero(ok)[-1]]) if ok.any() else i + 1
        out.append(j)
        i = j
    return points[out]


def _route_control_points(nodes: NDArray, route: tuple[int, ...], per_edge: int) -> NDArray:
    """Step 6: the route's edge control points, concatenated (shared nodes once)."""
    frac = np.linspace(0.0, 1.0, per_edge)[:-1, None]
    pts = [nodes[a] + frac * (nodes[b] - nodes[a]) for a, b in itertools.pairwise(route)]
    return np.vstack([*pts, nodes[route[-1]][None]])


def _roadmap_now(
    world: WorldMap,
    start: NDArray,
    goal: NDArray,
    params: PlannerParams,
    rng: np.random.Generator,
    notes: list[str],
    optimum: TangentPath | None,
) -> _Roadmap:
    """Steps 1-5 from ``rng``; the paper's route needs start and goal connected."""
    roadmap = _grow_roadmap(world, start, goal, params, rng, notes)
    if not roadmap.route and not params.shortcut:
        exists = f" (a path exists: the optimum is {optimum.length_m:.3f} m)" if optimum else ""
        raise NoPathError(
            f"the roadmap did not connect start and goal with up to max_node_count="
            f"{params.max_node_count} random nodes{exists}: raise max_node_count (or "
            f"node_count), or lower clearance_m={params.clearance_m} to widen the passages"
        )
    if not roadmap.route:
        notes.append(
            f"roadmap did not connect start and goal with max_node_count={params.max_node_count}"
        )
    return roadmap


# ---------------------------------------------------------------------- plan
def plan(
    world: WorldMap,
    start_xy: ArrayLike,
    goal_xy: ArrayLike,
    params: PlannerParams,
    rng: np.random.Generator,
) -> Plan:
    """Plan a collision-free, curvature-continuous path from start to goal.

    Args:
        world: the known map.
        start_xy, goal_xy: end points (m, world frame).
        params: planner settings.
        rng: the only source of randomness (same seed, same plan, bit for bit): the roadmap's
            random nodes. Where the route does not need the roadmap (the default smoothed or
            hugged shortcut to the exact optimum), the roadmap is built on first access to
            the plan's roadmap fields from a copy of ``rng``'s state at this call, and ``rng``
            itself is not drawn from.

    Returns:
        The plan; its final spline has clearance >= params.margin_m on samples at most
        ``params.check_step_m`` apart.

    Raises:
        InvalidEndpointError: start or goal outside the arena or inside an inflated obstacle.
        NoPathError: no collision-free path (the message says which parameters to change).
        PlanningError: start and goal coincide.
    """
    if not isinstance(world, WorldMap):
        raise ValueError(f"world must be a WorldMap, got {type(world).__name__}")
    if not isinstance(params, PlannerParams):
        raise ValueError(f"params must be a PlannerParams, got {type(params).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    margin = params.margin_m
    start = require_free(world, "start", start_xy, margin)
    goal = require_free(world, "goal", goal_xy, margin)
    if np.array_equal(start, goal):
        raise PlanningError(f"start and goal are the same point ({start[0]}, {start[1]}) m")
    notes: list[str] = []

    # The exact optimum first: if it does not exist, no roadmap can find a path.
    optimum = tangent_path(world, start, goal, margin) if params.exact_optimum else None

    # Steps 1-5 (the roadmap) now where the route is built from it: the paper's, or without
    # the exact optimum; else only if the optimum's shortcuts below fail.
    roadmap: _Roadmap | None = None
    if not params.shortcut or optimum is None:
        roadmap = _roadmap_now(world, start, goal, params, rng, notes, optimum)

    fit: _Fit | None = None
    method = ""
    waypoints = np.empty((0, 2))
    if params.shortcut and params.sharpness_1pm2 is not None and optimum is not None:
        smoothed = _smoothed_fit(world, optimum, margin, params, notes)
        if smoothed is not None:
            fit, waypoints = smoothed
            method = "smoothed"
    if params.shortcut and fit is None:
        room = float(world.clearance(np.vstack([start, goal])).min()) - margin
        slacks = (params.hug_slack_m, params.hug_slack_m / 3.0, params.hug_slack_m / 10.0)
        # Cheap first: the optimum's own discs grown by the slack; else the exact optimum of
        # the map inflated by margin + slack.
        sources = [("offset", s) for s in slacks] + [("exact", s) for s in slacks]
        for source, slack in sources if optimum is not None else ():
            if source == "offset":
                hug = optimum.offset(slack)
            elif slack <= room:
                try:
                    hug = tangent_path(world, start, goal, margin + slack)
                except PlanningError:
                    hug = None
            else:
                hug = None
            if hug is None:
                continue
            points = _hug_points(hug, params)
            if not world.segments_free(points[:-1], points[1:], margin).all():
                notes.append(f"shortcut ({source}, slack {slack:.4f} m): polyline not free")
                continue
            fit = _fit_spline(world, points, margin, params)
            if fit is None:
                notes.append(f"shortcut ({source}, slack {slack:.4f} m): spline repair failed")
                continue
            waypoints = points
            method = "visibility"
            what = (
                "the optimum's discs grown by"
                if source == "offset"
                else "the shortest path of the map inflated by"
            )
            notes.append(
                f"shortcut: route replaced by {what} {slack:.4f} m, "
                f"{len(points)} control points along it"
            )
            break
        if fit is None and roadmap is None:
            roadmap = _roadmap_now(world, start, goal, params, rng, notes, optimum)
        if fit is None and roadmap.route:
            waypoints = _at_least_four(_taut(world, roadmap.nodes[list(roadmap.route)], margin))
            fit = _fit_spline(world, waypoints, margin, params)
            if fit is not None:
                method = "roadmap-shortcut"
                notes.append(f"shortcut: Dijkstra route pulled taut to {len(waypoints)} points")
    if fit is None and roadmap is None:
        roadmap = _roadmap_now(world, start, goal, params, rng, notes, optimum)
    if fit is None and roadmap.route:
        waypoints = _route_control_points(roadmap.nodes, roadmap.route, params.edge_control_points)
        fit = _fit_spline(world, waypoints, margin, params)
        if fit is not None:
            method = "paper"
            notes.append(f"step 6: route stored as {len(waypoints)} control points")
    if fit is None:
        why = (
            f"the roadmap did not connect start and goal with max_node_count="
            f"{params.max_node_count} random nodes and "
            if not roadmap.route
            else ""
        )
        raise NoPathError(
            f"{why}no curvature-continuous path cleared margin {margin:.3f} m after "
            f"{params.max_repairs} repair rounds: raise max_node_count (or node_count) or "
            f"max_repairs, or lower clearance_m={params.clearance_m}"
        )
    if fit.rounds:
        notes.append(f"spline repaired: {fit.rounds} rounds inserted {fit.inserted} control points")
    length = arc_length(fit.spline)
    max_sharpness = fit.max_sharpness_1pm2
    if max_sharpness is None:
        max_sharpness = float(np.abs(curvature_derivative(fit.spline, fit.check_u)).max())
    notes.append(
        f"final spline: {len(fit.control_points)} control points, length {length:.4f} m, "
        f"min clearance {fit.min_clearance_m:.4f} m (margin {margin:.3f} m) on "
        f"{params.check_step_m * 1e3:.1f} mm samples"
    )
    if roadmap is None:
        notes.append(
            "roadmap (steps 1-5): not needed by this route; built on first access to the "
            "plan's nodes, edges or route (the same nodes, from a copy of the generator's state)"
        )
        lazy = _LazyRoadmap(recipe=(world, start, goal, params, copy.deepcopy(rng)))
    else:
        lazy = _LazyRoadmap(built=roadmap)
    arrays = {
        "control_points": fit.control_points,
        "waypoints": waypoints,
        "optimal_path": optimum.polyline() if optimum is not None else np.empty((0, 2)),
    }
    for arr in arrays.values():
        arr.setflags(write=False)
    return Plan(
        _roadmap=lazy,
        length_m=length,
        optimal_length_m=optimum.length_m if optimum is not None else math.nan,
        ratio=length / optimum.length_m if optimum is not None else math.nan,
        min_clearance_m=fit.min_clearance_m,
        max_sharpness_1pm2=max_sharpness,
        method=method,
        notes=tuple(notes),
        params=params,
        start_xy=start.copy(),
        goal_xy=goal.copy(),
        **arrays,
    )
