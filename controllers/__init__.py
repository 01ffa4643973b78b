"""On-line controllers of khepera-mj (pure numpy): the paper's section V and a baseline.

Trajectory trackers (same call shape ``(pose, reference, dt_s) -> WheelSpeeds``):

- :class:`~controllers.smc.SlidingModeTracker`: the sliding-mode tracker (eqs. 6-18), corrected.
- :class:`~controllers.fuzzy_tracker.FuzzyTracker`: the Takagi-Sugeno tracker of Table I.
- :class:`~controllers.kanayama.KanayamaTracker`: Kanayama et al. (1990), a baseline.

Obstacle controllers (call shape ``(pose, view: ObstacleView, dt_s) -> WheelSpeeds``):

- :class:`~controllers.avoider.FuzzyAvoider`: the fuzzy avoider of Tables III and IV.
- :class:`~controllers.wall_follower.FuzzyWallFollower`: the wall-follower of Table II.

Nothing here imports mujoco or dm_control.
"""

from controllers.avoider import FuzzyAvoider, FuzzyAvoiderParams
from controllers.fuzzy_tracker import FuzzyTracker, FuzzyTrackerParams
from controllers.kanayama import KanayamaParams, KanayamaTracker
from controllers.kinematics import (
    posture_error,
    saturate_wheel_speeds,
    unicycle_from_wheel_speeds,
    unicycle_step,
    wheel_speeds_from_unicycle,
    wrap_angle,
)
from controllers.smc import SlidingModeParams, SlidingModeTracker
from controllers.sugeno import LeftShoulder, RightShoulder, SugenoSystem, Trapezoid, Triangle
from controllers.types import ObstacleView, ReferenceLike, WheelSpeeds
from controllers.wall_follower import FuzzyWallFollower, WallFollowerParams

__all__ = [
    "FuzzyAvoider",
    "FuzzyAvoiderParams",
    "FuzzyTracker",
    "FuzzyTrackerParams",
    "FuzzyWallFollower",
    "KanayamaParams",
    "KanayamaTracker",
    "LeftShoulder",
    "ObstacleView",
    "ReferenceLike",
    "RightShoulder",
    "SlidingModeParams",
    "SlidingModeTracker",
    "SugenoSystem",
    "Trapezoid",
    "Triangle",
    "WallFollowerParams",
    "WheelSpeeds",
    "posture_error",
    "saturate_wheel_speeds",
    "unicycle_from_wheel_speeds",
    "unicycle_step",
    "wheel_speeds_from_unicycle",
    "wrap_angle",
]
