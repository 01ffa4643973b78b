"""Scenario files: the public TOML format users write their own navigation problems in.

Units are metres, seconds and radians; the world frame has x to the right, y up and its origin
at the arena's lower-left corner. Every table and key is checked: an unknown key, a wrong type or
an out-of-range value raises :class:`ScenarioError` whose one-line message names the file, the
key and what was expected. Geometry that the planner can check before any physics runs (a start
or goal outside the arena or inside a known obstacle, a moving obstacle's path leaving the arena)
is checked here too.

Built-in scenarios ship inside the package (``khepera_mj/scenarios/*.toml``) and are found
through :mod:`importlib.resources`; :func:`load_scenario` takes either such a name or a path.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from khepera_mj import fields
from khepera_mj.errors import UserInputError
from khepera_mj.fields import setting
from khepera_mj.geometry import KHEPERA_IV
from khepera_mj.navigation.params import NavigatorParams
from khepera_mj.plugins import AVOIDERS as AVOIDER_REGISTRY
from khepera_mj.plugins import TRACKERS as TRACKER_REGISTRY
from khepera_mj.toml_files import builtin_files, read_toml
from planners import validation
from planners.world import Box, Circle, WorldMap

MAX_PLANNER_NODES = 10_000
"""Most random roadmap nodes a scenario may ask for: planning time grows about linearly with
them (paper-s1 here: 1000 nodes 1.4 s, 4000 nodes 5.5 s, 16000 nodes 27 s)."""

TRACKERS = tuple(TRACKER_REGISTRY.builtins)
"""The built-in tracker names (any name of :data:`khepera_mj.plugins.TRACKERS` is accepted)."""
AVOIDERS = tuple(AVOIDER_REGISTRY.builtins)
"""The built-in avoider names (any name of :data:`khepera_mj.plugins.AVOIDERS` is accepted)."""
LOCALIZATIONS = ("ground-truth", "odometry")


class ScenarioError(UserInputError):
    """A scenario file or override is malformed; the message is one line naming file and key."""


@dataclasses.dataclass(frozen=True)
class MovingSpec:
    """Back-and-forth motion of an unexpected obstacle.

    Attributes:
        path_m: Waypoints (world frame, m) the obstacle's centre travels along, at least two.
        speed_mps: Travel speed along the path (m/s); it turns back at either end.
        pause_s: How long it stands still at either end before it sets off (s), >= 0: it
            waits at the first waypoint from the episode start, travels to the last one,
            waits there, comes back, and so on (0: it shuttles without a stop).
    """

    path_m: tuple[tuple[float, float], ...]
    speed_mps: float
    pause_s: float = 0.0


@dataclasses.dataclass(frozen=True)
class UnexpectedObstacle:
    """An obstacle in the physics only: the planner never sees it.

    Attributes:
        shape: Its footprint at the start of the episode (world frame, m).
        moving: Optional back-and-forth motion; ``None`` for a static obstacle.
    """

    shape: Box | Circle
    moving: MovingSpec | None = None


@dataclasses.dataclass(frozen=True)
class PlannerSection:
    """The ``[planner]`` table: the off-line phase's settings."""

    nodes: int = setting(
        9,
        low=1,
        high=MAX_PLANNER_NODES,
        note="planning time grows with the node count: 4000 nodes take about 6 s",
    )
    seed: int = setting(0, low=0)
    clearance_m: float = setting(0.05, key="clearance", low=0.0)
    shortcut: bool = True
    # Clothoid corners of bounded sharpness (curvature continuous), with shortcut only; false
    # keeps the B-spline hug of the optimum, whose curvature jumps where arcs meet straights.
    smooth: bool = True
    sharpness_1pm2: float = setting(250.0, key="sharpness", low=0.0, low_open=True)


@dataclasses.dataclass(frozen=True)
class NavigatorSection:
    """The ``[navigator]`` table: which on-line controllers run and how fast, and every
    parameter of the on-line phase.

    ``tracker`` and ``avoider`` are names of :mod:`khepera_mj.plugins` (a built-in, an entry
    point or a ``package.module:Name`` spec). The groups of
    :class:`~khepera_mj.navigation.NavigatorParams` are nested tables ``[navigator.<group>]``
    (``perception``, ``avoidance``, ``rejoin``, ``approach``, ``yield``, ``progress``,
    ``replan``, ``shield``) and ``--set navigator.<group>.<field>=...`` overrides; a group with
    an ``enabled`` flag also takes a bare ``replan = false`` / ``shield = false``.
    """

    tracker: str = setting("smc", check=lambda v, where: TRACKER_REGISTRY.check(v, where))
    avoider: str = setting("fuzzy", check=lambda v, where: AVOIDER_REGISTRY.check(v, where))
    speed_mps: float = setting(
        0.15, key="speed", low=0.0, low_open=True, high=0.8, note="m/s; the Khepera's top speed"
    )
    localization: str = setting("ground-truth", choices=LOCALIZATIONS)
    params: NavigatorParams = setting(NavigatorParams(), inline=True)

    @property
    def replan(self) -> bool:
        """Whether the robot plans a new route when it is stuck (``[navigator.replan]``)."""
        return self.params.replan.enabled


@dataclasses.dataclass(frozen=True)
class PhysicsSection:
    """The ``[physics]`` table: floor friction and episode length."""

    friction: float = setting(1.0, low=0.0, low_open=True)
    time_limit_s: float = setting(120.0, key="time_limit", low=0.0, low_open=True)


@dataclasses.dataclass(frozen=True)
class DisturbanceSection:
    """The ``[disturbances]`` table: what the robustness studies perturb (all off by default).

    Attributes:
        payload_kg: Extra mass carried on top of the robot (kg, 0 to 2: the Khepera's payload).
        wheel_radius_error: Fractional error of the real wheel radius against the 0.021 m the
            controllers and the odometry believe (0.02 = real wheels 2 % larger).
        ir_noise_m: Standard deviation of Gaussian noise on every IR reading (m).
        us_noise_m: Standard deviation of Gaussian noise on every ultrasonic reading (m).
        dropout: Probability that a rangefinder reading is lost (reads "no echo").
        actuator_lag_s: Time constant of a first-order lag between command and motor (s).
        obstacle_jitter_m: Each static unexpected obstacle is moved along the planned route by
            a uniform random distance in [-jitter, +jitter] (m), drawn from the episode seed.
    """

    payload_kg: float = setting(0.0, key="payload", low=0.0, high=2.0)
    wheel_radius_error: float = setting(0.0, low=-0.2, high=0.2)
    ir_noise_m: float = setting(0.0, key="ir_noise", low=0.0, high=0.1)
    us_noise_m: float = setting(0.0, key="us_noise", low=0.0, high=0.5)
    dropout: float = setting(0.0, low=0.0, high=1.0)
    actuator_lag_s: float = setting(0.0, key="actuator_lag", low=0.0, high=1.0)
    obstacle_jitter_m: float = setting(0.0, key="obstacle_jitter", low=0.0, high=1.0)


SECTIONS: dict[str, type] = {
    "planner": PlannerSection,
    "navigator": NavigatorSection,
    "physics": PhysicsSection,
    "disturbances": DisturbanceSection,
}
"""The settings tables: file key (also the :class:`Scenario` attribute) -> its dataclass."""


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A navigation problem: arena, known and unexpected obstacles, start, goal and settings.

    Attributes:
        name: Short identifier (``paper-s1``).
        description: Free text.
        arena_size_m: Width and height of the arena (m); outer walls are added around it.
        known: Obstacles in both the planner's map and the physics.
        unexpected: Obstacles in the physics only.
        start_pose: ``(x_m, y_m, heading_rad)`` of the robot's centre at the start.
        goal_xy_m: Goal position (m).
        goal_tolerance_m: The goal is reached when the robot's centre is this close (m).
        planner: Off-line phase settings.
        navigator: On-line phase settings.
        physics: Physics settings.
        disturbances: Perturbations for robustness studies.
        meta: The ``[meta]`` table as ``(key, value)`` pairs in file order: facts about the
            scenario that nothing simulated reads (a generated world's generator, seed and
            difficulty metrics, see :mod:`khepera_mj.worlds`).
        source: Where the scenario came from (a path or ``builtin:NAME``), used in messages.
    """

    name: str
    description: str
    arena_size_m: tuple[float, float]
    known: tuple[Box | Circle, ...]
    unexpected: tuple[UnexpectedObstacle, ...]
    start_pose: tuple[float, float, float]
    goal_xy_m: tuple[float, float]
    goal_tolerance_m: float = 0.05
    planner: PlannerSection = PlannerSection()
    navigator: NavigatorSection = NavigatorSection()
    physics: PhysicsSection = PhysicsSection()
    disturbances: DisturbanceSection = DisturbanceSection()
    meta: tuple[tuple[str, Any], ...] = ()
    source: str = "<memory>"

    @functools.cached_property
    def known_map(self) -> WorldMap:
        """The map the planner sees: arena bounds and the known obstacles only (built once)."""
        return WorldMap(self.arena_size_m[0], self.arena_size_m[1], self.known)

    def replace(self, **changes: Any) -> Scenario:
        """Returns a copy with top-level fields replaced (sections are dataclasses too)."""
        return dataclasses.replace(self, **changes)


# ----------------------------------------------------------------------------------------------
# Parsing helpers. Each takes the location string (``file: key``) used in error messages.


def _fail(where: str, expected: str, got: Any) -> ScenarioError:
    return validation.expected(where, expected, got, ScenarioError)


def _number(value: Any, where: str, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(where, "a finite number", value)
    if positive and value <= 0:
        raise _fail(where, "a number > 0", value)
    if nonneg and value < 0:
        raise _fail(where, "a number >= 0", value)
    return float(value)


def _string(value: Any, where: str, choices: Sequence[str] | None = None) -> str:
    if not isinstance(value, str):
        raise _fail(where, "a string", value)
    if choices is not None and value not in choices:
        raise _fail(where, "one of " + " | ".join(repr(c) for c in choices), value)
    return value


def _vector(value: Any, where: str, length: int) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != length:
        raise _fail(where, f"a list of {length} numbers", value)
    return tuple(_number(v, f"{where}[{i}]") for i, v in enumerate(value))


def _table(value: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(value, dict):
        raise _fail(where, "a table", value)
    return value


def _check_keys(table: Mapping[str, Any], where: str, allowed: Sequence[str]) -> None:
    try:
        fields.check_keys(table, where, allowed)
    except UserInputError as err:
        raise ScenarioError(str(err)) from None


def _shape(entry: Mapping[str, Any], where: str) -> Box | Circle:
    has_box, has_circle = "box" in entry, "circle" in entry
    if has_box == has_circle:
        raise ScenarioError(f"{where}: expected exactly one of 'box' or 'circle'")
    label = _string(entry.get("name", ""), f"{where}.name")
    try:
        if has_box:
            x0, y0, x1, y1 = _vector(entry["box"], f"{where}.box", 4)
            return Box(x0, y0, x1, y1, name=label)
        x, y, r = _vector(entry["circle"], f"{where}.circle", 3)
        return Circle(x, y, r, name=label)
    except ValueError as err:
        if isinstance(err, ScenarioError):
            raise
        raise ScenarioError(f"{where}: {err}") from None


def _moving(value: Any, where: str, arena: tuple[float, float]) -> MovingSpec:
    table = _table(value, where)
    _check_keys(table, where, ("path", "speed", "pause_s"))
    if "path" not in table or "speed" not in table:
        raise ScenarioError(f"{where}: expected both 'path' and 'speed'")
    raw_path = table["path"]
    if not isinstance(raw_path, list) or len(raw_path) < 2:
        raise _fail(f"{where}.path", "a list of at least two [x, y] points", raw_path)
    path = tuple(_vector(p, f"{where}.path[{i}]", 2) for i, p in enumerate(raw_path))
    for i, (x, y) in enumerate(path):
        if not (0.0 <= x <= arena[0] and 0.0 <= y <= arena[1]):
            raise ScenarioError(
                f"{where}.path[{i}]: point ({x:g}, {y:g}) is outside the arena "
                f"[0, {arena[0]:g}] x [0, {arena[1]:g}]"
            )
    speed = _number(table["speed"], f"{where}.speed", positive=True)
    pause = (
        _number(table["pause_s"], f"{where}.pause_s", nonneg=True) if "pause_s" in table else 0.0
    )
    return MovingSpec(path_m=path, speed_mps=speed, pause_s=pause)


_TOP_KEYS = (
    "name",
    "description",
    "arena",
    "known",
    "unexpected",
    "start",
    "goal",
    "planner",
    "navigator",
    "physics",
    "disturbances",
    "meta",
)


def parse_scenario(data: Mapping[str, Any], source: str = "<memory>") -> Scenario:
    """Builds a :class:`Scenario` from parsed TOML data, validating every key.

    Args:
        data: The TOML document as a mapping.
        source: Used as the file name in error messages.

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: Naming ``source``, the offending key and what was expected.
    """
    src = source
    _check_keys(data, f"{src}: ", _TOP_KEYS)
    for required in ("name", "arena", "start", "goal"):
        if required not in data:
            raise ScenarioError(f"{src}: {required}: missing (required)")
    name = _string(data["name"], f"{src}: name")
    description = _string(data.get("description", ""), f"{src}: description")

    arena = _table(data["arena"], f"{src}: arena")
    _check_keys(arena, f"{src}: arena", ("size",))
    if "size" not in arena:
        raise ScenarioError(f"{src}: arena.size: missing (expected [width, height] in m)")
    width, height = _vector(arena["size"], f"{src}: arena.size", 2)
    if width <= 0 or height <= 0:
        raise _fail(f"{src}: arena.size", "two positive numbers", arena["size"])
    size = (width, height)

    def entries(key: str) -> list[Mapping[str, Any]]:
        raw = data.get(key, [])
        if not isinstance(raw, list):
            raise _fail(f"{src}: {key}", "an array of tables ([[" + key + "]])", raw)
        return [_table(e, f"{src}: {key}[{i}]") for i, e in enumerate(raw)]

    known = []
    for i, entry in enumerate(entries("known")):
        where = f"{src}: known[{i}]"
        _check_keys(entry, where, ("box", "circle", "name"))
        known.append(_shape(entry, where))
    unexpected = []
    for i, entry in enumerate(entries("unexpected")):
        where = f"{src}: unexpected[{i}]"
        _check_keys(entry, where, ("box", "circle", "name", "moving"))
        moving = _moving(entry["moving"], f"{where}.moving", size) if "moving" in entry else None
        unexpected.append(UnexpectedObstacle(_shape(entry, where), moving))

    start = _table(data["start"], f"{src}: start")
    _check_keys(start, f"{src}: start", ("pose",))
    if "pose" not in start:
        raise ScenarioError(f"{src}: start.pose: missing (expected [x, y, heading])")
    start_pose = _vector(start["pose"], f"{src}: start.pose", 3)

    goal = _table(data["goal"], f"{src}: goal")
    _check_keys(goal, f"{src}: goal", ("position", "tolerance"))
    if "position" not in goal:
        raise ScenarioError(f"{src}: goal.position: missing (expected [x, y])")
    goal_xy = _vector(goal["position"], f"{src}: goal.position", 2)
    tolerance = _number(goal.get("tolerance", 0.05), f"{src}: goal.tolerance", positive=True)

    sections = {}
    for key, cls in SECTIONS.items():
        try:
            sections[key] = fields.parse(cls, data.get(key, {}), f"{src}: {key}")
        except UserInputError as err:
            raise ScenarioError(str(err)) from None

    scenario = Scenario(
        name=name,
        description=description,
        arena_size_m=size,
        known=tuple(known),
        unexpected=tuple(unexpected),
        start_pose=(start_pose[0], start_pose[1], start_pose[2]),
        goal_xy_m=(goal_xy[0], goal_xy[1]),
        goal_tolerance_m=tolerance,
        meta=_meta(data.get("meta", {}), f"{src}: meta"),
        source=src,
        **sections,
    )
    check_geometry(scenario)
    return scenario


def _meta(value: Any, where: str) -> tuple[tuple[str, Any], ...]:
    """``[meta]``: free keys whose values are numbers, strings, booleans or lists of them."""
    table = _table(value, where)
    out = []
    for key, item in table.items():
        items = item if isinstance(item, list) else [item]
        for part in items:
            if not isinstance(part, bool | int | float | str) or (
                isinstance(part, float) and not math.isfinite(part)
            ):
                raise _fail(
                    f"{where}.{key}", "a finite number, a string, a boolean or a list of them", item
                )
        out.append((key, tuple(item) if isinstance(item, list) else item))
    return tuple(out)


ROBOT_RADIUS_M = KHEPERA_IV.body_radius_m


def check_geometry(scenario: Scenario) -> None:
    """Checks what can be checked before planning: start and goal free, obstacles in the arena.

    Raises:
        ScenarioError: A start or goal outside the arena or inside a known or unexpected
            obstacle (inflated by the robot radius), or an obstacle outside the arena.
    """
    src = scenario.source
    width, height = scenario.arena_size_m
    for label, group in (("known", scenario.known), ("unexpected", scenario.unexpected)):
        for i, item in enumerate(group):
            shape = item if label == "known" else item.shape
            x0, y0, x1, y1 = _bounds(shape)
            if x1 <= 0 or y1 <= 0 or x0 >= width or y0 >= height:
                raise ScenarioError(f"{src}: {label}[{i}]: lies entirely outside the arena")
    everything = WorldMap(
        width, height, scenario.known + tuple(u.shape for u in scenario.unexpected)
    )
    for label, xy in (
        ("start.pose", scenario.start_pose[:2]),
        ("goal.position", scenario.goal_xy_m),
    ):
        x, y = xy
        if not (0.0 < x < width and 0.0 < y < height):
            raise ScenarioError(
                f"{src}: {label}: ({x:g}, {y:g}) is outside the arena "
                f"[0, {width:g}] x [0, {height:g}]"
            )
        blocking = everything.first_blocking(xy, ROBOT_RADIUS_M)
        if blocking is not None:
            what = "the arena wall" if blocking == "arena" else _describe(scenario, blocking)
            raise ScenarioError(
                f"{src}: {label}: ({x:g}, {y:g}) is within the robot radius "
                f"({ROBOT_RADIUS_M} m) of {what}"
            )


def _bounds(shape: Box | Circle) -> tuple[float, float, float, float]:
    if isinstance(shape, Box):
        return shape.x_min_m, shape.y_min_m, shape.x_max_m, shape.y_max_m
    r = shape.radius_m
    return shape.x_m - r, shape.y_m - r, shape.x_m + r, shape.y_m + r


def _describe(scenario: Scenario, shape: Box | Circle) -> str:
    for i, known in enumerate(scenario.known):
        if known is shape:
            return f"known[{i}] {shape.label()}"
    for i, item in enumerate(scenario.unexpected):
        if item.shape is shape:
            return f"unexpected[{i}] {shape.label()}"
    return shape.label()


# ----------------------------------------------------------------------------------------------
# Loading and overrides.


def builtin_names() -> list[str]:
    """Names of the scenarios that ship with the package, sorted."""
    return builtin_files("scenarios")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Loads a built-in scenario by name or a user's TOML file by path.

    Args:
        name_or_path: ``paper-s1`` (see :func:`builtin_names`) or a path to a ``.toml`` file.

    Raises:
        ScenarioError: An unknown name, an unreadable file, invalid TOML or an invalid key.
    """
    data, source, _ = read_toml(name_or_path, "scenarios", "scenario", ScenarioError)
    return parse_scenario(data, source)


@functools.cache
def override_keys() -> tuple[str, ...]:
    """Every key ``--set`` and a study's axes accept: ``section.key`` (``navigator.speed``),
    nested groups included (``navigator.<group>.<field>``), plus ``goal.tolerance``."""
    keys = [
        f"{section}.{leaf.dotted}"
        for section, cls in SECTIONS.items()
        for leaf in fields.leaves(cls)
    ]
    return (*keys, *_switch_keys(), "goal.tolerance")


@functools.cache
def _switch_keys() -> dict[str, str]:
    """``navigator.shield`` -> ``navigator.shield.enabled``: a group's on/off as one key."""
    return {
        ".".join((section, *path)): ".".join((section, *path, fields.SWITCH))
        for section, cls in SECTIONS.items()
        for path in fields.switches(cls)
    }


def unknown_key(key: str, extra: Sequence[str] = ()) -> str:
    """``unknown key (expected one of: ...)``, listing the override keys nearest to ``key``.

    Args:
        key: The unknown dotted key.
        extra: Further keys the caller accepts (a study's shorthands).
    """
    known = (*extra, *override_keys())
    parts = key.split(".")
    for depth in range(len(parts) - 1, 0, -1):
        prefix = ".".join(parts[:depth]) + "."
        near = [k for k in known if k.startswith(prefix)]
        if near:
            return f"unknown key (expected one of: {', '.join(near)})"
    sections = sorted({k.split(".")[0] + (".*" if "." in k else "") for k in known})
    return f"unknown key (expected one of: {', '.join(sections)})"


def parse_override(text: str) -> tuple[str, Any]:
    """Parses ``section.key=value`` (the value in TOML syntax; bare words are strings).

    Raises:
        ScenarioError: When the text has no ``=`` or names an unknown key.
    """
    if "=" not in text:
        raise ScenarioError(f"--set {text}: expected section.key=value")
    key, raw = (part.strip() for part in text.split("=", 1))
    if key not in override_keys():
        raise ScenarioError(f"--set {key}: {unknown_key(key)}")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def apply_overrides(scenario: Scenario, overrides: Mapping[str, Any]) -> Scenario:
    """Returns the scenario with ``section.key`` values replaced and revalidated.

    Args:
        scenario: The scenario to change.
        overrides: ``{"navigator.speed": 0.2, "physics.friction": 0.5}``, in file-key names
            (nested groups as ``navigator.<group>.<field>``).

    Raises:
        ScenarioError: For an unknown key or a value the file format would reject.
    """
    data = to_toml_data(scenario)
    for key, value in overrides.items():
        if key not in override_keys():
            raise ScenarioError(f"--set {key}: {unknown_key(key)}")
        full = _switch_keys().get(key, key)
        fields.set_path(data, tuple(full.split(".")), value)
    return parse_scenario(data, f"{scenario.source} (with --set)")


def to_toml_data(scenario: Scenario) -> dict[str, Any]:
    """The scenario as plain TOML-shaped data (the inverse of :func:`parse_scenario`)."""

    def shape_entry(shape: Box | Circle) -> dict[str, Any]:
        entry: dict[str, Any]
        if isinstance(shape, Box):
            entry = {"box": [shape.x_min_m, shape.y_min_m, shape.x_max_m, shape.y_max_m]}
        else:
            entry = {"circle": [shape.x_m, shape.y_m, shape.radius_m]}
        if shape.name:
            entry["name"] = shape.name
        return entry

    unexpected = []
    for item in scenario.unexpected:
        entry = shape_entry(item.shape)
        if item.moving is not None:
            entry["moving"] = {
                "path": [list(p) for p in item.moving.path_m],
                "speed": item.moving.speed_mps,
            }
            if item.moving.pause_s:
                entry["moving"]["pause_s"] = item.moving.pause_s
        unexpected.append(entry)
    data = {
        "name": scenario.name,
        "description": scenario.description,
        "arena": {"size": list(scenario.arena_size_m)},
        "known": [shape_entry(s) for s in scenario.known],
        "unexpected": unexpected,
        "start": {"pose": list(scenario.start_pose)},
        "goal": {"position": list(scenario.goal_xy_m), "tolerance": scenario.goal_tolerance_m},
        **{key: fields.dump(getattr(scenario, key)) for key in SECTIONS},
    }
    if scenario.meta:  # only when present: the digests of scenarios without one stay as they were
        data["meta"] = {k: list(v) if isinstance(v, tuple) else v for k, v in scenario.meta}
    return data
