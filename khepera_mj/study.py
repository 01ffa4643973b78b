"""Study files: the public TOML format of robustness studies, beside the scenario format.

A *study* names a base scenario, the overrides to sweep (``[axes]``), the seeds, and overrides
common to every episode (``[fixed]``); :func:`load_study` validates all of it before anything
runs, and :meth:`Study.episodes` lists the product as self-contained :class:`Episode` values that
any backend (:mod:`khepera_mj.backends`) can run. The keys are the scenario's ``--set`` keys
(:func:`khepera_mj.scenario.override_keys`), nested navigator groups included.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from khepera_mj.errors import UserInputError
from khepera_mj.scenario import (
    Scenario,
    ScenarioError,
    apply_overrides,
    load_scenario,
    override_keys,
    to_toml_data,
    unknown_key,
)
from khepera_mj.toml_files import builtin_files, read_toml
from planners import validation

SHORTHANDS = {"tracker": "navigator.tracker", "avoider": "navigator.avoider"}
_TOP_KEYS = ("name", "description", "scenario", "seeds", "time_limit", "axes", "fixed")
_NAME_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-")


class StudyError(UserInputError):
    """A study file, a results file or a sweep option is wrong; the message is one line."""


@dataclasses.dataclass(frozen=True, eq=False)
class Episode:
    """One episode of a study: what a worker needs to run it and to label its row.

    Attributes:
        study: The study's name.
        index: Position in the study's product order (axes in file order, seeds innermost).
        key: Stable, readable identifier: ``physics.friction=0.05,navigator.tracker=smc,seed=3``.
        params: Every override of this episode (``[fixed]``, ``time_limit`` and the axis
            values), by full ``section.key`` name.
        seed: Seed of the episode's random state (sensor noise, obstacle jitter).
        config_sha: Digest of the fully resolved scenario and seed; a results row whose key
            matches but whose digest does not was run with a different configuration.
        scenario_data: The resolved scenario as TOML-shaped data (self-contained, so that a
            remote worker needs no access to the study's files).
        source: Where the scenario came from, for error messages.
    """

    study: str
    index: int
    key: str
    params: dict[str, Any]
    seed: int
    config_sha: str
    scenario_data: dict[str, Any]
    source: str

    def header(self) -> dict[str, Any]:
        """The parameter part of this episode's row (before the metrics)."""
        return row_header(self, self.scenario_data["name"], self.scenario_data)


def row_header(
    episode: Episode, scenario_name: str, scenario_data: Mapping[str, Any]
) -> dict[str, Any]:
    """The parameter part of a results row: the study's key, the axes' values, the seed, and
    the scenario's name, tracker, avoider, localization and friction (from ``scenario_data``,
    the scenario as a plain mapping)."""
    navigator = scenario_data["navigator"]
    return {
        "study": episode.study,
        "index": episode.index,
        "key": episode.key,
        "config_sha": episode.config_sha,
        **episode.params,
        "seed": episode.seed,
        "scenario": scenario_name,
        "tracker": navigator["tracker"],
        "avoider": navigator["avoider"],
        "localization": navigator["localization"],
        "friction": scenario_data["physics"]["friction"],
    }


@dataclasses.dataclass(frozen=True, eq=False)
class Study:
    """A validated study (see :func:`load_study`).

    Attributes:
        name: Study name; the default results file is ``NAME.jsonl``.
        description: Free text.
        base: The base scenario, before any override.
        fixed: Overrides applied to every episode, including ``physics.time_limit`` when the
            study sets ``time_limit``, in file order.
        axes: ``(key, values)`` pairs in file order; keys are full ``section.key`` names.
        seeds: The episode seeds.
        source: The study file (or ``builtin:NAME``), used in messages.
        family: The generated worlds when the study's scenario names a generator
            (:class:`khepera_mj.suites.WorldFamily`; ``base`` is then its first world), else None.
    """

    name: str
    description: str
    base: Scenario
    fixed: tuple[tuple[str, Any], ...]
    axes: tuple[tuple[str, tuple[Any, ...]], ...]
    seeds: tuple[int, ...]
    source: str
    family: Any = None

    @property
    def size(self) -> int:
        """Number of episodes: the product of the axis lengths times the number of seeds."""
        worlds = self.family.size if self.family is not None else 1
        return worlds * math.prod(len(values) for _, values in self.axes) * len(self.seeds)

    def episodes(self) -> list[Episode]:
        """Every episode of the study, in product order (axes in file order, seeds innermost)."""
        if self.family is not None:
            from khepera_mj.suites import family_episodes

            return family_episodes(self)
        fixed = dict(self.fixed)
        names = [key for key, _ in self.axes]
        episodes = []
        combos = itertools.product(*(values for _, values in self.axes), self.seeds)
        for index, combo in enumerate(combos):
            *values, seed = combo
            point = dict(zip(names, values, strict=True))
            params = {**fixed, **point}
            resolved = apply_overrides(self.base, params)
            data = to_toml_data(resolved)
            key = ",".join([*(f"{k}={_key_text(v)}" for k, v in point.items()), f"seed={seed}"])
            digest = hashlib.sha256(
                json.dumps({"scenario": data, "seed": seed}, sort_keys=True).encode()
            ).hexdigest()[:16]
            episodes.append(
                Episode(
                    study=self.name,
                    index=index,
                    key=key,
                    params=params,
                    seed=seed,
                    config_sha=digest,
                    scenario_data=data,
                    source=resolved.source,
                )
            )
        return episodes


def _key_text(value: Any) -> str:
    if isinstance(value, str):
        return value
    return json.dumps(value)


def builtin_studies() -> list[str]:
    """Names of the studies that ship with the package, sorted."""
    return builtin_files("studies")


def load_study(name_or_path: str | Path) -> Study:
    """Loads and validates a study: a built-in name (``slip-s1``) or a path to a TOML file.

    The format::

        name = "slip-s1"                  # required; letters, digits, '.', '_', '-'
        description = "..."               # optional
        scenario = "paper-s1"             # required: a built-in scenario or a path relative
                                          # to the study file
        seeds = 10                        # required: a count (seeds 0..9) or a list [0, 5, 7]
        time_limit = 90.0                 # optional: physics.time_limit (s) of every episode

        [axes]                            # swept: the full product of the lists
        tracker = ["smc", "fuzzy"]        # shorthands: tracker, avoider (navigator.*)
        physics.friction = [1.0, 0.2]     # any override key: section.key (quoted or dotted)

        [fixed]                           # optional: applied to every episode
        disturbances.obstacle_jitter = 0.1

    Every key and every value is checked before anything runs: each axis value and each fixed
    value is applied to the base scenario, so a value the scenario format rejects is reported
    here.

    Raises:
        StudyError: One line naming the file, the key and the expected value.
    """
    data, source, base_dir = read_toml(name_or_path, "studies", "study", StudyError)
    return parse_study(data, source, base_dir)


def parse_study(data: Mapping[str, Any], source: str, base_dir: Path | None = None) -> Study:
    """Builds a :class:`Study` from parsed TOML, validating every key (see :func:`load_study`).

    Args:
        data: The TOML document.
        source: The file name used in messages.
        base_dir: Directory that a relative ``scenario`` path is relative to (``None``: the
            current directory).

    Raises:
        StudyError: One line naming ``source``, the key and the expected value.
    """
    src = source
    for key in data:
        if key not in _TOP_KEYS:
            raise StudyError(f"{src}: {key}: unknown key (expected one of: {', '.join(_TOP_KEYS)})")
    for key in ("name", "scenario", "seeds"):
        if key not in data:
            raise StudyError(f"{src}: {key}: missing (required)")
    name = data["name"]
    if not isinstance(name, str) or not name or not set(name) <= _NAME_CHARS:
        raise StudyError(
            f"{src}: name: expected a non-empty string of letters, digits, '.', '_' or '-', "
            f"got {name!r}"
        )
    description = data.get("description", "")
    if not isinstance(description, str):
        raise StudyError(f"{src}: description: expected a string, got {description!r}")
    family = None
    if isinstance(data["scenario"], dict):
        from khepera_mj.suites import parse_family

        family = parse_family(data["scenario"], src)
        base = family.first_world()
    else:
        base = _base_scenario(data["scenario"], src, base_dir)
    seeds = _seeds(data["seeds"], src)

    fixed: dict[str, Any] = {}
    raw_fixed = data.get("fixed", {})
    if not isinstance(raw_fixed, dict):
        raise StudyError(f"{src}: fixed: expected a table of overrides, got {raw_fixed!r}")
    for key, (shown, value) in _flatten(raw_fixed, f"{src}: fixed").items():
        if isinstance(value, list | dict):
            raise StudyError(f"{src}: fixed.{shown}: expected a single value, got {value!r}")
        fixed[key] = value
        _check_value(base, fixed, key, f"{src}: fixed.{shown}")
    if "time_limit" in data:
        limit = data["time_limit"]
        if "physics.time_limit" in fixed:
            raise StudyError(f"{src}: time_limit: given twice (also as fixed.physics.time_limit)")
        if isinstance(limit, bool) or not isinstance(limit, int | float) or not limit > 0:
            raise StudyError(f"{src}: time_limit: expected a number of seconds > 0, got {limit!r}")
        fixed["physics.time_limit"] = float(limit)
        _check_value(base, fixed, "physics.time_limit", f"{src}: time_limit")

    axes = []
    raw_axes = data.get("axes", {})
    if not isinstance(raw_axes, dict):
        raise StudyError(f"{src}: axes: expected a table of key = [values], got {raw_axes!r}")
    for key, (shown, values) in _flatten(raw_axes, f"{src}: axes").items():
        where = f"{src}: axes.{shown}"
        if key in fixed:
            raise StudyError(f"{where}: also set in [fixed] (or time_limit); set it in one place")
        if not isinstance(values, list) or not values:
            raise StudyError(f"{where}: expected a non-empty list of values, got {values!r}")
        seen = []
        for i, value in enumerate(values):
            if isinstance(value, list | dict):
                raise StudyError(f"{where}[{i}]: expected a single value, got {value!r}")
            same = next((s for s in seen if _same_value(value, s)), _NOTHING)
            if same is not _NOTHING:
                raise validation.expected(
                    f"{where}[{i}]",
                    f"distinct values ({same!r} is already there)",
                    value,
                    StudyError,
                )
            seen.append(value)
            _check_value(base, {**fixed, key: value}, key, f"{where}[{i}]")
        axes.append((key, tuple(values)))
    return Study(
        name=name,
        description=description,
        base=base,
        fixed=tuple(fixed.items()),
        axes=tuple(axes),
        seeds=seeds,
        source=src,
        family=family,
    )


def _base_scenario(value: Any, src: str, base_dir: Path | None) -> Scenario:
    if not isinstance(value, str) or not value:
        raise StudyError(
            f"{src}: scenario: expected a built-in scenario name, a .toml path or a table "
            f"{{ generate = KIND, worlds = N, ... }}, got {value!r}"
        )
    is_path = value.endswith(".toml") or "/" in value
    target: str | Path = value
    if is_path and base_dir is not None and not Path(value).is_absolute():
        target = base_dir / value
    try:
        return load_scenario(target)
    except ScenarioError as err:
        raise StudyError(f"{src}: scenario: {err}") from None


MAX_SEED_COUNT = 1_000_000
"""Most seeds a ``seeds = N`` count may ask for (a million episodes per axis point)."""


_NOTHING = object()


def _same_value(a: Any, b: Any) -> bool:
    """Two axis values that run the same episodes: equal numbers (1 and 1.0) or equal strings
    and booleans (``true`` is not 1)."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return float(a) == float(b)
    return type(a) is type(b) and a == b


def _seeds(value: Any, src: str) -> tuple[int, ...]:
    expected = (
        f"a count in [1, {MAX_SEED_COUNT}] or a non-empty list of distinct integers in "
        f"[0, {validation.SEED_MAX}]"
    )
    if isinstance(value, bool):
        raise validation.expected(f"{src}: seeds", expected, value, StudyError)
    if isinstance(value, int):
        if not 1 <= value <= MAX_SEED_COUNT:
            raise validation.expected(f"{src}: seeds", expected, value, StudyError)
        return tuple(range(value))
    if not isinstance(value, list) or not value:
        raise validation.expected(f"{src}: seeds", expected, value, StudyError)
    for i, seed in enumerate(value):
        if not isinstance(seed, int):  # TOML integers only
            raise validation.expected(f"{src}: seeds[{i}]", "an integer", seed, StudyError)
        validation.seed(f"{src}: seeds[{i}]", seed, error=StudyError)
    if len(set(value)) != len(value):
        raise StudyError(f"{src}: seeds: expected distinct integers, got {value!r}")
    return tuple(value)


def _flatten(table: Mapping[str, Any], where: str) -> dict[str, tuple[str, Any]]:
    """Full ``section.key`` name -> (the key as written, value).

    ``{"physics": {"friction": x}}`` (TOML dotted keys, to any depth) and
    ``{"physics.friction": x}`` alike become ``physics.friction``; ``tracker`` and ``avoider``
    become ``navigator.*``.
    """
    flat: dict[str, Any] = {}

    def walk(prefix: str, inner: Mapping[str, Any]) -> None:
        for key, value in inner.items():
            name = f"{prefix}{key}"
            if isinstance(value, dict):
                walk(f"{name}.", value)
            elif name in flat:
                raise StudyError(f"{where}.{name}: given twice")
            else:
                flat[name] = value

    walk("", table)
    out: dict[str, tuple[str, Any]] = {}
    known = override_keys()
    for key, value in flat.items():
        full = SHORTHANDS.get(key, key)
        if full not in known:
            raise StudyError(f"{where}.{key}: {unknown_key(full, tuple(SHORTHANDS))}")
        if full in out:
            raise StudyError(f"{where}.{key}: given twice (as {out[full][0]} too)")
        out[full] = (key, value)
    return out


def _check_value(base: Scenario, overrides: Mapping[str, Any], key: str, where: str) -> None:
    try:
        apply_overrides(base, overrides)
    except ScenarioError as err:
        message = str(err)
        # Strip the scenario-level location; the study-level one replaces it.
        for prefix in (f"{base.source} (with --set): ", f"{key}: "):
            if message.startswith(prefix):
                message = message[len(prefix) :]
        raise StudyError(f"{where}: {message}") from None
