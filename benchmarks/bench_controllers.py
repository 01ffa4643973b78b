"""Per-call cost of the on-line controllers and the Sugeno engine's speed-up over simpful.

Run from the repository root: ``python benchmarks/bench_controllers.py``. ``run()`` returns the
rows as dicts for an all-benchmarks runner. Timings are the best of a few repeats
(``time.perf_counter``) on whatever machine runs it; the engine and simpful are timed side by
side on identical rule bases (the simpful twins of ``tests/controllers/_simpful_twin.py``) and
identical random inputs. Targets (issue 4): >= 100x per scalar inference, >= 1000x per input
in the batch call.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

_ROOT = Path(__file__).resolve().parents[1]
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

from controllers.avoider import FuzzyAvoider, FuzzyAvoiderParams, tables_iii_iv_system  # noqa: E402
from controllers.fuzzy_tracker import FuzzyTracker, FuzzyTrackerParams, table_i_system  # noqa: E402
from controllers.kanayama import KanayamaTracker  # noqa: E402
from controllers.smc import SlidingModeParams, SlidingModeTracker  # noqa: E402
from controllers.types import ObstacleView  # noqa: E402
from controllers.wall_follower import (  # noqa: E402
    FuzzyWallFollower,
    WallFollowerParams,
    table_ii_system,
)


class _Ref:
    __slots__ = ("dv_mps2", "heading_rad", "v_mps", "w_radps", "x_m", "y_m")

    def __init__(self, x, y, a, v, w, dv):
        self.x_m, self.y_m, self.heading_rad = x, y, a
        self.v_mps, self.w_radps, self.dv_mps2 = v, w, dv


def _best_per_call(fn, args_list, repeats: int) -> float:
    """Best over ``repeats`` of the mean seconds per call of ``fn(*args)`` over ``args_list``."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for args in args_list:
            fn(*args)
        best = min(best, (time.perf_counter() - t0) / len(args_list))
    return best


def _controller_rows(rng: np.random.Generator, n: int, repeats: int) -> list[dict]:
    poses = rng.uniform(-0.1, 0.1, (n, 3))
    refs = [
        _Ref(*rng.uniform(-0.1, 0.1, 3), rng.uniform(0.1, 0.3), rng.uniform(-1, 1), 0.0)
        for _ in range(n)
    ]
    track_args = [(p, r, 0.02) for p, r in zip(poses, refs, strict=True)]
    views = [
        ObstacleView(
            obstacle_xy_m=tuple(rng.uniform(-0.3, 0.3, 2)),
            d_front_m=float(rng.uniform(0.0, 0.25)),
            d_left_m=float(rng.uniform(0.0, 0.25)),
            d_right_m=float(rng.uniform(0.0, 0.25)),
            prefer_side=int(rng.choice([-1, 0, 1])),
        )
        for _ in range(n)
    ]
    view_args = [(p, v, 0.02) for p, v in zip(poses, views, strict=True)]
    cases = [
        ("SlidingModeTracker", SlidingModeTracker(), track_args),
        (
            "SlidingModeTracker(literal_paper)",
            SlidingModeTracker(SlidingModeParams(literal_paper=True)),
            track_args,
        ),
        ("KanayamaTracker", KanayamaTracker(), track_args),
        ("FuzzyTracker (Table I)", FuzzyTracker(), track_args),
        ("FuzzyAvoider (Tables III/IV)", FuzzyAvoider(), view_args),
        ("FuzzyWallFollower (Table II)", FuzzyWallFollower(), view_args),
    ]
    rows = []
    for name, ctrl, args in cases:
        sec = _best_per_call(ctrl, args, repeats)
        rows.append({"benchmark": "controller_call", "name": name, "us_per_call": sec * 1e6})
    return rows


def _engine_rows(rng: np.random.Generator, n_simpful: int, n_batch: int, repeats: int):
    from tests.controllers._simpful_twin import simpful_evaluate, simpful_twin

    bases = [
        (
            "Table I (6 rules x 2 outputs)",
            table_i_system(FuzzyTrackerParams()),
            [(0.0, 0.08), (-3.2, 3.2)],
        ),
        (
            "Table II (6 rules x 2 outputs)",
            table_ii_system(WallFollowerParams()),
            [(0.0, 0.25), (0.0, 0.15)],
        ),
        (
            "Tables III/IV (35 rules x 2 outputs)",
            tables_iii_iv_system(FuzzyAvoiderParams()),
            [(0.05, 0.40), (-3.2, 3.2)],
        ),
    ]
    rows = []
    for name, system, ranges in bases:
        twin = simpful_twin(system)
        xs = [rng.uniform(lo, hi, n_batch) for lo, hi in ranges]
        points = list(zip(*(x[:n_simpful] for x in xs), strict=True))
        simpful_s = _best_per_call(
            lambda *p, _t=twin, _s=system: simpful_evaluate(_t, _s, *p), points, 3
        )
        scalar_pts = list(zip(*(x[: 20 * n_simpful] for x in xs), strict=True))
        scalar_s = _best_per_call(system.evaluate, scalar_pts, repeats)
        best_batch = math.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            system.evaluate_batch(*xs)
            best_batch = min(best_batch, time.perf_counter() - t0)
        batch_s = best_batch / n_batch
        rows.append(
            {
                "benchmark": "sugeno_vs_simpful",
                "name": name,
                "simpful_us": simpful_s * 1e6,
                "scalar_us": scalar_s * 1e6,
                "batch_us_per_input": batch_s * 1e6,
                "batch_size": n_batch,
                "speedup_scalar": simpful_s / scalar_s,
                "speedup_batch": simpful_s / batch_s,
            }
        )
    return rows


def run(quick: bool = False, seed: int = 0) -> list[dict]:
    """Measure and return the rows (see the module docstring); ``quick`` uses fewer samples."""
    rng = np.random.default_rng(seed)
    n_calls = 2000 if quick else 20000
    repeats = 3 if quick else 5
    rows = _controller_rows(rng, n_calls, repeats)
    rows += _engine_rows(rng, 100 if quick else 500, 10_000, repeats)
    return rows


def main() -> None:
    rows = run()
    print("Per-call cost of each controller (pose, reference/view, dt) -> WheelSpeeds")
    print(f"{'controller':40s} {'us/call':>9s}")
    for r in rows:
        if r["benchmark"] == "controller_call":
            print(f"{r['name']:40s} {r['us_per_call']:9.2f}")
    print()
    print("Sugeno engine vs simpful on identical rule bases (us per inference)")
    print(
        f"{'rule base':38s} {'simpful':>9s} {'scalar':>8s} {'batch/in':>9s} "
        f"{'x scalar':>9s} {'x batch':>9s}"
    )
    for r in rows:
        if r["benchmark"] == "sugeno_vs_simpful":
            print(
                f"{r['name']:38s} {r['simpful_us']:9.1f} {r['scalar_us']:8.2f} "
                f"{r['batch_us_per_input']:9.3f} {r['speedup_scalar']:9.0f} "
                f"{r['speedup_batch']:9.0f}"
            )
    print(f"(batch of {rows[-1]['batch_size']} inputs; targets: >= 100x scalar, >= 1000x batch)")


if __name__ == "__main__":
    main()
