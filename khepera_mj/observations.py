"""What a :class:`~khepera_mj.task.NavigationTask` observes: names, shapes, units, frames, bounds.

One place for the observation spec that the README's table, the Gymnasium spaces
(:mod:`khepera_mj.gym_env`) and the tests read. The values themselves are computed by the task.

Frames: *world* is x right, y up, origin at the arena's lower-left corner, heading
counter-clockwise from +x in (-pi, pi]; *robot* is x forward, y left, origin at the body's
centre on the floor. Every observation is finite in every state: a rangefinder that sees
nothing reads its maximum range, with its ``*_hit`` flag false.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

#: The observation names, in the order the task adds them (``env.observation_spec()``'s order).
NAMES = (
    "pose",
    "pose_estimate",
    "goal_position_m",
    "goal_vector_m",
    "reference_posture",
    "tracking_error",
    "wheel_speeds_mps",
    "ir_ranges_m",
    "ir_hit",
    "ultrasonic_ranges_m",
    "ultrasonic_hit",
    "navigator_mode",  # last: its one-hot length grows with the modes, the offsets stay put
)


@dataclasses.dataclass(frozen=True)
class ObservationInfo:
    """One observation of the navigation task.

    Attributes:
        name: Key in ``timestep.observation`` (dm_env) and in the Gymnasium ``Dict``.
        shape: Array shape.
        dtype: ``float64``, ``int64`` or ``bool`` (dm_env); Gymnasium casts floats to float32.
        low: Lower bound of each element (``-inf`` where none holds).
        high: Upper bound of each element (``inf`` where none holds).
        units: Units of the elements, in order.
        frame: ``world``, ``robot`` or ``-`` (not a spatial quantity).
        description: What it is.
    """

    name: str
    shape: tuple[int, ...]
    dtype: type
    low: np.ndarray
    high: np.ndarray
    units: str
    frame: str
    description: str


def describe(task) -> dict[str, ObservationInfo]:
    """The observations of a task, keyed by name in :data:`NAMES` order.

    Bounds come from the task's arena (positions), its robot (sensor ranges, wheel speeds
    are unbounded: a pushed wheel can outrun its motor) and :class:`~khepera_mj.navigation.Mode`.

    Args:
        task: A :class:`~khepera_mj.task.NavigationTask`.
    """
    from khepera_mj.navigation import Mode
    from khepera_mj.task import AUTOPILOT_OFF_MODE

    width, height = task.scenario.arena_size_m
    robot = task.robot
    inf, pi = math.inf, math.pi
    modes = [AUTOPILOT_OFF_MODE, *sorted(int(m) for m in Mode)]

    def info(name, low, high, dtype, units, frame, description):
        low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        return ObservationInfo(name, low.shape, dtype, low, high, units, frame, description)

    items = [
        info(
            "pose",
            [0.0, 0.0, -pi],
            [width, height, pi],
            np.float64,
            "m, m, rad",
            "world",
            "true pose (x, y, heading) of the robot's centre",
        ),
        info(
            "pose_estimate",
            [-inf, -inf, -pi],
            [inf, inf, pi],
            np.float64,
            "m, m, rad",
            "world",
            "the pose the navigator uses: the true pose, or wheel odometry with "
            "navigator.localization = odometry",
        ),
        info(
            "goal_position_m",
            [0.0, 0.0],
            [width, height],
            np.float64,
            "m, m",
            "world",
            "the goal (x_g, y_g)",
        ),
        info(
            "goal_vector_m",
            [-inf, -inf],
            [inf, inf],
            np.float64,
            "m, m",
            "robot",
            "the goal seen from pose_estimate: ahead (x), to the left (y)",
        ),
        info(
            "reference_posture",
            [0.0, 0.0, -pi, -inf, -inf, 0.0],
            [width, height, pi, inf, inf, inf],
            np.float64,
            "m, m, rad, m/s, rad/s, m",
            "world",
            "the reference (x_r, y_r, a_r, v_r, w_r, s_r); s_r is the arc length along the "
            "reference being followed",
        ),
        info(
            "tracking_error",
            [-inf, -inf, -pi],
            [inf, inf, pi],
            np.float64,
            "m, m, rad",
            "robot",
            "eq. 6: the reference ahead of (x_e) and left of (y_e) pose_estimate, a_e = a_r - a",
        ),
        info(
            "wheel_speeds_mps",
            [-inf, -inf],
            [inf, inf],
            np.float64,
            "m/s, m/s",
            "-",
            "measured wheel rim speeds (left, right): encoder rate times the wheel radius "
            "the robot believes",
        ),
        info(
            "ir_ranges_m",
            np.zeros(8),
            np.full(8, robot.ir_max_range_m),
            np.float64,
            "m",
            "robot",
            "IR distance from the rim, ir_0 ahead then every 45 deg counter-clockwise; "
            "a miss reads the maximum range",
        ),
        info(
            "ir_hit",
            np.zeros(8),
            np.ones(8),
            np.bool_,
            "-",
            "robot",
            "true where the IR sensor has an echo (same order)",
        ),
        info(
            "ultrasonic_ranges_m",
            np.zeros(5),
            np.full(5, robot.us_max_range_m),
            np.float64,
            "m",
            "robot",
            "ultrasonic distance from the rim at -90, -45, 0, 45, 90 deg; a miss reads the "
            "maximum range, an object nearer than the minimum range reads 0",
        ),
        info(
            "ultrasonic_hit",
            np.zeros(5),
            np.ones(5),
            np.bool_,
            "-",
            "robot",
            "true where the ultrasonic sensor has an echo (same order)",
        ),
        info(
            "navigator_mode",
            [min(modes)],
            [max(modes)],
            np.int64,
            "-",
            "-",
            "the navigator's Mode value; -1 with the autopilot off",
        ),
    ]
    described = {item.name: item for item in items}
    assert tuple(described) == NAMES
    return described
