"""Fuzzy wall-follower (the paper's Table II): contour-following of an unexpected obstacle.

Inputs: ``dL``, the free distance from the body's edge to the obstacle on the followed side,
and ``dF``, the free distance ahead (``ObstacleView.d_left_m`` / ``d_right_m`` and
``d_front_m``). Outputs: v and w, turned into wheel speeds by eq. 18 and scaled together to the
wheel limit. Table II (see ``controllers.rules``) is used as printed.

Side convention. Table II's angular labels are read relative to the followed side: ``+B_w``
turns *towards* the followed obstacle, ``-B_w`` away from it. With the followed side
``f = +1`` (obstacle on the robot's left) the command is ``w = +w_table`` (counter-clockwise),
with ``f = -1`` (obstacle on the right) ``w = -w_table``. Read this way the table is a
contour-follower: with the front clear it bends towards the obstacle unless already Near, with
the front blocked it turns away unless at Medium lateral distance, and when the obstacle ends
(an outer corner, dL Far) it turns round the corner.

The side is chosen at the first call after ``reset()`` that sees something, and kept until the
next ``reset()``: ``f = -view.prefer_side`` when that is non-zero (prefer_side = +1 passes the
obstacle keeping it on the right, so the right side is followed); else the side of
``view.obstacle_xy_m`` (left when its bearing is >= 0); else the side with the smaller of
``d_left_m`` / ``d_right_m``. Before any side is chosen (nothing seen) the robot drives straight
at ``big_v_mps``.

How dF steers: ``d_front_m`` is assumed to be the smallest free distance over a forward sector
about +-45 deg wide (the decision module's choice; the Khepera's IR sensors sit at 0 and
+-45 deg). Along a wall that sector sees the wall at about ``(r + dL) / cos(45 deg - beta) - r``
where beta is the angle of the heading towards the wall, so dF carries the heading error and
the Near/Far blend of dF damps the approach; the equilibrium sits inside the lateral band.

One departure (``lateral_block_ratio``, default 2; ``math.inf`` restores the paper). Table II
has no rule that turns away from a too-close wall while the front is clear (cell dF Far /
dL Near is ``Z_w``): a robot angled towards the wall closes in until the front sector sees it,
and with the Khepera's eight IR bearings that came too late at corners (contact with a 0.3 m
box in the kinematic test). The table is therefore fed ``dF = min(d_front, 2 dL)``: an obstacle
on the followed side at dL also counts as blocking the way at 2 dL, so a Near lateral distance
makes dF partly Near and the cell (Near, Near) = ``-B_w`` turns away. At the band's equilibrium
(dL about 0.05 m, 2 dL about 0.10 m) this blends with the real dF and leaves the straight-wall
behaviour nearly unchanged.

Membership functions (the paper's Figs. 21-22 are lost; REFERENCE.md proposes dL_min about
0.04 m, dL_max about 0.08 m, dF_min about 0.08 m):

- dL: ``Near = LeftShoulder(dl_min, dl_mid)``, ``Medium = Triangle(dl_min, dl_mid, dl_max)``,
  ``Far = RightShoulder(dl_mid, dl_max)``, ``dl_mid = (dl_min + dl_max) / 2``; defaults
  ``dl_min = 0.04 m``, ``dl_max = 0.08 m``.
- dF: ``Near = LeftShoulder(df_min, df_max)``, ``Far = RightShoulder(df_min, df_max)``;
  defaults ``df_min = 0.06 m``, ``df_max = 0.16 m``.

Singletons (Figs. 23-24 lost): ``Z_v = 0``, ``S_v = 0.05 m/s``, ``B_v = 0.12 m/s`` (avoidance
cruise), ``Z_w = 0``, ``B_w = 1.0 rad/s``: the full-turn radius B_v / B_w = 12 cm matches the
path round an outer corner at the band (body radius 7 cm + about 5 cm). A kinematic sweep
(B_w 1-2 rad/s, dL_min 0.03-0.04 m, dL_max 0.08-0.10 m, dF_min 0.06-0.08 m, dF_max
0.16-0.20 m) gave the largest corner clearance with these values, with either a dense ring of
rangefinders or the Khepera's eight IR bearings.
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
)
from controllers.rules import TABLE_II, rule_tables
from controllers.sugeno import LeftShoulder, RightShoulder, SugenoSystem, Triangle
from controllers.types import ObstacleView, WheelSpeeds


@dataclass(frozen=True)
class WallFollowerParams:
    """Membership breakpoints, singletons and limits of the Table II wall-follower.

    Attributes:
        dl_min_m: Lateral distance at or below which dL is fully Near, m.
        dl_max_m: Lateral distance at or above which dL is fully Far, m.
        df_min_m: Frontal distance at or below which dF is fully Near, m.
        df_max_m: Frontal distance at or above which dF is fully Far, m.
        small_v_mps: Singleton S_v, m/s (Z_v is 0).
        big_v_mps: Singleton B_v, m/s.
        big_w_radps: Singleton B_w, rad/s (Z_w is 0).
        lateral_block_ratio: The table's dF is ``min(d_front, ratio * dL)`` (beyond the
            paper; ``math.inf`` feeds the raw d_front as the paper does), dimensionless.
        and_op: ``"min"`` or ``"prod"``.
        wheel_base_m: Wheel separation L, m.
        max_wheel_speed_mps: Wheel speed limit, m/s.
    """

    dl_min_m: float = 0.04
    dl_max_m: float = 0.08
    df_min_m: float = 0.06
    df_max_m: float = 0.16
    small_v_mps: float = 0.05
    big_v_mps: float = 0.12
    big_w_radps: float = 1.0
    lateral_block_ratio: float = 2.0
    and_op: str = "min"
    wheel_base_m: float = KHEPERA_WHEEL_BASE_M
    max_wheel_speed_mps: float = KHEPERA_MAX_WHEEL_SPEED_MPS

    def __post_init__(self) -> None:
        for name in (
            "dl_min_m",
            "dl_max_m",
            "df_min_m",
            "df_max_m",
            "small_v_mps",
            "big_v_mps",
            "big_w_radps",
            "wheel_base_m",
            "max_wheel_speed_mps",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not self.dl_min_m < self.dl_max_m:
            raise ValueError(f"dl_min_m must be < dl_max_m, got {self.dl_min_m}, {self.dl_max_m}")
        if not self.df_min_m < self.df_max_m:
            raise ValueError(f"df_min_m must be < df_max_m, got {self.df_min_m}, {self.df_max_m}")
        if not self.small_v_mps < self.big_v_mps:
            raise ValueError(
                f"small_v_mps must be < big_v_mps, got {self.small_v_mps}, {self.big_v_mps}"
            )
        if not (self.lateral_block_ratio > 0.0):
            raise ValueError(
                f"lateral_block_ratio must be > 0 (math.inf to disable), got "
                f"{self.lateral_block_ratio!r}"
            )
        if self.and_op not in ("min", "prod"):
            raise ValueError(f"and_op must be 'min' or 'prod', got {self.and_op!r}")


def table_ii_system(params: WallFollowerParams) -> SugenoSystem:
    """The Sugeno system of Table II: inputs ``dF``, ``dL`` (m); outputs ``v`` (m/s), ``w``
    (rad/s, positive towards the followed side)."""
    p = params
    rows, cols, cells = rule_tables(TABLE_II)
    mid = 0.5 * (p.dl_min_m + p.dl_max_m)
    inputs = {
        "dF": {
            "Near": LeftShoulder(p.df_min_m, p.df_max_m),
            "Far": RightShoulder(p.df_min_m, p.df_max_m),
        },
        "dL": {
            "Near": LeftShoulder(p.dl_min_m, mid),
            "Medium": Triangle(p.dl_min_m, mid, p.dl_max_m),
            "Far": RightShoulder(mid, p.dl_max_m),
        },
    }
    if tuple(inputs["dF"]) != rows or tuple(inputs["dL"]) != cols:
        raise ValueError(f"Table II grid {rows} x {cols} does not match the inputs")
    singletons = {
        "v": {"Z_v": 0.0, "S_v": p.small_v_mps, "B_v": p.big_v_mps},
        "w": {"Z_w": 0.0, "B_w": p.big_w_radps},
    }
    return SugenoSystem(inputs, cells, singletons, and_op=p.and_op)


@dataclass(frozen=True)
class WallFollowerDiagnostics:
    """Internals of the last call: followed side (+1 left, -1 right), dL and the table's dF
    (after ``lateral_block_ratio``), m, and the commanded v (m/s) and w (rad/s,
    counter-clockwise positive) before wheel saturation."""

    side: int
    d_lateral_m: float
    d_front_m: float
    v: float
    w: float


class FuzzyWallFollower:
    """Table II contour-follower; keeps the followed side between ``reset()`` calls.

    Attributes:
        system: The ``SugenoSystem`` of Table II.
        side: The followed side, +1 left, -1 right, 0 before one is chosen.
        last: ``WallFollowerDiagnostics`` of the last call, or None.
    """

    def __init__(self, params: WallFollowerParams | None = None) -> None:
        self.params = params if params is not None else WallFollowerParams()
        self.system = table_ii_system(self.params)
        self.side = 0
        self.last: WallFollowerDiagnostics | None = None

    def reset(self) -> None:
        """Forget the followed side and the diagnostics."""
        self.side = 0
        self.last = None

    def _choose_side(self, pose: Sequence[float], view: ObstacleView) -> int:
        if view.prefer_side != 0:
            return -view.prefer_side
        if view.obstacle_xy_m is not None:
            dx = float(view.obstacle_xy_m[0]) - float(pose[0])
            dy = float(view.obstacle_xy_m[1]) - float(pose[1])
            a = float(pose[2])
            left = -math.sin(a) * dx + math.cos(a) * dy  # robot-frame y of the obstacle
            return 1 if left >= 0.0 else -1
        if math.isinf(view.d_left_m) and math.isinf(view.d_right_m):
            return 0
        return 1 if view.d_left_m <= view.d_right_m else -1

    def __call__(self, pose: Sequence[float], view: ObstacleView, dt_s: float) -> WheelSpeeds:
        """Wheel speeds, m/s, that follow the obstacle's contour on the chosen side."""
        if not (dt_s > 0.0):
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        p = self.params
        if self.side == 0:
            self.side = self._choose_side(pose, view)
        if self.side == 0:
            self.last = None
            return saturate_wheel_speeds(
                WheelSpeeds(p.big_v_mps, p.big_v_mps), p.max_wheel_speed_mps
            )
        d_lat = view.d_left_m if self.side > 0 else view.d_right_m
        # Beyond the paper: the followed side also blocks the way ahead (see the module doc).
        d_front = min(view.d_front_m, p.lateral_block_ratio * d_lat)
        out = self.system.evaluate(d_front, d_lat)
        v = out["v"]
        w = self.side * out["w"]
        self.last = WallFollowerDiagnostics(self.side, d_lat, d_front, v, w)
        return saturate_wheel_speeds(
            wheel_speeds_from_unicycle(v, w, p.wheel_base_m), p.max_wheel_speed_mps
        )
