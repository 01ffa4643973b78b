"""The reference follower's clear-way tests against their definition (pure numpy)."""

from __future__ import annotations

import math

import numpy as np

from khepera_mj.geometry import KHEPERA_IV
from khepera_mj.navigation.params import GoalApproachParams, RejoinParams
from khepera_mj.navigation.reference import ReferenceFollower
from planners.trajectory import ReferenceTrajectory
from planners.world import Box, Circle, WorldMap

R = KHEPERA_IV.body_radius_m


def _world(rng: np.random.Generator) -> WorldMap:
    # Posts thinner than the 4 cm between every fourth sample (a test that skipped samples
    # it cannot vouch for would miss them) among boxes and drums.
    obstacles = [Circle(float(x), float(y), 0.004) for x, y in rng.uniform(0.2, 1.8, (12, 2))]
    for _ in range(12):
        x, y = rng.uniform(0.2, 1.8, 2)
        if rng.random() < 0.5:
            w, h = rng.uniform(0.03, 0.25, 2)
            obstacles.append(Box(float(x), float(y), float(x + w), float(y + h)))
        else:
            obstacles.append(Circle(float(x), float(y), float(rng.uniform(0.03, 0.12))))
    return WorldMap(2.0, 2.0, tuple(obstacles))


def _way_back_clear_by_definition(known, trajectory, rejoin, xy, s, memory) -> bool:
    """way_back_clear as its docstring defines it, every 1 cm sample measured."""
    end = trajectory.positions_at_arclength(np.array([s]))[0]
    if math.hypot(*(end - xy)) <= rejoin.distance_m:
        return True
    reach = math.hypot(*(end - xy))
    k = max(2, math.ceil(reach / 0.01) + 1)
    samples = xy + np.linspace(0.0, 1.0, k)[:, None] * (end - xy)
    here = float(known.clearance(xy[None])[0])
    if not (known.clearance(samples) >= min(R + rejoin.known_clearance_m, here) - 1e-6).all():
        return False
    body = R + rejoin.body_margin_m
    for point in memory:
        now = math.hypot(*(point - xy))
        gap = np.hypot(*(samples - point).T).min()
        if gap < min(body, now) - 1e-6:
            return False
    return True


def test_way_back_clear_is_its_definition_on_random_clutter():
    """Random maps, robot positions, remembered points and rejoin points: the answer equals
    the definition evaluated on every sample of the segment (the follower measures fewer)."""
    rng = np.random.default_rng(11)
    rejoin = RejoinParams(known_clearance_m=0.01)
    answers = []
    for _ in range(8):
        known = _world(rng)
        line = np.linspace((0.1, rng.uniform(0.2, 1.8)), (1.9, rng.uniform(0.2, 1.8)), 6)
        trajectory = ReferenceTrajectory.from_control_points(line, speed_mps=0.15)
        follower = ReferenceFollower(trajectory, known, line[-1], R, rejoin, GoalApproachParams())
        for _ in range(60):
            xy = rng.uniform(0.05, 1.95, 2)
            s = float(rng.uniform(0.0, trajectory.length_m))
            memory = xy + rng.normal(scale=0.25, size=(int(rng.integers(0, 15)), 2))
            got = follower.way_back_clear(xy, s, memory)
            assert got == _way_back_clear_by_definition(known, trajectory, rejoin, xy, s, memory)
            answers.append(got)
    assert 0.05 < np.mean(answers) < 0.95  # both answers were exercised
