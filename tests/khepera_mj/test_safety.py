"""The safety shield on its own, and as a filter on the navigator's output."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.kinematics import unicycle_from_wheel_speeds, wheel_speeds_from_unicycle
from controllers.types import ObstacleView, WheelSpeeds
from khepera_mj.geometry import KHEPERA_IV, RobotGeometry, SensorLayout
from khepera_mj.navigation import Mode, NavigatorStep
from khepera_mj.navigation.perception import Percept
from khepera_mj.safety import SafetyShield, ShieldParams, predicted_positions, shield
from planners.trajectory import TrajectorySample
from planners.world import Box, WorldMap

WORLD = WorldMap(3.0, 2.0, (Box(1.4, 0.0, 1.6, 0.6),))
R = KHEPERA_IV.body_radius_m
L = KHEPERA_IV.wheel_base_m


def test_shield_stops_before_contact_and_never_blocks_turning_in_place():
    params = ShieldParams()
    pose = np.array([0.0, 0.0, 0.0])
    wall = np.array([[R + 0.02, y] for y in np.linspace(-0.1, 0.1, 21)])  # 2 cm ahead
    ahead = wheel_speeds_from_unicycle(0.15, 0.0)
    out, kept = shield(pose, ahead, wall, None, params)
    assert kept < 1.0
    v, _ = unicycle_from_wheel_speeds(out)
    times = np.linspace(0.0, params.horizon_s, 50)
    path = predicted_positions(pose, v, 0.0, times)
    gap = np.hypot(*(path[:, None, :] - wall[None]).transpose(2, 0, 1)).min() - R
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


def test_a_bigger_robot_is_stopped_sooner():
    pose = np.array([0.0, 0.0, 0.0])
    wall = np.array([[0.15, y] for y in np.linspace(-0.1, 0.1, 21)])
    ahead = wheel_speeds_from_unicycle(0.15, 0.0)
    assert shield(pose, ahead, wall, None, ShieldParams())[1] == 1.0
    big = RobotGeometry(body_radius_m=0.12, sensors=SensorLayout(rim_radius_m=0.12))
    assert shield(pose, ahead, wall, None, ShieldParams(), geometry=big)[1] < 1.0


def step(wheels: WheelSpeeds, memory: np.ndarray, mode: Mode, view=None) -> NavigatorStep:
    percept = Percept(
        ranges_m=np.full(13, np.inf),
        unexpected=np.zeros(13, dtype=bool),
        seen=np.zeros((0, 2)),
        memory=memory,
        cone_points=np.zeros((0, 2)),
        moving_points=None,
        moving_velocity_mps=None,
    )
    reference = TrajectorySample(*([0.0] * 10))
    return NavigatorStep(wheels, mode, reference, (0.0, 0.0, 0.0), None, 0, percept, view)


def test_the_filter_scales_the_navigators_command_and_can_be_switched_off():
    pose = np.array([1.0, 1.0, 0.0])
    wall = np.array([[1.0 + R + 0.02, y] for y in np.linspace(0.9, 1.1, 21)])
    ahead = wheel_speeds_from_unicycle(0.15, 0.0)
    filtered = SafetyShield(WORLD, ShieldParams()).filter(pose, step(ahead, wall, Mode.TRACKING))
    assert filtered.shield_scale < 1.0 and filtered.wheels != ahead
    assert filtered.mode is Mode.TRACKING
    off = SafetyShield(WORLD, ShieldParams(enabled=False))
    assert off.filter(pose, step(ahead, wall, Mode.TRACKING)).wheels == ahead
    arrived = step(WheelSpeeds(0.0, 0.0), wall, Mode.ARRIVED)
    assert SafetyShield(WORLD, ShieldParams()).filter(pose, arrived) is arrived


def test_while_avoiding_a_blocked_straight_command_becomes_a_turn_in_place():
    pose = np.array([1.0, 1.0, 0.0])
    wall = np.array([[1.0 + R + 0.005, y] for y in np.linspace(0.9, 1.1, 21)])  # 5 mm ahead
    view = ObstacleView(obstacle_xy_m=(1.075, 1.0), prefer_side=-1)
    ahead = wheel_speeds_from_unicycle(0.1, 0.0)
    filtered = SafetyShield(WORLD, ShieldParams()).filter(
        pose, step(ahead, wall, Mode.AVOIDING, view)
    )
    v, w = unicycle_from_wheel_speeds(filtered.wheels, L)
    assert filtered.shield_scale == 0.0
    assert v == pytest.approx(0.0, abs=1e-12) and w == pytest.approx(
        -ShieldParams().unstick_turn_radps
    )


def test_shield_and_geometry_settings_are_validated():
    with pytest.raises(ValueError, match="horizon_s"):
        ShieldParams(horizon_s=0.0)
    with pytest.raises(ValueError, match="enabled"):
        ShieldParams(enabled="yes")
    with pytest.raises(ValueError, match="rim_radius_m"):
        SensorLayout(rim_radius_m=0.0)
    with pytest.raises(ValueError, match=r"RobotGeometry\.wheel_base_m"):
        RobotGeometry(wheel_base_m=-0.1)
    with pytest.raises(ValueError, match="ir_beam_half_angle_rad"):
        SensorLayout(ir_beam_half_angle_rad=math.pi)


def test_time_to_collision_on_exact_cases():
    from khepera_mj.safety import time_to_collision

    # Head on: 1 m apart closing at 0.5 m/s, touching at 0.2 m: (1 - 0.2) / 0.5 = 1.6 s.
    assert time_to_collision(np.array([1.0, 0.0]), np.array([-0.5, 0.0]), 0.2) == pytest.approx(1.6)
    # Offset by 0.1 m, closing along x: touch where dx^2 + 0.1^2 = 0.2^2.
    dx = math.sqrt(0.2**2 - 0.1**2)
    assert time_to_collision(np.array([1.0, 0.1]), np.array([-0.5, 0.0]), 0.2) == pytest.approx(
        (1.0 - dx) / 0.5
    )
    assert time_to_collision(np.array([1.0, 0.3]), np.array([-0.5, 0.0]), 0.2) == math.inf
    assert time_to_collision(np.array([1.0, 0.0]), np.array([0.5, 0.0]), 0.2) == math.inf
    assert time_to_collision(np.array([1.0, 0.0]), np.zeros(2), 0.2) == math.inf
    assert time_to_collision(np.array([0.1, 0.0]), np.array([0.5, 0.0]), 0.2) == 0.0
    # Grazing: passes exactly at 0.2 m.
    assert time_to_collision(np.array([1.0, 0.2]), np.array([-0.5, 0.0]), 0.2) == pytest.approx(2.0)


def _track(position, velocity, radius=0.05):
    from khepera_mj.navigation.tracks import Track, TrackState

    return Track(
        track_id=0, state=TrackState.CONFIRMED, position_m=np.asarray(position, float),
        velocity_mps=np.asarray(velocity, float), covariance=np.eye(4) * 1e-4,
        radius_m=radius, hits=20, last_seen_s=0.0, moving=True,
    )  # fmt: skip


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_a_mover_aimed_at_a_robot_at_rest_makes_it_back_away_never_drive_into_it(side):
    """Coming at the front, the robot backs off; coming at its back, it drives away forward;
    either way it never closes on the mover."""
    pose = np.array([1.0, 1.0, 0.0])
    track = _track((1.0 + side * 0.4, 1.0), (-side * 0.3, 0.0))
    out, _ = shield(
        pose, WheelSpeeds(0.0, 0.0), np.zeros((0, 2)), None, ShieldParams(), tracks=[track]
    )
    v, _ = unicycle_from_wheel_speeds(out)
    assert v * side < -0.1  # away from the mover


def test_the_shield_never_lets_the_robot_drive_into_a_predicted_collision():
    """A mover crossing 0.5 m ahead at 0.2 m/s, timed to meet the robot: full speed ahead is
    cut so that the predicted arcs keep the stop distance and margin."""
    params = ShieldParams()
    pose = np.array([0.0, 0.0, 0.0])
    track = _track((0.35, -0.35), (0.0, 0.3))  # reaches (0.35, 0) in about 1.2 s
    out, kept = shield(
        pose, wheel_speeds_from_unicycle(0.3, 0.0), np.zeros((0, 2)), None, params, tracks=[track]
    )
    v, _ = unicycle_from_wheel_speeds(out)
    assert kept < 1.0
    times = np.linspace(0.0, params.moving_horizon_s, 200)
    robot = predicted_positions(pose, v, 0.0, times)
    mover = track.predict(times)
    gap = np.hypot(*(robot - mover).T).min() - track.radius_m - R
    assert gap >= params.stop_distance_m  # a little less than the margin on a finer grid


def _wall(x_m: float, y0_m: float, y1_m: float) -> np.ndarray:
    """Points every 5 mm along the line x = x_m from y0_m to y1_m."""
    return np.array([[x_m, y] for y in np.arange(y0_m, y1_m + 1e-9, 0.005)])


def _arc_clearance(pose, wheels, points, params: ShieldParams | None = None) -> float:
    params = params or ShieldParams()
    v, w = unicycle_from_wheel_speeds(wheels, L)
    times = np.linspace(params.horizon_s / params.samples, params.horizon_s, params.samples)
    arc = predicted_positions(pose, v, w, times)
    return float(np.hypot(*(arc[:, None, :] - points[None]).transpose(2, 0, 1)).min())


def test_a_robot_already_in_a_slot_drives_on_through_it():
    # Walls 8 mm from the body on both sides: inside the 12 mm stop distance, outside the
    # 6 mm slide distance. Straight on along the slot keeps 8 mm: it is let through.
    params = ShieldParams()
    gap = 0.008
    slot = np.vstack((_wall(-R - gap, -0.2, 0.4), _wall(R + gap, -0.2, 0.4)))
    pose = np.array([0.0, 0.0, math.pi / 2])
    ahead = wheel_speeds_from_unicycle(0.15, 0.0, L)
    out, kept = shield(pose, ahead, slot, None, params)
    assert kept == 1.0 and out == ahead
    # Aimed 30 deg into the left wall, no fraction of the straight command keeps 6 mm: it is
    # steered away from the wall (turned right), not stopped, and its arc keeps 6 mm.
    skew = np.array([0.0, 0.0, math.pi / 2 + math.radians(30)])
    out, kept = shield(skew, ahead, slot, None, params)
    v, w = unicycle_from_wheel_speeds(out, L)
    assert kept > 0.0 and v > 0.0 and w < 0.0
    assert _arc_clearance(skew, out, slot) >= R + params.slide_distance_m
    # At 45 deg no forward arc keeps 6 mm: it turns in place, to the right (back along the
    # slot), at the unstick rate.
    steep = np.array([0.0, 0.0, math.pi / 2 + math.radians(45)])
    out, kept = shield(steep, ahead, slot, None, params)
    v, w = unicycle_from_wheel_speeds(out, L)
    assert kept == 0.0 and v == pytest.approx(0.0, abs=1e-12)
    assert w == pytest.approx(-params.unstick_turn_radps)


def test_closer_than_the_slide_distance_only_moves_that_open_the_gap_pass():
    params = ShieldParams()
    here = R + 0.004  # 4 mm from the wall on the left
    wall = _wall(-here, -0.3, 0.3)
    pose = np.array([0.0, 0.0, math.pi / 2])  # facing along the wall
    ahead = wheel_speeds_from_unicycle(0.15, 0.0, L)
    out, kept = shield(pose, ahead, wall, None, params)
    v, _ = unicycle_from_wheel_speeds(out, L)
    if v != 0.0:
        assert _arc_clearance(pose, out, wall) > here
    # Facing the wall head on at 4 mm, nothing forward opens the gap from this heading: the
    # robot turns in place towards a heading from which it can drive away.
    facing = np.array([0.0, 0.0, math.pi])
    out, kept = shield(facing, ahead, wall, None, params)
    v, w = unicycle_from_wheel_speeds(out, L)
    assert kept == 0.0 and v == pytest.approx(0.0, abs=1e-12)
    assert abs(w) == pytest.approx(params.unstick_turn_radps)


def test_whatever_the_shield_sends_keeps_clear_on_random_scenes():
    # The invariant behind every branch without movers: the command sent either stands still,
    # or its predicted arc keeps the stop distance, opens the gap, or (inside the stop
    # distance) keeps the slide distance.
    rng = np.random.default_rng(7)
    params = ShieldParams()
    needed = R + params.stop_distance_m
    slide = R + params.slide_distance_m
    for _ in range(300):
        points = rng.uniform(-0.25, 0.25, size=(rng.integers(1, 30), 2))
        near = np.hypot(*points.T) < R + 0.002
        points = points[~near]
        if len(points) == 0:
            continue
        pose = np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi)])
        wheels = WheelSpeeds(*rng.uniform(-0.4, 0.4, size=2))
        out, _ = shield(pose, wheels, points, None, params)
        v, _ = unicycle_from_wheel_speeds(out, L)
        if abs(v) < 1e-12:
            continue
        here = float(np.hypot(*points.T).min())
        arc = _arc_clearance(pose, out, points)
        assert arc >= needed or (here < needed and (arc > here or arc >= slide - 1e-12))
