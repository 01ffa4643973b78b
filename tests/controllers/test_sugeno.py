"""Tests of the Takagi-Sugeno engine: membership shapes, inference, fallback, batch == scalar."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.avoider import FuzzyAvoiderParams, tables_iii_iv_system
from controllers.fuzzy_tracker import FuzzyTrackerParams, table_i_system
from controllers.sugeno import LeftShoulder, RightShoulder, SugenoSystem, Trapezoid, Triangle
from controllers.wall_follower import WallFollowerParams, table_ii_system


def test_membership_shapes():
    t = Triangle(0.0, 1.0, 3.0)
    assert [t(x) for x in (-1.0, 0.0, 0.5, 1.0, 2.0, 3.0, 4.0)] == [0, 0, 0.5, 1, 0.5, 0, 0]
    assert t.peak == 1.0
    z = Trapezoid(0.0, 1.0, 2.0, 4.0)
    assert [z(x) for x in (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)] == [0, 0.5, 1, 1, 1, 0.5, 0]
    assert z.peak == 1.5
    left = LeftShoulder(1.0, 2.0)
    assert [left(x) for x in (-math.inf, 1.0, 1.5, 2.0, math.inf)] == [1, 1, 0.5, 0, 0]
    assert left.peak == 1.0
    right = RightShoulder(1.0, 2.0)
    assert [right(x) for x in (-math.inf, 1.0, 1.5, 2.0, math.inf)] == [0, 0, 0.5, 1, 1]
    assert right.peak == 2.0


@pytest.mark.parametrize(
    "mf",
    [
        Triangle(-1.0, 0.2, 0.5),
        Trapezoid(-2.0, -1.0, 0.0, 3.0),
        LeftShoulder(0.1, 0.4),
        RightShoulder(-0.3, 0.0),
    ],
)
def test_vectorised_membership_matches_scalar(mf):
    x = np.concatenate([np.random.default_rng(7).uniform(-3, 3, 500), [-np.inf, np.inf, mf.peak]])
    vec = mf(x)
    assert vec.shape == x.shape
    assert np.array_equal(vec, [mf.scalar(float(v)) for v in x])
    assert mf(mf.peak) == 1.0


@pytest.mark.parametrize(
    ("cls", "args"),
    [
        (Triangle, (0, 0, 1)),
        (Triangle, (0, 2, 1)),
        (Trapezoid, (0, 1, 0.5, 2)),
        (LeftShoulder, (1, 1)),
        (RightShoulder, (2, 1)),
        (Triangle, (0, math.nan, 1)),
    ],
)
def test_membership_validation(cls, args):
    with pytest.raises(ValueError):
        cls(*args)


def _one_input_system(**kw):
    return SugenoSystem(
        {"x": {"Low": LeftShoulder(0.0, 1.0), "High": RightShoulder(0.0, 1.0)}},
        {"y": {("Low",): "lo", ("High",): "hi"}},
        {"y": {"lo": 2.0, "hi": 12.0}},
        **kw,
    )


def test_weighted_mean_of_a_strong_partition_is_linear():
    sys1 = _one_input_system()
    for x in np.linspace(-1.0, 2.0, 31):
        expected = 2.0 + 10.0 * min(max(x, 0.0), 1.0)
        assert sys1.evaluate(x)["y"] == pytest.approx(expected, abs=1e-12)


def test_two_inputs_min_and_prod_exact_values():
    inputs = {
        "a": {"N": LeftShoulder(0.0, 1.0), "P": RightShoulder(0.0, 1.0)},
        "b": {"N": LeftShoulder(0.0, 1.0), "P": RightShoulder(0.0, 1.0)},
    }
    table = {"y": [["Z", "S"], ["S", "B"]]}
    values = {"y": {"Z": 0.0, "S": 1.0, "B": 4.0}}
    a, b = 0.25, 0.5
    mu = {"N": (0.75, 0.5), "P": (0.25, 0.5)}
    cells = {("N", "N"): 0.0, ("N", "P"): 1.0, ("P", "N"): 1.0, ("P", "P"): 4.0}
    for op, conj in (("min", min), ("prod", lambda p, q: p * q)):
        w = {k: conj(mu[k[0]][0], mu[k[1]][1]) for k in cells}
        expected = sum(w[k] * cells[k] for k in cells) / sum(w.values())
        system = SugenoSystem(inputs, table, values, and_op=op)
        assert system.evaluate(a, b)["y"] == pytest.approx(expected, abs=1e-15)
        assert system.evaluate_batch([a], [b])["y"][0] == pytest.approx(expected, abs=1e-15)


def test_negated_consequent_and_sparse_table():
    inputs = {"x": {"A": Triangle(0, 1, 2), "B": Triangle(1, 2, 3)}}
    system = SugenoSystem(
        inputs,
        {"u": ["-S", "S"], "v": {("B",): "K"}},
        {"u": {"S": 3.0}, "v": {"K": 5.0}},
    )
    assert system.evaluate(1.0) == {"u": -3.0, "v": 0.0}  # v: no rule fires -> fallback 0
    assert system.evaluate(1.5)["u"] == pytest.approx(0.0)
    assert system.evaluate(1.5)["v"] == pytest.approx(5.0)  # only rule B fires for v
    assert system.consequent_value("u", ("A",)) == -3.0


def test_no_rule_fires_gives_the_fallback():
    inputs = {"x": {"A": Triangle(0, 1, 2), "B": Triangle(3, 4, 5)}}
    system = SugenoSystem(
        inputs,
        {"y": {("A",): "a", ("B",): "b"}},
        {"y": {"a": 1.0, "b": 2.0}},
        fallback={"y": -7.0},
    )
    assert system.evaluate(2.5) == {"y": -7.0}
    assert system.evaluate(1.0) == {"y": 1.0}
    out = system.evaluate_batch(np.array([2.5, 1.0, 4.0, 10.0]))["y"]
    assert np.array_equal(out, [-7.0, 1.0, 2.0, -7.0])


def test_nested_table_validation():
    inputs = {
        "a": {"N": LeftShoulder(0, 1), "P": RightShoulder(0, 1)},
        "b": {"N": LeftShoulder(0, 1), "P": RightShoulder(0, 1)},
    }
    vals = {"y": {"Z": 0.0}}
    with pytest.raises(ValueError, match="needs 2 entries"):
        SugenoSystem(inputs, {"y": [["Z", "Z"]]}, vals)
    with pytest.raises(ValueError, match="no singleton"):
        SugenoSystem(inputs, {"y": [["Z", "Z"], ["Z", "Q"]]}, vals)
    with pytest.raises(ValueError, match="unknown term"):
        SugenoSystem(inputs, {"y": {("N", "X"): "Z"}}, vals)
    with pytest.raises(ValueError, match="and_op"):
        SugenoSystem(inputs, {"y": [["Z", "Z"], ["Z", "Z"]]}, vals, and_op="max")
    system = SugenoSystem(inputs, {"y": [["Z", "Z"], ["Z", "Z"]]}, vals)
    with pytest.raises(ValueError, match="NaN"):
        system.evaluate(math.nan, 0.0)
    with pytest.raises(ValueError, match="NaN"):
        system.evaluate_batch([0.0, math.nan], 0.0)


def _controller_systems(and_op):
    return {
        "table I": (
            table_i_system(FuzzyTrackerParams(and_op=and_op)),
            [(-0.01, 0.08), (-3.3, 3.3)],
        ),
        "table II": (
            table_ii_system(WallFollowerParams(and_op=and_op)),
            [(0.0, 0.25), (0.0, 0.15)],
        ),
        "tables III/IV": (
            tables_iii_iv_system(FuzzyAvoiderParams(and_op=and_op)),
            [(0.05, 0.4), (-3.3, 3.3)],
        ),
    }


@pytest.mark.parametrize("and_op", ["min", "prod"])
def test_batch_equals_scalar_on_the_controllers_rule_bases(and_op):
    rng = np.random.default_rng(11)
    for system, ranges in _controller_systems(and_op).values():
        xs = [rng.uniform(lo, hi, 2000) for lo, hi in ranges]
        batch = system.evaluate_batch(*xs)
        for i in range(len(xs[0])):
            scalar = system.evaluate(*(x[i] for x in xs))
            for name in system.output_names:
                assert batch[name][i] == pytest.approx(scalar[name], abs=1e-14)
    # Broadcasting keeps the input shape.
    system = _controller_systems(and_op)["table I"][0]
    out = system.evaluate_batch(np.full((3, 4), 0.02), 0.1)
    assert out["v"].shape == (3, 4)


@pytest.mark.parametrize("and_op", ["min", "prod"])
def test_three_inputs_and_sparse_tables_match_a_direct_computation(and_op):
    terms = {
        "N": LeftShoulder(-1.0, 1.0),
        "Z": Triangle(-1.0, 0.0, 1.0),
        "P": RightShoulder(-1.0, 1.0),
    }
    inputs = {"a": terms, "b": terms, "c": terms}
    labels = ("N", "Z", "P")
    rng = np.random.default_rng(12)
    values = {f"c{k}": float(v) for k, v in enumerate(rng.uniform(-1, 1, 27))}
    dense = {}
    sparse = {}
    for k, key in enumerate((x, y, z) for x in labels for y in labels for z in labels):
        dense[key] = f"c{k}"
        if k % 3:
            sparse[key] = f"c{k}"
    system = SugenoSystem(
        inputs, {"y": dense, "s": sparse}, {"y": values, "s": values}, and_op=and_op
    )
    conj = min if and_op == "min" else (lambda *m: float(np.prod(m)))
    xs = rng.uniform(-1.5, 1.5, (300, 3))
    batch = system.evaluate_batch(xs[:, 0], xs[:, 1], xs[:, 2])
    for n, x in enumerate(xs):
        out = system.evaluate(*x)
        for name, table in (("y", dense), ("s", sparse)):
            num = den = 0.0
            for key, label in table.items():
                w = conj(*(terms[t](float(v)) for t, v in zip(key, x, strict=True)))
                num += w * values[label]
                den += w
            expected = num / den if den > 0.0 else 0.0
            assert out[name] == pytest.approx(expected, abs=1e-12)
            assert batch[name][n] == pytest.approx(expected, abs=1e-12)
