"""The ``khepera-mj`` command line.

    khepera-mj list
    khepera-mj plan SCENARIO [--figure PNG] [--json FILE]
    khepera-mj run SCENARIO [--tracker T] [--avoider A] [--seed N] [--set key=value ...]
                            [--video MP4] [--figure PNG] [--metrics JSON]
    khepera-mj compare SCENARIO... [--json FILE] [--figure PNG]
    khepera-mj demo [--video MP4]

SCENARIO is a built-in name (``khepera-mj list``) or a path to a TOML file. Bad input exits with
status 2 and one line on stderr; outputs are written to a temporary name and renamed when
complete, so nothing half-written is left claiming to be a result.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")


from khepera_mj.errors import UserInputError


class UsageError(UserInputError):
    """Bad input from the command line: reported in one line, exit status 2."""


def _write_json(path: str | Path, data: Any) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.partial")
    tmp.write_text(json.dumps(data, indent=2, default=_jsonable) + "\n", encoding="utf-8")
    tmp.replace(out)
    return out


def _jsonable(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _clean(metrics: dict[str, Any]) -> dict[str, Any]:
    """NaN is not JSON: write null instead."""
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in metrics.items()}


def _check_suffix(path: str | None, suffix: str, flag: str) -> None:
    if path is not None and Path(path).suffix.lower() != suffix:
        raise UsageError(f"{flag} {path}: expected a {suffix} file name")


def _scenario(name: str, overrides: Sequence[str] = ()):
    from khepera_mj.scenario import apply_overrides, load_scenario, parse_override

    scenario = load_scenario(name)
    if overrides:
        scenario = apply_overrides(scenario, dict(parse_override(o) for o in overrides))
    return scenario


def _controller(kind: str, spec: str | None, flag: str | None = None) -> str | None:
    """Checks a ``--tracker``/``--avoider`` value against the registry (``None`` passes)."""
    if spec is None:
        return None
    from khepera_mj.plugins import AVOIDERS, TRACKERS

    registry = TRACKERS if kind == "tracker" else AVOIDERS
    return registry.check(spec, flag or f"--{kind}")


def _list(text: str | None, flag: str) -> list[str]:
    if text is None:
        return []
    items = [item.strip() for item in text.split(",")]
    if not all(items):
        raise UsageError(f"{flag} {text}: expected comma-separated names without empty entries")
    return items


def _user_path() -> None:
    """Puts the working directory on ``sys.path`` (as ``python -m`` does), so that
    ``--tracker mymodule:Name`` finds a module beside where the command runs."""
    cwd = os.getcwd()
    if cwd not in sys.path and "" not in sys.path:
        sys.path.insert(0, cwd)


def cmd_list(args: argparse.Namespace) -> int:
    from khepera_mj.scenario import builtin_names, load_scenario

    for name in builtin_names():
        scenario = load_scenario(name)
        print(f"{name:16s} {scenario.description}")
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    _check_suffix(args.figure, ".png", "--figure")
    _check_suffix(args.json, ".json", "--json")
    from khepera_mj.task import plan_reference

    scenario = _scenario(args.scenario, args.set)
    plan, trajectory = plan_reference(scenario)
    print(
        f"{scenario.name}: {len(plan.nodes)} nodes, {len(plan.edges)} roadmap edges, "
        f"route of {len(plan.control_points)} control points, {plan.length_m:.3f} m "
        f"({plan.ratio:.3f} x the shortest, {plan.optimal_length_m:.3f} m), "
        f"max sharpness {plan.max_sharpness_1pm2:.0f} 1/m^2, "
        f"{trajectory.duration_s:.1f} s at {scenario.navigator.speed_mps} m/s"
    )
    for note in plan.notes:
        print(f"  note: {note}")
    if args.json:
        samples = trajectory.polyline(step_m=0.02)
        _write_json(
            args.json,
            {
                "scenario": scenario.name,
                "nodes": plan.nodes,
                "route": list(plan.route),
                "control_points": plan.control_points,
                "length_m": plan.length_m,
                "optimal_length_m": plan.optimal_length_m,
                "ratio": plan.ratio,
                "method": plan.method,
                "min_clearance_m": plan.min_clearance_m,
                "max_sharpness_1pm2": plan.max_sharpness_1pm2,
                "duration_s": trajectory.duration_s,
                "sampled_path": samples,
                "notes": list(plan.notes),
            },
        )
        print(f"wrote {args.json}")
    if args.figure:
        from khepera_mj.figures import plot_plan

        plot_plan(scenario, plan, trajectory, args.figure)
        print(f"wrote {args.figure}")
    return 0


def _progress(total_s: float, label: str, disable: bool):
    from tqdm import tqdm

    return tqdm(
        total=round(total_s, 1),
        unit="sim s",
        desc=label,
        disable=disable,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.0f} sim s "
        "[{elapsed}<{remaining}]",
        file=sys.stderr,
    )


def run_one(
    scenario,
    tracker: str | None,
    avoider: str | None,
    seed: int,
    video: str | None = None,
    video_options: dict[str, Any] | None = None,
    quiet: bool = False,
    **task_kwargs: Any,
):
    """Runs one episode with a progress bar and an optional video; returns the result."""
    from khepera_mj.evaluation import evaluate

    state: dict[str, Any] = {"video": None, "shown": 0.0}
    bar = _progress(scenario.physics.time_limit_s, scenario.name, quiet)

    def on_step(env, time_s: float) -> None:
        if video is not None:
            if state["video"] is None:
                from khepera_mj.video import EpisodeVideo

                state["video"] = EpisodeVideo(env, video, **(video_options or {}))
            state["video"].maybe_capture(time_s)
        if time_s - state["shown"] >= 0.5:
            bar.update(round(time_s - state["shown"], 1))
            state["shown"] = time_s

    try:
        result = evaluate(
            scenario, tracker=tracker, avoider=avoider, seed=seed, on_step=on_step, **task_kwargs
        )
    except BaseException:
        if state["video"] is not None:
            state["video"].close(keep=False)
        raise
    finally:
        bar.close()
    if state["video"] is not None:
        state["video"].close(keep=True)
    return result


def cmd_run(args: argparse.Namespace) -> int:
    _check_suffix(args.video, ".mp4", "--video")
    _check_suffix(args.figure, ".png", "--figure")
    _check_suffix(args.metrics, ".json", "--metrics")
    scenario = _scenario(args.scenario, args.set)
    tracker = _controller("tracker", args.tracker)
    avoider = _controller("avoider", args.avoider)
    video_options = {
        "width": args.width,
        "height": args.height,
        "fps": args.fps,
        "speed": args.video_speed,
        "camera": args.camera,
    }
    result = run_one(
        scenario,
        tracker,
        avoider,
        args.seed,
        video=args.video,
        video_options=video_options,
        quiet=args.quiet,
        quality_rendering=args.quality,
    )
    m = result.metrics
    status = (
        f"reached the goal in {m['travel_time_s']:.1f} s"
        if m["reached_goal"]
        else f"did not reach the goal ({m['final_goal_distance_m']:.2f} m away)"
    )
    print(
        f"{m['scenario']} ({m['tracker']} + {m['avoider']}): {status}; "
        f"collisions {m['collisions']}, tracking RMSE {1000 * m['tracking_rmse_m']:.1f} mm, "
        f"avoidance {m['avoidance_time_s']:.1f} s, replans {m['replans']}, "
        f"wall time {m['wall_time_s']:.1f} s"
    )
    if args.metrics:
        _write_json(args.metrics, _clean(m))
        print(f"wrote {args.metrics}")
    if args.figure:
        from khepera_mj.figures import plot_episode

        plot_episode(
            result.task.scenario,
            result.task.trajectory,
            result.series,
            args.figure,
            title=f"{m['scenario']}: {m['tracker']} + {m['avoider']}",
            replanned=result.task.replanned_routes,
        )
        print(f"wrote {args.figure}")
    if args.video:
        print(f"wrote {args.video}")
    return 0


COMPARE_KEYS = (
    "reached_goal",
    "travel_time_s",
    "collisions",
    "tracking_rmse_m",
    "cross_track_rmse_m",
    "wheel_speed_variation",
    "avoidance_time_s",
    "min_clearance_m",
)


def cmd_compare(args: argparse.Namespace) -> int:
    _check_suffix(args.json, ".json", "--json")
    _check_suffix(args.figure, ".png", "--figure")
    from khepera_mj.plugins import AVOIDERS, TRACKERS

    scenarios = [_scenario(name, args.set) for name in args.scenarios]
    trackers = _list(args.trackers, "--trackers") or list(TRACKERS.builtins)
    avoiders = _list(args.avoiders, "--avoiders") or list(AVOIDERS.builtins)
    for t in trackers:
        _controller("tracker", t, "--trackers")
    for a in avoiders:
        _controller("avoider", a, "--avoiders")
    rows = []
    for scenario in scenarios:
        for tracker in trackers:
            for avoider in avoiders:
                result = run_one(scenario, tracker, avoider, args.seed, quiet=args.quiet)
                rows.append(_clean(result.metrics))
    print(format_table(rows))
    if args.json:
        _write_json(args.json, rows)
        print(f"wrote {args.json}")
    if args.figure:
        from khepera_mj.figures import plot_comparison

        plot_comparison(rows, args.figure)
        print(f"wrote {args.figure}")
    return 0


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """A plain-text table of the comparison rows (the paper's section VI, measured)."""
    header = (
        "scenario",
        "tracker",
        "avoider",
        "goal",
        "time s",
        "hits",
        "track mm",
        "xtrack mm",
        "dV/dt",
        "avoid s",
        "clear mm",
    )
    lines = [" | ".join(header), " | ".join("-" * len(h) for h in header)]
    for r in rows:

        def fmt(value, scale=1.0, digits=1):
            return "-" if value is None else f"{value * scale:.{digits}f}"

        lines.append(
            " | ".join(
                (
                    r["scenario"],
                    r["tracker"],
                    r["avoider"],
                    "yes" if r["reached_goal"] else "no",
                    fmt(r["travel_time_s"]),
                    str(r["collisions"]),
                    fmt(r["tracking_rmse_m"], 1000),
                    fmt(r["cross_track_rmse_m"], 1000),
                    fmt(r["wheel_speed_variation"], 1, 3),
                    fmt(r["avoidance_time_s"]),
                    fmt(r["min_clearance_m"], 1000, 0),
                )
            )
        )
    return "\n".join(lines)


def cmd_demo(args: argparse.Namespace) -> int:
    _check_suffix(args.video, ".mp4", "--video")
    from khepera_mj.demo import run_demo

    summary = run_demo(video_path=args.video)
    print(json.dumps(summary, default=str))
    return 0


def cmd_results(args: argparse.Namespace) -> int:
    from khepera_mj import results

    def progress(label: str) -> None:
        if not args.quiet:
            print(f"running {label}", file=sys.stderr, flush=True)

    table = results.markdown(results.collect(progress=progress))
    print(table)
    if args.readme:
        results.write_readme(args.readme, table)
        print(f"wrote the results section of {args.readme}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from khepera_mj.plugins import AVOIDERS, TRACKERS

    spec_help = "{} (a built-in: {}; or package.module:Name, see the README's plug-in section)"

    parser = argparse.ArgumentParser(
        prog="khepera-mj",
        description="A Khepera IV in MuJoCo: B-spline/Dijkstra planning with sliding-mode and "
        "fuzzy navigation in a partially-known maze.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("list", help="list the built-in scenarios")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("plan", help="the off-line phase alone (Figs. 4-8)")
    p.add_argument("scenario")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--figure", metavar="PNG")
    p.add_argument("--json", metavar="FILE")
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("run", help="run one episode headless")
    p.add_argument("scenario")
    p.add_argument(
        "--tracker",
        metavar="TRACKER",
        help=spec_help.format("the tracker", ", ".join(TRACKERS.builtins)),
    )
    p.add_argument(
        "--avoider",
        metavar="AVOIDER",
        help=spec_help.format("the avoider", ", ".join(AVOIDERS.builtins)),
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario value, e.g. --set navigator.speed=0.2",
    )
    p.add_argument("--video", metavar="MP4")
    p.add_argument("--figure", metavar="PNG")
    p.add_argument("--metrics", metavar="JSON")
    p.add_argument("--camera", choices=("top", "chase"), default="top")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--fps", type=int, default=30)
    p.add_argument(
        "--video-speed",
        type=float,
        default=2.0,
        help="simulated seconds per video second (default 2)",
    )
    p.add_argument(
        "--quality",
        action="store_true",
        help="shadows and reflections (about 5x slower software rendering)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("compare", help="every tracker x avoider pair on each scenario")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO")
    p.add_argument(
        "--trackers",
        help="comma-separated trackers (default: the built-ins "
        + ",".join(TRACKERS.builtins)
        + "; package.module:Name specs too)",
    )
    p.add_argument(
        "--avoiders",
        help="comma-separated avoiders (default: the built-ins "
        + ",".join(AVOIDERS.builtins)
        + "; package.module:Name specs too)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", metavar="FILE")
    p.add_argument("--figure", metavar="PNG")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("results", help="the paper's claims beside what this package measures")
    p.add_argument("--readme", metavar="README.md", help="rewrite its results section in place")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_results)

    p = sub.add_parser("demo", help="the robot drives an arc in models/scene.xml, to an MP4")
    p.add_argument("--video", default="videos/demo_arc.mp4", metavar="MP4")
    p.set_defaults(func=cmd_demo)
    from khepera_mj.study_cli import add_commands

    add_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``khepera-mj`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    _user_path()
    from planners.errors import PlanningError

    try:
        return args.func(args)
    except (UserInputError, PlanningError) as err:
        print(f"khepera-mj: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("khepera-mj: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (``khepera-mj list | head``): stop quietly, as cat does. Python
        # would otherwise report the pipe again when it flushes stdout at exit.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
