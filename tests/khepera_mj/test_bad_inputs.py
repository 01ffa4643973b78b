"""Bad inputs, faults and interrupts, table-driven: every one is a clear line, nothing is lost.

Each command-line case asserts the exit status, a single ``khepera-mj: error: ...`` line on stderr
naming the culprit, no traceback, no partial or probe file left, and (for a run that completed)
the results written. Most cases fail before any simulation; those that simulate use a tiny arena
and a few simulated seconds. Interrupts are signals sent to the process group of a subprocess,
as a terminal sends Ctrl-C.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from khepera_mj.cli import main
from khepera_mj.errors import UserInputError
from khepera_mj.scenario import ScenarioError, load_scenario
from khepera_mj.sweep import StudyError, load_study
from tests.khepera_mj._processes import terminal_signals

REPO_ROOT = Path(__file__).resolve().parents[2]

TINY = """\
name = "tiny"
arena = { size = [0.8, 0.5] }
start = { pose = [0.15, 0.25, 0.0] }
goal = { position = [0.6, 0.25] }
physics = { time_limit = 4.0 }
"""

# A box that sweeps across the robot's start at 10 m/s: the robot is thrown out of the arena.
FAST_MOVER = """\
name = "fast-mover"
arena = { size = [0.8, 0.5] }
start = { pose = [0.2, 0.25, 0.0] }
goal = { position = [0.6, 0.25] }
physics = { time_limit = 3.0 }
[[unexpected]]
circle = [0.2, 0.06, 0.04]
moving = { path = [[0.2, 0.06], [0.2, 0.44]], speed = 10.0 }
"""

# Start within the goal tolerance: the goal is reached at once, nothing is tracked.
AT_GOAL = TINY.replace("[0.6, 0.25] }", "[0.18, 0.25], tolerance = 0.05 }").replace(
    '"tiny"', '"at-goal"'
)


def _study(name: str = "tiny-study", body: str = "seeds = 1\n[axes]\ntracker = ['smc']\n") -> str:
    return f'name = "{name}"\nscenario = "tiny.toml"\ntime_limit = 1.0\n{body}'


FILES: dict[str, str | bytes | None] = {
    "tiny.toml": TINY,
    "fast.toml": FAST_MOVER,
    "at-goal.toml": AT_GOAL,
    "afile": "not a folder\n",
    "adir.json": None,  # None: a directory
    "adir.mp4": None,
    "folder.toml": None,
    "latin1.toml": 'name = "caf\xe9"\n'.encode("latin-1"),
    "broken.toml": "name = \n",
    "unknown-key.toml": TINY + "colour = 'red'\n",
    "many-nodes.toml": TINY + "[planner]\nnodes = 20000\n",
    "no-nodes.toml": TINY + "[planner]\nnodes = 0\n",
    "start-in-box.toml": TINY + "[[known]]\nbox = [0.1, 0.2, 0.2, 0.3]\n",
    "big-seed.toml": _study(body="seeds = [4294967296]\n"),
    "neg-seeds.toml": _study(body="seeds = -1\n"),
    "huge-count.toml": _study(body="seeds = 100000000000\n"),
    "dup-number.toml": _study(body="seeds = 1\n[axes]\nphysics.friction = [1, 1.0]\n"),
    "dup-name.toml": _study(body="seeds = 1\n[axes]\ntracker = ['smc', 'smc']\n"),
    "study-key.toml": _study() + "workers = 3\n",
    "study-latin1.toml": ("# caf\xe9\n" + _study()).encode("latin-1"),
    "study-dir.toml": None,
    "README-no-markers.md": "# a readme without the results markers\n",
    "mixed.jsonl": "".join(
        json.dumps({"study": s, "key": f"seed={i}", "tracker": "smc", "avoider": "fuzzy"}) + "\n"
        for s in ("study-a", "study-b")
        for i in range(2)
    ),
}


@pytest.fixture
def place(tmp_path, monkeypatch):
    """A working folder with every input file of the tables; returns it."""
    for name, content in FILES.items():
        path = tmp_path / name
        if content is None:
            path.mkdir()
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _snapshot(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def _leftovers(folder: Path) -> list[str]:
    return [
        str(p.relative_to(folder))
        for p in folder.rglob("*")
        if ".partial" in p.name or p.name.endswith(".probe")
    ]


def _one_error_line(stderr: str, fragment: str) -> str:
    assert "Traceback" not in stderr, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    assert lines[0].startswith("khepera-mj: error: "), lines[0]
    assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


@dataclasses.dataclass(frozen=True)
class Case:
    argv: tuple[str, ...]
    fragment: str  # the culprit the one-line message must name
    status: int = 2
    env: tuple[tuple[str, str], ...] = ()


VIDEO = ("--video", "v.mp4")
BAD_COMMAND_LINES = {
    # Arguments.
    "seed-negative": Case(("run", "tiny.toml", "--seed", "-1"), "--seed"),
    "seed-above-numpy": Case(("run", "tiny.toml", "--seed", "4294967296"), "4294967295"),
    "seed-not-int": Case(("run", "tiny.toml", "--seed", "1.5"), "--seed"),
    "compare-seed": Case(("compare", "tiny.toml", "--seed", "-3"), "--seed"),
    "odd-width": Case(("run", "tiny.toml", *VIDEO, "--width", "641"), "--width"),
    "odd-height": Case(("run", "tiny.toml", *VIDEO, "--height", "31"), "--height"),
    "fps-zero": Case(("run", "tiny.toml", *VIDEO, "--fps", "0"), "--fps"),
    "speed-negative": Case(("run", "tiny.toml", *VIDEO, "--video-speed", "-1"), "--video-speed"),
    "frame-too-large": Case(
        ("run", "tiny.toml", *VIDEO, "--width", "20000", "--height", "20000"), "4096"
    ),
    "unknown-tracker": Case(("run", "tiny.toml", "--tracker", "pid"), "--tracker"),
    "compare-trackers": Case(("compare", "tiny.toml", "--trackers", "smc,pid"), "--trackers"),
    "set-bad-value": Case(("run", "tiny.toml", "--set", "navigator.speed=fast"), "navigator.speed"),
    "set-unknown-key": Case(("run", "tiny.toml", "--set", "robot.colour=1"), "robot.colour"),
    "set-node-cap": Case(("plan", "tiny.toml", "--set", "planner.nodes=20000"), "planner.nodes"),
    "no-such-command": Case(("fly", "tiny.toml"), "invalid choice: 'fly'"),
    "gl-backend": Case(
        ("run", "tiny.toml"), "MUJOCO_GL='nonsense'", env=(("MUJOCO_GL", "nonsense"),)
    ),
    # Outputs, checked before any simulation.
    "metrics-suffix": Case(("run", "tiny.toml", "--metrics", "m.txt"), "--metrics m.txt"),
    "metrics-is-dir": Case(("run", "tiny.toml", "--metrics", "adir.json"), "is a directory"),
    "metrics-below-file": Case(
        ("run", "tiny.toml", "--metrics", "afile/m.json"), "afile is a file"
    ),
    "figure-below-file": Case(("run", "tiny.toml", "--figure", "afile/x/f.png"), "--figure"),
    "video-is-dir": Case(("run", "tiny.toml", "--video", "adir.mp4"), "--video adir.mp4"),
    "plan-json-below-file": Case(("plan", "tiny.toml", "--json", "afile/p.json"), "--json"),
    "plan-figure-suffix": Case(("plan", "tiny.toml", "--figure", "p.jpg"), "--figure p.jpg"),
    "compare-json-is-dir": Case(("compare", "tiny.toml", "--json", "adir.json"), "--json"),
    "sweep-out-below-file": Case(("sweep", "dup-name.toml", "--out", "afile/r.jsonl"), "axes"),
    "sweep-out-suffix": Case(("sweep", "neg-seeds.toml", "--out", "r.txt"), "seeds"),
    "report-figure-dir-file": Case(
        ("report", "mixed.jsonl", "--study", "study-a", "--figure-dir", "afile"), "--figure-dir"
    ),
    "demo-video-below-file": Case(("demo", "--video", "afile/d.mp4"), "--video afile/d.mp4"),
    "readme-missing": Case(("results", "--readme", "missing.md"), "--readme missing.md"),
    "readme-no-markers": Case(("results", "--readme", "README-no-markers.md"), "markers"),
    "readme-is-dir": Case(("results", "--readme", "adir.json"), "is a directory"),
    # Scenario files.
    "scenario-missing": Case(("run", "nowhere.toml"), "nowhere.toml: no such scenario file"),
    "scenario-is-dir": Case(("run", "folder.toml"), "folder.toml: is a directory"),
    "scenario-not-utf8": Case(("run", "latin1.toml"), "latin1.toml: not UTF-8"),
    "scenario-bad-toml": Case(("plan", "broken.toml"), "broken.toml: invalid TOML"),
    "scenario-unknown-key": Case(("run", "unknown-key.toml"), "colour"),
    "scenario-node-cap": Case(("run", "many-nodes.toml"), "planner.nodes"),
    "scenario-no-nodes": Case(("plan", "no-nodes.toml"), "planner.nodes"),
    "scenario-start-blocked": Case(("run", "start-in-box.toml"), "start.pose"),
    "builtin-unknown": Case(("run", "paper-s9"), "paper-s9: not a built-in scenario"),
    # Study and results files.
    "study-seed-range": Case(("sweep", "big-seed.toml"), "seeds[0]"),
    "study-seed-count": Case(("sweep", "neg-seeds.toml"), "seeds"),
    "study-seed-huge-count": Case(("sweep", "huge-count.toml"), "seeds"),
    "study-axis-1-and-1.0": Case(("sweep", "dup-number.toml"), "axes.physics.friction[1]"),
    "study-axis-twice": Case(("sweep", "dup-name.toml"), "axes.tracker[1]"),
    "study-unknown-key": Case(("sweep", "study-key.toml"), "workers"),
    "study-not-utf8": Case(("sweep", "study-latin1.toml"), "not UTF-8"),
    "study-is-dir": Case(("sweep", "study-dir.toml"), "is a directory"),
    "report-mixed-studies": Case(("report", "mixed.jsonl"), "2 studies"),
    "report-unknown-study": Case(("report", "mixed.jsonl", "--study", "c"), "--study c"),
    "report-missing": Case(("report", "none.jsonl"), "none.jsonl"),
}


@pytest.mark.parametrize("case", BAD_COMMAND_LINES.values(), ids=BAD_COMMAND_LINES.keys())
def test_bad_command_line_is_one_line_before_anything_runs(case, place, capsys, monkeypatch):
    for key, value in case.env:
        monkeypatch.setenv(key, value)
    before = _snapshot(place)
    started = time.perf_counter()
    status = main(list(case.argv))
    elapsed = time.perf_counter() - started
    captured = capsys.readouterr()
    assert status == case.status, captured.err
    _one_error_line(captured.err, case.fragment)
    assert captured.out == ""  # nothing ran, nothing to report
    assert _snapshot(place) == before  # no output, no partial file, no probe
    assert elapsed < 30, "it should fail before any simulation"


def test_exit_statuses_are_in_the_help(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    for status in ("0", "1", "2", "130", "141", "143"):
        assert f"  {status} " in text, status
    assert "--debug" in text and "KHEPERA_MJ_DEBUG" in text


def test_debug_shows_the_traceback(place, capsys, monkeypatch):
    assert main(["--debug", "run", "latin1.toml"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.rstrip().splitlines()[-1].startswith("khepera-mj: error:")
    monkeypatch.setenv("KHEPERA_MJ_DEBUG", "1")
    assert main(["run", "latin1.toml"]) == 2
    assert "Traceback" in capsys.readouterr().err


# ----------------------------------------------------------------------------------------------
# The API: typed exceptions with the same one-line messages.


def _evaluate(*args, **kwargs):
    from khepera_mj.evaluation import evaluate

    return evaluate(*args, **kwargs)


def _load(*args, **kwargs):
    from khepera_mj.evaluation import load

    return load(*args, **kwargs)


def _video_options(*args):
    from khepera_mj.rendering import check_video_options

    return check_video_options(*args)


def _planner_params(**kwargs):
    from planners.roadmap import PlannerParams

    return PlannerParams(**kwargs)


def _box(*args):
    from planners.world import Box

    return Box(*args)


def _tracker(**kwargs):
    from controllers.smc import SlidingModeParams

    return SlidingModeParams(**kwargs)


BAD_API_CALLS = {
    "evaluate-seed-negative": (lambda: _evaluate("tiny.toml", seed=-1), UserInputError, "seed"),
    "evaluate-seed-2**32": (lambda: _evaluate("tiny.toml", seed=2**32), UserInputError, "seed"),
    "load-seed-float": (lambda: _load("tiny.toml", seed=1.5), UserInputError, "seed"),
    "overrides-list": (
        lambda: _evaluate("tiny.toml", overrides=[("navigator.speed", 0.2)]),
        UserInputError,
        "overrides",
    ),
    "overrides-value": (
        lambda: _evaluate("tiny.toml", overrides={"navigator.speed": "fast"}),
        ScenarioError,
        "navigator.speed",
    ),
    "scenario-type": (lambda: _evaluate(42), UserInputError, "scenario"),
    "load-scenario-dir": (lambda: load_scenario("folder.toml"), ScenarioError, "is a directory"),
    "load-scenario-latin1": (lambda: load_scenario("latin1.toml"), ScenarioError, "UTF-8"),
    "load-study-seed": (lambda: load_study("big-seed.toml"), StudyError, "seeds[0]"),
    "load-study-duplicate": (lambda: load_study("dup-number.toml"), StudyError, "1.0"),
    "video-odd-width": (lambda: _video_options(641, 480, 30), ValueError, "width"),
    "video-fps": (lambda: _video_options(640, 480, 0), ValueError, "fps"),
    "planner-nodes": (lambda: _planner_params(node_count=0), ValueError, "node_count: expected"),
    "box-nan": (lambda: _box(0, 0, float("nan"), 1), ValueError, "x_max_m: expected a finite"),
    "smc-gain": (lambda: _tracker(k1_mps=-1.0), ValueError, "k1_mps: expected a finite number"),
}


@pytest.mark.parametrize(
    ("call", "error", "fragment"), BAD_API_CALLS.values(), ids=BAD_API_CALLS.keys()
)
def test_bad_api_call_raises_a_typed_one_line_error(call, error, fragment, place):
    with pytest.raises(error) as caught:
        call()
    message = str(caught.value)
    assert "\n" not in message and fragment in message, message
    assert ": expected " in message or "UTF-8" in message or "directory" in message


# ----------------------------------------------------------------------------------------------
# Runs that fail (exit 1) keep every result they can.


@pytest.mark.sim
def test_robot_out_of_the_arena_is_a_failed_run_with_metrics(place, capsys):
    assert main(["run", "fast.toml", "--quiet", "--metrics", "out/m.json"]) == 1
    captured = capsys.readouterr()
    _one_error_line(captured.err, "pushed out of the arena")
    metrics = json.loads((place / "out/m.json").read_text())
    assert metrics["left_arena"] is True and metrics["physics_error"] is None
    assert metrics["reached_goal"] is False
    assert "pushed out of the arena" in captured.out  # the summary says so too
    assert not _leftovers(place)


@pytest.mark.sim
def test_physics_failure_is_recorded_in_the_metrics(place):
    def blow_up(env, time_s: float) -> None:
        if time_s > 0.5:
            env.physics.data.qvel[:] = 1e12  # MuJoCo's BADQACC/BADQVEL on the next step

    metrics = _evaluate("tiny.toml", on_step=blow_up).metrics
    assert "mjWARN_BADQ" in metrics["physics_error"], metrics["physics_error"]
    assert metrics["reached_goal"] is False
    assert 0.4 < metrics["episode_time_s"] < 0.7
    assert np.isfinite(metrics["path_length_m"])


@pytest.mark.sim
def test_goal_reached_at_once_prints_no_nan(place, capsys):
    assert main(["run", "at-goal.toml", "--quiet", "--metrics", "m.json"]) == 0
    out = capsys.readouterr().out
    assert "nan" not in out.lower() and "reached the goal" in out
    assert json.loads((place / "m.json").read_text())["reached_goal"] is True


# ----------------------------------------------------------------------------------------------
# Interrupts and faults in a real process: signals go to the whole process group, as a terminal
# sends them, ffmpeg included unless it is kept out of it.


def _cli(args: list[str], cwd: Path, **env: str) -> subprocess.Popen:
    environment = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")]),
        PYTHONUNBUFFERED="1",
        **env,
    )
    return subprocess.Popen(
        [sys.executable, "-m", "khepera_mj.cli", *args],
        cwd=cwd,
        env=environment,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, which the test signals
        preexec_fn=terminal_signals,
    )


SLOW_VIDEO_RUN = [
    "run",
    "tiny.toml",
    "--quiet",
    "--set",
    "navigator.speed=0.01",
    "--set",
    "physics.time_limit=60",
    "--metrics",
    "out/m.json",
    "--video",
    "out/v.mp4",
    "--width",
    "64",
    "--height",
    "48",
]


@pytest.mark.sim
@pytest.mark.parametrize(
    ("signum", "status", "said"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")],
    ids=["sigint-to-group", "sigterm-to-group"],
)
def test_signal_to_the_group_during_a_video_leaves_no_partial_file(place, signum, status, said):
    process = _cli(SLOW_VIDEO_RUN, place)
    deadline = time.monotonic() + 120
    while not list((place / "out").glob(".v.partial*")):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the video never started"
        time.sleep(0.05)
    time.sleep(0.5)  # frames are being encoded
    os.killpg(process.pid, signum)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == status, stderr
    assert stderr.strip() == f"khepera-mj: {said}"
    assert sorted(p.name for p in (place / "out").iterdir()) == []  # no partial, no half file


FAKE_FFMPEG = """#!/bin/sh
# Reads a little of the stream, then fails as ffmpeg does on a full disk.
head -c 20000 > /dev/null
echo "Error writing trailer of v.mp4: No space left on device" >&2
exit 1
"""


@pytest.mark.sim
def test_encoder_dying_fails_the_run_but_keeps_the_metrics(place):
    fake = place / "ffmpeg"
    fake.write_text(FAKE_FFMPEG)
    fake.chmod(0o755)
    args = ["run", "tiny.toml", "--quiet", "--metrics", "out/m.json", "--figure", "out/f.png"]
    process = _cli([*args, "--video", "out/v.mp4"], place, IMAGEIO_FFMPEG_EXE=str(fake))
    stdout, stderr = process.communicate(timeout=240)
    assert process.returncode == 1, stderr
    line = _one_error_line(stderr, "--video out/v.mp4")
    assert "No space left on device" in line
    assert json.loads((place / "out/m.json").read_text())["reached_goal"] is True
    assert (place / "out/f.png").stat().st_size > 1000
    assert sorted(p.name for p in (place / "out").iterdir()) == ["f.png", "m.json"]
    assert "wrote out/m.json" in stdout


@pytest.mark.sim
def test_closed_stdout_loses_no_file(place):
    args = ["run", "tiny.toml", "--quiet", "--metrics", "m.json", "--figure", "f.png"]
    process = _cli(args, place)
    process.stdout.close()  # `khepera-mj run ... | true`
    _, stderr = process.communicate(timeout=240)
    assert "Traceback" not in stderr, stderr
    assert process.returncode in (0, 141)
    assert json.loads((place / "m.json").read_text())["reached_goal"] is True
    assert (place / "f.png").stat().st_size > 1000
    assert not _leftovers(place)
