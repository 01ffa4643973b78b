"""Yielding to movers as a decision on predicted time windows.

A mover (a moving obstacle track: centre, velocity, extent) sweeps a *corridor* over the next
``horizon_s``: the points its centre passes at constant velocity, widened by its extent, the
robot's radius and a margin. Each point ``q`` of the reference path ahead lies in the corridor
during a time window ``[t_lo(q), t_hi(q)]`` (when the mover's centre is within that width of
``q``, exact for a straight constant-velocity motion); the robot, following the reference,
reaches ``q`` at ``tau(q)``. The two are in conflict at ``q`` when ``tau(q)`` falls within the
window widened by ``time_margin_s`` on both sides. The decision, over every mover, is

- ``CLEAR``: no corridor crosses the path ahead;
- ``BEFORE`` / ``BEHIND``: corridors cross it, but the robot, at the reference's own pace,
  reaches every such point before the mover (less the margin) or after it has gone;
- ``HURRY``: it does so only at ``speed_factor`` times the pace: across in a hurry, first;
- ``WAIT``: otherwise, with the robot short of the conflicting corridor: it waits at
  ``s_wait_m``, ``buffer_m`` short of where the path enters it (outside it, never on the line);
- ``BACK``: the same with the robot already inside the corridor: it backs out to
  ``s_wait_m``, behind it.

Waiting until the mover's corridor no longer crosses the path is passing behind it: the
decision is made again every control period on the latest tracks. Pure numpy.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Sequence

import numpy as np

from khepera_mj.navigation.params import PassageParams


class Passage(enum.Enum):
    """What the robot does about the movers' corridors across its path."""

    CLEAR = "clear"
    BEFORE = "before"
    BEHIND = "behind"
    HURRY = "hurry"
    WAIT = "wait"
    BACK = "back"

    @property
    def goes(self) -> bool:
        """Whether the robot goes on along its path (at its pace, or hurrying)."""
        return self in (Passage.CLEAR, Passage.BEFORE, Passage.BEHIND, Passage.HURRY)


@dataclasses.dataclass(frozen=True)
class PassageDecision:
    """The decision of one control period.

    Attributes:
        passage: What to do.
        s_wait_m: Where to wait or back out to (arc length, m); ``None`` unless ``WAIT`` or
            ``BACK``.
        s_enter_m: Where the path enters the first conflicting corridor (m), or ``None``.
        s_exit_m: ...and where it leaves it (m), or ``None``.
    """

    passage: Passage
    s_wait_m: float | None = None
    s_enter_m: float | None = None
    s_exit_m: float | None = None


def occupancy_windows(
    points: np.ndarray,
    centre_m: np.ndarray,
    velocity_mps: np.ndarray,
    half_width_m: float,
    horizon_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """When a mover's centre is within ``half_width_m`` of each point, over ``[0, horizon_s]``.

    The centre moves as ``centre + velocity t``; the window of point ``q`` is the interval of
    ``t`` where ``|q - centre - velocity t| <= half_width_m``, clipped to the horizon.

    Args:
        points: Points (P, 2), world frame (m).
        centre_m: The mover's centre now (2,), m.
        velocity_mps: Its velocity (2,), m/s.
        half_width_m: The corridor's half-width (m).
        horizon_s: How far ahead it is predicted (s).

    Returns:
        ``(t_lo, t_hi)`` (P,) each, s; ``nan`` for a point the mover never comes that near to
        within the horizon.
    """
    q = np.asarray(points, dtype=float).reshape(-1, 2) - np.asarray(centre_m, dtype=float)
    u = np.asarray(velocity_mps, dtype=float)
    a = float(u @ u)
    c = (q * q).sum(axis=1) - half_width_m**2
    if a < 1e-12:  # at rest: a point is inside all along or never
        lo = np.where(c <= 0.0, 0.0, np.nan)
        return lo, np.where(c <= 0.0, horizon_s, np.nan)
    b = q @ u
    disc = b * b - a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    lo = np.maximum((b - root) / a, 0.0)
    hi = np.minimum((b + root) / a, horizon_s)
    never = (disc < 0.0) | (hi < lo)
    return np.where(never, np.nan, lo), np.where(never, np.nan, hi)


def decide_passage(
    path: np.ndarray,
    path_s: np.ndarray,
    times_s: np.ndarray,
    s_robot_m: float,
    movers: Sequence,
    robot_radius_m: float,
    params: PassageParams,
    hurrying: bool = False,
) -> PassageDecision:
    """Whether to go, hurry, wait or back out, for the movers' corridors across the path.

    Args:
        path: The reference path around the robot (P, 2), from some way behind it (where it
            came from, to find where it entered a corridor it is in) to some way ahead (m)...
        path_s: ...the arc length of each point (P,), increasing (m)...
        times_s: ...and when the reference reaches each point, counted from now (P,), s
            (those behind the robot are not read).
        s_robot_m: The robot's arc length on the path (m).
        movers: Moving tracks (``position_m``, ``velocity_mps``, ``radius_m`` each).
        robot_radius_m: The robot's body radius (m).
        params: The ``passage`` settings.
        hurrying: Whether the robot is already hurrying across (then ``HURRY`` holds with half
            the time margin: it does not turn back midway over a few hundredths of a second).

    Returns:
        The decision (see the module docstring).
    """
    p = params
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    path_s = np.asarray(path_s, dtype=float)
    tau = np.asarray(times_s, dtype=float)
    if len(path) == 0 or not movers:
        return PassageDecision(Passage.CLEAR)
    margin_hurry = 0.5 * p.time_margin_s if hurrying else p.time_margin_s
    ahead = path_s >= s_robot_m - 1e-9
    in_corridor = np.zeros(len(path), dtype=bool)
    conflict = np.zeros(len(path), dtype=bool)
    conflict_hurry = np.zeros(len(path), dtype=bool)
    before = np.ones(len(path), dtype=bool)  # every point ahead reached before its window
    fast = tau / p.speed_factor
    for mover in movers:
        width = float(mover.radius_m) + robot_radius_m + p.margin_m
        lo, hi = occupancy_windows(path, mover.position_m, mover.velocity_mps, width, p.horizon_s)
        inside = ~np.isnan(lo)
        in_corridor |= inside
        lo_, hi_ = np.where(inside, lo, np.inf), np.where(inside, hi, -np.inf)
        m = p.time_margin_s
        conflict |= inside & ahead & (tau >= lo_ - m) & (tau <= hi_ + m)
        conflict_hurry |= (
            inside & ahead & (fast >= lo_ - margin_hurry) & (fast <= hi_ + margin_hurry)
        )
        before &= ~(inside & ahead) | (tau < lo_ - m)
    if not (in_corridor & ahead).any():
        return PassageDecision(Passage.CLEAR)
    if not conflict.any():
        return PassageDecision(Passage.BEFORE if before.all() else Passage.BEHIND)
    # The corridor the first conflict lies in: the run of in-corridor points around it.
    k = int(np.argmax(conflict))
    k_in = k
    while k_in > 0 and in_corridor[k_in - 1]:
        k_in -= 1
    k_out = k
    while k_out < len(path) - 1 and in_corridor[k_out + 1]:
        k_out += 1
    s_enter, s_exit = float(path_s[k_in]), float(path_s[k_out])
    if not conflict_hurry.any():
        return PassageDecision(Passage.HURRY, None, s_enter, s_exit)
    s_wait = max(s_enter - p.buffer_m, 0.0)
    if s_robot_m > s_enter:  # inside it: back out the way the robot came, behind its edge
        return PassageDecision(Passage.BACK, s_wait, s_enter, s_exit)
    return PassageDecision(Passage.WAIT, s_wait, s_enter, s_exit)
