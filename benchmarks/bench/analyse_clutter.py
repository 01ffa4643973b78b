"""What makes a clutter-100 floor hard: the README's "What makes a clutter floor hard" numbers.

Reads a bench results file (default ``benchmarks/bench/clutter-100.jsonl``) and prints

* how the failures spread over the floors (how many floors 0-6 of the pairs fail on) beside
  the spread expected if every episode failed independently at the overall rate;
* the correlation of each floor's failure count with each difficulty metric of its ``meta``;
* the failures on floors whose static unexpected obstacles force no detour (they lengthen the
  exact shortest path at ``--margin`` by less than 0.1 %) against the others, the detour
  measured on the regenerated world (``planners.visibility.shortest_path`` on the known map,
  with and without the static unexpected obstacles).

Run from the repository root: ``python benchmarks/bench/analyse_clutter.py [RESULTS.jsonl]
[--margin 0.08]``. Pure analysis: it simulates nothing.
"""

from __future__ import annotations

import argparse
import collections

import numpy as np
from scipy.stats import binom

from khepera_mj.jsonl import read_results
from khepera_mj.study import load_study
from khepera_mj.suites import episode_scenario
from planners.visibility import shortest_path
from planners.world import WorldMap

METRICS = (
    "tortuosity",
    "route_length_m",
    "clearance_min_m",
    "clearance_mean_m",
    "visibility_mean_m",
    "characteristic_dimension_m",
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="?", default="benchmarks/bench/clutter-100.jsonl")
    parser.add_argument("--suite", default="clutter-100")
    parser.add_argument("--margin", type=float, default=0.08, help="robot radius + clearance (m)")
    args = parser.parse_args()

    by_world: dict[int, list[dict]] = collections.defaultdict(list)
    for row in read_results(args.results):
        by_world[row["generate.seed"]].append(row)
    worlds = sorted(w for w, rows in by_world.items() if len(rows) == 6)
    fails = np.array([sum(not r["reached_goal"] for r in by_world[w]) for w in worlds], float)
    rate = fails.sum() / (6 * len(worlds))
    spread = collections.Counter(fails.astype(int).tolist())
    print(f"{len(worlds)} floors with all six pairs; {int(fails.sum())} failures (rate {rate:.3f})")
    print("pairs failing | floors | expected if independent")
    for k in range(7):
        print(f"{k:13d} | {spread.get(k, 0):6d} | {len(worlds) * binom.pmf(k, 6, rate):.1f}")
    for key in METRICS:
        values = np.array([by_world[w][0]["meta"][key] for w in worlds], float)
        print(f"correlation of failures with {key}: {np.corrcoef(values, fails)[0, 1]:+.2f}")

    first = {}
    for episode in load_study(args.suite).episodes():
        first.setdefault(episode.header()["generate.seed"], episode)
    detours = []
    for w in worlds:
        scenario = episode_scenario(first[w])
        known = scenario.known_map
        statics = tuple(u.shape for u in scenario.unexpected if u.moving is None)
        with_them = WorldMap(known.width_m, known.height_m, known.obstacles + statics)
        start, goal = scenario.start_pose[:2], scenario.goal_xy_m
        bare, _ = shortest_path(known, start, goal, args.margin)
        blocked, _ = shortest_path(with_them, start, goal, args.margin)
        detours.append(blocked / bare)
    none = np.array(detours) < 1.001
    print(
        f"static unexpected obstacles force no detour at {args.margin} m on {none.sum()} floors: "
        f"{fails[none].mean():.2f} of 6 pairs fail there, {fails[~none].mean():.2f} on the "
        f"other {(~none).sum()}"
    )


if __name__ == "__main__":
    main()
