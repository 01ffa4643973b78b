"""Obstacle footprints (:class:`~planners.world.Box`, :class:`~planners.world.Circle`) as MJCF.

The helpers the arena, the props and the task share: a footprint's centre, the same footprint
moved, the circle that bounds it, and the MJCF geom that stands on it. World frame, metres.
"""

from __future__ import annotations

import math

from khepera_mj.geometry import OBSTACLE_CONAFFINITY
from planners.world import Box, Circle


def shape_centre(shape: Box | Circle) -> tuple[float, float]:
    """Centre (m) of a box or circle footprint."""
    if isinstance(shape, Box):
        return (shape.x_min_m + shape.x_max_m) / 2, (shape.y_min_m + shape.y_max_m) / 2
    return shape.x_m, shape.y_m


def shape_shifted(shape: Box | Circle, dx_m: float, dy_m: float) -> Box | Circle:
    """The same shape moved by ``(dx_m, dy_m)`` (m)."""
    if isinstance(shape, Box):
        return Box(
            shape.x_min_m + dx_m,
            shape.y_min_m + dy_m,
            shape.x_max_m + dx_m,
            shape.y_max_m + dy_m,
            name=shape.name,
        )
    return Circle(shape.x_m + dx_m, shape.y_m + dy_m, shape.radius_m, name=shape.name)


def shape_recentred(shape: Box | Circle) -> Box | Circle:
    """The same shape moved so that its centre is at the origin."""
    cx, cy = shape_centre(shape)
    return shape_shifted(shape, -cx, -cy)


def footprint_radius(shape: Box | Circle) -> float:
    """Radius (m) of the circle that bounds a shape's footprint around its centre."""
    if isinstance(shape, Circle):
        return float(shape.radius_m)
    return 0.5 * math.hypot(shape.x_max_m - shape.x_min_m, shape.y_max_m - shape.y_min_m)


def add_shape_geom(parent, name: str, shape: Box | Circle, half_height_m: float, rgba, z_m: float):
    """Adds a box or cylinder geom of ``shape``'s footprint to the MJCF element ``parent``.

    Its ``conaffinity`` is :data:`~khepera_mj.geometry.OBSTACLE_CONAFFINITY`: the robot's shell
    collides with it.

    Args:
        parent: An MJCF body (or worldbody) element.
        name: The geom's name.
        shape: The footprint, in ``parent``'s frame (m).
        half_height_m: Half the geom's height (m).
        rgba: Its colour.
        z_m: Height of its centre in ``parent``'s frame (m).

    Returns:
        The geom element.
    """
    if isinstance(shape, Box):
        return parent.add(
            "geom",
            name=name,
            type="box",
            pos=((shape.x_min_m + shape.x_max_m) / 2, (shape.y_min_m + shape.y_max_m) / 2, z_m),
            size=(
                (shape.x_max_m - shape.x_min_m) / 2,
                (shape.y_max_m - shape.y_min_m) / 2,
                half_height_m,
            ),
            rgba=rgba,
            conaffinity=OBSTACLE_CONAFFINITY,
        )
    return parent.add(
        "geom",
        name=name,
        type="cylinder",
        pos=(shape.x_m, shape.y_m, z_m),
        size=(shape.radius_m, half_height_m),
        rgba=rgba,
        conaffinity=OBSTACLE_CONAFFINITY,
    )
