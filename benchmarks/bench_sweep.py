"""Sweep benchmark: speed-up of 2 workers over 1 and episodes per minute, side by side.

The same small study runs on the local process pool with 1 and then 2 workers (``repeats=2``
runs 1, 2, 2, 1 to even out a changing machine load), each into a fresh results file; the wall
time includes starting the workers (a spawn and the MuJoCo import each). The study is the tests'
tiny scenario (1.5 m square, one wall, one can on the route) x 2 frictions x 2 trackers x 4 seeds
(16 episodes, 1-2.5 s each), or with ``--paper`` paper-s1 x 2 frictions x 2 trackers x 2 seeds
(8 episodes, 5-10 s each). The rows of every run are checked to agree (wall times aside).

Run: ``python benchmarks/bench_sweep.py [--paper] [--repeats 2]`` from the repository root.
``run()`` returns the rows as dicts for an all-benchmarks runner. Other processes on the machine
slow the 2-worker run more than the 1-worker one: the load average is printed with the result.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from khepera_mj.sweep import compare_rows, load_study, read_results, run_study

# The tests' tiny scenario, shared with tests/khepera_mj/test_sweep.py.
TINY_SCENARIO = (
    Path(__file__).resolve().parents[1] / "tests" / "khepera_mj" / "data" / "tiny.toml"
).read_text(encoding="utf-8")

TINY_STUDY = """
name = "bench-tiny"
scenario = "tiny.toml"
seeds = 4
time_limit = 20
[axes]
physics.friction = [1.0, 0.2]
tracker = ["smc", "fuzzy"]
[fixed]
disturbances.obstacle_jitter = 0.1
"""

PAPER_STUDY = """
name = "bench-paper"
scenario = "paper-s1"
seeds = 2
time_limit = 90
[axes]
physics.friction = [1.0, 0.2]
tracker = ["smc", "fuzzy"]
[fixed]
disturbances.obstacle_jitter = 0.15
"""


def run(paper: bool = False, repeats: int = 1) -> list[dict]:
    """Runs the study with 1 and 2 workers; one row per run.

    Row keys: workers, episodes, wall_s, episodes_per_min, speedup (of this run's episodes per
    minute over the mean of the 1-worker runs), mean_episode_s (mean per-episode wall time in
    the workers, set-up included), load_before (1-minute load average), rows_agree (with the
    first run's, wall times aside), code_sha (of the code that ran the episodes: when it differs
    between runs, the package changed during the benchmark and the rows may differ for that).
    """
    orders = [1, 2] if repeats < 2 else [1, 2, 2, 1] * (repeats // 2)
    with tempfile.TemporaryDirectory() as folder:
        base = Path(folder)
        (base / "tiny.toml").write_text(TINY_SCENARIO, encoding="utf-8")
        (base / "study.toml").write_text(PAPER_STUDY if paper else TINY_STUDY, encoding="utf-8")
        study = load_study(base / "study.toml")
        rows, results = [], []
        for i, workers in enumerate(orders):
            out = base / f"run{i}.jsonl"
            load = os.getloadavg()[0]
            summary = run_study(study, out, workers=workers, progress=False)
            episodes = read_results(out)
            results.append(episodes)
            rows.append(
                {
                    "workers": workers,
                    "episodes": summary.ran,
                    "wall_s": summary.wall_time_s,
                    "episodes_per_min": 60.0 * summary.ran / summary.wall_time_s,
                    "mean_episode_s": sum(r["total_wall_time_s"] for r in episodes) / len(episodes),
                    "load_before": load,
                    "rows_agree": not compare_rows(results[0], episodes),
                    "code_sha": ",".join(sorted({r["code_sha"] for r in episodes})),
                }
            )
    single = [r["episodes_per_min"] for r in rows if r["workers"] == 1]
    for row in rows:
        row["speedup"] = row["episodes_per_min"] / (sum(single) / len(single))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paper", action="store_true", help="paper-s1 episodes (slower)")
    parser.add_argument("--repeats", type=int, default=1, help="2: run 1, 2, 2, 1 workers")
    args = parser.parse_args()
    print(f"cpus: {os.cpu_count()}")
    print(
        "workers  episodes  wall s  episodes/min  speed-up  mean episode s  load  rows agree  "
        "code_sha"
    )
    for r in run(paper=args.paper, repeats=args.repeats):
        print(
            f"{r['workers']:7d}  {r['episodes']:8d}  {r['wall_s']:6.1f}  "
            f"{r['episodes_per_min']:12.1f}  {r['speedup']:7.2f}x  {r['mean_episode_s']:14.2f}  "
            f"{r['load_before']:4.1f}  {'yes' if r['rows_agree'] else 'NO':10s}  {r['code_sha']}"
        )


if __name__ == "__main__":
    main()
