"""Sliding-mode trajectory tracker (the paper's eqs. 6-18), with the signs checked.

Posture error in the robot frame (eq. 6): ``x_e = cos(a) dx + sin(a) dy``,
``y_e = -sin(a) dx + cos(a) dy``, ``a_e = a_r - a``. Error dynamics (eq. 9):
``x_e' = w y_e - v + v_r cos(a_e)``, ``y_e' = -w x_e + v_r sin(a_e)``, ``a_e' = w_r - w``.

Switching surfaces (eq. 12, with a gain k0): ``s1 = x_e``, ``s2 = a_e + th``,
``th = arctan(k0 v_r y_e)``. Reaching law (eq. 14): ``s_i' = -k_i sat(s_i / phi_i)`` with the
boundary-layer saturation of eq. 13. Solving ``s' = -k sat(s / phi)`` for (v, w) with
``D = 1 + (k0 v_r y_e)^2`` gives the control law (corrected eq. 17)::

    w = [w_r + (k0 y_e / D) v_r' + (k0 v_r / D) v_r sin(a_e) + k2 sat(s2 / phi2)]
        / [1 + (k0 v_r / D) x_e]
    v = y_e w + v_r cos(a_e) + k1 sat(s1 / phi1)

computed w first, then v; wheel speeds from eq. 18, scaled together to the wheel limit.
On ``s = 0`` the Lyapunov function ``V = y_e^2 / 2`` (eq. 10) has
``V' = -v_r y_e sin(arctan(k0 v_r y_e)) <= 0`` for ``v_r >= 0``.

Departures from the paper (the default; ``literal_paper=True`` restores eq. 17 as printed):

1. Eq. 17 puts ``k2 sat(s2)`` inside the ``d th / d y_e`` bracket, so the reaching gain is
   multiplied by ``v_r / (1 + (v_r y_e)^2)`` and vanishes as ``v_r -> 0``; solving eq. 16 for w
   puts it outside.
2. Eq. 17 drops the divisor ``1 + (d th / d y_e) x_e`` that comes from the ``-x_e w`` term of
   ``y_e'`` in eq. 16.
3. Eq. 12 uses ``arctan(v_r y_e)`` without a gain, so the surface depends on the unit of length
   (in SI units at 0.15 m/s it is nearly flat: th ~ 0.15 y_e). The gain ``k0`` (s/m^2) fixes it.
4. Not in the paper: where ``1 + (k0 v_r / D) x_e`` would drop below ``min_divisor`` (the robot
   far ahead of the reference, x_e < 0), it is held at ``min_divisor``: the exact law is
   singular there and would reverse the sign of the heading correction. It is inactive
   whenever ``x_e >= -(1 - min_divisor) D / (k0 v_r)`` (the robot less than 33 mm ahead of
   the reference at the default gains and 0.15 m/s), and s1 brings x_e there within a few
   tenths of a second.
5. Eq. 13 compares ``s / xi`` with 1 without an absolute value; the saturation used is the
   usual ``clip(s / phi, -1, 1)``. Eq. 15's extra ``cos(a_e)`` / ``sin(a_e)`` factors on the
   reaching terms are not used by eq. 17 and are not used here either.

Literal mode (``literal_paper=True``) uses, exactly as printed,
``th = arctan(v_r y_e)`` (k0 ignored, SI units),
``w = w_r + (y_e / D0) v_r' + (v_r / D0) (v_r sin(a_e) + k2 sat(s2))``, ``D0 = 1 + (v_r y_e)^2``,
``v = y_e w + v_r cos(a_e) + k1 sat(s1)``.

Default gains (proposals of REFERENCE.md from a kinematic study with a 20 ms loop, sized for a
Khepera IV at 0.1-0.3 m/s; not the paper's, whose values are lost): ``k0 = 100 s/m^2``,
``k1 = 0.2 m/s``, ``phi1 = 0.05 m``, ``k2 = 1 rad/s``, ``phi2 = 0.1 rad``, so the boundary-layer
slopes are ``k1/phi1 = 4 1/s`` and ``k2/phi2 = 10 1/s`` (kept at or below about 15 1/s so one
20 ms period of delay does not make the loop chatter).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from controllers.kinematics import (
    KHEPERA_MAX_WHEEL_SPEED_MPS,
    KHEPERA_WHEEL_BASE_M,
    posture_error,
    saturate_wheel_speeds,
    wheel_speeds_from_unicycle,
)
from controllers.types import ReferenceLike, WheelSpeeds
from planners import validation


def sat(s: float, phi: float) -> float:
    """Boundary-layer saturation ``clip(s / phi, -1, 1)`` (eq. 13, with |s|)."""
    r = s / phi
    return 1.0 if r > 1.0 else (-1.0 if r < -1.0 else r)


@dataclass(frozen=True)
class SlidingModeParams:
    """Gains and limits of the sliding-mode tracker.

    Attributes:
        k0_s2pm2: Gain of the surface ``th = arctan(k0 v_r y_e)``, s/m^2 (k0 v_r y_e is
            dimensionless). Unused when ``literal_paper``.
        k1_mps: Reaching gain of s1 = x_e, m/s.
        phi1_m: Boundary-layer width of s1, m.
        k2_radps: Reaching gain of s2, rad/s.
        phi2_rad: Boundary-layer width of s2, rad.
        wheel_base_m: Wheel separation L, m.
        max_wheel_speed_mps: Wheel speed limit, m/s; both wheels are scaled together.
        min_divisor: Floor of ``1 + (k0 v_r / D) x_e`` (departure 4), dimensionless, in (0, 1].
        literal_paper: Use eq. 17 exactly as printed instead of the corrected law.
    """

    k0_s2pm2: float = 100.0
    k1_mps: float = 0.2
    phi1_m: float = 0.05
    k2_radps: float = 1.0
    phi2_rad: float = 0.1
    wheel_base_m: float = KHEPERA_WHEEL_BASE_M
    max_wheel_speed_mps: float = KHEPERA_MAX_WHEEL_SPEED_MPS
    min_divisor: float = 0.5
    literal_paper: bool = False

    def __post_init__(self) -> None:
        for name in (
            "k0_s2pm2",
            "k1_mps",
            "phi1_m",
            "k2_radps",
            "phi2_rad",
            "wheel_base_m",
            "max_wheel_speed_mps",
        ):
            validation.finite(name, getattr(self, name), minimum=0, exclusive_minimum=True)
        if not (0.0 < self.min_divisor <= 1.0):
            raise ValueError(f"min_divisor must be in (0, 1], got {self.min_divisor!r}")
        if not isinstance(self.literal_paper, bool):
            raise ValueError(f"literal_paper must be a bool, got {self.literal_paper!r}")


@dataclass(frozen=True)
class SlidingModeDiagnostics:
    """Internals of the last call (errors in the robot frame, eq. 6).

    Attributes:
        x_e: Along-track error, m. y_e: cross-track error, m. a_e: heading error, rad.
        s1: Surface 1 (= x_e), m. s2: surface 2, rad.
        v: Commanded speed before wheel saturation, m/s. w: commanded turn rate, rad/s.
        divisor: The w divisor ``1 + (k0 v_r / D) x_e`` after its floor (1 in literal mode).
    """

    x_e: float
    y_e: float
    a_e: float
    s1: float
    s2: float
    v: float
    w: float
    divisor: float


class SlidingModeTracker:
    """Sliding-mode trajectory tracker; call it once per control period.

    Args:
        params: Gains and limits (defaults: the corrected law with REFERENCE.md's gains).

    Attributes:
        last: ``SlidingModeDiagnostics`` of the last call, or None before the first.
    """

    def __init__(self, params: SlidingModeParams | None = None) -> None:
        self.params = params if params is not None else SlidingModeParams()
        self.last: SlidingModeDiagnostics | None = None

    def reset(self) -> None:
        """Forget the last call's diagnostics (the law itself is memoryless)."""
        self.last = None

    def __call__(self, pose: Sequence[float], reference: ReferenceLike, dt_s: float) -> WheelSpeeds:
        """Wheel speeds that drive the posture error to zero.

        Args:
            pose: Robot pose ``(x_m, y_m, heading_rad)``, world frame.
            reference: Reference sample (position, heading, v_r, w_r, v_r').
            dt_s: Control period, s (unused by the law, which is memoryless; validated).

        Returns:
            Wheel speeds, m/s, within ``max_wheel_speed_mps``.
        """
        if not (dt_s > 0.0):
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        p = self.params
        x_e, y_e, a_e = posture_error(pose, reference)
        v_r = float(reference.v_mps)
        w_r = float(reference.w_radps)
        dv_r = float(reference.dv_mps2)
        if p.literal_paper:
            q = v_r * y_e
            d0 = 1.0 + q * q
            s2 = a_e + math.atan(q)
            divisor = 1.0
            w = (
                w_r
                + (y_e / d0) * dv_r
                + (v_r / d0) * (v_r * math.sin(a_e) + p.k2_radps * sat(s2, p.phi2_rad))
            )
        else:
            q = p.k0_s2pm2 * v_r * y_e
            d = 1.0 + q * q
            s2 = a_e + math.atan(q)
            g = p.k0_s2pm2 * v_r / d  # d th / d y_e, 1/m
            divisor = max(1.0 + g * x_e, p.min_divisor)
            w = (
                w_r
                + (p.k0_s2pm2 * y_e / d) * dv_r
                + g * v_r * math.sin(a_e)
                + p.k2_radps * sat(s2, p.phi2_rad)
            ) / divisor
        s1 = x_e
        v = y_e * w + v_r * math.cos(a_e) + p.k1_mps * sat(s1, p.phi1_m)
        self.last = SlidingModeDiagnostics(x_e, y_e, a_e, s1, s2, v, w, divisor)
        return saturate_wheel_speeds(
            wheel_speeds_from_unicycle(v, w, p.wheel_base_m), p.max_wheel_speed_mps
        )
