"""Fuzzy (zero-order Takagi-Sugeno) trajectory tracker of the paper's Table I.

Inputs: ``e_p``, the distance from the robot to the reference point, m, and the orientation
error towards that point. Outputs: v and w, turned into wheel speeds by eq. 18 and scaled
together to the wheel limit. Table I (see ``controllers.rules``) is used as printed.

Sign convention. Table I gives ``+S_w`` / ``+B_w`` (a left turn, w > 0 counter-clockwise as in
eq. 1) for a *Negative* orientation error. With ``e_phi = bearing - heading`` (the reference
point's bearing minus the robot heading) a negative value means the point is on the right, and
a left turn would steer away from it. The table therefore reads the paper's own wording, "the
angle between the mobile robot orientation and its reference orientation", i.e. the table input
is ``heading - bearing = -e_phi``. ``last.e_phi_rad`` reports ``e_phi = bearing - heading``
(wrapped to (-pi, pi]); ``last.table_e_phi_rad`` is what the table saw.

Membership functions (the paper's Figs. 10-11 are lost; choices sized for a Khepera IV):

- e_p: ``Near = LeftShoulder(d_stop, d_T)``, ``Far = RightShoulder(d_stop, d_T)`` with
  ``d_stop = 5 mm``, ``d_T = 40 mm`` (REFERENCE.md: d_stop about 5 mm, d_T 30-50 mm).
- table e_phi: ``Negative = LeftShoulder(-dphi_T, -dphi_stop)``,
  ``Zero = Trapezoid(-dphi_T, -dphi_stop, dphi_stop, dphi_T)``,
  ``Positive = RightShoulder(dphi_stop, dphi_T)`` with ``dphi_stop = 3 deg``,
  ``dphi_T = 30 deg``.

Singletons (Figs. 12-13 lost): ``Z_v = 0``, ``S_v = 0.10 m/s``, ``B_v = 0.40 m/s`` (above the
fastest 0.3 m/s reference so the robot can catch up), ``Z_w = 0``, ``S_w = 0.5 rad/s``,
``B_w = 2.0 rad/s`` (wheel difference L B_w = 0.21 m/s).

This is a pursuit law: "Near" stops the robot, so behind a moving reference it settles at the
lag where the blended v equals v_r (about 20 mm at 0.15 m/s with these values), a much larger
error than the sliding-mode tracker's, as in the paper's Figs. 15 and 18.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from controllers.kinematics import (
    KHEPERA_MAX_WHEEL_SPEED_MPS,
    KHEPERA_WHEEL_BASE_M,
    saturate_wheel_speeds,
    wheel_speeds_from_unicycle,
    wrap_angle,
)
from controllers.rules import TABLE_I, rule_tables
from controllers.sugeno import LeftShoulder, RightShoulder, SugenoSystem, Trapezoid
from controllers.types import ReferenceLike, WheelSpeeds


@dataclass(frozen=True)
class FuzzyTrackerParams:
    """Membership breakpoints, singletons and limits of the Table I tracker.

    Attributes:
        d_stop_m: Stopping distance: e_p at or below it is fully Near, m.
        d_track_m: Tracking distance: e_p at or above it is fully Far, m.
        dphi_stop_rad: Orientation error at or below which it is fully Zero, rad.
        dphi_track_rad: Orientation error at or above which it is fully Negative/Positive, rad.
        small_v_mps: Singleton S_v, m/s.
        big_v_mps: Singleton B_v, m/s.
        small_w_radps: Singleton S_w, rad/s.
        big_w_radps: Singleton B_w, rad/s.
        and_op: ``"min"`` or ``"prod"``.
        wheel_base_m: Wheel separation L, m.
        max_wheel_speed_mps: Wheel speed limit, m/s.

    Z_v and Z_w are 0.
    """

    d_stop_m: float = 0.005
    d_track_m: float = 0.04
    dphi_stop_rad: float = math.radians(3.0)
    dphi_track_rad: float = math.radians(30.0)
    small_v_mps: float = 0.10
    big_v_mps: float = 0.40
    small_w_radps: float = 0.5
    big_w_radps: float = 2.0
    and_op: str = "min"
    wheel_base_m: float = KHEPERA_WHEEL_BASE_M
    max_wheel_speed_mps: float = KHEPERA_MAX_WHEEL_SPEED_MPS

    def __post_init__(self) -> None:
        for name in (
            "d_stop_m",
            "d_track_m",
            "dphi_stop_rad",
            "dphi_track_rad",
            "small_v_mps",
            "big_v_mps",
            "small_w_radps",
            "big_w_radps",
            "wheel_base_m",
            "max_wheel_speed_mps",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not self.d_stop_m < self.d_track_m:
            raise ValueError(
                f"d_stop_m must be < d_track_m, got {self.d_stop_m!r} >= {self.d_track_m!r}"
            )
        if not self.dphi_stop_rad < self.dphi_track_rad < math.pi:
            raise ValueError(
                "need dphi_stop_rad < dphi_track_rad < pi, got "
                f"{self.dphi_stop_rad!r}, {self.dphi_track_rad!r}"
            )
        if self.and_op not in ("min", "prod"):
            raise ValueError(f"and_op must be 'min' or 'prod', got {self.and_op!r}")


def table_i_system(params: FuzzyTrackerParams) -> SugenoSystem:
    """The Sugeno system of Table I with the membership functions of ``params``.

    Inputs, in order: ``e_p`` (m) and ``e_phi`` (the table's orientation error, heading minus
    bearing, rad). Outputs: ``v`` (m/s) and ``w`` (rad/s).
    """
    p = params
    rows, cols, cells = rule_tables(TABLE_I)
    inputs = {
        "e_p": {
            "Near": LeftShoulder(p.d_stop_m, p.d_track_m),
            "Far": RightShoulder(p.d_stop_m, p.d_track_m),
        },
        "e_phi": {
            "Negative": LeftShoulder(-p.dphi_track_rad, -p.dphi_stop_rad),
            "Zero": Trapezoid(
                -p.dphi_track_rad, -p.dphi_stop_rad, p.dphi_stop_rad, p.dphi_track_rad
            ),
            "Positive": RightShoulder(p.dphi_stop_rad, p.dphi_track_rad),
        },
    }
    if tuple(inputs["e_p"]) != rows or tuple(inputs["e_phi"]) != cols:
        raise ValueError(f"Table I grid {rows} x {cols} does not match the inputs")
    singletons = {
        "v": {"Z_v": 0.0, "S_v": p.small_v_mps, "B_v": p.big_v_mps},
        "w": {"Z_w": 0.0, "S_w": p.small_w_radps, "B_w": p.big_w_radps},
    }
    return SugenoSystem(inputs, cells, singletons, and_op=p.and_op)


@dataclass(frozen=True)
class FuzzyTrackerDiagnostics:
    """Internals of the last call.

    Attributes:
        e_p_m: Distance to the reference point, m.
        e_phi_rad: Bearing of the reference point minus heading, wrapped, rad.
        table_e_phi_rad: The table's input, ``-e_phi_rad``, rad.
        v: Fuzzy v before wheel saturation, m/s. w: fuzzy w, rad/s.
    """

    e_p_m: float
    e_phi_rad: float
    table_e_phi_rad: float
    v: float
    w: float


class FuzzyTracker:
    """Table I fuzzy tracker; memoryless, same call shape as the other trackers.

    Attributes:
        system: The ``SugenoSystem`` of Table I.
        last: ``FuzzyTrackerDiagnostics`` of the last call, or None.
    """

    def __init__(self, params: FuzzyTrackerParams | None = None) -> None:
        self.params = params if params is not None else FuzzyTrackerParams()
        self.system = table_i_system(self.params)
        self.last: FuzzyTrackerDiagnostics | None = None

    def reset(self) -> None:
        """Forget the last call's diagnostics."""
        self.last = None

    def __call__(self, pose: Sequence[float], reference: ReferenceLike, dt_s: float) -> WheelSpeeds:
        """Wheel speeds, m/s, towards the reference point (only its position is used)."""
        if not (dt_s > 0.0):
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        x, y, a = float(pose[0]), float(pose[1]), float(pose[2])
        dx = float(reference.x_m) - x
        dy = float(reference.y_m) - y
        e_p = math.hypot(dx, dy)
        # The bearing of a point on top of the robot is undefined: call it straight ahead.
        e_phi = wrap_angle(math.atan2(dy, dx) - a) if e_p > 0.0 else 0.0
        out = self.system.evaluate(e_p, -e_phi)
        v, w = out["v"], out["w"]
        self.last = FuzzyTrackerDiagnostics(e_p, e_phi, -e_phi, v, w)
        p = self.params
        return saturate_wheel_speeds(
            wheel_speeds_from_unicycle(v, w, p.wheel_base_m), p.max_wheel_speed_mps
        )
