"""The navigation task: a dm_control composer Task that owns one episode of a scenario.

It places the Khepera IV at the scenario's start pose, plans the reference from the *known* map
only (the off-line phase) in :meth:`NavigationTask.initialize_episode`, runs the on-line phase's
navigator each control period on the rangefinders corrupted by the scenario's noise
(:func:`~khepera_mj.sensor_noise.corrupt_ranges`), hands the wheel command to the robot's action
path (:meth:`~khepera_mj.robot.KheperaIV.apply_action`: actuator lag and wheel calibration), and
exposes observables, a reward and termination. Moving obstacles are props that move themselves
(:class:`~khepera_mj.props.ShuttleObstacle`).

The action is a residual on the navigator's wheel speeds (m/s) when ``autopilot`` is on (send
zeros to watch the paper's method), or the raw wheel speeds (m/s) for a user's own policy when it
is off; the reference and the tracking error are observed either way.
"""

from __future__ import annotations

import os

# MuJoCo picks its OpenGL backend when first imported: off-screen EGL unless the user chose one.
os.environ.setdefault("MUJOCO_GL", "egl")

import dataclasses
import math
from typing import Any

import numpy as np
from dm_control import composer
from dm_control.composer.observation import observable
from dm_env import specs

from controllers.kinematics import posture_error, saturate_wheel_speeds
from controllers.types import WheelSpeeds
from khepera_mj import observations
from khepera_mj.arena import PHYSICS_TIMESTEP_S, MazeArena
from khepera_mj.contacts import ContactCounter
from khepera_mj.geometry import (
    IR_ANGLES_RAD,
    KHEPERA_IV,
    US_ANGLES_RAD,
    RobotGeometry,
    SensorLayout,
)
from khepera_mj.localization import Odometry, OdometryParams
from khepera_mj.navigation import (
    Mode,
    Navigator,
    NavigatorParams,
    StepEvents,
)
from khepera_mj.plugins import AVOIDERS, TRACKERS, describe, exit_rule_of
from khepera_mj.records import StepRecord as StepRecord  # re-exported: the record type
from khepera_mj.records import StepRecords
from khepera_mj.robot import WHEEL_RADIUS_M, KheperaIV
from khepera_mj.safety import SafetyShield
from khepera_mj.scenario import Scenario
from khepera_mj.sensor_noise import RangeNoise, corrupt_ranges
from khepera_mj.shapes import footprint_radius, shape_centre, shape_shifted
from planners.roadmap import Plan, PlannerParams, plan
from planners.trajectory import ReferenceTrajectory
from planners.world import WorldMap

NO_EVENTS = StepEvents()
CONTROL_TIMESTEP_S = 0.02
MAX_WHEEL_SPEED_MPS = 0.8
REFERENCE_ACCEL_MPS2 = 0.3
# The reference's bound on each wheel's rim acceleration (m/s^2): the same 0.3 m/s^2 as its
# linear acceleration, about a ninth of what the motors can give (robot.MODELLED_ACCELERATION_MPS2,
# 2.74 m/s^2 from Webots' Khepera IV motor "acceleration 130.45" rad/s^2 x 0.021 m), so that the
# tracker keeps most of the motors' authority for its corrections.
REFERENCE_WHEEL_ACCEL_MPS2 = REFERENCE_ACCEL_MPS2
REFERENCE_YAW_RATE_RADPS = 1.5
#: What the ``navigator_mode`` observation reads when the navigator does not drive
#: (``autopilot=False``); otherwise it reads a :class:`~khepera_mj.navigation.Mode` value.
AUTOPILOT_OFF_MODE = -1
#: With the autopilot off the reward follows the robot's projection onto the planned path,
#: searched this far (m) behind and ahead of the last one: far more than one control period's
#: travel (16 mm at 0.8 m/s), little enough never to jump across a fold of the path.
PROGRESS_WINDOW_M = 0.25


def make_tracker(spec: str | Any):
    """A tracker from a name (``smc``), a ``module:Name`` spec, a class or an instance.

    See :mod:`khepera_mj.plugins`; raises :class:`~khepera_mj.plugins.PluginError`.
    """
    return TRACKERS.create(spec)


def make_avoider(spec: str | Any):
    """An avoider from a name (``fuzzy``), a ``module:Name`` spec, a class or an instance."""
    return AVOIDERS.create(spec)


def planner_params(scenario: Scenario) -> PlannerParams:
    """The planner settings of a scenario's ``[planner]`` table."""
    nodes = scenario.planner.nodes
    return PlannerParams(
        node_count=nodes,
        robot_radius_m=KHEPERA_IV.body_radius_m,
        clearance_m=scenario.planner.clearance_m,
        shortcut=scenario.planner.shortcut,
        sharpness_1pm2=scenario.planner.sharpness_1pm2 if scenario.planner.smooth else None,
        # The default bounds only the automatic doubling; a count asked for is always allowed
        # (the scenario format caps it: MAX_PLANNER_NODES).
        max_node_count=max(PlannerParams.max_node_count, nodes),
    )


def plan_reference(scenario: Scenario) -> tuple[Plan, ReferenceTrajectory]:
    """The off-line phase for a scenario: plan on the known map, then time-parametrise."""
    params = planner_params(scenario)
    rng = np.random.default_rng(scenario.planner.seed)
    result = plan(scenario.known_map, scenario.start_pose[:2], scenario.goal_xy_m, params, rng)
    return result, reference_of(result, scenario.navigator.speed_mps)


def reference_of(result: Plan, speed_mps: float) -> ReferenceTrajectory:
    """A plan's route time-parametrised as an episode's reference is (speed m/s)."""
    smoothed = result.method == "smoothed"
    return ReferenceTrajectory.from_control_points(
        result.control_points,
        speed_mps=speed_mps,
        max_accel_mps2=REFERENCE_ACCEL_MPS2,
        max_yaw_rate_radps=REFERENCE_YAW_RATE_RADPS,
        # The wheel bound comes with the smoothed route: on the hug's curvature ramps (sharpness
        # in the thousands of 1/m^2) it would make the reference crawl through every corner, and
        # the paper's route stays as the paper times it.
        max_wheel_accel_mps2=REFERENCE_WHEEL_ACCEL_MPS2 if smoothed else None,
        wheel_base_m=KHEPERA_IV.wheel_base_m if smoothed else None,
    )


class NavigationTask(composer.Task):
    """One scenario as a composer task.

    Args:
        scenario: What to navigate.
        tracker: A tracker name or ``module:Name`` spec, a class or an instance (see
            :mod:`khepera_mj.plugins`); defaults to the scenario's ``navigator.tracker``.
        avoider: The same for the avoider; defaults to the scenario's ``navigator.avoider``.
        autopilot: Run the navigator (the action is a residual on its wheel speeds) or not (the
            action is the raw wheel speeds).
        control_timestep_s: Control period (s).
        physics_timestep_s: Physics step (s).
        contact_penalty: Reward subtracted per new contact event.
        terminate_on_contact: End the episode at the first contact event (``False``: the robot
            goes on after a bump, as in the paper's runs).
        quality_rendering: Shadows and reflections in the arena (slower to render).
        navigator_params: The navigator's settings (default: the defaults, with the
            scenario's planner clearance kept by connectors and goal approaches and its
            ``navigator.replan`` switch); the safety shield is their ``shield`` group.
    """

    def __init__(
        self,
        scenario: Scenario,
        tracker: str | Any | None = None,
        avoider: str | Any | None = None,
        autopilot: bool = True,
        control_timestep_s: float = CONTROL_TIMESTEP_S,
        physics_timestep_s: float = PHYSICS_TIMESTEP_S,
        contact_penalty: float = 1.0,
        terminate_on_contact: bool = False,
        quality_rendering: bool = False,
        navigator_params: NavigatorParams | None = None,
    ) -> None:
        if control_timestep_s <= 0 or physics_timestep_s <= 0:
            raise ValueError("control_timestep_s and physics_timestep_s: expected > 0")
        self.scenario = scenario
        tracker = scenario.navigator.tracker if tracker is None else tracker
        avoider = scenario.navigator.avoider if avoider is None else avoider
        self._tracker = make_tracker(tracker)
        self._avoider = make_avoider(avoider)
        self.tracker_name = tracker if isinstance(tracker, str) else describe(tracker)
        self.avoider_name = avoider if isinstance(avoider, str) else describe(avoider)
        self.autopilot = autopilot
        self.contact_penalty = float(contact_penalty)
        self.terminate_on_contact = bool(terminate_on_contact)
        # The avoider declares its exit rule; a bad one is a one-line error naming it.
        exit_rule_of(self._avoider, self.avoider_name)
        # The scenario's [navigator.<group>] tables, unless the caller passes its own; a
        # known-map clearance left unset is the planner's.
        self.navigator_params = (
            navigator_params or scenario.navigator.params
        ).with_known_clearance(scenario.planner.clearance_m)
        self._arena = MazeArena(scenario, quality=quality_rendering)
        disturb = scenario.disturbances
        # The firmware (and the odometry) believe the nominal radius; the real wheel is off by
        # wheel_radius_error.
        self._robot = KheperaIV(
            wheel_radius_m=WHEEL_RADIUS_M * (1.0 + disturb.wheel_radius_error),
            calibrated_wheel_radius_m=WHEEL_RADIUS_M,
            actuator_lag_s=disturb.actuator_lag_s,
            payload_kg=disturb.payload_kg,
        )
        self._range_noise = RangeNoise(
            ir_noise_m=disturb.ir_noise_m, us_noise_m=disturb.us_noise_m, dropout=disturb.dropout
        )
        self._arena.add_free_entity(self._robot)
        self._contacts = ContactCounter(self._robot.mjcf_model.find_all("geom"), self._arena.floor)
        self.set_timesteps(control_timestep=control_timestep_s, physics_timestep=physics_timestep_s)
        self._plan_cache: tuple[Plan, ReferenceTrajectory] | None = None
        self._static_unexpected = [
            (geom, u.shape)
            for geom, u in zip(self._arena.unexpected_geoms, scenario.unexpected, strict=True)
            if u.moving is None
        ]
        self._obstacle_map = self._physical_map([shape for _, shape in self._static_unexpected])
        self.records = StepRecords()
        self.navigator: Navigator | None = None
        self._add_observables()

    # ------------------------------------------------------------------------------------------
    # Composer plumbing.

    @property
    def root_entity(self) -> MazeArena:
        return self._arena

    @property
    def robot(self) -> KheperaIV:
        """The robot entity."""
        return self._robot

    @property
    def arena(self) -> MazeArena:
        """The arena entity."""
        return self._arena

    @property
    def plan(self) -> Plan:
        """The off-line plan (computed on first use, then cached: it depends on the known map)."""
        return self._planned()[0]

    @property
    def trajectory(self) -> ReferenceTrajectory:
        """The time-parametrised reference."""
        return self._planned()[1]

    def _planned(self) -> tuple[Plan, ReferenceTrajectory]:
        if self._plan_cache is None:
            self._plan_cache = plan_reference(self.scenario)
        return self._plan_cache

    def action_spec(self, physics) -> specs.BoundedArray:
        name = "wheel_speed_residual" if self.autopilot else "wheel_speed"
        return specs.BoundedArray(
            shape=(2,),
            dtype=np.float64,
            minimum=-MAX_WHEEL_SPEED_MPS,
            maximum=MAX_WHEEL_SPEED_MPS,
            name=f"{name}_left_right_mps",
        )

    def _add_observables(self) -> None:
        """Enables the observations :func:`khepera_mj.observations.describe` documents."""
        reads = {
            "pose": self._robot.get_pose,
            "pose_estimate": self._pose_estimate,
            "goal_position_m": lambda physics: np.array(self.scenario.goal_xy_m, dtype=float),
            "goal_vector_m": self._goal_vector,
            "reference_posture": lambda physics: self._last_reference.copy(),
            "tracking_error": lambda physics: self._last_error.copy(),
            "wheel_speeds_mps": self._wheel_speeds_mps,
            "ir_ranges_m": lambda physics: self._observed_ranges(physics)[0],
            "ir_hit": lambda physics: self._observed_ranges(physics)[1],
            "ultrasonic_ranges_m": lambda physics: self._observed_ranges(physics)[2],
            "ultrasonic_hit": lambda physics: self._observed_ranges(physics)[3],
            "navigator_mode": lambda physics: np.array([self.navigator_mode], dtype=np.int64),
        }
        assert tuple(reads) == observations.NAMES, "observations.NAMES lists every observable"
        self._task_observables = {name: observable.Generic(read) for name, read in reads.items()}
        for obs in self._task_observables.values():
            obs.enabled = True
        self._last_reference = np.zeros(6)
        self._last_error = np.zeros(3)
        self._mode = Mode.TRACKING
        # dm_control reads every observable once when it builds the environment, before any
        # episode: until then the readings are noise-free (no draw from the episode's stream)
        # and the pose estimate is the true pose.
        self._ranges = self._observed = None
        self._random_state = None
        self._odometry = None

    @property
    def navigator_mode(self) -> int:
        """The ``navigator_mode`` observation: the navigator's :class:`Mode` value this control
        period, or ``AUTOPILOT_OFF_MODE`` (-1) when the autopilot is off."""
        return int(self._mode) if self.autopilot else AUTOPILOT_OFF_MODE

    def _goal_vector(self, physics) -> np.ndarray:
        """The goal's position relative to the estimated pose, robot frame (m, x fwd, y left)."""
        x, y, heading = self._pose_estimate(physics)
        dx, dy = self.scenario.goal_xy_m[0] - x, self.scenario.goal_xy_m[1] - y
        c, s = math.cos(heading), math.sin(heading)
        return np.array([c * dx + s * dy, -s * dx + c * dy])

    def _wheel_speeds_mps(self, physics) -> np.ndarray:
        """Encoder rates times the wheel radius the robot believes (m/s), (left, right)."""
        _, speeds = self._robot.read_encoders(physics)
        return np.asarray(speeds, dtype=float) * self._robot.calibrated_wheel_radius_m

    def _sensed_ranges(self, physics) -> np.ndarray:
        """This control period's IR then ultrasonic ranges (m), noise included (see `_sense`).

        Sensed once per period, on first use (the observation after a step, or the navigator
        in the next ``before_step``: the physics state is the same), so that the navigator and
        the observations see the same reading and the noise is drawn once, in the order it
        always was.
        """
        if self._ranges is None:
            self._ranges = self._sense(physics, self._random_state)
        return self._ranges

    def _observed_ranges(self, physics):
        """(ir_ranges_m, ir_hit, ultrasonic_ranges_m, ultrasonic_hit): a miss reads the
        sensor's maximum range with its hit flag false, every range clipped to [0, max].

        Worked out once per period (four observables read it), like the reading itself.
        """
        if self._observed is None or self._ranges is None:
            ranges = self._sensed_ranges(physics)
            ir, us = ranges[:8], ranges[8:]
            ir_max, us_max = self._robot.ir_max_range_m, self._robot.us_max_range_m
            ir_hit, us_hit = np.isfinite(ir), np.isfinite(us)
            # np.minimum(np.maximum(...)): np.clip's numbers, at a fraction of its cost.
            self._observed = (
                np.minimum(np.maximum(np.where(ir_hit, ir, ir_max), 0.0), ir_max),
                ir_hit,
                np.minimum(np.maximum(np.where(us_hit, us, us_max), 0.0), us_max),
                us_hit,
            )
        return self._observed

    @property
    def task_observables(self):
        return self._task_observables

    def _physical_map(self, unexpected_shapes) -> WorldMap:
        width, height = self.scenario.arena_size_m
        return WorldMap(width, height, self.scenario.known + tuple(unexpected_shapes))

    def _place_unexpected(self, physics, random_state: np.random.RandomState) -> None:
        """Moves each static unexpected obstacle along the route by a random distance.

        The shift is uniform in ``[-obstacle_jitter_m, +obstacle_jitter_m]`` along the planned
        path, taken from where the obstacle's centre projects onto it; a draw that would put
        the obstacle on a known one or too near the start or goal is redrawn (up to 20 times,
        then the obstacle stays where the scenario put it).
        """
        jitter = self.scenario.disturbances.obstacle_jitter_m
        shapes = []
        for geom, shape in self._static_unexpected:
            placed = shape
            if jitter > 0:
                centre = np.array(shape_centre(shape))
                s0 = self.trajectory.nearest_arclength(centre)
                p0 = self.trajectory.sample_at_arclength(s0)
                for _ in range(20):
                    ds = random_state.uniform(-jitter, jitter)
                    p1 = self.trajectory.sample_at_arclength(
                        float(np.clip(s0 + ds, 0.0, self.trajectory.length_m))
                    )
                    candidate = shape_shifted(shape, p1.x_m - p0.x_m, p1.y_m - p0.y_m)
                    if self._placement_ok(candidate):
                        placed = candidate
                        break
            physics.bind(geom).pos[:2] = shape_centre(placed)
            shapes.append(placed)
        self._obstacle_map = self._physical_map(shapes)

    def _placement_ok(self, shape) -> bool:
        known = self.scenario.known_map
        cx, cy = shape_centre(shape)
        if known.clearance(np.array([[cx, cy]]))[0] < footprint_radius(shape):
            return False
        alone = WorldMap(self.scenario.arena_size_m[0], self.scenario.arena_size_m[1], (shape,))
        ends = np.array([self.scenario.start_pose[:2], self.scenario.goal_xy_m])
        return bool((alone.obstacle_clearance(ends) > 0.25).all())

    # ------------------------------------------------------------------------------------------
    # Episode.

    def initialize_episode(self, physics, random_state: np.random.RandomState) -> None:
        x, y, heading = self.scenario.start_pose
        self._random_state = random_state
        self._ranges = self._observed = None
        self._place_unexpected(physics, random_state)
        self._robot.set_pose(physics, x, y, heading)
        _, trajectory = self._planned()
        robot = self._robot
        geometry = RobotGeometry(
            body_radius_m=robot.body_radius_m,
            wheel_base_m=robot.wheel_base_m,
            sensors=SensorLayout(
                ir_angles_rad=IR_ANGLES_RAD,
                us_angles_rad=US_ANGLES_RAD,
                rim_radius_m=robot.body_radius_m,
                ir_max_range_m=robot.ir_max_range_m,
                us_max_range_m=robot.us_max_range_m,
                ir_beam_half_angle_rad=robot.ir_beam_half_angle_rad,
                us_beam_half_angle_rad=robot.us_beam_half_angle_rad,
            ),
        )
        self.shield = SafetyShield(self.scenario.known_map, self.navigator_params.shield, geometry)
        self.navigator = Navigator(
            trajectory,
            self.scenario.known_map,
            self._tracker,
            self._avoider,
            self.scenario.goal_xy_m,
            self.scenario.goal_tolerance_m,
            geometry=geometry,
            params=self.navigator_params,
            planner_params=planner_params(self.scenario),
            # Its own stream: replanning never shifts the episode's other random draws.
            rng=np.random.default_rng([self.scenario.planner.seed, 1]),
        )
        angles, _ = self._robot.read_encoders(physics)
        self._odometry = Odometry(
            OdometryParams(wheel_radius_m=self._robot.calibrated_wheel_radius_m)
        )
        self._odometry.reset(self.scenario.start_pose, angles)
        self._reference_time_s = 0.0
        self._contacts.reset()
        self._new_contacts = 0
        # Distance left along the reference being followed (m), and which reference that is.
        self._remaining_m = self._last_remaining_m = None
        self._followed = None
        self._progress_s_m = 0.0  # the robot's projection on the planned path (autopilot off)
        self._mode = Mode.TRACKING
        self._command = WheelSpeeds(0.0, 0.0)
        # One row per control period; room for the whole time limit when it is finite.
        limit = self.scenario.physics.time_limit_s
        rows = int(limit / self.control_timestep) + 2 if math.isfinite(limit) else 256
        self.records = StepRecords(min(rows, 1 << 20))
        self.left_arena_at_s: float | None = None  # when the robot's centre left the arena
        self.replanned_routes: list[ReferenceTrajectory] = []  # after each stall, in order
        # How often each of the navigator's events (see StepEvents) happened this episode.
        self.event_counts = dict.fromkeys((f.name for f in dataclasses.fields(StepEvents)), 0)
        self.last_ranges_m: np.ndarray | None = None  # IR then ultrasonic, as last sensed (m)
        # What the reference and tracking-error observations read before the first step.
        self._set_reference(self.scenario.start_pose, trajectory.sample(0.0))

    def _set_reference(self, pose, ref) -> None:
        self._last_reference = _posture(ref)
        self._last_error = np.asarray(posture_error(pose, ref))

    def _uses_odometry(self) -> bool:
        """Whether the pose estimate is the odometry's (else it is the true pose)."""
        return self.scenario.navigator.localization == "odometry" and self._odometry is not None

    def _pose_estimate(self, physics) -> np.ndarray:
        if self._uses_odometry():
            return self._odometry.pose.copy()
        return self._robot.get_pose(physics)

    def _estimate_from(self, pose: np.ndarray) -> np.ndarray:
        """:meth:`_pose_estimate` given the true pose of the same state."""
        if self._uses_odometry():
            return self._odometry.pose.copy()
        return pose

    def before_step(self, physics, action, random_state) -> None:
        left, right = _action_mps(action)
        pose = self._pose_estimate(physics)
        dt = self.control_timestep
        time_s = float(physics.data.time)
        if self.autopilot:
            ranges = self._sensed_ranges(physics)
            self.last_ranges_m = ranges  # what the navigator saw (the video draws these rays)
            # The safety shield filters the navigator's command, as a collision monitor does.
            decided = self.shield.filter(pose, self.navigator.step(pose, ranges, time_s, dt))
            if decided.events != NO_EVENTS:
                for name, happened in dataclasses.asdict(decided.events).items():
                    self.event_counts[name] += happened
                if decided.events.replanned:
                    self.replanned_routes.append(self.navigator.planned_route)
            wheels = decided.wheels
            left, right = float(wheels[0]) + left, float(wheels[1]) + right
            self._mode = decided.mode
            ref = decided.reference
            self._last_error = np.asarray(decided.error)
        else:
            ref = self.navigator.trajectory.sample(self._reference_time_s)
            self._reference_time_s += dt
            self._mode = Mode.TRACKING
            self._last_error = np.asarray(posture_error(pose, ref))
        self._last_reference = _posture(ref)
        followed = self.navigator.trajectory
        remaining = followed.length_m - ref.s_m
        if followed is not self._followed:  # a new reference (connector, goal approach)
            self._followed, self._last_remaining_m = followed, remaining
        self._remaining_m = remaining
        self._command = saturate_wheel_speeds(WheelSpeeds(left, right), MAX_WHEEL_SPEED_MPS)
        self._robot.apply_action(physics, self._command, random_state, period_s=dt)

    def _sense(self, physics, random_state: np.random.RandomState) -> np.ndarray:
        """IR then ultrasonic ranges (m), with the scenario's noise and dropout applied."""
        ranges = self._robot.read_rangefinders(physics)
        # Read while the environment is built (no episode stream yet), or nothing to apply.
        if random_state is None or not self._range_noise.active:
            return ranges
        ir, us = corrupt_ranges(ranges[:8], ranges[8:], self._range_noise, random_state)
        return np.concatenate((ir, us))

    def after_step(self, physics, random_state) -> None:
        # The physics moved on: the next reading is a new one.
        self._ranges = self._observed = None
        state = self._robot.read_state(physics)  # pose, encoders, forward speed, slip
        if self._uses_odometry():  # nothing else reads the odometry's estimate
            self._odometry.update(state.wheel_angles_rad)
        pose = state.pose
        time_s = float(physics.data.time)
        width, height = self.scenario.arena_size_m
        if self.left_arena_at_s is None and not (0.0 < pose[0] < width and 0.0 < pose[1] < height):
            # Pushed through a wall (a fast mover): nothing after this is navigation.
            self.left_arena_at_s = time_s
        clearance = self._clearance(physics, pose)
        # The pose just read gives the heading and, without odometry, the estimate (the
        # records copy both).
        heading, forward_mps = float(pose[2]), state.forward_mps
        velocity = (forward_mps * math.cos(heading), forward_mps * math.sin(heading))
        self._new_contacts = self._contacts.update(physics, clearance, pose[:2], velocity)
        self.records.append(
            time_s,
            pose,
            self._estimate_from(pose),
            self._last_reference,
            self._last_error,
            int(self._mode),
            self._command,
            state.wheel_speeds_radps * self._robot.wheel_radius_m,
            state.slip,
            clearance,
            self.contact_events,
        )

    def _clearance(self, physics, pose: np.ndarray) -> float:
        """Distance (m) from the robot's body to the nearest obstacle or wall surface."""
        xy = pose[None, :2]
        clearance = float(self._obstacle_map.clearance(xy)[0])
        for obstacle in self._arena.moving_obstacles:
            centre = obstacle.get_position_xy(physics)
            distance = float(np.hypot(*(pose[:2] - centre)))
            clearance = min(clearance, distance - obstacle.footprint_radius_m)
        return clearance - self._robot.body_radius_m

    @property
    def contact_events(self) -> int:
        """Contact events of the robot with walls and obstacles so far this episode."""
        return self._contacts.events

    @property
    def contact_kinds(self) -> tuple[int, int]:
        """The contact events so far as (at fault, passive): see :mod:`khepera_mj.contacts`."""
        return self._contacts.at_fault, self._contacts.passive

    def get_reward(self, physics) -> float:
        """Metres of progress this control period, minus ``contact_penalty`` per new contact.

        With the autopilot on, progress is the decrease of the distance left along the
        reference the navigator follows (``L - s_r``); when the navigator replaces it (a rejoin
        connector, a goal approach, a replanned route) the count goes on from the new one,
        without a jump. With the autopilot off (the reference then runs on with time whatever
        the robot does), progress is the increase of ``s_p``, the arc length of the planned
        path's point nearest the robot's true centre, searched within ``PROGRESS_WINDOW_M`` of
        the last one (negative when the robot drives back).
        """
        if not self.autopilot:
            xy = self._robot.get_pose(physics)[:2]
            s = self.trajectory.nearest_arclength(
                xy, s_from_m=self._progress_s_m - PROGRESS_WINDOW_M, window_m=2 * PROGRESS_WINDOW_M
            )
            progress, self._progress_s_m = s - self._progress_s_m, s
        elif self._remaining_m is None:
            progress = 0.0
        else:
            progress = self._last_remaining_m - self._remaining_m
            self._last_remaining_m = self._remaining_m
        return float(progress - self.contact_penalty * self._new_contacts)

    def goal_reached(self, physics) -> bool:
        """True when the robot's real centre is within the goal tolerance."""
        x, y = self._robot.get_xy(physics)
        goal_x, goal_y = self.scenario.goal_xy_m
        distance = np.hypot(x - goal_x, y - goal_y)
        return bool(distance < self.scenario.goal_tolerance_m)

    def should_terminate_episode(self, physics) -> bool:
        """Goal reached, navigator arrived, or (with ``terminate_on_contact``) a contact.

        The navigator stops where it *believes* the goal is (odometry may be wrong), so its
        arrival ends the episode too. The time limit is the environment's, not a termination.
        """
        arrived = self.navigator is not None and self.navigator.mode == Mode.ARRIVED
        return (
            arrived
            or self.goal_reached(physics)
            or self.left_arena_at_s is not None
            or self._crashed()
        )

    def _crashed(self) -> bool:
        return self.terminate_on_contact and self.contact_events > 0

    def get_discount(self, physics) -> float:
        """0 at the goal or at an episode-ending contact, else 1."""
        return 0.0 if self.goal_reached(physics) or self._crashed() else 1.0


def _action_mps(action) -> tuple[float, float]:
    """The action as two finite floats (m/s), or a one-line ValueError naming it."""
    if type(action) is np.ndarray and action.shape == (2,) and action.dtype == np.float64:
        left, right = action.tolist()
    else:
        try:
            array = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            array = np.full(1, np.nan)
        if array.shape != (2,):
            raise ValueError(f"action: expected 2 finite wheel speeds (m/s), got {action!r}")
        left, right = array.tolist()
    if not (math.isfinite(left) and math.isfinite(right)):
        raise ValueError(f"action: expected 2 finite wheel speeds (m/s), got {action!r}")
    return left, right


def _posture(ref) -> np.ndarray:
    """A reference sample as the ``reference_posture`` observation (x, y, a, v, w, s)."""
    return np.array([ref.x_m, ref.y_m, ref.heading_rad, ref.v_mps, ref.w_radps, ref.s_m])
