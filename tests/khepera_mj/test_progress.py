"""The watchdog's two tests on their own: stalls and loops."""

from __future__ import annotations

import numpy as np

from khepera_mj.navigation.progress import LoopDetector, ProgressChecker


def test_progress_fails_once_per_allowance_while_the_robot_stays_put():
    checker = ProgressChecker(radius_m=0.1, time_allowance_s=6.0)
    times = np.arange(0.0, 13.0, 0.5)
    results = [checker.check((1.0, 1.0, 0.0), t) for t in times]
    failed = times[~np.asarray(results)]
    np.testing.assert_allclose(failed, [6.0, 12.0])


def test_moving_out_of_the_circle_is_progress_and_reset_forgets_the_anchor():
    checker = ProgressChecker(radius_m=0.1, time_allowance_s=1.0)
    assert checker.check((0.0, 0.0), 0.0)
    assert checker.check((0.05, 0.0), 0.9)
    assert checker.check((0.2, 0.0), 1.5)  # left the circle: a new anchor
    assert checker.check((0.2, 0.0), 2.4) and not checker.check((0.2, 0.0), 2.5)
    checker.reset()
    assert checker.check((0.2, 0.0), 2.6) and checker.check((0.2, 0.0), 3.5)


def test_a_loop_is_a_return_to_the_trace_after_driving_far_enough():
    loops = LoopDetector(step_m=0.05, length_m=1.0, radius_m=0.1)
    assert not loops.check((0.0, 0.0))  # no trace before start()
    loops.start((0.0, 0.0))
    # Round a circle of 0.25 m radius (1.57 m): back at the start after the whole circle.
    angles = np.linspace(0.0, 2 * np.pi, 64)[1:]
    closed_at = None
    for a in angles:
        if loops.check((0.25 * np.sin(a), 0.25 - 0.25 * np.cos(a))):
            closed_at = a
            break
    assert closed_at is not None and closed_at > np.pi  # not before it has driven length_m
    assert len(loops.trace) == 1  # the trace starts again where the loop closed


def test_driving_straight_on_is_no_loop():
    loops = LoopDetector(step_m=0.05, length_m=1.0, radius_m=0.1)
    loops.start((0.0, 0.0))
    assert not any(loops.check((x, 0.0)) for x in np.arange(0.01, 3.0, 0.01))
    loops.stop()
    assert len(loops.trace) == 0
