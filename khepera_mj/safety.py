"""A safety shield between the controllers and the motors (beyond the paper).

The paper's avoider and wall-follower are rule tables tuned on a dense, idealised sensor; on a
Khepera IV with eight IR rays 45 deg apart they can still drive the body into an obstacle that
hides between two rays (Table II's "front Near, side Medium" cell, for example, drives straight
on at S_v). The shield keeps whatever the controller asked for, except the part of the forward
(or backward) speed that would bring the body within ``stop_distance_m`` of an obstacle during
the next ``horizon_s``, predicted on the commanded arc. Turning in place never moves a round
robot's body into anything, so the turn rate is kept and only the linear speed is scaled.

It sits after the navigator as a command filter (the way Nav2's collision monitor sits after a
controller): :class:`SafetyShield` takes the navigator's :class:`NavigatorStep` and returns it
with the wheel speeds filtered; :func:`shield` is the filter on its own. Pure numpy: obstacle
points come from the rangefinders (and the navigator's memory), the known map is queried
exactly.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from controllers.kinematics import unicycle_from_wheel_speeds, wheel_speeds_from_unicycle
from controllers.types import WheelSpeeds
from khepera_mj.geometry import KHEPERA_IV, RobotGeometry
from planners.world import WorldMap

if TYPE_CHECKING:
    from khepera_mj.navigation.navigator import NavigatorStep
    from khepera_mj.navigation.tracks import Track

#: Towards an obstacle faster than this (m/s) counts as driving into it (passive safety).
APPROACH_MPS = 0.02
#: A move opens the gap when it adds more than this to the clearance (m).
_TOLERANCE_M = 1e-4
#: Heading changes (rad) searched, nearest first, for a way out when the shield stops a robot
#: (signs relative to the side tried first).
_FREE_HEADING_TURNS_RAD = tuple(
    sign * math.radians(deg) for deg in range(5, 181, 5) for sign in (1.0, -1.0)
)


@dataclasses.dataclass(frozen=True)
class ShieldParams:
    """Settings of the safety shield.

    Attributes:
        enabled: Filter the navigator's commands (``False`` sends them as they are).
        stop_distance_m: The body must stay at least this far from every obstacle point (m).
            Once closer than that, a move passes that opens the gap; when none does, one
            that keeps at least ``slide_distance_m`` (sliding along a wall or through a slot).
        slide_distance_m: See ``stop_distance_m`` (m, at most the stop distance).
        horizon_s: How far ahead the commanded arc is predicted (s).
        samples: Points along the predicted arc that are checked.
        scales: Fractions of the commanded linear speed tried, largest first.
        moving_horizon_s: How far ahead a moving obstacle's motion is predicted (s).
        moving_margin_m: Extra clearance kept from a moving obstacle (m).
        escape_speed_mps: Top speed of the "back off" and "go on" escapes (m/s), tried at a
            third, two thirds and all of it (passive safety, see :func:`shield`).
        steer_turns_radps: When no fraction of the commanded linear speed keeps clear and
            nothing moves, the turn rate is changed by these amounts (rad/s, to either side,
            smallest first) and the nearest command that keeps clear is sent; empty: none tried.
        unstick_turn_radps: While avoiding, with the way ahead blocked (nothing of the linear
            speed let through) and hardly any turn asked for, the robot turns in place at this
            rate (rad/s) instead.
    """

    enabled: bool = True
    stop_distance_m: float = 0.012
    slide_distance_m: float = 0.006
    horizon_s: float = 0.4
    samples: int = 5
    scales: tuple[float, ...] = (1.0, 0.7, 0.45, 0.25, 0.1, 0.0)
    moving_horizon_s: float = 1.2
    moving_margin_m: float = 0.03
    escape_speed_mps: float = 0.2
    steer_turns_radps: tuple[float, ...] = (0.25, 0.5, 1.0, 1.5, 2.0)
    unstick_turn_radps: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ValueError(f"enabled: expected a bool, got {self.enabled!r}")
        for name in ("horizon_s", "moving_horizon_s", "unstick_turn_radps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
        if not (math.isfinite(self.stop_distance_m) and self.stop_distance_m >= 0):
            raise ValueError(f"stop_distance_m: expected >= 0, got {self.stop_distance_m!r}")
        if any(not (math.isfinite(dw) and dw > 0) for dw in self.steer_turns_radps) or list(
            self.steer_turns_radps
        ) != sorted(self.steer_turns_radps):
            raise ValueError(
                "steer_turns_radps: expected increasing finite numbers > 0, "
                f"got {self.steer_turns_radps}"
            )
        if not (0.0 <= self.slide_distance_m <= self.stop_distance_m):
            raise ValueError(
                f"slide_distance_m: expected between 0 and stop_distance_m "
                f"({self.stop_distance_m}), got {self.slide_distance_m!r}"
            )
        if self.samples < 1:
            raise ValueError(f"samples: expected >= 1, got {self.samples!r}")
        if (
            not self.scales
            or self.scales[-1] != 0.0
            or list(self.scales) != sorted(self.scales, reverse=True)
        ):
            raise ValueError(
                f"scales: expected decreasing fractions ending in 0, got {self.scales}"
            )


def predicted_positions(
    pose: np.ndarray, v_mps: float, w_radps: float, times_s: np.ndarray
) -> np.ndarray:
    """Positions (K, 2) on the arc driven at constant (v, w) from ``pose`` (eq. 1, exact)."""
    return _Arcs(pose, w_radps, times_s).positions(v_mps)


class _Arcs:
    """The arcs driven from ``pose`` at turn rate ``w_radps`` and any linear speed, sampled at
    ``times_s``: what does not depend on the speed (the heading's sine and cosine, the chord's
    sinc factor) is worked out once for the speeds the shield tries."""

    def __init__(self, pose: np.ndarray, w_radps: float, times_s: np.ndarray) -> None:
        x, y, a = pose
        half = 0.5 * w_radps * times_s
        # np.sinc(half / pi), spelled out (the same operations, without its wrapper's cost).
        arg = np.pi * (half / np.pi)
        arg = np.where(arg, arg, _EPS)
        heading = a + half
        self._x, self._y, self._times = x, y, times_s
        self._sinc, self._cos, self._sin = np.sin(arg) / arg, np.cos(heading), np.sin(heading)

    def positions(self, v_mps: float) -> np.ndarray:
        """Positions (K, 2) on the arc driven at ``v_mps``."""
        return self.positions_many(np.array([v_mps], dtype=float))[0]

    def positions_many(self, speeds_mps: np.ndarray) -> np.ndarray:
        """Positions (V, K, 2) on the arcs driven at each of the speeds (V,)."""
        chord = speeds_mps[:, None] * self._times * self._sinc
        out = np.empty((*chord.shape, 2))
        out[..., 0] = self._x + chord * self._cos
        out[..., 1] = self._y + chord * self._sin
        return out


_EPS = float(np.finfo(float).eps)


def time_to_collision(
    relative_position_m: np.ndarray, relative_velocity_mps: np.ndarray, radius_m: float
) -> float:
    """When two discs in straight-line relative motion first touch (exact).

    Args:
        relative_position_m: The other's centre relative to this one's (2,), m.
        relative_velocity_mps: The other's velocity relative to this one's (2,), m/s.
        radius_m: The sum of the two radii (m): they touch at this distance.

    Returns:
        The earliest time >= 0 (s) at which the centres are ``radius_m`` apart: 0 when they
        already overlap, ``inf`` when they never touch.
    """
    p = np.asarray(relative_position_m, dtype=float)
    v = np.asarray(relative_velocity_mps, dtype=float)
    c = float(p @ p) - radius_m**2
    if c <= 0.0:
        return 0.0
    a, b = float(v @ v), float(p @ v)
    if a == 0.0 or b >= 0.0:  # at rest relative to each other, or moving apart
        return math.inf
    disc = b * b - a * c
    if disc < 0.0:
        return math.inf
    return (-b - math.sqrt(disc)) / a


def shield(
    pose: np.ndarray,
    wheels: WheelSpeeds,
    points: np.ndarray,
    known_map: WorldMap | None,
    params: ShieldParams,
    moving_points: np.ndarray | None = None,
    moving_velocity_mps: np.ndarray | None = None,
    geometry: RobotGeometry = KHEPERA_IV,
    tracks: Sequence[Track] = (),
    prefer_turn: int = 0,
) -> tuple[WheelSpeeds, float]:
    """Scales the commanded linear speed down until the predicted arc stays clear.

    Static points are checked over ``horizon_s``. Points of an obstacle seen moving (with its
    estimated velocity) and moving obstacle tracks (centre, velocity, extent) are predicted
    forward over ``moving_horizon_s``; the shield never lets through a command whose
    predicted arc comes within the stop distance plus ``moving_margin_m`` of them.

    When no scaled command keeps clear and nothing moves, the nearest command with another
    turn rate (``steer_turns_radps``) that keeps clear is sent; failing that, a robot already
    inside the stop distance may keep just ``slide_distance_m``; failing that, it turns in
    place (at ``unstick_turn_radps``) towards the nearest heading from which driving straight
    on keeps clear, or, with none, as commanded. When no scaled command keeps clear
    of what moves, the robot gets out of the way (passive safety): of "stop", "back off" and
    "go on", those that do not drive towards a mover within reach faster than
    :data:`APPROACH_MPS`, it takes the one that keeps the largest predicted clearance.

    Args:
        pose: ``(x_m, y_m, heading_rad)``, world frame.
        wheels: Commanded wheel speeds (m/s).
        points: Static obstacle points (N, 2) from the sensors (world frame, m).
        known_map: The known map, checked exactly; ``None`` to use the points alone.
        params: Shield settings.
        moving_points: Points (M, 2) of an obstacle seen moving, or ``None``.
        moving_velocity_mps: Its estimated velocity (2,), world frame (m/s).
        geometry: The robot's body radius and wheel base.
        tracks: Moving obstacle tracks (:class:`~khepera_mj.navigation.tracks.Track`).
        prefer_turn: Of two equal changes of turn rate or heading, the side tried first: +1
            left, -1 right, 0 the side the command turns to (right when it goes straight).

    Returns:
        The wheel speeds to send and the fraction of the linear speed that was kept (1.0 when
        the shield did not intervene; negative when it backed off).
    """
    base = geometry.wheel_base_m
    v, w = unicycle_from_wheel_speeds(wheels, base)
    needed = geometry.body_radius_m + params.stop_distance_m
    movers = _movers(moving_points, moving_velocity_mps, tracks)
    moving = bool(movers)
    if v == 0.0 and not moving:
        return wheels, 1.0
    here = _clearance(pose[None, :2], points, known_map)[0]
    if not moving and here - _reach(v, params.horizon_s) >= needed:
        return wheels, 1.0  # the command's arc cannot come within the stop distance
    checks = _Checks(pose, points, known_map, params, movers, needed, w, here)
    clearance_for, prefetch = checks.clearance_for, checks.prefetch
    slide = geometry.body_radius_m + params.slide_distance_m

    def keeps_clear(static: float, sliding: bool = False) -> bool:
        """The stop distance kept, or, already inside it, the gap opened; ``sliding``: or
        the slide distance kept."""
        if static >= needed:
            return True
        return here < needed and (static > here + _TOLERANCE_M or (sliding and static >= slide))

    for k, scale in enumerate(params.scales):
        if scale == 0.0 and not moving and v != 0.0:
            break  # standing still is the last resort, after the steering below
        if k == 1 and v != 0.0:  # the command itself did not pass: the rest at once
            prefetch([f * v for f in params.scales[1:] if moving or f != 0.0], w)
        static, dynamic = clearance_for(scale * v)
        if (keeps_clear(static) or v == 0.0) and dynamic >= needed + params.moving_margin_m:
            if scale == 1.0:
                return wheels, 1.0
            return wheel_speeds_from_unicycle(scale * v, w, base), scale
        if v == 0.0:
            break
    if not moving:
        # Nothing moves: the nearest command that keeps clear (a safety filter projects the
        # command onto the admissible set), so that a robot whose tracker points it at a wall
        # it is close to goes on instead of standing still: another turn rate (least change
        # first, then the most speed); then, already inside the stop distance (a slot, an
        # obstacle seen late), the same commands keeping only the slide distance; then a turn
        # in place towards the nearest heading from which driving straight on keeps clear.
        side = prefer_turn or (1 if w > 0.0 else -1)
        turns = _turns(w, params.steer_turns_radps, side)
        for sliding, tried in ((False, turns), (True, (w, *turns))):
            for w_try in tried:
                prefetch([scale * v for scale in params.scales[:-1]], w_try)
                for scale in params.scales[:-1]:
                    static, _ = clearance_for(scale * v, w_try)
                    if keeps_clear(static, sliding):
                        return wheel_speeds_from_unicycle(scale * v, w_try, base), scale
        probe = math.copysign(params.scales[-2] * abs(v), v)
        # Within reach of nothing (see _Checks.clearance_for), every heading keeps clear.
        clear_ahead = here - checks.reach(probe) >= needed
        for sliding in (False, True):
            for turn in _FREE_HEADING_TURNS_RAD:
                turn *= side
                if not clear_ahead:
                    heading = np.array([pose[0], pose[1], pose[2] + turn])
                    arc = predicted_positions(heading, probe, 0.0, checks.times)
                if clear_ahead or keeps_clear(_clearance(arc, points, known_map).min(), sliding):
                    rate = math.copysign(params.unstick_turn_radps, turn)
                    return wheel_speeds_from_unicycle(0.0, rate, base), 0.0
        return wheel_speeds_from_unicycle(0.0, w, base), 0.0
    # Passive safety: no command keeps clear of what moves; get out of its way without
    # driving into anything: of the escapes (standing still, backing off or going on at each
    # of the escape speeds) those that keep clear of the static obstacles and do not close on
    # a mover, the one whose predicted clearance is largest (any that keeps the stop distance
    # and margin will do: then the one nearest the command).
    safe = needed + params.moving_margin_m
    best_v, best = 0.0, (-np.inf, 0.0)
    escapes = _escapes(params.escape_speed_mps)
    prefetch(list(escapes), w)
    for v_try in escapes:
        static, dynamic = clearance_for(v_try)
        if static < min(needed, here):
            continue
        if v_try != 0.0 and checks.drives_into(v_try, safe):
            continue
        score = (min(dynamic, safe), -abs(v_try - v))
        if score > best:
            best_v, best = v_try, score
    fraction = best_v / v if v != 0.0 else 0.0
    return wheel_speeds_from_unicycle(best_v, w, base), float(fraction)


def _turns(w_radps: float, offsets_radps: tuple[float, ...], side: int) -> tuple[float, ...]:
    """The turn rates tried instead of ``w_radps``: each offset to either side, nearest
    first, ``side`` (+1 left, -1 right) before the other."""
    return tuple(w_radps + sign * side * dw for dw in offsets_radps for sign in (1.0, -1.0))


def _escapes(speed_mps: float) -> tuple[float, ...]:
    """Linear speeds tried when nothing else keeps clear: at rest first, then backing off and
    going on at a third, two thirds and all of ``speed_mps``."""
    steps = (speed_mps / 3.0, 2.0 * speed_mps / 3.0, speed_mps)
    return (0.0, *(sign * s for s in steps for sign in (-1.0, 1.0)))


def _movers(
    moving_points, moving_velocity_mps, tracks
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """What moves, as (points (M, 2), velocity (2,), extent m) each."""
    movers = []
    if moving_points is not None and len(moving_points) > 0:
        movers.append((np.asarray(moving_points, float), np.asarray(moving_velocity_mps), 0.0))
    for track in tracks:
        movers.append((track.position_m[None, :], track.velocity_mps, track.radius_m))
    return movers


#: Slack (m) on the reach of a predicted arc, far above the rounding of its positions.
_REACH_SLACK_M = 1e-9


def _reach(v_mps: float, horizon_s: float) -> float:
    """A bound (m) on how far the predicted arc at ``v_mps`` takes the centre (its chord is at
    most ``|v| * horizon``): a clearance of the centre less this that keeps the stop distance
    keeps it all along the arc (clearance is 1-Lipschitz in the position)."""
    return abs(v_mps) * horizon_s * (1.0 + 1e-9) + _REACH_SLACK_M


class _Checks:
    """One shield call's clearance checks, each worked out once.

    ``clearance_for(v, w)`` is the predicted arc's (static, dynamic) clearance; the arcs'
    speed-free parts, the movers' predicted points and each answer are kept for the call, and
    :meth:`prefetch` works out several speeds of one turn rate in one array pass (the same
    numbers as one at a time).

    Args:
        pose: ``(x_m, y_m, heading_rad)``.
        points: Static obstacle points (N, 2).
        known_map: The known map, or ``None``.
        params: Shield settings.
        movers: What moves, from :func:`_movers`.
        needed_m: The robot's radius plus the stop distance (m).
        w_radps: The commanded turn rate: what :meth:`clearance_for` checks unless told.
        here_m: The clearance (m) of the robot's centre now.
    """

    def __init__(
        self,
        pose,
        points,
        known_map,
        params: ShieldParams,
        movers,
        needed_m: float,
        w_radps: float,
        here_m: float,
    ) -> None:
        self.pose, self.points, self.known_map, self.movers = pose, points, known_map, movers
        self.needed, self.w = needed_m, w_radps
        self.horizon_s = params.horizon_s
        self.times = _linspace(params.horizon_s / params.samples, params.horizon_s, params.samples)
        self.times_m = (
            _linspace(0.0, params.moving_horizon_s, 4 * params.samples) if movers else None
        )
        self.here = here_m
        self._arcs: dict[tuple[float, int], _Arcs] = {}
        self._done: dict[tuple[float, float], tuple[float, float]] = {}
        self._futures: list[np.ndarray] | None = None
        self._into: list[tuple[float, float]] | None = None

    def reach(self, v_mps: float) -> float:
        """See :func:`_reach`."""
        return _reach(v_mps, self.horizon_s)

    def clearance_for(self, v_try: float, w_try: float | None = None) -> tuple[float, float]:
        """The arc at (v, w): the least clearance (m) of its positions to the static obstacles
        and the least gap to a mover (``inf`` when nothing moves).

        The static clearance is exact, or, where the centre's clearance less the arc's reach
        keeps the stop distance already, that lower bound of it (clearance is 1-Lipschitz in
        the position): every test the shield makes of it comes out the same.
        """
        if w_try is None:
            w_try = self.w
        done = self._done.get((v_try, w_try))
        if done is None:
            self.prefetch([v_try], w_try)
            done = self._done[(v_try, w_try)]
        return done

    def prefetch(self, speeds: list[float], w_try: float) -> None:
        """Works out :meth:`clearance_for` of each speed at ``w_try`` (one array pass)."""
        done = self._done
        todo = [v for v in speeds if (v, w_try) not in done]
        if not todo:
            return
        statics: dict[float, float] = {}
        exact = []
        for v in todo:
            bound = self.here - self.reach(v)
            if bound >= self.needed:
                statics[v] = bound
            else:
                exact.append(v)
        if exact:
            positions = self._arc(w_try, 0).positions_many(np.array(exact))
            clear = _clearance(positions.reshape(-1, 2), self.points, self.known_map)
            for v, c in zip(exact, clear.reshape(len(exact), -1).min(axis=1), strict=True):
                statics[v] = c
        if not self.movers:
            for v in todo:
                done[(v, w_try)] = (statics[v], np.inf)
            return
        robot = self._arc(w_try, 1).positions_many(np.array(todo))[:, :, None, :]
        gaps = []
        for future, (_, _, extent) in zip(self._predicted(), self.movers, strict=True):
            diff = robot - future
            gap = np.hypot(diff[..., 0], diff[..., 1]).reshape(len(todo), -1).min(axis=1)
            gaps.append((gap - extent).tolist())
        for i, v in enumerate(todo):
            done[(v, w_try)] = (statics[v], min(g[i] for g in gaps))

    def _arc(self, w_try: float, which: int) -> _Arcs:
        """The arcs' speed-free parts at ``w_try``, sampled at ``times`` (``which`` 0) or
        ``times_m`` (1), once per turn rate tried."""
        key = (w_try, which)
        arc = self._arcs.get(key)
        if arc is None:
            arc = self._arcs[key] = _Arcs(self.pose, w_try, (self.times, self.times_m)[which])
        return arc

    def _predicted(self) -> list[np.ndarray]:
        """Each mover's points (K, M, 2) predicted at constant velocity at ``times_m``."""
        if self._futures is None:
            times = self.times_m[:, None, None]
            self._futures = [
                points[None, :, :] + times * velocity for points, velocity, _ in self.movers
            ]
        return self._futures

    def drives_into(self, v_mps: float, reach_m: float) -> bool:
        """Whether driving at ``v_mps`` along the heading closes on a mover that is within
        ``reach_m`` plus one second of closing, faster than :data:`APPROACH_MPS`."""
        if self._into is None:  # per mover: its nearest point's gap and direction
            pose = self.pose
            heading = np.array([math.cos(pose[2]), math.sin(pose[2])])
            into = []
            for points, _velocity, extent in self.movers:
                rel = points - pose[:2]
                distance = np.hypot(*rel.T) - extent
                k = int(np.argmin(distance))
                towards = rel[k] / max(float(np.hypot(*rel[k])), 1e-9)
                into.append((float(heading @ towards), distance[k]))
            self._into = into
        for along, distance in self._into:
            closing = v_mps * along
            if closing > APPROACH_MPS and distance < reach_m + closing:
                return True
        return False


class SafetyShield:
    """The shield as a filter on the navigator's output.

    Args:
        known_map: The known map, checked exactly.
        params: Shield settings; with ``enabled=False`` the filter passes every step through.
        geometry: The robot's body radius and wheel base.
    """

    def __init__(
        self, known_map: WorldMap, params: ShieldParams, geometry: RobotGeometry = KHEPERA_IV
    ) -> None:
        self.known_map = known_map
        self.params = params
        self.geometry = geometry

    def filter(self, pose: np.ndarray, step: NavigatorStep) -> NavigatorStep:
        """The step with its wheel speeds filtered and ``shield_scale`` set.

        The static points checked are the navigator's remembered unexpected points and, for
        each unexpected reading, the points at its range on the axis and both edge rays of the
        sensor's cone (it may come from anywhere in the cone); the obstacle seen moving is
        predicted forward. Arrived, the robot stands still and nothing is filtered. While
        avoiding, a command the shield stops entirely that asks for hardly any turn becomes a
        turn in place (``unstick_turn_radps``), to the side the avoider turns or prefers.

        Args:
            pose: ``(x_m, y_m, heading_rad)``, the pose the navigator was stepped with.
            step: What the navigator decided.
        """
        if not self.params.enabled or step.arrived:
            return step
        percept = step.percept
        memory, cones = percept.memory, percept.cone_points
        if not len(memory):
            points = cones
        elif not len(cones):
            points = memory
        else:
            points = np.vstack((memory, cones))
        wheels, kept = shield(
            np.asarray(pose, dtype=float),
            step.wheels,
            points,
            self.known_map,
            self.params,
            percept.moving_points,
            percept.moving_velocity_mps,
            self.geometry,
            percept.moving_tracks,
            prefer_turn=step.view.prefer_side if step.view is not None else 0,
        )
        if kept == 0.0 and step.view is not None:
            wheels = self._unstick(wheels, step.view.prefer_side)
        return _replaced(step, WheelSpeeds(float(wheels[0]), float(wheels[1])), kept)

    def _unstick(self, wheels: WheelSpeeds, prefer_side: int) -> WheelSpeeds:
        """With the way ahead blocked and hardly any turn asked for, turn in place."""
        base = self.geometry.wheel_base_m
        turn = self.params.unstick_turn_radps
        _, w = unicycle_from_wheel_speeds(wheels, base)
        if abs(w) >= turn / 2:
            return wheels
        # Keep the controller's own sense of turn when it has one, else the preferred side.
        side = int(np.sign(w)) if abs(w) > 1e-3 else (prefer_side or 1)
        return wheel_speeds_from_unicycle(0.0, side * turn, base)


def _replaced(step: NavigatorStep, wheels: WheelSpeeds, kept: float) -> NavigatorStep:
    """``dataclasses.replace(step, wheels=wheels, shield_scale=kept)``: a step has no
    ``__post_init__``, so its fields are copied as they are, without running the frozen
    dataclass's ``__init__`` again (most of ``replace``'s cost)."""
    cls = type(step)
    if hasattr(cls, "__post_init__") or not hasattr(step, "__dict__"):
        return dataclasses.replace(step, wheels=wheels, shield_scale=kept)
    new = object.__new__(cls)
    fields = new.__dict__
    fields.update(step.__dict__)
    fields["wheels"], fields["shield_scale"] = wheels, kept
    return new


@functools.lru_cache(maxsize=64)
def _linspace(start: float, stop: float, num: int) -> np.ndarray:
    """``np.linspace(start, stop, num)``, made once per settings (read-only)."""
    times = np.linspace(start, stop, num)
    times.setflags(write=False)
    return times


def _clearance(positions: np.ndarray, points: np.ndarray, known_map: WorldMap | None) -> np.ndarray:
    """Distance (m) from each robot-centre position to the nearest point or known surface."""
    known = None if known_map is None else known_map.clearance(positions)
    if not len(points):
        return np.full(len(positions), np.inf) if known is None else known
    diff = positions[:, None, :] - points[None, :, :]
    nearest = np.hypot(diff[..., 0], diff[..., 1]).min(axis=1)
    return nearest if known is None else np.minimum(nearest, known)
