"""Writing a scenario as a scenario file (TOML), byte for byte the same for the same scenario."""

from __future__ import annotations

import json
import math
from typing import Any

from khepera_mj.scenario import Scenario, to_toml_data


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write {value!r} to TOML")
        text = repr(value)
        return text if any(c in text for c in ".eE") else text + ".0"
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string: JSON escapes are TOML escapes
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise ValueError(f"cannot write {type(value).__name__} to TOML")


def scenario_toml(scenario: Scenario, header: str = "") -> str:
    """The scenario as a scenario file (the inverse of :func:`khepera_mj.scenario.parse_scenario`).

    Written by hand because the allowed dependencies hold a TOML reader (tomllib) but no
    writer; the output is fixed by the data alone (key order, number formatting), so the same
    scenario always gives the same text.

    Args:
        scenario: What to write.
        header: Comment lines put first (each prefixed with ``# ``).
    """
    data = to_toml_data(scenario)
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    for key in ("name", "description"):
        lines.append(f"{key} = {_toml_value(data[key])}")
    for key, value in data.items():
        if key in ("name", "description"):
            continue
        if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for entry in value:
                lines += ["", f"[[{key}]]"]
                lines += [f"{k} = {_toml_value(v)}" for k, v in entry.items()]
        elif isinstance(value, dict):
            lines += ["", f"[{key}]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in value.items()]
    return "\n".join(lines) + "\n"
