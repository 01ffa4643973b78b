"""Closed-loop cost of navigation episodes against the physics floor, side by side.

Each scenario of ``SCENARIOS`` (``paper-s1``, ``paper-s4`` with its moving obstacle,
``paper-s3`` with its crates) runs as ``khepera_mj.evaluation.evaluate`` steps it (smc + fuzzy,
headless, the navigator at 50 Hz, 10 physics steps per control step); its control steps are
timed, not the set-up (compile, planning, reset). The floor is MuJoCo alone: a copy of the same
compiled model (the unexpected obstacles already placed by the episode's reset), the same
initial state, constant controls (both wheels at the navigator's cruise speed), and
``mujoco.mj_step`` called as many times as the episode took physics steps, with the model's
sensors computed on every step as ``mj_step`` does. More runs split the difference:

* ``floor, sensors off``: the same steps with ``mjDSBL_SENSOR``; the environment computes
  the sensors on the last substep of each control step only (see
  :mod:`khepera_mj.environment`), so the composer run can cost less than the floor;
* ``replay``: the floor again, but each control period's ``ctrl`` is the one the episode applied
  (same trajectory, same contacts), to show the constant-control floor is not flattering;
* ``composer only``: the same environment with ``autopilot=False`` and the task's step hooks
  (``before_step``, ``after_step``, reward, discount, termination) replaced by no-ops on the
  instance, and, like the closed loop (``evaluate`` reads the task's records, not the time
  steps' observations: ``load(..., observations=False)``), no observables: the substeps and the
  observation updater, the least any composer task costs;
* ``no navigator``: ``autopilot=False`` stepped with a constant action, every observable on
  (the task's bookkeeping for a user's own policy, no navigator).

The per-control-step split of the closed loop: ``composer`` is the composer-only run,
``navigator`` the time spent in ``Navigator.step`` and ``SafetyShield.filter`` inside the
episode (timed around the two calls), ``task`` the rest of the episode (sensing, noise, the
action path, records, contacts, clearance, reward and termination).

Every side is timed in CPU seconds of this process (``time.process_time``), scenarios and runs
are interleaved, and the best of ``repeats`` is kept. ``overhead`` is episode / floor; the
real-time factor is simulated seconds / CPU seconds. ``profile()`` runs the ``paper-s1``
episode once under cProfile and charges every function's own time to a module group (numpy,
scipy and builtins are charged to whoever called them).

Run: ``python benchmarks/bench_pipeline.py [--repeats 2] [--scenarios paper-s1,...]
[--profile]`` from the repository root. ``run()`` and ``profile()`` return dicts for the
all-benchmarks runner.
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

#: Every side is timed in CPU seconds of this process (``time.process_time``): on this shared
#: 2-core machine other agents' jobs stretch wall time by a varying factor, CPU time far less.
_clock = time.process_time

SCENARIO = "paper-s1"
TRACKER = "smc"
AVOIDER = "fuzzy"
#: The scenarios measured and the ratio each is held to (None: reported only). paper-s4 has the
#: moving obstacle, paper-s3 the crates that make the navigator avoid and rejoin.
SCENARIOS = {"paper-s1": 3.0, "paper-s4": 3.5, "paper-s3": None}


def _episode(scenario: str, seed: int) -> dict:
    """One closed-loop episode as ``evaluate`` steps it, its steps timed (not the set-up: the
    compile, the planning and the reset), with the ctrl of every control step."""
    env = load(scenario, tracker=TRACKER, avoider=AVOIDER, seed=seed, observations=False)
    timestep = env.reset()
    task = env.task
    spent = [0.0]

    def timed(method):
        def call(*args):
            t = _clock()
            try:
                return method(*args)
            finally:
                spent[0] += _clock() - t

        return call

    # The navigator's and the shield's own time, charged where the task calls them.
    task.navigator.step = timed(task.navigator.step)
    task.shield.filter = timed(task.shield.filter)
    zero = np.zeros(2)
    data = env.physics.data
    ctrls: list[np.ndarray] = []
    t0 = _clock()
    while not timestep.last():
        timestep = env.step(zero)
        ctrls.append(data.ctrl.copy())
    seconds = _clock() - t0
    return {
        "seconds": seconds,
        "navigator_s": spent[0],
        "ctrls": ctrls,
        "speed_mps": task.scenario.navigator.speed_mps,
        "sim_time_s": float(data.time),
        "sim_steps": len(ctrls) * task.physics_steps_per_control_step,
        "reached_goal": task.goal_reached(env.physics),
        "contacts": task.contact_events,
    }


def _floor_setup(scenario: str, seed: int):
    """A copy of the reset episode's compiled model and a fresh MjData in its initial state."""
    env = load(scenario, tracker=TRACKER, avoider=AVOIDER, seed=seed)
    env.reset()
    model = copy.deepcopy(env.physics.model.ptr)
    data = mujoco.MjData(model)
    source = env.physics.data.ptr
    data.qpos[:] = source.qpos
    data.qvel[:] = source.qvel
    data.act[:] = source.act
    data.mocap_pos[:] = source.mocap_pos
    mujoco.mj_forward(model, data)
    return model, data, env.task.physics_steps_per_control_step, env.task.robot.wheel_radius_m


def _floor(
    scenario: str, seed: int, sim_steps: int, ctrl_radps: float, sensors: bool = True
) -> float:
    """Seconds for ``sim_steps`` calls of ``mujoco.mj_step`` at a constant ctrl (with the
    model's sensors computed on every step, or, ``sensors=False``, with none)."""
    model, data, _, _ = _floor_setup(scenario, seed)
    data.ctrl[:] = ctrl_radps
    if not sensors:
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
    t0 = _clock()
    for _ in range(sim_steps):
        mujoco.mj_step(model, data)
    return _clock() - t0


def _replay(scenario: str, seed: int, ctrls: list[np.ndarray]) -> float:
    """Seconds for the episode's physics steps with its recorded ctrl per control period."""
    model, data, substeps, _ = _floor_setup(scenario, seed)
    t0 = _clock()
    for ctrl in ctrls:
        data.ctrl[:] = ctrl
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    return _clock() - t0


def _no_navigator(scenario: str, seed: int, control_steps: int, speed_mps: float) -> float:
    """Seconds for ``control_steps`` composer steps with ``autopilot=False`` (constant action)."""
    env = load(scenario, tracker=TRACKER, avoider=AVOIDER, seed=seed, autopilot=False)
    action = np.full(2, speed_mps)
    env.reset()
    t0 = _clock()
    for _ in range(control_steps):
        env.step(action)
    return _clock() - t0


def _composer_only(scenario: str, seed: int, control_steps: int) -> float:
    """Seconds for ``control_steps`` composer steps with the task's step hooks made no-ops (and,
    as in the closed loop ``evaluate`` runs, no observables)."""
    env = load(
        scenario, tracker=TRACKER, avoider=AVOIDER, seed=seed, autopilot=False, observations=False
    )
    env.reset()
    task = env.task
    task.before_step = lambda *_: None
    task.after_step = lambda *_: None
    task.get_reward = lambda _physics: 0.0
    task.get_discount = lambda _physics: 1.0
    task.should_terminate_episode = lambda _physics: False
    action = np.zeros(2)
    t0 = _clock()
    for _ in range(control_steps):
        env.step(action)
    return _clock() - t0


def _measure(scenario: str, seed: int) -> dict:
    """One repeat of every run for one scenario (CPU seconds, and the episode's facts)."""
    ep = _episode(scenario, seed)
    ctrls = ep["ctrls"]
    _, _, _, radius = _floor_setup(scenario, seed)
    wheel_radps = ep["speed_mps"] / radius
    return {
        "episode": ep,
        "e": ep["seconds"],
        "nav": ep["navigator_s"],
        "f": _floor(scenario, seed, ep["sim_steps"], wheel_radps),
        "f0": _floor(scenario, seed, ep["sim_steps"], wheel_radps, sensors=False),
        "r": _replay(scenario, seed, ctrls),
        "n": _no_navigator(scenario, seed, len(ctrls), ep["speed_mps"]),
        "c": _composer_only(scenario, seed, len(ctrls)),
    }


def _summary(scenario: str, runs: list[dict]) -> dict:
    best = {k: min(r[k] for r in runs) for k in ("e", "f", "f0", "r", "n", "c")}
    # The navigator's share of the best episode (the same run's split, not two runs' bests).
    best["nav"] = min(runs, key=lambda r: r["e"])["nav"]
    ep = runs[-1]["episode"]
    steps = len(ep["ctrls"])
    sim_time = ep["sim_time_s"]
    per_step_us = 1e6 / steps
    return {
        "scenario": scenario,
        "target": SCENARIOS.get(scenario),
        "sim_time_s": sim_time,
        "sim_steps": ep["sim_steps"],
        "control_steps": steps,
        "reached_goal": bool(ep["reached_goal"]),
        "contacts": int(ep["contacts"]),
        "episode_s": best["e"],
        "floor_s": best["f"],
        "floor_no_sensors_s": best["f0"],
        "replay_s": best["r"],
        "no_navigator_s": best["n"],
        "composer_s": best["c"],
        "overhead": best["e"] / best["f"],
        "overhead_replay": best["e"] / best["r"],
        "overhead_no_navigator": best["n"] / best["f"],
        "overhead_composer": best["c"] / best["f"],
        "floor_us": best["f"] * per_step_us,
        "composer_us": best["c"] * per_step_us,
        "task_us": (best["e"] - best["nav"] - best["c"]) * per_step_us,
        "navigator_us": best["nav"] * per_step_us,
        "no_navigator_task_us": (best["n"] - best["c"]) * per_step_us,
        "rtf_episode": sim_time / best["e"],
        "rtf_floor": sim_time / best["f"],
        "rtf_no_navigator": sim_time / best["n"],
    }


def run(repeats: int = 2, seed: int = 0, scenarios=None) -> dict:
    """Measures the episode, the floors and the no-navigator runs; best of ``repeats`` each.

    The scenarios' runs are interleaved (every scenario once, then again), so a change in the
    machine's load reaches all of them.

    Returns keys: load_before, load_after (1-minute load averages), repeats, and
    ``scenarios``: per scenario (in ``SCENARIOS`` order unless given) a dict with sim_time_s,
    sim_steps, control_steps, reached_goal, contacts, target (the ratio it is held to, or
    None), episode_s, floor_s, floor_no_sensors_s, replay_s, no_navigator_s, composer_s,
    overhead (episode / floor), overhead_replay, overhead_no_navigator, overhead_composer, the
    per-control-step costs floor_us, composer_us (composer alone, physics included), task_us
    (the task's bookkeeping: no-navigator run minus composer alone) and navigator_us (episode
    minus no-navigator run: navigator, shield and sensing), rtf_episode, rtf_floor,
    rtf_no_navigator. For the first scenario the same keys sit at the top level too.
    """
    names = list(scenarios or SCENARIOS)
    load_before = os.getloadavg()[0]
    runs: dict[str, list[dict]] = {name: [] for name in names}
    for _ in range(repeats):
        for name in names:
            runs[name].append(_measure(name, seed))
    summaries = [_summary(name, runs[name]) for name in names]
    out = dict(summaries[0])
    out.update(
        scenarios=summaries,
        repeats=repeats,
        load_before=load_before,
        load_after=os.getloadavg()[0],
    )
    return out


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


def format_run(r: dict) -> str:
    """The runs of :func:`run` as text: one block per scenario."""
    lines = []
    for sc in r["scenarios"]:
        target = "reported only" if sc["target"] is None else f"target <= {sc['target']:.1f}x"
        lines += [
            f"{sc['scenario']} {TRACKER}+{AVOIDER}: {sc['sim_time_s']:.2f} sim s, "
            f"{sc['sim_steps']} physics steps, {sc['control_steps']} control steps, goal "
            f"{'yes' if sc['reached_goal'] else 'no'}, {sc['contacts']} contacts",
            f"  {'run':34s} {'wall s':>7s} {'x floor':>8s} {'real-time x':>12s}",
        ]
        for label, key in (
            ("mj_step floor (const ctrl)", "floor_s"),
            ("mj_step floor, sensors off", "floor_no_sensors_s"),
            ("mj_step replay (episode ctrl)", "replay_s"),
            ("composer only (no-op hooks)", "composer_s"),
            ("composer, no navigator", "no_navigator_s"),
            ("closed-loop episode", "episode_s"),
        ):
            lines.append(
                f"  {label:34s} {sc[key]:7.3f} {sc[key] / sc['floor_s']:8.2f} "
                f"{sc['sim_time_s'] / sc[key]:12.1f}"
            )
        floor = sc["floor_us"]
        lines.append(f"  per control step: floor {floor:.0f} us (10 mj_step)")
        for label, key in (
            ("composer (physics included)", "composer_us"),
            ("task (sensing, records, obs.)", "task_us"),
            ("navigator + shield", "navigator_us"),
        ):
            lines.append(f"    {label:32s} {sc[key]:7.0f} us {sc[key] / floor:6.2f}x floor")
        lines.append(f"  closed loop {sc['overhead']:.2f}x the floor ({target})")
    lines.append(
        f"best of {r['repeats']}, interleaved; load {r['load_before']:.1f} before, "
        f"{r['load_after']:.1f} after"
    )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument(
        "--scenarios",
        default=",".join(SCENARIOS),
        help=f"comma-separated scenarios (default {','.join(SCENARIOS)})",
    )
    parser.add_argument("--profile", action="store_true", help="also profile one episode")
    args = parser.parse_args()
    r = run(repeats=args.repeats, scenarios=[s for s in args.scenarios.split(",") if s])
    print(format_run(r))
    if args.profile:
        print()
        print(format_profile(profile()))


if __name__ == "__main__":
    main()
