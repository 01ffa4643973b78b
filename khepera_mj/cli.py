"""The ``khepera-mj`` command line.

    khepera-mj list
    khepera-mj plan SCENARIO [--figure PNG] [--json FILE]
    khepera-mj run SCENARIO [--tracker T] [--avoider A] [--seed N] [--set key=value ...]
                            [--video MP4] [--figure PNG] [--metrics JSON]
    khepera-mj compare SCENARIO... [--format text|markdown|csv|json] [--json FILE]
                                   [--figure PNG]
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
    from khepera_mj.study import builtin_studies, load_study

    print("scenarios (khepera-mj run NAME; or a TOML file of your own, see the README):")
    names = builtin_names()
    width = max(len(n) for n in names) + 2
    for name in names:
        scenario = load_scenario(name)
        w, h = scenario.arena_size_m
        sx, sy, _ = scenario.start_pose
        gx, gy = scenario.goal_xy_m
        moving = sum(item.moving is not None for item in scenario.unexpected)
        static = len(scenario.unexpected) - moving
        obstacles = f"{len(scenario.known)} known, {static} unexpected" + (
            f", {moving} moving" if moving else ""
        )
        print(
            f"  {name:{width}s}{w:g} x {h:g} m, start ({sx:.2f}, {sy:.2f}) m -> goal "
            f"({gx:.2f}, {gy:.2f}) m; obstacles: {obstacles}"
        )
        print(f"  {'':{width}s}{scenario.description}")
    print("studies (khepera-mj sweep NAME):")
    studies = builtin_studies()
    width = max([len(n) for n in studies] + [0]) + 2
    for name in studies:
        study = load_study(name)
        print(f"  {name:{width}s}{study.size} episodes of {study.base.name}: {study.description}")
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
    if args.verbose:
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
    label: str | None = None,
    **task_kwargs: Any,
):
    """Runs one episode with a progress bar and an optional video; returns the result.

    ``label``: the progress bar's description (default: the scenario's name)."""
    from khepera_mj.evaluation import evaluate

    state: dict[str, Any] = {"video": None, "shown": 0.0}
    bar = _progress(scenario.physics.time_limit_s, label or scenario.name, quiet)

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
        # An episode that ends before the time limit (the goal reached) ends the bar full.
        bar.total = round(result.metrics["episode_time_s"], 1)
        bar.n = bar.total
        bar.refresh()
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
    width = args.width if args.width is not None else (1280 if args.camera == "split" else 640)
    tracker = _controller("tracker", args.tracker)
    avoider = _controller("avoider", args.avoider)
    video_options = {
        "width": width,
        "height": args.height,
        "fps": args.fps,
        "speed": args.video_speed,
        "camera": args.camera,
        "rays": args.rays,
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
    print(summary_line(m, result.series, scenario))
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
            title=_title(m, args.set, args.seed),
            replanned=result.task.replanned_routes,
        )
        print(f"wrote {args.figure}")
    if args.video:
        print(f"wrote {args.video}")
    return 0


def _title(m: dict[str, Any], overrides: Sequence[str], seed: int) -> str:
    """``paper-s1: smc + fuzzy, seed 0 (navigator.speed=0.2)``: the run and its overrides."""
    title = f"{m['scenario']}: {m['tracker']} + {m['avoider']}, seed {seed}"
    return title + (f" ({', '.join(overrides)})" if overrides else "")


def summary_line(metrics: dict[str, Any], series: dict[str, Any], scenario) -> str:
    """One line on an episode: outcome, contacts, the error metrics (named as in the README)."""
    import numpy as np

    m = metrics
    if m["reached_goal"]:
        status = f"reached the goal in {m['travel_time_s']:.1f} s"
    else:
        status = (
            f"did not reach the goal ({m['final_goal_distance_m']:.2f} m away after "
            f"{m['episode_time_s']:.1f} s"
        )
        estimate = series.get("pose_estimate")
        if m["localization"] != "ground-truth" and estimate is not None and len(estimate):
            believed = float(np.hypot(*(estimate[-1][:2] - np.asarray(scenario.goal_xy_m))))
            x, y = estimate[-1][:2]
            status += (
                f"; it believed it was at ({x:.2f}, {y:.2f}) m, {believed:.2f} m from the goal: "
                f"odometry drift {m['odometry_drift_m']:.2f} m"
            )
        status += ")"
    return (
        f"{m['scenario']} ({m['tracker']} + {m['avoider']}): {status}; "
        f"contacts {m['collisions']}, tracking_rmse {_mm(m['tracking_rmse_m'])} "
        f"(to the reference point, while tracking), cross_track_rmse "
        f"{_mm(m['cross_track_rmse_m'])} (to the planned path, whole run), "
        f"avoiding {m['avoidance_time_s']:.1f} s, replans {m['replans']}, "
        f"wall time {m['wall_time_s']:.1f} s"
    )


def _mm(value: float | None) -> str:
    return "-" if value is None or value != value else f"{1000 * value:.1f} mm"


COMPARE_COLUMNS: tuple[tuple[str, str, float, int, str], ...] = (
    # (header, metric key, scale, digits, what it is)
    ("reached", "reached_goal", 1.0, 0, "reached the goal within the time limit"),
    ("time_s", "travel_time_s", 1.0, 1, "time to reach the goal (s); - if missed"),
    ("contacts", "collisions", 1.0, 0, "contact events with walls or obstacles"),
    (
        "tracking_rmse_mm",
        "tracking_rmse_m",
        1000.0,
        1,
        "RMS distance to the reference point, over the tracking stretches only (mm)",
    ),
    (
        "cross_track_rmse_mm",
        "cross_track_rmse_m",
        1000.0,
        1,
        "RMS distance to the planned path, over the whole run (mm)",
    ),
    (
        "wheel_accel_mps2",
        "wheel_speed_variation",
        1.0,
        3,
        "mean |dV/dt| of both measured wheel speeds (m/s^2): lower is steadier",
    ),
    ("avoiding_s", "avoidance_time_s", 1.0, 1, "time spent avoiding (s)"),
    ("clearance_mm", "min_clearance_m", 1000.0, 0, "smallest body-to-obstacle gap (mm)"),
)
"""The columns of ``khepera-mj compare``: one definition per metric, as in ``run``."""

COMPARE_KEYS = tuple(key for _, key, _, _, _ in COMPARE_COLUMNS)
FORMATS = ("text", "markdown", "csv", "json")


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
    total = len(scenarios) * len(trackers) * len(avoiders)
    for scenario in scenarios:
        for tracker in trackers:
            for avoider in avoiders:
                label = f"episode {len(rows) + 1} of {total}: {scenario.name} {tracker} + {avoider}"
                result = run_one(
                    scenario, tracker, avoider, args.seed, quiet=args.quiet, label=label
                )
                rows.append(_clean(result.metrics))
    print(format_table(rows, args.format))
    # With a machine-readable table on stdout, the notes go to stderr.
    notes = sys.stderr if args.format in ("csv", "json") else sys.stdout
    if args.json:
        _write_json(args.json, rows)
        print(f"wrote {args.json}", file=notes)
    if args.figure:
        from khepera_mj.figures import plot_comparison

        title = f"seed {args.seed}" + (f" ({', '.join(args.set)})" if args.set else "")
        plot_comparison(rows, args.figure, title=title)
        print(f"wrote {args.figure}", file=notes)
    return 0


def format_table(rows: Sequence[dict[str, Any]], fmt: str = "text") -> str:
    """The comparison rows as a table (the paper's section VI, measured).

    Args:
        rows: Metrics dictionaries (``evaluate(...).metrics``).
        fmt: ``text`` (aligned columns and a key), ``markdown`` (a pipe table and a key),
            ``csv`` (the metric keys as headers, SI values) or ``json`` (a list of objects).
    """
    if fmt not in FORMATS:
        raise ValueError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    names = ("scenario", "tracker", "avoider")
    if fmt == "json":
        return json.dumps(
            [{k: r.get(k) for k in (*names, "seed", *COMPARE_KEYS)} for r in rows], indent=2
        )
    if fmt == "csv":
        import csv
        import io

        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow((*names, "seed", *COMPARE_KEYS))
        for r in rows:
            writer.writerow([r.get(k) for k in (*names, "seed", *COMPARE_KEYS)])
        return out.getvalue().rstrip("\n")

    def cell(r: dict[str, Any], key: str, scale: float, digits: int) -> str:
        value = r.get(key)
        if key == "reached_goal":
            return "yes" if value else "no"
        if value is None:
            return "-"
        return f"{value * scale:.{digits}f}" if digits else f"{round(value * scale)}"

    header = (*names, *(h for h, _, _, _, _ in COMPARE_COLUMNS))
    body = [
        (
            *(str(r[k]) for k in names),
            *(cell(r, key, scale, digits) for _, key, scale, digits, _ in COMPARE_COLUMNS),
        )
        for r in rows
    ]
    widths = [max(len(row[i]) for row in (header, *body)) for i in range(len(header))]
    numeric = [False] * (len(names) + 1) + [True] * (len(COMPARE_COLUMNS) - 1)

    def line(cells: Sequence[str]) -> list[str]:
        return [
            c.rjust(w) if right else c.ljust(w)
            for c, w, right in zip(cells, widths, numeric, strict=True)
        ]

    key = [
        "scenario: the scenario's name; tracker, avoider: the pair that drove",
        *(f"{h}: {what}" for h, _, _, _, what in COMPARE_COLUMNS),
    ]
    if fmt == "markdown":
        rule = [
            ("-" * (w - 1) + ":") if right else "-" * w
            for w, right in zip(widths, numeric, strict=True)
        ]
        lines = ["| " + " | ".join(line(c)) + " |" for c in (header, *body)]
        lines.insert(1, "| " + " | ".join(rule) + " |")
        return "\n".join([*lines, "", *(f"- {k}" for k in key)])
    lines = ["  ".join(line(c)).rstrip() for c in (header, *body)]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join([*lines, "", "key:", *(f"  {k}" for k in key)])


def cmd_demo(args: argparse.Namespace) -> int:
    _check_suffix(args.video, ".mp4", "--video")
    from khepera_mj.demo import run_demo

    summary = run_demo(video_path=args.video)
    x, y, a = summary["final_pose"]
    ex, ey, ea = summary["eq1_pose"]
    print(
        f"demo: the robot drove an arc for {summary['duration_s']:.1f} s, "
        f"{summary['distance_m']:.2f} m, ending at ({x:.3f}, {y:.3f}) m, heading "
        f"{math.degrees(a):.1f} deg; the paper's eq. 1 predicts ({ex:.3f}, {ey:.3f}) m, "
        f"{math.degrees(ea):.1f} deg ({1000 * math.hypot(x - ex, y - ey):.0f} mm apart); "
        f"{summary['frames']} frames in {summary['wall_time_s']:.1f} s"
    )
    print(f"wrote {summary['video_path']}")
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


SCENARIO_HELP = "a built-in name (khepera-mj list) or a TOML file"
SET_HELP = "override a scenario value, e.g. --set navigator.speed=0.2 (repeatable)"


def build_parser() -> argparse.ArgumentParser:
    from khepera_mj import __version__
    from khepera_mj.plugins import AVOIDERS, TRACKERS
    from khepera_mj.video import CAMERAS

    spec_help = "{} (a built-in: {}; or package.module:Name, see the README's plug-in section)"

    parser = argparse.ArgumentParser(
        prog="khepera-mj",
        description="A Khepera IV in MuJoCo: B-spline/Dijkstra planning with sliding-mode and "
        "fuzzy navigation in a partially-known maze.",
    )
    parser.add_argument(
        "--version", action="version", version=f"%(prog)s {__version__}", help="print the version"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("list", help="list the built-in scenarios and studies")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("plan", help="the off-line phase alone (Figs. 4-8)")
    p.add_argument("scenario", metavar="SCENARIO", help=SCENARIO_HELP)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=SET_HELP)
    p.add_argument("--figure", metavar="PNG", help="draw the roadmap and the route to this PNG")
    p.add_argument(
        "--json",
        metavar="FILE",
        help="write the nodes, route, control points and sampled path (m) to this JSON file",
    )
    p.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="print the planner's notes (e.g. how many nodes it added to connect the start)",
    )
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("run", help="run one episode headless")
    p.add_argument("scenario", metavar="SCENARIO", help=SCENARIO_HELP)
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
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the episode's random draws (default 0)"
    )
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=SET_HELP)
    p.add_argument("--video", metavar="MP4", help="film the episode to this MP4 (H.264)")
    p.add_argument(
        "--figure", metavar="PNG", help="draw the path, errors and wheel speeds to this PNG"
    )
    p.add_argument("--metrics", metavar="JSON", help="write the metrics to this JSON file")
    p.add_argument(
        "--camera",
        choices=CAMERAS,
        default="top",
        help="video camera: top (above the arena, default), chase (behind the robot) or "
        "split (both side by side)",
    )
    p.add_argument(
        "--width",
        type=int,
        metavar="PX",
        help="video width, even (default 640; 1280 with --camera split)",
    )
    p.add_argument("--height", type=int, default=480, metavar="PX", help="video height, even")
    p.add_argument("--fps", type=int, default=30, help="video frames per second (default 30)")
    p.add_argument(
        "--video-speed",
        type=float,
        default=2.0,
        metavar="X",
        help="simulated seconds per video second (default 2)",
    )
    p.add_argument(
        "--no-rays",
        dest="rays",
        action="store_false",
        help="leave the rangefinder rays out of the video",
    )
    p.add_argument(
        "--quality",
        action="store_true",
        help="shadows and reflections (about 5x slower software rendering)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("compare", help="every tracker x avoider pair on each scenario")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help=SCENARIO_HELP)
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
    p.add_argument("--seed", type=int, default=0, help="seed of every episode (default 0)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=SET_HELP)
    p.add_argument(
        "--format",
        choices=FORMATS,
        default="text",
        help="table format: text (aligned, default), markdown, csv or json",
    )
    p.add_argument("--json", metavar="FILE", help="write every episode's metrics to this file")
    p.add_argument(
        "--figure", metavar="PNG", help="bar charts of time, error, contacts to this PNG"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("results", help="the paper's claims beside what this package measures")
    p.add_argument("--readme", metavar="README.md", help="rewrite its results section in place")
    p.add_argument("--quiet", action="store_true", help="do not list the runs as they start")
    p.set_defaults(func=cmd_results)

    p = sub.add_parser("demo", help="the robot drives an arc in models/scene.xml, to an MP4")
    p.add_argument(
        "--video",
        default="videos/demo_arc.mp4",
        metavar="MP4",
        help="where to write the video (default videos/demo_arc.mp4)",
    )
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
