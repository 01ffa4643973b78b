"""The navigation task as a Gymnasium environment (the optional ``gym`` extra).

    import gymnasium  # the ids are registered as Gymnasium is imported

    env = gymnasium.make("khepera_mj/paper-s1-v0")
    env = gymnasium.make("khepera_mj/Scenario-v0", scenario="my.toml", autopilot=True)

A thin adapter over the dm_env environment of :func:`khepera_mj.load` (the task, its
observations, reward and termination are the same; see the README's tables). The action is the
two wheel speeds (left, right) in m/s, or a residual on the navigator's with ``autopilot=True``;
the observation a ``Dict`` of the task's observations (floats as float32, hit flags as
``MultiBinary``, the navigator's mode as ``Discrete`` starting at -1).
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from khepera_mj import observations
from khepera_mj.gym_registration import SCENARIO_ID, env_id, register_envs
from khepera_mj.scenario import Scenario

__all__ = ["SCENARIO_ID", "KheperaNavEnv", "env_id", "register_envs"]


class KheperaNavEnv(gymnasium.Env):
    """One scenario of the Khepera IV navigation task, with Gymnasium's API.

    Args:
        scenario: A built-in name (``paper-s1``), a TOML path or a :class:`Scenario`.
        tracker: ``smc`` | ``fuzzy`` | ``kanayama`` (used with the autopilot); default: the
            scenario's.
        avoider: ``fuzzy`` | ``wall-following``; default: the scenario's.
        autopilot: ``False`` (default): the action is the wheel speeds (m/s) and the policy
            drives; ``True``: the navigator drives and the action is a residual on its wheel
            speeds (m/s), so zeros reproduce ``khepera-mj run``.
        terminate_on_contact: End the episode (``terminated``) at the first contact event.
        overrides: ``{"navigator.speed": 0.2}``-style changes to the scenario.
        render_mode: ``None`` or ``"rgb_array"`` (the top view with the route, trace, mode and
            time, drawn as in ``khepera-mj run --video``).
        render_width: Width (px, even) of the rendered frames.
        render_height: Height (px, even) of the rendered frames.
        **task_kwargs: Passed on to :class:`~khepera_mj.task.NavigationTask`
            (``contact_penalty``, ``control_timestep_s``, ...).

    Raises:
        khepera_mj.ScenarioError: On a bad scenario or override.
        ValueError: On a bad tracker, avoider or render_mode.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        scenario: Scenario | str | Path = "paper-s1",
        tracker: str | None = None,
        avoider: str | None = None,
        autopilot: bool = False,
        terminate_on_contact: bool = True,
        overrides: dict[str, Any] | None = None,
        render_mode: str | None = None,
        render_width: int = 640,
        render_height: int = 480,
        **task_kwargs: Any,
    ) -> None:
        from khepera_mj.evaluation import load

        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        self._env = load(
            scenario,
            tracker=tracker,
            avoider=avoider,
            seed=None,
            autopilot=autopilot,
            overrides=overrides,
            terminate_on_contact=terminate_on_contact,
            **task_kwargs,
        )
        self.task = self._env.task
        self.render_mode = render_mode
        self._render_size = (int(render_width), int(render_height))
        self._video = None
        self._seeded = False
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.task.control_timestep)}
        self._info = observations.describe(self.task)
        spec = self._env.action_spec()
        self.action_space = spaces.Box(
            low=np.float32(spec.minimum),
            high=np.float32(spec.maximum),
            shape=(2,),
            dtype=np.float32,
        )
        # An OrderedDict keeps the task's order (Gymnasium sorts a plain dict's keys), so the
        # flattened form (gymnasium.wrappers.FlattenObservation) is the README's layout.
        self.observation_space = spaces.Dict(
            OrderedDict((name, _space(info)) for name, info in self._info.items())
        )

    # ------------------------------------------------------------------------------------------

    @property
    def dm_env(self):
        """The underlying dm_env environment (:class:`dm_control.composer.Environment`)."""
        return self._env

    def observation_spec(self) -> dict:
        """The dm_env observation spec (what the README's table documents), keyed by name."""
        return self._env.observation_spec()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Starts an episode; the same ``seed`` gives the same episode.

        Args:
            seed: Seeds the episode's randomisation (obstacle jitter, sensor noise): the same
                as ``khepera_mj.load(..., seed=seed)``. ``None`` goes on from the last seed's
                stream (the first time: from fresh entropy).
            options: Not used.

        Returns:
            (observation, info) as Gymnasium expects.
        """
        super().reset(seed=seed)
        random_state = self._env.random_state
        if seed is not None:
            random_state.seed(seed)
        elif not self._seeded:
            random_state.seed(int(self.np_random.integers(2**31)))
        self._seeded = True
        timestep = self._env.reset()
        self._close_video()
        return self._observation(timestep.observation), self._step_info()

    def step(self, action):
        """Advances one control period (``task.control_timestep``, 20 ms by default).

        Returns:
            (observation, reward, terminated, truncated, info). ``terminated``: goal reached,
            navigator arrived, or a contact with ``terminate_on_contact``; ``truncated``: the
            scenario's time limit ran out first.
        """
        timestep = self._env.step(np.asarray(action, dtype=np.float64))
        physics = self._env.physics
        terminated = bool(timestep.last() and self.task.should_terminate_episode(physics))
        truncated = bool(timestep.last() and not terminated)
        if self._video is not None:
            self._video.add_trace_point()
        return (
            self._observation(timestep.observation),
            float(timestep.reward),
            terminated,
            truncated,
            self._step_info(),
        )

    def render(self):
        """The current top view, (height, width, 3) uint8, with ``render_mode="rgb_array"``."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; returning None")
            return None
        if self._video is None:
            from khepera_mj.video import EpisodeVideo

            width, height = self._render_size
            self._video = EpisodeVideo(self._env, None, width=width, height=height)
            self._video.add_trace_point()
        return self._video.frame(float(self._env.physics.data.time))

    def close(self) -> None:
        self._close_video()
        super().close()

    # ------------------------------------------------------------------------------------------

    def _close_video(self) -> None:
        if self._video is not None:
            self._video.close()
            self._video = None

    def _observation(self, raw: dict) -> dict:
        out = {}
        for name, info in self._info.items():
            value = np.asarray(raw[name])
            if name == "navigator_mode":
                out[name] = np.int64(value.reshape(-1)[0])
            elif info.dtype is np.bool_:
                out[name] = value.astype(np.int8)
            else:
                out[name] = value.astype(np.float32)
        return out

    def _step_info(self) -> dict:
        physics, task = self._env.physics, self.task
        pose = task.robot.get_pose(physics)
        return {
            "time_s": float(physics.data.time),
            "contacts": int(getattr(task, "contact_events", 0)),
            "reached_goal": task.goal_reached(physics),
            "goal_distance_m": float(np.hypot(*(pose[:2] - np.asarray(task.scenario.goal_xy_m)))),
        }


def _space(info: observations.ObservationInfo) -> spaces.Space:
    if info.name == "navigator_mode":
        low, high = int(info.low[0]), int(info.high[0])
        return spaces.Discrete(high - low + 1, start=low)
    if info.dtype is np.bool_:
        return spaces.MultiBinary(info.shape[0])
    return spaces.Box(
        low=info.low.astype(np.float32), high=info.high.astype(np.float32), dtype=np.float32
    )
