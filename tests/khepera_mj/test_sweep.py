"""Robustness studies: study validation, backends that agree, resume after a kill, error rows,
and the report's summary numbers.

The sim tests run a tiny scenario (1.5 m square, one known wall, one unexpected can on the route,
a 1.8 m route at 0.3 m/s, 20 s time limit): 1 to 2.5 s of wall time per episode here.
"""

from __future__ import annotations

import json
import os
import platform
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from khepera_mj.cli import main
from khepera_mj.report import format_summary, plot_study, spread, summarise, swept_axes
from khepera_mj.sweep import (
    StudyError,
    compare_rows,
    load_study,
    read_results,
    run_episode,
    run_study,
)
from tests.khepera_mj._processes import terminal_signals

REPO_ROOT = Path(__file__).resolve().parents[2]

TINY_SCENARIO = (Path(__file__).resolve().parent / "data" / "tiny.toml").read_text("utf-8")

# 2 frictions x 2 trackers x 3 seeds = 12 episodes; the seeds move the can and add IR noise.
TINY_STUDY = """
name = "tiny-study"
scenario = "tiny.toml"
seeds = 3
time_limit = 20
[axes]
physics.friction = [1.0, 0.1]
tracker = ["smc", "fuzzy"]
[fixed]
disturbances.obstacle_jitter = 0.1
disturbances.ir_noise = 0.002
"""


def _write_study(folder: Path, text: str = TINY_STUDY, name: str = "study.toml") -> Path:
    (folder / "tiny.toml").write_text(TINY_SCENARIO, encoding="utf-8")
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("study")
    _write_study(folder)
    return folder


@pytest.fixture(scope="module")
def reference(study_dir) -> list[dict]:
    """The tiny study run once on the process pool with two workers."""
    out = study_dir / "reference.jsonl"
    summary = run_study(load_study(study_dir / "study.toml"), out, workers=2, progress=False)
    assert summary.complete and summary.ran == 12 and summary.errors == 0
    return read_results(out)


# ----------------------------------------------------------------------------------------------
# Study validation (no physics).

BAD_STUDIES = [
    ("axis = {}\n", "study.toml: axis: unknown key"),
    ("[axes]\nphysics.gravity = [1]\n", "study.toml: axes.physics.gravity: unknown key"),
    ("[axes]\nphysics.friction = [1.0, -1.0]\n", "study.toml: axes.physics.friction[1]: expected"),
    ('[axes]\ntracker = ["pid"]\n', "study.toml: axes.tracker[0]: expected one of 'smc'"),
    ("[axes]\nphysics.friction = []\n", "study.toml: axes.physics.friction: expected a non-empty"),
    ("[axes]\nphysics.friction = 0.5\n", "study.toml: axes.physics.friction: expected a non-empty"),
    (
        "[axes]\nphysics.friction = [0.5, 0.5]\n",
        "study.toml: axes.physics.friction[1]: expected distinct values",
    ),
    (
        "[axes]\ndisturbances.payload = [0.5]\n[fixed]\ndisturbances.payload = 0.1\n",
        "study.toml: axes.disturbances.payload: also set in [fixed]",
    ),
    ("[fixed]\ndisturbances.payload = 5.0\n", "study.toml: fixed.disturbances.payload: expected"),
    ("[fixed]\nnavigator.speed = [0.1]\n", "study.toml: fixed.navigator.speed: expected a single"),
]


@pytest.mark.parametrize(("extra", "message"), BAD_STUDIES)
def test_bad_study_is_one_line_naming_file_and_key(tmp_path, extra, message):
    text = 'name = "bad"\nscenario = "tiny.toml"\nseeds = 2\n' + extra
    path = _write_study(tmp_path, text)
    with pytest.raises(StudyError) as caught:
        load_study(path)
    text = str(caught.value)
    assert "\n" not in text
    assert text.startswith(str(path))
    assert message.split("study.toml", 1)[1] in text


@pytest.mark.parametrize(
    ("head", "message"),
    [
        ('scenario = "tiny.toml"\nseeds = 2\n', ": name: missing"),
        ('name = "x y"\nscenario = "tiny.toml"\nseeds = 2\n', ": name: expected a non-empty"),
        ('name = "x"\nscenario = "nowhere.toml"\nseeds = 2\n', ": scenario: "),
        ('name = "x"\nscenario = "tiny.toml"\nseeds = 0\n', ": seeds: expected a count in [1, "),
        ('name = "x"\nscenario = "tiny.toml"\nseeds = [1, 1]\n', ": seeds: expected distinct"),
        ('name = "x"\nscenario = "tiny.toml"\nseeds = [1, -2]\n', ": seeds[1]: expected"),
        ('name = "x"\nscenario = "tiny.toml"\nseeds = 2\ntime_limit = -5\n', ": time_limit: "),
        ('name = "x"\nscenario = "tiny.toml"\nseeds = 2\n[axes\n', ": invalid TOML"),
    ],
)
def test_bad_study_top_level(tmp_path, head, message):
    path = _write_study(tmp_path, head)
    with pytest.raises(StudyError) as caught:
        load_study(path)
    assert "\n" not in str(caught.value)
    assert str(caught.value).startswith(str(path))
    assert message in str(caught.value)


def test_bad_study_through_the_cli_exits_2_with_one_line(tmp_path, capsys):
    path = _write_study(tmp_path, 'name = "x"\nscenario = "tiny.toml"\nseeds = 0\n')
    assert main(["sweep", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert f"{path}: seeds:" in err


def test_study_product_order_keys_and_shorthands(study_dir):
    study = load_study(study_dir / "study.toml")
    assert study.size == 12
    episodes = study.episodes()
    assert [e.index for e in episodes] == list(range(12))
    assert episodes[0].key == "physics.friction=1.0,navigator.tracker=smc,seed=0"
    assert episodes[-1].key == "physics.friction=0.1,navigator.tracker=fuzzy,seed=2"
    assert len({e.key for e in episodes}) == len({e.config_sha for e in episodes}) == 12
    assert episodes[0].params == {
        "disturbances.obstacle_jitter": 0.1,
        "disturbances.ir_noise": 0.002,
        "physics.time_limit": 20.0,
        "physics.friction": 1.0,
        "navigator.tracker": "smc",
    }
    assert episodes[-1].scenario_data["physics"] == {"friction": 0.1, "time_limit": 20.0}


def test_builtin_slip_study_is_the_issue_product():
    study = load_study("slip-s1")
    assert study.size == 200
    assert dict(study.axes) == {
        "physics.friction": (1.0, 0.5, 0.2, 0.1, 0.05),
        "navigator.localization": ("ground-truth", "odometry"),
        "navigator.tracker": ("smc", "fuzzy"),
    }
    assert study.seeds == tuple(range(10))
    assert dict(study.fixed)["disturbances.obstacle_jitter"] > 0


def test_builtin_clutter_study_compares_replanning_for_every_pair():
    study = load_study("clutter-s3")
    assert study.size == 72
    assert dict(study.axes) == {
        "navigator.tracker": ("smc", "fuzzy", "kanayama"),
        "navigator.avoider": ("fuzzy", "wall-following"),
        "navigator.replan": (True, False),
    }
    assert dict(study.fixed)["disturbances.obstacle_jitter"] > 0


# ----------------------------------------------------------------------------------------------
# Running studies.


@pytest.mark.sim
def test_process_pool_and_local_ray_agree_row_for_row(study_dir, reference):
    ray = pytest.importorskip("ray")
    study = load_study(study_dir / "study.toml")
    assert sorted(r["key"] for r in reference) == sorted(e.key for e in study.episodes())
    # The study is not degenerate: seeds and friction change the metrics.
    by_key = {r["key"]: r for r in reference}
    assert (
        by_key["physics.friction=1.0,navigator.tracker=smc,seed=0"]["tracking_rmse_m"]
        != by_key["physics.friction=1.0,navigator.tracker=smc,seed=1"]["tracking_rmse_m"]
    )
    assert (
        by_key["physics.friction=0.1,navigator.tracker=fuzzy,seed=0"]["mean_slip_ratio"]
        > by_key["physics.friction=1.0,navigator.tracker=fuzzy,seed=0"]["mean_slip_ratio"]
    )
    for row in reference:
        assert row["error"] is None
        for field in ("physics.friction", "navigator.tracker", "seed", "reached_goal"):
            assert field in row
        for field in ("tracking_rmse_m", "mean_slip_ratio", "max_slip_ratio", "wall_time_s"):
            assert isinstance(row[field], float)

    out = study_dir / "ray.jsonl"
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        summary = run_study(study, out, backend="ray", progress=False)
    finally:
        ray.shutdown()
    assert summary.ran == 12 and summary.errors == 0
    assert compare_rows(reference, read_results(out)) == []


def _sweep_process(study: Path, out: Path, workers: int) -> subprocess.Popen:
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")])
    )
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "khepera_mj.cli",
            "sweep",
            str(study),
            "--out",
            str(out),
            "--workers",
            str(workers),
            "--quiet",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=terminal_signals,
    )


def _complete_lines(path: Path) -> bytes:
    data = path.read_bytes() if path.exists() else b""
    return data[: data.rfind(b"\n") + 1]


def _wait_for_rows(path: Path, count: int, process: subprocess.Popen, timeout_s: float = 90):
    deadline = time.monotonic() + timeout_s
    while _complete_lines(path).count(b"\n") < count:
        assert process.poll() is None, process.stderr.read().decode()
        assert time.monotonic() < deadline, "no rows appeared"
        time.sleep(0.05)


@pytest.mark.sim
def test_interrupted_study_resumes_and_keeps_finished_rows(study_dir, reference, tmp_path):
    study = study_dir / "study.toml"
    out = tmp_path / "results.jsonl"

    # Ctrl-C (SIGINT to the process group, as a terminal sends it): a clean stop, exit 130.
    first = _sweep_process(study, out, workers=2)
    _wait_for_rows(out, 2, first)
    os.killpg(first.pid, signal.SIGINT)
    assert first.wait(timeout=30) == 130
    after_int = out.read_bytes()
    assert after_int.endswith(b"\n")
    assert 2 <= after_int.count(b"\n") < 12

    # SIGKILL of the whole group: no chance to clean up.
    second = _sweep_process(study, out, workers=2)
    _wait_for_rows(out, after_int.count(b"\n") + 2, second)
    os.killpg(second.pid, signal.SIGKILL)
    second.wait(timeout=30)
    finished = _complete_lines(out)
    assert finished.startswith(after_int)
    done = finished.count(b"\n")
    assert done < 12, "the study finished before the kill: nothing was tested"
    # A row cut in the middle of its write, as a kill can leave it.
    with open(out, "ab") as handle:
        handle.write(b'{"study": "tiny-study", "index": 7, "key": "physics.fri')

    summary = run_study(load_study(study), out, workers=1, progress=False)
    assert summary.skipped == done and summary.ran == 12 - done and summary.complete
    final = out.read_bytes()
    assert final.startswith(finished)
    rows = read_results(out)
    assert sorted(r["key"] for r in rows) == sorted(r["key"] for r in reference)
    # Killed, resumed, one worker or two: the same rows as the uninterrupted run.
    assert compare_rows(reference, rows) == []
    assert len({r["code_sha"] for r in rows}) == 1
    # Each row says when (UTC, to the second) and on which host it finished.
    assert all(re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", r["finished_utc"]) for r in rows)
    assert {r["host"] for r in rows} == {platform.node() or "unknown host"}

    again = run_study(load_study(study), out, workers=2, progress=False)
    assert again.ran == 0 and again.skipped == 12
    assert out.read_bytes() == final


@pytest.mark.sim
def test_changed_configuration_is_refused(study_dir, reference, tmp_path):
    out = tmp_path / "results.jsonl"
    out.write_text(json.dumps(reference[0]) + "\n", encoding="utf-8")
    changed = _write_study(tmp_path, TINY_STUDY.replace("ir_noise = 0.002", "ir_noise = 0.004"))
    with pytest.raises(StudyError, match="different configuration"):
        run_study(load_study(changed), out, progress=False)


def _die_on_seed_one(episode):
    """An episode function whose worker process dies (SIGKILL) on seed 1."""
    if episode.seed == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    return run_episode(episode)


FAILING_STUDY = """
name = "failing"
scenario = "tiny.toml"
seeds = [0, 1]
time_limit = 20
[axes]
# With 0.45 m of clearance the start is inside the inflated wall: the planner raises in the
# worker (the scenario format cannot see it, so validation passes).
planner.clearance = [0.05, 0.45]
"""


@pytest.mark.sim
def test_failed_episodes_are_error_rows(tmp_path, monkeypatch):
    study = load_study(_write_study(tmp_path, FAILING_STUDY))
    out = tmp_path / "failing.jsonl"
    summary = run_study(study, out, workers=2, progress=False)
    assert summary.complete and summary.errors == 2
    rows = {r["key"]: r for r in read_results(out)}
    for seed in (0, 1):
        bad = rows[f"planner.clearance=0.45,seed={seed}"]
        assert bad["error"].startswith("InvalidEndpointError: start")
        assert bad["error_where"].startswith("planners/")
        assert "reached_goal" not in bad and bad["planner.clearance"] == 0.45
        good = rows[f"planner.clearance=0.05,seed={seed}"]
        assert good["error"] is None and good["reached_goal"] is True
    table = summarise(list(rows.values()))
    assert [(e["value"], e["episodes"], e["errors"], e["success_rate"]) for e in table] == [
        (0.05, 2, 0, 1.0),
        (0.45, 2, 2, 0.0),
    ]

    # A worker that dies costs its own episode only. The spawned workers import this module
    # by name: put the repository root on their path.
    monkeypatch.syspath_prepend(str(REPO_ROOT))
    out = tmp_path / "dying.jsonl"
    summary = run_study(study, out, workers=2, progress=False, episode_fn=_die_on_seed_one)
    assert summary.complete
    rows = {r["key"]: r for r in read_results(out)}
    assert rows["planner.clearance=0.05,seed=1"]["error"].startswith("WorkerDied: ")
    assert rows["planner.clearance=0.05,seed=0"]["reached_goal"] is True


# ----------------------------------------------------------------------------------------------
# Report.


def _row(tracker, friction, reached, rmse, travel, collisions, error=None):
    row = {
        "study": "hand",
        "key": f"{tracker}-{friction}-{rmse}",
        "physics.friction": friction,
        "physics.time_limit": 90.0,
        "navigator.tracker": tracker,
        "tracker": tracker,
        "avoider": "fuzzy",
        "error": error,
    }
    if error is None:
        row.update(
            reached_goal=reached,
            tracking_rmse_m=rmse,
            travel_time_s=travel,
            collisions=collisions,
            mean_slip_ratio=0.1,
        )
    return row


HAND_ROWS = [
    _row("smc", 1.0, True, 0.01, 50.0, 0),
    _row("smc", 1.0, True, 0.02, 52.0, 0),
    _row("smc", 1.0, True, 0.03, 54.0, 1),
    _row("smc", 1.0, False, 0.05, None, 3),
    _row("smc", 0.1, False, 0.20, None, 2),
    _row("smc", 0.1, False, None, None, None, error="PhysicsError: diverged"),
    _row("fuzzy", 1.0, True, 0.04, 60.0, 0),
    _row("fuzzy", 0.1, True, 0.08, 70.0, 0),
]


def test_spread_is_numpy_linear_quartiles():
    assert spread([0.01, 0.02, 0.03, 0.05, None]) == pytest.approx(
        {"n": 4, "median": 0.025, "q25": 0.0175, "q75": 0.035, "iqr": 0.0175}
    )
    assert spread([None]) == {"n": 0, "median": None, "q25": None, "q75": None, "iqr": None}


def test_summary_numbers_on_hand_made_rows():
    assert swept_axes(HAND_ROWS) == ["physics.friction"]
    table = summarise(HAND_ROWS)
    keyed = {(e["value"], e["controller"]): e for e in table}
    assert [(e["value"], e["controller"]) for e in table] == [
        (0.1, "fuzzy+fuzzy"),
        (0.1, "smc+fuzzy"),
        (1.0, "fuzzy+fuzzy"),
        (1.0, "smc+fuzzy"),
    ]
    smc = keyed[(1.0, "smc+fuzzy")]
    assert (smc["episodes"], smc["errors"], smc["reached"]) == (4, 0, 3)
    assert smc["success_rate"] == 0.75
    assert smc["collisions_mean"] == 1.0
    assert smc["collision_rate"] == 0.5
    assert smc["tracking_rmse_m_median"] == pytest.approx(0.025)
    assert smc["tracking_rmse_m_iqr"] == pytest.approx(0.0175)
    # Travel time over the episodes that reached the goal: 50, 52, 54.
    assert smc["travel_time_s_n"] == 3
    assert smc["travel_time_s_median"] == pytest.approx(52.0)
    assert smc["travel_time_s_iqr"] == pytest.approx(2.0)
    slippery = keyed[(0.1, "smc+fuzzy")]
    assert (slippery["episodes"], slippery["errors"], slippery["success_rate"]) == (2, 1, 0.0)
    assert slippery["collisions_mean"] == 2.0 and slippery["travel_time_s_median"] is None
    fuzzy = keyed[(0.1, "fuzzy+fuzzy")]
    assert fuzzy["success_rate"] == 1.0 and fuzzy["tracking_rmse_m_iqr"] == 0.0

    text = format_summary(table)
    assert "by physics.friction" in text
    cells = [line.split() for line in text.splitlines()]
    # controller, value, episodes, errors, success %, collisions, collided %, at fault,
    # passive (rows without the kinds count 0), RMSE, travel.
    assert [
        "smc+fuzzy",
        "1.0",
        "4",
        "0",
        "75",
        "1.00",
        "50",
        "0",
        "0",
        "25.0",
        "[17.5]",
        "52.0",
        "[2.0]",
    ] in cells
    assert [
        "smc+fuzzy",
        "0.1",
        "2",
        "1",
        "0",
        "2.00",
        "100",
        "0",
        "0",
        "200.0",
        "[0.0]",
        "-",
        "[-]",
    ] in cells


def test_report_cli_and_figures(tmp_path, capsys):
    results = tmp_path / "hand.jsonl"
    results.write_text("".join(json.dumps(r) + "\n" for r in HAND_ROWS), encoding="utf-8")
    figures = tmp_path / "figures"
    assert main(["report", str(results), "--figure-dir", str(figures)]) == 0
    out = capsys.readouterr().out
    assert "by physics.friction" in out and "smc+fuzzy" in out
    assert (figures / "hand_physics.friction.png").stat().st_size > 10_000
    assert plot_study(HAND_ROWS, figures) == [figures / "hand_physics.friction.png"]
