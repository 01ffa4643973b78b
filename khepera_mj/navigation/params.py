"""The on-line phase's settings, grouped by the component that reads them.

:class:`NavigatorParams` nests one frozen dataclass per component (``perception``,
``avoidance``, ``rejoin``, ``approach``, ``yield_``, ``tracks``, ``progress``, ``replan``,
``shield``);
each field is read by exactly one of them. Distances are in m, angles in rad, times in s, as
the names say. Every group validates itself in ``__post_init__`` through :func:`check_fields`
(a ``ValueError`` naming ``Group.field`` and what was expected).
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

from khepera_mj.safety import ShieldParams


def check_fields(
    params: object,
    *,
    positive: tuple[str, ...] = (),
    optional: tuple[str, ...] = (),
    open_angles: tuple[str, ...] = (),
    half_turns: tuple[str, ...] = (),
    at_least: dict[str, float] | None = None,
) -> None:
    """Checks a parameter group's fields by their annotated type.

    ``bool`` fields must be bools; ``int`` fields ints >= 0; ``float`` fields finite numbers
    >= 0, and so are the ``optional`` (``float | None``) fields unless they are ``None``.
    Then: ``positive`` fields > 0, ``open_angles`` in (0, pi), ``half_turns`` <= pi, and each
    ``at_least`` field >= its bound.

    Raises:
        ValueError: ``"<Group>.<field>: expected ..., got ..."``.
    """
    owner = type(params).__name__
    for field in dataclasses.fields(params):
        value = getattr(params, field.name)
        where = f"{owner}.{field.name}"
        kind = field.type if isinstance(field.type, str) else field.type.__name__
        if field.name in optional:
            if value is None:
                continue
            kind = "float"
        if kind == "bool":
            if not isinstance(value, bool):
                raise ValueError(f"{where}: expected a bool, got {value!r}")
        elif kind == "int":
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"{where}: expected an integer >= 0, got {value!r}")
        elif kind == "float":
            ok = not isinstance(value, bool) and isinstance(value, float | int)
            if not (ok and math.isfinite(value) and value >= 0):
                raise ValueError(f"{where}: expected a finite number >= 0, got {value!r}")
    for name in positive:
        if not getattr(params, name) > 0:
            raise ValueError(f"{owner}.{name}: expected > 0, got {getattr(params, name)!r}")
    for name in open_angles:
        if not 0.0 < getattr(params, name) < math.pi:
            raise ValueError(f"{owner}.{name}: expected in (0, pi), got {getattr(params, name)!r}")
    for name in half_turns:
        if getattr(params, name) > math.pi:
            raise ValueError(f"{owner}.{name}: expected <= pi, got {getattr(params, name)!r}")
    for name, bound in (at_least or {}).items():
        if not getattr(params, name) >= bound:
            raise ValueError(
                f"{owner}.{name}: expected a number >= {bound}, got {getattr(params, name)!r}"
            )


@dataclasses.dataclass(frozen=True)
class PerceptionParams:
    """Read by :class:`~khepera_mj.navigation.perception.Perception`.

    Attributes:
        known_tolerance_m: A reading at least the map's expected range along the sensor minus
            this is explained by the known map (a wall the robot planned around); a remembered
            point this close to a known surface never counts as swept.
        memory_s: How long an unexpected point is remembered after it was last seen (the IR
            ring has 45 deg gaps between its rays, so an obstacle beside the robot can hide).
        proof_ray_rad: A remembered point a ray now sees through is *proved gone* when the
            ray passes within ``proof_ray_m`` of it and within this angle of the direction of
            the ray that hit it...
        proof_ray_m: ...or when the ray has remembered points within ``proof_surface_m`` of it,
            short of its end, more than this far on either side (it crosses their surface: a
            ray grazing a static face or corner has them all on one side).
        proof_surface_m: See ``proof_ray_m``.
        proof_periods: ...and only when so for this many control periods in a row (a lost or
            noisy reading may reach too far once).
    """

    known_tolerance_m: float = 0.03
    memory_s: float = 2.0
    proof_ray_rad: float = math.radians(5.0)
    proof_ray_m: float = 0.005
    proof_surface_m: float = 0.05
    proof_periods: int = 2

    def __post_init__(self) -> None:
        check_fields(self)


@dataclasses.dataclass(frozen=True)
class AvoidanceParams:
    """When an avoidance starts and when it may end; read by
    :class:`~khepera_mj.navigation.avoidance.AvoidanceTrigger`.

    Attributes:
        path_margin_m: An unexpected point closer than the body radius plus this to the
            reference path blocks it.
        lookahead_m: How far along the reference, from the reference point, the blocking check
            looks.
        enter_range_m: A blocking point starts an avoidance once it is this close to the rim.
        close_range_m: Any unexpected point this close to the rim inside the front cone starts
            an avoidance, on the path or not.
        front_half_angle_rad: Half-width of that front cone.
        exit_range_m: The avoidance goes on while a remembered point is this close to the rim
            inside the exit cone...
        exit_half_angle_rad: ...of this half-width (a point behind the robot is no threat).
        min_avoid_s: Shortest avoidance: hysteresis against chattering between modes.
        pass_side_ahead_m: The avoider is told to pass on the side of the reference this far
            beyond the waiting point.
    """

    path_margin_m: float = 0.05
    lookahead_m: float = 0.35
    enter_range_m: float = 0.20
    close_range_m: float = 0.05
    front_half_angle_rad: float = math.radians(60.0)
    exit_range_m: float = 0.15
    exit_half_angle_rad: float = math.radians(80.0)
    min_avoid_s: float = 0.3
    pass_side_ahead_m: float = 0.5

    def __post_init__(self) -> None:
        check_fields(self, half_turns=("front_half_angle_rad", "exit_half_angle_rad"))


@dataclasses.dataclass(frozen=True)
class RejoinParams:
    """How tracking resumes after an avoidance; read by
    :class:`~khepera_mj.navigation.reference.ReferenceFollower`.

    Attributes:
        window_m: The reference from the rejoin point on must be clear for this long.
        search_m: How far beyond the waiting point the rejoin point may be.
        distance_m: With ``path-regained``, how close to the reference the robot must be.
        progress_m: With ``path-regained``, how far beyond the waiting point it must be.
        lead_m: The connector's join point is at least this far from the robot (unless the
            path ends nearer), so the connector is a gentle approach, not a sharp turn.
        body_margin_m: The connector keeps the body this far from every remembered unexpected
            point (or, from a point the robot is already nearer, no nearer).
        known_clearance_m: The connector keeps the robot's centre its body radius plus this
            from the known map, or, where the robot is already nearer, no nearer than it is;
            ``None`` (the default) is the planner's clearance: outside the inflated region.
        path_margin_m: A remembered point closer than the body radius plus this to the path
            beyond the join point, or in the front cone along the connector, rules the join
            point out (keep it equal to ``AvoidanceParams.path_margin_m``...
        front_half_angle_rad: ...and this to ``AvoidanceParams.front_half_angle_rad``, so that
            a connector never starts a new avoidance at once).
        align_rad: Before it drives along a connector (or a replanned route) the robot turns
            in place until its heading is within this of the connector's direction...
        turn_radps: ...at most this fast (rad/s); the same for ``resume_align_rad``.
        resume_align_near_m: With ``clear-ahead``, when the robot's centre is within this of
            the known obstacles' inflated region (body radius plus ``known_clearance_m``) as
            tracking resumes at the nearest path point, it first turns in place (the reference
            waiting)...
        resume_align_rad: ...until its heading is within this of the reference's: the
            tracker's transient from a large heading error cuts corners (measured: into a
            known obstacle's inflated region by up to 4 cm on paper-s3)...
        resume_align_toward_rad: ...or within this where the robot's heading closes on the
            known map faster than the reference's (measured: 24 deg towards the upper wall's
            end, 4 mm outside the tolerance band, took the fuzzy tracker 6 mm into it on
            paper-s3 with smoothed corners).
        join_step_m: Spacing of the candidate join points along the path.
        connector_step_m: Spacing of the connector's control points (< 2 mm off the path).
    """

    window_m: float = 0.25
    search_m: float = 1.0
    distance_m: float = 0.06
    progress_m: float = 0.1
    lead_m: float = 0.1
    body_margin_m: float = 0.02
    known_clearance_m: float | None = None
    path_margin_m: float = 0.05
    front_half_angle_rad: float = math.radians(60.0)
    align_rad: float = math.radians(20.0)
    turn_radps: float = 1.5
    resume_align_near_m: float = 0.03
    resume_align_rad: float = math.radians(35.0)
    resume_align_toward_rad: float = math.radians(5.0)
    join_step_m: float = 0.02
    connector_step_m: float = 0.025

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("turn_radps", "join_step_m", "connector_step_m"),
            optional=("known_clearance_m",),
            open_angles=("align_rad", "resume_align_rad", "resume_align_toward_rad"),
            half_turns=("front_half_angle_rad",),
        )


@dataclasses.dataclass(frozen=True)
class GoalApproachParams:
    """What happens when the reference runs out short of the goal; read by
    :class:`~khepera_mj.navigation.reference.ReferenceFollower`.

    Attributes:
        known_clearance_m: A straight reference to the goal takes over when it keeps the
            robot's centre its body radius plus this from the known map (or no nearer than it
            is; ``None``, the default, is the planner's clearance); otherwise the planned
            reference resumes at its point nearest the robot...
        fallback_m: ...or, when that point is the path's end, this far before the end.
    """

    known_clearance_m: float | None = None
    fallback_m: float = 1.0

    def __post_init__(self) -> None:
        check_fields(self, optional=("known_clearance_m",))


@dataclasses.dataclass(frozen=True)
class YieldParams:
    """Moving obstacles and the yield to them; read by the classes of
    :mod:`khepera_mj.navigation.moving`.

    Attributes:
        enabled: Yield to an obstacle seen moving instead of avoiding it reactively.
        motion_range_m: Motion is looked for among the unexpected hits this close to the robot
            (see :class:`~khepera_mj.navigation.moving.MotionEstimate`)...
        motion_cluster_m: ...in the cluster of hits this close to the nearest one...
        motion_window_s: ...tracked over this long...
        motion_min_span_s: ...once tracked for at least this long...
        motion_jump_m: ...restarting when its centre jumps this far...
        motion_min_mps: ...and only a velocity above this counts as motion.
        sweep_memory_s: How long a point that something moved through is kept in the sweep.
        sweep_link_m: Swept points this close together belong to one obstacle's trace...
        sweep_min_points: ...which counts once it has this many points...
        sweep_min_span_m: ...spread over at least this length (longer than a static obstacle,
            whose silhouette a grazing ray may seem to see through).
        sweep_member_m: An unexpected point this close to the sweep belongs to the moving
            obstacle: the yield deals with it, the avoider and the replanner do not.
        distance_m: The robot's centre waits at least this far from the sweep's points.
        lookahead_m: How far along the reference, from the reference point, the sweep is
            looked for...
        search_m: ...and how far the crossing's exit from it may be.
        watch_m: Readings this close to where the path crosses the sweep tell whether the
            obstacle has gone by.
        pass_m: It has gone by once seen at least this far to the side of the path, moving
            away from it...
        pass_s: ...within this long before now.
        speed_factor: The reference runs this many times faster across the sweep.
        patience_s: A hold ends, and the sweep is dropped, once nothing has been seen moving
            for this long (a shuttle passes again within one round trip; a "sweep" that stays
            still was an artefact, e.g. of odometry drift, and is avoided instead).
    """

    enabled: bool = True
    motion_range_m: float = 0.8
    motion_cluster_m: float = 0.12
    motion_window_s: float = 0.4
    motion_min_span_s: float = 0.15
    motion_jump_m: float = 0.2
    motion_min_mps: float = 0.2
    sweep_memory_s: float = 20.0
    sweep_link_m: float = 0.3
    sweep_min_points: int = 5
    sweep_min_span_m: float = 0.22
    sweep_member_m: float = 0.1
    distance_m: float = 0.2
    lookahead_m: float = 0.5
    search_m: float = 1.0
    watch_m: float = 0.45
    pass_m: float = 0.08
    pass_s: float = 0.5
    speed_factor: float = 2.0
    patience_s: float = 8.0

    def __post_init__(self) -> None:
        check_fields(self, positive=("motion_window_s",), at_least={"speed_factor": 1.0})


@dataclasses.dataclass(frozen=True)
class TrackParams:
    """Obstacle tracks; read by :class:`~khepera_mj.navigation.tracks.ObstacleTracker`.

    Attributes:
        cluster_m: Unexpected points of one period this close together (chained) are one
            obstacle.
        gate_m: A cluster is associated with a track whose predicted centre is at most this
            far, plus the track's extent, from the cluster's centre.
        measurement_m: Standard deviation of a cluster's centre (m): the rays hit different
            parts of a surface from one period to the next.
        initial_speed_mps: Standard deviation of a new track's velocity (m/s).
        accel_mps2: Standard deviation of the acceleration the constant-velocity model
            leaves out (m/s^2): how quickly a track's velocity may change (a shuttle turning
            back, a mover that stops).
        extent_gain: How much of a new extent measurement a track takes each period (the
            extent is never smaller than this period's).
        confirm_hits: A track is confirmed once seen in this many periods.
        coast_s: A confirmed track unseen for this long dies (it coasts until then).
        tentative_coast_s: A tentative track unseen for this long dies.
        moving_mps: A track moves when its speed is above this...
        moving_sigmas: ...and above this many standard deviations of its speed estimate...
        evidence_s: ...and some of its points lay, within this long, where a ray had seen
            through within ``ray_window_s`` before (space seen free that it came into).
        ray_window_s: How long the rays are kept for that test (s).
    """

    cluster_m: float = 0.12
    gate_m: float = 0.15
    measurement_m: float = 0.03
    initial_speed_mps: float = 0.5
    accel_mps2: float = 0.5
    extent_gain: float = 0.1
    confirm_hits: int = 3
    coast_s: float = 1.0
    tentative_coast_s: float = 0.1
    moving_mps: float = 0.04
    moving_sigmas: float = 1.0
    evidence_s: float = 1.0
    ray_window_s: float = 0.6

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=(
                "cluster_m",
                "measurement_m",
                "initial_speed_mps",
                "accel_mps2",
                "ray_window_s",
            ),
            at_least={"confirm_hits": 1},
        )
        if self.extent_gain > 1.0:
            raise ValueError(f"TrackParams.extent_gain: expected <= 1, got {self.extent_gain!r}")


@dataclasses.dataclass(frozen=True)
class ProgressParams:
    """Stall and loop detection; read by :mod:`khepera_mj.navigation.progress`.

    Attributes:
        stall_radius_m: The robot has stalled when it stays within this of one spot...
        stall_s: ...for this long (not while yielding).
        loop_step_m: Spacing of the avoidance trace the loop test looks back on.
        loop_length_m: A return to the trace counts as a loop only after this much driving...
        loop_radius_m: ...and when it comes back within this of it.
    """

    stall_radius_m: float = 0.1
    stall_s: float = 6.0
    loop_step_m: float = 0.05
    loop_length_m: float = 1.0
    loop_radius_m: float = 0.1

    def __post_init__(self) -> None:
        check_fields(self, positive=("loop_step_m",))


@dataclasses.dataclass(frozen=True)
class ReplanParams:
    """Replanning after a stall or a loop; read by
    :class:`~khepera_mj.navigation.replanner.Replanner`.

    Attributes:
        enabled: Plan a new route from where the robot is to the goal, around the known map
            and the unexpected points seen near it, when it stalls or loops (needs the
            navigator's ``planner_params``).
        seen_cell_m: Every unexpected point seen in the episode is kept on this grid...
        cell_m: ...and those within ``reach_m`` of the robot join the replanning map as circles
            on this grid (radius: half its diagonal)...
        reach_m: See ``cell_m``.
        max_cells: ...at most this many, nearest first (the planner's exact-optimum step grows
            fast with the obstacle count).
        free_start_reach_m: How far from a stalled robot the replanned route may start...
        free_start_slack_m: ...along a straight segment coming no nearer to anything than the
            robot is, less this (the seen points' circles are jagged by about that much).
        exact_optimum: Run the planner's exact-optimum step on a replan (its visibility-graph
            shortcut); ``False`` skips it and keeps the roadmap route pulled taut, cheaper on a
            map cluttered with seen cells.
        min_clearance_m: When no route keeps the planner's ``clearance_m`` (an unexpected
            obstacle has narrowed the only passage below twice the inflated radius), the replan
            is tried again with lower clearances, evenly spaced at most ``clearance_step_m``
            apart (at most four lower tries), down to this (m); the avoider and the shield keep
            the body off the walls in such a passage. The planner's clearance or above: no
            second try.
        clearance_step_m: See ``min_clearance_m`` (m).
    """

    enabled: bool = True
    seen_cell_m: float = 0.02
    cell_m: float = 0.04
    reach_m: float = 1.0
    max_cells: int = 120
    free_start_reach_m: float = 0.3
    free_start_slack_m: float = 0.01
    exact_optimum: bool = True
    min_clearance_m: float = 0.02
    clearance_step_m: float = 0.01

    def __post_init__(self) -> None:
        check_fields(
            self, positive=("seen_cell_m", "cell_m", "free_start_reach_m", "clearance_step_m")
        )


@dataclasses.dataclass(frozen=True)
class NavigatorParams:
    """Every setting of the on-line phase, one group per component.

    Attributes:
        perception: Sensor readings to points, the obstacle memory.
        avoidance: When an avoidance starts and ends.
        rejoin: How tracking resumes after it.
        approach: The approach to the goal when the reference runs out.
        yield_: Moving obstacles and the yield to them (``yield`` in scenario files).
        tracks: Obstacle tracks (clustering, association, the constant-velocity filter).
        progress: Stall and loop detection.
        replan: Replanning after a stall.
        shield: The safety shield applied to the navigator's command (``enabled=False``
            sends the controllers' commands as they are).
    """

    perception: PerceptionParams = PerceptionParams()
    avoidance: AvoidanceParams = AvoidanceParams()
    rejoin: RejoinParams = RejoinParams()
    approach: GoalApproachParams = GoalApproachParams()
    yield_: YieldParams = YieldParams()
    tracks: TrackParams = TrackParams()
    progress: ProgressParams = ProgressParams()
    replan: ReplanParams = ReplanParams()
    shield: ShieldParams = ShieldParams()  # noqa: RUF009 (frozen: sharing it is safe)

    def with_known_clearance(self, clearance_m: float) -> NavigatorParams:
        """These parameters with every ``known_clearance_m`` left at ``None`` set to
        ``clearance_m`` (the planner's clearance, m)."""
        rejoin, approach = self.rejoin, self.approach
        if rejoin.known_clearance_m is None:
            rejoin = dataclasses.replace(rejoin, known_clearance_m=clearance_m)
        if approach.known_clearance_m is None:
            approach = dataclasses.replace(approach, known_clearance_m=clearance_m)
        return dataclasses.replace(self, rejoin=rejoin, approach=approach)

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            expected = type(field.default)
            if not isinstance(value, expected):
                raise ValueError(
                    f"NavigatorParams.{field.name}: expected a {expected.__name__}, "
                    f"got {type(value).__name__}"
                )

    #: Group names as written in scenario files (``[navigator.yield]``), by field name.
    FILE_NAMES: ClassVar[dict[str, str]] = {"yield_": "yield"}
