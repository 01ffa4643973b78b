"""Drawing generated worlds: the known obstacles, start and goal of a maze, clutter or rooms.

Each kind has a drawing function, ``(rng, options, margin) -> Draw``, listed in :data:`DRAWERS`;
the options are checked ones (:func:`khepera_mj.worlds.options.validate`) and the margin is the
planner's (robot radius + clearance, :func:`margin_m`). A draw that cannot be used raises
:class:`Retry` with the reason; :func:`khepera_mj.worlds.generator.generate_world` then draws
again from the same generator.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from khepera_mj.scenario import ROBOT_RADIUS_M
from planners.errors import PlanningError
from planners.visibility import tangent_path
from planners.world import Box, Circle, WorldMap

DIGITS = 4
"""Decimal places (m) every generated coordinate is rounded to."""

MIN_GAP_M = 0.02
"""Smallest gap (m) between two generated obstacles (separate bodies, never touching)."""


@dataclasses.dataclass
class Draw:
    """What one attempt drew: the known obstacles, the start and the goal."""

    known: list[Box | Circle]
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    facts: dict[str, Any]


class Retry(Exception):
    """This draw cannot be used; the message says why (reported if every draw fails)."""


def round_m(value: float) -> float:
    """The value rounded to :data:`DIGITS` decimal places."""
    return round(float(value), DIGITS) + 0.0  # + 0.0: no "-0.0" in files


def box_m(x0: float, y0: float, x1: float, y1: float, name: str = "") -> Box:
    """A box with its corners (m) rounded by :func:`round_m`."""
    return Box(round_m(x0), round_m(y0), round_m(x1), round_m(y1), name=name)


def margin_m(clearance_m: float) -> float:
    """The planner's margin (m): the robot radius plus the clearance."""
    return ROBOT_RADIUS_M + clearance_m


def _draw_maze(rng: np.random.Generator, opts: Mapping[str, Any], margin: float) -> Draw:
    import labmaze

    corridor, wall = opts["corridor"], opts["wall"]
    width, height = opts["arena"]
    pitch = corridor + wall
    nx_cells = math.floor((width + wall) / pitch)
    ny_cells = math.floor((height + wall) / pitch)
    maze = labmaze.RandomMaze(
        height=2 * ny_cells + 1,
        width=2 * nx_cells + 1,
        max_rooms=0,
        extra_connection_probability=opts["loops"],
        simplify=False,
        spawns_per_room=0,
        objects_per_room=0,
        random_seed=int(rng.integers(2**31 - 1)),
    )
    text = str(maze.entity_layer).strip("\n").split("\n")
    rows = len(text)
    # Inner lattice (the outer ring of '*' is the arena wall): odd indices are corridors, even
    # indices walls; text row 1 is the top of the arena.
    occ = np.array([[ch == "*" for ch in line[1:-1]] for line in text[1:-1]], dtype=bool)[::-1]
    edges_x = _lattice_edges(occ.shape[1], corridor, wall)
    edges_y = _lattice_edges(occ.shape[0], corridor, wall)
    boxes = _boxes_from_lattice(occ, edges_x, edges_y)
    if rows != 2 * ny_cells + 1:
        raise Retry("labmaze returned a maze of another size")
    # Start and goal: the corridor cells nearest two opposite corners (a random diagonal).
    cells = [
        (i, j)
        for i in range(0, occ.shape[0], 2)
        for j in range(0, occ.shape[1], 2)
        if not occ[i, j]
    ]
    centres = {
        (i, j): (0.5 * (edges_x[j] + edges_x[j + 1]), 0.5 * (edges_y[i] + edges_y[i + 1]))
        for i, j in cells
    }
    arena_w, arena_h = edges_x[-1], edges_y[-1]
    flip = bool(rng.integers(2))
    corner_a = (0.0, arena_h) if flip else (0.0, 0.0)
    corner_b = (arena_w, 0.0) if flip else (arena_w, arena_h)
    start = min(centres.values(), key=lambda c: math.dist(c, corner_a))
    goal = min(centres.values(), key=lambda c: math.dist(c, corner_b))
    if bool(rng.integers(2)):
        start, goal = goal, start
    return Draw(
        boxes,
        (round_m(start[0]), round_m(start[1])),
        (round_m(goal[0]), round_m(goal[1])),
        {"arena_m": (round_m(arena_w), round_m(arena_h)), "cells": [nx_cells, ny_cells]},
    )


def _lattice_edges(count: int, corridor: float, wall: float) -> list[float]:
    """Edges (m) of the lattice columns: even indices are corridors, odd ones walls."""
    edges = [0.0]
    for k in range(count):
        edges.append(edges[-1] + (corridor if k % 2 == 0 else wall))
    return [round_m(e) for e in edges]


def _boxes_from_lattice(
    occ: np.ndarray, edges_x: Sequence[float], edges_y: Sequence[float]
) -> list[Box]:
    """Boxes covering the occupied lattice cells: horizontal runs, then vertical runs of the rest.

    Hand-written because labmaze gives text, not geometry, and merging runs keeps the box count
    (and the planner's and the physics' work) low.
    """
    boxes: list[Box] = []
    used = np.zeros_like(occ)

    def runs(line: np.ndarray) -> list[tuple[int, int]]:
        padded = np.concatenate([[0], line.astype(np.int8), [0]])
        d = np.diff(padded)
        return list(
            zip(
                np.flatnonzero(d == 1).tolist(), (np.flatnonzero(d == -1) - 1).tolist(), strict=True
            )
        )

    for i in range(occ.shape[0]):
        for a, b in runs(occ[i]):
            if b > a:
                boxes.append(box_m(edges_x[a], edges_y[i], edges_x[b + 1], edges_y[i + 1]))
                used[i, a : b + 1] = True
    for j in range(occ.shape[1]):
        for a, b in runs(occ[:, j]):
            if not used[a : b + 1, j].all():
                boxes.append(box_m(edges_x[j], edges_y[a], edges_x[j + 1], edges_y[b + 1]))
                used[a : b + 1, j] = True
    return [dataclasses.replace(b, name=f"wall{k}") for k, b in enumerate(boxes)]


def _corner_points(
    rng: np.random.Generator, region_a: tuple, region_b: tuple
) -> tuple[tuple[float, float], tuple[float, float]]:
    a = (
        round_m(rng.uniform(region_a[0], region_a[2])),
        round_m(rng.uniform(region_a[1], region_a[3])),
    )
    b = (
        round_m(rng.uniform(region_b[0], region_b[2])),
        round_m(rng.uniform(region_b[1], region_b[3])),
    )
    return (a, b) if bool(rng.integers(2)) else (b, a)


def _scatter(
    rng: np.random.Generator,
    region: tuple[float, float, float, float],
    target_area: float,
    sizes: tuple[float, float],
    keep_out: Sequence[tuple[float, float, float]],
    existing: Sequence[Box | Circle],
    arena: tuple[float, float],
    prefix: str,
    connect: tuple[tuple[float, float], tuple[float, float], float],
) -> list[Box | Circle]:
    """Boxes and circles (half each on average) in ``region`` until they cover ``target_area``.

    ``keep_out`` holds (x, y, radius) discs no obstacle may enter; obstacles keep
    :data:`MIN_GAP_M` from each other and from ``existing``. ``connect`` is (start, goal,
    margin): an obstacle that would leave no route at that margin is not placed. Only an
    obstacle that comes within two margins of another or of a wall is checked (the exact
    shortest-path search): one farther from everything is an island in the free space, which
    cannot cut it.
    """
    start, goal, margin = connect
    x0, y0, x1, y1 = region
    placed: list[Box | Circle] = []
    area = 0.0
    tries = 0
    world = WorldMap(arena[0], arena[1], tuple(existing))
    outlines = np.vstack([np.zeros((0, 2)), *(_outline(o, 16) for o in existing)])
    while area < target_area:
        tries += 1
        if tries > 3000:
            raise Retry(f"could not fit obstacles covering {target_area:.2f} m^2; lower density")
        if rng.random() < 0.5:
            w, h = rng.uniform(sizes[0], sizes[1], size=2)
            if w > x1 - x0 or h > y1 - y0:
                continue
            x, y = rng.uniform(x0, x1 - w), rng.uniform(y0, y1 - h)
            shape: Box | Circle = box_m(x, y, x + w, y + h)
            shape_area = (shape.x_max_m - shape.x_min_m) * (shape.y_max_m - shape.y_min_m)
        else:
            r = 0.5 * rng.uniform(sizes[0], sizes[1])
            if 2 * r > min(x1 - x0, y1 - y0):
                continue
            x, y = rng.uniform(x0 + r, x1 - r), rng.uniform(y0 + r, y1 - r)
            shape = Circle(round_m(x), round_m(y), round_m(r))
            shape_area = math.pi * shape.radius_m**2
        single = WorldMap(arena[0], arena[1], (shape,))
        if keep_out:
            pts = np.array([(kx, ky) for kx, ky, _ in keep_out])
            reach = np.array([kr for _, _, kr in keep_out])
            if np.any(single.obstacle_clearance(pts) < reach):
                continue
        gap = _gap(world, shape, outlines) if world.obstacles else math.inf
        if gap < MIN_GAP_M:
            continue
        trial = WorldMap(arena[0], arena[1], (*world.obstacles, shape))
        if min(gap, float(world.wall_clearance(_outline(shape)).min())) < 2 * margin:
            try:
                tangent_path(trial, start, goal, margin)
            except PlanningError:
                continue
        placed.append(shape)
        area += shape_area
        world = trial
        outlines = np.vstack([outlines, _outline(shape, 16)])
    return [dataclasses.replace(s, name=f"{prefix}{k}") for k, s in enumerate(placed)]


def _outline(shape: Box | Circle, count: int = 48) -> np.ndarray:
    if isinstance(shape, Circle):
        th = np.linspace(0.0, 2.0 * math.pi, count, endpoint=False)
        return np.column_stack(
            [shape.x_m + shape.radius_m * np.cos(th), shape.y_m + shape.radius_m * np.sin(th)]
        )
    xs = np.linspace(shape.x_min_m, shape.x_max_m, count // 4)
    ys = np.linspace(shape.y_min_m, shape.y_max_m, count // 4)
    return np.vstack(
        [
            np.column_stack([xs, np.full_like(xs, shape.y_min_m)]),
            np.column_stack([xs, np.full_like(xs, shape.y_max_m)]),
            np.column_stack([np.full_like(ys, shape.x_min_m), ys]),
            np.column_stack([np.full_like(ys, shape.x_max_m), ys]),
        ]
    )


def _gap(world: WorldMap, shape: Box | Circle, others: np.ndarray) -> float:
    """Smallest distance (m) between the shape and the world's obstacles (<= 0: they overlap).

    Measured on outlines both ways (the shape's outline against the obstacles, ``others``, the
    obstacles' outline points, against the shape), so that neither can hide inside the other.
    """
    gap = float(world.obstacle_clearance(_outline(shape)).min())
    if len(others):
        single = WorldMap(world.width_m, world.height_m, (shape,))
        gap = min(gap, float(single.obstacle_clearance(others).min()))
    return gap


def _draw_clutter(rng: np.random.Generator, opts: Mapping[str, Any], margin: float) -> Draw:
    width, height = opts["arena"]
    edge = margin + 0.03
    qx, qy = max(width / 4, edge + 0.05), max(height / 4, edge + 0.05)
    start, goal = _corner_points(
        rng, (edge, edge, qx, qy), (width - qx, height - qy, width - edge, height - edge)
    )
    if bool(rng.integers(2)):  # the other diagonal
        start, goal = (start[0], round_m(height - start[1])), (goal[0], round_m(height - goal[1]))
    keep = [(start[0], start[1], margin + 0.05), (goal[0], goal[1], margin + 0.05)]
    known = _scatter(
        rng,
        (0.0, 0.0, width, height),
        opts["density"] * width * height,
        opts["sizes"],
        keep,
        (),
        (width, height),
        "ob",
        (start, goal, margin),
    )
    return Draw(known, start, goal, {"arena_m": (round_m(width), round_m(height))})


def _draw_rooms(rng: np.random.Generator, opts: Mapping[str, Any], margin: float) -> Draw:
    width, height = opts["arena"]
    cols, rows = opts["rooms"]
    wall, door = opts["wall"], opts["door"]
    room_w = (width - (cols - 1) * wall) / cols
    room_h = (height - (rows - 1) * wall) / rows
    x_edges = [c * (room_w + wall) for c in range(cols)]  # left edge of each room column
    y_edges = [r * (room_h + wall) for r in range(rows)]
    # Doors: a random spanning tree of the room grid (random Kruskal) plus extra doors.
    pairs = [((c, r), (c + 1, r)) for c in range(cols - 1) for r in range(rows)]
    pairs += [((c, r), (c, r + 1)) for c in range(cols) for r in range(rows - 1)]
    order = rng.permutation(len(pairs))
    parent = {(c, r): (c, r) for c in range(cols) for r in range(rows)}

    def root(node):
        while parent[node] != node:
            node = parent[node]
        return node

    doors = []
    extra = rng.random(len(pairs))
    for k in order.tolist():
        a, b = pairs[k]
        ra, rb = root(a), root(b)
        if ra != rb:
            parent[ra] = rb
            doors.append(pairs[k])
        elif extra[k] < opts["loops"]:
            doors.append(pairs[k])
    cuts_v: dict[int, list[tuple[float, float]]] = {c: [] for c in range(cols - 1)}
    cuts_h: dict[int, list[tuple[float, float]]] = {r: [] for r in range(rows - 1)}
    door_centres = []
    for (c0, r0), (c1, _) in doors:
        if c1 != c0:  # a door in the vertical wall right of column c0, in row r0
            lo = y_edges[r0] + 0.1
            at = rng.uniform(lo, y_edges[r0] + room_h - 0.1 - door)
            cuts_v[c0].append((at, at + door))
            door_centres.append((x_edges[c0] + room_w + 0.5 * wall, at + 0.5 * door))
        else:
            lo = x_edges[c0] + 0.1
            at = rng.uniform(lo, x_edges[c0] + room_w - 0.1 - door)
            cuts_h[r0].append((at, at + door))
            door_centres.append((at + 0.5 * door, y_edges[r0] + room_h + 0.5 * wall))
    walls: list[Box | Circle] = []
    for c, cuts in cuts_v.items():
        x = x_edges[c] + room_w
        for a, b in _intervals(0.0, height, cuts):
            walls.append(box_m(x, a, x + wall, b))
    for r, cuts in cuts_h.items():
        y = y_edges[r] + room_h
        for a, b in _intervals(0.0, width, cuts):
            walls.append(box_m(a, y, b, y + wall))
    walls = [dataclasses.replace(w, name=f"wall{k}") for k, w in enumerate(walls)]
    edge = margin + 0.03
    # Start and goal in the outer halves of two opposite corner rooms: far apart.
    first = (edge, edge, max(edge, 0.5 * room_w), max(edge, 0.5 * room_h))
    last = (
        min(width - edge, x_edges[-1] + 0.5 * room_w),
        min(height - edge, y_edges[-1] + 0.5 * room_h),
        width - edge,
        height - edge,
    )
    start, goal = _corner_points(rng, first, last)
    keep = [(start[0], start[1], margin + 0.05), (goal[0], goal[1], margin + 0.05)]
    keep += [(x, y, 0.5 * door + margin + 0.05) for x, y in door_centres]
    furniture = (
        _scatter(
            rng,
            (0.0, 0.0, width, height),
            opts["density"] * width * height,
            opts["sizes"],
            keep,
            walls,
            (width, height),
            "ob",
            (start, goal, margin),
        )
        if opts["density"] > 0
        else []
    )
    return Draw(
        walls + furniture,
        start,
        goal,
        {"arena_m": (round_m(width), round_m(height)), "doors": len(doors)},
    )


def _intervals(
    lo: float, hi: float, cuts: Sequence[tuple[float, float]]
) -> list[tuple[float, float]]:
    """[lo, hi] with the ``cuts`` removed, as (a, b) pieces longer than 1 mm."""
    pieces = []
    at = lo
    for a, b in sorted(cuts):
        if a - at > 1e-3:
            pieces.append((at, a))
        at = max(at, b)
    if hi - at > 1e-3:
        pieces.append((at, hi))
    return pieces


def _draw_builtin(rng: np.random.Generator, opts: Mapping[str, Any], margin: float) -> Draw:
    """A built-in scenario's arena, known obstacles, start and goal (nothing is drawn)."""
    from khepera_mj.scenario import load_scenario

    del rng, margin
    scenario = load_scenario(opts["map"])
    return Draw(
        list(scenario.known),
        tuple(scenario.start_pose[:2]),
        tuple(scenario.goal_xy_m),
        {"arena_m": tuple(scenario.arena_size_m), "planner": scenario.planner},
    )


DRAWERS = {
    "maze": _draw_maze,
    "clutter": _draw_clutter,
    "rooms": _draw_rooms,
    "builtin": _draw_builtin,
}
"""Kind -> its drawing function ``(rng, options, margin_m) -> Draw``."""
