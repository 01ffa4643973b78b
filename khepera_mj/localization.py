"""Wheel odometry from the encoders: where the robot believes it is when no one tells it.

Pure numpy. Integrates the paper's kinematic model (eq. 1) in closed form over each encoder
increment (an arc of constant curvature), using the wheel radius and wheel base the robot
*believes*; when a wheel slips or its radius is mis-calibrated, the estimate drifts, as on the
real robot.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from controllers.kinematics import unicycle_step
from controllers.types import WheelSpeeds
from khepera_mj.geometry import KHEPERA_IV
from planners import validation


@dataclasses.dataclass(frozen=True)
class OdometryParams:
    """What the odometry believes about the robot.

    Attributes:
        wheel_radius_m: Believed wheel radius (m); the real Khepera IV's is 0.021 m.
        wheel_base_m: Believed distance between the wheel contact points (m).
    """

    wheel_radius_m: float = 0.021
    wheel_base_m: float = KHEPERA_IV.wheel_base_m

    def __post_init__(self) -> None:
        for name in ("wheel_radius_m", "wheel_base_m"):
            validation.finite(
                name, getattr(self, name), minimum=0, exclusive_minimum=True, unit="m"
            )


class Odometry:
    """Dead reckoning from wheel encoder angles.

    Args:
        params: Believed geometry.
    """

    def __init__(self, params: OdometryParams | None = None) -> None:
        self.params = params or OdometryParams()
        self.pose = np.zeros(3)
        self._angles: tuple[float, float] | None = None  # at the last update (rad)

    def reset(self, pose: Sequence[float], wheel_angles_rad: Sequence[float]) -> None:
        """Starts from a known pose ``(x_m, y_m, heading_rad)`` and encoder angles (rad)."""
        self.pose = np.asarray(pose, dtype=float).copy()
        left, right = np.asarray(wheel_angles_rad, dtype=float).tolist()
        self._angles = (left, right)

    def update(self, wheel_angles_rad: Sequence[float]) -> np.ndarray:
        """Advances the estimate by the encoder change since the last call.

        Args:
            wheel_angles_rad: ``(left, right)`` wheel angles (rad), forward positive.

        Returns:
            The new estimated pose ``(x_m, y_m, heading_rad)``.
        """
        if self._angles is None:
            raise RuntimeError("Odometry.update called before reset")
        left, right = np.asarray(wheel_angles_rad, dtype=float).tolist()
        # Plain floats: the same IEEE operations as on two-element arrays.
        last_left, last_right = self._angles
        radius = self.params.wheel_radius_m
        d_left, d_right = (left - last_left) * radius, (right - last_right) * radius
        self._angles = (left, right)
        # Eq. 1 over one encoder increment: wheel travels per unit time, held for 1 s.
        self.pose = unicycle_step(
            self.pose, WheelSpeeds(d_left, d_right), 1.0, self.params.wheel_base_m
        )
        return self.pose
