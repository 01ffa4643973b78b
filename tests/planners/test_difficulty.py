"""Difficulty metrics on hand-made maps whose answers are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.difficulty import (
    Sweep,
    obstacles_met,
    passage_width,
    resample,
    route_difficulty,
    visibility,
)
from planners.world import Box, Circle, WorldMap

R = 0.07  # robot radius (m)


def test_straight_route_in_an_empty_arena():
    world = WorldMap(2.0, 1.0)
    d = route_difficulty(world, [[0.5, 0.5], [1.5, 0.5]], R)
    assert d.route_length_m == pytest.approx(1.0)
    assert d.straight_line_m == pytest.approx(1.0)
    assert d.tortuosity == pytest.approx(1.0)
    # Every point of the route is 0.5 m from the walls at y = 0 and y = 1 (and no nearer x wall).
    assert d.clearance_min_m == pytest.approx(0.5)
    assert d.clearance_mean_m == pytest.approx(0.5)
    # The shortest chord through any route point is the vertical one: the arena's height.
    assert d.characteristic_dimension_m == pytest.approx(1.0)
    assert d.unexpected_on_route == 0


def test_tortuosity_of_an_l_shaped_route():
    world = WorldMap(3.0, 3.0)
    d = route_difficulty(world, [[1.0, 1.0], [2.0, 1.0], [2.0, 2.0]], R)
    assert d.route_length_m == pytest.approx(2.0)
    assert d.tortuosity == pytest.approx(math.sqrt(2.0))


def test_corridor_width_is_the_characteristic_dimension_and_sets_the_clearance():
    # A 0.3 m corridor between two blocks, x in [1, 2]; the route runs along its middle.
    world = WorldMap(3.0, 1.0, (Box(1.0, 0.0, 2.0, 0.35), Box(1.0, 0.65, 2.0, 1.0)))
    d = route_difficulty(world, [[0.3, 0.5], [2.7, 0.5]], R)
    assert d.characteristic_dimension_m == pytest.approx(0.3, abs=1e-9)
    assert d.clearance_min_m == pytest.approx(0.15)
    # Outside the corridor the clearance is larger, so the mean lies above the minimum.
    assert d.clearance_mean_m > 0.15


def test_gap_between_two_circles():
    # Circles of radius 0.2 at y = 0.3 and y = 1.0: a 0.3 m gap at x = 1 that the route crosses.
    world = WorldMap(2.0, 1.3, (Circle(1.0, 0.3, 0.2), Circle(1.0, 1.0, 0.2)))
    widths = passage_width(world, [[1.0, 0.65]])
    assert widths[0] == pytest.approx(0.3, abs=1e-9)
    d = route_difficulty(world, [[0.5, 0.65], [1.5, 0.65]], R)
    assert d.characteristic_dimension_m == pytest.approx(0.3, abs=1e-9)
    assert d.clearance_min_m == pytest.approx(0.15)


def test_visibility_with_four_rays_is_the_mean_of_the_wall_distances():
    world = WorldMap(3.0, 2.0)
    # Rays along +x, +y, -x, -y from (1, 0.5): 2.0, 1.5, 1.0, 0.5.
    assert visibility(world, [[1.0, 0.5]], directions=4)[0] == pytest.approx(1.25)


def test_visibility_from_the_centre_of_a_square_tends_to_the_integral():
    # Mean distance from a square's centre to its boundary: (4 a / pi) ln(1 + sqrt 2).
    a = 1.0
    world = WorldMap(2 * a, 2 * a)
    expected = 4 * a / math.pi * math.log(1 + math.sqrt(2))
    assert visibility(world, [[a, a]], directions=3600)[0] == pytest.approx(expected, rel=1e-4)


def test_obstacles_met_counts_what_the_robot_would_touch():
    route = [[0.0, 0.0], [2.0, 0.0]]
    near = Circle(1.0, 0.10, 0.05)  # 0.05 m from the route < R: met
    far = Circle(1.0, 0.13, 0.05)  # 0.08 m > R: not met
    box_met = Box(1.5, -0.3, 1.6, -0.06)  # 0.06 m below the route
    box_clear = Box(0.5, 0.08, 0.6, 0.2)  # 0.08 m above
    assert obstacles_met(route, [near], R) == 1
    assert obstacles_met(route, [far], R) == 0
    assert obstacles_met(route, [near, far, box_met, box_clear], R) == 2
    crossing = Sweep(Circle(1.0, 1.0, 0.05), ((1.0, 1.0), (1.0, -1.0)))
    parallel = Sweep(Circle(0.0, 0.5, 0.05), ((0.0, 0.5), (2.0, 0.5)))
    sliding_box = Sweep(Box(0.9, 0.9, 1.1, 1.1), ((1.0, 1.0), (1.0, 0.15)))  # stops 0.05 short
    assert obstacles_met(route, [], R, sweeps=[crossing, parallel, sliding_box]) == 2


def test_resample_spaces_points_evenly_and_keeps_the_ends():
    # Vertices unevenly spaced along a straight line: the samples are even all the same.
    pts = resample([[0.0, 0.0], [0.1, 0.0], [1.0, 0.0]], 0.3)
    assert np.allclose(pts[:, 0], [0.0, 0.25, 0.5, 0.75, 1.0])
    assert np.allclose(pts[:, 1], 0.0)


def test_invalid_inputs_raise():
    world = WorldMap(1.0, 1.0)
    with pytest.raises(ValueError):
        route_difficulty(world, [[0.5, 0.5]], R)
    with pytest.raises(ValueError):
        resample([[0.0, 0.0], [1.0, 0.0]], 0.0)
    with pytest.raises(ValueError):
        obstacles_met([[0.0, 0.0], [1.0, 0.0]], [], 0.0)
