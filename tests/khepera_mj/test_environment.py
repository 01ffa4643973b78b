"""The tight substep loop: the same states, readings and observations as composer's own step."""

from __future__ import annotations

import numpy as np
import pytest
from dm_control import composer
from dm_control.composer.observation import observable

from khepera_mj.environment import NavigationEnvironment
from khepera_mj.evaluation import load
from khepera_mj.scenario import load_scenario
from khepera_mj.task import NavigationTask

pytestmark = pytest.mark.sim

STEPS = 40


def _run(env, steps: int = STEPS):
    """Per control step: qpos, qvel, sensordata, and the flattened observation."""
    timestep = env.reset()
    out = []
    for _ in range(steps):
        timestep = env.step(np.zeros(2))
        data = env.physics.data
        obs = np.concatenate([np.ravel(v).astype(float) for v in timestep.observation.values()])
        out.append((data.qpos.copy(), data.qvel.copy(), data.sensordata.copy(), obs))
    return out


@pytest.mark.parametrize("scenario", ["tiny", "paper-s4"])
def test_the_tight_loop_gives_composers_states_readings_and_observations(scenario, small_path):
    path = small_path.with_name("tiny.toml") if scenario == "tiny" else scenario
    fast = load(path, seed=3)
    assert isinstance(fast, NavigationEnvironment)
    assert fast.substep_plan().first_sensed == fast.task.physics_steps_per_control_step - 1
    plain = composer.Environment(
        NavigationTask(load_scenario(path)), random_state=3, strip_singleton_obs_buffer_dim=True
    )
    flags = fast.physics.model.opt.disableflags
    for got, want in zip(_run(fast), _run(plain), strict=True):
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(a, b)
    assert fast.physics.model.opt.disableflags == flags  # the sensors are back on


def test_without_observations_the_episode_is_the_same_to_the_last_digit():
    # paper-s2 seed 1 with IR noise: the noise is drawn where the observables sensed before.
    noisy = {"disturbances.ir_noise": 0.003}
    seen = load("paper-s2", seed=1, overrides=noisy)
    blind = load("paper-s2", seed=1, overrides=noisy, observations=False)
    assert blind.substep_plan().first_sensed == blind.task.physics_steps_per_control_step - 1
    for env in (seen, blind):
        env.reset()
    for _ in range(3 * STEPS):
        a, b = seen.step(np.zeros(2)), blind.step(np.zeros(2))
        assert len(a.observation) == 12 and len(b.observation) == 0
        np.testing.assert_array_equal(seen.physics.data.qpos, blind.physics.data.qpos)
        np.testing.assert_array_equal(seen.physics.data.sensordata, blind.physics.data.sensordata)
        assert a.reward == b.reward


def test_sensors_are_computed_wherever_something_reads_between_substeps(small_path):
    env = load(small_path.with_name("tiny.toml"))
    env.reset()
    n = env.task.physics_steps_per_control_step
    assert env.substep_plan().first_sensed == n - 1
    # An observable keeping the last 3 substeps makes those substeps' sensors needed...
    encoder = env.task.robot.observables.wheel_angles
    encoder.enabled, encoder.buffer_size = True, 3
    env.reset()
    assert env.substep_plan().first_sensed == n - 3
    # ...one sampled every other substep, or a hook between substeps, all of them.
    encoder.buffer_size, encoder.update_interval = 1, 2
    env.reset()
    assert env.substep_plan().first_sensed == 0
    encoder.enabled = False
    env.reset()
    assert env.substep_plan().first_sensed == n - 1
    seen = []
    env.add_extra_hook("after_substep", lambda physics, random_state: seen.append(1))
    env.reset()
    plan = env.substep_plan()
    assert plan.first_sensed == 0 and plan.after_substep
    env.step(np.zeros(2))
    assert len(seen) == n


class _Reader(composer.Entity):
    """An entity whose before_substep hook reads the robot's sensors (it does not say it
    does not)."""

    def _build(self):
        from dm_control import mjcf

        self._mjcf_root = mjcf.RootElement(model="reader")
        self.readings = []

    @property
    def mjcf_model(self):
        return self._mjcf_root

    def before_substep(self, physics, random_state):
        self.readings.append(physics.data.sensordata.copy())


def test_an_entity_hook_that_may_read_sensors_keeps_them_computed(small_path):
    task = NavigationTask(load_scenario(small_path.with_name("tiny.toml")))
    reader = _Reader()
    task.root_entity.attach(reader)
    env = NavigationEnvironment(task, strip_singleton_obs_buffer_dim=True)
    env.reset()
    assert env.substep_plan().first_sensed == 0
    env.step(np.zeros(2))
    env.step(np.zeros(2))
    # Every substep's reading is its own state's: no two substeps of a moving robot agree.
    assert not np.array_equal(reader.readings[-1], reader.readings[-2])


def _task_with_history(path) -> NavigationTask:
    """The tiny scenario's task with one more observable: the last 4 substeps' sensordata."""
    task = NavigationTask(load_scenario(path))
    history = observable.Generic(lambda physics: physics.data.sensordata.copy(), buffer_size=4)
    history.enabled = True
    task.task_observables["sensordata_history"] = history
    return task


def test_an_observable_of_several_substeps_reads_each_of_them(small_path):
    path = small_path.with_name("tiny.toml")
    env = NavigationEnvironment(_task_with_history(path), strip_singleton_obs_buffer_dim=True)
    plain = composer.Environment(_task_with_history(path), strip_singleton_obs_buffer_dim=True)
    env.reset()
    assert env.substep_plan().first_sensed == env.task.physics_steps_per_control_step - 4
    env.reset(), plain.reset()
    for _ in range(3):
        got, want = env.step(np.zeros(2)), plain.step(np.zeros(2))
    history = got.observation["sensordata_history"]
    assert history.shape[0] == 4 and not np.array_equal(history[0], history[-1])
    np.testing.assert_array_equal(history, want.observation["sensordata_history"])


@pytest.mark.parametrize("schedule", [{"buffer_size": 3}, {"update_interval": 2}])
def test_observables_sampled_mid_step_match_composers(schedule, small_path):
    """The updater is skipped on the substeps before the first one an observable samples:
    a buffer of the last 3 substeps, or a sample every other substep, reads as composer's."""
    path = small_path.with_name("tiny.toml")
    envs = [
        load(path, seed=3),
        composer.Environment(
            NavigationTask(load_scenario(path)), random_state=3, strip_singleton_obs_buffer_dim=True
        ),
    ]
    for env in envs:
        encoder = env.task.robot.observables.wheel_angles
        encoder.enabled = True
        for name, value in schedule.items():
            setattr(encoder, name, value)
    fast, plain = (_run(env, steps=12) for env in envs)
    for got, want in zip(fast, plain, strict=True):
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("strip", [True, False])
def test_one_item_observations_have_composers_keys_shapes_dtypes_and_values(strip, small_path):
    """The one-sample-per-step updater returns what composer's buffers return, with the
    singleton buffer dimension stripped or kept, and with an aggregator."""
    path = small_path.with_name("tiny.toml")
    envs = []
    for cls in (NavigationEnvironment, composer.Environment):
        task = NavigationTask(load_scenario(path))
        task.task_observables["pose"].aggregator = "max"
        envs.append(cls(task, random_state=3, strip_singleton_obs_buffer_dim=strip))
    fast, plain = envs
    assert fast.observation_spec() == plain.observation_spec()
    for got, want in zip(_steps(fast), _steps(plain), strict=True):
        assert list(got) == list(want)
        for name, value in got.items():
            assert value.dtype == want[name].dtype and value.shape == want[name].shape, name
            np.testing.assert_array_equal(value, want[name])


def _steps(env, steps: int = 6):
    timestep = env.reset()
    out = [timestep.observation]
    for _ in range(steps):
        out.append(env.step(np.full(2, 0.05)).observation)
    return out
