"""Moving obstacles as props: the shuttle's path (exact answers) and a prop that moves itself."""

from __future__ import annotations

import numpy as np
import pytest
from dm_control import composer, mjcf

from khepera_mj.arena import MazeArena
from khepera_mj.props import ShuttleObstacle, ShuttlePath, position_on_shuttle
from khepera_mj.scenario import load_scenario
from planners.world import Box, Circle


@pytest.mark.parametrize(
    ("time_s", "expected"),
    [
        (0.0, (0.0, 0.0)),
        (1.0, (0.5, 0.0)),
        (2.0, (1.0, 0.0)),  # the corner
        (3.0, (1.0, 0.5)),
        (4.0, (1.0, 1.0)),  # the far end: it turns back
        (5.0, (1.0, 0.5)),
        (7.0, (0.5, 0.0)),
        (8.0, (0.0, 0.0)),  # back at the start after a round trip of 2 x 2 m
        (9.0, (0.5, 0.0)),
    ],
)
def test_shuttle_goes_back_and_forth_along_the_polyline(time_s, expected):
    shuttle = ShuttlePath([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], speed_mps=0.5)
    assert shuttle.length_m == 2.0
    np.testing.assert_allclose(shuttle.position_at(time_s), expected, atol=1e-12)
    assert position_on_shuttle(shuttle.path_m, 0.5, time_s) == shuttle.position_at(time_s)


def test_a_shuttle_without_length_or_speed_stands_still():
    assert ShuttlePath([[0.3, 0.4]], 0.5).position_at(7.0) == (0.3, 0.4)
    assert ShuttlePath([[0.3, 0.4], [0.3, 0.4]], 0.5).position_at(7.0) == (0.3, 0.4)
    assert ShuttlePath([[0.3, 0.4], [1.0, 0.4]], 0.0).position_at(7.0) == (0.3, 0.4)


@pytest.mark.parametrize(
    ("path", "speed", "match"),
    [
        ([0.0, 1.0], 0.5, "path_m"),
        ([[0.0, 1.0, 2.0]], 0.5, "path_m"),
        ([[0.0, float("nan")], [1.0, 1.0]], 0.5, "path_m"),
        ([[0.0, 0.0], [1.0, 1.0]], -0.1, "speed_mps"),
        ([[0.0, 0.0], [1.0, 1.0]], float("inf"), "speed_mps"),
    ],
)
def test_bad_shuttles_are_refused(path, speed, match):
    with pytest.raises(ValueError, match=match):
        ShuttlePath(path, speed)


class _Arena(composer.Arena):
    pass


class _IdleTask(composer.Task):
    """A task that does nothing: whatever moves, moves by its own hooks."""

    def __init__(self, prop: ShuttleObstacle) -> None:
        self._arena = _Arena()
        prop.attach_to(self._arena)
        self.set_timesteps(control_timestep=0.02, physics_timestep=0.002)

    @property
    def root_entity(self):
        return self._arena

    def get_reward(self, physics):
        return 0.0


@pytest.mark.sim
@pytest.mark.parametrize("shape", [Box(1.0, 1.0, 1.2, 1.4), Circle(0.5, 0.5, 0.1)])
def test_a_shuttle_obstacle_moves_itself_every_physics_step(shape):
    path = [[1.0, 1.0], [2.0, 1.0]]
    prop = ShuttleObstacle(shape, path, speed_mps=0.3, height_m=0.12, name="mover")
    env = composer.Environment(_IdleTask(prop), strip_singleton_obs_buffer_dim=True)
    env.reset()
    physics = env.physics
    np.testing.assert_allclose(prop.get_position_xy(physics), [1.0, 1.0])
    geom = physics.bind(prop.geom)
    for _ in range(5):
        env.step(np.zeros(0))
        # Set before the last physics step of the control step, at that step's start time.
        last_substep_start = physics.data.time - physics.timestep()
        expected = prop.shuttle.position_at(last_substep_start)
        np.testing.assert_allclose(prop.get_position_xy(physics), expected, atol=1e-12)
        np.testing.assert_allclose(geom.xpos[:2], expected, atol=1e-12)
        assert geom.xpos[2] == pytest.approx(0.06)
    assert prop.get_position_xy(physics)[0] == pytest.approx(1.0 + 0.3 * 0.098, abs=1e-9)


def test_an_obstacle_attached_without_attach_to_is_not_a_mocap_body():
    prop = ShuttleObstacle(Circle(0.0, 0.0, 0.1), [[0.0, 0.0], [1.0, 0.0]], 0.3, 0.12)
    arena = _Arena()
    arena.attach(prop)
    physics = mjcf.Physics.from_mjcf_model(arena.mjcf_model)
    with pytest.raises(RuntimeError, match="attach_to"):
        prop.get_position_xy(physics)


@pytest.mark.parametrize(
    ("kwargs", "match"), [({"height_m": 0.0}, "height_m"), ({"shape": "box"}, "shape")]
)
def test_bad_obstacles_are_refused(kwargs, match):
    args = {
        "shape": Circle(0.0, 0.0, 0.1),
        "path_m": [[0.0, 0.0]],
        "speed_mps": 0.3,
        "height_m": 0.12,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        ShuttleObstacle(**args)


def test_the_arena_builds_one_prop_per_moving_obstacle():
    scenario = load_scenario("paper-s4")
    arena = MazeArena(scenario)
    moving = [u for u in scenario.unexpected if u.moving is not None]
    assert len(arena.moving_obstacles) == len(moving) >= 1
    for prop, item in zip(arena.moving_obstacles, moving, strict=True):
        np.testing.assert_array_equal(prop.shuttle.path_m, item.moving.path_m)
        assert prop.shuttle.speed_mps == item.moving.speed_mps
        assert prop.geom in arena.unexpected_geoms


def test_a_shuttle_with_a_pause_waits_at_either_end():
    from khepera_mj.props import ShuttlePath

    path = ShuttlePath([(0.0, 0.0), (1.0, 0.0)], 0.5, pause_s=2.0)  # 2 s per leg
    assert path.position_at(0.0) == (0.0, 0.0)
    assert path.position_at(1.99) == (0.0, 0.0)  # waiting at the start
    assert path.position_at(3.0) == pytest.approx((0.5, 0.0))
    assert path.position_at(4.5) == pytest.approx((1.0, 0.0))  # waiting at the far end
    assert path.position_at(7.0) == pytest.approx((0.5, 0.0))  # on its way back
    assert path.position_at(8.5) == pytest.approx((0.0, 0.0))  # waiting again
    with pytest.raises(ValueError, match="pause_s"):
        ShuttlePath([(0.0, 0.0), (1.0, 0.0)], 0.5, pause_s=-1.0)


def test_a_scenario_with_several_movers_and_a_pause_round_trips(tmp_path):
    from khepera_mj.scenario import ScenarioError
    from khepera_mj.worlds.writer import scenario_toml as scenario_to_toml

    text = """
name = "two-movers"
[arena]
size = [2.0, 1.0]
[[unexpected]]
circle = [0.8, 0.2, 0.05]
moving = { path = [[0.8, 0.2], [0.8, 0.8]], speed = 0.2, pause_s = 1.5 }
[[unexpected]]
circle = [1.4, 0.8, 0.05]
moving = { path = [[1.4, 0.8], [1.4, 0.2]], speed = 0.1 }
[start]
pose = [0.2, 0.5, 0.0]
[goal]
position = [1.8, 0.5]
"""
    (tmp_path / "s.toml").write_text(text, encoding="utf-8")
    scenario = load_scenario(tmp_path / "s.toml")
    assert [u.moving.pause_s for u in scenario.unexpected] == [1.5, 0.0]
    (tmp_path / "t.toml").write_text(scenario_to_toml(scenario), encoding="utf-8")
    assert load_scenario(tmp_path / "t.toml").unexpected == scenario.unexpected
    (tmp_path / "bad.toml").write_text(text.replace("pause_s = 1.5", "pause_s = -1"), "utf-8")
    with pytest.raises(ScenarioError, match=r"unexpected\[0\]\.moving\.pause_s"):
        load_scenario(tmp_path / "bad.toml")
