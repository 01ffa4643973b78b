"""The Gymnasium environment: registration, API conformance, seeding, termination, rendering."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium", reason="the gym extra (gymnasium) is not installed")

import khepera_mj  # noqa: E402
from khepera_mj import observations  # noqa: E402
from khepera_mj.gym_env import KheperaNavEnv, env_id  # noqa: E402

README = Path(__file__).resolve().parents[2] / "README.md"

SHORT = """
name = "short"
description = "A straight run to a goal 0.6 m ahead."
[arena]
size = [1.5, 1.0]
[start]
pose = [0.3, 0.5, 0.0]
[goal]
position = [0.9, 0.5]
[physics]
time_limit = {time_limit}
"""


@pytest.fixture(scope="module")
def short_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("gym") / "short.toml"
    path.write_text(SHORT.format(time_limit=1.0), encoding="utf-8")
    return path


def test_every_builtin_scenario_has_an_id():
    for name in khepera_mj.builtin_names():
        assert env_id(name) in gymnasium.registry
    assert "khepera_mj/Scenario-v0" in gymnasium.registry


def test_make_reset_step_on_a_builtin():
    env = gymnasium.make("khepera_mj/paper-s1-v0")
    obs, info = env.reset(seed=1)
    assert obs in env.observation_space
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert obs in env.observation_space
    assert isinstance(reward, float) and not terminated and not truncated
    assert info["time_s"] == pytest.approx(0.02)
    env.close()


def test_check_env_passes_on_the_unwrapped_environment(short_path):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("khepera_mj/Scenario-v0", scenario=str(short_path), autopilot=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    # Only the unbounded observations (pose estimate, goal vector, speeds) are remarked on.
    remarks = {str(w.message) for w in caught}
    assert all("infinity" in r for r in remarks), remarks
    env.close()


def test_spaces_are_in_metres_per_second_and_match_the_spec(short_path):
    env = KheperaNavEnv(short_path)
    assert isinstance(env.action_space, gymnasium.spaces.Box)
    np.testing.assert_array_equal(env.action_space.high, np.float32([0.8, 0.8]))
    np.testing.assert_array_equal(env.action_space.low, np.float32([-0.8, -0.8]))
    assert tuple(env.observation_space.spaces) == observations.NAMES
    assert tuple(env.observation_spec()) == observations.NAMES
    mode = env.observation_space["navigator_mode"]
    assert mode.start == -1 and mode.n == 1 + len(khepera_mj.Mode)


def test_flattened_layout_is_the_readme_one(short_path):
    env = KheperaNavEnv(short_path)
    flat = gymnasium.wrappers.FlattenObservation(env)
    rows = _readme_table("flattened")
    offset = 0
    for name, space in env.observation_space.spaces.items():
        size = gymnasium.spaces.flatdim(space)
        assert [rows[name][0], rows[name][1].split()[0]] == [str(offset), str(size)], name
        offset += size
    assert flat.observation_space.shape == (offset,)
    obs, _ = flat.reset(seed=0)
    assert obs.shape == (offset,) and np.all(np.isfinite(obs))


def test_readme_table_matches_the_observation_spec(short_path):
    env = khepera_mj.load(short_path)
    rows = _readme_table("observations")
    spec = env.observation_spec()
    described = observations.describe(env.task)
    assert list(rows) == list(spec)
    for name, (shape, units, frame, *_) in rows.items():
        assert shape == f"({', '.join(str(n) for n in spec[name].shape)})", name
        assert units == described[name].units, name
        assert frame == described[name].frame, name
    # The mode values the table lists are the navigator's.
    mode_values = dict(re.findall(r"(-?\d) `(\w+)`", rows["navigator_mode"][-1]))
    expected = {"-1": "off"} | {str(int(m)): m.name.lower() for m in khepera_mj.Mode}
    assert mode_values == expected


def test_same_seed_same_episode_and_different_seed_different_one(short_path):
    env = KheperaNavEnv(
        short_path, autopilot=True, overrides={"disturbances.ir_noise": 0.01}
    )  # noise draws from the episode's stream

    def run(seed):
        obs, _ = env.reset(seed=seed)
        trace = [obs["ir_ranges_m"].copy()]
        for _ in range(10):
            obs, *_ = env.step(np.zeros(2))
            trace.append(obs["ir_ranges_m"].copy())
        return np.array(trace)

    first, again, other = run(3), run(3), run(4)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


def test_goal_terminates_and_time_limit_truncates(tmp_path):
    long_path = tmp_path / "long.toml"
    long_path.write_text(SHORT.format(time_limit=20.0), encoding="utf-8")
    env = KheperaNavEnv(long_path, autopilot=True)
    env.reset(seed=0)
    for _ in range(2000):
        _, _, terminated, truncated, info = env.step(np.zeros(2))
        if terminated or truncated:
            break
    assert terminated and not truncated and info["reached_goal"]

    short = tmp_path / "short.toml"
    short.write_text(SHORT.format(time_limit=0.5), encoding="utf-8")
    env = KheperaNavEnv(short, autopilot=True)
    env.reset(seed=0)
    steps = 0
    while steps < 100:
        _, _, terminated, truncated, info = env.step(np.zeros(2))
        steps += 1
        if terminated or truncated:
            break
    assert truncated and not terminated and steps == 25
    assert not info["reached_goal"]


def test_contact_terminates(tmp_path):
    path = tmp_path / "wall.toml"
    path.write_text(
        SHORT.format(time_limit=10.0).replace(
            "[start]", "[[known]]\nbox = [0.5, 0.3, 0.6, 0.7]\n[start]"
        ),
        encoding="utf-8",
    )
    env = KheperaNavEnv(path)  # the policy drives; contact ends the episode by default
    env.reset(seed=0)
    for _ in range(200):
        _, reward, terminated, truncated, info = env.step(np.array([0.3, 0.3], np.float32))
        if terminated or truncated:
            break
    assert terminated and not truncated and info["contacts"] == 1 and reward < -0.5


def test_rgb_array_render_draws_the_route(short_path):
    env = gymnasium.make(
        "khepera_mj/Scenario-v0",
        scenario=str(short_path),
        render_mode="rgb_array",
        render_width=320,
        render_height=240,
    )
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    red = (frame[..., 0] > 180) & (frame[..., 1] < 80) & (frame[..., 2] < 80)
    assert red.sum() > 20  # the planned route, drawn as in the videos
    env.step(env.action_space.sample())
    assert env.render().shape == (240, 320, 3)
    env.close()


def _readme_table(marker: str) -> dict[str, list[str]]:
    """The README table between ``<!-- {marker}:begin -->`` and ``<!-- {marker}:end -->``:
    its rows keyed by the first column's name (in backticks), the other cells stripped."""
    text = README.read_text(encoding="utf-8")
    block = text.split(f"<!-- {marker}:begin -->")[1].split(f"<!-- {marker}:end -->")[0]
    rows = {}
    for line in block.strip().splitlines()[2:]:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        rows[cells[0].strip("`")] = cells[1:]
    return rows


NOT_INSTALLED = "khepera-mj is not installed here (no khepera_mj_gymnasium.pth in site-packages)"


@pytest.fixture
def installed() -> None:
    """Skips where the package runs from a source tree without its start-up file installed."""
    import site
    import sysconfig

    folders = {sysconfig.get_paths()["purelib"], *site.getsitepackages()}
    if not any((Path(folder) / "khepera_mj_gymnasium.pth").is_file() for folder in folders):
        pytest.skip(NOT_INSTALLED)


def _python(code: str) -> str:
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    return done.stdout.strip()


def test_importing_gymnasium_alone_registers_the_ids_and_imports_nothing_heavy(installed):
    out = _python(
        "import sys, gymnasium\n"
        "print('khepera_mj/paper-s1-v0' in gymnasium.registry,"
        " 'khepera_mj/Scenario-v0' in gymnasium.registry,"
        " any(m in sys.modules for m in ('mujoco', 'dm_control', 'scipy', 'khepera_mj.gym_env')))"
    )
    assert out == "True True False"


def test_make_works_without_importing_the_package(installed):
    out = _python(
        "import gymnasium\n"
        "env = gymnasium.make('khepera_mj/paper-s1-v0')\n"
        "obs, _ = env.reset(seed=1)\n"
        "print(type(env.unwrapped).__name__, obs['pose'].shape)"
    )
    assert out == "KheperaNavEnv (3,)"


def test_importing_the_package_stays_light():
    out = _python(
        "import sys, khepera_mj\n"
        "print(any(m in sys.modules for m in ('mujoco', 'dm_control', 'scipy', 'numpy')),"
        " sorted(set(khepera_mj.__all__) - set(dir(khepera_mj))))"
    )
    assert out == "False []"
