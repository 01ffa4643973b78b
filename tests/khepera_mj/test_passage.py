"""The time-window decision on movers' corridors: exact cases on a straight path."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from khepera_mj.navigation.params import PassageParams
from khepera_mj.navigation.passage import Passage, decide_passage, occupancy_windows

ROBOT_RADIUS_M = 0.07
PARAMS = PassageParams(margin_m=0.03, time_margin_s=0.5, speed_factor=2.0, buffer_m=0.05)
WIDTH_M = 0.0 + ROBOT_RADIUS_M + PARAMS.margin_m  # a mover of no extent: 0.1 m


@dataclasses.dataclass(frozen=True)
class Mover:
    position_m: np.ndarray
    velocity_mps: np.ndarray
    radius_m: float = 0.0


def straight_path(s_from: float = -0.4, s_to: float = 1.0, step: float = 0.01):
    """The x axis from ``s_from`` to ``s_to``, run at 0.1 m/s: the robot is at s = 0."""
    s = np.arange(s_from, s_to + 1e-9, step)
    return np.column_stack((s, np.zeros_like(s))), s, s / 0.1


def test_occupancy_window_of_a_point_on_a_perpendicular_line_is_exact():
    # Crossing x = 0.5 upwards at 0.1 m/s from y = -0.5: the centre is within 0.1 m of (0.5, 0)
    # from t = 4 to t = 6 s; of (0.55, 0) (0.05 off its line) for 2 * sqrt(0.1^2 - 0.05^2) / 0.1 s.
    lo, hi = occupancy_windows(
        np.array([[0.5, 0.0], [0.55, 0.0], [0.7, 0.0]]), [0.5, -0.5], [0.0, 0.1], 0.1, 10.0
    )
    half = np.sqrt(0.1**2 - 0.05**2) / 0.1
    np.testing.assert_allclose(lo[:2], [4.0, 5.0 - half])
    np.testing.assert_allclose(hi[:2], [6.0, 5.0 + half])
    assert np.isnan(lo[2]) and np.isnan(hi[2])  # 0.2 m off its line: never within 0.1 m


def test_occupancy_window_is_clipped_to_now_and_the_horizon():
    # Receding from the point it sits on: inside from now until it is 0.1 m away (1 s).
    lo, hi = occupancy_windows(np.array([[0.0, 0.0]]), [0.0, 0.0], [0.1, 0.0], 0.1, 10.0)
    np.testing.assert_allclose([lo[0], hi[0]], [0.0, 1.0])
    # Arriving after the horizon: never, within it.
    lo, _ = occupancy_windows(np.array([[0.0, 0.0]]), [-3.0, 0.0], [0.1, 0.0], 0.1, 10.0)
    assert np.isnan(lo[0])
    # At rest on it: all along.
    lo, hi = occupancy_windows(np.array([[0.0, 0.0]]), [0.05, 0.0], [0.0, 0.0], 0.1, 10.0)
    np.testing.assert_allclose([lo[0], hi[0]], [0.0, 10.0])


def decide(mover: Mover, s_robot: float = 0.0, hurrying: bool = False):
    path, s, t = straight_path()
    return decide_passage(
        path, s, t - s_robot / 0.1, s_robot, [mover], ROBOT_RADIUS_M, PARAMS, hurrying
    )


def test_no_mover_or_a_mover_far_off_the_path_is_clear():
    path, s, t = straight_path()
    assert decide_passage(path, s, t, 0.0, [], ROBOT_RADIUS_M, PARAMS).passage is Passage.CLEAR
    # Moving along y = 0.5, parallel to the path: its corridor never reaches it.
    assert decide(Mover(np.array([0.0, 0.5]), np.array([0.1, 0.0]))).passage is Passage.CLEAR


def test_a_mover_that_comes_after_the_horizon_is_clear():
    # From y = -1.5 at 0.1 m/s it comes within 0.1 m of the path at 14 s: beyond 6 s.
    assert decide(Mover(np.array([0.5, -1.5]), np.array([0.0, 0.1]))).passage is Passage.CLEAR


def test_passes_before_a_mover_that_comes_late():
    # The robot is in the corridor around x = 0.2 (x in [0.1, 0.3]) from 1 to 3 s; the mover,
    # from y = -0.5 at 0.1 m/s, is within 0.1 m of (0.2, 0) from 4 s: 1 s after, more than the
    # 0.5 s margin.
    decision = decide(Mover(np.array([0.2, -0.5]), np.array([0.0, 0.1])))
    assert decision.passage is Passage.BEFORE


def test_passes_behind_a_mover_that_has_almost_gone():
    # Moving away from the path at 0.1 m/s, 0.05 m past it: inside the corridor over
    # x in (0.41, 0.59) for 0.5 s more; the robot is there after 4.1 s.
    decision = decide(Mover(np.array([0.5, 0.05]), np.array([0.0, 0.1])))
    assert decision.passage is Passage.BEHIND


def test_hurries_across_when_only_the_faster_pace_passes_before():
    # From y = -0.55 the mover is within 0.1 m of (0.5, 0) from 4.5 to 6.5 s: the robot, there
    # at 5 s, would meet it; at twice the pace it is there at 2.5 s and out of the corridor
    # (x = 0.6) at 3 s, before the mover comes near (0.6, 0) at 5.5 s.
    decision = decide(Mover(np.array([0.5, -0.55]), np.array([0.0, 0.1])))
    assert decision.passage is Passage.HURRY
    assert decision.s_enter_m == pytest.approx(0.4, abs=0.011)
    assert decision.s_exit_m == pytest.approx(0.6, abs=0.011)


WAITED_FOR = Mover(np.array([0.3, -0.3]), np.array([0.0, 0.1]))  # on (0.3, 0) from 2 to 4 s


def test_waits_outside_the_corridor_of_a_mover_it_would_meet():
    # The robot would be at x = 0.3 at 3 s (at the pace) or 1.5 s (hurrying), within 0.5 s of
    # the mover's 2-4 s there: it waits buffer_m short of x = 0.2, where the path enters the
    # corridor (0.1 m on each side of x = 0.3).
    decision = decide(WAITED_FOR)
    assert decision.passage is Passage.WAIT
    assert decision.s_enter_m == pytest.approx(0.2, abs=0.011)
    assert decision.s_wait_m == pytest.approx(0.2 - PARAMS.buffer_m, abs=0.011)
    # The waiting point is outside the corridor: farther than its half-width from the line.
    assert abs(decision.s_wait_m - 0.3) > WIDTH_M


def test_backs_out_of_the_corridor_when_inside_it_and_the_mover_is_near():
    # The robot is at x = 0.45, inside the corridor of a mover crossing x = 0.5 that is 0.2 m
    # off the path and comes at 0.2 m/s: within 0.1 m of (0.5, 0) from 0.5 s, before even a
    # hurried robot is past it. Back out, behind x = 0.4 where it entered.
    decision = decide(Mover(np.array([0.5, -0.2]), np.array([0.0, 0.2])), s_robot=0.45)
    assert decision.passage is Passage.BACK
    assert decision.s_enter_m == pytest.approx(0.4, abs=0.011)
    assert decision.s_wait_m == pytest.approx(0.4 - PARAMS.buffer_m, abs=0.011)


def test_the_worst_of_several_movers_decides():
    gone = Mover(np.array([0.7, 0.05]), np.array([0.0, 0.1]))  # passed behind
    path, s, t = straight_path()
    alone = decide_passage(path, s, t, 0.0, [gone], ROBOT_RADIUS_M, PARAMS)
    both = decide_passage(path, s, t, 0.0, [gone, WAITED_FOR], ROBOT_RADIUS_M, PARAMS)
    assert alone.passage is Passage.BEHIND
    assert both.passage is Passage.WAIT
    assert both.s_enter_m == pytest.approx(0.2, abs=0.011)


def test_hurrying_keeps_on_with_half_the_time_margin():
    # Hurrying across x = 0.5 (0.4 to 0.6 at 2-3 s) with a mover from y = -0.4 at 0.1 m/s:
    # its window at (x, 0) opens at 4 - sqrt(0.1^2 - (x - 0.5)^2) / 0.1 s, at most 0.38 s
    # after the hurried robot is there (at x = 0.545): a fresh decision (0.5 s margin) does
    # not go, one already hurrying (0.25 s) goes on.
    mover = Mover(np.array([0.5, -0.4]), np.array([0.0, 0.1]))
    assert decide(mover).passage is not Passage.HURRY
    assert decide(mover, hurrying=True).passage is Passage.HURRY


def test_mover_extent_widens_the_corridor():
    wide = dataclasses.replace(WAITED_FOR, radius_m=0.05)
    decision = decide(wide)
    assert decision.passage is Passage.WAIT
    assert decision.s_enter_m == pytest.approx(0.15, abs=0.011)


def test_bad_params_name_the_field():
    with pytest.raises(ValueError, match=r"PassageParams\.speed_factor"):
        PassageParams(speed_factor=0.5)
    with pytest.raises(ValueError, match=r"PassageParams\.horizon_s"):
        PassageParams(horizon_s=0.0)
