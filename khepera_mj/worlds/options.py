"""Generator options: what each kind of world takes, their defaults and their checks.

:func:`check_options` checks each value on its own; :func:`validate` adds the checks that no
draw could pass (a corridor narrower than the robot needs), so that such an option is a
:class:`GenerateError` at once instead of :data:`~khepera_mj.worlds.generator.ATTEMPTS` failed
draws.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from khepera_mj.errors import UserInputError
from khepera_mj.scenario import ROBOT_RADIUS_M, PlannerSection, builtin_names
from khepera_mj.worlds.kinds import margin_m

KINDS = ("maze", "clutter", "rooms", "builtin")
PLACEMENTS = ("on", "near", "anywhere")


class GenerateError(UserInputError):
    """A generator option is wrong or cannot be met; the message is one line."""


@dataclasses.dataclass(frozen=True)
class Option:
    """One generator option: its kinds, its default and how to check a value."""

    kinds: tuple[str, ...]
    kind_of_value: str  # "number", "count", "fraction", "pair", "count pair", "choice"
    default: Any
    help: str
    minimum: float | None = None
    choices: tuple[str, ...] = ()  # the values a "choice" option takes


_ALL = KINDS
_DRAWN = ("maze", "clutter", "rooms")
OPTIONS: dict[str, Option] = {
    "map": Option(
        ("builtin",),
        "choice",
        "paper-s1",
        "the built-in scenario whose arena, known obstacles, start and goal are taken (its "
        "unexpected obstacles are not)",
        choices=tuple(builtin_names()),
    ),
    "arena": Option(_DRAWN, "pair", (2.0, 2.0), "arena width and height (m)", 0.5),
    "corridor": Option(("maze",), "number", 0.35, "corridor width (m)", 0.0),
    "wall": Option(("maze", "rooms"), "number", 0.05, "inner wall thickness (m)", 0.0),
    "loops": Option(
        ("maze", "rooms"),
        "fraction",
        0.15,
        "maze: chance of an extra connection (labmaze); rooms: chance of an extra door",
    ),
    "density": Option(
        ("clutter", "rooms"), "fraction", None, "fraction of the floor covered by obstacles"
    ),
    "sizes": Option(
        ("clutter", "rooms"),
        "pair",
        (0.08, 0.3),
        "obstacle size range (m): box side, circle diameter",
        0.0,
    ),
    "rooms": Option(("rooms",), "count pair", (2, 2), "rooms across and up", 1),
    "door": Option(("rooms",), "number", 0.4, "door width (m)", 0.0),
    "unexpected": Option(_ALL, "count", 0, "unexpected static obstacles", 0),
    "unexpected_size": Option(_ALL, "number", 0.05, "unexpected obstacle radius (m)", 0.0),
    "placement": Option(
        _ALL,
        "choice",
        "on",
        "where the unexpected obstacles stand: on the route, near it (within a robot "
        "radius of touching it, either side) or anywhere in the free space",
        choices=PLACEMENTS,
    ),
    "movers": Option(_ALL, "count", 0, "moving unexpected obstacles crossing the route", 0),
    "mover_speed": Option(_ALL, "pair", (0.05, 0.15), "mover speed range (m/s)", 0.0),
    "mover_size": Option(_ALL, "number", 0.05, "mover radius (m)", 0.0),
    "mover_radius": Option(
        _ALL, "pair", None, "mover radius range (m), drawn per mover (instead of mover_size)", 0.0
    ),
    "mover_angle": Option(
        _ALL,
        "pair",
        (90.0, 90.0),
        "angle range (deg) between a mover's path and the route where it crosses, in (0, 180)",
        0.0,
    ),
    "mover_timing": Option(
        _ALL,
        "pair",
        None,
        "when a mover reaches the route (s), relative to the reference's arrival there: it "
        "waits at its start (moving.pause_s) so as to; unset, it sets off at once",
        -math.inf,
    ),
    "speed": Option(_ALL, "number", 0.15, "reference speed (m/s)", 0.0),
    "time_slack": Option(_ALL, "number", 2.5, "time limit = slack x route time + 20 s (>= 1)", 1.0),
}
_DEFAULT_DENSITY = {"clutter": 0.15, "rooms": 0.04}
_DEFAULT_ARENA = {"maze": (2.0, 2.0), "clutter": (2.0, 2.0), "rooms": (2.4, 2.4)}


def options_of(kind: str) -> list[str]:
    """The option names a kind takes, in :data:`OPTIONS` order."""
    return [name for name, option in OPTIONS.items() if kind in option.kinds]


def check_options(kind: str, options: Mapping[str, Any], where: str = "") -> dict[str, Any]:
    """Every option of ``kind``, the given ones checked, the rest at their defaults.

    Args:
        kind: ``maze``, ``clutter`` or ``rooms``.
        options: Option name -> value (TOML-shaped: lists for pairs).
        where: Prefix for error messages (``study.toml: scenario``); option names follow it.

    Returns:
        Name -> value, pairs as tuples, in :data:`OPTIONS` order.

    Raises:
        GenerateError: An unknown kind or option, or a value of the wrong kind or range.
    """
    prefix = f"{where}." if where else ""
    if kind not in KINDS:
        raise GenerateError(
            f"{where or 'generate'}: kind {kind!r}: expected one of {', '.join(KINDS)}"
        )
    allowed = options_of(kind)
    for name in options:
        if name not in allowed:
            raise GenerateError(
                f"{prefix}{name}: not an option of {kind} (options: {', '.join(allowed)})"
            )
    out: dict[str, Any] = {}
    for name in allowed:
        option = OPTIONS[name]
        if name in options:
            out[name] = _check_value(name, option, options[name], prefix)
        elif name == "density":
            out[name] = _DEFAULT_DENSITY[kind]
        elif name == "arena":
            out[name] = _DEFAULT_ARENA[kind]
        else:
            out[name] = option.default
    for name in ("mover_speed", "mover_radius", "mover_angle", "mover_timing"):
        if out[name] is not None and out[name][0] > out[name][1]:
            raise GenerateError(f"{prefix}{name}: expected [low, high] with low <= high")
    if out["mover_angle"][1] >= 180.0:
        raise GenerateError(f"{prefix}mover_angle: expected angles in (0, 180) deg")
    if out["speed"] > 0.8:
        raise GenerateError(f"{prefix}speed: expected at most 0.8 m/s (the Khepera's top speed)")
    if "sizes" in out and out["sizes"][0] > out["sizes"][1]:
        raise GenerateError(f"{prefix}sizes: expected [smallest, largest]")
    return out


def _check_value(name: str, option: Option, value: Any, prefix: str) -> Any:
    where = f"{prefix}{name}"
    low = option.minimum if option.minimum is not None else 0.0
    inclusive = name == "time_slack"  # the only option whose bound is allowed

    def number(v: Any) -> float:
        ok = not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)
        if not ok or (v < low if inclusive else v <= low):
            raise GenerateError(
                f"{where}: expected {'numbers' if option.kind_of_value == 'pair' else 'a number'} "
                f"{'>=' if inclusive else '>'} {low:g}, got {value!r}"
            )
        return float(v)

    kind = option.kind_of_value
    if kind == "number":
        return number(value)
    if kind == "fraction":
        ok = not isinstance(value, bool) and isinstance(value, int | float)
        if not ok or not 0.0 <= value < 1.0:
            raise GenerateError(f"{where}: expected a number in [0, 1), got {value!r}")
        return float(value)
    if kind == "count":
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise GenerateError(f"{where}: expected an integer >= 0, got {value!r}")
        return value
    if kind == "choice":
        if value not in option.choices:
            raise GenerateError(
                f"{where}: expected one of {', '.join(option.choices)}, got {value!r}"
            )
        return value
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise GenerateError(f"{where}: expected a list of two values, got {value!r}")
    if kind == "count pair":
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise GenerateError(f"{where}: expected two integers >= 1, got {value!r}")
        return (int(value[0]), int(value[1]))
    return (number(value[0]), number(value[1]))


def _check_feasible(kind: str, opts: Mapping[str, Any], margin: float) -> None:
    """Options no draw can satisfy, reported before drawing."""
    need = 2 * margin
    width, height = opts.get("arena", (math.inf, math.inf))
    if kind == "maze":
        if opts["corridor"] < need:
            raise GenerateError(
                f"corridor: {opts['corridor']:g} m is narrower than the planner needs "
                f"({need:.2f} m: twice the robot radius {ROBOT_RADIUS_M} m + clearance)"
            )
        pitch = opts["corridor"] + opts["wall"]
        cells = (
            math.floor((width + opts["wall"]) / pitch),
            math.floor((height + opts["wall"]) / pitch),
        )
        if min(cells) < 2:
            raise GenerateError(
                f"arena: {width:g} x {height:g} m holds fewer than 2 x 2 cells of "
                f"{opts['corridor']:g} m corridors and {opts['wall']:g} m walls"
            )
    if kind == "rooms":
        cols, rows = opts["rooms"]
        if cols * rows < 2:
            raise GenerateError("rooms: expected at least two rooms")
        if opts["door"] < need:
            raise GenerateError(
                f"door: {opts['door']:g} m is narrower than the planner needs ({need:.2f} m)"
            )
        side = min(
            (width - (cols - 1) * opts["wall"]) / cols, (height - (rows - 1) * opts["wall"]) / rows
        )
        if side < opts["door"] + 0.2 or side < 2 * margin + 0.1:
            raise GenerateError(
                f"rooms: {cols} x {rows} rooms in {width:g} x {height:g} m are {side:.2f} m "
                f"across, too small for a {opts['door']:g} m door and the robot"
            )
    if kind in ("clutter", "rooms") and opts["density"] > 0.5:
        raise GenerateError(f"density: expected at most 0.5, got {opts['density']:g}")
    largest_mover = opts["mover_size"] if opts["mover_radius"] is None else opts["mover_radius"][1]
    if opts["unexpected_size"] > 0.3 or largest_mover > 0.3:
        raise GenerateError("unexpected_size, mover_size, mover_radius: expected at most 0.3 m")


def validate(kind: str, options: Mapping[str, Any], where: str = "") -> dict[str, Any]:
    """:func:`check_options`, then the checks no draw can pass (a corridor too narrow...).

    Raises:
        GenerateError: As :func:`check_options`, or for options no world can satisfy.
    """
    opts = check_options(kind, options, where)
    try:
        _check_feasible(kind, opts, margin_m(PlannerSection().clearance_m))
    except GenerateError as err:
        raise GenerateError(f"{where}.{err}" if where else str(err)) from None
    return opts
