"""The one place that checks a parameter and words the "NAME: expected X, got Y" message.

Every frozen dataclass in ``planners/``, ``controllers/`` and ``khepera_mj/`` validates its fields
in ``__post_init__`` with these functions, and the scenario and study formats word their errors
through :func:`expected`, so a bad value reads the same wherever it is caught:
``clearance_m: expected a finite number >= 0 (m), got -1``.

It lives in ``planners/`` because that is the package every other one may import: ``planners``
and ``controllers`` stay free of MuJoCo and of ``khepera_mj`` (pure numpy), ``controllers``
already sits above ``planners`` in the layering, and ``khepera_mj`` imports both. The module itself
imports nothing but the standard library.

Each check takes ``error``, the exception type to raise (default :class:`ValueError`); callers
that report bad user input pass their own subclass (``ScenarioError``).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Collection
from typing import Any

__all__ = [
    "SEED_MAX",
    "boolean",
    "choice",
    "expected",
    "finite",
    "integer",
    "seed",
]

SEED_MAX = 2**32 - 1
"""The largest seed numpy's legacy ``RandomState`` (and so dm_control's episodes) accepts."""


def expected(name: str, what: str, got: Any, error: type[Exception] = ValueError) -> Exception:
    """The exception for a bad value: ``error("NAME: expected WHAT, got GOT")``.

    Args:
        name: Where the value came from: a field (``clearance_m``), a file and key
            (``maze.toml: planner.nodes``) or an option (``--seed``).
        what: What a good value is (``an integer >= 1``).
        got: The value given; shown with ``repr``.
        error: The exception type.

    Returns:
        The exception, for the caller to ``raise``.
    """
    return error(f"{name}: expected {what}, got {got!r}")


def _unit(unit: str | None) -> str:
    return f" ({unit})" if unit else ""


def finite(
    name: str,
    value: Any,
    *,
    unit: str | None = None,
    minimum: float | None = None,
    maximum: float | None = None,
    exclusive_minimum: bool = False,
    error: type[Exception] = ValueError,
) -> float:
    """A finite real number (not a bool), optionally bounded; returned as ``float``.

    Args:
        name: The field or key, for the message.
        value: The value to check.
        unit: Shown after the bound (``m``, ``m/s``).
        minimum: Lower bound, inclusive unless ``exclusive_minimum``.
        maximum: Upper bound, inclusive.
        exclusive_minimum: ``> minimum`` instead of ``>= minimum``.
        error: The exception type.

    Raises:
        error: ``NAME: expected a finite number > 0 (m), got -1``.
    """
    if minimum is not None and maximum is not None:
        low = "(" if exclusive_minimum else "["
        what = f"a finite number in {low}{minimum:g}, {maximum:g}]"
    elif minimum is not None:
        what = f"a finite number {'>' if exclusive_minimum else '>='} {minimum:g}"
    elif maximum is not None:
        what = f"a finite number <= {maximum:g}"
    else:
        what = "a finite number"
    what += _unit(unit)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise expected(name, what, value, error)
    number = float(value)
    if not math.isfinite(number):
        raise expected(name, what, value, error)
    if minimum is not None and (number <= minimum if exclusive_minimum else number < minimum):
        raise expected(name, what, value, error)
    if maximum is not None and number > maximum:
        raise expected(name, what, value, error)
    return number


def integer(
    name: str,
    value: Any,
    *,
    minimum: int | None = None,
    maximum: int | None = None,
    reason: str = "",
    error: type[Exception] = ValueError,
) -> int:
    """An integer (not a bool; numpy integers accepted), optionally bounded; returned as ``int``.

    Args:
        name: The field or key, for the message.
        value: The value to check.
        minimum: Lower bound, inclusive.
        maximum: Upper bound, inclusive.
        reason: Why the bounds are what they are, appended in parentheses.
        error: The exception type.

    Raises:
        error: ``NAME: expected an integer >= 1, got 0``.
    """
    if minimum is not None and maximum is not None:
        what = f"an integer in [{minimum}, {maximum}]"
    elif minimum is not None:
        what = f"an integer >= {minimum}"
    elif maximum is not None:
        what = f"an integer <= {maximum}"
    else:
        what = "an integer"
    if reason:
        what += f" ({reason})"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise expected(name, what, value, error)
    number = int(value)
    if (minimum is not None and number < minimum) or (maximum is not None and number > maximum):
        raise expected(name, what, value, error)
    return number


def seed(name: str, value: Any, *, error: type[Exception] = ValueError) -> int:
    """A random seed in numpy's range, ``[0, 2**32 - 1]``."""
    return integer(
        name, value, minimum=0, maximum=SEED_MAX, reason="numpy's seed range", error=error
    )


def boolean(name: str, value: Any, *, error: type[Exception] = ValueError) -> bool:
    """``True`` or ``False`` (not 0 or 1)."""
    if not isinstance(value, bool):
        raise expected(name, "true or false", value, error)
    return value


def choice(
    name: str, value: Any, choices: Collection[str], *, error: type[Exception] = ValueError
) -> str:
    """One of a fixed set of strings."""
    if not isinstance(value, str) or value not in choices:
        raise expected(name, "one of " + " | ".join(repr(c) for c in choices), value, error)
    return value
