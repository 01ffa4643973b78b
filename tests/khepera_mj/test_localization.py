"""Wheel odometry: exact dead reckoning of encoder increments, then against the MuJoCo robot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from khepera_mj.geometry import KHEPERA_IV
from khepera_mj.localization import Odometry, OdometryParams

R_M, L_M = 0.021, KHEPERA_IV.wheel_base_m


def _odometry(pose=(0.0, 0.0, 0.0), params=None) -> Odometry:
    odo = Odometry(params)
    odo.reset(pose, (0.0, 0.0))
    return odo


def test_equal_increments_drive_straight_along_the_heading():
    odo = _odometry((1.0, 2.0, math.pi / 6))
    odo.update((10.0, 10.0))  # 10 rad on both wheels = 0.21 m
    np.testing.assert_allclose(
        odo.pose, [1.0 + 0.21 * math.cos(math.pi / 6), 2.0 + 0.21 * math.sin(math.pi / 6),
                   math.pi / 6], atol=1e-12)  # fmt: skip


def test_opposite_increments_turn_on_the_spot_by_the_wheel_base():
    odo = _odometry()
    odo.update((-1.0, 1.0))
    np.testing.assert_allclose(odo.pose[:2], [0.0, 0.0], atol=1e-12)
    assert odo.pose[2] == pytest.approx(2.0 * R_M / L_M)


def test_an_arc_is_integrated_exactly_however_it_is_split():
    # One increment and the same increment in 50 pieces land on the same circle point.
    whole, pieces = _odometry(), _odometry()
    whole.update((3.0, 5.0))
    for k in range(1, 51):
        pieces.update((3.0 * k / 50, 5.0 * k / 50))
    np.testing.assert_allclose(whole.pose, pieces.pose, atol=1e-12)
    radius = L_M / 2 * (5.0 + 3.0) / (5.0 - 3.0)
    turned = (5.0 - 3.0) * R_M / L_M
    np.testing.assert_allclose(
        whole.pose, [radius * math.sin(turned), radius * (1 - math.cos(turned)), turned],
        atol=1e-12)  # fmt: skip


def test_a_believed_radius_scales_the_distance():
    odo = _odometry(params=OdometryParams(wheel_radius_m=1.02 * R_M))
    odo.update((10.0, 10.0))
    assert odo.pose[0] == pytest.approx(1.02 * 0.21)


def test_update_before_reset_and_bad_params_are_errors():
    with pytest.raises(RuntimeError, match="before reset"):
        Odometry().update((0.0, 0.0))
    with pytest.raises(ValueError, match="wheel_radius_m"):
        OdometryParams(wheel_radius_m=0.0)
    with pytest.raises(ValueError, match="wheel_base_m"):
        OdometryParams(wheel_base_m=-1.0)


def _drive(friction: float, wheels_mps, seconds: float) -> tuple[float, float, float]:
    """Open-loop wheel speeds on the tracking scenario's floor; returns (turned by the truth,
    turned by the odometry (rad), final position disagreement (m))."""
    from khepera_mj.evaluation import load  # MuJoCo only for the sim tests

    env = load("paper-tracking", autopilot=False, overrides={"physics.friction": friction})
    env.reset()
    physics, robot = env.physics, env.task.robot
    odo = Odometry()
    odo.reset(robot.get_pose(physics), robot.read_encoders(physics)[0])
    turned_truth = turned_odo = 0.0
    last_truth, last_odo = robot.get_pose(physics)[2], odo.pose[2]
    for _ in range(round(seconds / env.control_timestep())):
        env.step(np.asarray(wheels_mps, dtype=float))
        truth = robot.get_pose(physics)
        estimate = odo.update(robot.read_encoders(physics)[0])
        turned_truth += math.remainder(truth[2] - last_truth, math.tau)
        turned_odo += math.remainder(estimate[2] - last_odo, math.tau)
        last_truth, last_odo = truth[2], estimate[2]
    return turned_truth, turned_odo, float(np.hypot(*(truth[:2] - estimate[:2])))


@pytest.mark.sim
@pytest.mark.parametrize("wheels", [(-0.1, 0.1), (0.0, 0.2), (0.1, 0.2)])
def test_odometry_follows_the_simulated_robot_on_a_grippy_floor(wheels):
    # Steady arcs on the nominal floor: the encoders see what the body does, to 0.2 % of the
    # angle turned (MuJoCo's soft contacts creep a little while the wheels accelerate).
    truth, estimate, _ = _drive(1.0, wheels, 3.0)
    assert abs(truth) > 1.0
    assert truth == pytest.approx(estimate, rel=2e-3)


@pytest.mark.sim
def test_odometry_drifts_when_the_wheels_slip():
    # A hard start into a turn: on the nominal floor the odometry stays within a millimetre or
    # so; at friction 0.05 the wheels spin (2.7 m/s^2 asked, 0.5 m/s^2 of grip), the encoders
    # count turns and metres the body never made, and the estimate runs decimetres ahead.
    truth, estimate, grippy = _drive(1.0, (0.6, 0.8), 0.5)
    assert grippy < 0.003 and truth == pytest.approx(estimate, rel=5e-3)
    truth, estimate, slippery = _drive(0.05, (0.6, 0.8), 0.5)
    assert slippery > 0.1 and abs(estimate - truth) > 0.5
