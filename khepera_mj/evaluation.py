"""Run scenarios headless: the public ``load`` and ``evaluate`` entry points and the metrics.

``load`` returns a dm_env environment (a
:class:`~khepera_mj.environment.NavigationEnvironment`, a :class:`dm_control.composer.Environment`
whose substeps run in one loop), usable with ``dm_control.viewer.launch``; ``evaluate`` runs one
episode without a viewer and returns the metrics and the time series.
"""

from __future__ import annotations

import os

# MuJoCo picks its OpenGL backend when first imported: off-screen EGL unless the user chose one.
os.environ.setdefault("MUJOCO_GL", "egl")

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from dm_control import composer
from dm_control.rl.control import PhysicsError

from khepera_mj.environment import NavigationEnvironment
from khepera_mj.errors import UserInputError
from khepera_mj.navigation import Mode, mode_family
from khepera_mj.records import StepRecord, StepRecords
from khepera_mj.scenario import Scenario, apply_overrides, load_scenario
from khepera_mj.task import NavigationTask
from planners import validation
from planners.world import distance_to_polyline

MIN_ROLLING_SPEED_MPS = 0.02


def _resolve(scenario: Scenario | str | Path, overrides: Mapping[str, Any] | None) -> Scenario:
    if overrides is not None and (
        not isinstance(overrides, Mapping) or not all(isinstance(k, str) for k in overrides)
    ):
        raise validation.expected(
            "overrides",
            "a mapping of 'section.key' names to values, like {'navigator.speed': 0.2}",
            overrides,
            UserInputError,
        )
    if not isinstance(scenario, Scenario | str | Path):
        raise validation.expected(
            "scenario", "a Scenario, a built-in name or a .toml path", scenario, UserInputError
        )
    resolved = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if overrides:
        resolved = apply_overrides(resolved, overrides)
    return resolved


def _seed(seed: Any, allow_none: bool) -> int | None:
    if seed is None and allow_none:
        return None
    return validation.seed("seed", seed, error=UserInputError)


def load(
    scenario: Scenario | str | Path,
    tracker: str | Any | None = None,
    avoider: str | Any | None = None,
    seed: int | None = 0,
    autopilot: bool = True,
    overrides: Mapping[str, Any] | None = None,
    observations: bool = True,
    **task_kwargs: Any,
) -> NavigationEnvironment:
    """A dm_env environment for a scenario.

    Args:
        scenario: A :class:`Scenario`, a built-in name (``paper-s1``) or a TOML path.
        tracker: ``smc`` | ``fuzzy`` | ``kanayama``, a ``package.module:Name`` spec, a class or
            an instance following the tracker protocol (see :mod:`khepera_mj.plugins`);
            default: the scenario's ``navigator.tracker``.
        avoider: ``fuzzy`` | ``wall-following``, a spec, a class or an instance following the
            avoider protocol; default: the scenario's ``navigator.avoider``.
        seed: Seed of the environment's random state (episode randomisation), in
            [0, 2**32 - 1] (numpy's range), or None for a fresh one.
        autopilot: If true, ``env.step(np.zeros(2))`` runs the navigator and the action is a
            residual on its wheel speeds (m/s); if false the action is the raw wheel speeds.
        overrides: ``{"navigator.speed": 0.2}``-style changes to the scenario.
        observations: If false, no observable is computed and every time step's observation
            is empty: for a headless run that reads the task's records instead (as
            :func:`evaluate` does), which saves the dozen observables' reads per control step.
            The navigator senses for itself, so the episode is the same to the last digit.
        **task_kwargs: Passed on to :class:`NavigationTask`.

    Returns:
        The environment; its time limit is the scenario's ``physics.time_limit``.
    """
    seed = _seed(seed, allow_none=True)
    resolved = _resolve(scenario, overrides)
    task = NavigationTask(
        resolved, tracker=tracker, avoider=avoider, autopilot=autopilot, **task_kwargs
    )
    if not observations:
        for observable in task.observables.values():
            observable.enabled = False
    return NavigationEnvironment(
        task,
        time_limit=resolved.physics.time_limit_s,
        random_state=seed,
        strip_singleton_obs_buffer_dim=True,
        raise_exception_on_physics_error=True,
    )


@dataclasses.dataclass
class EpisodeResult:
    """What :func:`evaluate` returns.

    Attributes:
        metrics: The metrics dictionary (see :func:`compute_metrics`).
        series: Per-control-period time series as arrays (``time_s``, ``pose``, ...).
        task: The task, with its plan and trajectory.
    """

    metrics: dict[str, Any]
    series: dict[str, np.ndarray]
    task: NavigationTask


def evaluate(
    scenario: Scenario | str | Path,
    tracker: str | Any | None = None,
    avoider: str | Any | None = None,
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    on_step: Callable[[composer.Environment, float], None] | None = None,
    **task_kwargs: Any,
) -> EpisodeResult:
    """Runs one episode headless with the navigator and returns metrics and time series.

    Args:
        scenario: A :class:`Scenario`, a built-in name or a TOML path.
        tracker: Tracker name, spec, class or instance, as for :func:`load`.
        avoider: Avoider name, spec, class or instance, as for :func:`load`.
        seed: Seed of the environment's random state.
        overrides: Scenario overrides, as for :func:`load`.
        on_step: Called after every control step with the environment and the episode time;
            used for progress bars and video frames.
        **task_kwargs: Passed on to :class:`NavigationTask`.

    Returns:
        The result. A physics failure (MuJoCo unstable) does not raise: the episode ends there,
        ``metrics["physics_error"]`` holds MuJoCo's message and ``reached_goal`` is false; a
        robot pushed out of the arena ends it too, with ``metrics["left_arena"]`` true.

    Raises:
        UserInputError: A seed outside [0, 2**32 - 1], overrides that are not a mapping, or a
            bad scenario (:class:`ScenarioError`).
    """
    seed = _seed(seed, allow_none=False)
    env = load(
        scenario,
        tracker=tracker,
        avoider=avoider,
        seed=seed,
        overrides=overrides,
        observations=False,  # the metrics come from the task's records
        **task_kwargs,
    )
    task: NavigationTask = env.task
    start = time.perf_counter()
    timestep = env.reset()
    zero = np.zeros(2)
    steps = 0
    physics_error = None
    try:
        while not timestep.last():
            timestep = env.step(zero)
            steps += 1
            if on_step is not None:
                on_step(env, float(env.physics.data.time))
    except PhysicsError as err:
        # MuJoCo went unstable (a mover far too fast, say): the episode ends here and the
        # metrics say so, over the steps recorded before.
        physics_error = " ".join(str(err).split()) or type(err).__name__
    wall = time.perf_counter() - start
    series = records_to_series(task.records)
    reached = physics_error is None and task.goal_reached(env.physics)
    metrics = compute_metrics(
        task,
        series,
        reached,
        seed,
        wall,
        steps * task.physics_steps_per_control_step,
        physics_error=physics_error,
    )
    return EpisodeResult(metrics=metrics, series=series, task=task)


def records_to_series(records: StepRecords | list[StepRecord]) -> dict[str, np.ndarray]:
    """Stacks the task's per-step records into arrays keyed by field name."""
    if not records:
        return {f.name: np.zeros(0) for f in dataclasses.fields(StepRecord)}
    if isinstance(records, StepRecords):
        return records.series()
    return {
        f.name: np.asarray([getattr(r, f.name) for r in records])
        for f in dataclasses.fields(StepRecord)
    }


def compute_metrics(
    task: NavigationTask,
    series: dict[str, np.ndarray],
    reached: bool,
    seed: int,
    wall_time_s: float,
    sim_steps: int,
    physics_error: str | None = None,
) -> dict[str, Any]:
    """The episode metrics (SI units).

    ``tracking_*`` are distances to the reference *point* while tracking; ``cross_track_rmse_m``
    is the distance to the reference *path*; ``wheel_speed_variation`` is the mean absolute rate
    of change of both measured wheel speeds (m/s^2), the paper's "stability of the two wheel
    velocities", and ``reference_wheel_speed_variation`` the same for the wheel speeds the
    reference's (v_r, w_r) ask for: what a tracker that followed it exactly would show.
    ``physics_error`` is MuJoCo's message when the physics went unstable and ended the episode
    (else None); ``left_arena`` is true when the robot's centre left the arena (the episode
    ends there too). ``collisions`` counts contact events, ``at_fault_contacts`` those the
    robot drove into (towards the contact faster than 0.02 m/s at the onset) and
    ``passive_contacts`` the others (see :mod:`khepera_mj.contacts`).
    """
    scenario = task.scenario
    t = series["time_s"]
    pose = series["pose"]
    # The paper's three modes: tracking (also aligning and crossing a sweep), avoiding (also
    # yielding: the reference waits either way) and arrived.
    mode = mode_family(series["mode"]) if len(t) else series["mode"]
    dt = task.control_timestep
    tracking = mode == Mode.TRACKING
    point_error = (
        np.hypot(pose[:, 0] - series["reference"][:, 0], pose[:, 1] - series["reference"][:, 1])
        if len(t)
        else np.zeros(0)
    )
    path = task.trajectory.polyline(step_m=0.005)
    cross = distance_to_polyline(pose[:, :2], path) if len(t) else np.zeros(0)
    steps = np.linalg.norm(np.diff(pose[:, :2], axis=0), axis=1) if len(t) > 1 else np.zeros(0)
    wheel = series["wheel_speed_mps"]
    variation = float(np.abs(np.diff(wheel, axis=0)).mean() / dt) if len(t) > 1 else 0.0
    # The same for the wheel speeds the reference itself implies, (v_r -+ w_r L / 2).
    half_track = 0.5 * task.robot.wheel_base_m
    ref = series["reference"]
    ref_wheel = (
        np.column_stack((ref[:, 3] - half_track * ref[:, 4], ref[:, 3] + half_track * ref[:, 4]))
        if len(t)
        else np.zeros((0, 2))
    )
    ref_variation = float(np.abs(np.diff(ref_wheel, axis=0)).mean() / dt) if len(t) > 1 else 0.0
    # Slip ratios are only meaningful while the wheel rolls: below 2 cm/s rim speed the ratio
    # divides by almost nothing.
    slip = series["slip"]
    rolling = np.abs(series["wheel_speed_mps"]) > MIN_ROLLING_SPEED_MPS if len(t) else slip
    finite_slip = slip[np.isfinite(slip) & rolling] if len(t) else np.zeros(0)
    switches = int(np.count_nonzero(np.diff(mode) != 0)) if len(t) > 1 else 0
    goal_error = (
        float(np.hypot(*(pose[-1, :2] - np.asarray(scenario.goal_xy_m)))) if len(t) else math.nan
    )
    drift = (
        float(np.hypot(*(series["pose_estimate"][-1, :2] - pose[-1, :2]))) if len(t) else math.nan
    )

    def rms(values: np.ndarray) -> float:
        return float(np.sqrt(np.mean(values**2))) if len(values) else math.nan

    return {
        "scenario": scenario.name,
        "tracker": task.tracker_name,
        "avoider": task.avoider_name,
        "seed": seed,
        "localization": scenario.navigator.localization,
        "friction": scenario.physics.friction,
        "reached_goal": reached,
        "travel_time_s": round(float(t[-1]), 6) if reached and len(t) else None,
        "episode_time_s": round(float(t[-1]), 6) if len(t) else 0.0,
        "final_goal_distance_m": goal_error,
        "collisions": int(task.contact_events),
        "at_fault_contacts": int(task.contact_kinds[0]),
        "passive_contacts": int(task.contact_kinds[1]),
        "min_clearance_m": float(series["clearance_m"].min()) if len(t) else math.nan,
        "path_length_m": float(steps.sum()),
        "reference_length_m": float(task.trajectory.length_m),
        "planned_to_optimal_ratio": float(task.plan.ratio),
        "tracking_rmse_m": rms(point_error[tracking]),
        "tracking_max_error_m": float(point_error[tracking].max()) if tracking.any() else math.nan,
        "cross_track_rmse_m": rms(cross),
        "avoidance_time_s": float(np.count_nonzero(mode == Mode.AVOIDING) * dt),
        "mode_switches": switches,
        "replans": len(task.replanned_routes),
        "wheel_speed_variation": variation,
        "reference_wheel_speed_variation": ref_variation,
        "mean_slip_ratio": float(np.abs(finite_slip).mean()) if len(finite_slip) else 0.0,
        "max_slip_ratio": float(np.abs(finite_slip).max()) if len(finite_slip) else 0.0,
        "odometry_drift_m": drift,
        "physics_error": physics_error,
        "left_arena": task.left_arena_at_s is not None,
        "sim_steps": int(sim_steps),
        "wall_time_s": float(wall_time_s),
    }
