"""khepera-mj: a Khepera IV in MuJoCo navigating a partially-known maze.

Reproduces, then extends, Sahloul, Ben Halima Abid and Rekik (2021), "An hybridization of
global-local methods for autonomous mobile robot navigation in partially-known environments":
an off-line B-spline roadmap with Dijkstra (:mod:`planners`), on-line sliding-mode / fuzzy
tracking and fuzzy avoidance (:mod:`controllers`), simulated in MuJoCo through dm_control.

Public API: :func:`load` (a dm_env environment), :func:`evaluate` (one headless episode),
:func:`load_scenario` and :func:`builtin_names`; your own trackers and avoiders plug in by the
protocol of :mod:`khepera_mj.plugins` (a bad one raises :class:`PluginError`).
"""

import os

# Off-screen rendering through EGL (Mesa on a CPU-only machine) unless the user chose otherwise;
# this must happen before anything imports mujoco.
os.environ.setdefault("MUJOCO_GL", "egl")

from khepera_mj.plugins import PluginError
from khepera_mj.scenario import (
    Scenario,
    ScenarioError,
    builtin_names,
    load_scenario,
)

__all__ = [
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
    # load/evaluate pull in MuJoCo and dm_control; import them only when asked for.
    if name in ("load", "evaluate"):
        from khepera_mj import evaluation

        return getattr(evaluation, name)
    raise AttributeError(f"module 'khepera_mj' has no attribute {name!r}")
