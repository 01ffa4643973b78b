"""The reference the robot follows: its clock, connectors, the goal approach, resume alignment.

The planned reference is sampled at the navigator's own clock, which advances with the control
period while tracking, stops while avoiding or holding ("the reference waits") and runs faster
across a moving obstacle's sweep. After a ``clear-ahead`` exit it resumes at the nearest path
point at or ahead of where it waited; next to a known obstacle the robot first turns in place
towards the reference's heading, so that the tracker's transient cannot cut into the
obstacle's inflated region. After a ``path-regained`` exit the reference becomes a
*connector*: a straight segment from where the robot is to a join point on the planned path
beyond the obstacle, then the rest of the path (see :meth:`ReferenceFollower.join_point`); the
robot turns in place to face it first. Pure numpy.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence

import numpy as np

from controllers.kinematics import wrap_angle
from khepera_mj.navigation.params import GoalApproachParams, RejoinParams
from planners.trajectory import ReferenceTrajectory, TrajectorySample
from planners.world import WorldMap, distance_to_polyline

#: The reference's polyline, for the path checks, is sampled this finely (m).
PATH_STEP_M = 0.01


class Alignment(enum.Enum):
    """A turn in place before tracking resumes."""

    NONE = "none"
    CONNECTOR = "connector"  # to face a connector, a lead-in or a replanned route
    RESUME = "resume"  # to face the reference after a clear-ahead exit


class ReferenceFollower:
    """The reference being followed and its clock.

    Args:
        trajectory: The reference planned off-line.
        known_map: The map the robot was given.
        goal_xy_m: The goal (m).
        body_radius_m: The robot's body radius (m): the known obstacles' inflated region is
            this plus the ``known_clearance_m`` of the rejoin or goal-approach settings.
        rejoin: Rejoin settings.
        approach: Goal-approach settings.

    Attributes:
        trajectory: The reference followed now (the plan, a connector, a lead-in, a goal
            approach).
        time_s: The reference clock (s): ``trajectory`` is sampled there.
        aligning: The turn in place pending before tracking resumes.
        rejoining: Tracking resumed after a ``clear-ahead`` exit with an obstacle between the
            robot and the path (see :meth:`resume_at`): until the robot is back within
            ``distance_m`` of the path, every period looks for a clear connector to it.
    """

    def __init__(
        self,
        trajectory: ReferenceTrajectory,
        known_map: WorldMap,
        goal_xy_m: Sequence[float],
        body_radius_m: float,
        rejoin: RejoinParams,
        approach: GoalApproachParams,
    ) -> None:
        self._initial = trajectory
        self.known_map = known_map
        self.goal_xy_m = np.asarray(goal_xy_m, dtype=float)
        self.body_radius_m = float(body_radius_m)
        self.rejoin = rejoin
        self.approach = approach
        self.reset()

    def reset(self) -> None:
        """Back to the start of the off-line plan."""
        self.trajectory = self._planned = self._initial
        self._set_path()
        self.time_s = 0.0
        self.aligning = Alignment.NONE
        self.rejoining = False
        self._resume_tolerance_rad = self.rejoin.resume_align_rad
        self._pending: ReferenceTrajectory | None = None  # a new route after its lead-in

    def _set_path(self) -> None:
        self._path = self.trajectory.polyline(step_m=PATH_STEP_M)
        steps = np.hypot(*np.diff(self._path, axis=0).T)
        self._path_s = np.concatenate(([0.0], np.cumsum(steps)))

    @property
    def planned_route(self) -> ReferenceTrajectory:
        """The route to the goal: the off-line plan, or the latest one planned after a stall
        (``trajectory`` may be a connector or lead-in to it)."""
        return self._planned

    @property
    def path(self) -> np.ndarray:
        """The followed reference's polyline (P, 2), every ``PATH_STEP_M``."""
        return self._path

    @property
    def path_s(self) -> np.ndarray:
        """Arc length (m) of each point of :attr:`path`."""
        return self._path_s

    def sample(self) -> TrajectorySample:
        """The reference at the clock."""
        return self.trajectory.sample(self.time_s)

    def path_between(self, s0: float, s1: float) -> np.ndarray:
        """The polyline's points covering arc lengths ``[s0, s1]``."""
        i0, i1 = np.searchsorted(self._path_s, (s0, s1))
        return self._path[max(i0 - 1, 0) : min(i1 + 1, len(self._path))]

    # ------------------------------------------------------------------------------------------
    # The clock.

    def advance(self, dt_s: float, factor: float = 1.0) -> None:
        """Runs the clock on by ``dt_s`` (times ``factor``, when hurrying across a sweep)."""
        self.time_s += dt_s if factor == 1.0 else factor * dt_s

    def wait_at(self, s_m: float) -> None:
        """Sets the clock to where the reference reaches arc length ``s_m`` (it waits there)."""
        self.time_s = self.trajectory.time_at_arclength(s_m)

    @property
    def ran_out(self) -> bool:
        """Whether the clock is at or beyond the end of the reference."""
        return self.time_s >= self.trajectory.duration_s

    # ------------------------------------------------------------------------------------------
    # New references.

    def follow(self, trajectory: ReferenceTrajectory) -> None:
        """Tracking ``trajectory`` from its start, at rest, after a turn in place to face it."""
        self.trajectory = trajectory
        self._set_path()
        self.time_s = 0.0
        self.aligning = Alignment.CONNECTOR
        self.rejoining = False

    def take_pending(self) -> bool:
        """Follows the route waiting behind a lead-in, if there is one."""
        if self._pending is None:
            return False
        route, self._pending = self._pending, None
        self.follow(route)
        return True

    def adopt_route(self, xy: np.ndarray, start_xy: np.ndarray, points: np.ndarray) -> None:
        """A route replanned from ``start_xy`` through control ``points`` becomes the plan.

        When it starts at the robot it is followed at once; otherwise a straight lead-in from
        the robot to its start comes first, each after a turn in place (one spline through
        both would have a cusp where the route turns back).
        """
        old = self._planned
        self._planned = reference_like(old, points)
        if np.array_equal(start_xy, xy):
            self._pending = None
            self.follow(self._planned)
        else:
            self.follow(reference_like(old, np.linspace(xy, start_xy, 4)))
            self._pending = self._planned

    def connect(self, xy: np.ndarray, s_join: float) -> None:
        """A new reference from the robot, straight to the path at ``s_join``, then along the
        rest of the path to the goal (at the same speed limits, starting at rest)."""
        step = self.rejoin.connector_step_m
        old = self.trajectory
        end = old.positions_at_arclength(s_join)
        chord = float(np.hypot(*(end - xy)))
        n = max(3, math.ceil(chord / step))
        lead_in = xy + np.linspace(0.0, 1.0, n + 1)[:, None] * (end - xy)
        rest = np.arange(s_join + step, old.length_m, step)
        last = rest[-1] if len(rest) else s_join
        if old.length_m - last > 0.2 * step:
            rest = np.append(rest, old.length_m)
        points = np.vstack((lead_in, old.positions_at_arclength(rest)))
        self.follow(reference_like(old, points))

    def approach_goal(self, xy: np.ndarray) -> bool:
        """The reference ran out short of the goal (after an avoidance near its end, or while
        the robot lagged far behind it). A straight reference from here to the goal takes
        over, at the same speed, when that line keeps the robot's centre out of the known
        obstacles' inflated region (or no nearer than it is); otherwise the planned reference
        resumes at its point nearest the robot, so the robot never heads through a wall.

        Returns:
            Whether the reference changed (``False`` within 1 mm of the goal).
        """
        if np.hypot(*(self.goal_xy_m - xy)) < 1e-3:
            return False
        planned = self._planned
        self.rejoining = False
        inflation = self.body_radius_m + self.approach.known_clearance_m
        clear, _ = self._segments_out_of(inflation, xy, self.goal_xy_m[None])
        if clear[0]:
            self.trajectory = reference_like(planned, np.linspace(xy, self.goal_xy_m, 4))
            self.time_s = 0.0
        else:
            self.trajectory = planned
            s_near = float(planned.nearest_arclength(xy))
            if s_near >= planned.length_m - 1e-6:  # the nearest point is the end: no way on
                s_near = max(planned.length_m - self.approach.fallback_m, 0.0)
            self.time_s = planned.time_at_arclength(s_near)
        self._set_path()
        return True

    # ------------------------------------------------------------------------------------------
    # Where to rejoin after an avoidance.

    def nearest_ahead(self, xy: np.ndarray, s_wait: float) -> float:
        """The arc length of the path point nearest ``xy`` in ``[s_wait, s_wait + search_m]``."""
        return float(self.trajectory.nearest_arclength(xy, s_wait, self.rejoin.search_m))

    def resume_at(
        self,
        xy: np.ndarray,
        s_m: float,
        memory: np.ndarray | None = None,
        heading_rad: float | None = None,
    ) -> None:
        """Tracking resumes at arc length ``s_m`` of the reference (a ``clear-ahead`` exit),
        after a turn in place when the robot is next to a known obstacle (see
        :meth:`resume_aligns`).

        Where the straight way back to that point is not clear (:meth:`way_back_clear`, with
        the remembered points ``memory``), the avoider has left the robot on the far side of
        the obstacle from the path, and the tracker, closing on a reference point beyond it,
        would cut round it (into a known obstacle's inflated region where one is near):
        :attr:`rejoining` is set, and :meth:`rejoin_point` offers a connector once one is
        clear.

        The turn in place next to a known obstacle ends within ``resume_align_rad`` of the
        reference's heading, or within ``resume_align_toward_rad`` where the robot's heading
        ``heading_rad`` (when given) closes on the known map faster than the reference's does:
        a heading error of 20-30 deg towards a wall the robot is 1-2 cm outside the inflated
        region of is enough for the tracker's transient to cross into it.
        """
        self.time_s = self.trajectory.time_at_arclength(s_m)
        self.aligning = Alignment.RESUME if self.resume_aligns(xy) else Alignment.NONE
        self._resume_tolerance_rad = self.rejoin.resume_align_rad
        if self.aligning is Alignment.RESUME and heading_rad is not None:
            reference = self.trajectory.sample_at_arclength(s_m).heading_rad
            if self._closing_rate(xy, heading_rad) < min(self._closing_rate(xy, reference), 0.0):
                self._resume_tolerance_rad = self.rejoin.resume_align_toward_rad
        points = np.zeros((0, 2)) if memory is None else memory
        self.rejoining = not self.way_back_clear(xy, s_m, points)

    def _closing_rate(self, xy: np.ndarray, heading_rad: float, step_m: float = 0.02) -> float:
        """How the known map's clearance changes over ``step_m`` along ``heading_rad`` from
        ``xy`` (m; negative: closing on an obstacle)."""
        ahead = xy + step_m * np.array([math.cos(heading_rad), math.sin(heading_rad)])
        both = self.known_map.clearance(np.vstack((xy, ahead)))
        return float(both[1] - both[0]) - 1e-9

    def way_back_clear(self, xy: np.ndarray, s_m: float, memory: np.ndarray) -> bool:
        """Whether the robot is within ``distance_m`` of the path point at arc length
        ``s_m``, or the straight segment to it keeps clear of the known map's inflated region
        and of the remembered points (M, 2) as a connector must (see :meth:`join_point`)."""
        end = self.trajectory.positions_at_arclength(np.array([float(s_m)]))
        if float(np.hypot(*(end[0] - xy))) <= self.rejoin.distance_m:
            return True
        ok, _ = self._straight_ways(xy, end, memory)
        return bool(ok[0])

    def rejoin_point(self, xy: np.ndarray, s_now: float, memory: np.ndarray) -> float | None:
        """While :attr:`rejoining`: the join point of a clear connector from ``xy`` (see
        :meth:`join_point`, searched from the path point nearest the robot at or beyond the
        reference's arc length ``s_now``), or ``None`` while there is none. Once the robot is
        within ``distance_m`` of the path, rejoining ends (``None``)."""
        s_near = self.nearest_ahead(xy, s_now)
        near = self.trajectory.positions_at_arclength(np.array([s_near]))[0]
        if float(np.hypot(*(near - xy))) <= self.rejoin.distance_m:
            self.rejoining = False
            return None
        return self.join_point(xy, s_near, s_now, memory)

    def resume_aligns(self, xy: np.ndarray) -> bool:
        """Whether tracking, resumed at the nearest path point after a ``clear-ahead`` exit,
        starts with a turn in place (until the heading is within ``resume_align_rad`` of the
        reference's): only next to a known obstacle, where the tracker's transient from a
        large heading error would cut into its inflated region (body radius plus
        ``known_clearance_m``). Elsewhere it costs time and changes nothing."""
        here = float(self.known_map.clearance(np.asarray(xy, dtype=float)[None])[0])
        return here < self._rejoin_inflation_m + self.rejoin.resume_align_near_m

    def alignment_turn(self, heading_error_rad: float) -> float | None:
        """The turn rate (rad/s) of the pending turn in place, or ``None`` when there is none
        or the heading is already within the alignment's tolerance."""
        if self.aligning is Alignment.NONE:
            return None
        r = self.rejoin
        resume = self.aligning is Alignment.RESUME
        tolerance = self._resume_tolerance_rad if resume else r.align_rad
        if not abs(heading_error_rad) > tolerance:
            return None
        return float(np.clip(3.0 * heading_error_rad, -r.turn_radps, r.turn_radps))

    def regained(self, xy: np.ndarray, s_near: float, s_wait: float, memory: np.ndarray) -> bool:
        """The ``path-regained`` test: the robot is within ``distance_m`` of the reference at
        ``s_near``, at least ``progress_m`` beyond where it waited, and the path for
        ``window_m`` from there is clear of the remembered points."""
        r = self.rejoin
        on_path = np.hypot(*(self.trajectory.positions_at_arclength(s_near) - xy))
        window = self.path_between(s_near, s_near + r.window_m)
        return not (
            on_path > r.distance_m
            or s_near < s_wait + r.progress_m
            or blocked(window, memory, self.body_radius_m + r.path_margin_m)
        )

    @property
    def _rejoin_inflation_m(self) -> float:
        return self.body_radius_m + self.rejoin.known_clearance_m

    def _segments_out_of(
        self, inflation_m: float, xy: np.ndarray, ends: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Whether the straight segment from ``xy`` to each end (C, 2) keeps the robot's centre
        ``inflation_m`` from the known map, or, where the robot already is nearer, no nearer
        to it than it is; and the segments' samples (C, K, 2), 1 cm apart at most."""
        reach = np.hypot(*(ends - xy).T)
        k = max(2, math.ceil(float(reach.max()) / 0.01) + 1)
        samples = xy + np.linspace(0.0, 1.0, k)[None, :, None] * (ends - xy)[:, None, :]
        here = float(self.known_map.clearance(xy[None])[0])
        needed = min(inflation_m, here) - 1e-6
        return _all_clear(self.known_map, samples, reach / (k - 1), needed), samples

    def _straight_ways(
        self, xy: np.ndarray, ends: np.ndarray, memory: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Whether the straight segment from ``xy`` to each end (C, 2) keeps the centre
        ``known_clearance_m`` beyond the body radius from the known map and the body
        ``body_margin_m`` from every remembered point (M, 2), never coming nearer to either
        than the robot already is; and each segment's smallest distance to each point (C, M),
        over its samples (``inf`` for a segment that already fails the known-map test)."""
        ok, samples = self._segments_out_of(self._rejoin_inflation_m, xy, ends)
        if not len(memory):
            return ok, np.zeros((len(ends), 0))
        body = self.body_radius_m + self.rejoin.body_margin_m
        now = np.hypot(*(memory - xy).T)  # (M,)
        gaps = np.full((len(ends), len(memory)), np.inf)
        rows = np.flatnonzero(ok)
        if len(rows):
            gaps[rows] = _sampled_gaps(samples[rows], xy, ends[rows], memory)
            ok &= (gaps >= np.minimum(body, now)[None] - 1e-6).all(axis=1)
        return ok, gaps

    def join_point(
        self, xy: np.ndarray, s_from: float, s_wait: float, memory: np.ndarray
    ) -> float | None:
        """The first arc length in ``[s_from, s_wait + search_m]`` the robot can rejoin at.

        A candidate is at least ``lead_m`` from the robot (or the path's end); the straight
        connector from the robot to it keeps the body ``body_margin_m`` from the remembered
        points and the centre ``known_clearance_m`` beyond the body radius from the known map,
        never coming nearer to either than the robot already is; and the path for
        ``window_m`` beyond it is clear of the remembered points.
        """
        r = self.rejoin
        margin = self.body_radius_m + r.path_margin_m
        length = self.trajectory.length_m
        s_to = min(s_wait + r.search_m, length)
        if s_to < s_from:
            return None
        candidates = np.arange(s_from, s_to + 1e-9, r.join_step_m)
        if s_to >= length and candidates[-1] < length:
            candidates = np.append(candidates, length)
        ends = self.trajectory.positions_at_arclength(candidates)
        reach = np.hypot(*(ends - xy).T)
        lead = min(r.lead_m, float(reach[-1])) if s_to >= length else r.lead_m
        far = reach >= lead - 1e-9
        if not far.any():
            return None
        candidates, ends = candidates[far], ends[far]
        ok, gaps = self._straight_ways(xy, ends, memory)
        if len(memory):
            rel = memory - xy
            # Once the robot faces along the connector, a point in its front cone within the
            # path margin would start a new avoidance: none may be there.
            direction = np.arctan2(*(ends - xy)[:, ::-1].T)
            relative = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0])[None] - direction[:, None])
            front = np.abs(np.asarray(relative)) < r.front_half_angle_rad
            ok &= ~(front & (gaps < margin)).any(axis=1)
        for s_join in candidates[ok]:
            window = self.path_between(s_join, s_join + r.window_m)
            if not blocked(window, memory, margin):
                return float(s_join)
        return None


#: Every this many samples of a segment are measured first (see :func:`_all_clear`).
_COARSE_STRIDE = 4


def _all_clear(
    known_map: WorldMap, samples: np.ndarray, spacing_m: np.ndarray, needed_m: float
) -> np.ndarray:
    """Whether every sample (C, K, 2) of each segment has a known-map clearance of at least
    ``needed_m``: ``(known_map.clearance(samples) >= needed_m).all(axis=1)``, the same answer.

    The clearance is 1-Lipschitz (a signed distance), and no sample lies farther than two
    spacings (``spacing_m``, per segment) from one of every ``_COARSE_STRIDE``-th sample and
    the last. So the coarse samples are measured first: one short of ``needed_m`` fails its
    segment; a segment whose coarse samples all clear it by two spacings (and 1 nm, far above
    rounding) passes; only the rest are measured sample by sample.
    """
    count = samples.shape[1]
    coarse = np.unique(np.append(np.arange(0, count, _COARSE_STRIDE), count - 1))
    if len(coarse) == count:
        return (known_map.clearance(samples) >= needed_m).all(axis=1)
    first = known_map.clearance(samples[:, coarse])  # (C, Kc)
    ok = (first >= needed_m).all(axis=1)
    sure = ((first - 2.0 * spacing_m[:, None] - 1e-9) >= needed_m).all(axis=1)
    unsure = np.flatnonzero(ok & ~sure)
    if len(unsure):
        ok[unsure] = (known_map.clearance(samples[unsure]) >= needed_m).all(axis=1)
    return ok


def _sampled_gaps(
    samples: np.ndarray, xy: np.ndarray, ends: np.ndarray, points: np.ndarray
) -> np.ndarray:
    """The smallest distance (C, M) from each point (M, 2) to each segment's samples (C, K, 2),
    spaced evenly from ``xy`` to its end (C, 2).

    The distance from a point to the samples of a line decreases towards the sample nearest
    the point's projection and grows after it, by at least the square of the spacing over
    twice the distance: far more than a rounding error. So only the four samples round the
    projection are measured (the same subtraction and ``hypot`` as over all of them), the
    same minimum at a fraction of the (C, K, M) work.
    """
    count = samples.shape[1]
    width = min(4, count)
    d = ends - xy  # (C, 2)
    dd = (d * d).sum(axis=1)
    rel = points - xy  # (M, 2)
    t = (rel @ d.T).T / np.where(dd > 0.0, dd, 1.0)[:, None]  # (C, M) along each segment
    first = np.floor(np.clip(t, 0.0, 1.0) * (count - 1)).astype(np.intp) - 1
    first = np.clip(first, 0, count - width)
    index = first[..., None] + np.arange(width)  # (C, M, W)
    near = samples[np.arange(len(samples))[:, None, None], index]  # (C, M, W, 2)
    px, py = points[None, :, None, 0], points[None, :, None, 1]
    return np.hypot(near[..., 0] - px, near[..., 1] - py).min(axis=2)


def blocked(segment: np.ndarray, points: np.ndarray, margin_m: float) -> bool:
    """Whether any of ``points`` (N, 2) lies closer than ``margin_m`` to the polyline."""
    if len(points) == 0 or len(segment) == 0:
        return False
    return float(distance_to_polyline(points, segment).min()) < margin_m


def reference_like(template: ReferenceTrajectory, points: np.ndarray) -> ReferenceTrajectory:
    """A reference through ``points`` with ``template``'s speed, acceleration, yaw-rate and
    wheel-acceleration limits (connectors, lead-ins and new routes move like the planned one)."""
    return ReferenceTrajectory.from_control_points(
        points,
        speed_mps=template.speed_mps,
        max_accel_mps2=template.max_accel_mps2,
        max_yaw_rate_radps=template.max_yaw_rate_radps,
        max_wheel_accel_mps2=template.max_wheel_accel_mps2,
        wheel_base_m=template.wheel_base_m,
    )
