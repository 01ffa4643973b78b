"""The KheperaIV entity: kinematic fidelity, step response, rangefinders, slip, pose, API."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dm_control import composer, mjcf

from khepera_mj import robot as robot_module
from khepera_mj.demo import eq1_pose
from khepera_mj.robot import KheperaIV

DT = 0.002


def _eq1_closed_form(pose, v_left, v_right, wheel_base, duration):
    """Eq. (1) integrated exactly for constant wheel speeds; heading not wrapped."""
    return eq1_pose(pose, v_left, v_right, wheel_base, duration)


@pytest.mark.sim
@pytest.mark.parametrize(
    ("v_left", "v_right"),
    [(0.2, 0.2), (0.10, 0.15), (-0.1, 0.1), (0.3, 0.1), (0.6, 0.6)],
    ids=["straight", "arc_left", "spin", "arc_right", "fast_straight"],
)
def test_constant_wheel_speeds_follow_eq1(build_world, v_left, v_right):
    """Held 5 s on the nominal floor, the pose matches eq. (1) from the state after 0.5 s.

    Tolerances: position within 1 % of the distance travelled (for the spin in place, whose
    centre does not travel, 1 % of the wheels' arc (L/2)|turn|), heading within 1 % of the
    angle turned or 1 deg, whichever is larger.
    """
    physics, robot, _ = build_world()
    robot.set_pose(physics, 0.3, -0.2, 0.4)
    robot.set_wheel_speeds(physics, v_left, v_right)
    transient_steps, total_steps = round(0.5 / DT), round(5.0 / DT)
    headings, path_m = [], 0.0
    for step in range(total_steps):
        before = robot.get_pose(physics)
        physics.step()
        after = robot.get_pose(physics)
        if step >= transient_steps:
            path_m += float(np.hypot(*(after[:2] - before[:2])))
        headings.append(after[2])
        if step == transient_steps - 1:
            start, start_time = after.copy(), float(physics.data.time)
    headings = np.unwrap(headings)
    start[2] = headings[transient_steps - 1]
    end = np.array([*robot.get_pose(physics)[:2], headings[-1]])
    expected = _eq1_closed_form(
        start, v_left, v_right, robot.wheel_base_m, float(physics.data.time) - start_time
    )
    turned = abs(end[2] - start[2])
    position_tol = 0.01 * max(path_m, 0.5 * robot.wheel_base_m * turned)
    heading_tol = max(0.01 * turned, math.radians(1.0))
    assert np.hypot(*(end[:2] - expected[:2])) <= position_tol
    assert abs(end[2] - expected[2]) <= heading_tol
    forward, yaw_rate = robot.get_velocity(physics)
    assert forward == pytest.approx(0.5 * (v_left + v_right), abs=0.002)
    assert yaw_rate == pytest.approx((v_right - v_left) / robot.wheel_base_m, abs=0.02)


@pytest.mark.sim
@pytest.mark.parametrize("command_mps", [0.2, 0.5, 1.0])
def test_step_response_matches_modelled_acceleration(build_world, command_mps):
    """Time to 63 % of a speed step is 0.63 v / a for the modelled a (torque-limited ramp)."""
    physics, robot, _ = build_world()
    robot.set_pose(physics, 0.0, 0.0, 0.0)
    robot.set_wheel_speeds(physics, command_mps, command_mps)
    times, speeds = [], []
    for _ in range(round(0.5 / DT)):
        physics.step()
        times.append(float(physics.data.time))
        speeds.append(robot.get_velocity(physics)[0])
    speeds = np.asarray(speeds)
    t63 = times[int(np.argmax(speeds >= 0.63 * command_mps))]
    expected = 0.63 * command_mps / robot_module.MODELLED_ACCELERATION_MPS2
    assert t63 == pytest.approx(expected, rel=0.05, abs=2 * DT)
    assert speeds[-1] == pytest.approx(command_mps, rel=0.005)


@pytest.mark.sim
def test_command_above_the_motor_limit_settles_at_the_limit(build_world):
    physics, robot, _ = build_world()
    robot.set_pose(physics, 0.0, 0.0, 0.0)
    robot.set_wheel_speeds(physics, 3.0, -3.0)
    limit = robot.max_wheel_speed_radps
    np.testing.assert_allclose(physics.bind(robot.actuators).ctrl, [limit, -limit])
    for _ in range(round(1.0 / DT)):
        physics.step()
    _, speeds = robot.read_encoders(physics)
    np.testing.assert_allclose(speeds, [limit, -limit], rtol=0.005)
    assert limit * robot.wheel_radius_m == pytest.approx(1.0, rel=1e-4)


def _expected_ray(robot_x, bearing, wall_x, ray_bearing=None):
    """Distance from the rim point at `bearing` along a horizontal ray at `ray_bearing`
    (default: `bearing`, straight out) to the plane x = wall_x."""
    ray_bearing = bearing if ray_bearing is None else ray_bearing
    cos_b = math.cos(ray_bearing)
    if cos_b <= 1e-9:
        return math.inf
    return (wall_x - (robot_x + robot_module.BODY_RADIUS_M * math.cos(bearing))) / cos_b


@pytest.mark.sim
@pytest.mark.parametrize("cone_rad", [0.0, robot_module.IR_BEAM_HALF_ANGLE_RAD])
@pytest.mark.parametrize("sensor", range(8))
def test_ir_reads_a_wall_within_2mm(build_world, sensor, cone_rad):
    """Each IR sensor in turn faces a wall 0.05, 0.10, 0.20 m from the rim; the others read
    the exact oblique distance (of the nearest of their three rays when the sensors are
    cones), or `inf` when that is beyond 0.25 m or every ray misses."""
    wall_x = 1.0
    physics, robot, _ = build_world(
        robot=KheperaIV(ir_beam_half_angle_rad=cone_rad),
        boxes=[([wall_x + 0.01, 0.0, 0.1], [0.01, 1.5, 0.1])],
    )
    heading = -robot_module.IR_ANGLES_RAD[sensor]
    for gap in (0.05, 0.10, 0.20, 0.30):
        robot_x = wall_x - robot_module.BODY_RADIUS_M - gap
        robot.set_pose(physics, robot_x, 0.0, heading)
        ranges = robot.read_ir(physics)
        half = robot.ir_beam_half_angle_rad
        for j, angle in enumerate(robot_module.IR_ANGLES_RAD):
            b = heading + angle
            rays = [_expected_ray(robot_x, b, wall_x, b + d) for d in (0, half, -half)]
            expected = min(r for r in rays if r >= 0)
            if expected > robot_module.IR_MAX_RANGE_M:
                assert ranges[j] == np.inf, (gap, j, ranges)
            else:
                assert abs(ranges[j] - expected) <= 0.002, (gap, j, ranges)
        if gap <= 0.20:
            assert abs(ranges[sensor] - gap) <= 0.002


@pytest.mark.sim
def test_no_echo_reads_inf(build_world):
    physics, robot, _ = build_world()
    robot.set_pose(physics, 0.0, 0.0, 1.0)
    assert np.all(robot.read_ir(physics) == np.inf)
    assert np.all(robot.read_ultrasonic(physics) == np.inf)


@pytest.mark.sim
@pytest.mark.parametrize("sensor", range(5))
def test_ultrasonic_obeys_its_range(build_world, sensor):
    """Facing a wall: 0.1 m reads as "object near" (0.0), 0.3-1.9 m within 2 mm, 2.3 m inf."""
    wall_x = 3.0
    physics, robot, _ = build_world(boxes=[([wall_x + 0.01, 0.0, 0.2], [0.01, 4.0, 0.2])])
    heading = -robot_module.US_ANGLES_RAD[sensor]
    for gap, expected in (
        (0.1, robot_module.US_OBJECT_NEAR_M),
        (0.3, 0.3),
        (1.0, 1.0),
        (1.9, 1.9),
        (2.3, math.inf),
    ):
        robot.set_pose(physics, wall_x - robot_module.BODY_RADIUS_M - gap, 0.0, heading)
        reading = robot.read_ultrasonic(physics)[sensor]
        if math.isinf(expected):
            assert reading == np.inf
        else:
            assert abs(reading - expected) <= 0.002, (gap, reading)


@pytest.mark.sim
def test_wheels_slip_on_a_slippery_floor(build_world):
    """Floor friction 0.05 and a full-speed step: the wheels spin (slip ratio > 0.2) while
    the body can accelerate at only about mu g = 0.5 m/s^2."""
    physics, robot, _ = build_world(floor_friction=0.05)
    robot.set_pose(physics, 0.0, 0.0, 0.0)
    robot.set_wheel_speeds(physics, 1.0, 1.0)
    slips = []
    for _ in range(round(0.3 / DT)):
        physics.step()
        slips.append(robot.wheel_slip(physics))
    slips = np.asarray(slips)
    assert np.all(slips[round(0.05 / DT) :] > 0.2)
    assert robot.get_velocity(physics)[0] < 0.05 * 9.81 * 0.3 * 1.2


@pytest.mark.sim
def test_wheels_roll_without_slip_on_the_nominal_floor(build_world):
    physics, robot, _ = build_world(floor_friction=1.0)
    robot.set_pose(physics, 0.0, 0.0, 0.0)
    robot.set_wheel_speeds(physics, 1.0, 1.0)
    for _ in range(round(0.6 / DT)):
        physics.step()
    after_transient = []
    robot.set_wheel_speeds(physics, 0.2, 0.4)  # decelerating takes about 0.3 s
    for _ in range(round(0.5 / DT)):
        physics.step()
    for _ in range(round(0.6 / DT)):
        physics.step()
        after_transient.append(robot.wheel_slip(physics))
    assert np.max(np.abs(after_transient)) < 0.02


@pytest.mark.sim
@pytest.mark.parametrize(
    "cones_rad",
    [(0.0, 0.0), (robot_module.IR_BEAM_HALF_ANGLE_RAD, robot_module.US_BEAM_HALF_ANGLE_RAD)],
)
def test_the_one_pass_reads_give_the_separate_reads_numbers(build_world, cones_rad):
    """read_state and read_rangefinders are get_pose, read_encoders, get_velocity's forward
    speed, wheel_slip, read_ir and read_ultrasonic, to the bit, while the robot drives and
    turns by a wall."""
    ir_cone, us_cone = cones_rad
    physics, robot, _ = build_world(
        robot=KheperaIV(ir_beam_half_angle_rad=ir_cone, us_beam_half_angle_rad=us_cone),
        boxes=[([0.3, 0.0, 0.1], [0.01, 1.5, 0.1])],
    )
    robot.set_pose(physics, 0.0, 0.0, 0.3)
    robot.set_wheel_speeds(physics, 0.3, 0.5)
    for _ in range(round(0.4 / DT)):
        physics.step()
        state = robot.read_state(physics)
        angles, speeds = robot.read_encoders(physics)
        assert state.pose.tobytes() == robot.get_pose(physics).tobytes()
        assert state.wheel_angles_rad.tobytes() == angles.tobytes()
        assert state.wheel_speeds_radps.tobytes() == speeds.tobytes()
        assert state.forward_mps == robot.get_velocity(physics, float(state.pose[2]))[0]
        assert state.slip.tobytes() == robot.wheel_slip(physics).tobytes()
        separate = np.concatenate((robot.read_ir(physics), robot.read_ultrasonic(physics)))
        assert robot.read_rangefinders(physics).tobytes() == separate.tobytes()


def test_slip_is_nan_for_a_still_wheel(build_world):
    physics, robot, _ = build_world()
    robot.set_pose(physics, 0.0, 0.0, 0.0)
    assert np.all(np.isnan(robot.wheel_slip(physics)))


@pytest.mark.parametrize(
    ("x", "y", "heading", "expected_heading"),
    [
        (0.0, 0.0, 0.0, 0.0),
        (1.25, -0.4, 2.0, 2.0),
        (-3.0, 2.5, 3.5, 3.5 - 2 * math.pi),
        (0.1, 0.2, -1.0, -1.0),
    ],
)
def test_set_pose_get_pose_round_trip(build_world, x, y, heading, expected_heading):
    physics, robot, _ = build_world()
    robot.set_pose(physics, x, y, heading)
    np.testing.assert_allclose(robot.get_pose(physics), [x, y, expected_heading], atol=1e-12)
    assert robot.get_velocity(physics) == (0.0, 0.0)


def test_set_pose_accepts_composers_form(build_world):
    physics, robot, _ = build_world()
    robot.set_pose(physics, position=[0.5, 0.25, 0.0], quaternion=[0.0, 0.0, 0.0, 1.0])
    physics.forward()
    np.testing.assert_allclose(robot.get_pose(physics), [0.5, 0.25, math.pi], atol=1e-9)
    robot.shift_pose(physics, position=[0.1, 0.0, 0.0])
    physics.forward()
    np.testing.assert_allclose(robot.get_pose(physics)[:2], [0.6, 0.25], atol=1e-9)
    robot.shift_pose(physics, quaternion=[math.cos(-0.15), 0.0, 0.0, math.sin(-0.15)])
    physics.forward()
    np.testing.assert_allclose(robot.get_pose(physics), [0.6, 0.25, math.pi - 0.3], atol=1e-9)
    position, quaternion = robot.get_pose_3d(physics)
    np.testing.assert_allclose(position, [0.6, 0.25, 0.0], atol=1e-9)
    assert np.linalg.norm(quaternion) == pytest.approx(1.0)


def test_set_pose_needs_a_free_joint():
    robot = KheperaIV()
    root = mjcf.RootElement(model="fixed")
    root.attach(robot.mjcf_model)
    physics = mjcf.Physics.from_mjcf_model(root)
    with pytest.raises(RuntimeError, match="free joint"):
        robot.set_pose(physics, 0.0, 0.0, 0.0)


def test_set_wheel_speeds_converts_and_clips(build_world):
    physics, robot, _ = build_world()
    robot.set_wheel_speeds(physics, 0.21, -0.042)
    np.testing.assert_allclose(physics.bind(robot.actuators).ctrl, [10.0, -2.0])
    robot.set_wheel_speeds(physics, -5.0, 5.0)
    limit = robot.max_wheel_speed_radps
    np.testing.assert_allclose(physics.bind(robot.actuators).ctrl, [-limit, limit])
    with pytest.raises(ValueError, match="v_left_mps"):
        robot.set_wheel_speeds(physics, float("nan"), 0.0)


def test_apply_action_without_lag_or_calibration_error_sets_the_command(build_world):
    physics, robot, _ = build_world()
    robot.apply_action(physics, [0.21, -0.042], None, period_s=0.02)
    np.testing.assert_allclose(physics.bind(robot.actuators).ctrl, [10.0, -2.0])
    np.testing.assert_allclose(robot.applied_wheel_speeds_mps, [0.21, -0.042])


def test_apply_action_lags_the_command_by_a_first_order_step(build_world):
    tau, period = 0.1, 0.02
    physics, robot, _ = build_world(KheperaIV(actuator_lag_s=tau))
    alpha = period / (tau + period)
    for k in range(1, 8):
        robot.apply_action(physics, [0.2, -0.1], None, period_s=period)
        # Constant command from rest: the applied speed is c (1 - (1 - alpha)^k).
        expected = np.array([0.2, -0.1]) * (1.0 - (1.0 - alpha) ** k)
        np.testing.assert_allclose(robot.applied_wheel_speeds_mps, expected, rtol=1e-12)
        np.testing.assert_allclose(
            physics.bind(robot.actuators).ctrl, expected / robot.wheel_radius_m, rtol=1e-12
        )
    robot.initialize_episode(physics, None)  # a new episode starts from rest
    np.testing.assert_array_equal(robot.applied_wheel_speeds_mps, [0.0, 0.0])
    robot.apply_action(physics, [0.2, -0.1], None, period_s=period)
    np.testing.assert_allclose(robot.applied_wheel_speeds_mps, [0.2 * alpha, -0.1 * alpha])


@pytest.mark.sim
def test_the_lag_starts_at_rest_in_every_episode_of_an_environment():
    import khepera_mj

    env = khepera_mj.load(
        "paper-tracking", autopilot=False, overrides={"disturbances.actuator_lag": 0.1}
    )
    robot = env.task.robot
    for _ in range(2):
        env.reset()
        np.testing.assert_array_equal(robot.applied_wheel_speeds_mps, [0.0, 0.0])
        for _ in range(3):
            env.step(np.array([0.2, 0.2]))
        assert 0.0 < robot.applied_wheel_speeds_mps[0] < 0.2


def test_apply_action_uses_the_calibrated_radius(build_world):
    # The wheel is 5 % larger than the firmware believes: the motor turns at the rate the
    # believed radius asks for, so the rim runs 5 % faster than commanded.
    physics, robot, _ = build_world(
        KheperaIV(wheel_radius_m=0.021 * 1.05, calibrated_wheel_radius_m=0.021)
    )
    robot.apply_action(physics, [0.1, 0.2], None, period_s=0.02)
    ctrl = physics.bind(robot.actuators).ctrl
    np.testing.assert_allclose(ctrl, np.array([0.1, 0.2]) / 0.021, rtol=1e-12)
    np.testing.assert_allclose(ctrl * robot.wheel_radius_m, [0.105, 0.21], rtol=1e-12)


@pytest.mark.parametrize(
    ("action", "period_s", "match"),
    [
        ([0.1], 0.02, "action"),
        ([0.1, float("nan")], 0.02, "action"),
        ([0.1, 0.1], 0.0, "period_s"),
        ([0.1, 0.1], float("inf"), "period_s"),
    ],
)
def test_apply_action_rejects_bad_input(build_world, action, period_s, match):
    physics, robot, _ = build_world()
    with pytest.raises(ValueError, match=match):
        robot.apply_action(physics, action, None, period_s=period_s)


@pytest.mark.sim
def test_payload_adds_its_mass_and_slows_the_start(build_world):
    physics, robot, _ = build_world()
    physics_loaded, loaded, _ = build_world(KheperaIV(payload_kg=0.5))
    base = physics.bind(robot.root_body).subtreemass
    assert physics_loaded.bind(loaded.root_body).subtreemass == pytest.approx(base + 0.5)
    speeds = []
    for p, r in ((physics, robot), (physics_loaded, loaded)):
        r.set_pose(p, 0.0, 0.0, 0.0)
        r.set_wheel_speeds(p, 0.5, 0.5)  # torque-limited from rest
        for _ in range(round(0.1 / DT)):
            p.step()
        speeds.append(r.get_velocity(p)[0])
    assert speeds[1] < 0.8 * speeds[0]


@pytest.mark.parametrize(
    ("kwargs", "parameter"),
    [
        ({"name": ""}, "name"),
        ({"name": "a/b"}, "name"),
        ({"wheel_radius_m": 0.0}, "wheel_radius_m"),
        ({"wheel_radius_m": 0.05}, "wheel_radius_m"),
        ({"wheel_radius_m": float("nan")}, "wheel_radius_m"),
        ({"wheel_base_m": -0.1}, "wheel_base_m"),
        ({"wheel_base_m": 0.2}, "wheel_base_m"),
        ({"max_wheel_speed_radps": 0.0}, "max_wheel_speed_radps"),
        ({"max_wheel_torque_nm": -1.0}, "max_wheel_torque_nm"),
        ({"max_wheel_torque_nm": float("inf")}, "max_wheel_torque_nm"),
        ({"ir_max_range_m": 0.0}, "ir_max_range_m"),
        ({"us_min_range_m": -0.1}, "us_min_range_m"),
        ({"us_min_range_m": 0.5, "us_max_range_m": 0.4}, "us_max_range_m"),
        ({"actuator_lag_s": -0.01}, "actuator_lag_s"),
        ({"actuator_lag_s": float("nan")}, "actuator_lag_s"),
        ({"calibrated_wheel_radius_m": 0.0}, "calibrated_wheel_radius_m"),
        ({"payload_kg": -1.0}, "payload_kg"),
    ],
)
def test_invalid_construction_raises_value_error_naming_the_parameter(kwargs, parameter):
    with pytest.raises(ValueError, match=parameter):
        KheperaIV(**kwargs)


@pytest.mark.sim
def test_construction_parameters_reach_the_model(build_world):
    robot = KheperaIV(
        name="k2",
        wheel_radius_m=0.025,
        wheel_base_m=0.09,
        max_wheel_speed_radps=30.0,
        max_wheel_torque_nm=0.02,
    )
    physics, robot, _ = build_world(robot)
    assert physics.bind(robot.wheel_geoms).size[:, 0].tolist() == [0.025, 0.025]
    np.testing.assert_allclose(
        physics.bind(robot.wheel_bodies).pos[:, 1:], [[0.045, 0.025], [-0.045, 0.025]]
    )
    np.testing.assert_allclose(physics.bind(robot.actuators).ctrlrange, [[-30, 30], [-30, 30]])
    np.testing.assert_allclose(
        physics.bind(robot.actuators).forcerange, [[-0.02, 0.02], [-0.02, 0.02]]
    )
    robot.set_pose(physics, 0.0, 0.0, 0.0)
    robot.set_wheel_speeds(physics, -0.3, 0.3)
    for _ in range(round(1.0 / DT)):
        physics.step()
    assert robot.get_velocity(physics)[1] == pytest.approx(0.6 / 0.09, rel=0.01)
    assert physics.model.id2name(physics.bind(robot.root_body).element_id, "body") == "k2/base"


def test_handles_and_observables(build_world):
    physics, robot, _ = build_world()
    robot.set_pose(physics, 0.2, 0.1, 0.5)
    assert [a.name for a in robot.actuators] == ["left_wheel_motor", "right_wheel_motor"]
    assert robot.left_wheel_joint.name == "left_wheel_joint"
    assert robot.right_wheel_joint.name == "right_wheel_joint"
    assert [s.name for s in robot.ir_sensors] == [f"ir_{i}" for i in range(8)]
    assert [s.name for s in robot.us_sensors] == [f"us_{i}" for i in range(5)]
    assert {g.name for g in robot.collision_geoms} == {
        "shell_collision",
        "front_caster",
        "rear_caster",
        "left_wheel_collision",
        "right_wheel_collision",
    }
    assert robot.mjcf_model.find("joint", "root") is None
    obs = robot.observables
    assert obs.ir_ranges(physics).shape == (8,)
    assert obs.ultrasonic_ranges(physics).shape == (5,)
    np.testing.assert_allclose(obs.pose(physics), [0.2, 0.1, 0.5], atol=1e-12)
    angles, speeds = robot.read_encoders(physics)
    np.testing.assert_allclose(obs.wheel_angles(physics), angles)
    np.testing.assert_allclose(obs.wheel_speeds(physics), speeds)


def test_attaches_to_a_composer_arena():
    arena = composer.Arena()
    robot = KheperaIV()
    arena.add_free_entity(robot)
    arena.mjcf_model.option.cone = "pyramidal"
    arena.mjcf_model.option.noslip_iterations = 0
    physics = mjcf.Physics.from_mjcf_model(arena.mjcf_model)
    robot.set_pose(physics, 1.0, 2.0, 0.25)
    np.testing.assert_allclose(robot.get_pose(physics), [1.0, 2.0, 0.25], atol=1e-12)
    assert physics.model.opt.integrator == 3  # implicitfast, from khepera_iv.xml
