"""Build the simpful twin of a ``SugenoSystem`` (test and benchmark use; simpful is test-only)."""

from __future__ import annotations

import contextlib
import io
import re

from controllers.sugeno import LeftShoulder, RightShoulder, SugenoSystem, Trapezoid, Triangle


def _fuzzy_set(mf, term):
    from simpful import FuzzySet, Trapezoidal_MF, Triangular_MF

    if isinstance(mf, Triangle):
        return FuzzySet(function=Triangular_MF(mf.a, mf.b, mf.c), term=term)
    if isinstance(mf, Trapezoid):
        return FuzzySet(function=Trapezoidal_MF(mf.a, mf.b, mf.c, mf.d), term=term)
    if isinstance(mf, LeftShoulder):
        return FuzzySet(points=[[mf.a, 1.0], [mf.b, 0.0]], term=term)
    if isinstance(mf, RightShoulder):
        return FuzzySet(points=[[mf.a, 0.0], [mf.b, 1.0]], term=term)
    raise TypeError(f"no simpful twin for {mf!r}")


def _crisp_name(output: str, label: str) -> str:
    name = f"{output}__{label}".replace("-", "neg_")
    if not re.fullmatch(r"\w+", name):
        raise ValueError(f"cannot name a simpful term after {name!r}")
    return name


def simpful_twin(system: SugenoSystem):
    """A simpful ``FuzzySystem`` with the same variables, terms, rules, singletons and AND.

    Rules are added in the same row-major order as the engine's tables.
    """
    from simpful import FuzzySystem, LinguisticVariable

    fs = FuzzySystem(
        show_banner=False,
        verbose=False,
        operators=["AND_PRODUCT"] if system.and_op == "prod" else None,
    )
    for name in system.input_names:
        sets = [_fuzzy_set(mf, term) for term, mf in system.membership[name].items()]
        fs.add_linguistic_variable(name, LinguisticVariable(sets, universe_of_discourse=[-1, 1]))
    rules = []
    for out in system.output_names:
        for terms, label in system.consequents[out].items():
            crisp = _crisp_name(out, label)
            with contextlib.redirect_stdout(io.StringIO()):  # simpful prints the model type
                fs.set_crisp_output_value(crisp, system.consequent_value(out, terms))
            clauses = " AND ".join(
                f"({n} IS {t})" for n, t in zip(system.input_names, terms, strict=True)
            )
            rules.append(f"IF {clauses} THEN ({out} IS {crisp})")
    fs.add_rules(rules, verbose=False)
    return fs


def simpful_evaluate(fs, system: SugenoSystem, *inputs: float) -> dict[str, float]:
    """One simpful Sugeno inference with the engine's input order."""
    for name, x in zip(system.input_names, inputs, strict=True):
        fs.set_variable(name, float(x))
    out = fs.Sugeno_inference(list(system.output_names), ignore_warnings=True)
    return {k: float(v) for k, v in out.items()}
