"""A composer environment whose control step runs its physics substeps in one tight loop.

:class:`NavigationEnvironment` is a :class:`dm_control.composer.Environment` with the same
step semantics (hooks, observation updates, termination, the ``legacy_step`` state that keeps
position- and velocity-dependent fields up to date after every substep) and three savings on the
substeps of a control step, all exact:

* MuJoCo is called directly (``mj_step2`` then ``mj_step1``, what ``Physics.step`` does with
  ``legacy_step``), and the physics-error check (``Physics.check_invalid_state``) wraps the
  whole control step instead of each substep; substep hooks are called only when some entity,
  the task or an extra hook has a non-trivial one.
* Sensors are computed only on the substeps whose state something reads. The model's sensors
  (13 rangefinders among them) cost about a third of an ``mj_step`` here and are read once per
  control period, after its last substep; MuJoCo's ``mjDSBL_SENSOR`` flag is set for the
  substeps before the first one read, so the readings are the same numbers as with the
  sensors computed every substep. A substep's state is "read" when an enabled observable
  samples it (its update schedule), when an ``after_substep`` hook follows it, or when a
  ``before_substep`` hook follows it that may read sensors: an entity declares that its
  substep hooks never do with a class attribute ``substep_hooks_read_sensors = False`` (the
  moving obstacles do).
* The observation updater is called only from the first substep an enabled observable samples
  (before it, its call would only count the substep; the count is added at once).
* When every enabled observable has composer's default schedule (update interval 1, no
  delay) and a buffer of one item, the updater (:class:`LatestValueUpdater`) samples each
  one once, after the last substep, straight into the array ``get_observation`` returns:
  the numbers, shapes and dtypes of composer's buffers, without their per-step schedule,
  deques and copies (about a tenth of a control step's cost here). Any other observable
  setting takes composer's own updater path for the whole episode.

An RK4 model or ``legacy_step=False`` takes composer's own step. A physics error is raised at
the end of the control step in which MuJoCo reported it (composer raises it after the substep).
"""

from __future__ import annotations

import os

# MuJoCo picks its OpenGL backend when first imported: off-screen EGL unless the user chose one.
os.environ.setdefault("MUJOCO_GL", "egl")

import dataclasses
from collections.abc import Callable

import dm_env
import mujoco
import numpy as np
from absl import logging
from dm_control import composer
from dm_control.composer.observation import updater as observation_updater
from dm_control.rl import control

_SENSOR_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)


class LatestValueUpdater(observation_updater.Updater):
    """composer's ``observation.Updater``, with a fast path for one-item default schedules.

    After each :meth:`reset` it checks the enabled observables: when the observables form one
    dict and every enabled one samples every substep without delay (update interval 1,
    delay 0: composer's defaults, no variations) into a buffer of one item, with more than
    one substep per control step, composer's schedule samples each observable once, after the
    control step's last substep, and ``get_observation`` returns that sample (in an array of
    shape ``(1, *shape)`` and the buffer's dtype, or the sample's own array with
    ``strip_singleton_obs_buffer_dim``). This updater does exactly that and nothing else;
    otherwise every call is composer's.
    """

    def reset(self, physics, random_state):
        super().reset(physics, random_state)
        n = self._physics_steps_per_control_step
        enabled = [] if self._is_nested else list(self._enabled_structure.items())
        self._fast = (
            not self._is_nested
            and n > 1
            and all(
                e.update_interval == observation_updater.DEFAULT_UPDATE_INTERVAL
                and e.delay == observation_updater.DEFAULT_DELAY
                and e.buffer_size == 1
                for _, e in enabled
            )
        )
        self._fast_items = [
            (name, e, e.observable.aggregator, e.buffer.shape, e.buffer.dtype)
            for name, e in enabled
        ]
        self._strip = self._strip_singleton_buffer_dim
        self._due = None  # the step counter's value at which the observables sample
        # The samples of the last control step (None until one: the buffers hold reset's).
        self._latest = None

    def prepare_for_next_control_step(self):
        if not self._fast:
            return super().prepare_for_next_control_step()
        self._due = self._step_counter + self._physics_steps_per_control_step
        return None

    def update(self):
        if not self._fast:
            return super().update()
        self._step_counter += 1
        if self._step_counter != self._due:
            return None
        self._due = None
        # What each buffer would keep: a copy of the sample, read out by get_observation.
        self._latest = [np.array(e.observation_callable()) for _, e, *_ in self._fast_items]
        return None

    def get_observation(self):
        if not self._fast or self._latest is None:
            return super().get_observation()
        out = type(self._enabled_structure)()
        for (name, _, aggregator, shape, dtype), value in zip(
            self._fast_items, self._latest, strict=True
        ):
            if self._strip:
                read = value.copy()
            else:
                read = np.empty(shape, dtype=dtype)
                read[0] = value
            out[name] = read if aggregator is None else aggregator(read)
        return out


def _is_trivial(hook: Callable) -> bool:
    """Whether a hook is an empty method (composer skips those too)."""
    code = getattr(hook, "__code__", None)
    if code is None:
        return False
    return code.co_code in (_empty.__code__.co_code, _empty_with_docstring.__code__.co_code)


def _empty(*_args):
    pass


def _empty_with_docstring(*_args):
    """A docstring."""


@dataclasses.dataclass(frozen=True)
class SubstepPlan:
    """What one control step's substeps must do, worked out once per compiled model.

    Attributes:
        physics: The physics the plan is for (a new one after each recompile).
        before_substep: Whether any ``before_substep`` hook is non-trivial.
        after_substep: Whether any ``after_substep`` hook is non-trivial.
        first_sensed: Index of the first substep (0-based) from which sensors are computed;
            0 computes them on every substep.
        first_observed: Index of the first substep whose end state an enabled observable
            samples; the observation updater has nothing to do after the ones before it.
    """

    physics: object
    before_substep: bool
    after_substep: bool
    first_sensed: int
    first_observed: int


class NavigationEnvironment(composer.Environment):
    """``composer.Environment`` with the substep loop described in the module docstring.

    Takes :class:`dm_control.composer.Environment`'s arguments.
    """

    def __init__(self, task, *args, **kwargs) -> None:
        self._extra_substep_hooks: dict[str, list[Callable]] = {
            "before_substep": [],
            "after_substep": [],
        }
        self._plan: SubstepPlan | None = None
        super().__init__(task, *args, **kwargs)

    def _make_observation_updater(self):
        pad = self._delayed_observation_padding == composer.ObservationPadding.INITIAL_VALUE
        return LatestValueUpdater(
            self._task.observables,
            self._task.physics_steps_per_control_step,
            self._strip_singleton_obs_buffer_dim,
            pad,
        )

    def add_extra_hook(self, hook_name, hook_callable):
        super().add_extra_hook(hook_name, hook_callable)
        if hook_name in self._extra_substep_hooks:
            self._extra_substep_hooks[hook_name].append(hook_callable)
        self._plan = None

    def reset(self):
        self._plan = None  # observables' schedules may have changed since the last episode
        return super().reset()

    def substep_plan(self) -> SubstepPlan:
        """The substep plan for the current physics (recomputed after a recompile)."""
        plan = self._plan
        if plan is not None and plan.physics is self._physics:
            return plan
        entities = list(self._task.root_entity.iter_entities())
        before = [e.before_substep for e in entities if not _is_trivial(e.before_substep)]
        after = [e.after_substep for e in entities if not _is_trivial(e.after_substep)]
        task_before = not _is_trivial(self._task.before_substep)
        task_after = not _is_trivial(self._task.after_substep)
        extra_before = self._extra_substep_hooks["before_substep"]
        extra_after = self._extra_substep_hooks["after_substep"]
        n = self._n_sub_steps
        # The first substep whose end state is read: by an observable's schedule ...
        first = n - 1
        for obs in self._task.observables.values():
            if obs.enabled:
                first = min(first, _first_read(obs, n))
        observed = first
        # ... or by hooks that run between substeps.
        if task_after or after or extra_after:
            first = 0
        readers = [h for h in before if getattr(h.__self__, "substep_hooks_read_sensors", True)]
        if task_before or extra_before or readers:
            first = 0
        plan = SubstepPlan(
            physics=self._physics,
            before_substep=bool(before or task_before or extra_before),
            after_substep=bool(after or task_after or extra_after),
            first_sensed=first,
            first_observed=observed,
        )
        self._plan = plan
        return plan

    def step(self, action):
        """Updates the environment using the action and returns a ``TimeStep``."""
        physics = self._physics
        if (
            self._reset_next_step
            or not physics.legacy_step
            or physics.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
        ):
            return super().step(action)
        plan = self.substep_plan()
        proxy, random_state, hooks = self._physics_proxy, self._random_state, self._hooks
        updater = self._observation_updater
        hooks.before_step(proxy, action, random_state)
        updater.prepare_for_next_control_step()
        model, data = physics.model.ptr, physics.data.ptr
        opt = model.opt
        flags = opt.disableflags
        n = self._n_sub_steps
        # The updater's per-substep call only counts the substep until an observable is due
        # (see _first_read): the count of the substeps before that is added at once.
        observed = min(plan.first_observed, n - 1)
        updater._step_counter += observed
        try:
            with physics.check_invalid_state():
                if plan.first_sensed > 0 and not flags & _SENSOR_OFF:
                    opt.disableflags = flags | _SENSOR_OFF
                try:
                    for i in range(n):
                        if plan.before_substep:
                            hooks.before_substep(proxy, action, random_state)
                        if i == plan.first_sensed:
                            opt.disableflags = flags
                        mujoco.mj_step2(model, data)
                        mujoco.mj_step1(model, data)
                        if plan.after_substep:
                            hooks.after_substep(proxy, random_state)
                        if observed <= i < n - 1:
                            updater.update()
                finally:
                    opt.disableflags = flags
            physics_is_divergent = False
        except control.PhysicsError as error:
            if self._raise_exception_on_physics_error:
                raise
            logging.warning(error)
            physics_is_divergent = True
        hooks.after_step(proxy, random_state)
        updater.update()
        if physics_is_divergent:
            reward, discount, terminating = 0.0, 0.0, True
        else:
            reward = self._task.get_reward(proxy)
            discount = self._task.get_discount(proxy)
            terminating = (
                self._task.should_terminate_episode(proxy) or physics.time() >= self._time_limit
            )
        obs = updater.get_observation()
        if not terminating:
            return dm_env.TimeStep(dm_env.StepType.MID, reward, discount, obs)
        self._reset_next_step = True
        return dm_env.TimeStep(dm_env.StepType.LAST, reward, discount, obs)


def _first_read(obs, n: int) -> int:
    """The first substep (0-based) of a control step whose end state ``obs`` samples.

    An observable with the default update interval and delay and a buffer of ``b < n`` items
    samples the last ``b`` substeps (composer's updater schedules it so); any other schedule
    is taken to sample every substep.
    """
    # composer's updater reads a falsy setting as its default.
    interval = obs.update_interval or observation_updater.DEFAULT_UPDATE_INTERVAL
    delay = obs.delay or observation_updater.DEFAULT_DELAY
    size = obs.buffer_size or observation_updater.DEFAULT_BUFFER_SIZE
    if (
        interval == observation_updater.DEFAULT_UPDATE_INTERVAL
        and delay == observation_updater.DEFAULT_DELAY
        and size < n
    ):
        return n - size
    return 0
