"""Map generators for tests and benchmarks: open clutter, grid mazes, a paper-like maze.

All randomness comes from the ``numpy.random.Generator`` passed in, so a seed fixes a map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planners.errors import PlanningError
from planners.visibility import tangent_path
from planners.world import Box, Circle, WorldMap

__all__ = ["MapCase", "grid_maze", "paper_like_maze", "random_clutter"]


@dataclass(frozen=True)
class MapCase:
    """A map with a start and a goal (m, world frame)."""

    name: str
    world: WorldMap
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]


def random_clutter(
    rng: np.random.Generator,
    count: int = 20,
    width_m: float = 4.0,
    height_m: float = 4.0,
    margin_m: float = 0.12,
    name: str = "clutter",
) -> MapCase:
    """``count`` random boxes and circles (half each) in an open arena, corner to corner.

    Obstacles keep ``2.5 * margin_m`` of space between each other and away from the start
    (0.3, 0.3) and the goal (width - 0.3, height - 0.3); the map is redrawn until a path exists
    at ``margin_m``.
    """
    start = (0.3, 0.3)
    goal = (width_m - 0.3, height_m - 0.3)
    for _ in range(100):
        obstacles: list[Box | Circle] = []
        world = WorldMap(width_m, height_m)
        tries = 0
        while len(obstacles) < count and tries < 20 * count:
            tries += 1
            if len(obstacles) % 2 == 0:
                w, h = rng.uniform(0.1, 0.5, size=2)
                x, y = rng.uniform([0.0, 0.0], [width_m - w, height_m - h])
                ob: Box | Circle = Box(x, y, x + w, y + h, f"box{len(obstacles)}")
            else:
                rad = rng.uniform(0.05, 0.25)
                x, y = rng.uniform([rad, rad], [width_m - rad, height_m - rad])
                ob = Circle(x, y, rad, f"circle{len(obstacles)}")
            single = WorldMap(width_m, height_m, (ob,))
            if single.obstacle_clearance(np.array([start, goal])).min() < 2.0 * margin_m:
                continue
            if obstacles and _gap(world, ob) < 2.5 * margin_m:
                continue
            obstacles.append(ob)
            world = WorldMap(width_m, height_m, tuple(obstacles))
        try:
            tangent_path(world, start, goal, margin_m)
        except PlanningError:
            continue
        return MapCase(name, world, start, goal)
    raise RuntimeError("could not draw a clutter map with a path")  # pragma: no cover


def _gap(world: WorldMap, ob: Box | Circle) -> float:
    """Smallest distance between ``ob``'s boundary samples and the world's obstacles."""
    if isinstance(ob, Box):
        xs = np.linspace(ob.x_min_m, ob.x_max_m, 16)
        ys = np.linspace(ob.y_min_m, ob.y_max_m, 16)
        pts = np.vstack(
            [
                np.column_stack([xs, np.full(16, ob.y_min_m)]),
                np.column_stack([xs, np.full(16, ob.y_max_m)]),
                np.column_stack([np.full(16, ob.x_min_m), ys]),
                np.column_stack([np.full(16, ob.x_max_m), ys]),
            ]
        )
    else:
        th = np.linspace(0.0, 2.0 * math.pi, 48, endpoint=False)
        pts = np.column_stack(
            [ob.x_m + ob.radius_m * np.cos(th), ob.y_m + ob.radius_m * np.sin(th)]
        )
    return float(world.obstacle_clearance(pts).min())


def grid_maze(
    rng: np.random.Generator,
    rows: int = 7,
    cols: int = 7,
    corridor_m: float = 0.5,
    wall_m: float = 0.05,
    loop_fraction: float = 0.0,
    name: str = "maze",
) -> MapCase:
    """A grid maze: ``rows x cols`` cells of ``corridor_m`` clear width, walls ``wall_m`` thick.

    A perfect maze is carved by a randomised depth-first search, then ``loop_fraction`` of the
    remaining inner walls are removed to open loops. The arena boundary is the outer wall;
    collinear wall pieces are merged into single boxes. Start: centre of the top-left cell;
    goal: centre of the bottom-right cell.
    """
    if rows < 2 or cols < 2:
        raise ValueError(f"rows and cols must be >= 2, got {rows}, {cols}")
    pitch = corridor_m + wall_m
    width = cols * corridor_m + (cols - 1) * wall_m
    height = rows * corridor_m + (rows - 1) * wall_m
    # east[i, j]: wall between cell (i, j) and (i, j + 1); north[i, j]: between (i, j), (i + 1, j).
    east = np.ones((rows, cols - 1), dtype=bool)
    north = np.ones((rows - 1, cols), dtype=bool)
    seen = np.zeros((rows, cols), dtype=bool)
    stack = [(int(rng.integers(rows)), int(rng.integers(cols)))]
    seen[stack[0]] = True
    while stack:
        i, j = stack[-1]
        options = [
            (di, dj)
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= i + di < rows and 0 <= j + dj < cols and not seen[i + di, j + dj]
        ]
        if not options:
            stack.pop()
            continue
        di, dj = options[int(rng.integers(len(options)))]
        if dj == 1:
            east[i, j] = False
        elif dj == -1:
            east[i, j - 1] = False
        elif di == 1:
            north[i, j] = False
        else:
            north[i - 1, j] = False
        seen[i + di, j + dj] = True
        stack.append((i + di, j + dj))
    if loop_fraction > 0.0:
        for walls in (east, north):
            idx = np.argwhere(walls)
            pick = rng.random(len(idx)) < loop_fraction
            walls[tuple(idx[pick].T)] = False

    # Occupancy on the (2 rows - 1) x (2 cols - 1) lattice of cells, walls and posts.
    occ = np.zeros((2 * rows - 1, 2 * cols - 1), dtype=bool)
    occ[1::2, 1::2] = True  # posts
    occ[0::2, 1::2] = east
    occ[1::2, 0::2] = north

    def extent(k: int) -> tuple[float, float]:
        base = (k // 2) * pitch
        return (base, base + corridor_m) if k % 2 == 0 else (base + corridor_m, base + pitch)

    boxes: list[Box] = []
    used = np.zeros_like(occ)

    def add(r0: int, c0: int, r1: int, c1: int) -> None:
        y0, _ = extent(r0)
        _, y1 = extent(r1)
        x0, _ = extent(c0)
        _, x1 = extent(c1)
        boxes.append(Box(x0, y0, x1, y1, f"wall{len(boxes)}"))
        used[r0 : r1 + 1, c0 : c1 + 1] = True

    # Horizontal runs of two or more lattice cells, then vertical runs (which may overlap the
    # horizontal ones) covering whatever is left.
    for r in range(occ.shape[0]):
        for k, e in _runs(occ[r, :]):
            if e > k:
                add(r, k, r, e)
    for c in range(occ.shape[1]):
        for k, e in _runs(occ[:, c]):
            if not used[k : e + 1, c].all():
                add(k, c, e, c)
    world = WorldMap(width, height, tuple(boxes))
    start = (0.5 * corridor_m, (rows - 1) * pitch + 0.5 * corridor_m)
    goal = ((cols - 1) * pitch + 0.5 * corridor_m, 0.5 * corridor_m)
    return MapCase(name, world, start, goal)


def _runs(line: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) indices of the runs of True in a 1-D boolean array."""
    padded = np.concatenate([[False], line, [False]]).astype(np.int8)
    d = np.diff(padded)
    return list(
        zip(np.flatnonzero(d == 1).tolist(), (np.flatnonzero(d == -1) - 1).tolist(), strict=True)
    )


def paper_like_maze() -> MapCase:
    """A 4 m x 4 m maze in the spirit of the paper's Fig. 1 (whose real layout is lost).

    Start (0.25, 3.75), goal (3.0, 0.8); ten box walls 0.1 m thick, corridors 0.4-0.6 m wide.
    """
    walls = (
        Box(0.6, 2.4, 0.7, 4.0, "w0"),
        Box(0.0, 1.8, 3.0, 1.9, "w1"),
        Box(1.2, 2.3, 1.3, 3.6, "w2"),
        Box(1.3, 3.5, 3.2, 3.6, "w3"),
        Box(2.0, 1.9, 2.1, 3.0, "w4"),
        Box(2.6, 2.4, 4.0, 2.5, "w5"),
        Box(2.4, 1.2, 4.0, 1.3, "w6"),
        Box(1.0, 0.0, 1.1, 1.3, "w7"),
        Box(3.5, 0.4, 3.6, 1.2, "w8"),
        Box(0.3, 0.6, 0.7, 1.0, "w9"),
    )
    return MapCase("paper-like", WorldMap(4.0, 4.0, walls), (0.25, 3.75), (3.0, 0.8))
