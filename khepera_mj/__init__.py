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

from khepera_mj import gym_registration as _gym_registration

# Imported on first use, so that ``import khepera_mj`` stays cheap (the Gymnasium start-up hook
# imports it in every interpreter): scipy, MuJoCo and dm_control load with the name that needs them.
_LAZY = {
    "load": "khepera_mj.evaluation",
    "evaluate": "khepera_mj.evaluation",
    "EpisodeResult": "khepera_mj.evaluation",
    "NavigationTask": "khepera_mj.task",
    "Mode": "khepera_mj.navigation",
    "PluginError": "khepera_mj.plugins",
    "Scenario": "khepera_mj.scenario",
    "ScenarioError": "khepera_mj.scenario",
    "builtin_names": "khepera_mj.scenario",
    "load_scenario": "khepera_mj.scenario",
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


_gym_registration.install()
