"""The Sugeno engine against simpful on the three rule bases of the paper (issue item 4)."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.avoider import FuzzyAvoiderParams, tables_iii_iv_system
from controllers.fuzzy_tracker import FuzzyTrackerParams, table_i_system
from controllers.wall_follower import WallFollowerParams, table_ii_system
from tests.controllers._simpful_twin import simpful_evaluate, simpful_twin

pytest.importorskip("simpful")

# Input ranges cover every label and the saturated plateaus beyond them.
CASES = {
    "table I (tracker)": (table_i_system, FuzzyTrackerParams, [(0.0, 0.08), (-3.2, 3.2)]),
    "table II (wall-follower)": (table_ii_system, WallFollowerParams, [(0.0, 0.25), (0.0, 0.15)]),
    "tables III/IV (avoider)": (
        tables_iii_iv_system,
        FuzzyAvoiderParams,
        [(0.05, 0.40), (-3.2, 3.2)],
    ),
}


def _compare(build, params_cls, ranges, and_op, n, seed):
    system = build(params_cls(and_op=and_op))
    twin = simpful_twin(system)
    rng = np.random.default_rng(seed)
    xs = [rng.uniform(lo, hi, n) for lo, hi in ranges]
    ours = system.evaluate_batch(*xs)
    worst = 0.0
    for i in range(n):
        theirs = simpful_evaluate(twin, system, *(x[i] for x in xs))
        scalar = system.evaluate(*(x[i] for x in xs))
        for name in system.output_names:
            worst = max(worst, abs(ours[name][i] - theirs[name]), abs(scalar[name] - theirs[name]))
    return worst


@pytest.mark.parametrize("case", list(CASES))
def test_agrees_with_simpful_on_10000_random_inputs(case):
    build, params_cls, ranges = CASES[case]
    assert _compare(build, params_cls, ranges, "min", 10_000, seed=20) <= 1e-12


@pytest.mark.parametrize("case", list(CASES))
def test_agrees_with_simpful_with_product_and(case):
    build, params_cls, ranges = CASES[case]
    assert _compare(build, params_cls, ranges, "prod", 500, seed=21) <= 1e-12
