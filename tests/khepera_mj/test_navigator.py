"""The decision module's arbitration, through the navigator's public API (pure numpy)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controllers.kinematics import unicycle_from_wheel_speeds
from controllers.types import WheelSpeeds
from khepera_mj.geometry import KHEPERA_IV
from khepera_mj.navigation import (
    Mode,
    Navigator,
    NavigatorParams,
    ProgressParams,
    ReplanParams,
    mode_family,
)
from khepera_mj.navigation.moving import YieldState
from khepera_mj.navigation.reference import Alignment
from planners.roadmap import PlannerParams
from planners.trajectory import ReferenceTrajectory
from planners.world import Box, WorldMap, distance_to_polyline

WORLD = WorldMap(3.0, 2.0, (Box(1.4, 0.0, 1.6, 0.6),))
R = KHEPERA_IV.body_radius_m
L = KHEPERA_IV.wheel_base_m
STALL_S = ProgressParams().stall_s


class Avoider:
    """A stand-in avoider with the exit rule it declares."""

    def __init__(self, exit_rule: str = "clear-ahead") -> None:
        self.exit_rule = exit_rule

    def __call__(self, pose, view, dt):
        return WheelSpeeds(0.05, 0.1)


def straight_navigator(
    planner_params=None, rng=None, exit_rule="clear-ahead", params=None
) -> Navigator:
    line = np.linspace((0.3, 1.0), (2.7, 1.0), 6)
    trajectory = ReferenceTrajectory.from_control_points(line, speed_mps=0.15)

    def tracker(pose, reference, dt):
        return WheelSpeeds(0.15, 0.15)

    return Navigator(
        trajectory,
        WORLD,
        tracker,
        Avoider(exit_rule),
        goal_xy_m=(2.7, 1.0),
        params=params,
        planner_params=planner_params,
        rng=rng,
    )


def no_echo() -> np.ndarray:
    return np.full(13, np.inf)


def at_arclength(nav: Navigator, s_m: float) -> None:
    nav.reference.wait_at(s_m)


def test_an_obstacle_on_the_path_ahead_starts_an_avoidance_and_the_reference_waits():
    nav = straight_navigator()
    at_arclength(nav, 0.5)  # the reference at the robot
    pose = np.array([0.8, 1.0, 0.0])
    ranges = no_echo()
    ranges[0] = 0.12  # ahead, on the path
    first = nav.step(pose, ranges, 0.0, 0.02)
    assert first.mode is Mode.AVOIDING and nav.mode is Mode.AVOIDING
    assert first.view is not None and first.obstacle_xy_m == first.view.obstacle_xy_m
    waited = nav.reference.time_s
    nav.step(pose, ranges, 0.02, 0.02)
    assert nav.reference.time_s == waited


def test_an_obstacle_beside_the_path_does_not():
    nav = straight_navigator()
    at_arclength(nav, 0.5)
    ranges = no_echo()
    ranges[2] = 0.2  # on the left, 0.27 m from the path's centre line
    step = nav.step(np.array([0.8, 1.0, 0.0]), ranges, 0.0, 0.02)
    assert step.mode is Mode.TRACKING and step.view is None


def test_the_exit_rule_is_the_avoiders_and_is_checked():
    assert straight_navigator().exit_rule == "clear-ahead"
    assert straight_navigator(exit_rule="path-regained").exit_rule == "path-regained"
    with pytest.raises(ValueError, match="exit_rule"):
        straight_navigator(exit_rule="teleport")


def test_the_wall_follower_rejoins_through_a_clear_connector_turning_in_place_first():
    nav = straight_navigator(exit_rule="path-regained")
    at_arclength(nav, 0.5)
    ranges = no_echo()
    ranges[0] = 0.12  # an unexpected point on the path at x = 0.99
    assert nav.step(np.array([0.8, 1.0, 0.0]), ranges, 0.0, 0.02).mode is Mode.AVOIDING
    obstacle = nav.perception.unexpected_points(np.array([0.8, 1.0, 0.0]), ranges)
    # Round it: back on the path 0.2 m beyond, but facing away from it (up).
    out = nav.step(np.array([1.2, 1.02, math.pi / 2]), no_echo(), 1.0, 0.02)
    assert out.mode is Mode.ALIGNING and out.events.rejoined
    assert not out.events.goal_approach and not out.events.replanned
    v, w = unicycle_from_wheel_speeds(out.wheels, L)
    assert v == pytest.approx(0.0, abs=1e-12) and w < 0  # turns clockwise to face +x first
    path = nav.trajectory.polyline(0.01)
    np.testing.assert_allclose(path[0], [1.2, 1.02], atol=1e-9)  # starts at the robot...
    np.testing.assert_allclose(path[-1], [2.7, 1.0], atol=1e-9)  # ...ends at the goal
    assert distance_to_polyline(obstacle, path).min() > R + 0.02  # body margin kept
    # Facing along the connector, it tracks it.
    facing = nav.step(np.array([1.2, 1.02, -0.02]), no_echo(), 1.02, 0.02)
    assert facing.mode is Mode.TRACKING and nav.reference.aligning is Alignment.NONE


@pytest.mark.parametrize(
    ("pose", "turns_in_place"),
    [
        ((1.5, 0.72, math.pi / 2), True),  # 0.12 m from the known box: inside R + 0.05 + 0.03
        ((1.1, 1.25, math.pi / 2), False),  # far from every known obstacle
    ],
)
def test_clear_ahead_resumes_with_a_turn_in_place_only_next_to_a_known_obstacle(
    pose, turns_in_place
):
    nav = straight_navigator()  # exit_rule="clear-ahead"
    at_arclength(nav, 0.5)
    ranges = no_echo()
    ranges[0] = 0.12  # an unexpected point on the path at x = 0.99
    assert nav.step(np.array([0.8, 1.0, 0.0]), ranges, 0.0, 0.02).mode is Mode.AVOIDING
    # Deflected, facing up (90 deg off the path's heading), the remembered point behind.
    out = nav.step(np.array(pose), no_echo(), 1.0, 0.02)
    assert not out.events.rejoined  # the nearest point, no connector
    v, w = unicycle_from_wheel_speeds(out.wheels, L)
    if turns_in_place:
        assert out.mode is Mode.ALIGNING
        assert v == pytest.approx(0.0, abs=1e-12) and w < 0  # clockwise, to face +x
        waited = nav.reference.time_s
        nav.step(np.array(pose), no_echo(), 1.02, 0.02)
        assert nav.reference.time_s == waited  # the reference waits while it turns
    else:
        assert out.mode is Mode.TRACKING
        assert v > 0 and w == pytest.approx(0.0, abs=1e-9)  # the tracker's command


def test_a_clear_ahead_hand_back_behind_the_obstacle_connects_once_a_way_is_clear():
    nav = straight_navigator()  # exit_rule="clear-ahead"
    at_arclength(nav, 0.5)
    ranges = no_echo()
    ranges[0] = 0.12  # an unexpected point on the path at x = 0.99
    assert nav.step(np.array([0.8, 1.0, 0.0]), ranges, 0.0, 0.02).mode is Mode.AVOIDING
    obstacle = nav.perception.unexpected_points(np.array([0.8, 1.0, 0.0]), ranges)
    # Deflected below it, facing along the path: the nearest path point (1.0, 1.0) is right
    # behind the remembered point, so the straight way back is not clear.
    out = nav.step(np.array([1.0, 0.82, 0.0]), no_echo(), 1.0, 0.02)
    assert out.mode is Mode.TRACKING and not out.events.rejoined
    assert nav.reference.rejoining
    # The next period finds a connector round the point: turn in place, then along it.
    out = nav.step(np.array([1.0, 0.82, 0.0]), no_echo(), 1.02, 0.02)
    assert out.events.rejoined and out.mode is Mode.ALIGNING
    assert not nav.reference.rejoining
    path = nav.trajectory.polyline(0.01)
    np.testing.assert_allclose(path[0], [1.0, 0.82], atol=1e-9)
    np.testing.assert_allclose(path[-1], [2.7, 1.0], atol=1e-9)
    assert distance_to_polyline(obstacle, path).min() > R + 0.02  # body margin kept
    assert WORLD.clearance(path).min() > R + PlannerParams().clearance_m  # known map too


def test_a_clear_ahead_hand_back_with_a_clear_way_back_just_resumes():
    nav = straight_navigator()
    at_arclength(nav, 0.5)
    ranges = no_echo()
    ranges[0] = 0.12
    assert nav.step(np.array([0.8, 1.0, 0.0]), ranges, 0.0, 0.02).mode is Mode.AVOIDING
    # Beyond the point and below the path: the way up to the path is clear of it.
    out = nav.step(np.array([1.25, 0.85, 0.0]), no_echo(), 1.0, 0.02)
    assert out.mode is Mode.TRACKING and not nav.reference.rejoining
    out = nav.step(np.array([1.25, 0.85, 0.0]), no_echo(), 1.02, 0.02)
    assert out.mode is Mode.TRACKING and not out.events.rejoined


def test_a_hold_on_a_sweep_where_nothing_moves_any_more_ends_after_the_patience():
    # A trace across the path at x = 1.3, as a shuttle would leave it: the robot tracks up to
    # the yield distance (0.2 m) short of it and holds there.
    nav = straight_navigator()
    trace = np.column_stack((np.full(8, 1.3), np.linspace(0.7, 1.3, 8)))
    nav.moving.sweep.add(trace, time_s=0.0)
    nav.moving.last_motion_s = 0.0
    at_arclength(nav, 0.79)
    pose = np.array([1.09, 1.0, 0.0])
    t, out = 0.0, None
    while (out is None or out.mode is not Mode.YIELDING) and t < 1.0:
        t += 0.02
        out = nav.step(pose, no_echo(), t, 0.02)
    assert out.mode is Mode.YIELDING and out.yielding and nav.yielding.holding
    assert Mode(out.mode).family is Mode.AVOIDING  # the reference waits, as in an avoidance
    held_at = nav.trajectory.sample(nav.reference.time_s).s_m
    assert held_at == pytest.approx(0.81, abs=0.011)
    patience = nav.params.yield_.patience_s
    assert nav.step(pose, no_echo(), patience - 0.1, 0.02).mode is Mode.YIELDING
    out = nav.step(pose, no_echo(), patience + 0.1, 0.02)
    assert out.mode is Mode.TRACKING and nav.yielding.state is YieldState.NONE
    assert len(nav.moving.sweep) == 0


def test_mode_families_are_the_papers_three_modes():
    modes = np.array([int(m) for m in Mode])
    family = mode_family(modes)
    assert [Mode(int(f)) for f in family] == [Mode(int(m)).family for m in modes]
    assert {Mode(int(f)) for f in family} == {Mode.TRACKING, Mode.AVOIDING, Mode.ARRIVED}
    assert Mode.YIELDING.family is Mode.AVOIDING and Mode.ALIGNING.family is Mode.TRACKING
    assert Mode.CROSSING.family is Mode.TRACKING


def test_when_the_reference_runs_out_the_robot_heads_for_the_goal_only_in_the_clear():
    # The straight line from (1.2, 0.3) to the goal (2.7, 1.0) crosses the known box
    # (1.4-1.6, 0-0.6): the planned reference resumes at its point nearest the robot instead.
    nav = straight_navigator()
    planned = nav.trajectory
    nav.reference.time_s = planned.duration_s + 1.0
    out = nav.step(np.array([1.2, 0.3, 0.0]), no_echo(), 0.0, 0.02)
    assert out.events.goal_approach and nav.trajectory is planned
    resumed = planned.sample(nav.reference.time_s)
    assert resumed.x_m == pytest.approx(1.2, abs=0.02) and resumed.y_m == pytest.approx(1.0)
    # From (2.3, 0.9) the line to the goal is clear: a straight reference takes over.
    nav.reference.time_s = planned.duration_s + 1.0
    out = nav.step(np.array([2.3, 0.9, 0.0]), no_echo(), 0.02, 0.02)
    assert out.events.goal_approach and nav.trajectory is not planned
    assert nav.trajectory.length_m == pytest.approx(np.hypot(0.4, 0.1), rel=1e-3)


def test_at_the_goal_the_navigator_arrives_and_stays():
    nav = straight_navigator()
    out = nav.step(np.array([2.69, 1.0, 0.0]), no_echo(), 0.0, 0.02)
    assert out.mode is Mode.ARRIVED and out.arrived and out.wheels == WheelSpeeds(0.0, 0.0)
    assert nav.step(np.array([2.5, 1.0, 0.0]), no_echo(), 0.02, 0.02).mode is Mode.ARRIVED
    nav.reset()
    assert nav.mode is Mode.TRACKING and nav.reference.time_s == 0.0


def stalled_navigator(rng=None, params=None) -> Navigator:
    """The straight navigator with a planner to replan with (the robot is held in place)."""
    return straight_navigator(planner_params=PlannerParams(node_count=9), rng=rng, params=params)


def stand(nav: Navigator, pose, ranges, seconds: float, t0: float = 0.0) -> tuple[float, list]:
    """Steps the navigator with the robot held at ``pose``; returns the time reached and the
    steps' events."""
    t, events = t0, []
    for _ in range(round(seconds / 0.02)):
        events.append(nav.step(np.asarray(pose, dtype=float), ranges, t, 0.02).events)
        t += 0.02
    return t, events


def count(events, name: str) -> int:
    return sum(getattr(e, name) for e in events)


def test_a_stall_replans_from_the_robot_around_what_it_remembers():
    nav = stalled_navigator()
    planned = nav.trajectory
    ranges = no_echo()
    ranges[0] = 0.05  # an unexpected point on the path at x = 0.97, 0.12 m from the centre
    pose = (0.85, 1.0, 0.0)
    point = nav.perception.unexpected_points(np.array(pose), ranges)
    t, events = stand(nav, pose, ranges, STALL_S - 0.1)
    assert count(events, "replanned") == 0 and nav.trajectory is planned  # not yet
    t, events = stand(nav, pose, ranges, 0.2, t0=t)
    assert count(events, "replanned") == 1 and count(events, "replan_failed") == 0
    assert nav.mode.family is Mode.TRACKING and nav.replanner.replans == 1
    # Inside the point's inflated cell (R + 0.05 from its circle), the robot first backs
    # away along a straight lead-in that comes no nearer to it...
    replan = nav.params.replan
    lead_in = nav.trajectory.polyline(0.01)
    np.testing.assert_allclose(lead_in[0], pose[:2], atol=1e-9)
    assert 0.0 < np.hypot(*(lead_in[-1] - pose[:2])) <= replan.free_start_reach_m + 1e-9
    assert distance_to_polyline(point, lead_in).min() >= R + 0.05 - 1e-9
    # ...to the start of a new route to the goal that keeps the margin.
    route = nav.planned_route
    assert route is not planned
    path = route.polyline(0.01)
    np.testing.assert_allclose(path[0], lead_in[-1], atol=1e-9)
    np.testing.assert_allclose(path[-1], [2.7, 1.0], atol=1e-9)
    cell = replan.cell_m / math.sqrt(2.0)  # the circle's radius; its centre within 2 cm
    assert distance_to_polyline(point, path).min() >= R + 0.05 + cell - 0.02 - 2e-3
    # Once the lead-in's reference has run out, the route takes over (not a goal approach).
    nav.reference.time_s = nav.trajectory.duration_s
    out = nav.step(np.array([*lead_in[-1], math.pi]), no_echo(), t, 0.02)
    assert nav.trajectory is route and not out.events.goal_approach


def test_the_same_stall_gives_the_same_route():
    routes = []
    for _ in range(2):
        nav = stalled_navigator(rng=np.random.default_rng(7))
        ranges = no_echo()
        ranges[0] = 0.05
        stand(nav, (0.85, 1.0, 0.0), ranges, STALL_S + 0.1)
        routes.append(nav.planned_route.polyline(0.01))
    np.testing.assert_array_equal(routes[0], routes[1])


def test_no_replan_while_the_robot_moves_or_when_switched_off():
    nav = stalled_navigator()
    t, events = 0.0, []
    for k in range(500):  # 10 s, moving on at 0.03 m/s
        events.append(nav.step(np.array([0.3 + 0.0006 * k, 1.0, 0.0]), no_echo(), t, 0.02).events)
        t += 0.02
    assert count(events, "replanned") == 0
    off = stalled_navigator(params=NavigatorParams(replan=ReplanParams(enabled=False)))
    _, events = stand(off, (0.85, 1.0, 0.0), no_echo(), 8.0)
    assert count(events, "replanned") == 0 and count(events, "replan_failed") == 0
    without_planner = straight_navigator()  # planner_params=None: never replans
    _, events = stand(without_planner, (0.85, 1.0, 0.0), no_echo(), 8.0)
    assert count(events, "replanned") == 0 and count(events, "replan_failed") == 0


def test_a_failed_replan_is_an_event_and_leaves_the_reference_alone():
    line = np.linspace((0.3, 1.0), (2.7, 1.0), 6)
    nav = Navigator(
        ReferenceTrajectory.from_control_points(line, speed_mps=0.15),
        WORLD,
        lambda pose, reference, dt: WheelSpeeds(0.15, 0.15),
        Avoider(),
        goal_xy_m=(2.7, 1.0),
        planner_params=PlannerParams(node_count=9, clearance_m=1.0),  # nowhere is free...
        params=NavigatorParams(replan=ReplanParams(min_clearance_m=1.0)),  # ...and no less
    )
    planned = nav.trajectory
    _, events = stand(nav, (0.85, 1.0, 0.0), no_echo(), 2 * STALL_S + 0.1)
    assert count(events, "replanned") == 0 and count(events, "replan_failed") == 2
    assert nav.replanner.failed_replans == 2 and nav.trajectory is planned


def test_navigator_params_are_checked_by_group():
    with pytest.raises(ValueError, match=r"NavigatorParams\.avoidance"):
        NavigatorParams(avoidance=ReplanParams())
    with pytest.raises(ValueError, match="goal_tolerance_m"):
        Navigator(straight_navigator().trajectory, WORLD, None, Avoider(), (2.7, 1.0), 0.0)
    params = NavigatorParams()
    assert dataclasses.replace(params.yield_, patience_s=3.0).patience_s == 3.0
