"""Off-line planner of khepera-mj: B-spline roadmap + Dijkstra (paper section IV), with the
default shortcut to the exact optimum and its clothoid-smoothed corners.

Pure numpy/scipy/networkx; no simulation, plotting or printing. World frame: x right, y up,
metres, radians.
"""

from planners.bspline import clamped_cubic
from planners.errors import InvalidEndpointError, NoPathError, PlanningError
from planners.roadmap import Plan, PlannerParams, RoadmapEdge, plan
from planners.smoothing import SmoothRoute, smooth_corners
from planners.trajectory import ReferenceTrajectory, TrajectorySample
from planners.visibility import shortest_path
from planners.world import Box, Circle, WorldMap

__all__ = [
    "Box",
    "Circle",
    "InvalidEndpointError",
    "NoPathError",
    "Plan",
    "PlannerParams",
    "PlanningError",
    "ReferenceTrajectory",
    "RoadmapEdge",
    "SmoothRoute",
    "TrajectorySample",
    "WorldMap",
    "clamped_cubic",
    "plan",
    "shortest_path",
    "smooth_corners",
]
