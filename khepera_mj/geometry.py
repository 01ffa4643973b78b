"""The Khepera IV's geometry as the on-line phase and the task read it: one source.

Pure numpy. The body radius and wheel base are the pure controllers' constants
(:mod:`controllers.kinematics`, which may not import this package); everything under
``khepera_mj`` reads them through :class:`RobotGeometry` (the MJCF model file keeps its own
numbers: the robot entity moves its wheels to ``wheel_base_m``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers.kinematics import KHEPERA_BODY_RADIUS_M, KHEPERA_WHEEL_BASE_M

#: Bearings of the eight IR sensors (rad, counter-clockwise from forward): every 45 deg.
IR_ANGLES_RAD = tuple(math.radians(45.0 * i) for i in range(8))
#: Bearings of the five ultrasonic sensors (rad): -90, -45, 0, 45, 90 deg.
US_ANGLES_RAD = tuple(math.radians(a) for a in (-90.0, -45.0, 0.0, 45.0, 90.0))
IR_MAX_RANGE_M = 0.25
US_MAX_RANGE_M = 2.0
#: The robot's shell (a capsule whose caps reach below the floor) collides only with geoms
#: whose ``conaffinity`` has this bit; the floor has not, walls and obstacles have
#: (:data:`OBSTACLE_CONAFFINITY`). The bit is the shell's ``contype`` in the MJCF model.
SHELL_COLLISION_BIT = 2
#: ``conaffinity`` of every wall and obstacle geom: the wheels and casters (bit 1) and the
#: shell (:data:`SHELL_COLLISION_BIT`) touch it.
OBSTACLE_CONAFFINITY = 1 | SHELL_COLLISION_BIT


def _check_positive(owner: str, name: str, value: object) -> None:
    if not (isinstance(value, float | int) and math.isfinite(value) and value > 0):
        raise ValueError(f"{owner}.{name}: expected a finite number > 0, got {value!r}")


@dataclasses.dataclass(frozen=True)
class SensorLayout:
    """Where the rangefinders sit on the robot (robot frame: x forward, y left).

    Attributes:
        ir_angles_rad: Bearing of each IR sensor's ray, counter-clockwise from forward.
        us_angles_rad: Bearing of each ultrasonic sensor's ray.
        rim_radius_m: Distance from the robot's centre to the sensors; readings are measured
            from there.
        ir_max_range_m: IR range (m); beyond it a sensor reads "no echo".
        us_max_range_m: Ultrasonic range (m).
        ir_beam_half_angle_rad: Half-angle of each IR sensor's cone (rad); 0 for one ray.
        us_beam_half_angle_rad: Half-angle of each ultrasonic sensor's cone (rad).
    """

    ir_angles_rad: tuple[float, ...] = IR_ANGLES_RAD
    us_angles_rad: tuple[float, ...] = US_ANGLES_RAD
    rim_radius_m: float = KHEPERA_BODY_RADIUS_M
    ir_max_range_m: float = IR_MAX_RANGE_M
    us_max_range_m: float = US_MAX_RANGE_M
    ir_beam_half_angle_rad: float = 0.0
    us_beam_half_angle_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("rim_radius_m", "ir_max_range_m", "us_max_range_m"):
            _check_positive("SensorLayout", name, getattr(self, name))
        for name in ("ir_beam_half_angle_rad", "us_beam_half_angle_rad"):
            value = getattr(self, name)
            if not (isinstance(value, float | int) and 0.0 <= value < math.pi / 2):
                raise ValueError(f"SensorLayout.{name}: expected in [0, pi/2), got {value!r}")

    @property
    def angles_rad(self) -> np.ndarray:
        """All ray bearings, IR first then ultrasonic."""
        return np.asarray(self.ir_angles_rad + self.us_angles_rad, dtype=float)

    @property
    def beam_half_angles_rad(self) -> np.ndarray:
        """Each sensor's cone half-angle (rad), in the order of :attr:`angles_rad`."""
        return np.array(
            [self.ir_beam_half_angle_rad] * len(self.ir_angles_rad)
            + [self.us_beam_half_angle_rad] * len(self.us_angles_rad)
        )

    @property
    def max_ranges_m(self) -> np.ndarray:
        """Each ray's maximum range (m), in the order of :attr:`angles_rad`."""
        return np.array(
            [self.ir_max_range_m] * len(self.ir_angles_rad)
            + [self.us_max_range_m] * len(self.us_angles_rad)
        )


@dataclasses.dataclass(frozen=True)
class RobotGeometry:
    """The robot's shape as far as navigation is concerned.

    Attributes:
        body_radius_m: Radius of the round body (m).
        wheel_base_m: Distance between the wheel contact points (m), to split (v, w) into wheel
            speeds.
        sensors: The rangefinders' placement.
    """

    body_radius_m: float = KHEPERA_BODY_RADIUS_M
    wheel_base_m: float = KHEPERA_WHEEL_BASE_M
    sensors: SensorLayout = SensorLayout()

    def __post_init__(self) -> None:
        for name in ("body_radius_m", "wheel_base_m"):
            _check_positive("RobotGeometry", name, getattr(self, name))
        if not isinstance(self.sensors, SensorLayout):
            raise ValueError(
                f"RobotGeometry.sensors: expected a SensorLayout, got {type(self.sensors).__name__}"
            )


#: The Khepera IV as built by :class:`khepera_mj.robot.KheperaIV` with its defaults.
KHEPERA_IV = RobotGeometry()
