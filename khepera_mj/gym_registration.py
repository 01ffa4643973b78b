"""Registers the Gymnasium ids the moment Gymnasium is imported, without importing either early.

Gymnasium 1.0 removed the plugin entry points (``gymnasium.envs``) through which 0.x found a
package's environments, so ``gymnasium.make("khepera_mj/paper-s1-v0")`` would need an
``import khepera_mj`` first. The wheel ships ``khepera_mj_gymnasium.pth``, a one-line start-up
file that calls :func:`install`: it puts a finder at the front of ``sys.meta_path`` that waits
for ``gymnasium`` to be imported (by anyone, in any order) and registers the ids right after
Gymnasium's own module has run. Until then nothing is imported: this module and the package's
``__init__`` import only ``sys`` and ``types`` at start-up (a few milliseconds per interpreter;
``python -X importtime -c pass`` shows the ``khepera_mj`` line), and a broken khepera-mj never
breaks Gymnasium (a failed registration is a warning).
"""

from __future__ import annotations

import sys
import types

#: The Gymnasium id of the environment that takes any scenario (``scenario=`` a name or path).
SCENARIO_ID = "khepera_mj/Scenario-v0"
#: The class every id makes.
ENTRY_POINT = "khepera_mj.gym_env:KheperaNavEnv"


def env_id(scenario_name: str) -> str:
    """The Gymnasium id of a built-in scenario: ``khepera_mj/<name>-v0``."""
    return f"khepera_mj/{scenario_name}-v0"


def builtin_scenario_names() -> list[str]:
    """Names of the built-in scenarios (``khepera_mj/scenarios/*.toml``), files not parsed."""
    from importlib import resources

    folder = resources.files("khepera_mj") / "scenarios"
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def register_envs() -> None:
    """Registers ``khepera_mj/<scenario>-v0`` for every built-in and ``khepera_mj/Scenario-v0``.

    Imports only ``gymnasium.envs.registration``; the environment's module (MuJoCo, dm_control)
    is imported by ``gymnasium.make``. Registering twice is a no-op.
    """
    from gymnasium.envs.registration import register, registry

    for name in builtin_scenario_names():
        if env_id(name) not in registry:
            register(id=env_id(name), entry_point=ENTRY_POINT, kwargs={"scenario": name})
    if SCENARIO_ID not in registry:
        register(id=SCENARIO_ID, entry_point=ENTRY_POINT)


def _register_quietly() -> None:
    try:
        register_envs()
    except Exception as error:
        import warnings

        warnings.warn(
            f"khepera-mj could not register its Gymnasium environments: {error}",
            RuntimeWarning,
            stacklevel=2,
        )


class _RegisterAfterImport:
    """Finds ``gymnasium`` through the other finders and registers once its module has run.

    A meta-path finder by protocol (``importlib.abc`` is not imported: it costs start-up time).
    """

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "gymnasium":
            return None
        import importlib.util

        _uninstall()
        # The other finders (site-packages, an editable install's) find Gymnasium itself.
        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        spec.loader = _Loader(spec.loader)
        return spec


class _Loader:
    """Gymnasium's own loader, then the registration."""

    def __init__(self, loader) -> None:
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module: types.ModuleType) -> None:
        # The module's loader stays Gymnasium's own for anything that reads it later.
        module.__loader__ = self._loader
        if module.__spec__ is not None:
            module.__spec__.loader = self._loader
        self._loader.exec_module(module)
        _register_quietly()


_FINDER = _RegisterAfterImport()


def _uninstall() -> None:
    while _FINDER in sys.meta_path:
        sys.meta_path.remove(_FINDER)


def install() -> None:
    """Registers now if Gymnasium is imported already, else as soon as it is (if it is there).

    Called by ``khepera_mj_gymnasium.pth`` at interpreter start and by ``import khepera_mj``.
    Without Gymnasium installed the finder stays in ``sys.meta_path`` answering ``None``
    (looking Gymnasium up at start-up would cost more than the finder ever does).
    """
    if "gymnasium" in sys.modules:
        _register_quietly()
    elif _FINDER not in sys.meta_path:
        sys.meta_path.insert(0, _FINDER)
