"""Closed-loop cost of a ``paper-s1`` episode against the physics floor, side by side.

The episode is ``khepera_mj.evaluation.evaluate("paper-s1", "smc", "fuzzy")`` (headless, the
navigator at 50 Hz, 10 physics steps per control step). The floor is MuJoCo alone: a copy of the
same compiled model (the unexpected obstacles already placed by the episode's reset), the same
initial state, constant controls (both wheels at the navigator's cruise speed), and
``mujoco.mj_step`` called as many times as the episode took physics steps
(``metrics["sim_steps"]``). Two more rows split the difference without a profiler:

* ``replay``: the floor again, but each control period's ``ctrl`` is the one the episode applied
  (same trajectory, same contacts), to show the constant-control floor is not flattering;
* ``no navigator``: the same composer environment with ``autopilot=False`` stepped with a
  constant action for the same number of control steps (composer, observables, the task's
  ``before_step``/``after_step`` bookkeeping, no navigator or sensors processing);
* ``composer only``: as ``no navigator`` but with the task's step hooks (``before_step``,
  ``after_step``, reward, discount, termination) replaced by no-ops on the instance: what
  dm_control's composer itself costs (10 Python-level substeps per control step, the
  observation updater, the enabled observables), the least any composer task can cost.

Episodes, floors and the no-navigator run are interleaved and the best of ``repeats`` is kept.
``overhead`` is episode wall time / floor wall time; the real-time factor is simulated seconds /
wall seconds. ``profile()`` runs the episode once under cProfile and charges every function's own
time to a module group (numpy, scipy and builtins are charged to whoever called them).

Run: ``python benchmarks/bench_pipeline.py [--repeats 2] [--profile]`` from the repository root.
``run()`` and ``profile()`` return dicts for the all-benchmarks runner.
"""

from __future__ import annotations

import argparse
import copy
import cProfile
import os
import pstats
import sys
import time
from collections import defaultdict
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mujoco
import numpy as np

from khepera_mj.evaluation import evaluate, load

SCENARIO = "paper-s1"
TRACKER = "smc"
AVOIDER = "fuzzy"


def _episode(seed: int) -> tuple[dict, list[np.ndarray], float]:
    """One closed-loop episode; returns its metrics, the ctrl of every control step, the speed."""
    ctrls: list[np.ndarray] = []

    def on_step(env, _time_s: float) -> None:
        ctrls.append(env.physics.data.ctrl.copy())

    result = evaluate(SCENARIO, tracker=TRACKER, avoider=AVOIDER, seed=seed, on_step=on_step)
    return result.metrics, ctrls, result.task.scenario.navigator.speed_mps


def _floor_setup(seed: int):
    """A copy of the reset episode's compiled model and a fresh MjData in its initial state."""
    env = load(SCENARIO, tracker=TRACKER, avoider=AVOIDER, seed=seed)
    env.reset()
    model = copy.deepcopy(env.physics.model.ptr)
    data = mujoco.MjData(model)
    source = env.physics.data.ptr
    data.qpos[:] = source.qpos
    data.qvel[:] = source.qvel
    data.act[:] = source.act
    mujoco.mj_forward(model, data)
    return model, data, env.task.physics_steps_per_control_step, env.task.robot.wheel_radius_m


def _floor(seed: int, sim_steps: int, ctrl_radps: float) -> float:
    """Seconds for ``sim_steps`` calls of ``mujoco.mj_step`` at a constant ctrl."""
    model, data, _, _ = _floor_setup(seed)
    data.ctrl[:] = ctrl_radps
    t0 = time.perf_counter()
    for _ in range(sim_steps):
        mujoco.mj_step(model, data)
    return time.perf_counter() - t0


def _replay(seed: int, ctrls: list[np.ndarray]) -> float:
    """Seconds for the episode's physics steps with its recorded ctrl per control period."""
    model, data, substeps, _ = _floor_setup(seed)
    t0 = time.perf_counter()
    for ctrl in ctrls:
        data.ctrl[:] = ctrl
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    return time.perf_counter() - t0


def _no_navigator(seed: int, control_steps: int, speed_mps: float) -> float:
    """Seconds for ``control_steps`` composer steps with ``autopilot=False`` (constant action)."""
    env = load(SCENARIO, tracker=TRACKER, avoider=AVOIDER, seed=seed, autopilot=False)
    action = np.full(2, speed_mps)
    t0 = time.perf_counter()
    env.reset()
    for _ in range(control_steps):
        env.step(action)
    return time.perf_counter() - t0


def _composer_only(seed: int, control_steps: int) -> float:
    """Seconds for ``control_steps`` composer steps with the task's step hooks made no-ops."""
    env = load(SCENARIO, tracker=TRACKER, avoider=AVOIDER, seed=seed, autopilot=False)
    env.reset()
    task = env.task
    task.before_step = lambda *_: None
    task.after_step = lambda *_: None
    task.get_reward = lambda _physics: 0.0
    task.get_discount = lambda _physics: 1.0
    task.should_terminate_episode = lambda _physics: False
    action = np.zeros(2)
    t0 = time.perf_counter()
    for _ in range(control_steps):
        env.step(action)
    return time.perf_counter() - t0


def run(repeats: int = 2, seed: int = 0) -> dict:
    """Measures the episode, the floors and the no-navigator run; best of ``repeats`` each.

    Returns keys: sim_time_s, sim_steps, control_steps, reached_goal, episode_s, floor_s,
    replay_s, no_navigator_s, composer_s, overhead (episode / floor), overhead_replay,
    overhead_no_navigator (no-navigator / floor), overhead_composer (composer only / floor),
    rtf_episode, rtf_floor, rtf_no_navigator, load_before (1-minute load average).
    """
    load_before = os.getloadavg()[0]
    episode_s, floor_s, replay_s, plain_s, composer_s = [], [], [], [], []
    metrics = ctrls = speed = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        metrics, ctrls, speed = _episode(seed)
        episode_s.append(min(metrics["wall_time_s"], time.perf_counter() - t0))
        _, _, _, radius = _floor_setup(seed)
        floor_s.append(_floor(seed, metrics["sim_steps"], speed / radius))
        replay_s.append(_replay(seed, ctrls))
        plain_s.append(_no_navigator(seed, len(ctrls), speed))
        composer_s.append(_composer_only(seed, len(ctrls)))
    sim_time = float(metrics["episode_time_s"])
    best = {k: min(v) for k, v in (("e", episode_s), ("f", floor_s), ("r", replay_s))}
    best["n"], best["c"] = min(plain_s), min(composer_s)
    return {
        "sim_time_s": sim_time,
        "sim_steps": int(metrics["sim_steps"]),
        "control_steps": len(ctrls),
        "reached_goal": bool(metrics["reached_goal"]),
        "episode_s": best["e"],
        "floor_s": best["f"],
        "replay_s": best["r"],
        "no_navigator_s": best["n"],
        "composer_s": best["c"],
        "overhead": best["e"] / best["f"],
        "overhead_replay": best["e"] / best["r"],
        "overhead_no_navigator": best["n"] / best["f"],
        "overhead_composer": best["c"] / best["f"],
        "rtf_episode": sim_time / best["e"],
        "rtf_floor": sim_time / best["f"],
        "rtf_no_navigator": sim_time / best["n"],
        "load_before": load_before,
    }


# Module groups for the profile, first match wins (by source path, or the built-in's name).
GROUPS = (
    ("mujoco mj_step1/mj_step2 (C)", ("mujoco._functions.mj_step",)),
    ("mujoco other C calls", ("mujoco._functions", "mujoco._structs", "mujoco._")),
    ("dm_control composer + observation", ("dm_control/composer/",)),
    ("dm_control mujoco/mjcf bindings", ("dm_control/mujoco/", "dm_control/mjcf/")),
    ("khepera_mj.navigation (navigator)", ("khepera_mj/navigation/",)),
    ("khepera_mj.safety (shield)", ("khepera_mj/safety.py",)),
    ("khepera_mj.task", ("khepera_mj/task.py",)),
    ("khepera_mj.robot (sensors, slip)", ("khepera_mj/robot.py",)),
    ("khepera_mj other", ("khepera_mj/",)),
    ("controllers", ("/controllers/",)),
    ("planners.world (raycast, clearance)", ("planners/world.py",)),
    ("planners.trajectory + bspline", ("planners/trajectory.py", "planners/bspline.py")),
    ("planners other", ("/planners/",)),
)


def _group_of(func: tuple[str, int, str]) -> str | None:
    filename, _, name = func
    key = f"{filename}:{name}"
    for group, needles in GROUPS:
        if any(n in key for n in needles):
            return group
    return None


def _charge(stats: pstats.Stats) -> dict[str, float]:
    """Self seconds per group; ungrouped functions pass their time up to their callers.

    An ungrouped function's share goes to each caller in proportion to the own time it spent
    on that caller's calls (cProfile's caller edges); shares are memoised per function, and a
    recursion cycle ends in the "other" group.
    """
    table = stats.stats  # func -> (cc, nc, tt, ct, callers{caller: (cc, nc, tt, ct)})
    other = "other (interpreter, evaluate loop)"
    memo: dict[tuple, dict[str, float]] = {}
    active: set[tuple] = set()

    def shares(func) -> dict[str, float]:
        group = _group_of(func)
        if group is not None:
            return {group: 1.0}
        if func in memo:
            return memo[func]
        entry = table.get(func)
        callers = entry[4] if entry else {}
        edge_sum = sum(edge[2] for edge in callers.values())
        if func in active or not callers or edge_sum <= 0:
            return {other: 1.0}
        active.add(func)
        out: dict[str, float] = defaultdict(float)
        for caller, edge in callers.items():
            for g, f in shares(caller).items():
                out[g] += f * edge[2] / edge_sum
        active.discard(func)
        memo[func] = dict(out)
        return memo[func]

    totals: dict[str, float] = defaultdict(float)
    for func, (_, _, tt, _, _) in table.items():
        if tt > 0:
            for g, f in shares(func).items():
                totals[g] += tt * f
    return dict(totals)


def profile(seed: int = 0, top: int = 12) -> dict:
    """One episode under cProfile.

    Returns keys: total_s (profiled wall), groups ([(group, seconds, share)], largest first),
    top ([(function, cumulative s, share)] of the project's functions by cumulative time).
    """
    profiler = cProfile.Profile()
    t0 = time.perf_counter()
    profiler.enable()
    evaluate(SCENARIO, tracker=TRACKER, avoider=AVOIDER, seed=seed)
    profiler.disable()
    total = time.perf_counter() - t0
    stats = pstats.Stats(profiler)
    charged = _charge(stats)
    spent = sum(charged.values())
    groups = sorted(((g, s, s / spent) for g, s in charged.items()), key=lambda r: -r[1])
    project = []
    for (filename, line, name), (_, _, _, ct, _) in stats.stats.items():
        for root in ("khepera_mj/", "controllers/", "planners/"):
            if root in filename:
                short = filename[filename.index(root) :]
                project.append((f"{short}:{line}({name})", ct, ct / spent))
    project.sort(key=lambda r: -r[1])
    return {"total_s": total, "groups": groups, "top": project[:top]}


def format_profile(prof: dict) -> str:
    """The profile as two text tables (groups by own time; project functions by cumulative)."""
    lines = [
        f"cProfile of one {SCENARIO} episode ({TRACKER} + {AVOIDER}): {prof['total_s']:.2f} s "
        "profiled wall",
        f"{'group (own time; numpy/scipy/builtins charged to the caller)':62s} {'s':>6s} "
        f"{'share':>6s}",
    ]
    lines += [f"{g:62s} {s:6.2f} {100 * f:5.1f}%" for g, s, f in prof["groups"]]
    lines += ["", f"{'project function (cumulative)':62s} {'s':>6s} {'share':>6s}"]
    lines += [f"{n[:62]:62s} {s:6.2f} {100 * f:5.1f}%" for n, s, f in prof["top"]]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--profile", action="store_true", help="also profile one episode")
    args = parser.parse_args()
    r = run(repeats=args.repeats)
    print(
        f"{SCENARIO} {TRACKER}+{AVOIDER}: {r['sim_time_s']:.2f} sim s, {r['sim_steps']} physics "
        f"steps, {r['control_steps']} control steps, goal {'yes' if r['reached_goal'] else 'no'}"
    )
    print(f"{'run':28s} {'wall s':>7s} {'x floor':>8s} {'real-time x':>12s}")
    for label, key in (
        ("mj_step floor (const ctrl)", "floor_s"),
        ("mj_step replay (episode ctrl)", "replay_s"),
        ("composer only (no-op hooks)", "composer_s"),
        ("composer, no navigator", "no_navigator_s"),
        ("closed-loop episode", "episode_s"),
    ):
        print(
            f"{label:28s} {r[key]:7.3f} {r[key] / r['floor_s']:8.2f} "
            f"{r['sim_time_s'] / r[key]:12.1f}"
        )
    print(f"overhead {r['overhead']:.2f}x (target <= 1.5x); load before {r['load_before']:.1f}")
    if args.profile:
        print()
        print(format_profile(profile()))


if __name__ == "__main__":
    main()
