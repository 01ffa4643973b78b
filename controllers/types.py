"""Small value types shared by the controllers and their callers.

Frames: world frame x right, y up, metres; heading measured from +x counter-clockwise, radians.
A pose is any sequence or array ``(x_m, y_m, heading_rad)`` in the world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol, runtime_checkable


class WheelSpeeds(NamedTuple):
    """Linear speeds of the wheel contact points, m/s (positive drives the robot forward)."""

    left_mps: float
    right_mps: float


@runtime_checkable
class ReferenceLike(Protocol):
    """One sample of the reference (virtual robot) the trackers follow.

    The planner's ``TrajectorySample`` satisfies this protocol; the controllers only read these
    attributes.

    Attributes:
        x_m: Reference x position, world frame, m.
        y_m: Reference y position, world frame, m.
        heading_rad: Reference heading a_r (eq. 8), from +x counter-clockwise, rad.
        v_mps: Reference linear speed v_r, m/s.
        w_radps: Reference angular speed w_r (eq. 7), rad/s.
        dv_mps2: Time derivative of v_r, m/s^2.
    """

    @property
    def x_m(self) -> float: ...

    @property
    def y_m(self) -> float: ...

    @property
    def heading_rad(self) -> float: ...

    @property
    def v_mps(self) -> float: ...

    @property
    def w_radps(self) -> float: ...

    @property
    def dv_mps2(self) -> float: ...


@dataclass(frozen=True)
class ObstacleView:
    """The decision module's summary of what the rangefinders see of the unexpected obstacle.

    Attributes:
        obstacle_xy_m: World-frame position of the nearest unexpected obstacle point, m, or None
            when no unexpected obstacle is seen.
        d_front_m: Free distance from the body's edge to the unexpected obstacle ahead, m;
            ``math.inf`` when nothing is seen there.
        d_left_m: Free distance from the body's edge to the obstacle on the left, m (or inf).
        d_right_m: Free distance from the body's edge to the obstacle on the right, m (or inf).
        prefer_side: Tie-break hint from the reference path / goal side: +1 passes the obstacle
            keeping it on the robot's right (turn left), -1 keeps it on the left (turn right),
            0 has no preference.
    """

    obstacle_xy_m: tuple[float, float] | None = None
    d_front_m: float = math.inf
    d_left_m: float = math.inf
    d_right_m: float = math.inf
    prefer_side: int = 0

    def __post_init__(self) -> None:
        if self.prefer_side not in (-1, 0, 1):
            raise ValueError(f"prefer_side must be -1, 0 or +1, got {self.prefer_side!r}")
        for name in ("d_front_m", "d_left_m", "d_right_m"):
            value = getattr(self, name)
            if math.isnan(value) or value < 0.0:
                raise ValueError(f"{name} must be >= 0 (math.inf when nothing), got {value!r}")
        xy = self.obstacle_xy_m
        if xy is not None and (len(xy) != 2 or not all(math.isfinite(c) for c in xy)):
            raise ValueError(f"obstacle_xy_m must be a finite (x, y) pair or None, got {xy!r}")
