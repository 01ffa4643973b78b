"""The replanner on its own: the seen cells, the free start and the planner option."""

from __future__ import annotations

import math

import numpy as np
import pytest

from khepera_mj.navigation.moving import SweptRegion
from khepera_mj.navigation.params import ReplanParams
from khepera_mj.navigation.replanner import Replanner, free_start
from planners.roadmap import PlannerParams, plan
from planners.world import Box, Circle, WorldMap

WORLD = WorldMap(3.0, 2.0, (Box(1.4, 0.0, 1.6, 0.6),))


PLANNER = PlannerParams(node_count=9)


def replanner(planner=PLANNER, **params) -> Replanner:
    return Replanner(WORLD, (2.7, 1.0), planner, ReplanParams(**params), np.random.default_rng(0))


def test_seen_points_join_the_map_as_cells_near_the_robot_only():
    r = replanner(reach_m=0.5)
    r.observe(np.array([[1.0, 1.0], [1.005, 1.0], [2.5, 1.8]]))
    assert len(r.seen_points) == 2  # the first two share a 2 cm cell
    world = r.world(np.array([0.8, 1.0]))
    seen = [o for o in world.obstacles if isinstance(o, Circle)]
    assert len(seen) == 1 and seen[0].radius_m == pytest.approx(0.04 / math.sqrt(2.0))
    assert len(world.obstacles) == len(WORLD.obstacles) + 1


def test_cells_on_a_moving_obstacles_sweep_are_left_out():
    r = replanner()
    r.observe(np.array([[1.0, 1.0]]))
    sweep = SweptRegion(memory_s=10.0, min_span_m=0.2)
    sweep.add(np.column_stack((np.full(6, 1.0), np.linspace(0.8, 1.2, 6))), 0.0)
    assert len(r.world(np.array([0.8, 1.0]), sweep).obstacles) == len(WORLD.obstacles)


def test_the_free_start_is_the_robot_when_it_is_clear_else_the_nearest_clear_point():
    world = WorldMap(3.0, 2.0, (Circle(1.0, 1.0, 0.05),))
    clear = np.array([0.5, 1.0])
    np.testing.assert_array_equal(free_start(world, clear, 0.12, 0.3, 0.01), clear)
    inside = np.array([0.9, 1.0])  # 0.05 m from the circle, margin 0.12
    start = free_start(world, inside, 0.12, 0.3, 0.01)
    assert world.clearance(start[None])[0] >= 0.12
    assert np.hypot(*(start - inside)) <= 0.3 + 1e-9
    assert free_start(world, inside, 0.12, 0.01, 0.01) is None  # not within reach


def test_a_replan_counts_routes_and_failures():
    r = replanner()
    found = r.replan(np.array([0.85, 1.0]))
    assert found is not None and r.replans == 1
    np.testing.assert_allclose(found.plan.control_points[-1], [2.7, 1.0])
    stuck = replanner(planner=PlannerParams(node_count=9, clearance_m=1.0), min_clearance_m=1.0)
    assert stuck.replan(np.array([0.85, 1.0])) is None and stuck.failed_replans == 1
    assert not replanner(enabled=False).enabled
    assert not Replanner(WORLD, (2.7, 1.0), None, ReplanParams(), np.random.default_rng()).enabled


def test_the_clearance_ladder():
    assert replanner().clearances_m() == [0.05, 0.04, 0.03, 0.02]
    assert replanner(min_clearance_m=0.05).clearances_m() == [0.05]
    assert replanner(min_clearance_m=0.2).clearances_m() == [0.05]
    # Steps of 0.02 from 0.05 to 0: three tries below, evenly spaced, the last at the floor.
    assert replanner(min_clearance_m=0.0, clearance_step_m=0.02).clearances_m() == pytest.approx(
        [0.05, 0.05 * 2 / 3, 0.05 / 3, 0.0]
    )
    wide = replanner(planner=PlannerParams(node_count=9, clearance_m=1.0))
    assert wide.clearances_m() == [1.0, 0.755, 0.51, 0.265, 0.02]  # at most four lower tries


def test_a_passage_too_narrow_for_the_planners_clearance_is_replanned_with_less():
    # A wall across the map with a 0.22 m gap: below 2 x (0.07 + 0.05) = 0.24 m, above
    # 2 x (0.07 + 0.02) = 0.18 m.
    wall = (Box(1.4, 0.0, 1.6, 0.89), Box(1.4, 1.11, 1.6, 2.0))
    world = WorldMap(3.0, 2.0, wall)
    r = Replanner(world, (2.7, 1.0), PLANNER, ReplanParams(), np.random.default_rng(0))
    found = r.replan(np.array([0.6, 1.0]))
    assert found is not None and r.replans == 1 and r.failed_replans == 0
    assert found.clearance_m < 0.05
    assert found.plan.min_clearance_m >= 0.07 + found.clearance_m - 1e-9
    strict = Replanner(
        world, (2.7, 1.0), PLANNER, ReplanParams(min_clearance_m=0.05), np.random.default_rng(0)
    )
    assert strict.replan(np.array([0.6, 1.0])) is None and strict.failed_replans == 1


def test_the_planner_can_skip_the_exact_optimum():
    params = PlannerParams(node_count=30, exact_optimum=False)
    result = plan(WORLD, (0.3, 0.3), (2.7, 0.3), params, np.random.default_rng(1))
    assert math.isnan(result.ratio) and len(result.optimal_path) == 0
    assert result.method in ("roadmap-shortcut", "paper") and result.min_clearance_m >= 0.12 - 1e-9
    exact = plan(
        WORLD, (0.3, 0.3), (2.7, 0.3), PlannerParams(node_count=30), np.random.default_rng(1)
    )
    # With the exact optimum the planner's default route is its smoothed hug.
    assert exact.method == "smoothed" and exact.ratio >= 1.0
    with pytest.raises(ValueError, match="exact_optimum"):
        PlannerParams(exact_optimum="no")
    skipping = replanner(exact_optimum=False).replan(np.array([0.85, 1.0]))
    assert skipping is not None and math.isnan(skipping.plan.ratio)


def test_replan_settings_are_validated():
    with pytest.raises(ValueError, match=r"ReplanParams\.enabled"):
        ReplanParams(enabled="yes")
    with pytest.raises(ValueError, match=r"ReplanParams\.cell_m"):
        ReplanParams(cell_m=0.0)
    with pytest.raises(ValueError, match=r"ReplanParams\.max_cells"):
        ReplanParams(max_cells=-1)
    with pytest.raises(ValueError, match=r"ReplanParams\.clearance_step_m"):
        ReplanParams(clearance_step_m=0.0)
    with pytest.raises(ValueError, match=r"ReplanParams\.min_clearance_m"):
        ReplanParams(min_clearance_m=-0.01)
