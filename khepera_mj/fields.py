"""One field table for the TOML formats, generated from frozen dataclasses.

A settings table of a scenario (``[planner]``, ``[navigator]``, ``[physics]``,
``[disturbances]``) is a frozen dataclass; each of its fields is one key of the table and one
``--set`` override. A field whose type is itself a frozen dataclass is a nested table
(``[navigator.yield]``, ``--set navigator.yield.wait_s=3``), to any depth. Adding a field to the
dataclass adds the key, its type check, its range check, its override and its place in
:func:`dump`: one edit.

The file key is the attribute name without a trailing ``_`` (``yield_`` is ``yield``), unless
the field's :func:`setting` gives another (``speed_mps`` is written ``speed``). Types come from
the annotations: ``float`` (an int is accepted), ``int``, ``bool``, ``str``, ``tuple[float,
...]``, ``X | None`` (TOML has no null: the key is left out for ``None``) and nested dataclasses.
Bounds and choices come from :func:`setting`; the dataclass's own ``__post_init__`` checks the
rest, and a ``ValueError`` it raises that starts with a field's name (``field: ...`` or
``Class.field: ...``) is reported under that field's key. A group with a ``bool`` field
``enabled`` may be written as a bare ``true``/``false`` (``shield = false``). Every error is one
line naming the location, the key and what was expected.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any

from khepera_mj.errors import UserInputError
from planners import validation

_META = "khepera_mj.setting"
SWITCH = "enabled"


@dataclasses.dataclass(frozen=True)
class Rule:
    """How one dataclass field appears in a file (see :func:`setting`)."""

    key: str | None = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    choices: tuple[str, ...] | None = None
    check: Callable[[Any, str], Any] | None = None
    note: str = ""
    inline: bool = False


def setting(
    default: Any,
    *,
    key: str | None = None,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    choices: tuple[str, ...] | None = None,
    check: Callable[[Any, str], Any] | None = None,
    note: str = "",
    inline: bool = False,
) -> Any:
    """A dataclass field with its file key and its checks.

    Args:
        default: The default value.
        key: The key in the file (default: the attribute name without a trailing ``_``).
        low: Smallest allowed value (numbers), inclusive unless ``low_open``.
        high: Largest allowed value (numbers), inclusive.
        low_open: ``low`` itself is not allowed (``> low``).
        choices: The allowed strings.
        check: ``check(value, where)`` returns the value to store or raises a
            :class:`~khepera_mj.errors.UserInputError` whose message is the whole line.
        note: Appended to a range error in parentheses (``the Khepera's top speed``).
        inline: For a nested dataclass: its fields are keys of this table itself, not of a
            table of its own (a parameter object whose groups are ``[navigator.<group>]``).
    """
    rule = Rule(key, low, high, low_open, choices, check, note, inline)
    return dataclasses.field(default=default, metadata={_META: rule})


@dataclasses.dataclass(frozen=True)
class Leaf:
    """One key of the table: where it is in the file and in the dataclasses.

    Attributes:
        keys: File keys from the section down (``("yield", "wait_s")``).
        attrs: Attribute names from the section's dataclass down.
        kind: The annotated type.
        rule: Its bounds and choices.
    """

    keys: tuple[str, ...]
    attrs: tuple[str, ...]
    kind: Any
    rule: Rule

    @property
    def dotted(self) -> str:
        """The key as written in ``--set`` after the section (``yield.wait_s``)."""
        return ".".join(self.keys)


def _rule(field: dataclasses.Field) -> Rule:
    return field.metadata.get(_META) or Rule()


def _key(field: dataclasses.Field) -> str:
    return _rule(field).key or field.name.rstrip("_")


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _members(cls: type) -> list[tuple[str, dataclasses.Field, Any]]:
    """(file key, field, type) of every field of ``cls``, inline groups expanded in place."""
    out = []
    for field in dataclasses.fields(cls):
        if not field.init:
            continue
        kind = _hints(cls)[field.name]
        out.append((_key(field), field, kind))
    return out


def _is_group(kind: Any) -> bool:
    return isinstance(kind, type) and dataclasses.is_dataclass(kind)


@functools.cache
def leaves(cls: type) -> tuple[Leaf, ...]:
    """Every key of a section's dataclass, nested groups included, in declaration order."""
    out: list[Leaf] = []
    for key, field, kind in _members(cls):
        rule = _rule(field)
        if _is_group(kind):
            prefix = () if rule.inline else (key,)
            for leaf in leaves(kind):
                out.append(
                    Leaf((*prefix, *leaf.keys), (field.name, *leaf.attrs), leaf.kind, leaf.rule)
                )
        else:
            out.append(Leaf((key,), (field.name,), kind, rule))
    return tuple(out)


def _table_keys(cls: type) -> dict[str, tuple[dataclasses.Field, Any]]:
    """File key -> (field, type) of one table level, inline groups' fields merged in."""
    out: dict[str, tuple[dataclasses.Field, Any]] = {}
    for key, field, kind in _members(cls):
        if _is_group(kind) and _rule(field).inline:
            for inner, pair in _table_keys(kind).items():
                out[inner] = pair
        else:
            out[key] = (field, kind)
    return out


def fail(where: str, expected: str, got: Any) -> UserInputError:
    """``where: expected EXPECTED, got GOT`` as an error (the caller picks the type)."""
    return validation.expected(where, expected, got, UserInputError)


def check_keys(table: Mapping[str, Any], where: str, allowed: Any) -> None:
    """Raises for the first key of ``table`` not in ``allowed``, listing the allowed ones."""
    allowed = tuple(allowed)
    for key in table:
        if key not in allowed:
            place = f"{where}.{key}" if where and not where.endswith(": ") else f"{where}{key}"
            raise UserInputError(f"{place}: unknown key (expected one of: {', '.join(allowed)})")


def parse(cls: type, table: Any, where: str) -> Any:
    """Builds ``cls`` from a TOML table, checking every key and value.

    Args:
        cls: The section's frozen dataclass.
        table: The parsed TOML table (a mapping).
        where: The location for messages (``file.toml: navigator``).

    Raises:
        UserInputError: One line: ``where.key: expected ..., got ...`` or an unknown key.
    """
    if not isinstance(table, dict):
        raise fail(where, "a table", table)
    return _build(cls, table, where, set(table))


def _build(cls: type, table: Mapping[str, Any], where: str, unused: set[str]) -> Any:
    level = _table_keys(cls)
    check_keys({k: None for k in unused if k not in level}, where, level)
    values: dict[str, Any] = {}
    for key, field, kind in _members(cls):
        rule = _rule(field)
        if _is_group(kind) and rule.inline:
            values[field.name] = _build(kind, table, where, set())
            continue
        if key not in table:
            continue
        unused.discard(key)
        value = table[key]
        if _is_group(kind):
            if isinstance(value, bool) and _switch(kind):
                value = {SWITCH: value}  # ``replan = false`` for ``replan.enabled = false``
            values[field.name] = parse(kind, value, f"{where}.{key}")
        else:
            values[field.name] = _value(value, kind, rule, f"{where}.{key}")
    try:
        return cls(**values)
    except ValueError as err:
        raise _located(err, cls, where) from None


def _switch(cls: type) -> bool:
    """A group with a ``bool`` field ``enabled`` may be written as a bare true/false."""
    return _hints(cls).get(SWITCH) is bool


def switches(cls: type) -> tuple[tuple[str, ...], ...]:
    """File-key paths of the groups (at any depth) that a bare true/false switches."""
    out: list[tuple[str, ...]] = []
    for key, field, kind in _members(cls):
        if _is_group(kind):
            prefix = () if _rule(field).inline else (key,)
            if prefix and _switch(kind):
                out.append(prefix)
            out.extend((*prefix, *inner) for inner in switches(kind))
    return tuple(out)


def _located(err: ValueError, cls: type, where: str) -> UserInputError:
    """The dataclass's own ``ValueError`` under the key it names (``field: ...`` or
    ``Class.field: ...``), else under the table."""
    if isinstance(err, UserInputError):
        return err
    message = " ".join(str(err).split())
    for key, field, _ in _members(cls):
        for prefix in (f"{field.name}: ", f"{cls.__name__}.{field.name}: "):
            if message.startswith(prefix):
                return UserInputError(f"{where}.{key}: {message[len(prefix) :]}")
    return UserInputError(f"{where}: {message}")


def _value(value: Any, kind: Any, rule: Rule, where: str) -> Any:
    origin = typing.get_origin(kind)
    if origin in (types.UnionType, typing.Union):
        inner = [a for a in typing.get_args(kind) if a is not type(None)]
        if len(inner) == 1:
            return _value(value, inner[0], rule, where)
    if origin is tuple:
        args = typing.get_args(kind)
        item = args[0]
        if not isinstance(value, list) or (args[-1] is not Ellipsis and len(value) != len(args)):
            count = "" if args[-1] is Ellipsis else f"{len(args)} "
            raise fail(where, f"a list of {count}values", value)
        return tuple(_value(v, item, Rule(), f"{where}[{i}]") for i, v in enumerate(value))
    if kind is bool:
        if not isinstance(value, bool):
            raise fail(where, "true or false", value)
        return value
    if kind is str:
        if not isinstance(value, str):
            raise fail(where, "a string", value)
        if rule.choices is not None and value not in rule.choices:
            raise fail(where, "one of " + " | ".join(repr(c) for c in rule.choices), value)
        return rule.check(value, where) if rule.check else value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail(where, "an integer", value)
        _bounds(value, rule, where, "an integer")
        return value
    if kind is float:
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise fail(where, "a finite number", value)
        _bounds(value, rule, where, "a number")
        return float(value)
    raise TypeError(f"{where}: no file form for the type {kind!r}")  # a table definition bug


def _bounds(value: float, rule: Rule, where: str, noun: str) -> None:
    low, high = rule.low, rule.high
    too_low = low is not None and (value <= low if rule.low_open else value < low)
    too_high = high is not None and value > high
    if not (too_low or too_high):
        return
    if low is not None and high is not None:
        text = f"{noun} in {'(' if rule.low_open else '['}{low:g}, {high:g}]"
    elif low is not None:
        text = f"{noun} {'>' if rule.low_open else '>='} {low:g}"
    else:
        text = f"{noun} <= {high:g}"
    if rule.note:
        text += f" ({rule.note})"
    raise fail(where, text, value)


def dump(instance: Any) -> dict[str, Any]:
    """A section's dataclass as TOML-shaped data (the inverse of :func:`parse`)."""
    out: dict[str, Any] = {}
    for key, field, kind in _members(type(instance)):
        value = getattr(instance, field.name)
        if _is_group(kind):
            if _rule(field).inline:
                out.update(dump(value))
            else:
                out[key] = dump(value)
        elif value is None:
            continue  # TOML has no null; leaving the key out gives the default back
        elif isinstance(value, tuple):
            out[key] = list(value)
        else:
            out[key] = value
    return out


def set_path(data: dict[str, Any], keys: tuple[str, ...], value: Any) -> None:
    """Sets ``data[k0][k1]...[kn] = value``, creating the tables on the way."""
    for key in keys[:-1]:
        inner = data.get(key)
        if not isinstance(inner, dict):
            inner = data[key] = {}
        data = inner
    data[keys[-1]] = value
