"""The decision module (the paper's Fig. 3): arbitration between tracking and avoidance.

Each control period :meth:`Navigator.step` perceives (:mod:`.perception`), decides the
:class:`Mode` with hysteresis, and acts: the tracker against the reference sampled at the
reference clock (:mod:`.reference`), or the avoider on the nearest unexpected point
(:mod:`.avoidance`), or a turn in place, or a hold for an obstacle seen moving
(:mod:`.moving`). Beyond the paper, a watchdog (:mod:`.progress`) replans from where the robot
is (:mod:`.replanner`) when it stalls or goes round an obstacle back onto its own track. The
safety shield filters the command afterwards (:class:`khepera_mj.safety.SafetyShield`). Pure
numpy: it reads poses and rangefinder distances, never MuJoCo.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Callable, Sequence

import numpy as np

from controllers.kinematics import posture_error, wheel_speeds_from_unicycle
from controllers.types import ObstacleView, WheelSpeeds
from khepera_mj.geometry import KHEPERA_IV, RobotGeometry
from khepera_mj.navigation.avoidance import AvoidanceTrigger, exit_rule_of
from khepera_mj.navigation.moving import MovingObstacles, YieldDecision, YieldState
from khepera_mj.navigation.params import NavigatorParams
from khepera_mj.navigation.perception import Percept, Perception
from khepera_mj.navigation.progress import LoopDetector, ProgressChecker
from khepera_mj.navigation.reference import Alignment, ReferenceFollower
from khepera_mj.navigation.replanner import Replanner
from khepera_mj.navigation.tracks import ObstacleTracker
from planners.roadmap import PlannerParams
from planners.trajectory import ReferenceTrajectory, TrajectorySample
from planners.world import WorldMap

Controller = Callable[..., WheelSpeeds]


class Mode(enum.IntEnum):
    """What the navigator is doing; its integer value is what the task observes.

    ``TRACKING``, ``ALIGNING`` (turning in place before tracking resumes) and ``CROSSING``
    (tracking faster across a moving obstacle's sweep) follow the reference; ``AVOIDING`` (the
    avoider drives) and ``YIELDING`` (holding for a moving obstacle) leave it waiting.
    """

    TRACKING = 0
    AVOIDING = 1
    ARRIVED = 2
    YIELDING = 3
    CROSSING = 4
    ALIGNING = 5

    @property
    def family(self) -> Mode:
        """``TRACKING`` for the modes that follow the reference, ``AVOIDING`` for those in
        which it waits, ``ARRIVED``: the paper's three modes."""
        if self in (Mode.AVOIDING, Mode.YIELDING):
            return Mode.AVOIDING
        return Mode.ARRIVED if self is Mode.ARRIVED else Mode.TRACKING


#: The modes in which the reference waits (the paper's "avoidance"), as integers.
WAITING_MODES = (int(Mode.AVOIDING), int(Mode.YIELDING))
#: The modes in which the robot follows the reference, as integers.
FOLLOWING_MODES = (int(Mode.TRACKING), int(Mode.CROSSING), int(Mode.ALIGNING))


def mode_family(modes: np.ndarray) -> np.ndarray:
    """:attr:`Mode.family` of each of an array of mode integers (int array)."""
    modes = np.asarray(modes).astype(int)
    family = np.full(modes.shape, int(Mode.TRACKING))
    family[np.isin(modes, WAITING_MODES)] = int(Mode.AVOIDING)
    family[modes == int(Mode.ARRIVED)] = int(Mode.ARRIVED)
    return family


@dataclasses.dataclass(frozen=True)
class StepEvents:
    """What happened to the reference in one control period.

    Attributes:
        replanned: A new route was planned (it is :attr:`Navigator.planned_route`).
        replan_failed: A stall or loop called for a new route and none was found.
        rejoined: The reference became a connector back to the path after an avoidance.
        goal_approach: The reference ran out short of the goal and was replaced.
    """

    replanned: bool = False
    replan_failed: bool = False
    rejoined: bool = False
    goal_approach: bool = False


@dataclasses.dataclass(frozen=True)
class NavigatorStep:
    """What one control period decided (for the shield, observables, logs and figures).

    Attributes:
        wheels: Commanded wheel speeds (m/s), before the task's residual is added.
        mode: The mode that produced them.
        reference: The reference sample tracked (frozen while avoiding).
        error: ``(x_e, y_e, a_e)`` posture error in the robot frame (eq. 6), m, m, rad.
        obstacle_xy_m: The unexpected obstacle point avoided, if any.
        n_unexpected: How many unexpected points the sensors returned this period.
        percept: What the sensors said.
        view: What the avoider was shown (``None`` unless avoiding).
        events: What happened to the reference.
        shield_scale: Fraction of the controller's linear speed the safety shield let through
            (1.0 until a shield filters the step).
    """

    wheels: WheelSpeeds
    mode: Mode
    reference: TrajectorySample
    error: tuple[float, float, float]
    obstacle_xy_m: tuple[float, float] | None
    n_unexpected: int
    percept: Percept
    view: ObstacleView | None = None
    events: StepEvents = StepEvents()
    shield_scale: float = 1.0

    @property
    def yielding(self) -> bool:
        """Whether the robot holds for a moving obstacle to go by."""
        return self.mode is Mode.YIELDING

    @property
    def arrived(self) -> bool:
        return self.mode is Mode.ARRIVED


class Navigator:
    """The decision module and the controllers it switches between.

    Args:
        trajectory: The reference planned off-line.
        known_map: The map the robot was given (the planner's map).
        tracker: A tracker, called ``tracker(pose, reference, dt_s) -> WheelSpeeds``.
        avoider: An avoider, called ``avoider(pose, view, dt_s) -> WheelSpeeds``; its
            ``exit_rule`` attribute (``clear-ahead`` when it has none) says when the
            avoidance ends (see :mod:`khepera_mj.navigation.avoidance`).
        goal_xy_m: Goal position (m).
        goal_tolerance_m: The goal is reached when the robot's centre is this close (m).
        geometry: The robot's body, wheel base and rangefinders.
        params: Settings, one group per component.
        planner_params: The off-line planner's settings, for replanning on a stall;
            ``None`` never replans.
        rng: The replanner's random roadmap nodes come from here (default: seed 0).
    """

    def __init__(
        self,
        trajectory: ReferenceTrajectory,
        known_map: WorldMap,
        tracker: Controller,
        avoider: Controller,
        goal_xy_m: Sequence[float],
        goal_tolerance_m: float = 0.05,
        geometry: RobotGeometry = KHEPERA_IV,
        params: NavigatorParams | None = None,
        planner_params: PlannerParams | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        if not goal_tolerance_m > 0:
            raise ValueError(f"goal_tolerance_m: expected > 0, got {goal_tolerance_m!r}")
        # A known-map clearance left unset is the planner's (its default without a planner).
        clearance_m = (planner_params or PlannerParams()).clearance_m
        p = self.params = (params or NavigatorParams()).with_known_clearance(clearance_m)
        self.known_map = known_map
        self.tracker, self.avoider = tracker, avoider
        self.exit_rule = exit_rule_of(avoider)
        self.goal_xy_m = np.asarray(goal_xy_m, dtype=float)
        self.goal_tolerance_m = float(goal_tolerance_m)
        self.geometry = geometry
        radius = geometry.body_radius_m
        self.moving = MovingObstacles(p.yield_)
        self.perception = Perception(
            known_map, geometry.sensors, p.perception, self.moving, ObstacleTracker(p.tracks)
        )
        self.yielding = YieldDecision(p.yield_)
        self.reference = ReferenceFollower(
            trajectory, known_map, goal_xy_m, radius, p.rejoin, p.approach
        )
        self.trigger = AvoidanceTrigger(p.avoidance, radius)
        self.progress = ProgressChecker(p.progress.stall_radius_m, p.progress.stall_s)
        self.loops = LoopDetector(
            p.progress.loop_step_m, p.progress.loop_length_m, p.progress.loop_radius_m
        )
        rng = rng if rng is not None else np.random.default_rng(0)
        self.replanner = Replanner(known_map, goal_xy_m, planner_params, p.replan, rng)
        self.reset()

    def reset(self) -> None:
        """Back to the start of the reference, tracking, with nothing remembered."""
        for component in (self.reference, self.perception, self.moving, self.yielding):
            component.reset()
        self.replanner.reset()
        self.progress.reset()
        self.loops.stop()
        self.mode = Mode.TRACKING
        self._avoid_since_s = 0.0
        _reset(self.tracker)
        _reset(self.avoider)

    @property
    def trajectory(self) -> ReferenceTrajectory:
        """The reference followed now (see :attr:`ReferenceFollower.trajectory`)."""
        return self.reference.trajectory

    @property
    def planned_route(self) -> ReferenceTrajectory:
        """The route to the goal: the off-line plan or the latest replanned one."""
        return self.reference.planned_route

    # ------------------------------------------------------------------------------------------
    # Perceive, decide, act.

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
            The wheel speeds, the mode and what led to them, unfiltered by any shield.
        """
        pose = np.asarray(pose, dtype=float)
        percept = self.perception.perceive(pose, ranges_m, time_s)
        if self.replanner.enabled:
            self.replanner.observe(percept.seen)
        if len(self.moving.sweep):
            self.yielding.watch(percept.seen, time_s)
        events: dict[str, bool] = {}
        ref = self.reference
        sampled_from, sampled_at = ref.trajectory, ref.time_s
        current = ref.sample()
        family = self._decide(pose, percept, current, time_s, dt_s, events)
        if ref.trajectory is sampled_from and ref.time_s == sampled_at:
            reference = current
        else:  # resumed elsewhere, or a new reference
            reference = ref.sample()
        error = posture_error(pose, reference)
        self.mode, wheels, view = self._act(
            family, pose, percept, reference, current.s_m, error, dt_s
        )
        return NavigatorStep(
            wheels=WheelSpeeds(float(wheels[0]), float(wheels[1])),
            mode=self.mode,
            reference=reference,
            error=error,
            obstacle_xy_m=None if view is None else view.obstacle_xy_m,
            n_unexpected=len(percept.seen),
            percept=percept,
            view=view,
            events=StepEvents(**events),
        )

    def _decide(
        self,
        pose: np.ndarray,
        percept: Percept,
        current: TrajectorySample,
        time_s: float,
        dt_s: float,
        events: dict[str, bool],
    ) -> Mode:
        """The mode family after this period's transitions (the yield's and the reference's
        own states change with it)."""
        xy, memory, ref, yielding = pose[:2], percept.memory, self.reference, self.yielding
        family = self.mode.family
        s_now = current.s_m
        sweep = self.moving.sweep
        crossing = yielding.crossing(ref.path, ref.path_s, s_now, sweep) if len(sweep) else None
        yielding.update_cross(crossing, s_now)
        at_goal = np.hypot(*(xy - self.goal_xy_m)) < self.goal_tolerance_m
        if at_goal:
            yielding.release()
            family = Mode.ARRIVED
        elif yielding.holding:
            if yielding.update_hold(crossing, time_s, self.moving):
                family = Mode.TRACKING
        elif (
            family is Mode.TRACKING
            and crossing is not None
            and yielding.state is YieldState.NONE
            and yielding.approach(crossing, s_now, current.v_mps * dt_s, time_s)
        ):
            ref.wait_at(crossing.s_enter_m)  # hold where the path meets the sweep
            family = Mode.AVOIDING
        rim, bearing = self._polar = self.trigger.polar(pose, memory)
        if yielding.holding or family is Mode.ARRIVED:
            pass
        elif family is Mode.TRACKING and ref.aligning is Alignment.NONE:
            ahead = ref.path_between(s_now, s_now + self.params.avoidance.lookahead_m)
            if self.trigger.threat(memory, rim, bearing, ahead):
                yielding.release()
                family = Mode.AVOIDING
                self._avoid_since_s = time_s
                self.loops.start(xy)
                _reset(self.avoider)
            elif ref.rejoining:  # handed back beside the obstacle: connect once clear
                s_join = ref.rejoin_point(xy, s_now, memory)
                if s_join is not None:
                    ref.connect(xy, s_join)
                    events["rejoined"] = True
                    _reset(self.tracker)
        elif family is Mode.AVOIDING and self.trigger.may_exit(
            self._avoid_since_s, time_s, len(memory)
        ):
            exit_at = self.trigger.exit_point(self.exit_rule, xy, s_now, memory, rim, bearing, ref)
            if exit_at is not None:
                s_join, connect = exit_at
                if connect:
                    ref.connect(xy, s_join)
                    events["rejoined"] = True
                else:
                    ref.resume_at(xy, s_join, memory, float(pose[2]))
                family = Mode.TRACKING
                _reset(self.tracker)
        if family is not Mode.ARRIVED and self._stalled(family, pose, time_s):
            family = self._replan(xy, family, events)
        if family is Mode.TRACKING and ref.ran_out and not at_goal:
            if ref.take_pending():  # the lead-in of a new route is done
                _reset(self.tracker)
            elif ref.approach_goal(xy):
                events["goal_approach"] = True
                _reset(self.tracker)
        return family

    def _act(
        self,
        family: Mode,
        pose: np.ndarray,
        percept: Percept,
        reference: TrajectorySample,
        s_now: float,
        error: tuple[float, float, float],
        dt_s: float,
    ) -> tuple[Mode, WheelSpeeds, ObstacleView | None]:
        """The command of the mode this period ends in."""
        if family is Mode.ARRIVED:
            return Mode.ARRIVED, WheelSpeeds(0.0, 0.0), None
        if self.yielding.holding:
            # The reference waits where the path meets the sweep, at rest.
            return Mode.YIELDING, self.tracker(pose, _at_rest(reference), dt_s), None
        if family is Mode.AVOIDING:
            rim = self._polar[0]  # this period's, from _decide (same pose, same memory)
            obstacle = percept.memory[int(np.argmin(rim))]
            view = self.trigger.view(
                pose,
                self.geometry.sensors.angles_rad,
                percept.ranges_m,
                percept.unexpected,
                obstacle,
                self.reference,
                s_now,
            )
            return Mode.AVOIDING, self.avoider(pose, view, dt_s), view
        turn = self.reference.alignment_turn(error[2])
        if turn is not None:
            # Turning in place towards the connector, or along the path where tracking
            # resumes (the reference waits): it moves the round body into nothing, so no
            # threat check is needed meanwhile.
            wheels = wheel_speeds_from_unicycle(0.0, turn, self.geometry.wheel_base_m)
            return Mode.ALIGNING, wheels, None
        if self.yielding.crossing_now:
            # Across the sweep in a hurry, behind the obstacle that has just gone by.
            factor = self.yielding.speed_factor
            wheels = self.tracker(pose, _sped_up(reference, factor), dt_s)
            self.reference.advance(dt_s, factor)
            return Mode.CROSSING, wheels, None
        self.reference.aligning = Alignment.NONE
        wheels = self.tracker(pose, reference, dt_s)
        self.reference.advance(dt_s)
        return Mode.TRACKING, wheels, None

    # ------------------------------------------------------------------------------------------
    # The watchdog.

    def _stalled(self, family: Mode, pose: np.ndarray, time_s: float) -> bool:
        """Whether the robot has stayed put for ``stall_s`` (a hold for a moving obstacle does
        not count) or, in one avoidance, has come back onto its own trace (it goes round the
        obstacle: Bug1's test). The watch then starts again."""
        if not self.replanner.enabled:
            return False
        holding = self.yielding.holding
        looped = family is Mode.AVOIDING and not holding and self.loops.check(pose[:2])
        if looped or holding:
            self.progress.reset()
            self.progress.check(pose, time_s)
            return looped
        return not self.progress.check(pose, time_s)

    def _replan(self, xy: np.ndarray, family: Mode, events: dict[str, bool]) -> Mode:
        """A new route from the robot to the goal (see :class:`Replanner`); the robot turns in
        place to face it (or its lead-in) and tracks it from rest. Returns the mode family."""
        found = self.replanner.replan(xy, self.moving.sweep)
        if found is None:
            events["replan_failed"] = True
            return family
        self.reference.adopt_route(xy, found.start_xy_m, found.plan.control_points)
        _reset(self.tracker)
        events["replanned"] = True
        self.yielding.release()
        _reset(self.avoider)
        return Mode.TRACKING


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


def _reset(controller: object) -> None:
    reset = getattr(controller, "reset", None)
    if reset is not None:
        reset()
