"""A peer row: IR-SIM's cost per 20 ms step beside khepera-mj's, on the same map, same run.

IR-SIM (PyPI ``ir-sim``) is the lightweight 2-D simulator a user would pick for navigation
research: kinematic robots, a 2-D lidar, YAML worlds, no dynamics and no contacts. This
benchmark writes the scenario's world in IR-SIM's format (``world_config``): the arena with
outer walls 0.05 m thick outside it, the known and the unexpected obstacles as static shapes,
a differential-drive circle of the Khepera IV's body radius, a 13-beam lidar of 2 m (the
angle range 12/13 of a turn so that the 13 beams do not repeat; khepera-mj has 8 IR + 5
ultrasonic rangefinders) and IR-SIM's ``dash`` behaviour driving through waypoints every
0.10 m along the route khepera-mj plans, at the navigator's cruise speed, stepped every 0.02 s
(khepera-mj's control period) in ``unobstructed`` collision mode.

Both sides are timed in CPU seconds of this process, interleaved, for as many steps as the
khepera-mj episode has control steps; the median of ``repeats`` is kept for each. khepera-mj's
step is a whole control step of the closed loop (10 MuJoCo substeps with contacts, the
rangefinders, the navigator and the shield, the task's bookkeeping), timed as
``bench_pipeline`` times it (set-up excluded on both sides). The behaviours differ: ``dash``
turns towards the next waypoint and drives through obstacles it is not told about, the
navigator tracks, avoids and yields, so the row compares what one step costs, not what it does.

Needs the optional extra: ``pip install -e ".[bench]"``. Run from the repository root:
``python benchmarks/bench_peer_irsim.py [--repeats 3] [--scenario paper-s1]``; ``run()``
returns a dict for the all-benchmarks runner.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import bench_pipeline
from khepera_mj.evaluation import load
from khepera_mj.geometry import KHEPERA_IV
from khepera_mj.scenario import Scenario
from planners.world import Box, Circle

_clock = time.process_time
#: Lidar of the peer world: beams, range (m) and the angle they span (rad, 12/13 of a turn).
LIDAR_BEAMS = 13
LIDAR_RANGE_M = 2.0
LIDAR_ANGLE_RAD = 2.0 * math.pi * 12 / 13
WAYPOINT_SPACING_M = 0.10
WALL_M = 0.05


class PeerMissing(RuntimeError):
    """IR-SIM is not installed (the optional ``bench`` extra)."""


def _shape(shape: Box | Circle) -> dict:
    if isinstance(shape, Circle):
        return {
            "shape": {"name": "circle", "radius": shape.radius_m},
            "state": [shape.x_m, shape.y_m, 0.0],
            "static": True,
        }
    return {
        # IR-SIM's rectangle: ``length`` along x, ``width`` along y, centred on ``state``.
        "shape": {
            "name": "rectangle",
            "length": shape.x_max_m - shape.x_min_m,
            "width": shape.y_max_m - shape.y_min_m,
        },
        "state": [(shape.x_min_m + shape.x_max_m) / 2, (shape.y_min_m + shape.y_max_m) / 2, 0.0],
        "static": True,
    }


def world_config(scenario: Scenario, route_xy_m, control_period_s: float) -> dict:
    """The scenario as an IR-SIM world (a dict to dump as YAML).

    Args:
        scenario: The khepera-mj scenario (its arena, obstacles, start, speed).
        route_xy_m: ``(N, 2)`` waypoints along the planned route (m, world frame).
        control_period_s: IR-SIM's step (s), khepera-mj's control period.
    """
    width, height = scenario.arena_size_m
    walls = [
        Box(-WALL_M, -WALL_M, width + WALL_M, 0.0),
        Box(-WALL_M, height, width + WALL_M, height + WALL_M),
        Box(-WALL_M, 0.0, 0.0, height),
        Box(width, 0.0, width + WALL_M, height),
    ]
    shapes = walls + list(scenario.known) + [u.shape for u in scenario.unexpected]
    speed = scenario.navigator.speed_mps
    return {
        "world": {
            "height": height,
            "width": width,
            "step_time": control_period_s,
            "sample_time": control_period_s,
            "offset": [0, 0],
            "collision_mode": "unobstructed",
            "control_mode": "auto",
        },
        "robot": [
            {
                "kinematics": {"name": "diff"},
                "shape": {"name": "circle", "radius": KHEPERA_IV.body_radius_m},
                "state": list(scenario.start_pose),
                "goal": [[[float(x), float(y), 0.0] for x, y in route_xy_m[1:]]],
                "vel_min": [-speed, -3.0],
                "vel_max": [speed, 3.0],
                "behavior": {"name": "dash"},
                "sensors": [
                    {
                        "name": "lidar2d",
                        "range_min": 0.0,
                        "range_max": LIDAR_RANGE_M,
                        "angle_range": LIDAR_ANGLE_RAD,
                        "number": LIDAR_BEAMS,
                    }
                ],
            }
        ],
        "obstacle": [_shape(s) for s in shapes],
    }


def _irsim():
    try:
        import irsim
        import yaml
    except ImportError as err:  # the optional extra
        raise PeerMissing(
            f"IR-SIM is not installed ({err.name}): pip install -e '.[bench]'"
        ) from err
    return irsim, yaml


def _quiet() -> None:
    """Silences IR-SIM's loguru sink (set up by ``irsim.make``): its collision warnings, one per
    obstacle the ``dash`` behaviour drives through, would flood the table."""
    try:
        from loguru import logger
    except ImportError:
        return
    logger.remove()


def _irsim_steps(path: Path, steps: int) -> float:
    """CPU seconds for ``steps`` headless IR-SIM steps of the world in ``path`` (set-up
    excluded)."""
    irsim, _ = _irsim()
    _quiet()
    env = irsim.make(str(path), display=False, disable_all_plot=True)
    _quiet()  # make sets its own sink up again
    try:
        t0 = _clock()
        for _ in range(steps):
            env.step()
        return _clock() - t0
    finally:
        env.end(0)


def run(repeats: int = 3, scenario: str = "paper-s1", seed: int = 0) -> dict:
    """Interleaved timings of both sides; medians per 20 ms step (ms) and their ratio."""
    irsim, yaml = _irsim()
    env = load(scenario, tracker=bench_pipeline.TRACKER, avoider=bench_pipeline.AVOIDER, seed=seed)
    env.reset()
    task = env.task
    trajectory = task.trajectory
    s = [i * WAYPOINT_SPACING_M for i in range(int(trajectory.length_m / WAYPOINT_SPACING_M) + 1)]
    if s[-1] < trajectory.length_m:
        s.append(trajectory.length_m)
    route = trajectory.positions_at_arclength(s)
    period = task.control_timestep
    config = world_config(task.scenario, route, period)
    load_before = os.getloadavg()[0]
    ours, theirs, steps = [], [], 0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{scenario}-route.yaml"
        path.write_text(yaml.safe_dump(config, sort_keys=False), encoding="utf-8")
        for _ in range(repeats):
            episode = bench_pipeline._episode(scenario, seed)
            steps = len(episode["ctrls"])
            ours.append(episode["seconds"] / steps)
            theirs.append(_irsim_steps(path, steps) / steps)
    ours_ms = 1e3 * statistics.median(ours)
    theirs_ms = 1e3 * statistics.median(theirs)
    return {
        "scenario": scenario,
        "steps": steps,
        "repeats": repeats,
        "waypoints": len(route) - 1,
        "irsim_version": getattr(irsim, "__version__", "?"),
        "ours_ms": ours_ms,
        "irsim_ms": theirs_ms,
        "ratio": ours_ms / theirs_ms,
        "rtf_ours": period / (1e-3 * ours_ms),
        "rtf_irsim": period / (1e-3 * theirs_ms),
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
    }


def format_run(r: dict) -> str:
    return (
        f"{r['scenario']}, {r['steps']} steps of 20 ms, median of {r['repeats']} interleaved "
        f"runs, load {r['load_before']:.1f} -> {r['load_after']:.1f}\n"
        f"  khepera-mj (10 MuJoCo substeps, contacts, 13 rangefinders, navigator): "
        f"{r['ours_ms']:.2f} ms per step\n"
        f"  ir-sim {r['irsim_version']} (kinematic, 13-beam lidar, dash along "
        f"{r['waypoints']} waypoints): {r['irsim_ms']:.2f} ms per step\n"
        f"  khepera-mj / ir-sim: {r['ratio']:.2f}x (real-time factors {r['rtf_ours']:.1f}x "
        f"and {r['rtf_irsim']:.1f}x)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenario", default="paper-s1")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats: expected a whole number >= 1")
    try:
        print(format_run(run(repeats=args.repeats, scenario=args.scenario)))
    except PeerMissing as err:
        print(f"bench_peer_irsim: {err}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
