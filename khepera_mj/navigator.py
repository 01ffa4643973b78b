"""The on-line phase (the paper's Fig. 3): a decision module between tracking and avoidance.

Pure numpy: this module reads poses and rangefinder distances, never MuJoCo, so it runs the same
on the kinematic test bench and inside the composer task.

Each control period the :class:`Navigator`

1. turns every finite rangefinder reading into a point in the world frame,
2. drops the points that lie on the known map (the robot knows its map, so a wall it planned
   around is no surprise), keeping the rest as *unexpected* points, remembered for a short while
   so that an obstacle that slips out of the sensors' cones is not forgotten at once,
3. decides the mode with hysteresis: it switches to ``AVOIDING`` when an unexpected point lies
   on the reference path just ahead (or very close in front of the robot), and back to
   ``TRACKING`` once nothing remembered is in the way (``clear-ahead``, for the fuzzy avoider)
   or once the robot is back on the path beyond the obstacle (``path-regained``, for the
   wall-follower); an obstacle seen moving is yielded to instead (see :class:`Sweep`),
4. runs the tracker (sliding-mode, fuzzy or Kanayama) against the reference sampled at the
   navigator's own reference clock, or the avoider (fuzzy or wall-following) on the nearest
   unexpected point.

While avoiding, the reference clock stops ("the reference waits"). After a ``clear-ahead``
exit it resumes at the nearest path point at or ahead of where it waited; next to a known
obstacle the robot first turns in place towards the reference's heading, so that the tracker's
transient cannot cut into the obstacle's inflated region. After a ``path-regained`` exit the
reference becomes a *connector*: a straight segment from where the robot is to a join point on
the planned path beyond the obstacle, then the rest of the path. The join point is the first
one at or ahead of the nearest path point that is at least ``rejoin_lead_m`` away, whose
connector keeps the body off the remembered unexpected points and outside the known obstacles'
inflated region, and beyond which the path is clear; the robot turns in place to face it first.

Beyond the paper, a watchdog: when the robot stays put for ``stall_s`` (tracking and avoidance
can drive each other into a dead end next to an obstacle, the shield stopping every forward
move) or goes round an obstacle back onto its own track (a contour that never meets the path
again), the navigator plans a new route from where the robot is, with the same planner,
around the known map and the unexpected points seen near the robot during the episode.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy.sparse.csgraph import connected_components

from controllers.kinematics import (
    posture_error,
    unicycle_from_wheel_speeds,
    wheel_speeds_from_unicycle,
    wrap_angle,
)
from controllers.types import ObstacleView, WheelSpeeds
from khepera_mj.safety import ShieldParams, shield
from planners.errors import PlanningError
from planners.roadmap import PlannerParams, plan
from planners.trajectory import ReferenceTrajectory, TrajectorySample
from planners.world import Circle, WorldMap, distance_to_polyline


class Mode(enum.IntEnum):
    """What the navigator is doing; its integer value is what the task observes."""

    TRACKING = 0
    AVOIDING = 1
    ARRIVED = 2


@dataclasses.dataclass(frozen=True)
class SensorLayout:
    """Where the rangefinders sit on the robot (robot frame: x forward, y left).

    Attributes:
        ir_angles_rad: Bearing of each IR sensor's ray, counter-clockwise from forward.
        us_angles_rad: Bearing of each ultrasonic sensor's ray.
        rim_radius_m: Distance from the robot's centre to the sensors; readings are measured
            from there.
        ir_max_range_m: IR range (m); beyond it a sensor reads "no echo".
        us_max_range_m: Ultrasonic range (m).
        ir_beam_half_angle_rad: Half-angle of each IR sensor's cone (rad); 0 for one ray.
        us_beam_half_angle_rad: Half-angle of each ultrasonic sensor's cone (rad).
    """

    ir_angles_rad: tuple[float, ...] = tuple(math.radians(45.0 * i) for i in range(8))
    us_angles_rad: tuple[float, ...] = tuple(math.radians(a) for a in (-90, -45, 0, 45, 90))
    rim_radius_m: float = 0.07
    ir_max_range_m: float = 0.25
    us_max_range_m: float = 2.0
    ir_beam_half_angle_rad: float = 0.0
    us_beam_half_angle_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("rim_radius_m", "ir_max_range_m", "us_max_range_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name}: expected > 0, got {getattr(self, name)!r}")

    @property
    def angles_rad(self) -> np.ndarray:
        """All ray bearings, IR first then ultrasonic."""
        return np.asarray(self.ir_angles_rad + self.us_angles_rad, dtype=float)

    @property
    def beam_half_angles_rad(self) -> np.ndarray:
        """Each sensor's cone half-angle (rad), in the order of :attr:`angles_rad`."""
        return np.array(
            [self.ir_beam_half_angle_rad] * len(self.ir_angles_rad)
            + [self.us_beam_half_angle_rad] * len(self.us_angles_rad)
        )

    @property
    def max_ranges_m(self) -> np.ndarray:
        """Each ray's maximum range (m), in the order of :attr:`angles_rad`."""
        return np.array(
            [self.ir_max_range_m] * len(self.ir_angles_rad)
            + [self.us_max_range_m] * len(self.us_angles_rad)
        )


EXIT_RULES = ("clear-ahead", "path-regained")


@dataclasses.dataclass(frozen=True)
class DecisionParams:
    """Settings of the decision module (distances in m, angles in rad, times in s).

    Attributes:
        robot_radius_m: The robot's body radius.
        known_tolerance_m: A reading at least the map's expected range along the sensor minus
            this is explained by the known map (a wall the robot planned around).
        path_margin_m: An unexpected point closer than robot radius plus this to the reference
            path blocks it.
        lookahead_m: How far along the reference, from the reference point, the blocking check
            looks.
        enter_range_m: A blocking point starts an avoidance once it is this close to the rim.
        close_range_m: Any unexpected point this close to the rim inside the front cone starts
            an avoidance, on the path or not.
        front_half_angle_rad: Half-width of that front cone.
        exit_range_m: The avoidance goes on while a remembered point is this close to the rim
            inside the exit cone...
        exit_half_angle_rad: ...of this half-width (a point behind the robot is no threat).
        memory_s: How long an unexpected point is remembered after it was last seen (the IR
            ring has 45 deg gaps between its rays, so an obstacle beside the robot can hide).
        min_avoid_s: Shortest avoidance: hysteresis against chattering between modes.
        rejoin_window_m: The reference from the rejoin point on must be clear for this long.
        rejoin_search_m: How far beyond the waiting point the rejoin point may be.
        rejoin_distance_m: With ``path-regained``, how close to the reference the robot must be.
        rejoin_progress_m: With ``path-regained``, how far beyond the waiting point it must be.
        exit_rule: ``clear-ahead`` (leave the avoidance once nothing is in the way: for the
            fuzzy avoider, which deflects the robot) or ``path-regained`` (leave once back on
            the reference beyond the obstacle, as Bug2 does: for the wall-follower).
        rejoin_lead_m: The connector's join point is at least this far from the robot (unless
            the path ends nearer), so the connector is a gentle approach, not a sharp turn.
        rejoin_body_margin_m: The connector keeps the body this far from every remembered
            unexpected point (or, from a point the robot is already nearer, no nearer).
        rejoin_known_clearance_m: The connector keeps the robot's centre robot radius plus
            this from the known map (the planner's clearance: outside the inflated region),
            or, where the robot is already nearer, no nearer than it is.
        rejoin_align_rad: Before it drives along the connector the robot turns in place
            until its heading is within this of the connector's direction...
        rejoin_turn_radps: ...at most this fast (rad/s).
        resume_align_near_m: With ``clear-ahead``, when the robot's centre is within this of
            the known obstacles' inflated region (robot radius plus
            ``rejoin_known_clearance_m``) as tracking resumes at the nearest path point, it
            first turns in place (at most ``rejoin_turn_radps``, the reference waiting)...
        resume_align_rad: ...until its heading is within this of the reference's: the
            tracker's transient from a large heading error cuts corners (measured: into a
            known obstacle's inflated region by up to 4 cm on paper-s3).
        yield_to_moving: Yield to an obstacle seen moving (see :class:`Sweep`) instead of
            avoiding it reactively.
        sweep_memory_s: How long a point that something moved through is kept in the sweep.
        sweep_link_m: Swept points this close together belong to one obstacle's trace...
        sweep_min_points: ...which counts once it has this many points...
        sweep_min_span_m: ...spread over at least this length (longer than a static obstacle,
            whose silhouette a grazing ray may seem to see through).
        sweep_ray_rad: A seen-through point joins the sweep only if it is proved gone: the
            ray passes within ``sweep_ray_m`` of it and within this angle of the direction of
            the ray that hit it...
        sweep_ray_m: ...or the ray has remembered points within ``sweep_surface_m`` of it, and
            short of its end, more than this far on either side (it crosses their surface: a
            ray grazing a static face or corner has them all on one side).
        sweep_surface_m: See ``sweep_ray_m``.
        sweep_proof_n: ...and only when so for this many control periods in a row (a lost or
            noisy reading may reach too far once).
        sweep_member_m: An unexpected point this close to the sweep belongs to the moving
            obstacle: the yield deals with it, the avoider does not.
        yield_distance_m: The robot's centre waits at least this far from the sweep's points.
        yield_lookahead_m: How far along the reference, from the reference point, the sweep
            is looked for.
        yield_watch_m: Readings this close to where the path crosses the sweep tell whether
            the obstacle has gone by.
        yield_pass_m: It has gone by once seen at least this far to the side of the path,
            moving away from it...
        yield_pass_s: ...within this long before now.
        yield_speed_factor: The reference runs this many times faster across the sweep.
        yield_patience_s: A hold ends, and the sweep is dropped, once nothing has been seen
            moving for this long (a shuttle passes again within one round trip; a "sweep" that
            stays still was an artefact, e.g. of odometry drift, and is avoided instead).
        replan_on_stall: When the robot has stayed within ``stall_radius_m`` of one spot for
            ``stall_s`` (not while yielding), or has gone round an obstacle back onto its own
            track while avoiding it, plan a new route from where it is to the goal around the
            known map and the unexpected points seen near it (see :meth:`Navigator._replan`;
            needs the navigator's ``planner_params``): the way out of a dead end that
            tracking and avoidance drive each other into next to an obstacle, and of a contour
            followed for ever.
        stall_s: See ``replan_on_stall``.
        stall_radius_m: See ``replan_on_stall``.
    """

    robot_radius_m: float = 0.07
    known_tolerance_m: float = 0.03
    path_margin_m: float = 0.05
    lookahead_m: float = 0.35
    enter_range_m: float = 0.20
    close_range_m: float = 0.05
    front_half_angle_rad: float = math.radians(60.0)
    exit_range_m: float = 0.15
    exit_half_angle_rad: float = math.radians(80.0)
    memory_s: float = 2.0
    min_avoid_s: float = 0.3
    rejoin_window_m: float = 0.25
    rejoin_search_m: float = 1.0
    rejoin_distance_m: float = 0.06
    rejoin_progress_m: float = 0.1
    exit_rule: str = "clear-ahead"
    rejoin_lead_m: float = 0.1
    rejoin_body_margin_m: float = 0.02
    rejoin_known_clearance_m: float = 0.05
    rejoin_align_rad: float = math.radians(20.0)
    rejoin_turn_radps: float = 1.5
    resume_align_near_m: float = 0.03
    resume_align_rad: float = math.radians(35.0)
    yield_to_moving: bool = True
    sweep_memory_s: float = 20.0
    sweep_link_m: float = 0.3
    sweep_min_points: int = 5
    sweep_min_span_m: float = 0.22
    sweep_member_m: float = 0.1
    sweep_ray_rad: float = math.radians(5.0)
    sweep_ray_m: float = 0.005
    sweep_surface_m: float = 0.05
    sweep_proof_n: int = 2
    yield_distance_m: float = 0.2
    yield_lookahead_m: float = 0.5
    yield_watch_m: float = 0.45
    yield_pass_m: float = 0.08
    yield_pass_s: float = 0.5
    yield_speed_factor: float = 2.0
    yield_patience_s: float = 8.0
    replan_on_stall: bool = True
    stall_s: float = 6.0
    stall_radius_m: float = 0.1

    def __post_init__(self) -> None:
        if self.exit_rule not in EXIT_RULES:
            raise ValueError(f"exit_rule: expected one of {EXIT_RULES}, got {self.exit_rule!r}")
        if not isinstance(self.replan_on_stall, bool):
            raise ValueError(f"replan_on_stall: expected a bool, got {self.replan_on_stall!r}")
        if not isinstance(self.yield_to_moving, bool):
            raise ValueError(f"yield_to_moving: expected a bool, got {self.yield_to_moving!r}")
        if not (isinstance(self.yield_speed_factor, float | int) and self.yield_speed_factor >= 1):
            raise ValueError(
                f"yield_speed_factor: expected a number >= 1, got {self.yield_speed_factor!r}"
            )
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name in ("exit_rule", "yield_to_moving", "replan_on_stall"):
                continue
            if not (isinstance(value, float | int) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{field.name}: expected a finite number >= 0, got {value!r}")
        if self.robot_radius_m <= 0:
            raise ValueError(f"robot_radius_m: expected > 0, got {self.robot_radius_m!r}")
        if self.front_half_angle_rad > math.pi or self.exit_half_angle_rad > math.pi:
            raise ValueError("front_half_angle_rad, exit_half_angle_rad: expected <= pi")
        for name in ("rejoin_align_rad", "resume_align_rad"):
            if not 0.0 < getattr(self, name) < math.pi:
                raise ValueError(f"{name}: expected in (0, pi), got {getattr(self, name)!r}")
        if self.rejoin_turn_radps <= 0:
            raise ValueError(f"rejoin_turn_radps: expected > 0, got {self.rejoin_turn_radps!r}")


UNSTICK_TURN_RADPS = 1.0
SEEN_CELL_M = 0.02  # every unexpected point seen is kept on this grid...
REPLAN_CELL_M = 0.04  # ...and those within REPLAN_REACH_M join the replanning map as circles
REPLAN_REACH_M = 1.0  # on this grid (radius: half its diagonal); the planner's exact-optimum
REPLAN_MAX_CELLS = 120  # step grows fast with the obstacle count, so at most this many, nearest
LOOP_TRACE_STEP_M = 0.05  # spacing of the avoidance trace the loop test looks back on
LOOP_LENGTH_M = 1.0  # a return to the trace counts as a loop only after this much driving
FREE_START_REACH_M = 0.3  # how far from a stalled robot the replanned route may start
FREE_START_SLACK_M = 0.01  # see _free_start
JOIN_STEP_M = 0.02  # spacing of the candidate join points along the path
CONNECTOR_STEP_M = 0.025  # spacing of the connector's control points (< 2 mm off the path)
DEFAULT_SHIELD = ShieldParams()

Controller = Callable[..., WheelSpeeds]


@dataclasses.dataclass
class NavigatorStep:
    """What one control period decided (for observables, logs and figures).

    Attributes:
        wheels: Commanded wheel speeds (m/s), before the task's residual is added.
        mode: The mode that produced them.
        reference: The reference sample tracked (frozen while avoiding).
        error: ``(x_e, y_e, a_e)`` posture error in the robot frame (eq. 6), m, m, rad.
        obstacle_xy_m: The unexpected obstacle point avoided, if any.
        n_unexpected: How many unexpected points the sensors returned this period.
        shield_scale: Fraction of the controller's linear speed the safety shield let through.
        yielding: True while the robot waits for a moving obstacle to go by (the mode is then
            ``AVOIDING``: the reference waits, and the tracker holds the robot where it is).
    """

    wheels: WheelSpeeds
    mode: Mode
    reference: TrajectorySample
    error: tuple[float, float, float]
    obstacle_xy_m: tuple[float, float] | None
    n_unexpected: int
    shield_scale: float = 1.0
    yielding: bool = False


class MotionEstimate:
    """Tells a moving unexpected obstacle from a static one, and estimates its velocity.

    The nearest unexpected hit within ``range_m`` and the hits within ``cluster_m`` of it form
    a cluster; its centroid is tracked over ``window_s`` and its velocity is the least-squares
    slope. A jump of more than ``jump_m`` (another obstacle) restarts the track. Hits on a
    static obstacle slide over its surface as the robot drives by, at most about the robot's
    own speed, so only a velocity above ``moving_mps`` counts as motion.
    """

    def __init__(
        self,
        range_m: float = 0.8,
        cluster_m: float = 0.12,
        window_s: float = 0.4,
        min_span_s: float = 0.15,
        jump_m: float = 0.2,
        moving_mps: float = 0.2,
    ) -> None:
        self.range_m, self.cluster_m = range_m, cluster_m
        self.window_s, self.min_span_s = window_s, min_span_s
        self.jump_m, self.moving_mps = jump_m, moving_mps
        self._times: list[float] = []
        self._centres: list[np.ndarray] = []

    def update(
        self, time_s: float, points: np.ndarray, xy: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Adds this period's unexpected hits; returns (cluster points, velocity) if moving."""
        near = _near(points, xy, self.range_m)
        if len(near) == 0:
            self._times, self._centres = [], []
            return None, None
        nearest = _nearest(near, xy)
        cluster = near[np.hypot(*(near - nearest).T) <= self.cluster_m]
        centre = cluster.mean(axis=0)
        if self._centres and np.hypot(*(centre - self._centres[-1])) > self.jump_m:
            self._times, self._centres = [], []
        self._times.append(time_s)
        self._centres.append(centre)
        while self._times[0] < time_s - self.window_s:
            self._times.pop(0)
            self._centres.pop(0)
        if self._times[-1] - self._times[0] < self.min_span_s:
            return None, None
        t = np.asarray(self._times) - self._times[0]
        c = np.asarray(self._centres)
        velocity = np.polyfit(t, c, 1)[0]
        if np.hypot(*velocity) < self.moving_mps:
            return None, None
        return cluster, velocity


def has_gone_by(
    times_s: np.ndarray, offsets_m: np.ndarray, now_s: float, pass_m: float, pass_s: float
) -> bool:
    """Whether an obstacle watched where it crosses the path has gone by.

    The rule of the yield: it has gone by when its latest sighting, no older than ``pass_s``,
    lies at least ``pass_m`` to one side of the path and at least ``pass_m / 2`` farther to that
    side than an earlier sighting of the last ``pass_s`` (it is moving away from the path, not
    towards it).

    Args:
        times_s: Times of the sightings (s), increasing.
        offsets_m: Signed distance of each sighting to the side of the path (m).
        now_s: The present (s).
        pass_m: How far to the side counts as gone by (m).
        pass_s: How old a sighting may be (s).
    """
    t = np.asarray(times_s, dtype=float)
    q = np.asarray(offsets_m, dtype=float)
    recent = t >= now_s - pass_s
    t, q = t[recent], q[recent]
    if len(q) < 2 or abs(q[-1]) < pass_m:
        return False
    away = (q[-1] - q[:-1]) * np.sign(q[-1])
    return bool((away >= pass_m / 2).any())


class Sweep:
    """Where obstacles seen moving have been: the points that something moved through.

    A remembered unexpected point that a later ray sees through was occupied for a while only;
    kept for ``memory_s``, such points trace the region an obstacle sweeps (a shuttle going
    back and forth along a line leaves that line).
    """

    def __init__(
        self, memory_s: float, link_m: float = 0.3, min_points: int = 5, min_span_m: float = 0.3
    ) -> None:
        self.memory_s = float(memory_s)
        self.link_m, self.min_points, self.min_span_m = link_m, min_points, min_span_m
        self.points = np.zeros((0, 2))
        self.times_s = np.zeros(0)
        self._active = np.zeros((0, 2))

    def __len__(self) -> int:
        """How many points make up traces long enough to count (see :attr:`active`)."""
        return len(self._active)

    @property
    def active(self) -> np.ndarray:
        """The points (K, 2) of the traces that count: groups of points chained by links of at
        most ``link_m``, with at least ``min_points`` points spread over ``min_span_m``."""
        return self._active

    def _update(self) -> None:
        n = len(self.points)
        if n < self.min_points:
            self._active = np.zeros((0, 2))
            return
        _, labels = connected_components(_pairwise(self.points, self.points) <= self.link_m)
        keep = np.zeros(n, dtype=bool)
        for label in np.unique(labels):
            group = labels == label
            if group.sum() >= self.min_points:
                keep |= group & (
                    _pairwise(self.points[group], self.points[group]).max() >= self.min_span_m
                )
        self._active = self.points[keep]

    def add(self, points: np.ndarray, time_s: float) -> None:
        """Adds points (N, 2), world frame (m); one within 2 cm of a kept one refreshes it."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(points) == 0:
            return
        if len(self.points):
            near = _pairwise(self.points, points) < 0.02
            self.times_s = np.where(near.any(axis=1), float(time_s), self.times_s)
            points = points[~near.any(axis=0)]
        self.points = np.vstack((self.points, points))
        self.times_s = np.concatenate((self.times_s, np.full(len(points), float(time_s))))
        self._update()

    def clear(self) -> None:
        """Forgets every point."""
        self.points, self.times_s = np.zeros((0, 2)), np.zeros(0)
        self._update()

    def forget(self, time_s: float) -> None:
        """Drops the points older than ``memory_s``."""
        keep = time_s - self.times_s <= self.memory_s
        if not keep.all():
            self.points, self.times_s = self.points[keep], self.times_s[keep]
            self._update()

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Distance (m) from each of the points (N, 2) to the nearest point of a trace that
        counts (inf if none)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(self._active) == 0:
            return np.full(len(xy), np.inf)
        return _pairwise(xy, self._active).min(axis=1, initial=np.inf)


class Navigator:
    """The decision module and the controllers it switches between.

    Args:
        trajectory: The reference planned off-line.
        known_map: The map the robot was given (the planner's map).
        tracker: A tracker, called ``tracker(pose, reference, dt_s) -> WheelSpeeds``.
        avoider: An avoider, called ``avoider(pose, view, dt_s) -> WheelSpeeds``.
        goal_xy_m: Goal position (m).
        goal_tolerance_m: The goal is reached when the robot's centre is this close (m).
        layout: Rangefinder placement.
        params: Decision-module settings.
        shield_params: Safety-shield settings (see :mod:`khepera_mj.safety`); ``None`` turns
            the shield off and sends the controllers' commands as they are.
        planner_params: The off-line planner's settings, for replanning on a stall (see
            ``DecisionParams.replan_on_stall``); ``None`` never replans.
        rng: The replanner's random roadmap nodes come from here (default: seed 0).

    Attributes:
        replans: Routes planned anew after a stall in this episode.
        failed_replans: Stalls after which no new route was found (the robot goes on as it
            was and tries again after the next ``stall_s``).
    """

    def __init__(
        self,
        trajectory: ReferenceTrajectory,
        known_map: WorldMap,
        tracker: Controller,
        avoider: Controller,
        goal_xy_m: Sequence[float],
        goal_tolerance_m: float = 0.05,
        layout: SensorLayout | None = None,
        params: DecisionParams | None = None,
        shield_params: ShieldParams | None = DEFAULT_SHIELD,
        planner_params: PlannerParams | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        if goal_tolerance_m <= 0:
            raise ValueError(f"goal_tolerance_m: expected > 0, got {goal_tolerance_m!r}")
        self.trajectory = trajectory
        self._initial_trajectory = trajectory
        self.known_map = known_map
        self.planner_params = planner_params
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self.tracker = tracker
        self.avoider = avoider
        self.goal_xy_m = np.asarray(goal_xy_m, dtype=float)
        self.goal_tolerance_m = float(goal_tolerance_m)
        self.layout = layout or SensorLayout()
        self.params = params or DecisionParams()
        self.shield_params = shield_params
        self._wheel_base_m = (shield_params or DEFAULT_SHIELD).wheel_base_m
        self._angles = self.layout.angles_rad
        self._max_ranges = self.layout.max_ranges_m
        self._fans = self.layout.beam_half_angles_rad
        self._set_path()
        self.reset()

    def _set_path(self) -> None:
        self._path = self.trajectory.polyline(step_m=0.01)
        steps = np.hypot(*np.diff(self._path, axis=0).T)
        self._path_s = np.concatenate(([0.0], np.cumsum(steps)))

    def reset(self) -> None:
        """Back to the start of the reference, tracking, with nothing remembered."""
        self.trajectory = self._planned_trajectory = self._initial_trajectory
        self._set_path()
        self.goal_approaches = 0
        self.rejoins = 0
        self.replans = 0
        self.failed_replans = 0
        self._anchor_xy = np.full(2, np.inf)  # where the robot was when it last moved on
        self._anchor_s = 0.0
        self._pending: ReferenceTrajectory | None = None  # a new route after its lead-in
        # Every unexpected point seen this episode, on the SEEN_CELL_M grid (for replanning).
        self._seen_cells: set[tuple[int, int]] = set()
        # The current avoidance's trace: points LOOP_TRACE_STEP_M apart, and the distance
        # driven (m) when each was laid down.
        self._trace = np.zeros((0, 2))
        self._trace_m = np.zeros(0)
        # A turn in place before tracking: None, "connector" (to face the connector) or
        # "resume" (to face the reference after a clear-ahead exit).
        self._aligning: str | None = None
        self.mode = Mode.TRACKING
        self.reference_time_s = 0.0
        self._avoid_since_s = 0.0
        self._memory = np.zeros((0, 2))
        self._memory_seen_s = np.zeros(0)
        self._memory_ray = np.zeros((0, 2))  # the direction of the ray that hit each point
        self._memory_proved = np.zeros(0, dtype=int)  # periods in a row each was proved gone
        self._motion = MotionEstimate()
        p = self.params
        self._sweep = Sweep(
            p.sweep_memory_s, p.sweep_link_m, p.sweep_min_points, p.sweep_min_span_m
        )
        self._last_motion_s = -math.inf
        self._watch_times_s = np.zeros(0)
        self._watch_points = np.zeros((0, 2))
        self._yield: str | None = None  # None, "hold" (waiting) or "cross" (hurrying across)
        self._cross_until_s = 0.0
        self.mode_switches = 0
        _reset(self.tracker)
        _reset(self.avoider)

    # ------------------------------------------------------------------------------------------
    # Perception.

    def hit_points(self, pose: Sequence[float], ranges_m: np.ndarray) -> np.ndarray:
        """World-frame points (N, 2) of the finite readings (IR first, then ultrasonic)."""
        ranges = np.asarray(ranges_m, dtype=float)
        finite = _usable(ranges)
        x, y, a = pose
        bearing = a + self._angles[finite]
        reach = self.layout.rim_radius_m + ranges[finite]
        return np.column_stack((x + reach * np.cos(bearing), y + reach * np.sin(bearing)))

    def unexpected_mask(self, pose: Sequence[float], ranges_m: np.ndarray) -> np.ndarray:
        """Which readings the known map does not explain (bool per sensor).

        Each sensor sees a cone (its axis and +-half-angle rays), so a reading says how far
        the nearest echo is, not exactly where. The map explains a reading when the nearest
        known surface along the sensor's rays is no farther than the reading plus
        ``known_tolerance_m``; anything nearer is unexpected, and is placed on the axis.
        """
        ranges = np.asarray(ranges_m, dtype=float)
        usable = _usable(ranges)
        if not usable.any():
            return usable
        x, y, a = pose
        axis = a + self._angles[usable]
        origins = np.column_stack((np.cos(axis), np.sin(axis))) * self.layout.rim_radius_m
        origins += (x, y)
        fans = self._fans[usable]
        if fans.any():
            fan = axis[:, None] + fans[:, None] * np.array([0.0, 1.0, -1.0])
            directions = np.stack((np.cos(fan), np.sin(fan)), axis=2).reshape(-1, 2)
            expected = self.known_map.raycast(np.repeat(origins, 3, axis=0), directions)
            expected = expected.reshape(-1, 3).min(axis=1)
        else:  # single-ray sensors: the cone is its axis
            directions = np.column_stack((np.cos(axis), np.sin(axis)))
            expected = self.known_map.raycast(origins, directions)
        mask = np.zeros(len(ranges), dtype=bool)
        mask[usable] = ranges[usable] < expected - self.params.known_tolerance_m
        return mask

    def unexpected_points(self, pose: Sequence[float], ranges_m: np.ndarray) -> np.ndarray:
        """World-frame points (N, 2) of the readings the known map does not explain."""
        ranges = np.asarray(ranges_m, dtype=float)
        unexpected = self.unexpected_mask(pose, ranges)
        return self.hit_points(pose, np.where(unexpected, ranges, np.inf))

    def _remember(self, points: np.ndarray, time_s: float, xy: np.ndarray) -> None:
        keep = time_s - self._memory_seen_s <= self.params.memory_s
        memory, seen, ray = self._memory[keep], self._memory_seen_s[keep], self._memory_ray[keep]
        proved = self._memory_proved[keep]
        if len(points):
            # A new hit within 2 cm of a remembered one refreshes it instead of piling up.
            if len(memory):
                near = _pairwise(memory, points) < 0.02
                refreshed = near.any(axis=1)
                seen = np.where(refreshed, time_s, seen)
                proved = np.where(refreshed, 0, proved)
                points = points[~near.any(axis=0)]
            memory = np.vstack((memory, points))
            seen = np.concatenate((seen, np.full(len(points), time_s)))
            away = points - xy
            ray = np.vstack((ray, away / np.maximum(np.hypot(*away.T), 1e-9)[:, None]))
            proved = np.concatenate((proved, np.zeros(len(points), dtype=int)))
        self._memory, self._memory_seen_s, self._memory_ray = memory, seen, ray
        self._memory_proved = proved

    def _carve(
        self, pose: np.ndarray, ranges_m: np.ndarray, forget: Callable | None = None
    ) -> None:
        """Forgets remembered points that a ray now sees through (the obstacle has moved).

        A remembered point within 1.5 cm of a ray, and more than 3 cm short of where that ray
        now ends (its hit, or its maximum range when it saw nothing), is no longer there.

        Args:
            pose: ``(x_m, y_m, heading_rad)``.
            ranges_m: This period's readings.
            forget: ``None`` to drop every point seen through; or a function called with the
                points seen through (K, 2) and whether each is proved gone (K,) (see
                ``sweep_ray_m``), that says which to drop.
        """
        if len(self._memory) == 0:
            return
        ranges = np.asarray(ranges_m, dtype=float)
        reach = np.where(np.isfinite(ranges), ranges, self._max_ranges)
        valid = reach > 0.0  # an ultrasonic 0 ("too near to measure") carves nothing
        bearing = pose[2] + self._angles[valid]
        direction = np.column_stack((np.cos(bearing), np.sin(bearing)))
        origin = pose[:2] + self.layout.rim_radius_m * direction
        rel = self._memory[None, :, :] - origin[:, None, :]
        along = (rel * direction[:, None, :]).sum(axis=2)
        across = np.abs(rel[..., 0] * direction[:, None, 1] - rel[..., 1] * direction[:, None, 0])
        short = (along > 0.0) & (along < reach[valid][:, None] - 0.03)
        seen_through = (across < 0.015) & short
        keep = ~seen_through.any(axis=0)
        carved = self._memory[~keep]
        if forget is not None:
            # A ray that sees through a remembered point proves it gone if it runs along the
            # ray that hit it (the same line of sight now reaches farther), or crosses a
            # surface of remembered points (some of them, short of its end, on either side of
            # it). One that only skims a surface (along a face, past a corner) has them all on
            # one side and proves nothing about them. A lost or noisy reading may reach too far
            # once: it takes ``sweep_proof_n`` periods in a row.
            p = self.params
            rays, columns = np.nonzero(seen_through[:, ~keep])
            cosine = (direction[rays] * self._memory_ray[~keep][columns]).sum(axis=1)
            aligned = (cosine >= math.cos(p.sweep_ray_rad)) & (
                across[:, ~keep][rays, columns] < p.sweep_ray_m
            )
            crossed = np.zeros(len(carved), dtype=bool)
            crossed[columns[aligned]] = True
            signed = rel[..., 0] * direction[:, None, 1] - rel[..., 1] * direction[:, None, 0]
            near = _pairwise(carved, self._memory) <= p.sweep_surface_m
            for ray, k in zip(rays, columns, strict=True):
                if not crossed[k]:
                    side = signed[ray, near[k] & short[ray]]
                    crossed[k] = (side > p.sweep_ray_m).any() and (side < -p.sweep_ray_m).any()
            now = np.zeros(len(keep), dtype=bool)
            now[~keep] = crossed
            self._memory_proved = np.where(now, self._memory_proved + 1, 0)
            proved = self._memory_proved[~keep] >= p.sweep_proof_n
            keep[~keep] = ~np.asarray(forget(carved, proved), dtype=bool)
        self._memory, self._memory_seen_s = self._memory[keep], self._memory_seen_s[keep]
        self._memory_ray, self._memory_proved = self._memory_ray[keep], self._memory_proved[keep]

    def _path_between(self, s0: float, s1: float) -> np.ndarray:
        i0, i1 = np.searchsorted(self._path_s, (s0, s1))
        return self._path[max(i0 - 1, 0) : min(i1 + 1, len(self._path))]

    def _blocked(self, segment: np.ndarray, points: np.ndarray, margin: float) -> bool:
        if len(points) == 0 or len(segment) == 0:
            return False
        return float(distance_to_polyline(points, segment).min()) < margin

    # ------------------------------------------------------------------------------------------
    # The decision.

    def step(
        self, pose: Sequence[float], ranges_m: np.ndarray, time_s: float, dt_s: float
    ) -> NavigatorStep:
        """Decides and computes the wheel speeds for one control period.

        Args:
            pose: Estimated ``(x_m, y_m, heading_rad)`` in the world frame.
            ranges_m: Rangefinder distances from the rim (m), ``inf`` for no echo, in the order
                of :attr:`SensorLayout.angles_rad` (8 IR then 5 ultrasonic).
            time_s: Episode time (s).
            dt_s: Control period (s).

        Returns:
            The wheel speeds and what led to them.
        """
        p = self.params
        pose = np.asarray(pose, dtype=float)
        xy = pose[:2]
        ranges_m = np.asarray(ranges_m, dtype=float)
        unexpected = self.unexpected_mask(pose, ranges_m)
        seen = self.hit_points(pose, np.where(unexpected, ranges_m, np.inf))
        moving_points, moving_velocity = self._motion.update(time_s, seen, xy)
        if moving_points is not None:
            self._last_motion_s = time_s
        tracing = p.yield_to_moving and time_s - self._last_motion_s <= p.sweep_memory_s
        if moving_points is not None or tracing:
            # Something moves: the trail it leaves in the memory is not there any more, and
            # (while yielding is on) that trail is where it sweeps.

            def swept(carved: np.ndarray, crossed: np.ndarray) -> np.ndarray:
                if moving_points is not None:
                    return np.ones(len(carved), dtype=bool)
                # A point on a known surface (a corner seen at a grazing angle) never moved.
                off_map = self.known_map.clearance(carved) > p.known_tolerance_m
                self._sweep.add(carved[off_map & crossed], time_s)
                return self._sweep.distance(carved) <= p.sweep_member_m

            if tracing:
                self._carve(pose, ranges_m, forget=swept)
            else:
                self._carve(pose, ranges_m)
        self._sweep.forget(time_s)
        self._remember(seen, time_s, xy)
        if len(seen) and self._can_replan:
            self._seen_cells.update(map(tuple, np.round(seen / SEEN_CELL_M).astype(int)))
        memory = self._memory
        if len(self._sweep):
            # What lies on the sweep is the moving obstacle's business: the yield's.
            memory = memory[self._sweep.distance(memory) > p.sweep_member_m]
            self._watch(seen, time_s)
        self.moving_velocity_mps = moving_velocity

        sampled_from, sampled_at = self.trajectory, self.reference_time_s
        current = self.trajectory.sample(self.reference_time_s)
        s_now = current.s_m
        margin = p.robot_radius_m + p.path_margin_m
        rim_distance, bearing = self._polar(pose, memory)

        crossing = self._crossing(s_now) if len(self._sweep) else None
        if self._yield == "cross" and (crossing is None or s_now >= self._cross_until_s):
            self._yield = None
        if np.hypot(*(xy - self.goal_xy_m)) < self.goal_tolerance_m:
            self._yield = None
            self._set_mode(Mode.ARRIVED)
        elif self._yield == "hold":
            if time_s - self._last_motion_s > p.yield_patience_s:
                self._sweep.clear()  # nothing moves there after all
                crossing = None
            if crossing is None:  # the sweep is forgotten: nothing has moved for a long time
                self._yield = None
                self._set_mode(Mode.TRACKING)
            elif self._gone_by(crossing, time_s):
                self._yield = "cross"
                self._cross_until_s = crossing[1] + 0.5 * p.yield_distance_m
                self._set_mode(Mode.TRACKING)
        elif self.mode == Mode.TRACKING and crossing is not None and self._yield is None:
            self._approach_sweep(crossing, s_now, current.v_mps * dt_s, time_s)
        if self._yield == "hold" or self.mode == Mode.ARRIVED:
            pass
        elif self.mode == Mode.TRACKING and not self._aligning:
            if self._threat(memory, rim_distance, bearing, s_now, margin):
                self._yield = None
                self._set_mode(Mode.AVOIDING)
                self._avoid_since_s = time_s
                self._trace, self._trace_m = xy[None].copy(), np.zeros(1)
                _reset(self.avoider)
        elif self.mode == Mode.AVOIDING and (
            time_s - self._avoid_since_s >= p.min_avoid_s or len(memory) == 0
        ):
            s_rejoin = self._exit_point(xy, s_now, memory, rim_distance, bearing, margin)
            if s_rejoin is not None:
                s_join, connect = s_rejoin
                if connect:
                    self._connect(xy, s_join)
                else:
                    self.reference_time_s = self.trajectory.time_at_arclength(s_join)
                    self._aligning = "resume" if self._resume_aligns(xy) else None
                self._set_mode(Mode.TRACKING)
                _reset(self.tracker)

        if self.mode != Mode.ARRIVED and self._stalled(xy, time_s):
            self._replan(xy)
        if (
            self.mode == Mode.TRACKING
            and self.reference_time_s >= self.trajectory.duration_s
            and np.hypot(*(xy - self.goal_xy_m)) >= self.goal_tolerance_m
        ):
            if self._pending is not None:  # the lead-in of a new route is done
                route, self._pending = self._pending, None
                self._follow(route)
            else:
                self._approach_goal(xy)
        if self.trajectory is sampled_from and self.reference_time_s == sampled_at:
            reference = current
        else:  # resumed elsewhere, or a new reference to the goal
            reference = self.trajectory.sample(self.reference_time_s)
        error = posture_error(pose, reference)
        obstacle_xy = None
        kept = 1.0
        if self.mode == Mode.ARRIVED:
            wheels = WheelSpeeds(0.0, 0.0)
        else:
            if self._yield == "hold":
                # The reference waits where the path meets the sweep, at rest.
                view = None
                wheels = self.tracker(pose, _at_rest(reference), dt_s)
            elif self.mode == Mode.AVOIDING:
                obstacle = memory[int(np.argmin(rim_distance))]
                view = self._view(pose, ranges_m, unexpected, obstacle, s_now)
                wheels = self.avoider(pose, view, dt_s)
                obstacle_xy = view.obstacle_xy_m
            elif self._aligning and abs(error[2]) > (
                p.resume_align_rad if self._aligning == "resume" else p.rejoin_align_rad
            ):
                # Turning in place towards the connector, or along the path where tracking
                # resumes (the reference waits): it moves the round body into nothing, so no
                # threat check is needed meanwhile.
                view = None
                lim = p.rejoin_turn_radps
                turn = float(np.clip(3.0 * error[2], -lim, lim))
                wheels = wheel_speeds_from_unicycle(0.0, turn, self._wheel_base_m)
            elif self._yield == "cross":
                # Across the sweep in a hurry, behind the obstacle that has just gone by.
                view = None
                factor = p.yield_speed_factor
                wheels = self.tracker(pose, _sped_up(reference, factor), dt_s)
                self.reference_time_s += factor * dt_s
            else:
                self._aligning = None
                view = None
                wheels = self.tracker(pose, reference, dt_s)
                self.reference_time_s += dt_s
            if self.shield_params is not None:
                # The known map is checked exactly. Each unexpected reading may come from
                # anywhere in its sensor's cone, so its three extreme rays all count.
                points = np.vstack((memory, self._cone_points(pose, ranges_m, unexpected)))
                wheels, kept = shield(
                    pose,
                    wheels,
                    points,
                    self.known_map,
                    self.shield_params,
                    moving_points,
                    moving_velocity,
                )
                if kept == 0.0 and view is not None:
                    wheels = self._unstick(wheels, view)
        return NavigatorStep(
            wheels=WheelSpeeds(float(wheels[0]), float(wheels[1])),
            mode=self.mode,
            shield_scale=kept,
            reference=reference,
            error=error,
            obstacle_xy_m=obstacle_xy,
            n_unexpected=len(seen),
            yielding=self._yield == "hold",
        )

    # ------------------------------------------------------------------------------------------
    # The yield to a moving obstacle.

    def _watch(self, seen: np.ndarray, time_s: float) -> None:
        """Keeps this period's unexpected hits for the last ``yield_pass_s``."""
        keep = self._watch_times_s >= time_s - self.params.yield_pass_s
        self._watch_times_s = np.concatenate(
            (self._watch_times_s[keep], np.full(len(seen), time_s))
        )
        self._watch_points = np.vstack((self._watch_points[keep], seen))

    def _crossing(self, s_now: float) -> tuple[float, float, np.ndarray, np.ndarray] | None:
        """Where the reference ahead first comes within ``yield_distance_m`` of the sweep.

        Returns:
            ``(s_enter_m, s_exit_m, crossing_xy_m, normal)``: the arc lengths where the path
            enters and leaves the sweep's neighbourhood, the path point nearest the sweep in
            between, and the path's left normal there; ``None`` when the sweep is not ahead.
        """
        p = self.params
        i0, i1, i2 = np.searchsorted(
            self._path_s, (s_now, s_now + p.yield_lookahead_m, s_now + p.rejoin_search_m)
        )
        path = self._path[i0 : max(i2, i0 + 1)]
        if len(path) < 2:
            return None
        distance = self._sweep.distance(path)
        inside = distance < p.yield_distance_m
        if not inside[: max(i1 - i0, 1)].any():
            return None
        k_in = int(np.argmax(inside))
        outside = np.flatnonzero(~inside[k_in:])
        k_out = k_in + int(outside[0]) if len(outside) else len(path) - 1
        k_mid = k_in + int(np.argmin(distance[k_in : max(k_out, k_in + 1)]))
        tangent = path[min(k_mid + 1, len(path) - 1)] - path[max(k_mid - 1, 0)]
        tangent = tangent / max(float(np.hypot(*tangent)), 1e-9)
        normal = np.array([-tangent[1], tangent[0]])
        s = self._path_s[i0 : i0 + len(path)]
        return float(s[k_in]), float(s[k_out]), path[k_mid], normal

    def _gone_by(self, crossing: tuple, time_s: float) -> bool:
        """Whether the obstacle watched near the crossing has gone by (see
        :func:`has_gone_by`); per period, the hit nearest the path is the one that counts."""
        p = self.params
        _, _, centre, normal = crossing
        rel = self._watch_points - centre
        near = np.hypot(*rel.T) <= p.yield_watch_m if len(rel) else np.zeros(0, bool)
        if not near.any():
            return False
        times, offsets = self._watch_times_s[near], rel[near] @ normal
        unique = np.unique(times)
        nearest = [offsets[times == t][int(np.argmin(np.abs(offsets[times == t])))] for t in unique]
        return has_gone_by(unique, np.asarray(nearest), time_s, p.yield_pass_m, p.yield_pass_s)

    def _approach_sweep(self, crossing: tuple, s_now: float, step_m: float, time_s: float) -> None:
        """Tracking towards the sweep: cross it if the obstacle has just gone by (or the
        reference is already in it), else stop the reference where the path meets it."""
        s_enter, s_exit = crossing[:2]
        if s_now + step_m < s_enter:
            return
        if s_now >= s_enter or self._gone_by(crossing, time_s):
            self._yield = "cross"
            self._cross_until_s = s_exit + 0.5 * self.params.yield_distance_m
        else:
            self._yield = "hold"
            self.reference_time_s = self.trajectory.time_at_arclength(s_enter)
            self._set_mode(Mode.AVOIDING)

    def _set_mode(self, mode: Mode) -> None:
        if mode != self.mode:
            self.mode_switches += 1
            self.mode = mode

    def _approach_goal(self, xy: np.ndarray) -> None:
        """The reference ran out short of the goal (after an avoidance near its end, or while
        the robot lagged far behind it). A straight reference from here to the goal takes
        over, at the same speed, when that line keeps the robot's centre out of the known
        obstacles' inflated region (or no nearer than it is); otherwise the planned reference
        resumes at its point nearest the robot, so the robot never heads through a wall."""
        if np.hypot(*(self.goal_xy_m - xy)) < 1e-3:
            return
        p = self.params
        planned = self._planned_trajectory
        clear, _ = self._segments_out_of_inflation(xy, self.goal_xy_m[None])
        if clear[0]:
            self.trajectory = _reference_like(planned, np.linspace(xy, self.goal_xy_m, 4))
            self.reference_time_s = 0.0
        else:
            self.trajectory = planned
            s_near = float(planned.nearest_arclength(xy))
            if s_near >= planned.length_m - 1e-6:  # the nearest point is the end: no way on
                s_near = max(planned.length_m - p.rejoin_search_m, 0.0)
            self.reference_time_s = planned.time_at_arclength(s_near)
        self._set_path()
        self.goal_approaches += 1
        _reset(self.tracker)

    # ------------------------------------------------------------------------------------------
    # Replanning after a stall.

    @property
    def _can_replan(self) -> bool:
        return self.params.replan_on_stall and self.planner_params is not None

    def _stalled(self, xy: np.ndarray, time_s: float) -> bool:
        """Whether the robot has stayed within ``stall_radius_m`` of one spot for ``stall_s``
        (a hold for a moving obstacle does not count), or, in one avoidance, has come back
        within ``stall_radius_m`` of its own trace after driving ``LOOP_LENGTH_M`` since (it
        goes round the obstacle: Bug1's test for a goal it cannot reach this way). The watch
        then starts again."""
        p = self.params
        if not self._can_replan:
            return False
        if self.mode == Mode.AVOIDING and self._yield != "hold" and len(self._trace):
            step = float(np.hypot(*(xy - self._trace[-1])))
            if step >= LOOP_TRACE_STEP_M:
                driven = self._trace_m[-1] + step
                old = self._trace_m <= driven - LOOP_LENGTH_M
                if old.any() and np.hypot(*(self._trace[old] - xy).T).min() < p.stall_radius_m:
                    self._trace, self._trace_m = xy[None].copy(), np.zeros(1)
                    self._anchor_xy, self._anchor_s = xy.copy(), time_s
                    return True
                self._trace = np.vstack((self._trace, xy))
                self._trace_m = np.append(self._trace_m, driven)
        if self._yield == "hold" or np.hypot(*(xy - self._anchor_xy)) > p.stall_radius_m:
            self._anchor_xy, self._anchor_s = xy.copy(), time_s
            return False
        if time_s - self._anchor_s < p.stall_s:
            return False
        self._anchor_s = time_s
        return True

    def _replan(self, xy: np.ndarray) -> bool:
        """A new route from the robot to the goal, planned as off-line (same planner settings)
        on the known map with the unexpected points seen so far in the episode within
        ``REPLAN_REACH_M`` of the robot added as small circles (on the ``REPLAN_CELL_M`` grid,
        at most ``REPLAN_MAX_CELLS``, nearest first; the short-term memory has forgotten most
        of them, and an obstacle hiding between the IR rays may not be seen again in time),
        except those on a moving obstacle's sweep. Obstacles farther on are left to the
        avoider, as on the off-line route.

        The planner starts where the robot's centre is clear of the inflated obstacles: at
        the robot, or at the nearest point reached by a straight segment that comes no nearer
        to anything than the robot already is, within 1 cm (a stalled robot is usually inside
        an inflated region; see :func:`_free_start`). The robot turns in place to face that
        segment, tracks it, turns to face the route and tracks the route, each from rest. The
        new route is the plan from then on (:attr:`planned_route`).

        Returns:
            Whether a route was found (else ``failed_replans`` counts it and nothing changes).
        """
        params = self.planner_params
        seen = np.array(sorted(self._seen_cells), dtype=float).reshape(-1, 2) * SEEN_CELL_M
        if len(self._sweep) and len(seen):
            seen = seen[self._sweep.distance(seen) > self.params.sweep_member_m]
        seen = seen[np.hypot(*(seen - xy).T) <= REPLAN_REACH_M]
        cells = np.unique(np.round(seen / REPLAN_CELL_M), axis=0) * REPLAN_CELL_M
        cells = cells[np.argsort(np.hypot(*(cells - xy).T), kind="stable")[:REPLAN_MAX_CELLS]]
        radius = REPLAN_CELL_M / math.sqrt(2.0)
        extra = tuple(Circle(float(x), float(y), radius, "seen") for x, y in cells)
        world = WorldMap(
            self.known_map.width_m, self.known_map.height_m, self.known_map.obstacles + extra
        )
        start = _free_start(world, xy, params.margin_m)
        try:
            if start is None:
                raise PlanningError("no free start near the robot")
            route = plan(world, start, self.goal_xy_m, params, self._rng)
        except PlanningError:
            self.failed_replans += 1
            return False
        old = self._planned_trajectory
        self._planned_trajectory = _reference_like(old, route.control_points)
        if np.array_equal(start, xy):
            self._pending = None
            self._follow(self._planned_trajectory)
        else:
            # Out of the inflated region first, straight; then the route, each after a turn in
            # place (one spline through both would have a cusp where the route turns back).
            self._follow(_reference_like(old, np.linspace(xy, start, 4)))
            self._pending = self._planned_trajectory
        self.replans += 1
        self._yield = None
        self._set_mode(Mode.TRACKING)
        _reset(self.avoider)
        return True

    def _follow(self, trajectory: ReferenceTrajectory) -> None:
        """Tracking ``trajectory`` from its start, at rest, after a turn in place to face it."""
        self.trajectory = trajectory
        self._set_path()
        self.reference_time_s = 0.0
        self._aligning = "connector"
        _reset(self.tracker)

    @property
    def planned_route(self) -> ReferenceTrajectory:
        """The route to the goal the navigator follows: the off-line plan, or the latest one
        planned after a stall (``trajectory`` may be a connector or lead-in to it)."""
        return self._planned_trajectory

    def _cone_points(
        self, pose: np.ndarray, ranges: np.ndarray, unexpected: np.ndarray
    ) -> np.ndarray:
        """Points at the reading's range on the axis and both edge rays of each unexpected
        reading's cone (3 N, 2)."""
        if not unexpected.any():
            return np.zeros((0, 2))
        x, y, a = pose
        axis = a + self._angles[unexpected]
        origins = np.column_stack((np.cos(axis), np.sin(axis))) * self.layout.rim_radius_m
        fan = axis[:, None] + self._fans[unexpected][:, None] * np.array([0.0, 1.0, -1.0])
        reach = ranges[unexpected][:, None]
        px = x + origins[:, :1] + reach * np.cos(fan)
        py = y + origins[:, 1:] + reach * np.sin(fan)
        return np.column_stack((px.ravel(), py.ravel()))

    def _unstick(self, wheels: WheelSpeeds, view: ObstacleView) -> WheelSpeeds:
        """With the way ahead blocked and hardly any turn asked for, turn in place."""
        _, w = unicycle_from_wheel_speeds(wheels, self.shield_params.wheel_base_m)
        if abs(w) >= UNSTICK_TURN_RADPS / 2:
            return wheels
        # Keep the controller's own sense of turn when it has one, else the preferred side.
        side = int(np.sign(w)) if abs(w) > 1e-3 else (view.prefer_side or 1)
        return wheel_speeds_from_unicycle(
            0.0, side * UNSTICK_TURN_RADPS, self.shield_params.wheel_base_m
        )

    def _polar(self, pose: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance from the rim (m) and bearing from the heading (rad) of each point."""
        rel = points - pose[:2]
        rim = np.hypot(rel[:, 0], rel[:, 1]) - self.params.robot_radius_m
        bearing = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - pose[2])
        return rim, np.asarray(bearing).reshape(-1)

    def _threat(
        self,
        points: np.ndarray,
        rim_distance: np.ndarray,
        bearing: np.ndarray,
        s_now: float,
        margin: float,
    ) -> bool:
        """True when an unexpected point blocks the path just ahead, or is close in front."""
        p = self.params
        if len(points) == 0:
            return False
        front = np.abs(bearing) < p.front_half_angle_rad
        if (front & (rim_distance < p.close_range_m)).any():
            return True
        candidates = points[front & (rim_distance < p.enter_range_m)]
        ahead = self._path_between(s_now, s_now + p.lookahead_m)
        return self._blocked(ahead, candidates, margin)

    def _exit_point(
        self,
        xy: np.ndarray,
        s_wait: float,
        memory: np.ndarray,
        rim_distance: np.ndarray,
        bearing: np.ndarray,
        margin: float,
    ) -> tuple[float, bool] | None:
        """Where to resume tracking, or ``None`` to keep avoiding.

        With the ``clear-ahead`` rule (for a reactive avoider that deflects the robot) the
        avoidance ends as soon as no remembered point is in the way; with ``path-regained``
        (for a contour follower, as in Bug2) the robot must also be back on the reference,
        beyond where it left it, with the reference ahead clear, and then needs a clear
        connector to the path (see :meth:`_join_point`).

        Returns:
            ``(s_m, connect)``: the arc length to resume at, and whether to reach it through a
            connector (``False`` for ``clear-ahead``, and for ``path-regained`` when nothing
            unexpected is remembered and no connector is clear: the reference then resumes at
            the nearest point, as planned).
        """
        p = self.params
        s_end = s_wait + p.rejoin_search_m
        s_near = float(self.trajectory.nearest_arclength(xy, s_wait, p.rejoin_search_m))
        if p.exit_rule == "clear-ahead":
            # A reactive avoider leaves the robot wherever it deflected it; waiting for a clear
            # connector beyond the obstacle only lets it drive farther away (measured: slower
            # runs, missed goals), so the tracker resumes at the nearest point, as planned.
            in_way = (rim_distance < p.exit_range_m) & (np.abs(bearing) < p.exit_half_angle_rad)
            return None if len(memory) and in_way.any() else (s_near, False)
        if len(memory) == 0:
            s_join = self._join_point(xy, s_near, s_end, memory, margin)
            return (s_near, False) if s_join is None else (s_join, True)
        in_way = (rim_distance < p.exit_range_m) & (np.abs(bearing) < p.exit_half_angle_rad)
        if in_way.any():
            return None
        on_path = np.hypot(*(self.trajectory.positions_at_arclength(s_near) - xy))
        window = self._path_between(s_near, s_near + p.rejoin_window_m)
        if (
            on_path > p.rejoin_distance_m
            or s_near < s_wait + p.rejoin_progress_m
            or self._blocked(window, memory, margin)
        ):
            return None
        s_join = self._join_point(xy, s_near, s_end, memory, margin)
        return None if s_join is None else (s_join, True)

    def _resume_aligns(self, xy: np.ndarray) -> bool:
        """Whether tracking, resumed at the nearest path point after a ``clear-ahead`` exit,
        starts with a turn in place (until the heading is within ``resume_align_rad`` of the
        reference's): only next to a known obstacle, where the tracker's transient from a
        large heading error would cut into its inflated region (robot radius plus
        ``rejoin_known_clearance_m``). Elsewhere it costs time and changes nothing."""
        here = float(self.known_map.clearance(np.asarray(xy, dtype=float)[None])[0])
        return here < self._inflation_m + self.params.resume_align_near_m

    @property
    def _inflation_m(self) -> float:
        """The known obstacles' inflated region, from their surface (m): robot radius plus
        ``rejoin_known_clearance_m`` (the planner's clearance)."""
        return self.params.robot_radius_m + self.params.rejoin_known_clearance_m

    def _segments_out_of_inflation(
        self, xy: np.ndarray, ends: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Whether the straight segment from ``xy`` to each end (C, 2) keeps the robot's centre
        out of the known obstacles' inflated region, or, where the robot already is inside it,
        no nearer to them than it is; and the segments' samples (C, K, 2), 1 cm apart at most.
        """
        reach = np.hypot(*(ends - xy).T)
        k = max(2, math.ceil(float(reach.max()) / 0.01) + 1)
        samples = xy + np.linspace(0.0, 1.0, k)[None, :, None] * (ends - xy)[:, None, :]
        here = float(self.known_map.clearance(xy[None])[0])
        needed = min(self._inflation_m, here) - 1e-6
        return (self.known_map.clearance(samples) >= needed).all(axis=1), samples

    def _join_point(
        self, xy: np.ndarray, s_from: float, s_to: float, memory: np.ndarray, margin: float
    ) -> float | None:
        """The first arc length in ``[s_from, s_to]`` the robot can rejoin the path at.

        A candidate is at least ``rejoin_lead_m`` from the robot (or the path's end); the
        straight connector from the robot to it keeps the body ``rejoin_body_margin_m`` from
        the remembered points and the centre ``rejoin_known_clearance_m`` beyond the robot's
        radius from the known map, never coming nearer to either than the robot already is;
        and the path for ``rejoin_window_m`` beyond it is clear of the remembered points.
        """
        p = self.params
        length = self.trajectory.length_m
        s_to = min(s_to, length)
        if s_to < s_from:
            return None
        candidates = np.arange(s_from, s_to + 1e-9, JOIN_STEP_M)
        if s_to >= length and candidates[-1] < length:
            candidates = np.append(candidates, length)
        ends = self.trajectory.positions_at_arclength(candidates)
        reach = np.hypot(*(ends - xy).T)
        lead = min(p.rejoin_lead_m, float(reach[-1])) if s_to >= length else p.rejoin_lead_m
        far = reach >= lead - 1e-9
        if not far.any():
            return None
        candidates, ends = candidates[far], ends[far]
        ok, samples = self._segments_out_of_inflation(xy, ends)
        if len(memory):
            body = p.robot_radius_m + p.rejoin_body_margin_m
            rel = memory - xy
            now = np.hypot(*rel.T)  # (M,)
            gaps = np.hypot(*(samples[:, :, None, :] - memory[None, None]).transpose(3, 0, 1, 2))
            gaps = gaps.min(axis=1)  # (C, M)
            ok &= (gaps >= np.minimum(body, now)[None] - 1e-6).all(axis=1)
            # Once the robot faces along the connector, a point in its front cone within the
            # path margin would start a new avoidance (see _threat): none may be there.
            direction = np.arctan2(*(ends - xy)[:, ::-1].T)
            relative = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0])[None] - direction[:, None])
            front = np.abs(np.asarray(relative)) < p.front_half_angle_rad
            ok &= ~(front & (gaps < margin)).any(axis=1)
        for s_join in candidates[ok]:
            window = self._path_between(s_join, s_join + p.rejoin_window_m)
            if not self._blocked(window, memory, margin):
                return float(s_join)
        return None

    def _connect(self, xy: np.ndarray, s_join: float) -> None:
        """A new reference from the robot, straight to the path at ``s_join``, then along the
        rest of the path to the goal (at the same speed limits, starting at rest)."""
        old = self.trajectory
        end = old.positions_at_arclength(s_join)
        chord = float(np.hypot(*(end - xy)))
        n = max(3, math.ceil(chord / CONNECTOR_STEP_M))
        lead_in = xy + np.linspace(0.0, 1.0, n + 1)[:, None] * (end - xy)
        rest = np.arange(s_join + CONNECTOR_STEP_M, old.length_m, CONNECTOR_STEP_M)
        last = rest[-1] if len(rest) else s_join
        if old.length_m - last > 0.2 * CONNECTOR_STEP_M:
            rest = np.append(rest, old.length_m)
        points = np.vstack((lead_in, old.positions_at_arclength(rest)))
        self._follow(_reference_like(old, points))
        self.rejoins += 1

    def _view(
        self,
        pose: np.ndarray,
        ranges: np.ndarray,
        unexpected: np.ndarray,
        obstacle: np.ndarray,
        s_now: float,
    ) -> ObstacleView:
        """The avoider's summary: nearest unexpected point, sector distances, preferred side."""
        angles = wrap_angle(self._angles)
        distances = np.where(unexpected, ranges, np.inf)

        def sector(lo: float, hi: float) -> float:
            # Edges included: the 45 deg sensors count both as front and as side.
            inside = (angles >= math.radians(lo) - 1e-9) & (angles <= math.radians(hi) + 1e-9)
            return float(distances[inside].min()) if inside.any() else math.inf

        # The side to pass on: towards where the reference continues beyond the obstacle.
        s_ahead = min(s_now + 0.5, self.trajectory.length_m)
        ahead = self.trajectory.sample_at_arclength(s_ahead)
        to_obstacle = obstacle - pose[:2]
        to_path = np.array([ahead.x_m, ahead.y_m]) - pose[:2]
        cross = to_obstacle[0] * to_path[1] - to_obstacle[1] * to_path[0]
        prefer = 1 if cross > 1e-9 else (-1 if cross < -1e-9 else 0)
        return ObstacleView(
            obstacle_xy_m=(float(obstacle[0]), float(obstacle[1])),
            d_front_m=sector(-45.0, 45.0),
            d_left_m=sector(45.0, 150.0),
            d_right_m=sector(-150.0, -45.0),
            prefer_side=prefer,
        )


def _at_rest(sample: TrajectorySample) -> TrajectorySample:
    return dataclasses.replace(sample, v_mps=0.0, w_radps=0.0, dv_mps2=0.0, dw_radps2=0.0)


def _sped_up(sample: TrajectorySample, factor: float) -> TrajectorySample:
    """The sample as seen on a reference clock running ``factor`` times faster."""
    return dataclasses.replace(
        sample,
        v_mps=factor * sample.v_mps,
        w_radps=factor * sample.w_radps,
        dv_mps2=factor**2 * sample.dv_mps2,
        dw_radps2=factor**2 * sample.dw_radps2,
    )


def _free_start(world: WorldMap, xy: np.ndarray, margin_m: float) -> np.ndarray | None:
    """``xy`` if it is ``margin_m`` clear in ``world``, else the nearest such point (rings 1 cm
    apart out to ``FREE_START_REACH_M``, 10 deg steps; on a ring, the clearest) whose straight
    segment from ``xy`` comes no nearer to anything than ``xy`` is, less ``FREE_START_SLACK_M``
    (the points seen stand in the map as circles on the ``REPLAN_CELL_M`` grid: their
    surfaces are jagged by about that much); ``None`` if there is none."""
    here = float(world.clearance(xy[None])[0])
    if here >= margin_m:
        return xy.copy()
    angles = np.radians(np.arange(0.0, 360.0, 10.0))
    unit = np.column_stack((np.cos(angles), np.sin(angles)))
    fractions = np.linspace(0.0, 1.0, 21)[1:]
    for radius in np.arange(0.01, FREE_START_REACH_M + 1e-9, 0.01):
        ends = xy + radius * unit
        ok = world.clearance(ends) >= margin_m
        if not ok.any():
            continue
        segments = xy + fractions[None, :, None] * (ends[ok] - xy)[:, None, :]
        fine = (world.clearance(segments) >= here - FREE_START_SLACK_M).all(axis=1)
        if fine.any():
            candidates = ends[ok][fine]
            return candidates[int(np.argmax(world.clearance(candidates)))]
    return None


def _reference_like(template: ReferenceTrajectory, points: np.ndarray) -> ReferenceTrajectory:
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


def _pairwise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (N, M) between points a (N, 2) and b (M, 2)."""
    return np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])


def _reset(controller: object) -> None:
    reset = getattr(controller, "reset", None)
    if reset is not None:
        reset()


def _usable(ranges: np.ndarray) -> np.ndarray:
    """Readings that place a point: finite and positive (the ultrasonic driver reports 0 for
    "something nearer than 0.25 m", which says nothing about where; the IR sensors cover it)."""
    return np.isfinite(ranges) & (ranges > 0.0)


def _nearest(points: np.ndarray, xy: np.ndarray) -> np.ndarray | None:
    if len(points) == 0:
        return None
    return points[int(np.argmin(np.hypot(*(points - xy).T)))]


def _near(points: np.ndarray, xy: np.ndarray, radius: float) -> np.ndarray:
    if len(points) == 0:
        return points
    return points[np.hypot(*(points - xy).T) <= radius]
