"""Runs every benchmark and prints one table: each row a ratio measured side by side.

Run from the repository root: ``python benchmarks/run_all.py [--profile] [--only NAMES]``
(NAMES: comma-separated of pipeline, peer, sugeno, planner, video, sweep, memory; ``peer``
needs the optional ``bench`` extra, IR-SIM, and says so in its row where it is missing). With
``--profile`` the cProfile breakdown of one closed-loop episode follows the table. Each row's two
sides are measured in the same process and the same run (interleaved where the benchmark
allows), because this 2-core machine is shared and absolute seconds alone mean little; the load
averages before and after are printed with the table. A full run takes about 4 minutes here.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from benchmarks import (  # noqa: E402
    bench_controllers,
    bench_memory,
    bench_peer_irsim,
    bench_pipeline,
    bench_planner,
    bench_sweep,
    bench_video,
)

BENCHMARKS = ("pipeline", "peer", "sugeno", "planner", "video", "sweep", "memory")


def _row(name: str, value: str, target: str, met: bool | None, side_by_side: str) -> dict:
    return {"name": name, "value": value, "target": target, "met": met, "detail": side_by_side}


def pipeline_rows(repeats: int = 2) -> list[dict]:
    """Closed-loop episodes against the mj_step floor, and the cost split (bench_pipeline)."""
    r = bench_pipeline.run(repeats=repeats)
    load = f"best of {repeats}, load {r['load_before']:.1f} -> {r['load_after']:.1f}"
    rows = []
    for sc in r["scenarios"]:
        name = sc["scenario"]
        episode = (
            f"{name} {bench_pipeline.TRACKER}+{bench_pipeline.AVOIDER}, {sc['sim_time_s']:.1f} "
            f"sim s, {sc['sim_steps']} physics steps"
        )
        target = sc["target"]
        rows.append(
            _row(
                f"closed loop / mj_step floor, {name}",
                f"{sc['overhead']:.2f}x",
                "-" if target is None else f"<= {target:.1f}x",
                None if target is None else sc["overhead"] <= target,
                f"{episode}: {sc['episode_s']:.2f} s vs {sc['floor_s']:.3f} s (constant ctrl); "
                f"{load}",
            )
        )
        if name != bench_pipeline.SCENARIO:
            continue
        floor = sc["floor_us"]
        for label, key, limit, what in (
            ("composer", "composer_us", 1.5, "the task's hooks no-ops, physics included"),
            ("task", "task_us", 0.3, "episode minus navigator minus composer alone"),
            ("navigator", "navigator_us", 1.0, "Navigator.step + SafetyShield.filter"),
        ):
            rows.append(
                _row(
                    f"  {label} per control step / floor's",
                    f"{sc[key] / floor:.2f}x",
                    f"<= {limit:.1f}x",
                    sc[key] / floor <= limit,
                    f"{name}: {sc[key]:.0f} us vs {floor:.0f} us ({what})",
                )
            )
        rows += [
            _row(
                "closed-loop episode / mj_step replay",
                f"{sc['overhead_replay']:.2f}x",
                "-",
                None,
                f"floor with the episode's own ctrl per period: {sc['replay_s']:.3f} s",
            ),
            _row(
                "mj_step floor, sensors off / floor",
                f"{sc['floor_no_sensors_s'] / sc['floor_s']:.2f}x",
                "-",
                None,
                "the same steps with mjDSBL_SENSOR (the composer run computes sensors on the "
                f"last substep only): {sc['floor_no_sensors_s']:.3f} s",
            ),
            _row(
                "real-time factor, episode (floor)",
                f"{sc['rtf_episode']:.1f}x ({sc['rtf_floor']:.0f}x)",
                "-",
                None,
                f"simulated s / CPU s; autopilot off {sc['rtf_no_navigator']:.1f}x",
            ),
        ]
    return rows


def peer_rows(repeats: int = 3) -> list[dict]:
    """khepera-mj's control step against IR-SIM's step on the same map (bench_peer_irsim)."""
    name = "control step / IR-SIM's step, paper-s1"
    try:
        r = bench_peer_irsim.run(repeats=repeats)
    except bench_peer_irsim.PeerMissing as err:
        return [_row(name, "not run", "-", None, str(err))]
    return [
        _row(
            name,
            f"{r['ratio']:.2f}x",
            "-",
            None,
            f"{r['ours_ms']:.2f} ms (10 MuJoCo substeps, contacts, rangefinders, navigator) vs "
            f"{r['irsim_ms']:.2f} ms (ir-sim {r['irsim_version']}: kinematic, 13-beam lidar, "
            f"dash); {r['steps']} steps, median of {r['repeats']} interleaved, load "
            f"{r['load_before']:.1f} -> {r['load_after']:.1f}",
        )
    ]


def _sugeno_max_difference(n: int, seed: int = 0) -> tuple[float, int]:
    """Largest |engine - simpful| over ``n`` random inputs on each rule base (and the count)."""
    from controllers.avoider import FuzzyAvoiderParams, tables_iii_iv_system
    from controllers.fuzzy_tracker import FuzzyTrackerParams, table_i_system
    from controllers.wall_follower import WallFollowerParams, table_ii_system
    from tests.controllers._simpful_twin import simpful_evaluate, simpful_twin

    rng = np.random.default_rng(seed)
    bases = [
        (table_i_system(FuzzyTrackerParams()), [(0.0, 0.08), (-3.2, 3.2)]),
        (table_ii_system(WallFollowerParams()), [(0.0, 0.25), (0.0, 0.15)]),
        (tables_iii_iv_system(FuzzyAvoiderParams()), [(0.05, 0.40), (-3.2, 3.2)]),
    ]
    worst, count = 0.0, 0
    for system, ranges in bases:
        twin = simpful_twin(system)
        xs = np.column_stack([rng.uniform(lo, hi, n) for lo, hi in ranges])
        for point in xs:
            ours = system.evaluate(*point)
            theirs = simpful_evaluate(twin, system, *point)
            worst = max(worst, *(abs(ours[k] - theirs[k]) for k in ours))
            count += 1
    return worst, count


def sugeno_rows() -> list[dict]:
    """Sugeno engine against simpful on identical rule bases (bench_controllers)."""
    rows = [r for r in bench_controllers.run(quick=True) if r["benchmark"] == "sugeno_vs_simpful"]
    scalar = min(rows, key=lambda r: r["speedup_scalar"])
    batch = min(rows, key=lambda r: r["speedup_batch"])
    worst, count = _sugeno_max_difference(200)
    return [
        _row(
            "Sugeno scalar speed-up over simpful",
            f"{scalar['speedup_scalar']:.0f}x",
            ">= 100x",
            scalar["speedup_scalar"] >= 100,
            f"smallest of 3 rule bases ({scalar['name']}: {scalar['simpful_us']:.0f} us vs "
            f"{scalar['scalar_us']:.2f} us)",
        ),
        _row(
            "Sugeno batch speed-up over simpful",
            f"{batch['speedup_batch']:.0f}x",
            ">= 1000x",
            batch["speedup_batch"] >= 1000,
            f"smallest of 3 ({batch['name']}: {batch['batch_us_per_input']:.3f} us per input, "
            f"batch of {batch['batch_size']})",
        ),
        _row(
            "Sugeno largest engine-simpful difference",
            f"{worst:.1e}",
            "<= 1e-12",
            worst <= 1e-12,
            f"{count} random inputs over the 3 rule bases, both outputs",
        ),
    ]


def planner_rows() -> list[dict]:
    """Planning time and length against the visibility-graph optimum (bench_planner)."""
    rows = bench_planner.run()
    on = [r for r in rows if r["shortcut"]]
    off = [r for r in rows if not r["shortcut"]]
    worst = max(on, key=lambda r: r["max_ratio"])
    worst_equal = max(on, key=lambda r: r["max_ratio_equal"])
    worst_off = max(off, key=lambda r: r["max_ratio"])
    twenty = [r for r in on if 18 <= r["obstacles"] <= 22]
    slow = max(twenty, key=lambda r: r["median_ms"])
    clutter = max((r for r in on if r["map"].startswith("clutter")), key=lambda r: r["median_ms"])
    slowest = max(on, key=lambda r: r["median_ms"])
    bound = bench_planner.PlannerParams().sharpness_1pm2
    sharpest = max(on, key=lambda r: r["max_sharpness"])
    jumpiest = max(on, key=lambda r: r["max_jump"])
    tightest = min(on, key=lambda r: r["min_excess_m"])
    smoothed = sum(r["methods"] == "smoothed" for r in on)
    return [
        _row(
            "smoothed route: sharpness / bound",
            f"{sharpest['max_sharpness'] / bound:.3f}",
            "<= 1",
            sharpest["max_sharpness"] <= bound and smoothed == len(on),
            f"largest |dk/ds| {sharpest['max_sharpness']:.0f} 1/m^2 ({sharpest['map']}), bound "
            f"{bound:.0f}; {smoothed} of {len(on)} maps smoothed on every seed; largest "
            f"curvature jump on 1 mm samples {jumpiest['max_jump']:.3f} 1/m (bound x 1 mm = "
            f"{bound * 1e-3:.3f}); clearance at least {1e3 * tightest['min_excess_m']:.2f} mm "
            "above the margin",
        ),
        _row(
            "planned length / optimum at equal clearance",
            f"{worst_equal['max_ratio_equal']:.4f}",
            "<= 1.01",
            worst_equal["max_ratio_equal"] <= 1.01,
            f"worst of {len(on)} maps x seeds, defaults (shortcut on): {worst_equal['map']}, "
            "against the shortest path at the clearance the route keeps (margin + the hug's "
            f"slack); against the one at the bare margin {worst['max_ratio']:.4f} "
            f"({worst['map']}); shortcut off: {worst_off['max_ratio']:.3f} ({worst_off['map']})",
        ),
        _row(
            "planning time, ~20 obstacles",
            f"{slow['median_ms']:.0f} ms",
            "< 50 ms",
            slow["median_ms"] < 50,
            f"largest median of {len(twenty)} maps with 18-22 obstacles ({slow['map']}); "
            f"20-obstacle clutter at most {clutter['median_ms']:.0f} ms; slowest map "
            f"{slowest['map']} {slowest['median_ms']:.0f} ms",
        ),
    ]


def video_rows() -> list[dict]:
    """EpisodeVideo against a bare Renderer + write_video (bench_video)."""
    r = bench_video.run()
    return [
        _row(
            "video fps: package / bare pipeline",
            f"{r['ratio']:.2f}",
            ">= 0.8",
            r["ratio"] >= 0.8,
            f"{r['frames']} frames {r['width']}x{r['height']} top_down: "
            f"{r['package_fps']:.1f} vs {r['bare_fps']:.1f} frames/s, load {r['load_before']:.1f}",
        )
    ]


def sweep_rows() -> list[dict]:
    """1 against 2 workers on the same small study (bench_sweep)."""
    rows = bench_sweep.run()
    two = [r for r in rows if r["workers"] == 2]
    one = [r for r in rows if r["workers"] == 1]
    speedup = sum(r["speedup"] for r in two) / len(two)
    agree = all(r["rows_agree"] for r in rows)
    return [
        _row(
            "sweep speed-up, 2 workers / 1",
            f"{speedup:.2f}x",
            ">= 1.7x",
            speedup >= 1.7,
            f"{one[0]['episodes']} episodes: {one[0]['episodes_per_min']:.1f} vs "
            f"{two[0]['episodes_per_min']:.1f} episodes/min; rows agree: "
            f"{'yes' if agree else 'NO'}; load {one[0]['load_before']:.1f}/"
            f"{two[0]['load_before']:.1f}",
        )
    ]


def memory_rows() -> list[dict]:
    """Peak resident memory in subprocesses (bench_memory)."""
    r = bench_memory.run()
    base = r["baseline"]["max_process_mb"]
    run, sweep = r["run_video"], r["sweep_2"]
    return [
        _row(
            "peak RSS, run paper-s1 --video / baseline",
            f"{r['run_video_ratio']:.2f}x",
            "-",
            None,
            f"{run['max_process_mb']:.0f} MB largest process, {run['tree_mb']:.0f} MB with "
            f"ffmpeg; baseline (import + env reset) {base:.0f} MB",
        ),
        _row(
            "peak RSS, 2-worker sweep tree / baseline",
            f"{r['sweep_tree_ratio']:.2f}x",
            "-",
            None,
            f"{sweep['tree_mb']:.0f} MB parent + workers (largest process "
            f"{sweep['max_process_mb']:.0f} MB), 4 episodes",
        ),
    ]


RUNNERS = {
    "pipeline": pipeline_rows,
    "peer": peer_rows,
    "sugeno": sugeno_rows,
    "planner": planner_rows,
    "video": video_rows,
    "sweep": sweep_rows,
    "memory": memory_rows,
}


def format_table(rows: list[dict]) -> str:
    """The rows as a Markdown table (readable in a terminal too)."""
    lines = [
        "| benchmark | ratio | target | met | measured side by side |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        met = "-" if r["met"] is None else ("yes" if r["met"] else "**no**")
        lines.append(f"| {r['name']} | {r['value']} | {r['target']} | {met} | {r['detail']} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="comma-separated subset of " + ",".join(BENCHMARKS))
    parser.add_argument(
        "--profile", action="store_true", help="print the cProfile breakdown of one episode too"
    )
    args = parser.parse_args()
    names = args.only.split(",") if args.only else list(BENCHMARKS)
    for name in names:
        if name not in RUNNERS:
            parser.error(f"--only {name}: expected one of {', '.join(BENCHMARKS)}")
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    rows, seconds = [], {}
    for name in names:
        print(f"running {name} ...", file=sys.stderr, flush=True)
        # What earlier benchmarks left alive (compiled models, environments, IR-SIM's world)
        # moves out of the collector's reach, so that it does not slow the next one's garbage
        # collections: each benchmark runs as if it were the first.
        gc.collect()
        gc.freeze()
        t = time.perf_counter()
        rows += RUNNERS[name]()
        seconds[name] = time.perf_counter() - t
    prof = bench_pipeline.profile() if args.profile else None
    total = time.perf_counter() - t0
    load_after = os.getloadavg()
    print(
        f"{time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} CPUs, load average (1/5/15 min) "
        f"{' '.join(f'{v:.1f}' for v in load_before)} before, "
        f"{' '.join(f'{v:.1f}' for v in load_after)} after; {total:.0f} s in all "
        f"({', '.join(f'{k} {v:.0f} s' for k, v in seconds.items())})"
    )
    print()
    print(format_table(rows))
    if prof is not None:
        print()
        print(bench_pipeline.format_profile(prof))


if __name__ == "__main__":
    main()
