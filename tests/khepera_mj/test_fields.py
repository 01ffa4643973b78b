"""The field table generated from nested frozen dataclasses (no physics)."""

from __future__ import annotations

import dataclasses

import pytest

from khepera_mj import fields
from khepera_mj.errors import UserInputError
from khepera_mj.fields import setting


@dataclasses.dataclass(frozen=True)
class Yield:
    wait_s: float = 8.0
    passes: int = 2

    def __post_init__(self) -> None:
        if self.passes > 5:
            raise ValueError(f"Yield.passes: expected at most 5, got {self.passes!r}")


@dataclasses.dataclass(frozen=True)
class Replan:
    enabled: bool = True
    cell_m: float = setting(0.04, low=0.0, low_open=True)


@dataclasses.dataclass(frozen=True)
class Groups:
    yield_: Yield = Yield()
    replan: Replan = Replan()


@dataclasses.dataclass(frozen=True)
class Section:
    mode: str = setting("a", choices=("a", "b"))
    speed_mps: float = setting(0.15, key="speed", low=0.0, high=0.8, note="m/s")
    weights: tuple[float, ...] = (1.0, 2.0)
    limit_m: float | None = None
    params: Groups = setting(Groups(), inline=True)


def test_keys_follow_the_dataclasses_nested_groups_included():
    assert [leaf.dotted for leaf in fields.leaves(Section)] == [
        "mode",
        "speed",
        "weights",
        "limit_m",
        "yield.wait_s",
        "yield.passes",
        "replan.enabled",
        "replan.cell_m",
    ]
    assert fields.switches(Section) == (("replan",),)


def test_nested_tables_parse_and_dump_round_trip():
    table = {"speed": 0.2, "yield": {"wait_s": 3}, "replan": {"cell_m": 0.05}, "limit_m": 1}
    parsed = fields.parse(Section, table, "f.toml: navigator")
    assert parsed.speed_mps == 0.2 and parsed.limit_m == 1.0
    assert parsed.params.yield_ == Yield(wait_s=3.0)
    assert isinstance(parsed.params.yield_.wait_s, float)
    assert parsed.params.replan == Replan(cell_m=0.05)
    assert fields.parse(Section, fields.dump(parsed), "x") == parsed
    assert "limit_m" not in fields.dump(Section())  # None is left out: TOML has no null
    assert fields.parse(Section, {"replan": False}, "x").params.replan == Replan(enabled=False)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"sped": 1}, "f: nav.sped: unknown key (expected one of: mode, speed, weights"),
        ({"yield": {"wait": 1}}, "f: nav.yield.wait: unknown key (expected one of: wait_s, "),
        ({"yield": 3}, "f: nav.yield: expected a table, got 3"),
        ({"speed": 0.9}, "f: nav.speed: expected a number in [0, 0.8] (m/s), got 0.9"),
        ({"speed": True}, "f: nav.speed: expected a finite number, got True"),
        ({"mode": "c"}, "f: nav.mode: expected one of 'a' | 'b', got 'c'"),
        ({"weights": [1, "x"]}, "f: nav.weights[1]: expected a finite number, got 'x'"),
        ({"yield": {"passes": 2.5}}, "f: nav.yield.passes: expected an integer, got 2.5"),
        ({"yield": {"passes": 7}}, "f: nav.yield.passes: expected at most 5, got 7"),
        ({"replan": {"cell_m": 0}}, "f: nav.replan.cell_m: expected a number > 0, got 0"),
        ({"replan": {"enabled": "no"}}, "f: nav.replan.enabled: expected true or false"),
    ],
)
def test_a_bad_key_or_value_is_one_line_naming_it(table, message):
    with pytest.raises(UserInputError) as caught:
        fields.parse(Section, table, "f: nav")
    assert "\n" not in str(caught.value)
    assert str(caught.value).startswith(message)


def test_set_path_creates_the_tables_on_the_way():
    data: dict = {"navigator": {"speed": 0.1}}
    fields.set_path(data, ("navigator", "yield", "wait_s"), 3)
    assert data == {"navigator": {"speed": 0.1, "yield": {"wait_s": 3}}}
