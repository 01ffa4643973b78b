"""Generated worlds: mazes, clutter and rooms as ordinary scenarios, with difficulty metrics.

:func:`generate_world` draws a world of a kind (``maze``, ``clutter``, ``rooms``) from a seed and
options, plans its route exactly as an episode will (the scenario's ``[planner]`` settings on the
known map), places the unexpected obstacles and movers relative to that route, measures the
difficulty of the result (:mod:`planners.difficulty`) and returns a :class:`Scenario` whose
``[meta]`` table records the generator, the seed, the options and the metrics.
:func:`khepera_mj.worlds.writer.scenario_toml` writes it as a scenario file, so every other
command works on it unchanged. The same kind, seed and options always give the same file, byte
for byte.

All randomness comes from one ``numpy.random.Generator`` seeded with the seed (labmaze gets a
seed drawn from it). A draw that cannot be used (no route for the robot, no room left for an
obstacle) is redrawn from the same generator, up to :data:`ATTEMPTS` times; an option that no
draw can satisfy (a corridor narrower than the robot needs) is a
:class:`~khepera_mj.worlds.options.GenerateError` at once.

Coordinates are rounded to 0.1 mm before planning, so that the file describes exactly the world
that was measured.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from khepera_mj.scenario import (
    ROBOT_RADIUS_M,
    MovingSpec,
    NavigatorSection,
    PhysicsSection,
    PlannerSection,
    Scenario,
    UnexpectedObstacle,
)
from khepera_mj.worlds.kinds import DRAWERS, MIN_GAP_M, Draw, Retry, margin_m, round_m
from khepera_mj.worlds.options import GenerateError, validate
from planners.difficulty import Sweep, route_difficulty
from planners.errors import PlanningError
from planners.visibility import tangent_path
from planners.world import Box, Circle, WorldMap

ATTEMPTS = 25
"""Draws tried for one world before the generator gives up and says why."""


def generate_world(
    kind: str, seed: int, options: Mapping[str, Any] | None = None, name: str | None = None
) -> Scenario:
    """Draws a world, plans its route and measures its difficulty.

    Args:
        kind: ``maze``, ``clutter`` or ``rooms``.
        seed: The map seed (an integer >= 0): the same seed and options give the same world.
        options: Generator options (see :data:`OPTIONS` and :func:`check_options`).
        name: The scenario name (default ``KIND-sSEED``).

    Returns:
        The scenario, with its difficulty metrics in ``meta`` and in the description.

    Raises:
        GenerateError: A wrong option, or no usable world in :data:`ATTEMPTS` draws (the
            message gives the last reason).
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise GenerateError(f"--seed {seed!r}: expected an integer >= 0")
    opts = validate(kind, dict(options or {}))
    planner = PlannerSection()
    margin = margin_m(planner.clearance_m)
    rng = np.random.default_rng(int(seed))
    draw_fn = DRAWERS[kind]
    reason = ""
    for _ in range(ATTEMPTS):
        try:
            draw = draw_fn(rng, opts, margin)
            return _finish(kind, int(seed), opts, draw, planner, rng, name)
        except Retry as err:
            reason = str(err)
    raise GenerateError(
        f"generate {kind} --seed {seed}: no usable world in {ATTEMPTS} draws ({reason})"
    )


def _finish(
    kind: str,
    seed: int,
    opts: Mapping[str, Any],
    draw: Draw,
    planner: PlannerSection,
    rng: np.random.Generator,
    name: str | None,
) -> Scenario:
    from khepera_mj.task import planner_params, reference_of
    from planners.roadmap import plan

    planner = draw.facts.get("planner", planner)  # a built-in map keeps its own planner
    arena = draw.facts["arena_m"]
    margin = margin_m(planner.clearance_m)
    world = WorldMap(arena[0], arena[1], tuple(draw.known))
    try:
        tangent_path(world, draw.start_xy, draw.goal_xy, margin)
    except PlanningError as err:
        raise Retry(f"no route for the robot: {str(err).split(':')[0]}") from None
    base = Scenario(
        name=name or f"{kind}-s{seed}",
        description="",
        arena_size_m=arena,
        known=tuple(draw.known),
        unexpected=(),
        start_pose=(draw.start_xy[0], draw.start_xy[1], 0.0),
        goal_xy_m=draw.goal_xy,
        planner=planner,
        navigator=NavigatorSection(speed_mps=opts["speed"]),
    )
    try:
        result = plan(
            world,
            draw.start_xy,
            draw.goal_xy,
            planner_params(base),
            np.random.default_rng(planner.seed),
        )
    except PlanningError as err:
        raise Retry(f"the planner found no route: {err}") from None
    route = result.trajectory(speed_mps=opts["speed"]).polyline(step_m=0.01)
    heading = math.atan2(route[1, 1] - route[0, 1], route[1, 0] - route[0, 0])
    statics = _place_unexpected(rng, opts, world, route, draw)
    if _crossings_asked(opts):
        reference = reference_of(result, opts["speed"])
        movers = _place_crossing_movers(rng, opts, world, reference, draw, statics)
    else:
        movers = _place_movers(rng, opts, world, route, draw, statics)
    unexpected = tuple(UnexpectedObstacle(s) for s in statics) + movers
    sweeps = [Sweep(m.shape, m.moving.path_m) for m in movers if m.moving is not None]
    metrics = route_difficulty(world, route, ROBOT_RADIUS_M, statics, sweeps).as_dict()
    route_length = metrics["route_length_m"]
    time_limit = math.ceil(opts["time_slack"] * route_length / opts["speed"] + 20.0)
    covered = sum(
        (s.x_max_m - s.x_min_m) * (s.y_max_m - s.y_min_m)
        if isinstance(s, Box)
        else math.pi * s.radius_m**2
        for s in draw.known
    )
    meta: dict[str, Any] = {"generator": kind, "seed": seed}
    for key, value in opts.items():
        if value is None:
            continue  # an option left unset (TOML has no null)
        meta[key] = list(value) if isinstance(value, tuple) else value
    meta["known_obstacles"] = len(draw.known)
    meta["coverage"] = round(covered / (arena[0] * arena[1]), 4)
    meta["shortest_length_m"] = round(float(result.optimal_length_m), 4)
    for key, value in metrics.items():
        meta[key] = round(value, 4) if isinstance(value, float) else value
    description = (
        f"Generated {kind} world, seed {seed}: {len(draw.known)} known obstacles covering "
        f"{100 * meta['coverage']:.0f} % of {arena[0]:g} x {arena[1]:g} m; route "
        f"{route_length:.2f} m (tortuosity {metrics['tortuosity']:.2f}), clearance min "
        f"{metrics['clearance_min_m']:.3f} m / mean {metrics['clearance_mean_m']:.3f} m, mean "
        f"visibility {metrics['visibility_mean_m']:.2f} m, narrowest passage "
        f"{metrics['characteristic_dimension_m']:.2f} m; {len(statics)} unexpected and "
        f"{len(movers)} moving obstacles, {metrics['unexpected_on_route']} of them on the route."
    )
    return dataclasses.replace(
        base,
        description=description,
        unexpected=unexpected,
        start_pose=(draw.start_xy[0], draw.start_xy[1], round_m(heading)),
        physics=PhysicsSection(time_limit_s=float(time_limit)),
        meta=tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in meta.items()),
        source=f"generate:{kind}:{seed}",
    )


def _route_frame(route: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Point and unit normal (left of travel) of the route at arc length ``s`` (m)."""
    seg = np.diff(route, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    k = int(np.clip(np.searchsorted(cum, s) - 1, 0, len(seg) - 1))
    frac = (s - cum[k]) / lengths[k] if lengths[k] > 0 else 0.0
    point = route[k] + frac * seg[k]
    tangent = seg[k] / max(lengths[k], 1e-12)
    return point, np.array([-tangent[1], tangent[0]])


def _route_length(route: np.ndarray) -> float:
    return float(np.hypot(*np.diff(route, axis=0).T).sum())


def _place_unexpected(
    rng: np.random.Generator,
    opts: Mapping[str, Any],
    world: WorldMap,
    route: np.ndarray,
    draw: Draw,
) -> list[Circle]:
    count, radius, placement = opts["unexpected"], opts["unexpected_size"], opts["placement"]
    margin = margin_m(PlannerSection().clearance_m)
    placed: list[Circle] = []
    length = _route_length(route)
    ends = np.array([draw.start_xy, draw.goal_xy])
    keep_ends = ROBOT_RADIUS_M + radius + 0.15
    for k in range(count):
        for _ in range(60):
            if placement == "anywhere":
                x = rng.uniform(radius, world.width_m - radius)
                y = rng.uniform(radius, world.height_m - radius)
                centre = np.array([x, y])
            else:
                s = rng.uniform(0.2 * length, 0.8 * length)
                point, normal = _route_frame(route, s)
                offset = 0.0
                if placement == "near":
                    offset = rng.uniform(-1.0, 1.0) * (radius + ROBOT_RADIUS_M + 0.05)
                centre = point + offset * normal
            circle = Circle(
                round_m(centre[0]), round_m(centre[1]), round_m(radius), name=f"unexpected{k}"
            )
            c = np.array([[circle.x_m, circle.y_m]])
            if float(world.clearance(c)[0]) < radius + MIN_GAP_M:
                continue  # inside or touching a known obstacle or a wall
            if float(np.hypot(*(ends - c).T).min()) < keep_ends:
                continue
            if any(
                math.dist((o.x_m, o.y_m), (circle.x_m, circle.y_m)) < 2 * radius + MIN_GAP_M
                for o in placed
            ):
                continue
            everything = WorldMap(
                world.width_m, world.height_m, (*world.obstacles, *placed, circle)
            )
            # The goal must stay reachable at the planner's margin: a way round that the
            # navigator's replanning (the same planner) can find once it has seen the obstacle.
            try:
                tangent_path(everything, draw.start_xy, draw.goal_xy, margin)
            except PlanningError:
                continue
            placed.append(circle)
            break
        else:
            raise Retry(
                f"no room for unexpected obstacle {k + 1} of {count} ({placement} the route) "
                "that leaves the goal reachable"
            )
    return placed


def _place_movers(
    rng: np.random.Generator,
    opts: Mapping[str, Any],
    world: WorldMap,
    route: np.ndarray,
    draw: Draw,
    statics: Sequence[Circle],
) -> tuple[UnexpectedObstacle, ...]:
    count, radius = opts["movers"], opts["mover_size"]
    lo, hi = opts["mover_speed"]
    length = _route_length(route)
    ends = np.array([draw.start_xy, draw.goal_xy])
    solid = WorldMap(world.width_m, world.height_m, (*world.obstacles, *statics))
    movers: list[UnexpectedObstacle] = []
    for k in range(count):
        for _ in range(60):
            s = rng.uniform(0.25 * length, 0.75 * length)
            point, normal = _route_frame(route, s)
            if float(solid.clearance(point[None])[0]) < radius + MIN_GAP_M:
                continue
            # Extend across the route either way while the mover keeps clear of everything.
            reach = [_clear_reach(solid, point, sign * normal, radius) for sign in (1.0, -1.0)]
            if min(reach) < 0.2:
                continue
            a = point + reach[0] * normal
            b = point - reach[1] * normal
            path = [(round_m(a[0]), round_m(a[1])), (round_m(b[0]), round_m(b[1]))]
            if bool(rng.integers(2)):
                path.reverse()
            samples = np.linspace(path[0], path[1], 50)
            near_end = np.hypot(
                samples[:, None, 0] - ends[None, :, 0], samples[:, None, 1] - ends[None, :, 1]
            )
            if float(near_end.min()) < ROBOT_RADIUS_M + radius + 0.2:
                continue
            shape = Circle(path[0][0], path[0][1], round_m(radius), name=f"mover{k}")
            speed = round_m(rng.uniform(lo, hi)) if hi > lo else round_m(lo)
            movers.append(UnexpectedObstacle(shape, MovingSpec(tuple(path), speed)))
            break
        else:
            raise Retry(f"no room for mover {k + 1} of {count} to cross the route")
    return tuple(movers)


def _crossings_asked(opts: Mapping[str, Any]) -> bool:
    """Whether any of the crossing options is set (else movers are placed as they always
    were: across the route, setting off at once)."""
    return (
        opts["mover_timing"] is not None
        or opts["mover_radius"] is not None
        or tuple(opts["mover_angle"]) != (90.0, 90.0)
    )


def _place_crossing_movers(
    rng: np.random.Generator,
    opts: Mapping[str, Any],
    world: WorldMap,
    reference,
    draw: Draw,
    statics: Sequence[Circle],
) -> tuple[UnexpectedObstacle, ...]:
    """Movers that cross the route at an angle drawn from ``mover_angle``, with a radius from
    ``mover_radius`` (or ``mover_size``) and a speed from ``mover_speed``; with
    ``mover_timing`` each waits at its start (``pause_s``) so as to reach the route that many
    seconds after the reference does (a negative time: before it). Movers never share a lane:
    each one's path keeps clear of the paths of those placed before it (they would drive
    through one another)."""
    route = reference.polyline(step_m=0.01)
    length = _route_length(route)
    ends = np.array([draw.start_xy, draw.goal_xy])
    solid = WorldMap(world.width_m, world.height_m, (*world.obstacles, *statics))
    movers: list[UnexpectedObstacle] = []
    lanes: list[tuple[np.ndarray, float]] = []  # (points along a placed mover's path, radius)
    r_lo, r_hi = opts["mover_radius"] or (opts["mover_size"], opts["mover_size"])
    a_lo, a_hi = opts["mover_angle"]
    v_lo, v_hi = opts["mover_speed"]
    for k in range(opts["movers"]):
        for _ in range(60):
            radius = round_m(rng.uniform(r_lo, r_hi))
            s = float(rng.uniform(0.2 * length, 0.8 * length))
            angle = math.radians(rng.uniform(a_lo, a_hi))
            speed = round_m(rng.uniform(v_lo, v_hi)) if v_hi > v_lo else round_m(v_lo)
            offset = rng.uniform(*opts["mover_timing"]) if opts["mover_timing"] else None
            point, normal = _route_frame(route, s)
            tangent = np.array([normal[1], -normal[0]])
            direction = math.cos(angle) * tangent + math.sin(angle) * normal
            if bool(rng.integers(2)):
                direction = -direction
            if float(solid.clearance(point[None])[0]) < radius + MIN_GAP_M:
                continue
            # Behind the crossing point (its start), then beyond.
            back, ahead = (
                _clear_reach(solid, point, sign * direction, radius) for sign in (-1.0, 1.0)
            )
            if back < 0.25 or ahead < 0.25:
                continue
            pause = 0.0
            if offset is not None:
                meet_s = reference.time_at_arclength(s) + offset
                if meet_s <= 0.0:
                    continue
                back = min(back, speed * meet_s)  # set off at once from nearer if need be
                pause = round_m(max(meet_s - back / speed, 0.0))
                if back < 0.25:
                    continue
            a, b = point - back * direction, point + ahead * direction
            path = ((round_m(a[0]), round_m(a[1])), (round_m(b[0]), round_m(b[1])))
            samples = np.linspace(path[0], path[1], 60)
            near_end = np.hypot(
                samples[:, None, 0] - ends[None, :, 0], samples[:, None, 1] - ends[None, :, 1]
            )
            if float(near_end.min()) < ROBOT_RADIUS_M + radius + 0.2:
                continue
            if any(_shares_lane(samples, radius, lane, other) for lane, other in lanes):
                continue
            shape = Circle(path[0][0], path[0][1], radius, name=f"mover{k}")
            movers.append(UnexpectedObstacle(shape, MovingSpec(path, speed, pause)))
            lanes.append((samples, radius))
            break
        else:
            raise Retry(f"no room for mover {k + 1} of {opts['movers']} to cross the route")
    return tuple(movers)


def _shares_lane(a: np.ndarray, radius_a: float, b: np.ndarray, radius_b: float) -> bool:
    """Whether two movers' paths (points along each) run within touching distance of each
    other over more than a fifth of either: the same lane, not a crossing."""
    gaps = np.hypot(*(a[:, None, :] - b[None, :, :]).transpose(2, 0, 1))
    touching = gaps < radius_a + radius_b + MIN_GAP_M
    return bool(touching.any(axis=1).mean() > 0.2 or touching.any(axis=0).mean() > 0.2)


def _clear_reach(solid, point: np.ndarray, direction: np.ndarray, radius: float) -> float:
    """How far (m, in 1 cm steps, at most 0.6 m) a disc of ``radius`` can move from ``point``
    along the unit ``direction`` keeping ``MIN_GAP_M`` from everything in ``solid``."""
    d = 0.0
    while d < 0.6:
        probe = point + (d + 0.01) * direction
        if float(solid.clearance(probe[None])[0]) < radius + MIN_GAP_M:
            break
        d += 0.01
    return d
