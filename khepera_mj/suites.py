"""Suites: studies over a family of generated worlds instead of one fixed scenario.

A study's ``scenario`` may be a table naming a generator instead of a scenario::

    [scenario]
    generate = "clutter"         # maze | clutter | rooms (see khepera_mj.worlds)
    worlds = 100                 # the map seeds: a count (0..99) or a list [3, 7, 11]
    density = [0.1, 0.2, 0.3]    # a list sweeps an option (for a pair option: a list of pairs)
    unexpected = 2               # a single value fixes it

The map seed and every swept option are axes of the study (``generate.seed``,
``generate.density`` in the rows), outermost, before the study's own ``[axes]`` and the
episode seeds. Each episode generates its world in the worker that runs it (a world takes about
a second to draw, plan and measure, against tens of seconds to simulate), so a study of
hundreds of worlds starts at once; its ``config_sha`` digests the generator, the options, the
map seed and the overrides, and the package digest (``code_sha``) of every row tells worlds drawn
by another version of the generator apart. Each row carries the world's ``[meta]`` table
(generator, options and difficulty metrics) under ``meta``.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from typing import Any

from khepera_mj.scenario import Scenario, apply_overrides, parse_scenario
from khepera_mj.study import Episode, StudyError, _key_text, row_header
from khepera_mj.worlds import OPTIONS, GenerateError, generate_world, validate

_PAIR_KINDS = ("pair", "count pair")


@dataclasses.dataclass(frozen=True)
class WorldFamily:
    """A generator, its map seeds and its options, some of them swept.

    Attributes:
        kind: ``maze``, ``clutter`` or ``rooms``.
        worlds: The map seeds.
        fixed: ``(option, value)`` pairs of the options given one value.
        axes: ``(option, values)`` pairs of the swept options, in file order.
        source: The study file, for messages.
    """

    kind: str
    worlds: tuple[int, ...]
    fixed: tuple[tuple[str, Any], ...]
    axes: tuple[tuple[str, tuple[Any, ...]], ...]
    source: str

    @property
    def size(self) -> int:
        """Number of worlds: map seeds times the product of the swept options' lengths."""
        return len(self.worlds) * math.prod(len(v) for _, v in self.axes)

    def points(self) -> list[tuple[dict[str, Any], dict[str, Any], int]]:
        """Every world: its row columns (``generate.*``), its options and its map seed."""
        out = []
        names = [name for name, _ in self.axes]
        for values in itertools.product(*(v for _, v in self.axes)):
            chosen = dict(zip(names, values, strict=True))
            options = {**dict(self.fixed), **chosen}
            for seed in self.worlds:
                columns = {f"generate.{k}": _plain(v) for k, v in chosen.items()}
                columns["generate.seed"] = seed
                out.append((columns, options, seed))
        return out

    def first_world(self) -> Scenario:
        """The first world of the family (used to check a study's overrides)."""
        _, options, seed = self.points()[0]
        try:
            return world(self.kind, seed, _freeze(options))
        except GenerateError as err:
            raise StudyError(f"{self.source}: scenario: {err}") from None


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def _freeze(options: Mapping[str, Any]) -> str:
    return json.dumps({k: _plain(v) for k, v in options.items()}, sort_keys=True)


@functools.lru_cache(maxsize=8)
def world(kind: str, seed: int, options_json: str) -> Scenario:
    """A generated world, cached: consecutive episodes of one world draw it once."""
    return generate_world(kind, seed, json.loads(options_json))


def parse_family(table: Mapping[str, Any], src: str) -> WorldFamily:
    """The ``scenario = { generate = ... }`` table of a study (see the module docstring).

    Raises:
        StudyError: One line naming the file, the key and what was expected.
    """
    where = f"{src}: scenario"
    if "generate" not in table:
        raise StudyError(f"{where}.generate: missing (a table scenario names a generator)")
    kind = table["generate"]
    if "worlds" not in table:
        raise StudyError(f"{where}.worlds: missing (a count of map seeds or a list of them)")
    worlds = _worlds(table["worlds"], f"{where}.worlds")
    fixed: dict[str, Any] = {}
    axes: list[tuple[str, tuple[Any, ...]]] = []
    for name, value in table.items():
        if name in ("generate", "worlds"):
            continue
        option = OPTIONS.get(name)
        pair = option is not None and option.kind_of_value in _PAIR_KINDS
        swept = isinstance(value, list) and (
            not pair or (bool(value) and all(isinstance(v, list) for v in value))
        )
        if swept:
            if not value:
                raise StudyError(f"{where}.{name}: expected a non-empty list of values")
            axes.append((name, tuple(tuple(v) if isinstance(v, list) else v for v in value)))
        else:
            fixed[name] = tuple(value) if isinstance(value, list) else value
    try:
        validate(kind, fixed | {n: v[0] for n, v in axes}, where)
        for name, values in axes:
            for i, value in enumerate(values):
                validate(kind, fixed | {n: v[0] for n, v in axes} | {name: value}, where)
                if values.index(value) != i:
                    raise StudyError(f"{where}.{name}[{i}]: {value!r} appears twice")
    except GenerateError as err:
        raise StudyError(str(err)) from None
    return WorldFamily(kind, worlds, tuple(fixed.items()), tuple(axes), src)


def _worlds(value: Any, where: str) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool) and value >= 1:
        return tuple(range(value))
    integers = isinstance(value, list) and all(
        isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in value
    )
    if integers and value and len(set(value)) == len(value):
        return tuple(value)
    raise StudyError(
        f"{where}: expected a count >= 1 or a list of distinct integers >= 0, got {value!r}"
    )


@dataclasses.dataclass(frozen=True, eq=False)
class GeneratedEpisode(Episode):
    """An episode on a generated world: the worker draws the world, then applies overrides.

    ``scenario_data`` holds the generator (``generate``), the map seed, the options and the
    overrides rather than the world, which the worker generates (see the module docstring).
    """

    columns: dict[str, Any] = dataclasses.field(default_factory=dict)
    template: dict[str, Any] = dataclasses.field(default_factory=dict)

    def scenario(self) -> Scenario:
        """The episode's world with the study's overrides applied."""
        data = self.scenario_data
        base = world(data["generate"], data["map_seed"], _freeze(data["options"]))
        return apply_overrides(base, data["overrides"]) if data["overrides"] else base

    def header(self) -> dict[str, Any]:
        """The parameter part of this episode's row (before the metrics)."""
        data = self.scenario_data
        return row_header(self, f"{data['generate']}-s{data['map_seed']}", self.template)


def family_episodes(study: Any) -> list[Episode]:
    """Every episode of a study over a family: worlds outermost, then axes, seeds innermost."""
    family: WorldFamily = study.family
    fixed = dict(study.fixed)
    names = [key for key, _ in study.axes]
    first = family.first_world()
    templates: dict[str, dict[str, Any]] = {}
    episodes: list[Episode] = []
    index = 0
    for columns, options, map_seed in family.points():
        for combo in itertools.product(*(values for _, values in study.axes), study.seeds):
            *values, seed = combo
            point = dict(zip(names, values, strict=True))
            overrides = {**fixed, **point}
            signature = json.dumps(overrides, sort_keys=True)
            if signature not in templates:
                from khepera_mj.scenario import to_toml_data

                templates[signature] = to_toml_data(apply_overrides(first, overrides))
            data = {
                "generate": family.kind,
                "map_seed": map_seed,
                "options": {k: _plain(v) for k, v in options.items()},
                "overrides": overrides,
                "navigator": templates[signature]["navigator"],
            }
            shown = {**columns, **point}
            key = ",".join([*(f"{k}={_key_text(v)}" for k, v in shown.items()), f"seed={seed}"])
            # "navigator" follows from the overrides; it is there for the runner's plug-in
            # digest, so it stays out of the configuration digest.
            digested = {k: v for k, v in data.items() if k != "navigator"}
            digest = hashlib.sha256(
                json.dumps({"scenario": digested, "seed": seed}, sort_keys=True).encode()
            ).hexdigest()[:16]
            episodes.append(
                GeneratedEpisode(
                    study=study.name,
                    index=index,
                    key=key,
                    params={**columns, **overrides},
                    seed=seed,
                    config_sha=digest,
                    scenario_data=data,
                    source=f"{family.source} (world {map_seed})",
                    columns=columns,
                    template=templates[signature],
                )
            )
            index += 1
    return episodes


def episode_scenario(episode: Episode) -> Scenario:
    """The scenario an episode runs: generated for a :class:`GeneratedEpisode`, else parsed."""
    if isinstance(episode, GeneratedEpisode):
        return episode.scenario()
    return parse_scenario(episode.scenario_data, episode.source)
