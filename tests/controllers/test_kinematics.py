"""Exact-answer and invariant tests of controllers.kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.kinematics import (
    KHEPERA_WHEEL_BASE_M,
    posture_error,
    saturate_wheel_speeds,
    unicycle_from_wheel_speeds,
    unicycle_step,
    wheel_speeds_from_unicycle,
    wrap_angle,
)
from controllers.types import ObstacleView, ReferenceLike, WheelSpeeds
from tests.controllers._helpers import RefSample

L = KHEPERA_WHEEL_BASE_M


def test_eq18_round_trip_and_values():
    rng = np.random.default_rng(1)
    for v, w in rng.uniform(-1.0, 1.0, size=(200, 2)):
        ws = wheel_speeds_from_unicycle(v, 5.0 * w, L)
        assert isinstance(ws, WheelSpeeds)
        assert ws.right_mps == pytest.approx(v + L * 5.0 * w / 2.0, abs=1e-15)
        assert ws.left_mps == pytest.approx(v - L * 5.0 * w / 2.0, abs=1e-15)
        v2, w2 = unicycle_from_wheel_speeds(ws, L)
        assert v2 == pytest.approx(v, abs=1e-14)
        assert w2 == pytest.approx(5.0 * w, abs=1e-12)


def test_saturation_keeps_curvature_and_limit():
    rng = np.random.default_rng(2)
    for left, right in rng.uniform(-3.0, 3.0, size=(200, 2)):
        out = saturate_wheel_speeds(WheelSpeeds(left, right), 0.8)
        assert max(abs(out.left_mps), abs(out.right_mps)) <= 0.8 + 1e-15
        # Same ratio: the cross product of the two vectors vanishes, and no sign flips.
        assert out.left_mps * right - out.right_mps * left == pytest.approx(0.0, abs=1e-12)
        assert out.left_mps * left >= 0.0 and out.right_mps * right >= 0.0
        if max(abs(left), abs(right)) > 0.8:
            assert max(abs(out.left_mps), abs(out.right_mps)) == pytest.approx(0.8)
    assert saturate_wheel_speeds((0.3, -0.2), 0.8) == WheelSpeeds(0.3, -0.2)
    with pytest.raises(ValueError, match="max_mps"):
        saturate_wheel_speeds((0.1, 0.1), 0.0)


def test_wrap_angle_range_and_equivalence():
    assert wrap_angle(math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(3.0 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(0.0) == 0.0
    a = np.random.default_rng(3).uniform(-50.0, 50.0, size=1000)
    w = wrap_angle(a)
    assert np.all(w > -math.pi) and np.all(w <= math.pi)
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))
    assert np.allclose(w, [wrap_angle(float(x)) for x in a], atol=1e-12)


def test_posture_error_in_robot_frame():
    ref = RefSample(1.0, 2.0, 0.3, 0.1, 0.0, 0.0)
    # Robot heading +y at (1, 1.5): the reference is 0.5 m straight ahead.
    x_e, y_e, a_e = posture_error((1.0, 1.5, math.pi / 2), ref)
    assert (x_e, y_e) == pytest.approx((0.5, 0.0), abs=1e-15)
    assert a_e == pytest.approx(0.3 - math.pi / 2)
    # Robot heading +x at (1, 1.5): the reference is 0.5 m to the left.
    x_e, y_e, _ = posture_error((1.0, 1.5, 0.0), ref)
    assert (x_e, y_e) == pytest.approx((0.0, 0.5), abs=1e-15)
    # Heading error is wrapped.
    _, _, a_e = posture_error((0.0, 0.0, -3.0), RefSample(0, 0, 3.0, 0, 0, 0))
    assert a_e == pytest.approx(6.0 - 2.0 * math.pi)
    # Rotating the whole scene leaves the robot-frame error unchanged.
    rng = np.random.default_rng(4)
    for _ in range(50):
        p = rng.uniform(-1, 1, 3)
        r = rng.uniform(-1, 1, 3)
        rot = rng.uniform(-math.pi, math.pi)
        c, s = math.cos(rot), math.sin(rot)
        e1 = posture_error(p, RefSample(r[0], r[1], r[2], 0, 0, 0))
        p2 = (c * p[0] - s * p[1], s * p[0] + c * p[1], p[2] + rot)
        r2 = RefSample(c * r[0] - s * r[1], s * r[0] + c * r[1], r[2] + rot, 0, 0, 0)
        assert posture_error(p2, r2) == pytest.approx(e1, abs=1e-12)


def _rk4(pose, ws, dt, n):
    v, w = unicycle_from_wheel_speeds(ws, L)

    def f(s):
        return np.array([v * math.cos(s[2]), v * math.sin(s[2]), w])

    s = np.asarray(pose, dtype=float)
    h = dt / n
    for _ in range(n):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def test_unicycle_step_is_exact():
    rng = np.random.default_rng(5)
    for _ in range(20):
        pose = rng.uniform(-1, 1, 3)
        ws = WheelSpeeds(*rng.uniform(-0.8, 0.8, 2))
        out = unicycle_step(pose, ws, 0.5, L)
        ref = _rk4(pose, ws, 0.5, 400)
        assert np.allclose(out[:2], ref[:2], atol=1e-12)
        assert wrap_angle(float(out[2] - ref[2])) == pytest.approx(0.0, abs=1e-12)
        # Exact for constant speeds: two half steps equal one step.
        half = unicycle_step(unicycle_step(pose, ws, 0.25, L), ws, 0.25, L)
        assert np.allclose(half[:2], out[:2], atol=1e-14)
    # Straight line and turning on the spot.
    assert np.allclose(unicycle_step((0, 0, 0), (0.2, 0.2), 1.0, L), [0.2, 0.0, 0.0])
    spin = unicycle_step((0.3, 0.4, 0.0), (-0.1, 0.1), 1.0, L)
    assert np.allclose(spin, [0.3, 0.4, 0.2 / L])
    # A full circle returns to the start.
    ws = WheelSpeeds(0.1, 0.2)
    _, w = unicycle_from_wheel_speeds(ws, L)
    assert np.allclose(unicycle_step((0.1, 0.2, 0.3), ws, 2 * math.pi / w, L), [0.1, 0.2, 0.3])


def test_reference_protocol_is_structural():
    assert isinstance(RefSample(0, 0, 0, 0, 0, 0), ReferenceLike)
    assert not isinstance((0.0, 0.0, 0.0), ReferenceLike)


def test_obstacle_view_validation():
    assert ObstacleView().obstacle_xy_m is None
    with pytest.raises(ValueError, match="prefer_side"):
        ObstacleView(prefer_side=2)
    with pytest.raises(ValueError, match="d_front_m"):
        ObstacleView(d_front_m=-0.1)
    with pytest.raises(ValueError, match="obstacle_xy_m"):
        ObstacleView(obstacle_xy_m=(math.nan, 0.0))
