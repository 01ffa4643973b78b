"""The commands list, plan, run, compare, demo and results of :mod:`khepera_mj.cli`."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import sys
from pathlib import Path
from typing import Any

from khepera_mj.cli_common import (
    _check_outputs,
    _check_video_args,
    _controller,
    _list,
    _progress,
    _scenario,
    _write_all,
    _write_json,
)
from khepera_mj.cli_format import _title, episode_failure, format_table, summary_line
from khepera_mj.errors import RunFailure
from khepera_mj.output import plain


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
    scenario = _scenario(args.scenario, args.set)
    _check_outputs((args.json, "--json", ".json"), (args.figure, "--figure", ".png"))
    from khepera_mj.task import plan_reference

    plan, trajectory = plan_reference(scenario)
    jobs = []
    if args.json:
        samples = trajectory.polyline(step_m=0.02)
        data = {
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
        }
        jobs.append((args.json, lambda: _write_json(args.json, data, "--json")))
    if args.figure:
        from khepera_mj.figures import plot_plan

        jobs.append((args.figure, lambda: plot_plan(scenario, plan, trajectory, args.figure)))
    written, failed = _write_all(jobs)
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
    for path in written:
        print(f"wrote {path}")
    if failed:
        raise RunFailure("; ".join(failed))
    return 0


@dataclasses.dataclass
class RunOutcome:
    """What :func:`run_one` returns.

    Attributes:
        result: The episode's :class:`~khepera_mj.evaluation.EpisodeResult`.
        video: The video written, or None (none asked for, or it failed).
        video_error: Why the video failed (one line), or None; the episode ran on without it.
    """

    result: Any
    video: Path | None = None
    video_error: str | None = None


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
) -> RunOutcome:
    """Runs one episode with a progress bar and an optional video.

    ``label``: the progress bar's description (default: the scenario's name).

    The video's partial file is deleted on every way out (an exception, Ctrl-C, SIGTERM); when
    the encoder fails (ffmpeg died, a full disk) the video is dropped, the episode goes on and
    the outcome says why.
    """
    from khepera_mj.errors import EncoderError
    from khepera_mj.evaluation import evaluate

    state: dict[str, Any] = {"video": None, "shown": 0.0, "error": None}
    bar = _progress(scenario.physics.time_limit_s, label or scenario.name, quiet)

    def drop_video(err: EncoderError) -> None:
        state["error"] = f"--video {err}"
        state["video"].close(keep=False)

    def on_step(env, time_s: float) -> None:
        if video is not None and state["error"] is None:
            if state["video"] is None:
                from khepera_mj.video import EpisodeVideo

                state["video"] = EpisodeVideo(env, video, **(video_options or {}))
            try:
                state["video"].maybe_capture(time_s)
            except EncoderError as err:
                drop_video(err)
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
    outcome = RunOutcome(result=result, video_error=state["error"])
    if state["video"] is not None and state["error"] is None:
        try:
            outcome.video = state["video"].close(keep=True)
        except EncoderError as err:
            outcome.video_error = f"--video {err}"
        except BaseException:
            state["video"].close(keep=False)
            raise
    return outcome


def cmd_run(args: argparse.Namespace) -> int:
    scenario = _scenario(args.scenario, args.set)
    tracker = _controller("tracker", args.tracker)
    avoider = _controller("avoider", args.avoider)
    _check_outputs(
        (args.metrics, "--metrics", ".json"),
        (args.figure, "--figure", ".png"),
        (args.video, "--video", ".mp4"),
    )
    video_options = _check_video_args(args) if args.video else None
    outcome = run_one(
        scenario,
        tracker,
        avoider,
        args.seed,
        video=args.video,
        video_options=video_options,
        quiet=args.quiet,
        quality_rendering=args.quality,
    )
    result = outcome.result
    m = result.metrics
    jobs = []
    if args.metrics:
        jobs.append((args.metrics, lambda: _write_json(args.metrics, m, "--metrics")))
    if args.figure:
        from khepera_mj.figures import plot_episode

        def figure() -> None:
            plot_episode(
                result.task.scenario,
                result.task.trajectory,
                result.series,
                args.figure,
                title=_title(m, args.set, args.seed),
                replanned=result.task.replanned_routes,
            )

        jobs.append((args.figure, figure))
    # Every file is written before anything is printed: a closed stdout loses none of them.
    written, failed = _write_all(jobs)
    if outcome.video is not None:
        written.append(args.video)
    if outcome.video_error:
        failed.append(outcome.video_error)
    failure = episode_failure(m)
    if failure:
        failed.insert(0, failure)
    print(summary_line(m, result.series, scenario))
    for path in written:
        print(f"wrote {path}")
    if failed:
        raise RunFailure("; ".join(failed))
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from khepera_mj.plugins import AVOIDERS, TRACKERS

    scenarios = [_scenario(name, args.set) for name in args.scenarios]
    trackers = _list(args.trackers, "--trackers") or list(TRACKERS.builtins)
    avoiders = _list(args.avoiders, "--avoiders") or list(AVOIDERS.builtins)
    for t in trackers:
        _controller("tracker", t, "--trackers")
    for a in avoiders:
        _controller("avoider", a, "--avoiders")
    _check_outputs((args.json, "--json", ".json"), (args.figure, "--figure", ".png"))
    rows = []
    total = len(scenarios) * len(trackers) * len(avoiders)
    for scenario in scenarios:
        for tracker in trackers:
            for avoider in avoiders:
                label = f"episode {len(rows) + 1} of {total}: {scenario.name} {tracker} + {avoider}"
                outcome = run_one(
                    scenario, tracker, avoider, args.seed, quiet=args.quiet, label=label
                )
                rows.append(plain(outcome.result.metrics))
    jobs = []
    if args.json:
        jobs.append((args.json, lambda: _write_json(args.json, rows, "--json")))
    if args.figure:
        from khepera_mj.figures import plot_comparison

        title = f"seed {args.seed}" + (f" ({', '.join(args.set)})" if args.set else "")
        jobs.append((args.figure, lambda: plot_comparison(rows, args.figure, title=title)))
    written, failed = _write_all(jobs)
    failed[:0] = [f for f in map(episode_failure, rows) if f]
    print(format_table(rows, args.format))
    # With a machine-readable table on stdout, the notes go to stderr.
    notes = sys.stderr if args.format in ("csv", "json") else sys.stdout
    for path in written:
        print(f"wrote {path}", file=notes)
    if failed:
        raise RunFailure("; ".join(failed))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    _check_outputs((args.video, "--video", ".mp4"))
    from khepera_mj.demo import run_demo
    from khepera_mj.rendering import check_rendering

    check_rendering(640, 480)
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

    if args.readme:
        results.check_readme(args.readme)

    def progress(label: str) -> None:
        if not args.quiet and sys.stderr is not None:
            with contextlib.suppress(OSError, ValueError):
                print(f"running {label}", file=sys.stderr, flush=True)

    table = results.markdown(results.collect(progress=progress))
    if args.readme:
        results.write_readme(args.readme, table)
    print(table)
    if args.readme:
        print(f"wrote the results section of {args.readme}")
    return 0
