"""Planner benchmark: planning time and length ratio to the exact optimum, per map.

Planning time is the process's CPU time (``time.process_time``: less sensitive to other jobs on
a shared machine than the wall clock), median over planner seeds after one warm-up plan per map
and setting; a plan of the default route does not build the roadmap it does not use (see
``planners.plan``), so the timed plans of the smoothed route leave it unbuilt.

Maps (fixed seeds): open clutter (20 boxes and circles in 4 m x 4 m), 7 x 7 grid mazes with
0.5 m corridors (perfect and with loops), the paper-like 4 m x 4 m maze and the built-in
scenarios' known maps. Each map is planned with ``repeats`` planner seeds, with and without
shortcutting, default parameters otherwise. For the smoothed default route the rows also give
the largest sharpness |dkappa/ds| on the planner's 1 mm check samples, the largest curvature jump
between consecutive 1 mm samples, the smallest clearance above the margin, and the length ratio
to the shortest path at the clearance the route keeps (the margin plus the hug's slack, where
the route keeps that).

Run: ``python benchmarks/bench_planner.py`` (from the repository root); ``--smoothing-cost``
prints the CPU time of a plan with and without smoothing, side by side. ``run()`` returns the
rows as dicts for an all-benchmarks runner.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planners import PlannerParams, plan
from planners.bspline import curvature, dense_samples
from planners.maps import MapCase, grid_maze, paper_like_maze, random_clutter
from planners.visibility import tangent_path


def benchmark_maps() -> list[MapCase]:
    """The fixed benchmark maps."""
    cases = [random_clutter(np.random.default_rng(s), name=f"clutter-{s}") for s in range(4)]
    cases += [grid_maze(np.random.default_rng(s), name=f"maze-{s}") for s in range(3)]
    cases += [
        grid_maze(np.random.default_rng(10 + s), loop_fraction=0.2, name=f"maze-loops-{s}")
        for s in range(2)
    ]
    cases.append(paper_like_maze())
    return cases


def builtin_maps() -> list[MapCase]:
    """The built-in scenarios' known maps, start and goal (paper-s1..s4 share one maze)."""
    from khepera_mj.scenario import builtin_names, load_scenario

    cases, seen = [], set()
    for name in sorted(builtin_names()):
        sc = load_scenario(name)
        key = (sc.known_map, tuple(sc.start_pose[:2]), tuple(sc.goal_xy_m))
        if key in seen:
            continue
        seen.add(key)
        cases.append(MapCase(name, sc.known_map, tuple(sc.start_pose[:2]), tuple(sc.goal_xy_m)))
    return cases


def run(repeats: int = 7, builtins: bool = True) -> list[dict]:
    """Plan every benchmark map ``repeats`` times per setting; one row per (map, shortcut).

    Row keys: map, obstacles, shortcut, median_ms, max_ms, roadmap_ms (median CPU time of
    building the deferred roadmap on first access after the plan, ~0 where it was built at
    once), median_ratio, max_ratio, nodes
    (median final random-node count), control_points (median), methods (set as a string),
    max_sharpness (1/m^2), max_jump (largest curvature change between 1 mm samples, 1/m),
    min_excess_m (smallest clearance minus the margin, m), max_ratio_equal (largest length ratio
    to the shortest path at the clearance the route keeps, its smallest on the 1 mm samples).
    """
    rows = []
    cases = benchmark_maps() + (builtin_maps() if builtins else [])
    for case in cases:
        for shortcut in (True, False):
            params = PlannerParams(shortcut=shortcut)
            plan(case.world, case.start_xy, case.goal_xy, params, np.random.default_rng(999))
            times, ratios, nodes, cps, methods, deferred = [], [], [], [], set(), []
            sharp, jump, excess, equal = [], [], [], []
            for seed in range(repeats):
                rng = np.random.default_rng(seed)
                t0 = time.process_time()
                result = plan(case.world, case.start_xy, case.goal_xy, params, rng)
                times.append(time.process_time() - t0)
                t0 = time.process_time()
                nodes.append(len(result.nodes) - 2)  # builds a deferred roadmap
                deferred.append(time.process_time() - t0)
                ratios.append(result.ratio)
                cps.append(len(result.control_points))
                methods.add(result.method)
                sharp.append(result.max_sharpness_1pm2)
                excess.append(result.min_clearance_m - params.margin_m)
                at = tangent_path(case.world, case.start_xy, case.goal_xy, result.min_clearance_m)
                equal.append(result.length_m / at.length_m)
                u, _ = dense_samples(result.spline(), 0.001)
                jump.append(float(np.abs(np.diff(curvature(result.spline(), u))).max()))
            rows.append(
                {
                    "map": case.name,
                    "obstacles": len(case.world.obstacles),
                    "shortcut": shortcut,
                    "median_ms": 1e3 * statistics.median(times),
                    "max_ms": 1e3 * max(times),
                    "roadmap_ms": 1e3 * statistics.median(deferred),
                    "median_ratio": statistics.median(ratios),
                    "max_ratio": max(ratios),
                    "nodes": int(statistics.median(nodes)),
                    "control_points": int(statistics.median(cps)),
                    "methods": ",".join(sorted(methods)),
                    "max_sharpness": max(sharp),
                    "max_jump": max(jump),
                    "min_excess_m": min(excess),
                    "max_ratio_equal": max(equal),
                }
            )
    return rows


def smoothing_cost(
    names: tuple[str, ...] = ("paper-s1", "paper-s3", "clutter-1", "maze-0", "paper-like"),
    repeats: int = 5,
) -> list[dict]:
    """CPU time of a plan with and without smoothing, side by side in one process.

    ``time.process_time`` (less sensitive to other processes than the wall clock), median over
    planner seeds ``0..repeats-1`` after one warm-up plan per setting. Row keys: map,
    smoothed_ms, unsmoothed_ms, ratio.
    """
    cases = {c.name: c for c in benchmark_maps() + builtin_maps()}
    rows = []
    for name in names:
        case = cases[name]
        medians = []
        for sharpness in (PlannerParams().sharpness_1pm2, None):
            params = PlannerParams(sharpness_1pm2=sharpness)
            plan(case.world, case.start_xy, case.goal_xy, params, np.random.default_rng(999))
            times = []
            for seed in range(repeats):
                rng = np.random.default_rng(seed)
                t0 = time.process_time()
                plan(case.world, case.start_xy, case.goal_xy, params, rng)
                times.append(time.process_time() - t0)
            medians.append(1e3 * statistics.median(times))
        rows.append(
            {
                "map": name,
                "smoothed_ms": medians[0],
                "unsmoothed_ms": medians[1],
                "ratio": medians[0] / medians[1],
            }
        )
    return rows


def format_table(rows: list[dict]) -> str:
    """The rows as a fixed-width text table."""
    head = (
        f"{'map':<14}{'obst':>5}{'shortcut':>9}{'med ms':>8}{'max ms':>8}{'+rdmp':>7}"
        f"{'med ratio':>10}{'max ratio':>10}{'nodes':>7}{'ctrl':>6}{'dk/ds':>9}{'jump':>7}"
        f"{'excess':>8}{'eq ratio':>9}  method"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r['map']:<14}{r['obstacles']:>5}{'on' if r['shortcut'] else 'off':>9}"
            f"{r['median_ms']:>8.1f}{r['max_ms']:>8.1f}{r['roadmap_ms']:>7.1f}"
            f"{r['median_ratio']:>10.4f}"
            f"{r['max_ratio']:>10.4f}{r['nodes']:>7}{r['control_points']:>6}"
            f"{r['max_sharpness']:>9.0f}{r['max_jump']:>7.3f}{1e3 * r['min_excess_m']:>6.2f}mm"
            f"{r['max_ratio_equal']:>9.4f}"
            f"  {r['methods']}"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    if "--smoothing-cost" in sys.argv[1:]:
        for r in smoothing_cost():
            print(
                f"{r['map']:<12} smoothed {r['smoothed_ms']:6.1f} ms  unsmoothed "
                f"{r['unsmoothed_ms']:6.1f} ms  ratio {r['ratio']:.2f}"
            )
    else:
        print(format_table(run()))
