"""Fuzzy wall-follower (the paper's Table II): contour-following of an unexpected obstacle.

Inputs: ``dL``, the free distance from the body's edge to the obstacle on the followed side,
and ``dF``, the free distance ahead (``ObstacleView.d_left_m`` / ``d_right_m`` and
``d_front_m``). Outputs: v and w, turned into wheel speeds by eq. 18 and scaled together to the
wheel limit. Table II (see ``controllers.rules``) is used as printed and stays the core: v is
always its Sugeno output, and so is w except where departure 3 or 4 below clips it.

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

How dF steers: ``d_front_m`` is the smallest free distance over the forward sector -45..45 deg
(the decision module's choice; the Khepera's IR sensors sit at 0 and +-45 deg). Along a wall
that sector sees the wall at about ``(r + dL) / cos(45 deg - beta) - r`` where beta is the angle
of the heading towards the wall, so dF carries the heading error and the Near/Far blend of dF
damps the approach; the equilibrium sits inside the lateral band.

Departures from the paper. Each has a switch in :class:`WallFollowerParams`;
:meth:`WallFollowerParams.paper` turns them all off. They exist because the paper's follower
assumes a dense range sensor, and the Khepera IV has eight IR rays 45 deg apart: a small
obstacle, or a box corner, between two rays is invisible to the sector minima. What each one
did to the built-in episodes when it was switched off is in ``docs/design-notes.md``.

1. Lateral block (``lateral_block_ratio = 2``, ``abeam_bearing_rad = 100 deg``). Table II has
   no rule that turns away from a too-close wall while the front is clear (cell Far/Near is
   ``Z_w``), so the table is fed ``dF = min(dF, 2 dL)``: a Near side blocks the way at 2 dL and
   the cell Near/Near = ``-B_w`` turns away. It is not applied once the obstacle point
   (departure 2) lies beyond ``abeam_bearing_rad`` on the followed side: rotating in place
   does not change dL, so with the block on for good the Near/Near cell (``Z_v``, ``-B_w``)
   would spin the robot until the obstacle left the side sector.
2. Obstacle-point fusion (``use_obstacle_point``). ``view.obstacle_xy_m`` (the decision
   module's nearest remembered unexpected hit) at bearing b (from the heading) and free
   distance g: dL = min(dL, g) when b lies 45..150 deg on the followed side, and
   dF = min(dF, g / cos b) for |b| < 90 deg, the distance the body drives straight on before
   it reaches the half-plane normal to the bearing through the point (a tangent-line model:
   exact for a wall, conservative for a corner). Without it a small round obstacle at the edge
   of the front ray makes dF jump between Near and inf, and the turn between away and towards,
   every few periods while the shield holds v at 0: the robot rocks in place.
3. Turn latch (``commit_turn``, ``release_front_m = 0.11 m``, ``min_turn_radps = 0.5``).
   dF <= ``df_min_m`` sets it, dF >= ``release_front_m`` clears it; while set, w is away from
   the followed side and at least ``min_turn_radps``. Table II's Near row never turns towards
   the followed side but its Far row's Medium and Far cells do, so with dF between df_min and
   df_max the blend can turn towards the obstacle that blocks the way, or hover at w = 0 with
   the shield holding v at 0 (the decision module's unstick rule then picks a side of its
   own). The latch never reverses the turn while the front is blocked.
4. Contact-bounded corner turn (``turn_before_contact = False``,
   ``corner_turn_limit_rad = pi``, ``contact_range_m = 0.25``). With dL Far the table turns
   towards the followed side (Far/Far = ``B_w``: the outer-corner rule). That turn is clipped
   to 0 (the cell reads ``Z_w``, straight on) (a) before the followed side has seen the
   obstacle within ``contact_range_m`` (the IR range: beyond it a reading is an ultrasonic
   echo), and (b) once the heading has turned ``corner_turn_limit_rad`` towards the followed
   side since it last did. (a): an obstacle first seen ahead, with nothing beside, would make
   the Far/Far cell turn towards the followed side, putting the obstacle on the other side,
   before dF became Near (a loop round the obstacle). (b): once an obstacle is gone (a moving
   one drove off), the cell would circle at B_v / B_w = 12 cm for ever; after pi the robot
   goes straight and the decision module can rejoin.

This module has no velocity input: a shuttle crossing the route faster than the robot can hit
it broadside whatever the follower does (the decision module's yield handles moving
obstacles).

Membership functions (the paper's Figs. 21-22 are lost; REFERENCE.md proposes dL_min about
0.04 m, dL_max about 0.08 m, dF_min about 0.08 m):

- dL: ``Near = LeftShoulder(dl_min, dl_mid)``, ``Medium = Triangle(dl_min, dl_mid, dl_max)``,
  ``Far = RightShoulder(dl_mid, dl_max)``, ``dl_mid = (dl_min + dl_max) / 2``; defaults
  ``dl_min = 0.04 m``, ``dl_max = 0.08 m``.
- dF: ``Near = LeftShoulder(df_min, df_max)``, ``Far = RightShoulder(df_min, df_max)``;
  defaults ``df_min = 0.06 m``, ``df_max = 0.16 m``.

Singletons (Figs. 23-24 lost): ``Z_v = 0``, ``S_v = 0.05 m/s``, ``B_v = 0.12 m/s`` (avoidance
cruise), ``Z_w = 0``, ``B_w = 1.0 rad/s``: the full-turn radius B_v / B_w = 12 cm matches the
path round an outer corner at the band (body radius 7 cm + about 5 cm); the breakpoints and
singletons are the ones a kinematic sweep found best for corner clearance (see
``docs/design-notes.md``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

from controllers.kinematics import (
    KHEPERA_BODY_RADIUS_M,
    KHEPERA_MAX_WHEEL_SPEED_MPS,
    KHEPERA_WHEEL_BASE_M,
    saturate_wheel_speeds,
    wheel_speeds_from_unicycle,
    wrap_angle,
)
from controllers.rules import TABLE_II, rule_tables
from controllers.sugeno import LeftShoulder, RightShoulder, SugenoSystem, Triangle
from controllers.types import ObstacleView, WheelSpeeds

_LATERAL_LO_RAD = math.radians(45.0)
_LATERAL_HI_RAD = math.radians(150.0)


@dataclass(frozen=True)
class WallFollowerParams:
    """Membership breakpoints, singletons, limits and the departures of the wall-follower.

    Attributes:
        dl_min_m: Lateral distance at or below which dL is fully Near, m.
        dl_max_m: Lateral distance at or above which dL is fully Far, m.
        df_min_m: Frontal distance at or below which dF is fully Near, m.
        df_max_m: Frontal distance at or above which dF is fully Far, m.
        small_v_mps: Singleton S_v, m/s (Z_v is 0).
        big_v_mps: Singleton B_v, m/s.
        big_w_radps: Singleton B_w, rad/s (Z_w is 0).
        lateral_block_ratio: Without an obstacle point, the table's dF is
            ``min(d_front, ratio * dL)`` (departure 1; ``math.inf`` feeds the raw d_front),
            dimensionless.
        use_obstacle_point: Fuse ``view.obstacle_xy_m`` into dL and dF (departure 2).
        body_radius_m: Body radius, m, to turn the obstacle point into a free distance.
        commit_turn: Latch the turn away from the followed side while the front is blocked
            (departure 3).
        release_front_m: The latch set at dF <= ``df_min_m`` is released at dF >= this, m.
        min_turn_radps: Smallest turn rate while latched, rad/s.
        corner_turn_limit_rad: The turn towards the followed side with dL Far (the outer-corner
            cells) is allowed for this much heading change since the followed side last saw the
            obstacle within ``dl_max_m`` (departure 4; ``math.inf`` with
            ``turn_before_contact=True`` is the paper), rad.
        turn_before_contact: Allow that turn before the followed side has ever seen the
            obstacle within ``dl_max_m`` (the paper does; the default does not).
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
    use_obstacle_point: bool = True
    abeam_bearing_rad: float = math.radians(100.0)
    body_radius_m: float = KHEPERA_BODY_RADIUS_M
    commit_turn: bool = True
    release_front_m: float = 0.11
    min_turn_radps: float = 0.5
    corner_turn_limit_rad: float = math.pi
    turn_before_contact: bool = False
    contact_range_m: float = 0.25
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
            "body_radius_m",
            "contact_range_m",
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
        if not (self.df_min_m < self.release_front_m <= self.df_max_m):
            raise ValueError(
                f"release_front_m must lie in (df_min_m, df_max_m] = ({self.df_min_m}, "
                f"{self.df_max_m}], got {self.release_front_m!r}"
            )
        if not (math.isfinite(self.min_turn_radps) and self.min_turn_radps >= 0.0):
            raise ValueError(f"min_turn_radps must be finite and >= 0, got {self.min_turn_radps!r}")
        if not (self.corner_turn_limit_rad >= 0.0):
            raise ValueError(
                f"corner_turn_limit_rad must be >= 0 (math.inf for no limit), got "
                f"{self.corner_turn_limit_rad!r}"
            )
        if not (0.5 * math.pi <= self.abeam_bearing_rad <= math.pi):
            raise ValueError(
                f"abeam_bearing_rad must lie in [pi/2, pi], got {self.abeam_bearing_rad!r}"
            )
        if self.and_op not in ("min", "prod"):
            raise ValueError(f"and_op must be 'min' or 'prod', got {self.and_op!r}")

    @classmethod
    def paper(cls, **overrides: float) -> WallFollowerParams:
        """Table II with none of the departures (raw dL and dF, no latch, no turn limit)."""
        values: dict = {
            "lateral_block_ratio": math.inf,
            "use_obstacle_point": False,
            "commit_turn": False,
            "corner_turn_limit_rad": math.inf,
            "turn_before_contact": True,
        }
        values.update(overrides)
        return cls(**values)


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
    """Internals of the last call.

    Attributes:
        side: Followed side, +1 left, -1 right.
        d_lateral_m: The table's dL (after the obstacle-point fusion), m.
        d_front_m: The table's dF (after the fusion and ``lateral_block_ratio``), m.
        v: Commanded linear speed before wheel saturation, m/s.
        w: Commanded turn rate before wheel saturation, rad/s, counter-clockwise positive.
        blocked: The turn-away latch was set (departure 3).
        contact: The followed side had ever seen the obstacle within ``dl_max_m``.
        turn_since_contact_rad: Heading change towards the followed side since it last saw the
            obstacle within ``dl_max_m``, rad (0 while it does).
    """

    side: int
    d_lateral_m: float
    d_front_m: float
    v: float
    w: float
    blocked: bool = False
    contact: bool = False
    turn_since_contact_rad: float = 0.0


class FuzzyWallFollower:
    """Table II contour-follower; keeps the followed side between ``reset()`` calls.

    Attributes:
        exit_rule: ``"path-regained"``: a contour follower hands back only once the robot is
            back on the path beyond the obstacle, as Bug2 does (read by the decision module).
        params: The ``WallFollowerParams``.
        system: The ``SugenoSystem`` of Table II.
        side: The followed side, +1 left, -1 right, 0 before one is chosen.
        last: ``WallFollowerDiagnostics`` of the last call, or None.
        exit_rule: ``"path-regained"``: a contour follower never leaves the obstacle by
            itself, so the navigator leaves the avoidance once the robot is back on the
            reference beyond the obstacle (as Bug2 does).
    """

    exit_rule: ClassVar[str] = "path-regained"

    def __init__(self, params: WallFollowerParams | None = None) -> None:
        self.params = params if params is not None else WallFollowerParams()
        self.system = table_ii_system(self.params)
        self.reset()

    def reset(self) -> None:
        """Forget the followed side, the latch, the contact memory and the diagnostics."""
        self.side = 0
        self.last: WallFollowerDiagnostics | None = None
        self._blocked = False
        self._contact = False
        self._turned_rad = 0.0
        self._prev_heading: float | None = None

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

    def table_inputs(self, pose: Sequence[float], view: ObstacleView) -> tuple[float, float]:
        """The table's ``(dF, dL)``, m, for the current side (departures 1 and 2).

        Args:
            pose: ``(x_m, y_m, heading_rad)``, world frame.
            view: The decision module's summary.

        Returns:
            ``(d_front_m, d_lateral_m)``: free distances from the body's edge, m (inf: none).
        """
        p = self.params
        d_lat = view.d_left_m if self.side > 0 else view.d_right_m
        d_front = view.d_front_m
        lateral_block = True
        if p.use_obstacle_point and view.obstacle_xy_m is not None:
            dx = float(view.obstacle_xy_m[0]) - float(pose[0])
            dy = float(view.obstacle_xy_m[1]) - float(pose[1])
            gap = max(math.hypot(dx, dy) - p.body_radius_m, 0.0)
            bearing = wrap_angle(math.atan2(dy, dx) - float(pose[2]))
            towards_side = self.side * bearing
            if _LATERAL_LO_RAD - 1e-9 <= towards_side <= _LATERAL_HI_RAD + 1e-9:
                d_lat = min(d_lat, gap)
            if abs(bearing) < 0.5 * math.pi:
                # Tangent-line model: the obstacle is the half-plane normal to the bearing;
                # driving straight on, the body touches it after gap / cos(bearing).
                d_front = min(d_front, gap / max(math.cos(bearing), 1e-9))
            # The nearest point lies behind the beam: the body is no longer closing on it.
            lateral_block = towards_side < p.abeam_bearing_rad
        if lateral_block:
            d_front = min(d_front, p.lateral_block_ratio * d_lat)
        return d_front, d_lat

    def __call__(self, pose: Sequence[float], view: ObstacleView, dt_s: float) -> WheelSpeeds:
        """Wheel speeds, m/s, that follow the obstacle's contour on the chosen side."""
        if not (dt_s > 0.0):
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        p = self.params
        heading = float(pose[2])
        turned = 0.0 if self._prev_heading is None else wrap_angle(heading - self._prev_heading)
        self._prev_heading = heading
        if self.side == 0:
            self.side = self._choose_side(pose, view)
        if self.side == 0:
            self.last = None
            return saturate_wheel_speeds(
                WheelSpeeds(p.big_v_mps, p.big_v_mps), p.max_wheel_speed_mps
            )
        d_front, d_lat = self.table_inputs(pose, view)

        # Departure 4: remember when the followed side last saw the obstacle.
        if d_lat <= p.contact_range_m:
            self._contact = True
            self._turned_rad = 0.0
        elif self._contact:
            self._turned_rad += self.side * turned
        # Departure 3: the latch, with hysteresis on dF.
        if p.commit_turn:
            if d_front <= p.df_min_m:
                self._blocked = True
            elif d_front >= p.release_front_m:
                self._blocked = False

        out = self.system.evaluate(d_front, d_lat)
        v = out["v"]
        w_table = out["w"]  # positive towards the followed side
        if d_lat > p.dl_max_m:
            allowed = self._turned_rad < p.corner_turn_limit_rad
            if not (self._contact and allowed) and not (
                p.turn_before_contact and not self._contact
            ):
                w_table = min(w_table, 0.0)
        if self._blocked:
            w_table = min(w_table, -p.min_turn_radps)
        w = self.side * w_table
        self.last = WallFollowerDiagnostics(
            self.side, d_lat, d_front, v, w, self._blocked, self._contact, self._turned_rad
        )
        return saturate_wheel_speeds(
            wheel_speeds_from_unicycle(v, w, p.wheel_base_m), p.max_wheel_speed_mps
        )
