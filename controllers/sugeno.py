"""A small zero-order Takagi-Sugeno fuzzy inference engine (scalar and vectorised).

Written by hand because no well-kept library fits: scikit-fuzzy has no Sugeno inference, and
simpful (used by the tests as the reference implementation) costs about 0.7 ms or more per
inference, far too slow for a 50 Hz controller inside a physics loop or for batch studies.

Inference (zero order): each rule ``IF x_1 IS A_1 AND ... AND x_n IS A_n THEN y IS c`` fires with
strength ``w = AND(mu_A1(x_1), ..., mu_An(x_n))`` (``min`` or product); each output is the
firing-weighted mean of the rules' singleton consequents, ``y = sum(w c) / sum(w)``.

No rule fires (``sum(w) == 0``, possible only when the membership functions of an input leave a
gap or a sparse rule table omits the active cells): the output takes ``fallback[output]``, 0.0
unless given. This is the value simpful returns in that case (simpful also prints a warning).

A consequent label written ``"-X"`` means minus the singleton of ``X``; this is how the paper's
Table I writes ``-S_w`` and ``-B_w``.
"""

from __future__ import annotations

import itertools
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from planners import validation

__all__ = [
    "LeftShoulder",
    "MembershipFunction",
    "RightShoulder",
    "SugenoSystem",
    "Trapezoid",
    "Triangle",
]


def _finite(name: str, value: float) -> float:
    return validation.finite(name, value)


class MembershipFunction(ABC):
    """A membership function mu(x) in [0, 1].

    ``__call__`` is vectorised (ndarray in, ndarray out; a float in gives a float out);
    ``scalar`` is the fast pure-Python path for one float. ``peak`` is a point where mu = 1.
    """

    peak: float

    def scalar(self, x: float) -> float:
        """Membership of one float."""
        return self._fast(x)

    @abstractmethod
    def _closure(self):
        """A pure-Python function of one float with the breakpoints bound as locals (fast)."""

    @abstractmethod
    def _array(self, x: np.ndarray) -> np.ndarray: ...

    def __call__(self, x):
        """Membership of ``x`` (float or array), in [0, 1]."""
        if isinstance(x, (float, int)):
            return self.scalar(float(x))
        return self._array(np.asarray(x, dtype=float))


@dataclass(frozen=True)
class Triangle(MembershipFunction):
    """Triangle: 0 at and outside ``a`` and ``c``, 1 at ``b``; requires a < b < c."""

    a: float
    b: float
    c: float
    peak: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        a, b, c = _finite("a", self.a), _finite("b", self.b), _finite("c", self.c)
        if not (a < b < c):
            raise ValueError(f"Triangle needs a < b < c, got a={a}, b={b}, c={c}")
        object.__setattr__(self, "peak", b)
        object.__setattr__(self, "_il", 1.0 / (b - a))
        object.__setattr__(self, "_ir", 1.0 / (c - b))
        object.__setattr__(self, "_fast", self._closure())

    def _closure(self):
        def f(x: float, a=self.a, b=self.b, c=self.c, il=self._il, ir=self._ir) -> float:
            if x <= a or x >= c:
                return 0.0
            if x <= b:
                return (x - a) * il
            return (c - x) * ir

        return f

    def _array(self, x: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return np.clip(np.minimum((x - self.a) * self._il, (self.c - x) * self._ir), 0.0, 1.0)


@dataclass(frozen=True)
class Trapezoid(MembershipFunction):
    """Trapezoid: 0 outside (a, d), 1 on [b, c], linear between; requires a < b <= c < d."""

    a: float
    b: float
    c: float
    d: float
    peak: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        a, b = _finite("a", self.a), _finite("b", self.b)
        c, d = _finite("c", self.c), _finite("d", self.d)
        if not (a < b <= c < d):
            raise ValueError(f"Trapezoid needs a < b <= c < d, got a={a}, b={b}, c={c}, d={d}")
        object.__setattr__(self, "peak", 0.5 * (b + c))
        object.__setattr__(self, "_il", 1.0 / (b - a))
        object.__setattr__(self, "_ir", 1.0 / (d - c))
        object.__setattr__(self, "_fast", self._closure())

    def _closure(self):
        def f(x: float, a=self.a, b=self.b, c=self.c, d=self.d, il=self._il, ir=self._ir):
            if x <= a or x >= d:
                return 0.0
            if x < b:
                return (x - a) * il
            if x <= c:
                return 1.0
            return (d - x) * ir

        return f

    def _array(self, x: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            rising = (x - self.a) * self._il
            falling = (self.d - x) * self._ir
            return np.clip(np.minimum(rising, falling), 0.0, 1.0)


@dataclass(frozen=True)
class LeftShoulder(MembershipFunction):
    """Left shoulder: 1 at and below ``a``, 0 at and above ``b``, linear between; a < b.

    ``peak`` is ``a`` (the innermost point of the plateau).
    """

    a: float
    b: float
    peak: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        a, b = _finite("a", self.a), _finite("b", self.b)
        if not (a < b):
            raise ValueError(f"LeftShoulder needs a < b, got a={a}, b={b}")
        object.__setattr__(self, "peak", a)
        object.__setattr__(self, "_i", 1.0 / (b - a))
        object.__setattr__(self, "_fast", self._closure())

    def _closure(self):
        def f(x: float, a=self.a, b=self.b, i=self._i) -> float:
            if x <= a:
                return 1.0
            if x >= b:
                return 0.0
            return (b - x) * i

        return f

    def _array(self, x: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return np.clip((self.b - x) * self._i, 0.0, 1.0)


@dataclass(frozen=True)
class RightShoulder(MembershipFunction):
    """Right shoulder: 0 at and below ``a``, 1 at and above ``b``, linear between; a < b.

    ``peak`` is ``b`` (the innermost point of the plateau).
    """

    a: float
    b: float
    peak: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        a, b = _finite("a", self.a), _finite("b", self.b)
        if not (a < b):
            raise ValueError(f"RightShoulder needs a < b, got a={a}, b={b}")
        object.__setattr__(self, "peak", b)
        object.__setattr__(self, "_i", 1.0 / (b - a))
        object.__setattr__(self, "_fast", self._closure())

    def _closure(self):
        def f(x: float, a=self.a, b=self.b, i=self._i) -> float:
            if x >= b:
                return 1.0
            if x <= a:
                return 0.0
            return (x - a) * i

        return f

    def _array(self, x: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return np.clip((x - self.a) * self._i, 0.0, 1.0)


#: A rule table for one output: nested sequences of consequent labels, one nesting level per
#: input in input order (for two inputs a 2-D list, rows = terms of the first input, columns =
#: terms of the second), or a mapping from a tuple of term labels (one per input) to a label.
RuleTable = Sequence | Mapping[tuple[str, ...], str]


class SugenoSystem:
    """A zero-order Takagi-Sugeno system with any number of inputs and outputs.

    Args:
        inputs: Ordered mapping ``input name -> {term label: MembershipFunction}``; the order of
            the inputs is the order of the arguments of ``evaluate``, the order of the terms is
            the order of the rows/columns of nested rule tables.
        rules: Mapping ``output name -> RuleTable`` (see ``RuleTable``). A nested table must be
            complete; a mapping may leave cells out (no rule there).
        singletons: Mapping ``output name -> {consequent label: value}``. A consequent ``"-X"``
            in a rule table is ``-singletons[output]["X"]``.
        and_op: ``"min"`` (default) or ``"prod"``, the AND of the antecedents.
        fallback: Mapping ``output name -> value`` used when no rule fires; 0.0 by default.

    Raises:
        ValueError: On an unknown label, a table of the wrong shape, a missing output, or an
            unknown ``and_op``.
    """

    def __init__(
        self,
        inputs: Mapping[str, Mapping[str, MembershipFunction]],
        rules: Mapping[str, RuleTable],
        singletons: Mapping[str, Mapping[str, float]],
        and_op: str = "min",
        fallback: Mapping[str, float] | None = None,
    ) -> None:
        if and_op not in ("min", "prod"):
            raise ValueError(f"and_op must be 'min' or 'prod', got {and_op!r}")
        if not inputs:
            raise ValueError("inputs must name at least one input variable")
        if not rules:
            raise ValueError("rules must name at least one output")
        self.and_op = and_op
        self.input_names: tuple[str, ...] = tuple(inputs)
        self.terms: dict[str, tuple[str, ...]] = {}
        self.membership: dict[str, dict[str, MembershipFunction]] = {}
        for name, term_map in inputs.items():
            if not term_map:
                raise ValueError(f"input {name!r} has no terms")
            for label, mf in term_map.items():
                if not isinstance(mf, MembershipFunction):
                    raise ValueError(
                        f"input {name!r} term {label!r} must be a MembershipFunction, got {mf!r}"
                    )
            self.terms[name] = tuple(term_map)
            self.membership[name] = dict(term_map)
        self.output_names: tuple[str, ...] = tuple(rules)
        shape = tuple(len(self.terms[n]) for n in self.input_names)
        self._shape = shape
        n_rules = math.prod(shape)
        fallback = dict(fallback or {})
        for name in fallback:
            if name not in rules:
                raise ValueError(f"fallback names an unknown output {name!r}")
        self.fallback: dict[str, float] = {
            o: float(fallback.get(o, 0.0)) for o in self.output_names
        }
        values = np.zeros((n_rules, len(self.output_names)))
        present = np.zeros((n_rules, len(self.output_names)), dtype=bool)
        self.consequents: dict[str, dict[tuple[str, ...], str]] = {}
        for k, out in enumerate(self.output_names):
            if out not in singletons:
                raise ValueError(f"singletons has no entry for output {out!r}")
            cells = self._cells(out, rules[out], shape)
            self.consequents[out] = {}
            for idx, label in cells.items():
                flat = int(np.ravel_multi_index(idx, shape))
                values[flat, k] = self._singleton(out, label, singletons[out])
                present[flat, k] = True
                key = tuple(self.terms[n][i] for n, i in zip(self.input_names, idx, strict=True))
                self.consequents[out][key] = label
        self._values = values
        self._present = present
        self._dense = bool(present.all())
        # Per rule (row-major over the input terms): one tuple of values per output, None where
        # the rule base has no rule for that output. Python tuples keep the scalar path fast.
        self._rows: list[tuple[float | None, ...]] = [
            tuple(
                float(values[r, k]) if present[r, k] else None
                for k in range(len(self.output_names))
            )
            for r in range(n_rules)
        ]
        self._strides = tuple(
            int(np.prod(shape[i + 1 :], dtype=np.int64)) for i in range(len(shape))
        )
        self._scalar_mfs = [
            tuple((i, mf._fast) for i, mf in enumerate(self.membership[n].values()))
            for n in self.input_names
        ]
        # The common case (two inputs, complete tables) has an unrolled path.
        self._two_dense = len(shape) == 2 and self._dense
        self._use_min = and_op == "min"
        self._array_mfs = [tuple(self.membership[n].values()) for n in self.input_names]

    def _cells(
        self, out: str, table: RuleTable, shape: tuple[int, ...]
    ) -> dict[tuple[int, ...], str]:
        cells: dict[tuple[int, ...], str] = {}
        if isinstance(table, Mapping):
            for key, label in table.items():
                key = (key,) if isinstance(key, str) else tuple(key)
                if len(key) != len(self.input_names):
                    raise ValueError(
                        f"rule key {key!r} for output {out!r} needs one term per input "
                        f"{self.input_names}"
                    )
                idx = []
                for name, term in zip(self.input_names, key, strict=True):
                    if term not in self.terms[name]:
                        raise ValueError(
                            f"rule for output {out!r} uses unknown term {term!r} of input {name!r}"
                        )
                    idx.append(self.terms[name].index(term))
                cells[tuple(idx)] = label
            return cells

        def walk(node, depth: int, prefix: tuple[int, ...]) -> None:
            if depth == len(shape):
                if not isinstance(node, str):
                    raise ValueError(
                        f"rule table for output {out!r} at {prefix} must hold a label, got {node!r}"
                    )
                cells[prefix] = node
                return
            if isinstance(node, str) or len(node) != shape[depth]:
                raise ValueError(
                    f"rule table for output {out!r} needs {shape[depth]} entries for the terms "
                    f"of input {self.input_names[depth]!r} at {prefix}, got {node!r}"
                )
            for i, child in enumerate(node):
                walk(child, depth + 1, (*prefix, i))

        walk(table, 0, ())
        return cells

    @staticmethod
    def _singleton(out: str, label: str, table: Mapping[str, float]) -> float:
        sign = 1.0
        base = label
        if label not in table and label.startswith("-"):
            sign, base = -1.0, label[1:]
        if base not in table:
            raise ValueError(f"consequent {label!r} of output {out!r} has no singleton value")
        return sign * _finite(f"singleton {base!r} of output {out!r}", table[base])

    def consequent_value(self, output: str, terms: Sequence[str]) -> float:
        """The singleton value of the rule with antecedent terms ``terms`` for ``output``."""
        idx = tuple(self.terms[n].index(t) for n, t in zip(self.input_names, terms, strict=True))
        flat = int(np.ravel_multi_index(idx, self._shape))
        k = self.output_names.index(output)
        if not self._present[flat, k]:
            raise KeyError(f"no rule for output {output!r} at {tuple(terms)!r}")
        return float(self._values[flat, k])

    def evaluate(self, *inputs: float) -> dict[str, float]:
        """Infer the outputs for one crisp input vector (pure-Python fast path).

        Args:
            *inputs: One float per input variable, in ``input_names`` order.

        Returns:
            ``{output name: value}``.
        """
        if self._two_dense and len(inputs) == 2:
            return self._evaluate_two(inputs[0], inputs[1])
        if len(inputs) != len(self._scalar_mfs):
            raise ValueError(f"expected {len(self._scalar_mfs)} inputs, got {len(inputs)}")
        active = []
        for x, mfs in zip(inputs, self._scalar_mfs, strict=True):
            x = float(x)
            if x != x:
                raise ValueError("fuzzy inputs must not be NaN")
            act = []
            for i, f in mfs:
                mu = f(x)
                if mu > 0.0:
                    act.append((i, mu))
            active.append(act)
        n_out = len(self.output_names)
        num = [0.0] * n_out
        use_min = self._use_min
        if self._dense:
            den = 0.0
            for combo in itertools.product(*active):
                w, row = self._weight_row(combo, use_min)
                den += w
                for k in range(n_out):
                    num[k] += w * row[k]
            if den == 0.0:
                return dict(self.fallback)
            return {o: num[k] / den for k, o in enumerate(self.output_names)}
        dens = [0.0] * n_out
        for combo in itertools.product(*active):
            w, row = self._weight_row(combo, use_min)
            for k in range(n_out):
                c = row[k]
                if c is not None:
                    num[k] += w * c
                    dens[k] += w
        return {
            o: (num[k] / dens[k] if dens[k] != 0.0 else self.fallback[o])
            for k, o in enumerate(self.output_names)
        }

    def _evaluate_two(self, x0, x1) -> dict[str, float]:
        x0 = float(x0)
        x1 = float(x1)
        if x0 != x0 or x1 != x1:
            raise ValueError("fuzzy inputs must not be NaN")
        mfs0, mfs1 = self._scalar_mfs
        act1 = [(j, mu) for j, f in mfs1 if (mu := f(x1)) > 0.0]
        rows = self._rows
        stride = self._strides[0]
        use_min = self._use_min
        den = 0.0
        if len(self.output_names) == 2:
            n0 = n1 = 0.0
            for i, f in mfs0:
                m0 = f(x0)
                if m0 > 0.0:
                    base = i * stride
                    for j, m1 in act1:
                        w = (m0 if m0 < m1 else m1) if use_min else m0 * m1
                        r = rows[base + j]
                        den += w
                        n0 += w * r[0]
                        n1 += w * r[1]
            if den == 0.0:
                return dict(self.fallback)
            o0, o1 = self.output_names
            return {o0: n0 / den, o1: n1 / den}
        num = [0.0] * len(self.output_names)
        for i, f in mfs0:
            m0 = f(x0)
            if m0 > 0.0:
                base = i * stride
                for j, m1 in act1:
                    w = (m0 if m0 < m1 else m1) if use_min else m0 * m1
                    r = rows[base + j]
                    den += w
                    for k, c in enumerate(r):
                        num[k] += w * c
        if den == 0.0:
            return dict(self.fallback)
        return {o: num[k] / den for k, o in enumerate(self.output_names)}

    def _weight_row(self, combo, use_min: bool):
        flat = 0
        w = 1.0
        first = True
        for (i, mu), stride in zip(combo, self._strides, strict=True):
            flat += i * stride
            if use_min:
                w = mu if first or mu < w else w
            else:
                w *= mu
            first = False
        return w, self._rows[flat]

    def evaluate_batch(self, *arrays) -> dict[str, np.ndarray]:
        """Infer the outputs for many input vectors at once (vectorised).

        Args:
            *arrays: One array-like per input variable, broadcastable to a common shape.

        Returns:
            ``{output name: ndarray}`` with the broadcast shape of the inputs.
        """
        if len(arrays) != len(self._array_mfs):
            raise ValueError(f"expected {len(self._array_mfs)} inputs, got {len(arrays)}")
        xs = np.broadcast_arrays(*[np.asarray(a, dtype=float) for a in arrays])
        shape = xs[0].shape
        flat = [x.reshape(-1) for x in xs]
        if any(np.isnan(x).any() for x in flat):
            raise ValueError("fuzzy inputs must not be NaN")
        n = flat[0].size
        weights = np.ones((n, 1))
        for x, mfs in zip(flat, self._array_mfs, strict=True):
            mu = np.stack([mf._array(x) for mf in mfs], axis=1)
            if self.and_op == "min":
                weights = np.minimum(weights[:, :, None], mu[:, None, :]).reshape(n, -1)
            else:
                weights = (weights[:, :, None] * mu[:, None, :]).reshape(n, -1)
        num = weights @ self._values
        den = weights @ self._present.astype(float)
        out: dict[str, np.ndarray] = {}
        with np.errstate(invalid="ignore", divide="ignore"):
            for k, o in enumerate(self.output_names):
                res = np.where(den[:, k] > 0.0, num[:, k] / den[:, k], self.fallback[o])
                out[o] = res.reshape(shape)
        return out
