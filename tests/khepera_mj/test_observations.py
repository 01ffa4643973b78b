"""Every observation's value on a known state, the spec's bounds, reward and termination."""

from __future__ import annotations

import math

import numpy as np
import pytest

from khepera_mj import load, observations
from khepera_mj.navigation import Mode
from khepera_mj.task import AUTOPILOT_OFF_MODE

# The robot at (0.5, 0.5) facing +x; a known box whose face is 0.10 m ahead of the rim
# (body radius 0.07 m); the side walls 0.5 m from the centre, 0.43 m from the rim.
PROBE = """
name = "probe"
description = "A box 0.10 m ahead of the robot's rim."
[arena]
size = [2.0, 1.0]
[[known]]
box = [0.67, 0.35, 0.8, 0.65]
[start]
pose = [0.5, 0.5, {heading}]
[goal]
position = [1.5, 0.8]
[physics]
time_limit = {time_limit}
"""


def _probe(tmp_path, heading=0.0, time_limit=30.0, name="probe.toml"):
    path = tmp_path / name
    path.write_text(PROBE.format(heading=heading, time_limit=time_limit), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def probe_path(tmp_path_factory):
    return _probe(tmp_path_factory.mktemp("probe"))


@pytest.fixture(scope="module")
def probe(probe_path):
    env = load(probe_path, autopilot=True)
    return env, env.reset().observation


def test_names_and_shapes_follow_the_spec(probe):
    env, obs = probe
    described = observations.describe(env.task)
    spec = env.observation_spec()
    assert tuple(spec) == observations.NAMES == tuple(described)
    for name, info in described.items():
        assert spec[name].shape == info.shape, name
        assert np.asarray(obs[name]).dtype == info.dtype, name
        assert np.all(np.isfinite(np.asarray(obs[name], dtype=float))), name


def test_pose_goal_and_goal_vector_on_the_start_state(probe):
    _, obs = probe
    np.testing.assert_allclose(obs["pose"], [0.5, 0.5, 0.0], atol=1e-9)
    np.testing.assert_allclose(obs["pose_estimate"], obs["pose"])
    np.testing.assert_allclose(obs["goal_position_m"], [1.5, 0.8])
    np.testing.assert_allclose(obs["goal_vector_m"], [1.0, 0.3], atol=1e-9)  # ahead, left


def test_goal_vector_is_in_the_robot_frame(tmp_path):
    env = load(_probe(tmp_path, heading=math.pi / 2), autopilot=False)
    obs = env.reset().observation
    # Facing +y, the goal 1.0 m to +x and 0.3 m to +y is 0.3 m ahead and 1.0 m to the right.
    np.testing.assert_allclose(obs["goal_vector_m"], [0.3, -1.0], atol=1e-9)
    assert obs["navigator_mode"][0] == AUTOPILOT_OFF_MODE


def test_rangefinders_on_the_start_state(probe):
    env, obs = probe
    ir, ir_hit = obs["ir_ranges_m"], obs["ir_hit"]
    assert ir[0] == pytest.approx(0.10, abs=2e-3)  # ir_0 straight ahead: the box
    assert ir_hit[0]
    # ir_2 (left, 90 deg) and ir_6 (right): walls 0.43 m from the rim, beyond the IR's 0.25 m.
    for i in (2, 6):
        assert not ir_hit[i]
        assert ir[i] == env.task.robot.ir_max_range_m
    us, us_hit = obs["ultrasonic_ranges_m"], obs["ultrasonic_hit"]
    assert us_hit.all()
    assert us[2] == 0.0  # 0.10 m ahead is nearer than the 0.25 m minimum: "object near"
    assert us[0] == pytest.approx(0.43, abs=2e-3)  # -90 deg: the lower wall
    assert us[4] == pytest.approx(0.43, abs=2e-3)  # +90 deg: the upper wall
    # The rest follow the robot's raw readings: a miss (inf) is the maximum range, not a hit.
    raw_ir = env.task.robot.read_ir(env.physics)
    np.testing.assert_array_equal(ir_hit, np.isfinite(raw_ir))
    np.testing.assert_allclose(ir, np.where(np.isfinite(raw_ir), raw_ir, 0.25))


def test_a_dropped_reading_is_a_miss_at_maximum_range(probe_path):
    env = load(probe_path, overrides={"disturbances.dropout": 1.0})
    obs = env.reset().observation
    assert not obs["ir_hit"].any() and not obs["ultrasonic_hit"].any()
    np.testing.assert_array_equal(obs["ir_ranges_m"], np.full(8, 0.25))
    np.testing.assert_array_equal(obs["ultrasonic_ranges_m"], np.full(5, 2.0))


def test_reference_error_and_mode_on_the_start_state(probe):
    env, obs = probe
    task = env.task
    first = task.trajectory.sample(0.0)
    np.testing.assert_allclose(
        obs["reference_posture"],
        [first.x_m, first.y_m, first.heading_rad, first.v_mps, first.w_radps, 0.0],
    )
    # eq. 6 in the robot frame: the reference starts at the robot's centre, so only the heading
    # differs, a_e = a_r - a.
    np.testing.assert_allclose(obs["tracking_error"][:2], [0.0, 0.0], atol=1e-9)
    assert obs["tracking_error"][2] == pytest.approx(first.heading_rad)
    assert obs["navigator_mode"][0] == Mode.TRACKING


def test_wheel_speeds_are_observed_in_metres_per_second(probe_path):
    env = load(probe_path, autopilot=False, overrides={"disturbances.wheel_radius_error": 0.05})
    env.reset()
    for _ in range(50):
        timestep = env.step(np.array([-0.1, 0.1]))  # turn in place for 1 s
    # The encoders read rad/s; times the radius the robot believes (0.021 m), the commanded
    # 0.1 m/s comes back whatever the true (5 % larger) wheel.
    np.testing.assert_allclose(timestep.observation["wheel_speeds_mps"], [-0.1, 0.1], rtol=0.03)
    assert timestep.observation["navigator_mode"][0] == AUTOPILOT_OFF_MODE


def test_autopilot_observations_follow_the_navigator(probe_path):
    env = load(probe_path)
    env.reset()
    for _ in range(25):
        timestep = env.step(np.zeros(2))
    obs, task = timestep.observation, env.task
    assert obs["navigator_mode"][0] == int(task.navigator.mode)
    ref = obs["reference_posture"]
    record = task.records[-1]
    np.testing.assert_allclose(ref, record.reference)
    np.testing.assert_allclose(obs["tracking_error"], record.error)
    np.testing.assert_allclose(obs["pose"], record.pose)


def test_reward_without_the_autopilot_is_progress_along_the_path(probe_path):
    env = load(probe_path, autopilot=False)
    env.reset()
    task = env.task
    start = task.trajectory.sample(0.0)
    # Drive along the path's first heading for 1 s, then back.
    turn = start.heading_rad
    rewards = []
    for _ in range(int(abs(turn) / 0.02 / (0.2 / task.robot.wheel_base_m)) + 1):
        sign = math.copysign(1.0, turn)
        rewards.append(env.step(np.array([-0.1 * sign, 0.1 * sign])).reward)
    ahead = []
    for _ in range(50):
        ahead.append(env.step(np.array([0.1, 0.1])).reward)
    back = [env.step(np.array([-0.1, -0.1])).reward for _ in range(25)]
    assert sum(ahead) > 0.05
    assert sum(back) < -0.02
    xy = task.robot.get_pose(env.physics)[:2]
    travelled = sum(rewards) + sum(ahead) + sum(back)
    assert travelled == pytest.approx(task.trajectory.nearest_arclength(xy), abs=1e-6)


def test_contact_ends_the_episode_only_when_asked(tmp_path):
    path = _probe(tmp_path)
    for terminate in (False, True):
        env = load(path, autopilot=False, terminate_on_contact=terminate)
        env.reset()
        for _ in range(100):  # 0.3 m/s straight into the box 0.10 m ahead
            timestep = env.step(np.array([0.3, 0.3]))
            if timestep.last():
                break
        assert env.task.contact_events >= 1
        assert timestep.last() == terminate
        if terminate:
            assert timestep.discount == 0.0
            assert timestep.reward < -0.5  # the contact penalty (1 per contact)


def test_public_names_are_discoverable():
    import khepera_mj

    for name in ("load", "evaluate", "load_scenario", "builtin_names", "Mode", "NavigationTask"):
        assert name in dir(khepera_mj) and name in khepera_mj.__all__, name
        assert getattr(khepera_mj, name) is not None
