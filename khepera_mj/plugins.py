"""Trackers and avoiders by name: the built-ins, entry points and users' ``module:Name`` specs.

The on-line phase calls two kinds of controller, and any object that follows the protocol can
be either:

- a **tracker** has ``reset()`` and ``__call__(pose, reference, dt_s)``, returning the left and
  right wheel speeds (m/s, a pair such as :class:`controllers.types.WheelSpeeds`); ``pose`` is an
  array ``(x_m, y_m, heading_rad)`` in the world frame and ``reference`` a sample with ``x_m``,
  ``y_m``, ``heading_rad``, ``v_mps``, ``w_radps`` (see :class:`controllers.types.ReferenceLike`);
- an **avoider** has ``reset()`` and ``__call__(pose, view, dt_s)`` on a
  :class:`controllers.types.ObstacleView`, and an ``exit_rule`` (class attribute or property):
  ``"clear-ahead"`` (the navigator leaves the avoidance once nothing is in the way) or
  ``"path-regained"`` (once the robot is back on the reference beyond the obstacle); an avoider
  without one gets ``"clear-ahead"``.

One :class:`Registry` per kind maps a name to a zero-argument factory. A name is a built-in
(``smc``), a name a package registers through the entry-point group ``khepera_mj.trackers`` or
``khepera_mj.avoiders``, or a spec ``package.module:Name`` naming a class or a zero-argument
factory importable from ``sys.path``. The scenario file, the command line, ``compare``, studies
and :func:`khepera_mj.load` all resolve names here.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
from collections.abc import Callable, Mapping
from importlib import metadata
from typing import Any

from khepera_mj.errors import UserInputError

EXIT_RULES = ("clear-ahead", "path-regained")
DEFAULT_EXIT_RULE = "clear-ahead"


class PluginError(UserInputError):
    """A tracker or avoider spec cannot be used; the one-line message names the spec."""


@dataclasses.dataclass(frozen=True)
class Registry:
    """Names of one kind of controller and how to make each.

    Attributes:
        kind: ``tracker`` or ``avoider`` (used in messages).
        group: The entry-point group other packages register names in.
        builtins: Built-in name -> ``module:attribute`` of its factory (imported on first use).
        call_args: Names of ``__call__``'s arguments after ``self``, for the signature check.
    """

    kind: str
    group: str
    builtins: Mapping[str, str]
    call_args: tuple[str, ...]

    def names(self) -> tuple[str, ...]:
        """Built-in names, then the entry points' names (sorted)."""
        extra = sorted(set(_entry_points(self.group)) - set(self.builtins))
        return (*self.builtins, *extra)

    def expected(self) -> str:
        """What a valid spec looks like, for messages."""
        return " | ".join(repr(n) for n in self.names()) + " or a 'package.module:Name' spec"

    def factory(self, spec: str, where: str | None = None) -> Callable[[], Any]:
        """The zero-argument factory a spec names (a class or a function).

        Args:
            spec: A built-in or entry-point name, or ``package.module:Name``.
            where: Where the spec was written (``file.toml: navigator.tracker``, ``--tracker``),
                the start of every message; default: the kind (``tracker``).

        Raises:
            PluginError: An unknown name, a module that does not import, a missing attribute
                or something that cannot be called without arguments.
        """
        where = where or self.kind
        if not isinstance(spec, str) or not spec:
            raise PluginError(f"{where}: expected one of {self.expected()}, got {spec!r}")
        label = f"{where}: {spec!r}"
        if spec in self.builtins:
            return _zero_arg(_import(self.builtins[spec], label), label)
        points = _entry_points(self.group)
        if spec in points:
            try:
                loaded = points[spec].load()
            except Exception as err:
                raise PluginError(
                    f"{label} (entry point {points[spec].value}): cannot load "
                    f"({type(err).__name__}: {err})"
                ) from None
            return _zero_arg(loaded, label)
        if ":" not in spec:
            raise PluginError(f"{where}: expected one of {self.expected()}, got {spec!r}")
        return _zero_arg(_import(spec, label), label)

    def check(self, spec: str, where: str | None = None) -> str:
        """Returns ``spec`` once it names a usable factory (see :meth:`factory`).

        A class is checked without making one (it has ``reset()`` and a ``__call__`` taking
        the protocol's arguments); a factory function is called once and its product checked.

        Raises:
            PluginError: One line naming the spec and what is wrong.
        """
        if spec in self.builtins:
            return spec
        made = self.factory(spec, where)
        if isinstance(made, type):
            self._check_object(made, f"{where or self.kind}: {spec!r}", is_class=True)
        else:
            self.create(spec, where)
        return spec

    def create(self, spec: str | Any, where: str | None = None) -> Any:
        """A new controller from a spec, a class, or an instance (used as it is).

        Raises:
            PluginError: The spec does not resolve, or what it makes does not follow the
                protocol (no ``reset()``, a ``__call__`` with other arguments, a bad
                ``exit_rule``).
        """
        where = where or self.kind
        if isinstance(spec, str):
            factory, label = self.factory(spec, where), f"{where}: {spec!r}"
        elif isinstance(spec, type):
            label = f"{where}: {describe(spec)!r}"
            factory = _zero_arg(spec, label)
        else:
            self._check_object(spec, f"{where}: {describe(spec)!r}", is_class=False)
            return spec
        try:
            made = factory()
        except Exception as err:
            raise PluginError(f"{label}: making one failed ({type(err).__name__}: {err})") from None
        self._check_object(made, label, is_class=False)
        return made

    def _check_object(self, obj: Any, where: str, *, is_class: bool) -> None:
        owner = obj if is_class else type(obj)
        call = _own_attribute(owner, "__call__")
        if call is None:
            raise PluginError(f"{where}: not callable (expected __call__{self._signature()})")
        _check_signature(call, (None, *self.call_args), where, f"__call__{self._signature()}")
        reset = getattr(obj, "reset", None)
        if not callable(reset):
            raise PluginError(f"{where}: has no reset() method")
        _check_signature(reset, (None,) if is_class else (), where, "reset()")
        if self.kind == "avoider" and not isinstance(getattr(obj, "exit_rule", None), property):
            exit_rule_of(obj, where)  # (a property is read from the instance, in create())

    def _signature(self) -> str:
        return "(" + ", ".join(self.call_args) + ")"


def _own_attribute(owner: type, name: str) -> Any:
    for klass in owner.__mro__:
        if klass is not object and name in vars(klass):
            return vars(klass)[name]
    return None


def _check_signature(func: Any, args: tuple, where: str, expected: str) -> None:
    try:
        signature = inspect.signature(func)
    except (TypeError, ValueError):
        return  # a builtin without introspection: trust it
    try:
        signature.bind(*args)
    except TypeError:
        raise PluginError(f"{where}: expected {expected}, got {signature}") from None


def exit_rule_of(avoider: Any, where: str | None = None) -> str:
    """The avoider's ``exit_rule`` (``"clear-ahead"`` when it has none).

    Args:
        avoider: The avoider (or its class).
        where: The start of the message (default: ``avoider 'module:Class'``).

    Raises:
        PluginError: The attribute is not one of :data:`EXIT_RULES`.
    """
    rule = getattr(avoider, "exit_rule", DEFAULT_EXIT_RULE)
    if rule not in EXIT_RULES:
        where = where or f"avoider {describe(avoider)!r}"
        raise PluginError(
            f"{where}: exit_rule: expected one of "
            + " | ".join(repr(r) for r in EXIT_RULES)
            + f", got {rule!r}"
        )
    return rule


def describe(obj: Any) -> str:
    """``module:QualName`` of a class, or of an instance's class (used as its name in rows)."""
    klass = obj if isinstance(obj, type) else type(obj)
    return f"{klass.__module__}:{klass.__qualname__}"


def _import(target: str, label: str) -> Any:
    module_name, _, attribute = target.partition(":")
    if not module_name or not attribute:
        raise PluginError(f"{label}: expected 'package.module:Name'")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        missing = err.name or module_name
        raise PluginError(f"{label}: no module named {missing!r} on the Python path") from None
    except Exception as err:
        raise PluginError(
            f"{label}: importing {module_name!r} failed ({type(err).__name__}: {err})"
        ) from None
    value: Any = module
    for part in attribute.split("."):
        if not hasattr(value, part):
            raise PluginError(f"{label}: module {module_name!r} has no attribute {part!r}")
        value = getattr(value, part)
    return value


def _zero_arg(value: Any, label: str) -> Callable[[], Any]:
    if not callable(value):
        raise PluginError(
            f"{label}: expected a class or a zero-argument factory, got {type(value).__name__}"
        )
    try:
        signature = inspect.signature(value)
    except (TypeError, ValueError):
        return value
    try:
        signature.bind()
    except TypeError:
        raise PluginError(
            f"{label}: expected a class or a zero-argument factory, but it takes {signature}"
        ) from None
    return value


def _entry_points(group: str) -> dict[str, metadata.EntryPoint]:
    return {point.name: point for point in metadata.entry_points(group=group)}


TRACKERS = Registry(
    kind="tracker",
    group="khepera_mj.trackers",
    builtins={
        "smc": "controllers.smc:SlidingModeTracker",
        "fuzzy": "controllers.fuzzy_tracker:FuzzyTracker",
        "kanayama": "controllers.kanayama:KanayamaTracker",
    },
    call_args=("pose", "reference", "dt_s"),
)
AVOIDERS = Registry(
    kind="avoider",
    group="khepera_mj.avoiders",
    builtins={
        "fuzzy": "controllers.avoider:FuzzyAvoider",
        "wall-following": "controllers.wall_follower:FuzzyWallFollower",
    },
    call_args=("pose", "view", "dt_s"),
)
