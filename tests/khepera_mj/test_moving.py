"""Moving obstacles on their own: the motion estimate, the swept region, the yield's states."""

from __future__ import annotations

import numpy as np
import pytest

from khepera_mj.navigation.moving import (
    MotionEstimate,
    MovingObstacles,
    SweptRegion,
    YieldDecision,
    YieldState,
    has_gone_by,
)
from khepera_mj.navigation.params import YieldParams


@pytest.mark.parametrize("velocity", [(0.3, 0.0), (0.0, -0.25)])
def test_motion_estimate_finds_a_moving_cluster_and_its_velocity(velocity):
    estimate = MotionEstimate()
    velocity = np.array(velocity)
    result = (None, None)
    for k in range(20):
        t = 0.02 * k
        points = np.array([[1.3, 1.0], [1.32, 1.03]]) + velocity * t
        result = estimate.update(t, points, np.array([1.0, 1.0]))
    cluster, estimated = result
    assert cluster is not None
    np.testing.assert_allclose(estimated, velocity, atol=1e-9)


def test_motion_estimate_ignores_a_static_obstacle():
    estimate = MotionEstimate()
    for k in range(20):
        points = np.array([[1.3, 1.0], [1.32, 1.03]])
        assert estimate.update(0.02 * k, points, np.array([1.0, 1.0])) == (None, None)


def test_moving_obstacles_remember_when_motion_was_seen_and_trace_only_when_enabled():
    moving = MovingObstacles(YieldParams(sweep_memory_s=5.0))
    for k in range(20):
        t = 0.02 * k
        moving.update(t, np.array([[1.3 + 0.3 * t, 1.0]]), np.array([1.0, 1.0]))
    assert moving.last_motion_s == pytest.approx(0.38)
    assert moving.tracing(5.0) and not moving.tracing(5.5)
    off = MovingObstacles(YieldParams(enabled=False))
    off.last_motion_s = 0.0
    assert not off.tracing(0.1)
    moving.reset()
    assert moving.last_motion_s == -np.inf and len(moving.sweep) == 0


def test_an_obstacle_has_gone_by_only_once_it_moves_away_to_the_side():
    t = np.array([0.0, 0.1, 0.2])
    # In front (offset 0), then 15 cm to the left: gone by.
    assert has_gone_by(t, np.array([0.0, 0.01, 0.15]), 0.25, pass_m=0.08, pass_s=0.5)
    # Coming in from the right towards the path: not yet.
    assert not has_gone_by(t, np.array([-0.2, -0.15, -0.01]), 0.25, pass_m=0.08, pass_s=0.5)
    # Moving in from the far left towards the path, still beside it: not gone by either.
    assert not has_gone_by(t, np.array([0.3, 0.2, 0.12]), 0.25, pass_m=0.08, pass_s=0.5)
    # The sightings are too old.
    assert not has_gone_by(t, np.array([0.0, 0.01, 0.15]), 2.0, pass_m=0.08, pass_s=0.5)


def test_a_swept_region_counts_only_long_traces_and_forgets_them():
    sweep = SweptRegion(memory_s=5.0, link_m=0.3, min_points=5, min_span_m=0.22, member_m=0.1)
    short = np.column_stack((np.linspace(0.0, 0.1, 6), np.zeros(6)))
    sweep.add(short, time_s=0.0)
    assert len(sweep) == 0  # a static obstacle's width, not a trace
    sweep.add(np.column_stack((np.linspace(0.15, 0.4, 6), np.zeros(6))), time_s=1.0)
    assert len(sweep) == 12
    assert sweep.distance(np.array([[0.2, 0.1]]))[0] == pytest.approx(0.1, abs=0.011)
    assert sweep.contains(np.array([[0.2, 0.05], [0.2, 0.3]])).tolist() == [True, False]
    sweep.forget(5.5)  # the first points are 5.5 s old: what is left spans only 0.25 m
    assert len(sweep) == 6
    sweep.forget(7.0)
    assert len(sweep) == 0 and np.isinf(sweep.distance(np.zeros((1, 2))))[0]


def straight_path() -> tuple[np.ndarray, np.ndarray]:
    path = np.column_stack((np.linspace(0.0, 2.0, 201), np.ones(201)))
    return path, np.linspace(0.0, 2.0, 201)


def sweep_across(x_m: float) -> SweptRegion:
    sweep = SweptRegion(memory_s=20.0, min_span_m=0.22)
    sweep.add(np.column_stack((np.full(8, x_m), np.linspace(0.7, 1.3, 8))), time_s=0.0)
    return sweep


def test_the_crossing_is_where_the_path_comes_within_the_yield_distance_of_the_sweep():
    decision = YieldDecision(YieldParams())  # distance 0.2 m, lookahead 0.5 m
    path, s = straight_path()
    crossing = decision.crossing(path, s, 0.8, sweep_across(1.3))
    assert crossing.s_enter_m == pytest.approx(1.11, abs=1e-9)
    assert crossing.s_exit_m == pytest.approx(1.5, abs=1e-9)
    np.testing.assert_allclose(crossing.centre_xy_m, [1.3, 1.0], atol=1e-9)
    np.testing.assert_allclose(np.abs(crossing.normal), [0.0, 1.0], atol=1e-9)
    assert decision.crossing(path, s, 0.5, sweep_across(1.3)) is None  # beyond the lookahead


def test_the_yield_holds_then_crosses_once_the_obstacle_has_gone_by():
    params = YieldParams()
    decision = YieldDecision(params)
    moving = MovingObstacles(params)
    moving.last_motion_s = 0.0
    path, s = straight_path()
    crossing = decision.crossing(path, s, 1.0, sweep_across(1.3))
    # Far from the entry: nothing yet; at it, with the obstacle on the path: hold.
    assert not decision.approach(crossing, 0.9, 0.003, 0.0) and decision.state is YieldState.NONE
    decision.watch(np.array([[1.3, 1.0]]), 0.0)
    assert decision.approach(crossing, 1.109, 0.003, 0.0) and decision.holding
    assert not decision.update_hold(crossing, 0.1, moving)
    # Seen moving away to the side: it has gone by, cross.
    decision.watch(np.array([[1.3, 1.15]]), 0.2)
    assert decision.update_hold(crossing, 0.2, moving) and decision.crossing_now
    decision.update_cross(crossing, 1.5)
    assert decision.crossing_now  # not yet beyond exit + distance / 2
    decision.update_cross(crossing, 1.61)
    assert decision.state is YieldState.NONE


def test_a_hold_ends_after_the_patience_without_motion_and_drops_the_sweep():
    params = YieldParams(patience_s=2.0)
    decision, moving = YieldDecision(params), MovingObstacles(params)
    moving.sweep.add(np.column_stack((np.full(8, 1.3), np.linspace(0.7, 1.3, 8))), 0.0)
    moving.last_motion_s = 0.0
    path, s = straight_path()
    crossing = decision.crossing(path, s, 1.0, moving.sweep)
    assert decision.approach(crossing, 1.109, 0.003, 0.0)
    assert not decision.update_hold(crossing, 1.9, moving)
    assert decision.update_hold(crossing, 2.1, moving) and decision.state is YieldState.NONE
    assert len(moving.sweep) == 0


def test_yield_settings_are_validated():
    with pytest.raises(ValueError, match=r"YieldParams\.speed_factor"):
        YieldParams(speed_factor=0.5)
    with pytest.raises(ValueError, match=r"YieldParams\.enabled"):
        YieldParams(enabled=1)
    with pytest.raises(ValueError, match=r"YieldParams\.distance_m"):
        YieldParams(distance_m=-0.1)
