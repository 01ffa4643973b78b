"""The ``khepera-mj`` command line.

    khepera-mj list
    khepera-mj plan SCENARIO [--figure PNG] [--json FILE]
    khepera-mj run SCENARIO [--tracker T] [--avoider A] [--seed N] [--set key=value ...]
                            [--video MP4] [--figure PNG] [--metrics JSON]
    khepera-mj compare SCENARIO... [--format text|markdown|csv|json] [--json FILE]
                                   [--figure PNG]
    khepera-mj view SCENARIO [--tracker T] [--avoider A] [--autopilot | --manual] [--seed N]
    khepera-mj demo [--video MP4]

SCENARIO is a built-in name (``khepera-mj list``) or a path to a TOML file.

Every error is one line on stderr, ``khepera-mj: error: ...`` (``--debug`` or
``KHEPERA_MJ_DEBUG=1`` adds the traceback), with the exit statuses of :data:`EXIT_STATUSES`. Every
output path is checked before any simulation; outputs are written to a partial name and renamed
when complete (nothing half-written is ever left, whatever stops the run), and they are all
written before anything is printed, so a closed standard output loses no file.

Here: the parser and the error boundary. The commands are in :mod:`khepera_mj.cli_run` and
:mod:`khepera_mj.cli_view`, the argument checks in :mod:`khepera_mj.cli_common`, the summary line
and the comparison table in :mod:`khepera_mj.cli_format`.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import traceback
from collections.abc import Sequence

os.environ.setdefault("MUJOCO_GL", "egl")


from khepera_mj.cli_common import (
    SCENARIO_HELP,
    SET_HELP,
    UsageError,
    _seed_arg,
    _user_path,
)
from khepera_mj.cli_format import (
    COMPARE_COLUMNS,
    COMPARE_KEYS,
    FORMATS,
    episode_failure,
    format_table,
    summary_line,
)
from khepera_mj.cli_run import (
    RunOutcome,
    cmd_compare,
    cmd_demo,
    cmd_list,
    cmd_plan,
    cmd_results,
    cmd_run,
    run_one,
)
from khepera_mj.cli_view import cmd_view
from khepera_mj.errors import RunFailure, Terminated, UserInputError

__all__ = [
    "COMPARE_COLUMNS",
    "COMPARE_KEYS",
    "DEBUG_ENV",
    "EXIT_STATUSES",
    "FORMATS",
    "GL_VALUES",
    "RunOutcome",
    "UsageError",
    "build_parser",
    "check_gl_backend",
    "cmd_compare",
    "cmd_demo",
    "cmd_list",
    "cmd_plan",
    "cmd_results",
    "cmd_run",
    "cmd_view",
    "episode_failure",
    "format_table",
    "main",
    "run_one",
    "summary_line",
]

EXIT_STATUSES = (
    (0, "success"),
    (1, "the run failed (physics unstable, the robot left the arena, the video encoder or the "
     "disk failed); every output that could be written was"),
    (2, "bad input (an argument, a file, a value, an output path, the rendering back-end), "
     "found before any simulation"),
    (130, "interrupted (Ctrl-C); no partial file is left"),
    (141, "standard output closed (every file was written first)"),
    (143, "terminated (SIGTERM); no partial file is left"),
)  # fmt: skip
DEBUG_ENV = "KHEPERA_MJ_DEBUG"
GL_VALUES = ("egl", "osmesa", "glfw")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (``khepera-mj: error: ...``, exit 2)."""

    def error(self, message: str):
        command = self.prog.removeprefix("khepera-mj").strip()
        raise UsageError(f"{command + ': ' if command else ''}{message} (see {self.prog} --help)")


def _exit_status_help() -> str:
    import textwrap

    lines = ["exit status:"]
    lines += [
        textwrap.fill(meaning, width=79, initial_indent=f"  {code:<4d} ", subsequent_indent=" " * 7)
        for code, meaning in EXIT_STATUSES
    ]
    lines.append(
        f"errors are one line on stderr; --debug (anywhere) or {DEBUG_ENV}=1 adds the traceback"
    )
    return "\n".join(lines)


def _add_controller_args(p: argparse.ArgumentParser) -> None:
    """``--tracker`` and ``--avoider``: a built-in name or a ``package.module:Name`` plug-in."""
    from khepera_mj.plugins import AVOIDERS, TRACKERS

    spec_help = "{} (a built-in: {}; or package.module:Name, see the README's plug-in section)"
    for flag, noun, registry in (
        ("tracker", "the tracker", TRACKERS),
        ("avoider", "the avoider", AVOIDERS),
    ):
        p.add_argument(
            f"--{flag}",
            metavar=flag.upper(),
            help=spec_help.format(noun, ", ".join(registry.builtins)),
        )


def build_parser() -> argparse.ArgumentParser:
    from khepera_mj import __version__
    from khepera_mj.plugins import AVOIDERS, TRACKERS
    from khepera_mj.video import CAMERAS

    parser = _Parser(
        prog="khepera-mj",
        description="A Khepera IV in MuJoCo: B-spline/Dijkstra planning with sliding-mode and "
        "fuzzy navigation in a partially-known maze.",
        epilog=_exit_status_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--debug", action="store_true", help=f"show the traceback of an error (or {DEBUG_ENV}=1)"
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
    _add_controller_args(p)
    p.add_argument(
        "--seed", type=_seed_arg, default=0, help="seed of the episode's random draws (default 0)"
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
    p.add_argument("--seed", type=_seed_arg, default=0, help="seed of every episode (default 0)")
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

    p = sub.add_parser(
        "view",
        help="watch an episode in an interactive window (needs a display)",
        description="Opens dm_control's viewer on one episode: the planned route in red, the "
        "driven trace (green tracking, blue avoiding), the mode and time top left. Space "
        "pauses, Backspace restarts, +/- change the speed, F1 lists the keys. --manual drives "
        "with I/K (faster, slower) and J/L (turn), O stops. Close the window to quit.",
    )
    p.add_argument("scenario", metavar="SCENARIO", help=SCENARIO_HELP)
    _add_controller_args(p)
    drive = p.add_mutually_exclusive_group()
    drive.add_argument("--autopilot", action="store_true", help="the navigator drives (default)")
    drive.add_argument("--manual", action="store_true", help="drive with the arrow keys")
    p.add_argument(
        "--seed", type=_seed_arg, default=0, help="seed of the episode's random draws (default 0)"
    )
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=SET_HELP)
    p.add_argument(
        "--duration", type=float, metavar="SECONDS", help="close the window after this long"
    )
    p.set_defaults(func=cmd_view)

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
    from khepera_mj import bench, generate

    generate.add_command(sub)
    bench.add_command(sub)
    return parser


def _say(text: str) -> None:
    """One line on stderr, never raising (stderr may be closed)."""
    if sys.stderr is None:
        return
    with contextlib.suppress(OSError, ValueError):
        print(text, file=sys.stderr, flush=True)


def _raise_terminated(signum, frame) -> None:
    raise Terminated


def check_gl_backend() -> None:
    """``MUJOCO_GL``, if set, must name a back-end MuJoCo and dm_control know.

    Raises:
        UsageError: Otherwise (dm_control would fail on import with a long traceback).
    """
    value = os.environ.get("MUJOCO_GL", "egl")
    if value.lower() not in GL_VALUES:
        raise UsageError(
            f"MUJOCO_GL={value!r}: expected one of {', '.join(GL_VALUES)} (egl renders "
            "off-screen without a display; it is the default when MUJOCO_GL is unset)"
        )


def _run(argv: list[str]) -> int:
    from planners.errors import PlanningError

    try:
        check_gl_backend()
        args = build_parser().parse_args(argv)
        _user_path()
        return args.func(args)
    except (UserInputError, PlanningError) as err:
        _report(err, 2)
        return 2
    except RunFailure as err:
        _report(err, 1)
        return 1
    except Terminated:
        _say("khepera-mj: terminated")
        return 143
    except KeyboardInterrupt:
        _say("khepera-mj: interrupted")
        return 130
    except BrokenPipeError:
        # The reader went away (``khepera-mj list | head``): stop quietly, as cat does. Python
        # would otherwise report the pipe again when it flushes stdout at exit.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as err:
        where = f"{err.filename}: " if err.filename else ""
        _report(err, 1, f"{where}{err.strerror or err}")
        return 1
    except Exception as err:
        text = " ".join(str(err).split())
        _report(
            err,
            1,
            f"unexpected {type(err).__name__}: {text} (a bug: please report it with the "
            f"traceback that --debug shows)",
        )
        return 1


_DEBUG = {"on": False}


def _report(err: BaseException, status: int, text: str | None = None) -> None:
    if _DEBUG["on"]:
        with_trace = "".join(traceback.format_exception(err)).rstrip()
        _say(with_trace)
    message = " ".join((text if text is not None else str(err)).split())
    _say(f"khepera-mj: error: {message}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``khepera-mj`` console script; returns the exit status.

    The one error boundary: see :data:`EXIT_STATUSES`. SIGTERM raises
    :class:`~khepera_mj.errors.Terminated` while a command runs, so that partial files are
    removed as on Ctrl-C.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    before = args[: args.index("--")] if "--" in args else args
    _DEBUG["on"] = "--debug" in before or os.environ.get(DEBUG_ENV, "") not in ("", "0")
    if "--debug" in before:
        args.remove("--debug")
    import logging
    import threading

    # dm_control logs a physics failure as a warning too; the one error line already says it.
    logging.getLogger("absl").setLevel(logging.ERROR)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_terminated) if main_thread else None
    try:
        return _run(args)
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
