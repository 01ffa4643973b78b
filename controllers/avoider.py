"""Fuzzy avoider of unexpected obstacles (the paper's Tables III and IV, eqs. 19-21).

Inputs: the distance from the robot centre to the obstacle point,
``d = sqrt((x_o - x)^2 + (y_o - y)^2)`` (eq. 19), and its bearing relative to the heading,
``phi = theta_o - a`` (eq. 20) with ``theta_o = atan2(y_o - y, x_o - x)`` (eq. 21, the
four-quadrant form of tan^-1), wrapped to (-pi, pi]. Outputs: the wheel speeds V_R (Table III)
and V_L (Table IV), used directly and scaled together to the wheel limit. An obstacle on the
left (phi > 0) gives V_L > V_R, a right turn away from it, and conversely.

Membership functions (the paper's figures are lost; choices sized for a Khepera IV, body radius
0.07 m, IR range about 0.25 m beyond the rim, i.e. about 0.32 m from the centre):

- d: five labels over the IR range, peaks ``distance_peaks_m = (0.12, 0.17, 0.22, 0.27, 0.32)``
  m from the centre: ``VS = LeftShoulder(p0, p1)``, ``S, M, L = Triangle(p_{i-1}, p_i, p_{i+1})``,
  ``VL = RightShoulder(p3, p4)``. VS is fully active 5 cm from the rim.
- phi: seven labels with peaks at -90, -60, -30, 0, 30, 60, 90 deg (REFERENCE.md's example):
  ``NB = LeftShoulder(-90, -60)``, triangles NM..PM, ``PB = RightShoulder(60, 90)`` (degrees);
  an obstacle beside or behind the robot is NB or PB.

Singletons (Fig. 26 lost): ``Z = 0``, ``S = 0.03``, ``M = 0.06``, ``B = 0.09``, ``VB = 0.12``
m/s, so the fastest wheel is at the 0.12 m/s avoidance cruise. The printed tables are used as
they are, including their three asymmetric cells (see ``controllers.rules``): with a far
obstacle dead ahead (VL, EZ) the robot veers slightly right.

Tie-break (the paper has none). With the obstacle nearly dead ahead the tables are symmetric:
at EZ both wheels get the same label, so the robot drives straight at the obstacle and stops in
front of it (VS, EZ = Z, Z). Inside the cone ``|phi| < tie_break_rad`` (15 deg) the avoider
commits to a side and feeds the tables ``phi_eff = -side * tie_break_rad``, i.e. it treats the
obstacle as if it were at the cone's edge on the side away from the turn. ``side`` (+1 = turn
left, keeping the obstacle on the right; -1 = turn right) is ``view.prefer_side`` when that is
non-zero, else away from the obstacle (``-sign(phi)``), else +1 for phi exactly 0. It is chosen
when the obstacle first enters the cone and kept (so the robot cannot dither) until the
obstacle is lost (``obstacle_xy_m is None``) or ``reset()``. Turning towards the committed side
moves the obstacle out of the cone on the other side, where the tables keep turning the same
way, so ``phi_eff`` is continuous along the manoeuvre.

No obstacle (``view.obstacle_xy_m is None``): straight ahead at ``cruise_mps``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

from controllers.kinematics import KHEPERA_MAX_WHEEL_SPEED_MPS, saturate_wheel_speeds, wrap_angle
from controllers.rules import TABLES_III_IV, rule_tables
from controllers.sugeno import (
    LeftShoulder,
    MembershipFunction,
    RightShoulder,
    SugenoSystem,
    Triangle,
)
from controllers.types import ObstacleView, WheelSpeeds

_DIST_LABELS = ("VS", "S", "M", "L", "VL")
_ANGLE_LABELS = ("NB", "NM", "NS", "EZ", "PS", "PM", "PB")


def _increasing(name: str, values: Sequence[float], n: int) -> None:
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name} must hold {n} finite values, got {values!r}")
    if not all(a < b for a, b in itertools.pairwise(values)):
        raise ValueError(f"{name} must be strictly increasing, got {values!r}")


def shouldered_partition(
    labels: Sequence[str], peaks: Sequence[float]
) -> dict[str, MembershipFunction]:
    """Strong fuzzy partition: left shoulder, triangles, right shoulder on increasing peaks."""
    mfs: dict[str, MembershipFunction] = {}
    n = len(peaks)
    for i, label in enumerate(labels):
        if i == 0:
            mfs[label] = LeftShoulder(peaks[0], peaks[1])
        elif i == n - 1:
            mfs[label] = RightShoulder(peaks[n - 2], peaks[n - 1])
        else:
            mfs[label] = Triangle(peaks[i - 1], peaks[i], peaks[i + 1])
    return mfs


@dataclass(frozen=True)
class FuzzyAvoiderParams:
    """Membership peaks, singletons and limits of the Tables III/IV avoider.

    Attributes:
        distance_peaks_m: Peaks of VS, S, M, L, VL (distance from the robot centre), m.
        angle_peaks_rad: Peaks of NB, NM, NS, EZ, PS, PM, PB, rad.
        small_mps: Singleton S, m/s (Z is 0).
        medium_mps: Singleton M, m/s.
        big_mps: Singleton B, m/s.
        very_big_mps: Singleton VB, m/s.
        cruise_mps: Straight-ahead speed when no obstacle is seen, m/s.
        tie_break_rad: Half-width of the dead-ahead cone where the tie-break applies, rad.
        and_op: ``"min"`` or ``"prod"``.
        max_wheel_speed_mps: Wheel speed limit, m/s.
    """

    distance_peaks_m: tuple[float, ...] = (0.12, 0.17, 0.22, 0.27, 0.32)
    angle_peaks_rad: tuple[float, ...] = tuple(
        math.radians(a) for a in (-90, -60, -30, 0, 30, 60, 90)
    )
    small_mps: float = 0.03
    medium_mps: float = 0.06
    big_mps: float = 0.09
    very_big_mps: float = 0.12
    cruise_mps: float = 0.12
    tie_break_rad: float = math.radians(15.0)
    and_op: str = "min"
    max_wheel_speed_mps: float = KHEPERA_MAX_WHEEL_SPEED_MPS

    def __post_init__(self) -> None:
        _increasing("distance_peaks_m", self.distance_peaks_m, 5)
        if self.distance_peaks_m[0] <= 0.0:
            raise ValueError(f"distance_peaks_m must be > 0, got {self.distance_peaks_m!r}")
        _increasing("angle_peaks_rad", self.angle_peaks_rad, 7)
        for name in (
            "small_mps",
            "medium_mps",
            "big_mps",
            "very_big_mps",
            "cruise_mps",
            "max_wheel_speed_mps",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not (self.small_mps < self.medium_mps < self.big_mps < self.very_big_mps):
            raise ValueError(
                "need small_mps < medium_mps < big_mps < very_big_mps, got "
                f"{self.small_mps}, {self.medium_mps}, {self.big_mps}, {self.very_big_mps}"
            )
        if not (0.0 <= self.tie_break_rad < math.pi / 2.0):
            raise ValueError(f"tie_break_rad must be in [0, pi/2), got {self.tie_break_rad!r}")
        if self.and_op not in ("min", "prod"):
            raise ValueError(f"and_op must be 'min' or 'prod', got {self.and_op!r}")


def tables_iii_iv_system(params: FuzzyAvoiderParams) -> SugenoSystem:
    """The Sugeno system of Tables III/IV: inputs ``d`` (m), ``phi`` (rad); outputs V_R, V_L."""
    p = params
    rows, cols, cells = rule_tables(TABLES_III_IV)
    if rows != _DIST_LABELS or cols != _ANGLE_LABELS:
        raise ValueError(f"Tables III/IV grid {rows} x {cols} is not VS..VL x NB..PB")
    inputs = {
        "d": shouldered_partition(_DIST_LABELS, p.distance_peaks_m),
        "phi": shouldered_partition(_ANGLE_LABELS, p.angle_peaks_rad),
    }
    values = {
        "Z": 0.0,
        "S": p.small_mps,
        "M": p.medium_mps,
        "B": p.big_mps,
        "VB": p.very_big_mps,
    }
    return SugenoSystem(inputs, cells, {"V_R": values, "V_L": values}, and_op=p.and_op)


@dataclass(frozen=True)
class AvoiderDiagnostics:
    """Internals of the last call: d (m), phi (rad), the tables' phi_eff (rad), the committed
    tie-break side (0 when none), and the table outputs V_L, V_R (m/s)."""

    d_m: float
    phi_rad: float
    phi_eff_rad: float
    side: int
    v_left_mps: float
    v_right_mps: float


class FuzzyAvoider:
    """Tables III/IV fuzzy avoider with a documented dead-ahead tie-break.

    Attributes:
        exit_rule: ``"clear-ahead"``: it deflects the robot, so the avoidance may end as soon
            as nothing is in the way (read by the decision module).
        system: The ``SugenoSystem`` of Tables III/IV.
        last: ``AvoiderDiagnostics`` of the last call, or None.
        exit_rule: ``"clear-ahead"``: the avoider deflects the robot past the obstacle, so the
            navigator leaves the avoidance once nothing is in the way.
    """

    exit_rule: ClassVar[str] = "clear-ahead"

    def __init__(self, params: FuzzyAvoiderParams | None = None) -> None:
        self.params = params if params is not None else FuzzyAvoiderParams()
        self.system = tables_iii_iv_system(self.params)
        self._side = 0
        self.last: AvoiderDiagnostics | None = None

    def reset(self) -> None:
        """Forget the committed tie-break side and the diagnostics."""
        self._side = 0
        self.last = None

    def __call__(self, pose: Sequence[float], view: ObstacleView, dt_s: float) -> WheelSpeeds:
        """Wheel speeds, m/s, away from ``view.obstacle_xy_m`` (straight on when None)."""
        if not (dt_s > 0.0):
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        p = self.params
        if view.obstacle_xy_m is None:
            self._side = 0
            self.last = None
            return saturate_wheel_speeds(
                WheelSpeeds(p.cruise_mps, p.cruise_mps), p.max_wheel_speed_mps
            )
        x, y, a = float(pose[0]), float(pose[1]), float(pose[2])
        dx = float(view.obstacle_xy_m[0]) - x
        dy = float(view.obstacle_xy_m[1]) - y
        d = math.hypot(dx, dy)  # eq. 19
        phi = wrap_angle(math.atan2(dy, dx) - a)  # eqs. 20-21
        phi_eff = phi
        if abs(phi) < p.tie_break_rad:
            if self._side == 0:
                if view.prefer_side != 0:
                    self._side = view.prefer_side
                else:
                    self._side = -1 if phi > 0.0 else 1
            phi_eff = -self._side * p.tie_break_rad
        out = self.system.evaluate(d, phi_eff)
        self.last = AvoiderDiagnostics(d, phi, phi_eff, self._side, out["V_L"], out["V_R"])
        return saturate_wheel_speeds(WheelSpeeds(out["V_L"], out["V_R"]), p.max_wheel_speed_mps)
