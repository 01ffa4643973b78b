"""Replanning after a stall: the seen-cell grid, the free start and the call into the planner.

The replanned route is planned as off-line (same planner settings) on the known map with the
unexpected points seen so far in the episode within ``reach_m`` of the robot added as small
circles (on the ``cell_m`` grid, at most ``max_cells``, nearest first; the short-term memory
has forgotten most of them, and an obstacle hiding between the IR rays may not be seen again
in time), except those on a moving obstacle's sweep. Obstacles farther on are left to the
avoider, as on the off-line route. Pure numpy.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from khepera_mj.navigation.moving import SweptRegion
from khepera_mj.navigation.params import ReplanParams
from planners.errors import PlanningError
from planners.roadmap import Plan, PlannerParams, plan
from planners.world import Circle, WorldMap

#: Lower clearances a replan tries at most after the planner's own (each is one planner call).
MAX_RELAXATIONS = 4


@dataclasses.dataclass(frozen=True)
class Replan:
    """A route found by :meth:`Replanner.replan`.

    Attributes:
        start_xy_m: Where the route starts: the robot, or the free point a straight lead-in
            from the robot reaches first.
        plan: The planner's result from there to the goal.
        clearance_m: The clearance it was planned with: the planner's, or a lower one of
            :attr:`ReplanParams.min_clearance_m`'s ladder when none kept the planner's (m).
    """

    start_xy_m: np.ndarray
    plan: Plan
    clearance_m: float


class Replanner:
    """Plans a new route from where the robot is, around what it has seen.

    Args:
        known_map: The map the robot was given.
        goal_xy_m: The goal (m).
        planner_params: The off-line planner's settings; ``None`` never replans.
        params: Replanning settings.
        rng: The planner's random roadmap nodes come from here.

    Attributes:
        replans: Routes found in this episode.
        failed_replans: Replans that found no route.
    """

    def __init__(
        self,
        known_map: WorldMap,
        goal_xy_m: Sequence[float],
        planner_params: PlannerParams | None,
        params: ReplanParams,
        rng: np.random.Generator,
    ) -> None:
        self.known_map = known_map
        self.goal_xy_m = np.asarray(goal_xy_m, dtype=float)
        self.planner_params = planner_params
        self.params = params
        self.rng = rng
        self.reset()

    def reset(self) -> None:
        """Nothing seen, no replans counted."""
        self._seen_cells: set[tuple[int, int]] = set()
        self.replans = 0
        self.failed_replans = 0

    @property
    def enabled(self) -> bool:
        """Whether replanning is on and a planner is there to replan with."""
        return self.params.enabled and self.planner_params is not None

    def observe(self, seen: np.ndarray) -> None:
        """Keeps this period's unexpected points (N, 2) on the ``seen_cell_m`` grid."""
        if len(seen):
            cells = np.round(np.asarray(seen) / self.params.seen_cell_m).astype(int)
            self._seen_cells.update(map(tuple, cells.tolist()))  # plain ints hash cheaper

    @property
    def seen_points(self) -> np.ndarray:
        """The centres (K, 2) of the seen cells, sorted (m)."""
        cells = np.array(sorted(self._seen_cells), dtype=float).reshape(-1, 2)
        return cells * self.params.seen_cell_m

    def world(self, xy: np.ndarray, sweep: SweptRegion | None = None) -> WorldMap:
        """The known map with the seen cells near ``xy`` added as circles (those on the
        sweep left out)."""
        p = self.params
        seen = self.seen_points
        if sweep is not None and len(sweep) and len(seen):
            seen = seen[~sweep.contains(seen)]
        seen = seen[np.hypot(*(seen - xy).T) <= p.reach_m]
        cells = np.unique(np.round(seen / p.cell_m), axis=0) * p.cell_m
        cells = cells[np.argsort(np.hypot(*(cells - xy).T), kind="stable")[: p.max_cells]]
        radius = p.cell_m / math.sqrt(2.0)
        extra = tuple(Circle(float(x), float(y), radius, "seen") for x, y in cells)
        known = self.known_map
        return WorldMap(known.width_m, known.height_m, known.obstacles + extra)

    def replan(self, xy: np.ndarray, sweep: SweptRegion | None = None) -> Replan | None:
        """A route from the robot at ``xy`` to the goal, or ``None`` (counted in
        ``failed_replans``).

        The planner starts where the robot's centre is clear of the inflated obstacles: at the
        robot, or at the nearest point reached by a straight segment that comes no nearer to
        anything than the robot already is (a stalled robot is usually inside an inflated
        region; see :func:`free_start`). Where no route keeps the planner's clearance, lower
        ones are tried (:meth:`clearances_m`): an unexpected obstacle in the one passage of a
        cluttered map otherwise leaves the robot stuck in front of it for good.
        """
        params = self.planner_params
        if params is None:
            raise ValueError("replan: no planner_params to replan with")
        if not self.params.exact_optimum:
            params = dataclasses.replace(params, exact_optimum=False)
        xy = np.asarray(xy, dtype=float)
        world = self.world(xy, sweep)
        for clearance in self.clearances_m():
            tried = dataclasses.replace(params, clearance_m=clearance)
            start = free_start(
                world,
                xy,
                tried.margin_m,
                self.params.free_start_reach_m,
                self.params.free_start_slack_m,
            )
            if start is None:
                continue
            try:
                route = plan(world, start, self.goal_xy_m, tried, self.rng)
            except PlanningError:
                continue
            self.replans += 1
            return Replan(start, route, clearance)
        self.failed_replans += 1
        return None

    def clearances_m(self) -> list[float]:
        """The clearances a replan tries, in order: the planner's, then lower ones evenly
        spaced down to :attr:`ReplanParams.min_clearance_m`, at most
        :attr:`ReplanParams.clearance_step_m` apart and at most :data:`MAX_RELAXATIONS` of them
        (wider apart when more would be needed; m)."""
        if self.planner_params is None:
            return []
        top = float(self.planner_params.clearance_m)
        floor, step = float(self.params.min_clearance_m), float(self.params.clearance_step_m)
        if floor >= top:
            return [top]
        count = min(math.ceil((top - floor) / step - 1e-9), MAX_RELAXATIONS)
        return [top] + [
            max(floor, round(top - (top - floor) * k / count, 12)) for k in range(1, count + 1)
        ]


def free_start(
    world: WorldMap, xy: np.ndarray, margin_m: float, reach_m: float, slack_m: float
) -> np.ndarray | None:
    """``xy`` if it is ``margin_m`` clear in ``world``, else the nearest such point (rings 1 cm
    apart out to ``reach_m``, 10 deg steps; on a ring, the clearest) whose straight segment
    from ``xy`` comes no nearer to anything than ``xy`` is, less ``slack_m``; ``None`` if there
    is none."""
    here = float(world.clearance(xy[None])[0])
    if here >= margin_m:
        return xy.copy()
    angles = np.radians(np.arange(0.0, 360.0, 10.0))
    unit = np.column_stack((np.cos(angles), np.sin(angles)))
    fractions = np.linspace(0.0, 1.0, 21)[1:]
    for radius in np.arange(0.01, reach_m + 1e-9, 0.01):
        ends = xy + radius * unit
        ok = world.clearance(ends) >= margin_m
        if not ok.any():
            continue
        segments = xy + fractions[None, :, None] * (ends[ok] - xy)[:, None, :]
        fine = (world.clearance(segments) >= here - slack_m).all(axis=1)
        if fine.any():
            candidates = ends[ok][fine]
            return candidates[int(np.argmax(world.clearance(candidates)))]
    return None
