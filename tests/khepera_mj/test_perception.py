"""Perception on its own: readings to points, the known-map filter, the obstacle memory."""

from __future__ import annotations

import math

import numpy as np
import pytest

from khepera_mj.geometry import KHEPERA_IV
from khepera_mj.navigation.moving import MovingObstacles
from khepera_mj.navigation.params import PerceptionParams, YieldParams
from khepera_mj.navigation.perception import ObstacleMemory, Perception
from planners.world import Box, WorldMap

WORLD = WorldMap(3.0, 2.0, (Box(1.4, 0.0, 1.6, 0.6),))
R = KHEPERA_IV.sensors.rim_radius_m


def perception(**params) -> Perception:
    moving = MovingObstacles(YieldParams())
    return Perception(WORLD, KHEPERA_IV.sensors, PerceptionParams(**params), moving)


def no_echo() -> np.ndarray:
    return np.full(13, np.inf)


def test_readings_the_map_explains_are_known_and_shorter_ones_unexpected():
    p = perception()
    pose = np.array([1.5, 0.8, -math.pi / 2])  # facing the box top (y = 0.6), 0.13 m from rim
    ranges = no_echo()
    ranges[0] = 0.13  # ir_0 sees the known box where the map says it is
    assert not p.unexpected_mask(pose, ranges)[0]
    ranges[0] = 0.06  # something stands in front of the box
    assert p.unexpected_mask(pose, ranges)[0]
    point = p.unexpected_points(pose, ranges)
    np.testing.assert_allclose(point, [[1.5, 0.8 - R - 0.06]], atol=1e-12)


def test_ultrasonic_too_near_reading_places_no_point():
    ranges = no_echo()
    ranges[8 + 2] = 0.0  # us_2 (ahead): "object nearer than 0.25 m"
    assert len(perception().hit_points(np.array([0.5, 1.0, 0.0]), ranges)) == 0


def test_a_percept_remembers_what_was_seen_for_memory_s():
    p = perception(memory_s=1.0)
    pose = np.array([0.5, 1.0, 0.0])
    ranges = no_echo()
    ranges[0] = 0.1
    first = p.perceive(pose, ranges, 0.0)
    assert len(first.seen) == 1 and len(first.memory) == 1 and first.unexpected[0]
    assert first.cone_points.shape == (3, 2) and first.moving_points is None
    later = p.perceive(pose, no_echo(), 0.9)
    assert len(later.seen) == 0 and len(later.memory) == 1  # out of sight, remembered
    assert len(p.perceive(pose, no_echo(), 1.1).memory) == 0  # forgotten


def test_a_new_hit_near_a_remembered_one_refreshes_it():
    memory = ObstacleMemory(PerceptionParams(memory_s=1.0), KHEPERA_IV.sensors)
    memory.remember(np.array([[1.0, 1.0]]), 0.0, np.array([0.5, 1.0]))
    memory.remember(np.array([[1.01, 1.0]]), 0.8, np.array([0.5, 1.0]))
    assert len(memory) == 1
    memory.remember(np.zeros((0, 2)), 1.5, np.array([0.5, 1.0]))
    assert len(memory) == 1  # refreshed at 0.8 s: still there at 1.5 s
    with pytest.raises(ValueError):
        memory.points[0, 0] = 2.0  # read-only


def proved_gone(pose: np.ndarray, periods: int) -> dict[tuple[float, float], bool]:
    """Which points of a remembered face (x = 2 m, hit by rays heading +x) the rays from pose,
    seeing nothing for some periods in a row, prove gone (see PerceptionParams.proof_ray_m)."""
    memory = ObstacleMemory(PerceptionParams(), KHEPERA_IV.sensors)
    face = np.column_stack((np.full(21, 2.0), np.linspace(0.5, 0.7, 21)))  # 1 cm apart
    memory.remember(face, 0.0, np.array([1.5, 0.6]))
    proved = {}

    def record(carved, gone):
        proved.update(
            {(round(x, 3), round(y, 3)): g for (x, y), g in zip(carved, gone, strict=True)}
        )
        return np.zeros(len(carved), dtype=bool)

    for _ in range(periods):
        memory.carve(pose, no_echo(), forget=record)
    assert len(memory) == 21  # record() forgets nothing
    return proved


def test_only_a_ray_through_remembered_points_proves_them_gone_not_one_grazing_their_face():
    # Driving up beside the face (1 cm from it): the forward rays pass its points, all on one
    # side of them, and prove nothing.
    beside = proved_gone(np.array([2.01, 0.3, math.pi / 2]), periods=3)
    assert beside and not any(beside.values())
    # The ray that hit (2.0, 0.6) now reaches past it: gone, once seen so twice in a row.
    assert not proved_gone(np.array([1.5, 0.6, 0.0]), periods=1)[(2.0, 0.6)]
    assert proved_gone(np.array([1.5, 0.6, 0.0]), periods=2)[(2.0, 0.6)]
    # A ray from elsewhere crossing the face at (2.0, 0.6), points on either side: gone.
    crossing = np.array([1.6, 0.3, math.atan2(0.3, 0.4)])
    assert proved_gone(crossing, periods=2)[(2.0, 0.6)]


def test_carving_without_a_forget_rule_drops_every_point_seen_through():
    memory = ObstacleMemory(PerceptionParams(), KHEPERA_IV.sensors)
    memory.remember(np.array([[2.0, 0.6], [2.0, 1.5]]), 0.0, np.array([1.5, 0.6]))
    memory.carve(np.array([1.5, 0.6, 0.0]), no_echo())
    np.testing.assert_array_equal(memory.points, [[2.0, 1.5]])


def test_perception_settings_are_validated():
    with pytest.raises(ValueError, match=r"PerceptionParams\.memory_s"):
        PerceptionParams(memory_s=-1.0)
    with pytest.raises(ValueError, match=r"PerceptionParams\.proof_periods"):
        PerceptionParams(proof_periods=1.5)
