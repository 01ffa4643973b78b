"""Difficulty metrics of a navigation problem, from the known map and a planned route.

In the spirit of the BARN benchmark (Perille et al., "Benchmarking Metric Ground Navigation",
2020), which ranks generated worlds by how hard they are, each metric is a number computed from
geometry alone, before anything is simulated:

- **clearance** along the route: the distance (m) from the robot's centre, following the route,
  to the nearest known obstacle or arena wall (the body's edge is the robot radius closer); the
  smallest and the mean over the route;
- **visibility**: from each route point, the mean length (m) of rays cast in ``directions``
  evenly spaced directions until they hit the known map; averaged over the route;
- **characteristic dimension**: the narrowest passage the route goes through (m): at each route
  point, the shortest chord through it (two opposite rays, over ``directions / 2`` line
  directions), minimised over the route. In a corridor of width w the chord across it is w;
  through the gap between two obstacles it is the gap;
- **tortuosity**: route length over the straight-line distance from start to goal;
- **unexpected obstacles met**: how many obstacles the planner does not know (static ones where
  they stand, moving ones anywhere along their paths) come within the robot radius of the route,
  i.e. would touch a robot that followed the route exactly.

All queries are the map's exact closed-form distances and ray casts (:class:`WorldMap`), not an
occupancy grid: the map is made of boxes and circles, so a distance transform of a rasterised
copy would only add its cell size as an error. World frame x right, y up, metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planners.world import Box, Circle, WorldMap, distance_to_polyline

__all__ = [
    "RouteDifficulty",
    "Sweep",
    "obstacles_met",
    "passage_width",
    "resample",
    "route_difficulty",
    "visibility",
]


@dataclass(frozen=True)
class Sweep:
    """An obstacle that moves: its footprint and the path its centre travels (m, world frame).

    Attributes:
        shape: The footprint at the first point of ``path_m`` (or anywhere: only its size and
            its offset from its centre matter; it is translated along the path).
        path_m: (M, 2) waypoints of the centre, M >= 1.
    """

    shape: Box | Circle
    path_m: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class RouteDifficulty:
    """The difficulty metrics of one route (see the module docstring; lengths in metres).

    Attributes:
        route_length_m: Length of the route.
        straight_line_m: Distance from its start to its end.
        tortuosity: ``route_length_m / straight_line_m`` (>= 1).
        clearance_min_m: Smallest distance from the route to the known map.
        clearance_mean_m: Mean of that distance over the route (by arc length).
        visibility_mean_m: Mean ray length from the route points, averaged over the route.
        characteristic_dimension_m: Narrowest passage the route goes through.
        unexpected_on_route: Unexpected obstacles (static or moving) that come within the robot
            radius of the route.
    """

    route_length_m: float
    straight_line_m: float
    tortuosity: float
    clearance_min_m: float
    clearance_mean_m: float
    visibility_mean_m: float
    characteristic_dimension_m: float
    unexpected_on_route: int

    def as_dict(self) -> dict[str, float | int]:
        """The metrics as a plain dictionary, keyed by the field names."""
        return asdict(self)


def _polyline(route_xy: ArrayLike) -> NDArray[np.float64]:
    route = np.asarray(route_xy, dtype=np.float64)
    if route.ndim != 2 or route.shape[1] != 2 or len(route) < 2:
        raise ValueError(f"route_xy must have shape (N, 2) with N >= 2, got {route.shape}")
    if not np.all(np.isfinite(route)):
        raise ValueError("route_xy must be finite")
    return route


def resample(route_xy: ArrayLike, step_m: float) -> NDArray[np.float64]:
    """Points evenly spaced by arc length along a polyline, both ends included.

    Args:
        route_xy: (N, 2) polyline vertices (m), N >= 2.
        step_m: Largest spacing wanted (m), > 0; the spacing used is the length divided by the
            smallest whole number of steps not longer than this.

    Returns:
        (K, 2) points, K >= 2; a polyline of zero length gives its first point twice.
    """
    if not step_m > 0.0:
        raise ValueError(f"step_m must be > 0 m, got {step_m}")
    route = _polyline(route_xy)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route, axis=0).T))])
    count = max(1, math.ceil(s[-1] / step_m - 1e-9))
    at = np.linspace(0.0, s[-1], count + 1)
    return np.column_stack([np.interp(at, s, route[:, 0]), np.interp(at, s, route[:, 1])])


def _unit_directions(count: int, half_turn: bool = False) -> NDArray[np.float64]:
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ValueError(f"directions must be an int >= 1, got {count!r}")
    span = math.pi if half_turn else 2.0 * math.pi
    theta = np.arange(count) * (span / count)
    return np.column_stack([np.cos(theta), np.sin(theta)])


def _rays(world: WorldMap, points: NDArray[np.float64], dirs: NDArray[np.float64]):
    """Ray lengths (m), shape (len(points), len(dirs))."""
    origins = np.repeat(points, len(dirs), axis=0)
    directions = np.tile(dirs, (len(points), 1))
    return world.raycast(origins, directions).reshape(len(points), len(dirs))


def visibility(world: WorldMap, points_xy: ArrayLike, directions: int = 32) -> NDArray[np.float64]:
    """Mean length (m) of rays from each point, over ``directions`` evenly spaced directions.

    Args:
        world: The known map (arena walls and obstacles).
        points_xy: (N, 2) points (m); a point inside an obstacle sees 0.
        directions: Number of ray directions, starting along +x, >= 1.

    Returns:
        Shape (N,).
    """
    points = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    return _rays(world, points, _unit_directions(directions)).mean(axis=1)


def passage_width(
    world: WorldMap, points_xy: ArrayLike, directions: int = 36
) -> NDArray[np.float64]:
    """The shortest chord (m) through each point: two opposite rays, over ``directions`` lines.

    Line directions are evenly spaced over a half turn (``directions = 36``: every 5 degrees,
    which overestimates a corridor's width by at most 1 - cos(2.5 deg) = 0.1 %).

    Args:
        world: The known map.
        points_xy: (N, 2) points (m).
        directions: Number of line directions, >= 1.

    Returns:
        Shape (N,).
    """
    points = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    dirs = _unit_directions(directions, half_turn=True)
    chords = _rays(world, points, dirs) + _rays(world, points, -dirs)
    return chords.min(axis=1)


def _footprint_distance(shape: Box | Circle, points: NDArray[np.float64]) -> float:
    """Smallest distance (m) from a footprint to any of the points (0 if one is inside)."""
    if isinstance(shape, Circle):
        d = np.hypot(points[:, 0] - shape.x_m, points[:, 1] - shape.y_m) - shape.radius_m
        return max(float(d.min()), 0.0)
    dx = np.maximum(np.maximum(shape.x_min_m - points[:, 0], points[:, 0] - shape.x_max_m), 0.0)
    dy = np.maximum(np.maximum(shape.y_min_m - points[:, 1], points[:, 1] - shape.y_max_m), 0.0)
    return float(np.hypot(dx, dy).min())


def _centre(shape: Box | Circle) -> tuple[float, float]:
    if isinstance(shape, Circle):
        return shape.x_m, shape.y_m
    return 0.5 * (shape.x_min_m + shape.x_max_m), 0.5 * (shape.y_min_m + shape.y_max_m)


def _swept_distance(sweep: Sweep, route: NDArray[np.float64], step_m: float) -> float:
    """Smallest distance (m) between the route and the footprint anywhere along its path."""
    path = np.asarray(sweep.path_m, dtype=np.float64).reshape(-1, 2)
    centres = resample(path, step_m) if len(path) > 1 else path
    shape = sweep.shape
    cx, cy = _centre(shape)
    if isinstance(shape, Circle):
        # The swept region is a union of discs: distance from the route to the centre path.
        return max(float(distance_to_polyline(centres, route).min()) - shape.radius_m, 0.0)
    best = math.inf
    for x, y in centres:
        moved = Box(
            shape.x_min_m + x - cx,
            shape.y_min_m + y - cy,
            shape.x_max_m + x - cx,
            shape.y_max_m + y - cy,
        )
        best = min(best, _footprint_distance(moved, route))
    return best


def obstacles_met(
    route_xy: ArrayLike,
    obstacles: Sequence[Box | Circle],
    reach_m: float,
    sweeps: Sequence[Sweep] = (),
    step_m: float = 0.005,
) -> int:
    """How many obstacles come closer than ``reach_m`` to the route.

    Args:
        route_xy: (N, 2) route polyline (m).
        obstacles: Static footprints.
        reach_m: Half the width of the band the robot sweeps (its radius), > 0.
        sweeps: Moving obstacles: met when any position along their path is within reach.
        step_m: Sampling step of the route and of the sweeps' paths (m).

    Returns:
        The count, static and moving together.
    """
    if not reach_m > 0.0:
        raise ValueError(f"reach_m must be > 0 m, got {reach_m}")
    route = resample(route_xy, step_m)
    met = sum(1 for shape in obstacles if _footprint_distance(shape, route) < reach_m)
    met += sum(1 for sweep in sweeps if _swept_distance(sweep, route, step_m) < reach_m)
    return met


def route_difficulty(
    world: WorldMap,
    route_xy: ArrayLike,
    robot_radius_m: float,
    unexpected: Sequence[Box | Circle] = (),
    sweeps: Sequence[Sweep] = (),
    step_m: float = 0.01,
    directions: int = 36,
) -> RouteDifficulty:
    """Every difficulty metric of a route through the known map.

    Args:
        world: The known map (what the planner sees).
        route_xy: (N, 2) route polyline (m), from start to goal.
        robot_radius_m: Robot body radius (m): the reach for ``unexpected_on_route``.
        unexpected: Static obstacles the planner does not know.
        sweeps: Moving obstacles the planner does not know.
        step_m: Spacing of the route samples the metrics average over (m).
        directions: Ray directions for the visibility; half as many chord lines (at least 1)
            for the characteristic dimension (36: rays every 10 degrees, chord lines every 10
            degrees, a corridor's width overestimated by at most 0.4 %).

    Returns:
        The metrics.
    """
    route = _polyline(route_xy)
    points = resample(route, step_m)
    length = float(np.hypot(*np.diff(route, axis=0).T).sum())
    straight = float(np.hypot(*(route[-1] - route[0])))
    clearance = world.clearance(points)
    return RouteDifficulty(
        route_length_m=length,
        straight_line_m=straight,
        tortuosity=length / straight if straight > 0.0 else math.inf,
        clearance_min_m=float(clearance.min()),
        clearance_mean_m=float(clearance.mean()),
        visibility_mean_m=float(visibility(world, points, directions).mean()),
        characteristic_dimension_m=float(
            passage_width(world, points, max(1, directions // 2)).min()
        ),
        unexpected_on_route=obstacles_met(route, unexpected, robot_radius_m, sweeps),
    )
