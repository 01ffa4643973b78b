"""Argument checks and output helpers shared by the commands of :mod:`khepera_mj.cli`."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from khepera_mj.errors import RunFailure, UserInputError
from khepera_mj.output import check_output_path, progress_bar, write_json
from planners import validation


class UsageError(UserInputError):
    """Bad input from the command line: reported in one line, exit status 2."""


def _check_suffix(path: str | None, suffix: str, flag: str) -> None:
    if path is not None and Path(path).suffix.lower() != suffix:
        raise UsageError(f"{flag} {path}: expected a {suffix} file name")


def _check_outputs(*outputs: tuple[str | None, str, str | None]) -> None:
    """Checks every (path, option, suffix) given, names first, then the places (see
    :func:`~khepera_mj.output.check_output_path`), before anything runs."""
    given = [(path, option, suffix) for path, option, suffix in outputs if path is not None]
    for path, option, suffix in given:
        if suffix is not None:
            _check_suffix(path, suffix, option)
    for path, option, suffix in given:
        check_output_path(path, option, suffix)


def _write_all(jobs: Sequence[tuple[str, Callable[[], Any]]]) -> tuple[list[str], list[str]]:
    """Runs each (path, write) job; a failure does not stop the others.

    Returns:
        The paths written and one message per failure.
    """
    written, failed = [], []
    for path, job in jobs:
        try:
            job()
        except RunFailure as err:
            failed.append(str(err))
        else:
            written.append(path)
    return written, failed


def _write_json(path: str | Path, data: Any, option: str) -> Path:
    return write_json(path, data, option)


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


def _progress(total_s: float, label: str, disable: bool):
    return progress_bar(
        round(total_s, 1),
        label,
        "sim s",
        disable,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.0f} sim s "
        "[{elapsed}<{remaining}]",
    )


_VIDEO_FLAGS = {"width": "--width", "height": "--height", "fps": "--fps", "speed": "--video-speed"}


def _check_video_args(args: argparse.Namespace) -> dict[str, Any]:
    """The video options, checked before anything runs; a rendering back-end is tried too."""
    from khepera_mj.rendering import check_rendering, check_video_options

    width = args.width if args.width is not None else (1280 if args.camera == "split" else 640)
    try:
        check_video_options(width, args.height, args.fps, args.video_speed)
    except ValueError as err:
        name, _, rest = str(err).partition(": ")
        raise UsageError(f"{_VIDEO_FLAGS.get(name, name)}: {rest}") from None
    check_rendering(width, args.height)
    return {
        "width": width,
        "height": args.height,
        "fps": args.fps,
        "speed": args.video_speed,
        "camera": args.camera,
        "rays": args.rays,
    }


SCENARIO_HELP = "a built-in name (khepera-mj list) or a TOML file"
SET_HELP = "override a scenario value, e.g. --set navigator.speed=0.2 (repeatable)"


def _seed_arg(text: str) -> int:
    """argparse type of ``--seed``: an integer in numpy's seed range."""
    try:
        value = int(text)
    except ValueError:
        value = text
    try:
        return validation.seed("seed", value)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err).partition(": ")[2]) from None
