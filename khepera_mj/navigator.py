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
   ``TRACKING`` once a point of the reference beyond the obstacle can be reached in a straight,
   clear line,
4. runs the tracker (sliding-mode, fuzzy or Kanayama) against the reference sampled at the
   navigator's own reference clock, or the avoider (fuzzy or wall-following) on the nearest
   unexpected point.

While avoiding, the reference clock stops ("the reference waits"). On the way back the reference
becomes a *connector*: a straight segment from where the robot is to a join point on the
planned path beyond the obstacle, then the rest of the path. The join point is the first one
at or ahead of the nearest path point that is at least ``rejoin_lead_m`` away, whose connector
keeps the body off the remembered unexpected points and outside the known obstacles' inflated
region, and beyond which the path is clear. The tracker thus starts on its reference, at rest,
instead of chasing a reference point that may lie behind the robot, across the obstacle or
round a known corner.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Callable, Sequence

import numpy as np

from controllers.kinematics import (
    posture_error,
    unicycle_from_wheel_speeds,
    wheel_speeds_from_unicycle,
    wrap_angle,
)
from controllers.types import ObstacleView, WheelSpeeds
from khepera_mj.safety import ShieldParams, shield
from planners.trajectory import ReferenceTrajectory, TrajectorySample
from planners.world import WorldMap, distance_to_polyline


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

    def __post_init__(self) -> None:
        if self.exit_rule not in EXIT_RULES:
            raise ValueError(f"exit_rule: expected one of {EXIT_RULES}, got {self.exit_rule!r}")
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name == "exit_rule":
                continue
            if not (isinstance(value, float | int) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{field.name}: expected a finite number >= 0, got {value!r}")
        if self.robot_radius_m <= 0:
            raise ValueError(f"robot_radius_m: expected > 0, got {self.robot_radius_m!r}")
        if self.front_half_angle_rad > math.pi or self.exit_half_angle_rad > math.pi:
            raise ValueError("front_half_angle_rad, exit_half_angle_rad: expected <= pi")
        if not 0.0 < self.rejoin_align_rad < math.pi:
            raise ValueError(
                f"rejoin_align_rad: expected in (0, pi), got {self.rejoin_align_rad!r}"
            )
        if self.rejoin_turn_radps <= 0:
            raise ValueError(f"rejoin_turn_radps: expected > 0, got {self.rejoin_turn_radps!r}")


UNSTICK_TURN_RADPS = 1.0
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
    """

    wheels: WheelSpeeds
    mode: Mode
    reference: TrajectorySample
    error: tuple[float, float, float]
    obstacle_xy_m: tuple[float, float] | None
    n_unexpected: int
    shield_scale: float = 1.0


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
    ) -> None:
        if goal_tolerance_m <= 0:
            raise ValueError(f"goal_tolerance_m: expected > 0, got {goal_tolerance_m!r}")
        self.trajectory = trajectory
        self._planned_trajectory = trajectory
        self.known_map = known_map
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
        self.trajectory = self._planned_trajectory
        self._set_path()
        self.goal_approaches = 0
        self.rejoins = 0
        self._aligning = False
        self.mode = Mode.TRACKING
        self.reference_time_s = 0.0
        self._avoid_since_s = 0.0
        self._memory = np.zeros((0, 2))
        self._memory_seen_s = np.zeros(0)
        self._motion = MotionEstimate()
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

    def _remember(self, points: np.ndarray, time_s: float) -> None:
        keep = time_s - self._memory_seen_s <= self.params.memory_s
        memory, seen = self._memory[keep], self._memory_seen_s[keep]
        if len(points):
            # A new hit within 2 cm of a remembered one refreshes it instead of piling up.
            if len(memory):
                near = np.hypot(*(memory[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
                refreshed = (near < 0.02).any(axis=1)
                seen = np.where(refreshed, time_s, seen)
                fresh = ~(near < 0.02).any(axis=0)
                points = points[fresh]
            memory = np.vstack((memory, points))
            seen = np.concatenate((seen, np.full(len(points), time_s)))
        self._memory, self._memory_seen_s = memory, seen

    def _carve(self, pose: np.ndarray, ranges_m: np.ndarray) -> None:
        """Forgets remembered points that a ray now sees through (the obstacle has moved).

        A remembered point within 1.5 cm of a ray, and more than 3 cm short of where that ray
        now ends (its hit, or its maximum range when it saw nothing), is no longer there.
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
        seen_through = (across < 0.015) & (along > 0.0) & (along < reach[valid][:, None] - 0.03)
        keep = ~seen_through.any(axis=0)
        self._memory, self._memory_seen_s = self._memory[keep], self._memory_seen_s[keep]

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
            # Something moves: the trail it leaves in the memory is not there any more.
            self._carve(pose, ranges_m)
        self._remember(seen, time_s)
        memory = self._memory
        self.moving_velocity_mps = moving_velocity

        sampled_from, sampled_at = self.trajectory, self.reference_time_s
        current = self.trajectory.sample(self.reference_time_s)
        s_now = current.s_m
        margin = p.robot_radius_m + p.path_margin_m
        rim_distance, bearing = self._polar(pose, memory)

        if np.hypot(*(xy - self.goal_xy_m)) < self.goal_tolerance_m:
            self._set_mode(Mode.ARRIVED)
        elif self.mode == Mode.TRACKING and not self._aligning:
            if self._threat(memory, rim_distance, bearing, s_now, margin):
                self._set_mode(Mode.AVOIDING)
                self._avoid_since_s = time_s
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
                self._set_mode(Mode.TRACKING)
                _reset(self.tracker)

        if (
            self.mode == Mode.TRACKING
            and self.reference_time_s >= self.trajectory.duration_s
            and np.hypot(*(xy - self.goal_xy_m)) >= self.goal_tolerance_m
        ):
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
            if self.mode == Mode.AVOIDING:
                obstacle = memory[int(np.argmin(rim_distance))]
                view = self._view(pose, ranges_m, unexpected, obstacle, s_now)
                wheels = self.avoider(pose, view, dt_s)
                obstacle_xy = view.obstacle_xy_m
            elif self._aligning and abs(error[2]) > p.rejoin_align_rad:
                # Turning in place towards the connector (the reference waits at its start):
                # it moves the round body into nothing, so no threat check is needed meanwhile.
                view = None
                turn = float(np.clip(3.0 * error[2], -p.rejoin_turn_radps, p.rejoin_turn_radps))
                wheels = wheel_speeds_from_unicycle(0.0, turn, self._wheel_base_m)
            else:
                self._aligning = False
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
        )

    def _set_mode(self, mode: Mode) -> None:
        if mode != self.mode:
            self.mode_switches += 1
            self.mode = mode

    def _approach_goal(self, xy: np.ndarray) -> None:
        """The reference ran out short of the goal (after an avoidance near its end): a new,
        straight reference from here to the goal takes over, at the same speed."""
        line = np.linspace(xy, self.goal_xy_m, 4)
        if np.hypot(*(self.goal_xy_m - xy)) < 1e-3:
            return
        self.trajectory = ReferenceTrajectory.from_control_points(
            line,
            speed_mps=self.trajectory.speed_mps,
            max_accel_mps2=self.trajectory.max_accel_mps2,
            max_yaw_rate_radps=self.trajectory.max_yaw_rate_radps,
        )
        self._set_path()
        self.reference_time_s = 0.0
        self.goal_approaches += 1
        _reset(self.tracker)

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
        beyond where it left it, with the reference ahead clear. Either way the robot then
        needs a clear connector to the path (see :meth:`_join_point`).

        Returns:
            ``(s_m, connect)``: the arc length to resume at, and whether to reach it through a
            connector (``False`` only when nothing unexpected is remembered and no connector
            is clear: the reference then resumes at the nearest point, as planned).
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
        # The connectors, sampled every centimetre at most: (C, K, 2).
        k = max(2, math.ceil(float(reach.max()) / 0.01) + 1)
        fractions = np.linspace(0.0, 1.0, k)[None, :, None]
        samples = xy + fractions * (ends - xy)[:, None, :]
        here = float(self.known_map.clearance(xy[None])[0])
        needed = min(p.robot_radius_m + p.rejoin_known_clearance_m, here) - 1e-6
        ok = (self.known_map.clearance(samples) >= needed).all(axis=1)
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
        self.trajectory = ReferenceTrajectory.from_control_points(
            points,
            speed_mps=old.speed_mps,
            max_accel_mps2=old.max_accel_mps2,
            max_yaw_rate_radps=old.max_yaw_rate_radps,
        )
        self._set_path()
        self.reference_time_s = 0.0
        self.rejoins += 1
        self._aligning = True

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
