"""khepera-mj: a Khepera IV in MuJoCo navigating a partially-known maze.

Reproduces, then extends, Sahloul, Ben Halima Abid and Rekik (2021), "An hybridization of
global-local methods for autonomous mobile robot navigation in partially-known environments":
an off-line B-spline roadmap with Dijkstra (:mod:`planners`), on-line sliding-mode / fuzzy
tracking and fuzzy avoidance (:mod:`controllers`), simulated in MuJoCo through dm_control.

Public API: :func:`load` (a dm_env environment), :func:`evaluate` (one headless episode and its
metrics), :func:`load_scenario` and :func:`builtin_names`; :class:`NavigationTask`, :class:`Mode`
and :class:`EpisodeResult`; your own trackers and avoiders plug in by the protocol of
:mod:`khepera_mj.plugins` (a bad one raises :class:`PluginError`). Units are SI (m, s, rad, m/s)
throughout.

Importing this package does not touch ``MUJOCO_GL``; the modules that import MuJoCo select
``egl`` (off-screen rendering, also on a machine without a display) unless it is already set.
With Gymnasium installed it registers the ``khepera_mj/<scenario>-v0`` environments.
"""

import importlib.util

from khepera_mj.plugins import PluginError
from khepera_mj.scenario import (
    Scenario,
    ScenarioError,
    builtin_names,
    load_scenario,
)

# Imported on first use: they pull in MuJoCo and dm_control.
_LAZY = {
    "load": "khepera_mj.evaluation",
    "evaluate": "khepera_mj.evaluation",
    "EpisodeResult": "khepera_mj.evaluation",
    "NavigationTask": "khepera_mj.task",
    "Mode": "khepera_mj.navigation",
}

__all__ = [
    "EpisodeResult",
    "Mode",
    "NavigationTask",
    "PluginError",
    "Scenario",
    "ScenarioError",
    "builtin_names",
    "evaluate",
    "load",
    "load_scenario",
]
__version__ = "0.1.0"


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'khepera_mj' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


if importlib.util.find_spec("gymnasium") is not None:
    from khepera_mj.gym_env import register_envs as _register_gym_envs

    _register_gym_envs()
