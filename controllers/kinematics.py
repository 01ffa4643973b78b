"""Differential-drive kinematics of the Khepera IV (eqs. 1, 5, 6 and 18).

World frame: x right, y up, metres; heading from +x counter-clockwise, radians. Robot frame:
x forward, y left. Wheel speeds are the linear speeds of the wheel contact points, m/s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from controllers.types import ReferenceLike, WheelSpeeds
from planners import validation

#: Khepera IV wheel separation (track), m (K-Team libkhepera ``KH4_WHEELS_DISTANCE``).
KHEPERA_WHEEL_BASE_M = 0.1054
#: Khepera IV top wheel speed with the factory speed PID, m/s.
KHEPERA_MAX_WHEEL_SPEED_MPS = 0.8
#: Khepera IV body radius, m.
KHEPERA_BODY_RADIUS_M = 0.070


def _check_wheel_base(wheel_base_m: float) -> None:
    validation.finite("wheel_base_m", wheel_base_m, minimum=0, exclusive_minimum=True, unit="m")


def wrap_angle(a):
    """Wrap an angle (or an array of angles) to (-pi, pi].

    Args:
        a: Angle(s), rad; a float or anything numpy can broadcast.

    Returns:
        The equivalent angle(s) in (-pi, pi]; a float for a scalar input, else an ndarray.
    """
    if isinstance(a, (float, int)):
        return math.pi - (math.pi - a) % (2.0 * math.pi)
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


def wheel_speeds_from_unicycle(
    v_mps: float, w_radps: float, wheel_base_m: float = KHEPERA_WHEEL_BASE_M
) -> WheelSpeeds:
    """Wheel speeds for a body speed and turn rate (eq. 18).

    Args:
        v_mps: Forward speed of the axle midpoint, m/s.
        w_radps: Turn rate, rad/s, positive counter-clockwise.
        wheel_base_m: Wheel separation L, m.

    Returns:
        ``WheelSpeeds(v - L w / 2, v + L w / 2)``.
    """
    _check_wheel_base(wheel_base_m)
    half = 0.5 * wheel_base_m * w_radps
    return WheelSpeeds(float(v_mps - half), float(v_mps + half))


def unicycle_from_wheel_speeds(
    ws: WheelSpeeds | Sequence[float], wheel_base_m: float = KHEPERA_WHEEL_BASE_M
) -> tuple[float, float]:
    """Body speed and turn rate from wheel speeds (eq. 1).

    Args:
        ws: ``(left_mps, right_mps)``.
        wheel_base_m: Wheel separation L, m.

    Returns:
        ``(v_mps, w_radps)`` with v = (V_R + V_L) / 2 and w = (V_R - V_L) / L.
    """
    _check_wheel_base(wheel_base_m)
    left, right = float(ws[0]), float(ws[1])
    return 0.5 * (right + left), (right - left) / wheel_base_m


def saturate_wheel_speeds(ws: WheelSpeeds | Sequence[float], max_mps: float) -> WheelSpeeds:
    """Scale both wheel speeds by one factor so that neither exceeds ``max_mps`` in magnitude.

    Scaling both together keeps the commanded curvature w / v (the path's shape); clipping one
    wheel alone would bend the path.

    Args:
        ws: ``(left_mps, right_mps)``.
        max_mps: Largest allowed wheel speed magnitude, m/s (> 0).

    Returns:
        The scaled wheel speeds (unchanged when already within the limit).
    """
    if not (max_mps > 0.0):
        raise ValueError(f"max_mps must be > 0, got {max_mps!r}")
    left, right = float(ws[0]), float(ws[1])
    if math.isnan(left) or math.isnan(right):
        raise ValueError(f"wheel speeds must not be NaN, got {(left, right)!r}")
    peak = max(abs(left), abs(right))
    if peak <= max_mps:
        return WheelSpeeds(left, right)
    scale = max_mps / peak
    return WheelSpeeds(left * scale, right * scale)


def posture_error(pose: Sequence[float], reference: ReferenceLike) -> tuple[float, float, float]:
    """Posture error of the reference expressed in the robot frame (eq. 6).

    ``x_e = cos(a) dx + sin(a) dy``, ``y_e = -sin(a) dx + cos(a) dy``, ``a_e = a_r - a`` with
    ``(dx, dy) = (x_r - x, y_r - y)``.

    Args:
        pose: Robot pose ``(x_m, y_m, heading_rad)``, world frame.
        reference: Reference sample (``x_m``, ``y_m``, ``heading_rad`` are read).

    Returns:
        ``(x_e_m, y_e_m, a_e_rad)``: the reference's position ahead of (x_e) and to the left of
        (y_e) the robot, m, and the heading error wrapped to (-pi, pi], rad.
    """
    x, y, a = float(pose[0]), float(pose[1]), float(pose[2])
    dx = reference.x_m - x
    dy = reference.y_m - y
    c = math.cos(a)
    s = math.sin(a)
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(float(reference.heading_rad) - a)


def unicycle_step(
    pose: Sequence[float],
    ws: WheelSpeeds | Sequence[float],
    dt_s: float,
    wheel_base_m: float = KHEPERA_WHEEL_BASE_M,
) -> np.ndarray:
    """Integrate eq. 1 exactly over ``dt_s`` for constant wheel speeds.

    With constant v and w the robot moves on a circular arc; the chord has length
    ``v dt sinc(w dt / 2)`` and points along ``a + w dt / 2``. This form is exact and has no
    singularity at w = 0.

    Args:
        pose: Pose at the start ``(x_m, y_m, heading_rad)``, world frame.
        ws: Wheel speeds held during the step ``(left_mps, right_mps)``.
        dt_s: Step length, s (>= 0).
        wheel_base_m: Wheel separation L, m.

    Returns:
        The pose at the end, ``np.array([x_m, y_m, heading_rad])`` with heading wrapped to
        (-pi, pi].
    """
    if not (dt_s >= 0.0 and math.isfinite(dt_s)):
        raise ValueError(f"dt_s must be a finite number >= 0, got {dt_s!r}")
    v, w = unicycle_from_wheel_speeds(ws, wheel_base_m)
    x, y, a = float(pose[0]), float(pose[1]), float(pose[2])
    half_turn = 0.5 * w * dt_s
    chord = v * dt_s * (math.sin(half_turn) / half_turn if half_turn != 0.0 else 1.0)
    mid = a + half_turn
    return np.array(
        [x + chord * math.cos(mid), y + chord * math.sin(mid), wrap_angle(a + w * dt_s)]
    )
