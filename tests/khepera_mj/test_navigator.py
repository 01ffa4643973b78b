"""The decision module and the safety shield on their own (pure numpy, no physics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.kinematics import unicycle_from_wheel_speeds, wheel_speeds_from_unicycle
from controllers.types import WheelSpeeds
from khepera_mj.navigator import (
    FREE_START_REACH_M,
    REPLAN_CELL_M,
    DecisionParams,
    MotionEstimate,
    Navigator,
    SensorLayout,
    Sweep,
    has_gone_by,
)
from khepera_mj.safety import ShieldParams, predicted_positions, shield
from planners.roadmap import PlannerParams
from planners.trajectory import ReferenceTrajectory
from planners.world import Box, WorldMap, distance_to_polyline

WORLD = WorldMap(3.0, 2.0, (Box(1.4, 0.0, 1.6, 0.6),))


def straight_navigator(planner_params=None, rng=None, **params) -> Navigator:
    line = np.linspace((0.3, 1.0), (2.7, 1.0), 6)
    trajectory = ReferenceTrajectory.from_control_points(line, speed_mps=0.15)

    def tracker(pose, reference, dt):
        return WheelSpeeds(0.15, 0.15)

    def avoider(pose, view, dt):
        return WheelSpeeds(0.05, 0.1)

    return Navigator(
        trajectory,
        WORLD,
        tracker,
        avoider,
        goal_xy_m=(2.7, 1.0),
        params=DecisionParams(**params),
        planner_params=planner_params,
        rng=rng,
    )


def no_echo() -> np.ndarray:
    return np.full(13, np.inf)


def test_readings_the_map_explains_are_known_and_shorter_ones_unexpected():
    nav = straight_navigator()
    pose = np.array([1.5, 0.8, -math.pi / 2])  # facing the box top (y = 0.6), 0.13 m from rim
    ranges = no_echo()
    ranges[0] = 0.13  # ir_0 sees the known box where the map says it is
    assert not nav.unexpected_mask(pose, ranges)[0]
    ranges[0] = 0.06  # something stands in front of the box
    assert nav.unexpected_mask(pose, ranges)[0]
    point = nav.unexpected_points(pose, ranges)
    np.testing.assert_allclose(point, [[1.5, 0.8 - 0.07 - 0.06]], atol=1e-12)


def test_ultrasonic_too_near_reading_places_no_point():
    nav = straight_navigator()
    ranges = no_echo()
    ranges[8 + 2] = 0.0  # us_2 (ahead): "object nearer than 0.25 m"
    assert len(nav.hit_points(np.array([0.5, 1.0, 0.0]), ranges)) == 0


def test_an_obstacle_on_the_path_ahead_starts_an_avoidance_and_the_reference_waits():
    nav = straight_navigator()
    nav.reference_time_s = nav.trajectory.time_at_arclength(0.5)  # the reference at the robot
    pose = np.array([0.8, 1.0, 0.0])
    ranges = no_echo()
    ranges[0] = 0.12  # ahead, on the path
    first = nav.step(pose, ranges, 0.0, 0.02)
    assert first.mode.name == "AVOIDING"
    waited = nav.reference_time_s
    nav.step(pose, ranges, 0.02, 0.02)
    assert nav.reference_time_s == waited


def test_an_obstacle_beside_the_path_does_not():
    nav = straight_navigator()
    nav.reference_time_s = nav.trajectory.time_at_arclength(0.5)
    ranges = no_echo()
    ranges[2] = 0.2  # on the left, 0.27 m from the path's centre line
    step = nav.step(np.array([0.8, 1.0, 0.0]), ranges, 0.0, 0.02)
    assert step.mode.name == "TRACKING"


def test_shield_stops_before_contact_and_never_blocks_turning_in_place():
    params = ShieldParams()
    pose = np.array([0.0, 0.0, 0.0])
    wall = np.array([[0.07 + 0.02, y] for y in np.linspace(-0.1, 0.1, 21)])  # 2 cm ahead
    ahead = wheel_speeds_from_unicycle(0.15, 0.0)
    out, kept = shield(pose, ahead, wall, None, params)
    assert kept < 1.0
    v, _ = unicycle_from_wheel_speeds(out)
    times = np.linspace(0.0, params.horizon_s, 50)
    path = predicted_positions(pose, v, 0.0, times)
    gap = np.hypot(*(path[:, None, :] - wall[None]).transpose(2, 0, 1)).min() - 0.07
    assert gap >= params.stop_distance_m - 1e-9
    spin = wheel_speeds_from_unicycle(0.0, 1.5)
    assert shield(pose, spin, wall, None, params) == (spin, 1.0)
    away = wheel_speeds_from_unicycle(-0.1, 0.0)
    assert shield(pose, away, wall, None, params)[1] == 1.0


def test_shield_leaves_free_motion_alone():
    out, kept = shield(np.zeros(3), WheelSpeeds(0.2, 0.25), np.zeros((0, 2)), WORLD, ShieldParams())
    assert kept == 1.0 and out == WheelSpeeds(0.2, 0.25)


def test_shield_gets_out_of_the_way_of_an_obstacle_moving_at_the_robot():
    pose = np.array([1.0, 1.0, 0.0])
    blob = np.array([[1.0, 1.35]])  # 0.35 m to the left, coming at 0.3 m/s
    out, _ = shield(
        pose, WheelSpeeds(0.0, 0.0), np.zeros((0, 2)), None, ShieldParams(), blob,
        np.array([0.0, -0.3]),
    )  # fmt: skip
    v, _ = unicycle_from_wheel_speeds(out)
    assert abs(v) > 0.1  # it does not wait to be hit


@pytest.mark.parametrize("velocity", [(0.3, 0.0), (0.0, -0.25)])
def test_motion_estimate_finds_a_moving_cluster_and_its_velocity(velocity):
    estimate = MotionEstimate()
    velocity = np.array(velocity)
    result = (None, None)
    for k in range(20):
        t = 0.02 * k
        points = np.array([[1.3, 1.0], [1.32, 1.03]]) + velocity * t
        result = estimate.update(t, points, np.array([1.0, 1.0]))
    cluster, estimated = result
    assert cluster is not None
    np.testing.assert_allclose(estimated, velocity, atol=1e-9)


def test_motion_estimate_ignores_a_static_obstacle():
    estimate = MotionEstimate()
    for k in range(20):
        points = np.array([[1.3, 1.0], [1.32, 1.03]])
        assert estimate.update(0.02 * k, points, np.array([1.0, 1.0])) == (None, None)


def test_bad_parameters_are_value_errors_naming_the_field():
    with pytest.raises(ValueError, match="lookahead_m"):
        DecisionParams(lookahead_m=-1.0)
    with pytest.raises(ValueError, match="exit_rule"):
        DecisionParams(exit_rule="teleport")
    with pytest.raises(ValueError, match="rim_radius_m"):
        SensorLayout(rim_radius_m=0.0)
    with pytest.raises(ValueError, match="horizon_s"):
        ShieldParams(horizon_s=0.0)


def test_the_wall_follower_rejoins_through_a_clear_connector_turning_in_place_first():
    nav = straight_navigator(exit_rule="path-regained")
    nav.reference_time_s = nav.trajectory.time_at_arclength(0.5)
    ranges = no_echo()
    ranges[0] = 0.12  # an unexpected point on the path at x = 0.99
    assert nav.step(np.array([0.8, 1.0, 0.0]), ranges, 0.0, 0.02).mode.name == "AVOIDING"
    obstacle = nav.unexpected_points(np.array([0.8, 1.0, 0.0]), ranges)
    # Round it: back on the path 0.2 m beyond, but facing away from it (up).
    out = nav.step(np.array([1.2, 1.02, math.pi / 2]), no_echo(), 1.0, 0.02)
    assert out.mode.name == "TRACKING" and nav.rejoins == 1
    v, w = unicycle_from_wheel_speeds(out.wheels, 0.1054)
    assert v == pytest.approx(0.0, abs=1e-12) and w < 0  # turns clockwise to face +x first
    path = nav.trajectory.polyline(0.01)
    np.testing.assert_allclose(path[0], [1.2, 1.02], atol=1e-9)  # starts at the robot...
    np.testing.assert_allclose(path[-1], [2.7, 1.0], atol=1e-9)  # ...ends at the goal
    assert distance_to_polyline(obstacle, path).min() > 0.07 + 0.02  # body margin kept


@pytest.mark.parametrize(
    ("pose", "turns_in_place"),
    [
        ((1.5, 0.72, math.pi / 2), True),  # 0.12 m from the known box: inside 0.07+0.05+0.03
        ((1.1, 1.25, math.pi / 2), False),  # far from every known obstacle
    ],
)
def test_clear_ahead_resumes_with_a_turn_in_place_only_next_to_a_known_obstacle(
    pose, turns_in_place
):
    nav = straight_navigator()  # exit_rule="clear-ahead"
    nav.reference_time_s = nav.trajectory.time_at_arclength(0.5)
    ranges = no_echo()
    ranges[0] = 0.12  # an unexpected point on the path at x = 0.99
    assert nav.step(np.array([0.8, 1.0, 0.0]), ranges, 0.0, 0.02).mode.name == "AVOIDING"
    # Deflected, facing up (90 deg off the path's heading), the remembered point behind.
    out = nav.step(np.array(pose), no_echo(), 1.0, 0.02)
    assert out.mode.name == "TRACKING" and nav.rejoins == 0  # the nearest point, no connector
    v, w = unicycle_from_wheel_speeds(out.wheels, 0.1054)
    if turns_in_place:
        assert v == pytest.approx(0.0, abs=1e-12) and w < 0  # clockwise, to face +x
        waited = nav.reference_time_s
        nav.step(np.array(pose), no_echo(), 1.02, 0.02)
        assert nav.reference_time_s == waited  # the reference waits while it turns
    else:
        assert v > 0 and w == pytest.approx(0.0, abs=1e-9)  # the tracker's command


def test_resume_align_setting_is_validated():
    with pytest.raises(ValueError, match="resume_align_rad"):
        DecisionParams(resume_align_rad=0.0)
    with pytest.raises(ValueError, match="resume_align_near_m"):
        DecisionParams(resume_align_near_m=-0.01)


def test_an_obstacle_has_gone_by_only_once_it_moves_away_to_the_side():
    t = np.array([0.0, 0.1, 0.2])
    # In front (offset 0), then 15 cm to the left: gone by.
    assert has_gone_by(t, np.array([0.0, 0.01, 0.15]), 0.25, pass_m=0.08, pass_s=0.5)
    # Coming in from the right towards the path: not yet.
    assert not has_gone_by(t, np.array([-0.2, -0.15, -0.01]), 0.25, pass_m=0.08, pass_s=0.5)
    # Moving in from the far left towards the path, still beside it: not gone by either.
    assert not has_gone_by(t, np.array([0.3, 0.2, 0.12]), 0.25, pass_m=0.08, pass_s=0.5)
    # The sightings are too old.
    assert not has_gone_by(t, np.array([0.0, 0.01, 0.15]), 2.0, pass_m=0.08, pass_s=0.5)


def test_a_sweep_counts_only_long_traces_and_forgets_them():
    sweep = Sweep(memory_s=5.0, link_m=0.3, min_points=5, min_span_m=0.22)
    short = np.column_stack((np.linspace(0.0, 0.1, 6), np.zeros(6)))
    sweep.add(short, time_s=0.0)
    assert len(sweep) == 0  # a static obstacle's width, not a trace
    sweep.add(np.column_stack((np.linspace(0.15, 0.4, 6), np.zeros(6))), time_s=1.0)
    assert len(sweep) == 12
    assert sweep.distance(np.array([[0.2, 0.1]]))[0] == pytest.approx(0.1, abs=0.011)
    sweep.forget(5.5)  # the first points are 5.5 s old: what is left spans only 0.25 m
    assert len(sweep) == 6
    sweep.forget(7.0)
    assert len(sweep) == 0 and np.isinf(sweep.distance(np.zeros((1, 2))))[0]


def test_a_hold_on_a_sweep_where_nothing_moves_any_more_ends_after_the_patience():
    # A trace across the path at x = 1.3, as a shuttle would leave it: the robot tracks up to
    # yield_distance_m (0.2 m) short of it and holds there.
    nav = straight_navigator()
    trace = np.column_stack((np.full(8, 1.3), np.linspace(0.7, 1.3, 8)))
    nav._sweep.add(trace, time_s=0.0)
    nav._last_motion_s = 0.0
    nav.reference_time_s = nav.trajectory.time_at_arclength(0.79)
    pose = np.array([1.09, 1.0, 0.0])
    t = 0.0
    while nav._yield != "hold" and t < 1.0:
        t += 0.02
        nav.step(pose, no_echo(), t, 0.02)
    assert nav._yield == "hold" and nav.mode.name == "AVOIDING"
    held_at = nav.trajectory.sample(nav.reference_time_s).s_m
    assert held_at == pytest.approx(0.81, abs=0.011)
    patience = nav.params.yield_patience_s
    assert nav.step(pose, no_echo(), patience - 0.1, 0.02).mode.name == "AVOIDING"
    out = nav.step(pose, no_echo(), patience + 0.1, 0.02)
    assert out.mode.name == "TRACKING" and nav._yield is None and len(nav._sweep) == 0


def proved_gone(pose: np.ndarray, periods: int) -> dict[tuple[float, float], bool]:
    """Which points of a remembered face (x = 2 m, hit by rays heading +x) the rays from pose,
    seeing nothing for some periods in a row, prove gone (see DecisionParams.sweep_ray_m)."""
    nav = straight_navigator()
    face = np.column_stack((np.full(21, 2.0), np.linspace(0.5, 0.7, 21)))  # 1 cm apart
    nav._remember(face, 0.0, np.array([1.5, 0.6]))
    proved = {}

    def record(carved, gone):
        proved.update(
            {(round(x, 3), round(y, 3)): g for (x, y), g in zip(carved, gone, strict=True)}
        )
        return np.zeros(len(carved), dtype=bool)

    for _ in range(periods):
        nav._carve(pose, no_echo(), forget=record)
    return proved


def test_only_a_ray_through_remembered_points_proves_them_gone_not_one_grazing_their_face():
    # Driving up beside the face (1 cm from it): the forward rays pass its points, all on one
    # side of them, and prove nothing.
    beside = proved_gone(np.array([2.01, 0.3, math.pi / 2]), periods=3)
    assert beside and not any(beside.values())
    # The ray that hit (2.0, 0.6) now reaches past it: gone, once seen so twice in a row.
    assert not proved_gone(np.array([1.5, 0.6, 0.0]), periods=1)[(2.0, 0.6)]
    assert proved_gone(np.array([1.5, 0.6, 0.0]), periods=2)[(2.0, 0.6)]
    # A ray from elsewhere crossing the face at (2.0, 0.6), points on either side: gone.
    crossing = np.array([1.6, 0.3, math.atan2(0.3, 0.4)])
    assert proved_gone(crossing, periods=2)[(2.0, 0.6)]


def test_yield_settings_are_validated():
    with pytest.raises(ValueError, match="yield_speed_factor"):
        DecisionParams(yield_speed_factor=0.5)
    with pytest.raises(ValueError, match="yield_to_moving"):
        DecisionParams(yield_to_moving=1)
    with pytest.raises(ValueError, match="yield_distance_m"):
        DecisionParams(yield_distance_m=-0.1)


def test_when_the_reference_runs_out_the_robot_heads_for_the_goal_only_in_the_clear():
    # The straight line from (1.2, 0.3) to the goal (2.7, 1.0) crosses the known box
    # (1.4-1.6, 0-0.6): the planned reference resumes at its point nearest the robot instead.
    nav = straight_navigator()
    planned = nav.trajectory
    nav.reference_time_s = planned.duration_s + 1.0
    nav.step(np.array([1.2, 0.3, 0.0]), no_echo(), 0.0, 0.02)
    assert nav.goal_approaches == 1 and nav.trajectory is planned
    resumed = planned.sample(nav.reference_time_s)
    assert resumed.x_m == pytest.approx(1.2, abs=0.02) and resumed.y_m == pytest.approx(1.0)
    # From (2.3, 0.9) the line to the goal is clear: a straight reference takes over.
    nav.reference_time_s = planned.duration_s + 1.0
    nav.step(np.array([2.3, 0.9, 0.0]), no_echo(), 0.02, 0.02)
    assert nav.goal_approaches == 2 and nav.trajectory is not planned
    assert nav.trajectory.length_m == pytest.approx(np.hypot(0.4, 0.1), rel=1e-3)


def stalled_navigator(rng=None, **params) -> Navigator:
    """The straight navigator with a planner to replan with (the robot is held in place)."""
    return straight_navigator(planner_params=PlannerParams(node_count=9), rng=rng, **params)


def stand(nav: Navigator, pose, ranges, seconds: float, t0: float = 0.0) -> float:
    """Steps the navigator with the robot held at ``pose``; returns the time reached."""
    t = t0
    for _ in range(round(seconds / 0.02)):
        nav.step(np.asarray(pose, dtype=float), ranges, t, 0.02)
        t += 0.02
    return t


def test_a_stall_replans_from_the_robot_around_what_it_remembers():
    nav = stalled_navigator()
    planned = nav.trajectory
    ranges = no_echo()
    ranges[0] = 0.05  # an unexpected point on the path at x = 0.97, 0.12 m from the centre
    pose = (0.85, 1.0, 0.0)
    point = nav.unexpected_points(np.array(pose), ranges)
    t = stand(nav, pose, ranges, DecisionParams().stall_s - 0.1)
    assert nav.replans == 0 and nav.trajectory is planned  # not yet
    t = stand(nav, pose, ranges, 0.2, t0=t)
    assert nav.replans == 1 and nav.failed_replans == 0 and nav.mode.name == "TRACKING"
    # Inside the point's inflated cell (0.07 + 0.05 from its circle), the robot first backs
    # away along a straight lead-in that comes no nearer to it...
    lead_in = nav.trajectory.polyline(0.01)
    np.testing.assert_allclose(lead_in[0], pose[:2], atol=1e-9)
    assert 0.0 < np.hypot(*(lead_in[-1] - pose[:2])) <= FREE_START_REACH_M + 1e-9
    assert distance_to_polyline(point, lead_in).min() >= 0.12 - 1e-9
    # ...to the start of a new route to the goal that keeps the margin.
    route = nav.planned_route
    assert route is not planned
    path = route.polyline(0.01)
    np.testing.assert_allclose(path[0], lead_in[-1], atol=1e-9)
    np.testing.assert_allclose(path[-1], [2.7, 1.0], atol=1e-9)
    cell = REPLAN_CELL_M / math.sqrt(2.0)  # the circle's radius; its centre within 2 cm
    assert distance_to_polyline(point, path).min() >= 0.07 + 0.05 + cell - 0.02 - 2e-3
    # Once the lead-in's reference has run out, the route takes over.
    nav.reference_time_s = nav.trajectory.duration_s
    nav.step(np.array([*lead_in[-1], math.pi]), no_echo(), t, 0.02)
    assert nav.trajectory is route and nav.goal_approaches == 0


def test_the_same_stall_gives_the_same_route():
    routes = []
    for _ in range(2):
        nav = stalled_navigator(rng=np.random.default_rng(7))
        ranges = no_echo()
        ranges[0] = 0.05
        stand(nav, (0.85, 1.0, 0.0), ranges, DecisionParams().stall_s + 0.1)
        routes.append(nav.planned_route.polyline(0.01))
    np.testing.assert_array_equal(routes[0], routes[1])


def test_no_replan_while_the_robot_moves_or_when_switched_off():
    nav = stalled_navigator()
    t = 0.0
    for k in range(500):  # 10 s, moving on at 0.03 m/s
        nav.step(np.array([0.3 + 0.0006 * k, 1.0, 0.0]), no_echo(), t, 0.02)
        t += 0.02
    assert nav.replans == 0
    off = stalled_navigator(replan_on_stall=False)
    stand(off, (0.85, 1.0, 0.0), no_echo(), 8.0)
    assert off.replans == 0 and off.failed_replans == 0
    without_planner = straight_navigator()  # planner_params=None: never replans
    stand(without_planner, (0.85, 1.0, 0.0), no_echo(), 8.0)
    assert without_planner.replans == 0 and without_planner.failed_replans == 0


def test_a_failed_replan_is_counted_and_leaves_the_reference_alone():
    nav = stalled_navigator()
    nav.planner_params = PlannerParams(node_count=9, clearance_m=1.0)  # nowhere is free
    planned = nav.trajectory
    stand(nav, (0.85, 1.0, 0.0), no_echo(), 2 * DecisionParams().stall_s + 0.1)
    assert nav.replans == 0 and nav.failed_replans == 2  # tried again after another stall
    assert nav.trajectory is planned


def test_stall_settings_are_validated():
    with pytest.raises(ValueError, match="replan_on_stall"):
        DecisionParams(replan_on_stall="yes")
    with pytest.raises(ValueError, match="stall_s"):
        DecisionParams(stall_s=-1.0)
