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

While avoiding, the reference clock stops ("the reference waits"); on the way back it restarts
at the arc length where the robot rejoins, so the reference never jumps away from the robot.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Callable, Sequence

import numpy as np

from controllers.types import ObstacleView, WheelSpeeds
from planners.trajectory import ReferenceTrajectory, TrajectorySample
from planners.world import WorldMap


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
    """

    ir_angles_rad: tuple[float, ...] = tuple(math.radians(45.0 * i) for i in range(8))
    us_angles_rad: tuple[float, ...] = tuple(math.radians(a) for a in (-90, -45, 0, 45, 90))
    rim_radius_m: float = 0.07

    def __post_init__(self) -> None:
        if self.rim_radius_m <= 0:
            raise ValueError(f"rim_radius_m: expected > 0, got {self.rim_radius_m!r}")

    @property
    def angles_rad(self) -> np.ndarray:
        """All ray bearings, IR first then ultrasonic."""
        return np.asarray(self.ir_angles_rad + self.us_angles_rad, dtype=float)


@dataclasses.dataclass(frozen=True)
class DecisionParams:
    """Settings of the decision module.

    Attributes:
        robot_radius_m: The robot's body radius (m).
        known_tolerance_m: A hit closer than this to a known obstacle or wall is on the map (m).
        path_margin_m: An unexpected point closer than robot radius plus this to the reference
            path ahead blocks it (m).
        lookahead_m: How far along the reference (m) the blocking check looks.
        front_trigger_m: A point this close to the rim (m) within ``front_half_angle_rad``
            triggers avoidance even when it is off the path.
        front_half_angle_rad: Half-width of the front cone (rad).
        memory_s: How long an unexpected point is remembered after it was last seen (s).
        rejoin_window_m: The reference from the rejoin point on must be clear for this long (m).
        rejoin_search_m: How far beyond the waiting point the rejoin point may be (m).
        min_avoid_s: Shortest avoidance (s): hysteresis against chattering between modes.
        rejoin_max_distance_m: The rejoin point must be at most this far from the robot (m).
    """

    robot_radius_m: float = 0.07
    known_tolerance_m: float = 0.03
    path_margin_m: float = 0.06
    lookahead_m: float = 0.45
    front_trigger_m: float = 0.06
    front_half_angle_rad: float = math.radians(50.0)
    memory_s: float = 4.0
    rejoin_window_m: float = 0.35
    rejoin_search_m: float = 1.5
    min_avoid_s: float = 0.6
    rejoin_max_distance_m: float = 0.45

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not (isinstance(value, float | int) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{field.name}: expected a finite number >= 0, got {value!r}")
        if self.robot_radius_m <= 0:
            raise ValueError(f"robot_radius_m: expected > 0, got {self.robot_radius_m!r}")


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
    """

    wheels: WheelSpeeds
    mode: Mode
    reference: TrajectorySample
    error: tuple[float, float, float]
    obstacle_xy_m: tuple[float, float] | None
    n_unexpected: int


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
    ) -> None:
        if goal_tolerance_m <= 0:
            raise ValueError(f"goal_tolerance_m: expected > 0, got {goal_tolerance_m!r}")
        self.trajectory = trajectory
        self.known_map = known_map
        self.tracker = tracker
        self.avoider = avoider
        self.goal_xy_m = np.asarray(goal_xy_m, dtype=float)
        self.goal_tolerance_m = float(goal_tolerance_m)
        self.layout = layout or SensorLayout()
        self.params = params or DecisionParams()
        self._angles = self.layout.angles_rad
        self._path = trajectory.polyline(step_m=0.01)
        self._path_s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(self._path, axis=0).T))))
        self.reset()

    def reset(self) -> None:
        """Back to the start of the reference, tracking, with nothing remembered."""
        self.mode = Mode.TRACKING
        self.reference_time_s = 0.0
        self._avoid_since_s = 0.0
        self._memory = np.zeros((0, 2))
        self._memory_seen_s = np.zeros(0)
        self._obstacle: np.ndarray | None = None
        self.mode_switches = 0
        for controller in (self.tracker, self.avoider):
            reset = getattr(controller, "reset", None)
            if reset is not None:
                reset()

    # ------------------------------------------------------------------------------------------
    # Perception.

    def hit_points(self, pose: Sequence[float], ranges_m: np.ndarray) -> np.ndarray:
        """World-frame points (N, 2) of the finite readings (IR first, then ultrasonic)."""
        ranges = np.asarray(ranges_m, dtype=float)
        finite = np.isfinite(ranges)
        x, y, a = pose
        bearing = a + self._angles[finite]
        reach = self.layout.rim_radius_m + ranges[finite]
        return np.column_stack((x + reach * np.cos(bearing), y + reach * np.sin(bearing)))

    def unexpected_points(self, pose: Sequence[float], ranges_m: np.ndarray) -> np.ndarray:
        """The hit points that do not lie on the known map (N, 2)."""
        points = self.hit_points(pose, ranges_m)
        if len(points) == 0:
            return points
        on_map = self.known_map.clearance(points) < self.params.known_tolerance_m
        return points[~on_map]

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

    def _path_between(self, s0: float, s1: float) -> np.ndarray:
        i0, i1 = np.searchsorted(self._path_s, (s0, s1))
        return self._path[max(i0 - 1, 0) : min(i1 + 1, len(self._path))]

    def _blocked(self, segment: np.ndarray, points: np.ndarray, margin: float) -> bool:
        if len(points) == 0 or len(segment) == 0:
            return False
        return _min_distance_to_polyline(points, segment) < margin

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
        seen = self.unexpected_points(pose, ranges_m)
        self._remember(seen, time_s)
        memory = self._memory

        s_now = self.trajectory.sample(self.reference_time_s).s_m
        margin = p.robot_radius_m + p.path_margin_m
        obstacle = _nearest(memory, xy)

        if np.hypot(*(xy - self.goal_xy_m)) < self.goal_tolerance_m:
            self._set_mode(Mode.ARRIVED)
        elif self.mode == Mode.TRACKING:
            ahead = self._path_between(s_now, s_now + p.lookahead_m)
            threat = self._blocked(ahead, _near(seen, xy, p.lookahead_m), margin)
            if not threat and obstacle is not None:
                rel = obstacle - xy
                bearing = _wrap(math.atan2(rel[1], rel[0]) - pose[2])
                close = np.hypot(*rel) - p.robot_radius_m < p.front_trigger_m
                threat = close and abs(bearing) < p.front_half_angle_rad
            if threat:
                self._set_mode(Mode.AVOIDING)
                self._avoid_since_s = time_s
        elif self.mode == Mode.AVOIDING and time_s - self._avoid_since_s >= p.min_avoid_s:
            s_rejoin = self._rejoin_point(xy, s_now, memory, margin)
            if s_rejoin is not None:
                self.reference_time_s = self.trajectory.time_at_arclength(s_rejoin)
                self._set_mode(Mode.TRACKING)
                reset = getattr(self.tracker, "reset", None)
                if reset is not None:
                    reset()

        reference = self.trajectory.sample(self.reference_time_s)
        error = _posture_error(pose, reference)
        obstacle_xy = None
        if self.mode == Mode.AVOIDING and obstacle is not None:
            view = self._view(pose, ranges_m, obstacle, s_now)
            wheels = self.avoider(pose, view, dt_s)
            obstacle_xy = view.obstacle_xy_m
        elif self.mode == Mode.ARRIVED:
            wheels = WheelSpeeds(0.0, 0.0)
        else:
            if self.mode == Mode.AVOIDING:  # nothing remembered any more: rejoin at once
                self.reference_time_s = self.trajectory.time_at_arclength(
                    self.trajectory.nearest_arclength(xy, s_now)
                )
                self._set_mode(Mode.TRACKING)
                reference = self.trajectory.sample(self.reference_time_s)
                error = _posture_error(pose, reference)
            wheels = self.tracker(pose, reference, dt_s)
            self.reference_time_s += dt_s
        return NavigatorStep(
            wheels=WheelSpeeds(float(wheels[0]), float(wheels[1])),
            mode=self.mode,
            reference=reference,
            error=error,
            obstacle_xy_m=obstacle_xy,
            n_unexpected=len(seen),
        )

    def _set_mode(self, mode: Mode) -> None:
        if mode != self.mode:
            self.mode_switches += 1
            self.mode = mode

    def _rejoin_point(
        self, xy: np.ndarray, s_wait: float, memory: np.ndarray, margin: float
    ) -> float | None:
        """The first arc length ahead whose reference is clear and reachable in a clear line."""
        p = self.params
        traj = self.trajectory
        s_end = min(s_wait + p.rejoin_search_m, traj.length_m)
        candidates = np.arange(s_wait, s_end + 1e-9, 0.05)
        near = _near(memory, xy, p.rejoin_max_distance_m + p.rejoin_window_m + margin)
        for s in candidates:
            point = np.asarray(
                self._path[np.searchsorted(self._path_s, s).clip(0, len(self._path) - 1)]
            )
            if np.hypot(*(point - xy)) > p.rejoin_max_distance_m:
                continue
            window = self._path_between(s, min(s + p.rejoin_window_m, traj.length_m))
            if self._blocked(window, near, margin):
                continue
            line = np.vstack((xy, point))
            if self._blocked(line, near, margin):
                continue
            if not self.known_map.segment_free(xy, point, p.robot_radius_m):
                continue
            return float(s)
        return None

    def _view(
        self, pose: np.ndarray, ranges_m: np.ndarray, obstacle: np.ndarray, s_now: float
    ) -> ObstacleView:
        """The avoider's summary: nearest unexpected point, sector distances, preferred side."""
        ranges = np.asarray(ranges_m, dtype=float)
        points = self.hit_points(pose, ranges)
        finite = np.isfinite(ranges)
        unexpected = np.zeros(len(ranges), dtype=bool)
        if len(points):
            unexpected[finite] = self.known_map.clearance(points) >= self.params.known_tolerance_m
        angles = _wrap_array(self._angles)
        distances = np.where(unexpected, ranges, np.inf)

        def sector(lo: float, hi: float) -> float:
            inside = (angles >= math.radians(lo)) & (angles <= math.radians(hi))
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
            d_front_m=sector(-30.0, 30.0),
            d_left_m=sector(30.0, 150.0),
            d_right_m=sector(-150.0, -30.0),
            prefer_side=prefer,
        )


def _nearest(points: np.ndarray, xy: np.ndarray) -> np.ndarray | None:
    if len(points) == 0:
        return None
    return points[int(np.argmin(np.hypot(*(points - xy).T)))]


def _near(points: np.ndarray, xy: np.ndarray, radius: float) -> np.ndarray:
    if len(points) == 0:
        return points
    return points[np.hypot(*(points - xy).T) <= radius]


def _min_distance_to_polyline(points: np.ndarray, polyline: np.ndarray) -> float:
    """Smallest distance (m) from any of the points (N, 2) to a polyline (M, 2)."""
    if len(polyline) == 1:
        return float(np.hypot(*(points - polyline[0]).T).min())
    a = polyline[:-1][None, :, :]
    ab = np.diff(polyline, axis=0)[None, :, :]
    ap = points[:, None, :] - a
    denom = np.maximum((ab**2).sum(axis=2), 1e-18)
    t = np.clip((ap * ab).sum(axis=2) / denom, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return float(np.hypot(*(points[:, None, :] - closest).transpose(2, 0, 1)).min())


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _wrap_array(angles: np.ndarray) -> np.ndarray:
    return (angles + np.pi) % (2 * np.pi) - np.pi


def _posture_error(pose: np.ndarray, ref: TrajectorySample) -> tuple[float, float, float]:
    """Eq. 6: the reference posture in the robot frame."""
    dx, dy = ref.x_m - pose[0], ref.y_m - pose[1]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return (c * dx + s * dy, -s * dx + c * dy, _wrap(ref.heading_rad - pose[2]))
