"""Kanayama et al. (1990) tracking law, a well-known baseline (not in the paper).

Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, "A stable tracking control method for an
autonomous mobile robot", ICRA 1990::

    v = v_r cos(a_e) + Kx x_e
    w = w_r + v_r (Ky y_e + Kth sin(a_e))

with the posture error (x_e, y_e, a_e) of eq. 6. Default gains (REFERENCE.md's proposal for a
Khepera IV, tracked well in a 20 ms kinematic study): ``Kx = 2 1/s``, ``Ky = 400 1/m^2``,
``Kth = 40 1/m``; at v_r = 0.15 m/s the linearised cross-track loop is
``s^2 + v_r Kth s + v_r^2 Ky = s^2 + 6 s + 9`` (critically damped at 3 1/s).

One departure, switchable (``max_approach_rad=None`` gives the law as published): the
cross-track term ``Ky y_e`` is bounded by ``Kth sin(max_approach_rad)``. The turn rate then
vanishes at the approach angle ``a_e = -asin(Ky y_e / Kth)`` for every cross-track error, at
most ``max_approach_rad`` from the path's heading; the literal law has no such heading once
``|y_e| > Kth / Ky`` (0.1 m) and turns the robot nearly square to the path. Within
``(Kth / Ky) sin(max_approach_rad)`` of the path (87 mm by default) the two laws are the same.
It matters after an avoidance, when the path resumes behind the obstacle: a square approach
drives back into the obstacle, a 60 deg approach goes along it (``docs/design-notes.md`` has
the episode that showed it).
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


@dataclass(frozen=True)
class KanayamaParams:
    """Gains and limits of the Kanayama tracker.

    Attributes:
        kx_1ps: Along-track gain Kx, 1/s.
        ky_1pm2: Cross-track gain Ky, 1/m^2.
        kth_1pm: Heading gain Kth, 1/m.
        max_approach_rad: Largest angle, rad, at which the robot closes in on the path from
            far off (the cross-track term's bound, see the module docstring); ``None`` for the
            published law.
        wheel_base_m: Wheel separation L, m.
        max_wheel_speed_mps: Wheel speed limit, m/s; both wheels are scaled together.
    """

    kx_1ps: float = 2.0
    ky_1pm2: float = 400.0
    kth_1pm: float = 40.0
    max_approach_rad: float | None = math.radians(60.0)
    wheel_base_m: float = KHEPERA_WHEEL_BASE_M
    max_wheel_speed_mps: float = KHEPERA_MAX_WHEEL_SPEED_MPS

    def __post_init__(self) -> None:
        for name in ("kx_1ps", "ky_1pm2", "kth_1pm", "wheel_base_m", "max_wheel_speed_mps"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        angle = self.max_approach_rad
        if angle is not None and not (
            isinstance(angle, (int, float)) and 0.0 < angle <= math.pi / 2.0
        ):
            raise ValueError(f"max_approach_rad must be None or in (0, pi/2], got {angle!r}")


@dataclass(frozen=True)
class KanayamaDiagnostics:
    """Internals of the last call: posture error x_e, y_e (m), a_e (rad) of eq. 6, and the
    commanded v (m/s), w (rad/s) before wheel saturation."""

    x_e: float
    y_e: float
    a_e: float
    v: float
    w: float


class KanayamaTracker:
    """Kanayama tracker; memoryless, same call shape as the other trackers.

    Attributes:
        last: ``KanayamaDiagnostics`` of the last call, or None.
    """

    def __init__(self, params: KanayamaParams | None = None) -> None:
        self.params = params if params is not None else KanayamaParams()
        self.last: KanayamaDiagnostics | None = None

    def reset(self) -> None:
        """Forget the last call's diagnostics."""
        self.last = None

    def __call__(self, pose: Sequence[float], reference: ReferenceLike, dt_s: float) -> WheelSpeeds:
        """Wheel speeds, m/s, for robot pose ``(x_m, y_m, heading_rad)`` and a reference."""
        if not (dt_s > 0.0):
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        p = self.params
        x_e, y_e, a_e = posture_error(pose, reference)
        v_r = float(reference.v_mps)
        v = v_r * math.cos(a_e) + p.kx_1ps * x_e
        cross = p.ky_1pm2 * y_e
        if p.max_approach_rad is not None:
            bound = p.kth_1pm * math.sin(p.max_approach_rad)
            cross = min(max(cross, -bound), bound)
        w = float(reference.w_radps) + v_r * (cross + p.kth_1pm * math.sin(a_e))
        self.last = KanayamaDiagnostics(x_e, y_e, a_e, v, w)
        return saturate_wheel_speeds(
            wheel_speeds_from_unicycle(v, w, p.wheel_base_m), p.max_wheel_speed_mps
        )
