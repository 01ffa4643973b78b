"""The navigation task end to end: the paper's scenarios in MuJoCo, metrics, determinism."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from khepera_mj.evaluation import evaluate, load
from khepera_mj.geometry import KHEPERA_IV
from khepera_mj.navigation import Mode, NavigatorParams, YieldParams, mode_family
from khepera_mj.scenario import builtin_names
from tests.khepera_mj._episodes import BUILTIN_EPISODES, JITTER, Episode, run_episode, shared

pytestmark = pytest.mark.sim


def test_every_scenario_steps_without_mujoco_warnings():
    for name in builtin_names():
        env = load(name)
        env.reset()
        for _ in range(100):
            env.step(np.zeros(2))
        warnings = env.physics.data.warning
        assert int(np.sum(warnings.number)) == 0, name


def test_same_seed_same_metrics(small_path):
    first = evaluate(small_path, seed=3, overrides={"disturbances.ir_noise": 0.003})
    second = evaluate(small_path, seed=3, overrides={"disturbances.ir_noise": 0.003})
    a = {k: v for k, v in first.metrics.items() if k != "wall_time_s"}
    b = {k: v for k, v in second.metrics.items() if k != "wall_time_s"}
    assert a == b
    np.testing.assert_array_equal(first.series["pose"], second.series["pose"])


def test_user_scenario_reaches_goal_around_the_unexpected_obstacle(small_path):
    result = evaluate(small_path)
    m = result.metrics
    assert m["reached_goal"], m
    assert m["collisions"] == 0
    assert m["avoidance_time_s"] > 0  # the can is on the route: the avoider had to act
    modes = result.series["mode"]
    assert Mode(int(modes[-1])).family in (Mode.TRACKING, Mode.ARRIVED)
    assert m["travel_time_s"] == pytest.approx(result.series["time_s"][-1])


def _entries_while_tracking(result, tolerance_m: float) -> int:
    """Steps at which the robot, tracking, moved from outside a known obstacle's inflated
    region (robot radius + clearance, less ``tolerance_m`` for the tracking error) to inside.

    An avoidance may end next to a known wall (the safety shield keeps the body off it); the
    tracker then starts inside the inflated region, which is not an entry. Nor is a step spent
    turning in place (``ALIGNING``: no forward command), where the centre moves only as the
    body coasts to rest from the avoider's last command.
    """
    scenario = result.task.scenario
    inflation = KHEPERA_IV.body_radius_m + scenario.planner.clearance_m - tolerance_m
    clearance = scenario.known_map.clearance(result.series["pose"][:, :2])
    modes = result.series["mode"]
    tracking = (mode_family(modes) == Mode.TRACKING) & (modes != int(Mode.ALIGNING))
    inside = clearance < inflation
    entered = inside[1:] & ~inside[:-1] & tracking[1:] & tracking[:-1]
    return int(np.count_nonzero(entered))


# Where the package does not yet meet "every pair reaches the goal without contact" (measured
# on this machine; see the issue notes), each entry naming the only criteria allowed to fail
# there: (tracker, avoider, scenario) -> {"goal", "contact", "inflated"}. Any other failure,
# anywhere, fails the test. Empty since the Kanayama tracker's approach-angle bound (the last
# entry was kanayama + fuzzy on paper-s1: pinned at the crate, goal at 116 s of 120).
KNOWN_GAPS: dict[tuple[str, str, str], set[str]] = {}


@pytest.mark.parametrize("episode", [shared(e) for e in BUILTIN_EPISODES])
def test_builtin_scenarios_reach_the_goal_without_contact(episode):
    # The same run as the golden-metrics guard's (one run per session serves both).
    name, tracker, avoider = episode.scenario, episode.tracker, episode.avoider
    result = run_episode(episode)
    m = result.metrics
    failed = {}
    if not m["reached_goal"]:
        failed["goal"] = f"{m['final_goal_distance_m']:.2f} m from the goal"
    if m["collisions"] or m["min_clearance_m"] < 0:
        failed["contact"] = f"{m['collisions']} contact events"
    # While tracking, the robot never enters the known obstacles' inflated regions (robot
    # radius + clearance), up to the tracker's error of a few millimetres.
    entries = _entries_while_tracking(result, tolerance_m=0.01)
    if entries:
        failed["inflated"] = f"{entries} entries into an inflated region while tracking"
    allowed = KNOWN_GAPS.get((tracker, avoider, name), set())
    unexpected = {k: v for k, v in failed.items() if k not in allowed}
    assert not unexpected, (name, tracker, avoider, unexpected)
    if failed:
        pytest.xfail(f"known gap: {'; '.join(failed.values())}")


_MOVED = Episode("paper-s3", "fuzzy", "fuzzy", seed=3, overrides=JITTER)


@pytest.mark.parametrize("moved", [shared(_MOVED)])
def test_a_robot_stuck_at_a_moved_obstacle_replans_and_reaches_the_goal(moved):
    # Seed 3 moves paper-s3's unexpected obstacles along the route: without replanning the
    # fuzzy pair does not reach the goal in the episode's time; with it (the golden run, shared
    # with test_golden_metrics) it plans round them and does, without contact.
    stuck = evaluate(
        moved.scenario,
        tracker=moved.tracker,
        avoider=moved.avoider,
        seed=moved.seed,
        overrides={**dict(moved.overrides), "navigator.replan": False},
    )
    assert not stuck.metrics["reached_goal"] and stuck.metrics["replans"] == 0
    m = run_episode(moved).metrics
    assert m["reached_goal"] and m["collisions"] == 0 and m["replans"] >= 1, m


def test_a_body_overlap_is_never_left_uncounted():
    # With the cylinder shell, seed 2 of this moved-obstacle run brought the body 3.3 mm into
    # the crate's corner with no contact listed by mujoco 4.0.1 (docs/design-notes.md); the
    # capsule shell keeps it out. Whatever the shell, an overlap of an obstacle's footprint
    # must count as a contact (the counter's fallback is unit-tested in test_contacts.py).
    m = evaluate(
        "paper-s3", tracker="kanayama", seed=2, overrides={"disturbances.obstacle_jitter": 0.15}
    ).metrics
    assert m["min_clearance_m"] >= 0.0 or m["collisions"] >= 1, m
    assert m["collisions"] == m["at_fault_contacts"] + m["passive_contacts"]


def test_sliding_mode_tracks_better_than_fuzzy_on_the_tracking_scenario():
    smc = evaluate("paper-tracking", tracker="smc").metrics
    fuzzy = evaluate("paper-tracking", tracker="fuzzy").metrics
    assert smc["reached_goal"] and fuzzy["reached_goal"]
    assert smc["tracking_rmse_m"] < fuzzy["tracking_rmse_m"]
    assert smc["cross_track_rmse_m"] < fuzzy["cross_track_rmse_m"]
    assert smc["travel_time_s"] <= fuzzy["travel_time_s"]


def test_moving_obstacle_is_avoided_and_the_robot_returns_to_the_reference():
    result = evaluate("paper-s4")
    m = result.metrics
    assert m["reached_goal"]
    modes = mode_family(result.series["mode"])  # avoiding or yielding
    avoided = np.flatnonzero(modes == Mode.AVOIDING)
    assert len(avoided) > 0
    after = slice(avoided[-1] + 1, None)
    assert np.all(modes[after] != Mode.AVOIDING)
    # Back on the reference: the last stretch is tracked to within 2 cm.
    error = np.hypot(*result.series["error"][after][-250:, :2].T)
    assert error.max() < 0.02


def test_raw_wheel_speed_actions_with_the_reference_observed(small_path):
    env = load(small_path, autopilot=False)
    timestep = env.reset()
    for key in ("pose", "reference_posture", "tracking_error", "navigator_mode"):
        assert any(k.endswith(key) for k in timestep.observation), key
    spec = env.action_spec()
    assert spec.shape == (2,)
    for _ in range(100):
        timestep = env.step(np.array([0.1, 0.1]))
    pose = env.task.robot.get_pose(env.physics)
    start = env.task.scenario.start_pose
    travelled = np.hypot(pose[0] - start[0], pose[1] - start[1])
    assert travelled == pytest.approx(0.1 * 2.0, rel=0.05)  # 2 s straight at 0.1 m/s
    reference = next(v for k, v in timestep.observation.items() if k.endswith("reference_posture"))
    assert reference[5] > 0  # the reference kept moving although the navigator is off


def test_cli_run_writes_metrics_figure_and_video(tmp_path, small_path):
    metrics = tmp_path / "m.json"
    figure = tmp_path / "f.png"
    video = tmp_path / "v.mp4"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "khepera_mj.cli",
            "run",
            str(small_path),
            "--quiet",
            "--metrics",
            str(metrics),
            "--figure",
            str(figure),
            "--video",
            str(video),
            "--width",
            "320",
            "--height",
            "240",
            "--video-speed",
            "4",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(metrics.read_text())
    for key in (
        "scenario",
        "tracker",
        "avoider",
        "seed",
        "reached_goal",
        "travel_time_s",
        "collisions",
        "min_clearance_m",
        "path_length_m",
        "reference_length_m",
        "tracking_rmse_m",
        "tracking_max_error_m",
        "cross_track_rmse_m",
        "avoidance_time_s",
        "mode_switches",
        "replans",
        "wheel_speed_variation",
        "max_slip_ratio",
        "sim_steps",
        "wall_time_s",
    ):
        assert key in data, key
    assert f"replans {data['replans']}" in proc.stdout
    assert figure.stat().st_size > 10_000
    import imageio_ffmpeg

    frames = imageio_ffmpeg.read_frames(str(video))
    meta = next(frames)
    assert tuple(meta["size"]) == (320, 240)
    assert sum(1 for _ in frames) > 10
    assert not list(tmp_path.glob(".*partial*"))


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["run", "no-such-scenario"], "not a built-in scenario"),
        (["run", "paper-s1", "--set", "navigator.speed=fast"], "navigator.speed"),
        (["run", "paper-s1", "--metrics", "out.txt"], "--metrics out.txt"),
        (["plan", "paper-s1", "--set", "planner.clearance=2.0"], "clearance"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, args, fragment):
    proc = subprocess.run(
        [sys.executable, "-m", "khepera_mj.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert fragment in lines[0]
    assert "Traceback" not in proc.stderr
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("name", "avoider"), [("paper-tracking", "fuzzy"), ("paper-s3", "wall-following")]
)
def test_reward_is_progress_along_the_reference_without_jumps(name, avoider):
    # Without contacts the reward never goes negative, not even when the wall-follower's rejoin
    # replaces the reference by a connector; on the tracking scenario it sums to the path.
    env = load(name, avoider=avoider)
    timestep = env.reset()
    rewards = []
    while not timestep.last():
        timestep = env.step(np.zeros(2))
        rewards.append(timestep.reward)
    task = env.task
    assert task.contact_events == 0
    assert min(rewards) > -1e-9
    if name == "paper-tracking":
        assert sum(rewards) == pytest.approx(task.trajectory.length_m, abs=0.06)
    else:
        assert task.event_counts["rejoined"] > 0


def test_yielding_to_the_moving_obstacle_avoids_contact_on_scenario_4():
    """By default the robot waits where its path meets the shuttle's sweep and crosses once the
    shuttle has gone by; without the yield, reactive avoidance alone is caught by it (on the
    unsmoothed route: on the smoothed one, timed differently, it happens to slip through)."""
    result = evaluate("paper-s4", tracker="smc", avoider="fuzzy")
    m = result.metrics
    assert m["reached_goal"] and m["collisions"] == 0
    reactive = evaluate(
        "paper-s4",
        tracker="smc",
        avoider="fuzzy",
        overrides={"planner.smooth": False},
        navigator_params=NavigatorParams(yield_=YieldParams(enabled=False)),
    ).metrics
    assert reactive["collisions"] > 0


def test_cli_output_into_a_closed_pipe_ends_quietly():
    # `khepera-mj list | head -1`: the reader has gone before the listing is written.
    proc = subprocess.Popen(
        [sys.executable, "-m", "khepera_mj.cli", "list"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    proc.stdout.close()
    _, stderr = proc.communicate(timeout=120)
    assert "Traceback" not in stderr and "Broken pipe" not in stderr, stderr
    assert proc.returncode in (0, 141)
