"""Stall and loop detection, the navigator's watchdog (beyond the paper).

:class:`ProgressChecker` has the shape of Nav2's ``SimpleProgressChecker``: ``check(pose,
time)`` says whether the robot is making progress (it has left a circle of ``radius_m`` around
where it was when it last did, or the ``time_allowance_s`` has not run out yet), ``reset()``
starts afresh. :class:`LoopDetector` is Bug1's test for a goal it cannot reach this way: in
one avoidance, the robot has come back to its own trace after driving round an obstacle.
Pure numpy.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class ProgressChecker:
    """Whether the robot is making progress.

    Args:
        radius_m: Moving farther than this from the last anchor is progress (m)...
        time_allowance_s: ...and staying within it is not, once this long has passed (s).
    """

    def __init__(self, radius_m: float, time_allowance_s: float) -> None:
        self.radius_m = float(radius_m)
        self.time_allowance_s = float(time_allowance_s)
        self.reset()

    def reset(self) -> None:
        """Forgets the anchor: the next :meth:`check` sets it."""
        self._anchor_xy: np.ndarray | None = None
        self._anchor_s = 0.0

    def check(self, pose: Sequence[float], time_s: float) -> bool:
        """Whether the robot at ``pose`` (x_m, y_m, ...) at ``time_s`` is making progress.

        The anchor moves with the robot whenever it leaves the circle; when the allowance runs
        out it is ``False`` once, and the allowance starts again from now.
        """
        xy = np.asarray(pose, dtype=float)[:2]
        if self._anchor_xy is None or np.hypot(*(xy - self._anchor_xy)) > self.radius_m:
            self._anchor_xy, self._anchor_s = xy.copy(), time_s
            return True
        if time_s - self._anchor_s < self.time_allowance_s:
            return True
        self._anchor_s = time_s
        return False


class LoopDetector:
    """Whether the robot has come back onto its own trace.

    Args:
        step_m: The trace keeps a point every this far (m).
        length_m: A return counts only to the part of the trace driven at least this long ago
            (m)...
        radius_m: ...and when the robot comes within this of it (m).
    """

    def __init__(self, step_m: float, length_m: float, radius_m: float) -> None:
        self.step_m, self.length_m, self.radius_m = float(step_m), float(length_m), float(radius_m)
        self.stop()

    def stop(self) -> None:
        """No trace: :meth:`check` is ``False`` until :meth:`start`."""
        self._trace = np.zeros((0, 2))
        self._driven_m = np.zeros(0)

    def start(self, xy: Sequence[float]) -> None:
        """A new trace from ``xy``."""
        self._trace = np.asarray(xy, dtype=float)[None, :2].copy()
        self._driven_m = np.zeros(1)

    @property
    def trace(self) -> np.ndarray:
        """The trace's points (K, 2), oldest first."""
        return self._trace.copy()

    def check(self, xy: Sequence[float]) -> bool:
        """Extends the trace to ``xy`` (every ``step_m``); ``True`` when that closes a loop, and
        the trace starts again from ``xy``."""
        if not len(self._trace):
            return False
        xy = np.asarray(xy, dtype=float)[:2]
        step = float(np.hypot(*(xy - self._trace[-1])))
        if step < self.step_m:
            return False
        driven = self._driven_m[-1] + step
        old = self._driven_m <= driven - self.length_m
        if old.any() and np.hypot(*(self._trace[old] - xy).T).min() < self.radius_m:
            self.start(xy)
            return True
        self._trace = np.vstack((self._trace, xy))
        self._driven_m = np.append(self._driven_m, driven)
        return False
