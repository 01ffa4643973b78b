"""The on-line phase as small components (pure numpy).

- :mod:`.perception`: readings to unexpected points, the known-map filter, the obstacle memory.
- :mod:`.moving`: moving obstacles (motion estimate, swept region) and the yield.
- :mod:`.reference`: the reference being followed, its clock, connectors, the goal approach.
- :mod:`.avoidance`: when an avoidance starts and ends; the avoider's view.
- :mod:`.progress`: stall and loop detection.
- :mod:`.replanner`: replanning after a stall.
- :mod:`.navigator`: the arbitration between them (:class:`Navigator`, :class:`Mode`).
- :mod:`.params`: :class:`NavigatorParams`, one settings group per component.
"""

from khepera_mj.navigation.avoidance import EXIT_RULES
from khepera_mj.navigation.navigator import (
    Mode,
    Navigator,
    NavigatorStep,
    StepEvents,
    mode_family,
)
from khepera_mj.navigation.params import (
    AvoidanceParams,
    GoalApproachParams,
    NavigatorParams,
    PerceptionParams,
    ProgressParams,
    RejoinParams,
    ReplanParams,
    YieldParams,
)
from khepera_mj.navigation.perception import Percept

__all__ = [
    "EXIT_RULES",
    "AvoidanceParams",
    "GoalApproachParams",
    "Mode",
    "Navigator",
    "NavigatorParams",
    "NavigatorStep",
    "Percept",
    "PerceptionParams",
    "ProgressParams",
    "RejoinParams",
    "ReplanParams",
    "StepEvents",
    "YieldParams",
    "mode_family",
]
