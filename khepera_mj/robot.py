"""The Khepera IV as a dm_control composer robot, built from `models/khepera_iv.xml`.

Frames: world x right, y up, z up (MuJoCo), metres, seconds, radians; heading measured from +x
counter-clockwise. Robot frame: x forward, y left; the robot's `base` frame sits on the floor
under the centre of the body. Wheel speeds are the paper's eq. (18) outputs V_L, V_R (m/s).

Readings are noise-free; a task adds noise if it wants some (see `khepera_mj.sensor_noise`).
`set_wheel_speeds` drives the true wheels; `apply_action` is the firmware's path for a command:
actuator lag, then m/s to rad/s with the wheel radius it is calibrated for.

Sensor conventions (the real sensors' limits, see models/README.md):

* IR (8, `ir_0` straight ahead, then counter-clockwise every 45 deg): distance in metres from
  the rim along the ray; `inf` ("no echo") beyond `ir_max_range_m` (0.25 m) or on a miss.
* Ultrasonic (5, `us_0`..`us_4` at -90, -45, 0, 45, 90 deg): distance in metres from the rim;
  `inf` beyond `us_max_range_m` (2.0 m) or on a miss; an object nearer than `us_min_range_m`
  (0.25 m) reads `US_OBJECT_NEAR_M` = 0.0, as K-Team's libkhepera reports it
  (`KH4_US_OBJECT_NEAR` = 0 cm; `KH4_US_NO_OBJECT_IN_RANGE` = 1000 maps to `inf`).
"""

from __future__ import annotations

import os

# MuJoCo picks its OpenGL backend when first imported: off-screen EGL unless the user chose one.
os.environ.setdefault("MUJOCO_GL", "egl")

import dataclasses
import functools
import math
from typing import NamedTuple

import mujoco
import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable

from khepera_mj.assets import robot_xml_path
from khepera_mj.geometry import IR_ANGLES_RAD as IR_ANGLES_RAD  # re-exported: sensor layout
from khepera_mj.geometry import IR_MAX_RANGE_M, KHEPERA_IV, US_MAX_RANGE_M
from khepera_mj.geometry import US_ANGLES_RAD as US_ANGLES_RAD
from planners import validation

WHEEL_RADIUS_M = 0.021
WHEEL_BASE_M = KHEPERA_IV.wheel_base_m
BODY_RADIUS_M = KHEPERA_IV.body_radius_m
WHEEL_HALF_WIDTH_M = 0.0015
# 1.0 m/s open loop with the 0.021 m wheel (Webots' maxVelocity 47.61 rad/s).
MAX_WHEEL_SPEED_RADPS = 1.0 / WHEEL_RADIUS_M
# Tuned so a full-speed step accelerates the robot at about 2.74 m/s^2 (Webots' motor
# acceleration 130.45 rad/s^2 times 0.021 m) on the nominal floor; see models/README.md.
MAX_WHEEL_TORQUE_NM = 0.0171
# The acceleration that torque limit was tuned to (m/s^2): Webots' 130.45 rad/s^2 x 0.021 m.
MODELLED_ACCELERATION_MPS2 = 130.45 * WHEEL_RADIUS_M
US_MIN_RANGE_M = 0.25
US_OBJECT_NEAR_M = 0.0
ENCODER_TICKS_PER_REV = 19456
#: Half-angle of each IR sensor's cone, modelled by two extra rays (proposal: the datasheet
#: gives no figure; 15 deg closes the gaps between the eight axes 45 deg apart within 0.2 m).
IR_BEAM_HALF_ANGLE_RAD = math.radians(15.0)
#: Half-angle of the extra ultrasonic rays (the -6 dB cone is about 42 deg: REFERENCE.md).
US_BEAM_HALF_ANGLE_RAD = math.radians(20.0)

_SIDES = ("left", "right")
_XBODY = mujoco.mjtObj.mjOBJ_XBODY
# Below this rolling speed (m/s) the slip ratio is undefined and reads nan.
_SLIP_MIN_ROLLING_MPS = 1e-6


@dataclasses.dataclass(frozen=True)
class _Handles:
    """Indices of the robot's elements in one compiled model, looked up by name once.

    The hot per-step reads (pose, rangefinders, encoders, slip) go straight to MjData's arrays
    through these, because a `physics.bind` look-up per read costs more than the read itself.
    """

    model: object  # the MjModel these indices belong to
    root_body_id: int
    wheel_body_ids: np.ndarray
    wheel_dof_adr: np.ndarray
    actuator_ids: np.ndarray
    ir_adr: np.ndarray
    us_adr: np.ndarray
    encoder_pos_adr: np.ndarray
    encoder_vel_adr: np.ndarray
    linvel_adr: int
    angvel_adr: int
    #: The IR then the ultrasonic rays' addresses, and each sensor's rays as positions among
    #: its kind's (8 IR groups, 5 ultrasonic ones), for the plain-float reads.
    range_adr: np.ndarray
    ir_rays: tuple[tuple[int, ...], ...]
    us_rays: tuple[tuple[int, ...], ...]
    #: The encoders' angle then speed addresses (left, right each).
    encoder_adr: np.ndarray
    #: The root body then the two wheel bodies (for the slip).
    slip_body_ids: np.ndarray


class RobotState(NamedTuple):
    """What :meth:`KheperaIV.read_state` reads: the robot's state after a physics step.

    Attributes:
        pose: ``(x m, y m, heading rad)``, as :meth:`KheperaIV.get_pose`.
        wheel_angles_rad: Encoder angles (left, right), as :meth:`KheperaIV.read_encoders`...
        wheel_speeds_radps: ...and the encoder rates (rad/s).
        forward_mps: Speed along the heading (m/s), as :meth:`KheperaIV.get_velocity`.
        slip: Each wheel's slip ratio, as :meth:`KheperaIV.wheel_slip`.
    """

    pose: np.ndarray
    wheel_angles_rad: np.ndarray
    wheel_speeds_radps: np.ndarray
    forward_mps: float
    slip: np.ndarray


def _check_range(name: str, value: float, low: float, high: float) -> float:
    return validation.finite(name, value, minimum=low, maximum=high)


def _check_positive(name: str, value: float) -> float:
    return validation.finite(name, value, minimum=0, exclusive_minimum=True)


def _two_finite(action) -> tuple[float, float]:
    """``action`` as two finite floats (m/s), or a one-line ValueError naming it."""
    try:
        if isinstance(action, tuple) and len(action) == 2:
            left, right = float(action[0]), float(action[1])
        else:
            command = np.asarray(action, dtype=float)
            if command.shape != (2,):
                raise ValueError
            left, right = float(command[0]), float(command[1])
    except (TypeError, ValueError):
        left = right = math.nan
    if not (math.isfinite(left) and math.isfinite(right)):
        raise ValueError(f"action: expected 2 finite wheel speeds (m/s), got {action!r}")
    return left, right


class KheperaIVObservables(composer.Observables):
    """Observables of :class:`KheperaIV` (all disabled until a task enables them)."""

    @composer.observable
    def ir_ranges(self):
        """IR distances from the rim (m), shape (8,), `inf` for no echo."""
        return observable.Generic(self._entity.read_ir)

    @composer.observable
    def ultrasonic_ranges(self):
        """Ultrasonic distances from the rim (m), shape (5,); see the module docstring."""
        return observable.Generic(self._entity.read_ultrasonic)

    @composer.observable
    def wheel_angles(self):
        """Wheel encoder angles (rad), (left, right)."""
        return observable.MJCFFeature("sensordata", self._entity.encoder_pos_sensors)

    @composer.observable
    def wheel_speeds(self):
        """Wheel encoder speeds (rad/s), (left, right)."""
        return observable.MJCFFeature("sensordata", self._entity.encoder_vel_sensors)

    @composer.observable
    def pose(self):
        """Planar pose (x m, y m, heading rad) in the world frame."""
        return observable.Generic(self._entity.get_pose)

    @property
    def proprioception(self):
        return [self.wheel_angles, self.wheel_speeds]

    @property
    def kinematic_sensors(self):
        return [self.pose]


class KheperaIV(composer.Robot):
    """K-Team Khepera IV: differential drive, 8 IR and 5 ultrasonic rangefinders, encoders.

    `get_pose` and `get_velocity` are planar here ((x, y, heading) and (forward speed, yaw
    rate)), unlike `composer.Entity`'s 3-D versions; those stay available as `get_pose_3d`
    and `composer.Entity.get_velocity(robot, physics)`, and `set_pose` / `shift_pose` accept
    composer's forms too.

    Attach it with `arena.add_free_entity(robot)` (or `arena.attach(robot)` followed by
    `frame.add("freejoint")`). The file's own `root` free joint is removed in `_build`,
    because dm_control allows a free joint only on a child of the world body.

    Construction arguments (passed to `_build`):
        name: Model name, also the prefix of every element once attached.
        wheel_radius_m: Wheel radius (m), 0.005 to 0.029 (the wheel must fit in the 0.058 m
            high shell). Moves the hinges to z = radius, so the base stays on the floor.
        wheel_base_m: Distance between the wheel contact points (m), 0.02 to 0.137 (the wheels
            must stay inside the 0.070 m body radius).
        max_wheel_speed_radps: Motor top speed (rad/s), the actuators' control range.
        max_wheel_torque_nm: Motor torque limit (N m), the actuators' force range.
        ir_max_range_m: IR readings beyond this (m) are "no echo".
        us_min_range_m: Ultrasonic readings below this (m) read `US_OBJECT_NEAR_M`.
        us_max_range_m: Ultrasonic readings beyond this (m) are "no echo".
        ir_beam_half_angle_rad: 0 (default) models each IR sensor as one ray on its axis;
            above 0, as three rays (axis and +-this angle) reading the nearest echo, a cone
            like the real emitter's (`IR_BEAM_HALF_ANGLE_RAD` is a proposal), 0 to 22.5 deg.
        us_beam_half_angle_rad: The same for the ultrasonic transducers, 0 to 45 deg.
        actuator_lag_s: Time constant of the first-order lag `apply_action` puts between a
            command and the motors (s), >= 0; 0 applies each command at once.
        calibrated_wheel_radius_m: The wheel radius the firmware turns m/s commands into
            rad/s with in `apply_action` (m), > 0; defaults to `wheel_radius_m`. The robot
            then drives `wheel_radius_m / calibrated_wheel_radius_m` times as fast as asked.
        payload_kg: Mass of a payload on top of the shell (kg), >= 0; 0 adds none.

    Raises:
        ValueError: naming the construction parameter that is out of range.
    """

    def _build(
        self,
        name: str = "khepera_iv",
        wheel_radius_m: float = WHEEL_RADIUS_M,
        wheel_base_m: float = WHEEL_BASE_M,
        max_wheel_speed_radps: float = MAX_WHEEL_SPEED_RADPS,
        max_wheel_torque_nm: float = MAX_WHEEL_TORQUE_NM,
        ir_max_range_m: float = IR_MAX_RANGE_M,
        us_min_range_m: float = US_MIN_RANGE_M,
        us_max_range_m: float = US_MAX_RANGE_M,
        ir_beam_half_angle_rad: float = 0.0,
        us_beam_half_angle_rad: float = 0.0,
        actuator_lag_s: float = 0.0,
        calibrated_wheel_radius_m: float | None = None,
        payload_kg: float = 0.0,
    ) -> None:
        if not isinstance(name, str) or not name or "/" in name:
            raise ValueError(f"name: expected a non-empty string without '/', got {name!r}")
        self.wheel_radius_m = _check_range("wheel_radius_m", wheel_radius_m, 0.005, 0.029)
        self.wheel_base_m = _check_range("wheel_base_m", wheel_base_m, 0.02, 0.137)
        self.max_wheel_speed_radps = _check_positive("max_wheel_speed_radps", max_wheel_speed_radps)
        self.max_wheel_torque_nm = _check_positive("max_wheel_torque_nm", max_wheel_torque_nm)
        self.ir_max_range_m = _check_positive("ir_max_range_m", ir_max_range_m)
        self.us_min_range_m = _check_positive("us_min_range_m", us_min_range_m)
        self.us_max_range_m = _check_positive("us_max_range_m", us_max_range_m)
        if self.us_max_range_m <= self.us_min_range_m:
            raise ValueError(
                f"us_max_range_m: expected > us_min_range_m ({self.us_min_range_m}), "
                f"got {self.us_max_range_m!r}"
            )
        self.body_radius_m = BODY_RADIUS_M
        self.actuator_lag_s = _check_range("actuator_lag_s", actuator_lag_s, 0.0, math.inf)
        self.calibrated_wheel_radius_m = (
            self.wheel_radius_m
            if calibrated_wheel_radius_m is None
            else _check_positive("calibrated_wheel_radius_m", calibrated_wheel_radius_m)
        )
        self.payload_kg = _check_range("payload_kg", payload_kg, 0.0, math.inf)
        self._applied_mps = (0.0, 0.0)
        self._slip_velocity = np.zeros(6)  # wheel_slip's buffer for mj_objectVelocity

        self._mjcf_root = mjcf.from_path(str(robot_xml_path()))
        self._mjcf_root.model = name
        self._mjcf_root.find("joint", "root").remove()

        r, half_track = self.wheel_radius_m, self.wheel_base_m / 2.0
        for side, sign in zip(_SIDES, (1.0, -1.0), strict=True):
            self._mjcf_root.find("body", f"{side}_wheel").pos = [0.0, sign * half_track, r]
            self._mjcf_root.find("geom", f"{side}_wheel_collision").size = [
                r,
                r,
                WHEEL_HALF_WIDTH_M,
            ]
            self._mjcf_root.find("geom", f"{side}_wheel_visual").size = [r, WHEEL_HALF_WIDTH_M]
        for actuator in self.actuators:
            actuator.ctrlrange = [-self.max_wheel_speed_radps, self.max_wheel_speed_radps]
            actuator.forcerange = [-self.max_wheel_torque_nm, self.max_wheel_torque_nm]
        self.ir_beam_half_angle_rad = _check_range(
            "ir_beam_half_angle_rad", ir_beam_half_angle_rad, 0.0, math.radians(22.5)
        )
        self.us_beam_half_angle_rad = _check_range(
            "us_beam_half_angle_rad", us_beam_half_angle_rad, 0.0, math.radians(45.0)
        )
        if self.ir_beam_half_angle_rad > 0:
            self._add_beam_rays("ir", 8, self.ir_beam_half_angle_rad)
        if self.us_beam_half_angle_rad > 0:
            self._add_beam_rays("us", 5, self.us_beam_half_angle_rad)
        if self.payload_kg > 0:
            # A body of its own, fixed to the base: the base's explicit <inertial> makes MuJoCo
            # ignore the mass of geoms attached to the base itself.
            payload = self._mjcf_root.find("body", "base").add(
                "body", name="payload", pos=(0.0, 0.0, 0.069)
            )
            payload.add(
                "geom",
                name="payload",
                type="cylinder",
                size=(0.045, 0.01),
                mass=self.payload_kg,
                contype=0,
                conaffinity=0,
                rgba=(0.8, 0.7, 0.2, 1.0),
            )

    def _add_beam_rays(self, kind: str, count: int, half_angle_rad: float) -> None:
        """Adds two more rays per sensor at +-half_angle about its axis (the sensor's cone).

        A MuJoCo rangefinder is a single ray; the real sensors see a cone, so an obstacle
        between two of the eight IR axes (45 deg apart) would otherwise go unseen. Each sensor
        reads the nearest of its three rays (see :meth:`read_ir`).
        """
        for i in range(count):
            site = self._mjcf_root.find("site", f"{kind}_{i}_site")
            axis = np.asarray(site.zaxis, dtype=float)
            heading = math.atan2(axis[1], axis[0])
            for suffix, sign in (("ccw", 1.0), ("cw", -1.0)):
                angle = heading + sign * half_angle_rad
                beam = site.parent.add(
                    "site",
                    name=f"{kind}_{i}_{suffix}_site",
                    dclass=site.dclass,
                    pos=site.pos,
                    zaxis=[math.cos(angle), math.sin(angle), 0.0],
                )
                self._mjcf_root.sensor.add("rangefinder", name=f"{kind}_{i}_{suffix}", site=beam)

    def _build_observables(self) -> KheperaIVObservables:
        return KheperaIVObservables(self)

    @property
    def mjcf_model(self):
        return self._mjcf_root

    @property
    def max_wheel_speed_mps(self) -> float:
        """Top linear wheel speed (m/s): motor top speed times wheel radius."""
        return self.max_wheel_speed_radps * self.wheel_radius_m

    # -- Cached element handles (read them through `physics.bind`). ----------------------------

    def _find(self, namespace: str, names) -> list:
        return [self._mjcf_root.find(namespace, n) for n in names]

    @functools.cached_property
    def actuators(self) -> list:
        """Velocity actuators (left, right); control in rad/s."""
        return self._find("actuator", (f"{s}_wheel_motor" for s in _SIDES))

    @functools.cached_property
    def root_body(self):
        """The `base` body (frame on the floor under the body's centre)."""
        return self._mjcf_root.find("body", "base")

    @functools.cached_property
    def wheel_joints(self) -> list:
        """Wheel hinges (left, right); positive rotation drives the robot forward."""
        return self._find("joint", (f"{s}_wheel_joint" for s in _SIDES))

    @functools.cached_property
    def left_wheel_joint(self):
        return self.wheel_joints[0]

    @functools.cached_property
    def right_wheel_joint(self):
        return self.wheel_joints[1]

    @functools.cached_property
    def wheel_bodies(self) -> list:
        return self._find("body", (f"{s}_wheel" for s in _SIDES))

    @functools.cached_property
    def ir_sensors(self) -> list:
        """Rangefinders `ir_0`..`ir_7`."""
        return self._find("sensor", (f"ir_{i}" for i in range(8)))

    @functools.cached_property
    def us_sensors(self) -> list:
        """Rangefinders `us_0`..`us_4`."""
        return self._find("sensor", (f"us_{i}" for i in range(5)))

    @functools.cached_property
    def ir_beam_sensors(self) -> list:
        """Every IR ray, ordered (ir_0, ir_0_ccw, ir_0_cw, ir_1, ...): 1 or 3 per sensor."""
        suffixes = ("", "_ccw", "_cw") if self.ir_beam_half_angle_rad > 0 else ("",)
        return self._find("sensor", (f"ir_{i}{s}" for i in range(8) for s in suffixes))

    @functools.cached_property
    def us_beam_sensors(self) -> list:
        """Every ultrasonic ray, ordered as :attr:`ir_beam_sensors`: 1 or 3 per sensor."""
        suffixes = ("", "_ccw", "_cw") if self.us_beam_half_angle_rad > 0 else ("",)
        return self._find("sensor", (f"us_{i}{s}" for i in range(5) for s in suffixes))

    @functools.cached_property
    def encoder_pos_sensors(self) -> list:
        """Joint-position sensors of the wheels (left, right), rad."""
        return self._find("sensor", (f"{s}_wheel_encoder" for s in _SIDES))

    @functools.cached_property
    def encoder_vel_sensors(self) -> list:
        """Joint-velocity sensors of the wheels (left, right), rad/s."""
        return self._find("sensor", (f"{s}_wheel_encoder_vel" for s in _SIDES))

    @functools.cached_property
    def wheel_geoms(self) -> list:
        """Collision geoms of the wheels (left, right)."""
        return self._find("geom", (f"{s}_wheel_collision" for s in _SIDES))

    @functools.cached_property
    def body_geoms(self) -> list:
        """Collision geoms fixed to the base: the shell and the two casters."""
        return self._find("geom", ("shell_collision", "front_caster", "rear_caster"))

    @functools.cached_property
    def collision_geoms(self) -> list:
        """Every collision geom of the robot: `body_geoms` then `wheel_geoms`."""
        return self.body_geoms + self.wheel_geoms

    @functools.cached_property
    def _velocity_sensors(self) -> tuple:
        return (
            self._mjcf_root.find("sensor", "base_linvel"),
            self._mjcf_root.find("sensor", "base_angvel"),
        )

    def _handles(self, physics) -> _Handles:
        """The element indices for `physics`'s model, looked up through `physics.bind` once."""
        cached = getattr(self, "_handles_cache", None)
        if cached is not None and cached.model is physics.model.ptr:
            return cached
        linvel, angvel = self._velocity_sensors
        root_body_id = int(physics.bind(self.root_body).element_id)
        wheel_body_ids = np.array(physics.bind(self.wheel_bodies).element_id)
        ir_adr = np.array(physics.bind(self.ir_beam_sensors).adr)
        us_adr = np.array(physics.bind(self.us_beam_sensors).adr)
        encoder_pos_adr = np.array(physics.bind(self.encoder_pos_sensors).adr)
        encoder_vel_adr = np.array(physics.bind(self.encoder_vel_sensors).adr)
        positions = np.arange(max(len(ir_adr), len(us_adr)))
        handles = _Handles(
            model=physics.model.ptr,
            root_body_id=root_body_id,
            wheel_body_ids=wheel_body_ids,
            wheel_dof_adr=np.array(physics.bind(self.wheel_joints).dofadr),
            actuator_ids=np.array(physics.bind(self.actuators).element_id),
            ir_adr=ir_adr,
            us_adr=us_adr,
            encoder_pos_adr=encoder_pos_adr,
            encoder_vel_adr=encoder_vel_adr,
            linvel_adr=int(physics.bind(linvel).adr),
            angvel_adr=int(physics.bind(angvel).adr),
            range_adr=np.concatenate((ir_adr, us_adr)),
            ir_rays=tuple(map(tuple, positions[: len(ir_adr)].reshape(8, -1).tolist())),
            us_rays=tuple(map(tuple, positions[: len(us_adr)].reshape(5, -1).tolist())),
            encoder_adr=np.concatenate((encoder_pos_adr, encoder_vel_adr)),
            slip_body_ids=np.array([root_body_id, *wheel_body_ids.tolist()], dtype=np.intp),
        )
        self._handles_cache = handles
        return handles

    # -- Commands. ------------------------------------------------------------------------------

    def set_wheel_speeds(self, physics, v_left_mps: float, v_right_mps: float) -> None:
        """Sets the wheel speed commands (eq. 18's V_L, V_R) in m/s.

        Converts to rad/s with the wheel radius and clips to the motor's top speed.

        Raises:
            ValueError: If a speed is not finite.
        """
        left, right = float(v_left_mps), float(v_right_mps)
        if not (math.isfinite(left) and math.isfinite(right)):
            speeds = np.array([left, right])
            raise ValueError(f"v_left_mps, v_right_mps: expected finite, got {speeds!r}")
        limit, radius = self.max_wheel_speed_radps, self.wheel_radius_m
        ctrl = physics.data.ptr.ctrl
        left_id, right_id = self._handles(physics).actuator_ids.tolist()
        # Plain floats: the same IEEE divisions and clips as the array form.
        ctrl[left_id] = min(max(left / radius, -limit), limit)
        ctrl[right_id] = min(max(right / radius, -limit), limit)

    def apply_action(self, physics, action, random_state, *, period_s: float) -> None:
        """The robot's action path, once per control period: (V_L, V_R) m/s to the motors.

        The applied speed moves `period_s / (actuator_lag_s + period_s)` of the way to the
        command (a first-order lag), then becomes rad/s with `calibrated_wheel_radius_m`,
        clipped to the motor's top speed.

        Args:
            physics: The physics.
            action: (V_L, V_R), the wheel speeds asked for (m/s).
            random_state: Unused (the signature of dm_control's `Walker.apply_action`).
            period_s: Time since the previous command (s), > 0: the control period.

        Raises:
            ValueError: If the action is not two finite numbers or `period_s` is not > 0.
        """
        del random_state
        left, right = _two_finite(action)
        if type(period_s) is not float or not (0.0 < period_s < math.inf):
            period_s = _check_positive("period_s", period_s)
        tau = self.actuator_lag_s
        alpha = 1.0 if tau <= 0 else period_s / (tau + period_s)
        # An update even without a lag, scaled to the true radius that set_wheel_speeds
        # divides by: the arithmetic the golden runs were recorded with, to the last bit
        # (in plain floats: the same IEEE operations as the two-element arrays it was).
        a_left, a_right = self._applied_mps
        a_left = a_left + alpha * (left - a_left)
        a_right = a_right + alpha * (right - a_right)
        self._applied_mps = (a_left, a_right)
        scale = self.wheel_radius_m / self.calibrated_wheel_radius_m
        self.set_wheel_speeds(physics, a_left * scale, a_right * scale)

    @property
    def applied_wheel_speeds_mps(self) -> np.ndarray:
        """The wheel speeds (V_L, V_R, m/s) the lag let through at the last `apply_action`."""
        return np.array(self._applied_mps, dtype=float)

    def initialize_episode(self, physics, random_state) -> None:
        """Every episode starts with the lag at rest (composer calls this after a reset)."""
        del physics, random_state
        self._applied_mps = (0.0, 0.0)

    # -- Pose. ----------------------------------------------------------------------------------

    def set_pose(
        self,
        physics,
        x_m=None,
        y_m=None,
        heading_rad=None,
        *,
        position=None,
        quaternion=None,
    ) -> None:
        """Places the robot at rest at (x_m, y_m) with heading `heading_rad` (world frame).

        Writes the attachment frame's free joint through `physics.bind` (base on the floor,
        z = 0, level), zeroes its velocity and the wheels' velocities, then runs
        `physics.forward()` so poses and sensor readings match the new state.

        dm_control's own form, `set_pose(physics, position, quaternion)` (positional arrays, or
        the `position=` / `quaternion=` keywords), is passed to `composer.Entity.set_pose`
        unchanged, so composer's `shift_pose` and initializers keep working.

        Raises:
            RuntimeError: If the robot is not attached with a free joint.
            ValueError: If x_m, y_m or heading_rad is missing or not finite.
        """
        if np.ndim(x_m) > 0:  # composer's positional form: (physics, position, quaternion)
            position, quaternion = x_m, y_m
        if position is not None or quaternion is not None:
            super().set_pose(physics, position=position, quaternion=quaternion)
            return
        values = np.array(
            [np.nan if v is None else v for v in (x_m, y_m, heading_rad)], dtype=float
        )
        if not np.all(np.isfinite(values)):
            raise ValueError(f"x_m, y_m, heading_rad: expected finite numbers, got {values!r}")
        joint = mjcf.get_frame_freejoint(self._mjcf_root)
        if joint is None:
            raise RuntimeError(
                "set_pose: the robot has no free joint; attach it with arena.add_free_entity()"
            )
        x, y, heading = values
        bound = physics.bind(joint)
        bound.qpos = [x, y, 0.0, math.cos(heading / 2.0), 0.0, 0.0, math.sin(heading / 2.0)]
        bound.qvel = np.zeros(6)
        physics.bind(self.wheel_joints).qvel = np.zeros(2)
        physics.forward()

    def get_pose_3d(self, physics) -> tuple[np.ndarray, np.ndarray]:
        """Returns composer's pose: (position (3,), quaternion w, x, y, z (4,)), world frame."""
        return super().get_pose(physics)

    def shift_pose(self, physics, position=None, quaternion=None, rotate_velocity=False):
        """composer's `shift_pose`, reading the 3-D pose (this class's `get_pose` is planar)."""
        current_position, current_quaternion = self.get_pose_3d(physics)
        new_position, new_quaternion = None, None
        if position is not None:
            new_position = current_position + np.asarray(position, dtype=float)
        if quaternion is not None:
            quaternion = np.asarray(quaternion, dtype=float)
            new_quaternion = np.zeros(4)
            mujoco.mju_mulQuat(new_quaternion, quaternion, np.asarray(current_quaternion))
            joint = mjcf.get_frame_freejoint(self._mjcf_root)
            if joint is not None and rotate_velocity:
                rotated = np.zeros(3)
                mujoco.mju_rotVecQuat(rotated, np.array(physics.bind(joint).qvel[:3]), quaternion)
                self.set_velocity(physics, rotated)
        super().set_pose(physics, position=new_position, quaternion=new_quaternion)

    def get_pose(self, physics) -> np.ndarray:
        """Returns (x m, y m, heading rad) of the base frame in the world; heading in (-pi, pi]."""
        data, body = physics.data.ptr, self._handles(physics).root_body_id
        x, y, _ = data.xpos[body].tolist()
        m0, _, _, m3 = data.xmat[body, :4].tolist()
        return np.array([x, y, math.atan2(m3, m0)])

    def get_xy(self, physics) -> tuple[float, float]:
        """Returns (x m, y m) of the base frame in the world: :meth:`get_pose`'s first two."""
        x, y, _ = physics.data.ptr.xpos[self._handles(physics).root_body_id].tolist()
        return x, y

    def get_velocity(self, physics, heading_rad: float | None = None) -> tuple[float, float]:
        """Returns (forward speed m/s along the heading, yaw rate rad/s), world frame.

        Args:
            physics: The physics.
            heading_rad: The heading of :meth:`get_pose` in this same state, when the caller
                has it already (rad); ``None`` reads it.
        """
        h, sensordata = self._handles(physics), physics.data.ptr.sensordata
        linvel = sensordata[h.linvel_adr : h.linvel_adr + 3]
        angvel = sensordata[h.angvel_adr : h.angvel_adr + 3]
        heading = self.get_pose(physics)[2] if heading_rad is None else heading_rad
        forward = linvel[0] * math.cos(heading) + linvel[1] * math.sin(heading)
        return float(forward), float(angvel[2])

    # -- Sensors. -------------------------------------------------------------------------------

    def read_ir(self, physics) -> np.ndarray:
        """IR distances from the rim (m), shape (8,); `inf` beyond the range or on a miss."""
        h = self._handles(physics)
        return np.array(self._ir(physics.data.ptr.sensordata[h.ir_adr].tolist(), h.ir_rays))

    def read_ultrasonic(self, physics) -> np.ndarray:
        """Ultrasonic distances from the rim (m), shape (5,).

        `inf` beyond `us_max_range_m` or on a miss; `US_OBJECT_NEAR_M` (0.0) for an object
        nearer than `us_min_range_m`, as the real driver reports it. One ray per transducer,
        or three (axis and +-`us_beam_half_angle_rad`, nearest echo) when that is set. The
        real beam is about 85 deg wide at -6 dB, so an object off the rays is missed.
        """
        h = self._handles(physics)
        return np.array(self._ultrasonic(physics.data.ptr.sensordata[h.us_adr].tolist(), h.us_rays))

    def read_rangefinders(self, physics) -> np.ndarray:
        """:meth:`read_ir` then :meth:`read_ultrasonic` (m), shape (13,), in one read."""
        h = self._handles(physics)
        raw = physics.data.ptr.sensordata[h.range_adr].tolist()
        us = self._ultrasonic(raw[len(h.ir_adr) :], h.us_rays)
        return np.array(self._ir(raw, h.ir_rays) + us)

    def _ir(self, raw: list[float], rays) -> list[float]:
        """Each IR sensor's nearest echo within the range among its rays' raw readings
        (MuJoCo's -1 for a miss), ``inf`` for none (``nan`` when one reads ``nan``)."""
        top, out = self.ir_max_range_m, []
        for group in rays:
            best = math.inf
            for k in group:
                r = raw[k]
                if 0.0 <= r <= top:
                    if r < best:
                        best = r
                elif r != r:
                    best = r
                    break
            out.append(best)
        return out

    def _ultrasonic(self, raw: list[float], rays) -> list[float]:
        """Each transducer's nearest echo among its rays' raw readings, as
        :meth:`read_ultrasonic` reports it."""
        top, near, out = self.us_max_range_m, self.us_min_range_m, []
        for group in rays:
            best = math.inf
            for k in group:
                r = raw[k]
                if r >= 0.0:
                    if r < best:
                        best = r
                elif r != r:
                    best = r
                    break
            out.append(US_OBJECT_NEAR_M if best < near else math.inf if best > top else best)
        return out

    def read_encoders(self, physics) -> tuple[np.ndarray, np.ndarray]:
        """Returns (wheel angles rad (2,), wheel speeds rad/s (2,)), (left, right)."""
        h = self._handles(physics)
        angles, speeds = physics.data.ptr.sensordata[h.encoder_adr].reshape(2, 2)
        return angles, speeds

    def wheel_slip(self, physics) -> np.ndarray:
        """Longitudinal slip ratio of each wheel, (left, right).

        `(r * omega - v) / |r * omega|`, where `v` is the velocity of the base body at the
        wheel's contact point (under the axle) along the robot's forward direction. 0 is pure
        rolling, 1 a wheel spinning on the spot, negative a wheel skidding slower than the
        ground; `nan` when the wheel barely turns (|r * omega| < 1e-6 m/s).
        """
        h = self._handles(physics)
        data = physics.data.ptr
        m0, _, _, m3 = data.xmat[h.root_body_id, :4].tolist()
        return np.array(self._slip(h, data, m0, m3, data.xpos[h.slip_body_ids].tolist()))

    def _slip(self, h: _Handles, data, m0: float, m3: float, bodies: list) -> list[float]:
        """:meth:`wheel_slip` given the root body's xmat[0] and xmat[3] and the positions of
        the root then the two wheel bodies."""
        velocity = self._slip_velocity
        # h.model: _handles checked it is this physics' model.
        mujoco.mj_objectVelocity(h.model, data, _XBODY, h.root_body_id, velocity, 0)
        # Plain floats from here: the same IEEE operations as on numpy scalars, cheaper.
        wx, wy, wz, vx, vy, _ = velocity.tolist()  # forward is horizontal: v_z does not count
        norm = math.hypot(m0, m3)
        fx, fy = m0 / norm, m3 / norm
        (bx, by, bz), *wheels = bodies
        radius = self.wheel_radius_m
        slip = [math.nan, math.nan]
        for i, ((cx, cy, cz), omega) in enumerate(
            zip(wheels, data.qvel[h.wheel_dof_adr].tolist(), strict=True)
        ):
            # The contact point's offset from the base origin, and its velocity v + w x r.
            rx, ry = cx - bx, cy - by
            rz = cz - radius - bz
            v_ground = (vx + wy * rz - wz * ry) * fx + (vy + wz * rx - wx * rz) * fy
            rolling = omega * radius
            if abs(rolling) >= _SLIP_MIN_ROLLING_MPS:
                slip[i] = (rolling - v_ground) / abs(rolling)
        return slip

    def read_state(self, physics) -> RobotState:
        """:meth:`get_pose`, :meth:`read_encoders`, :meth:`get_velocity`'s forward speed and
        :meth:`wheel_slip` of the current state, the same numbers, read in one pass (what a
        task records after each control period)."""
        h = self._handles(physics)
        data = physics.data.ptr
        root = h.root_body_id
        bodies = data.xpos[h.slip_body_ids].tolist()
        m0, _, _, m3 = data.xmat[root, :4].tolist()
        x, y, _ = bodies[0]
        heading = math.atan2(m3, m0)
        encoders = data.sensordata[h.encoder_adr]
        lx, ly, _ = data.sensordata[h.linvel_adr : h.linvel_adr + 3].tolist()
        angles, speeds = encoders.reshape(2, 2)
        return RobotState(
            pose=np.array([x, y, heading]),
            wheel_angles_rad=angles,
            wheel_speeds_radps=speeds,
            forward_mps=lx * math.cos(heading) + ly * math.sin(heading),
            slip=np.array(self._slip(h, data, m0, m3, bodies)),
        )
