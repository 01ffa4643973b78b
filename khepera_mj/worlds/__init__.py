"""Generated worlds (mazes, clutter, rooms) as ordinary scenarios, with difficulty metrics.

- :mod:`~khepera_mj.worlds.options`: the generator options of each kind and their checks;
- :mod:`~khepera_mj.worlds.kinds`: drawing each kind's known obstacles, start and goal;
- :mod:`~khepera_mj.worlds.generator`: :func:`generate_world` (route, unexpected obstacles,
  movers, difficulty metrics, ``[meta]``);
- :mod:`~khepera_mj.worlds.writer`: :func:`scenario_toml`, the scenario as a file.

The ``khepera-mj generate`` command is in :mod:`khepera_mj.generate`.
"""

from khepera_mj.worlds.generator import ATTEMPTS, generate_world
from khepera_mj.worlds.kinds import DIGITS, MIN_GAP_M
from khepera_mj.worlds.options import (
    KINDS,
    OPTIONS,
    PLACEMENTS,
    GenerateError,
    Option,
    check_options,
    options_of,
    validate,
)
from khepera_mj.worlds.writer import scenario_toml

__all__ = [
    "ATTEMPTS",
    "DIGITS",
    "KINDS",
    "MIN_GAP_M",
    "OPTIONS",
    "PLACEMENTS",
    "GenerateError",
    "Option",
    "check_options",
    "generate_world",
    "options_of",
    "scenario_toml",
    "validate",
]
