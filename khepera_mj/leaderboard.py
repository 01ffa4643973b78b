"""The bench leaderboard: tracker x avoider pairs ranked on the rows of a suite.

From the results rows of a suite (:mod:`khepera_mj.bench` runs them), the pairs are ranked by:

- **success**: the fraction of worlds where the robot reached the goal, with the Wilson score
  95 % interval;
- **contacts**: mean contact events per episode (a t interval) and the fraction of episodes
  with any (Wilson), and per kind (at fault, passive: :data:`CONTACT_KINDS`) where the rows
  hold them;
- **median travel time**, **path length over the shortest path** (the robot's path over the
  exact shortest path at the planner's margin, in the world's ``meta``) and **tracking error**
  (RMS distance to the reference point while tracking), each with the distribution-free 95 %
  interval of the median (order statistics: the binomial(n, 1/2) quantiles);
- **paired**: for each tracker, the fuzzy avoider against wall-following on the same worlds
  (worlds only one of them solves, with an exact McNemar test, and the travel-time difference
  on the worlds both solve).

:func:`compare_runs` sets two runs of the same episodes side by side (a change to the code, a
controller of one's own against a built-in one): episode by episode, which outcomes each run
alone has, with exact McNemar tests, and the paired travel-time difference.

Figures: success rate and median travel time against each difficulty metric, the worlds binned
by the metric's quintiles (integer metrics by value).

The tables are plain text or Markdown; :func:`write_readme` puts them (and the figures) between
the bench markers of a README.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from khepera_mj.scenario import TRACKERS
from khepera_mj.sweep import StudyError

DIFFICULTY_METRICS = (
    ("clearance_mean_m", "mean clearance along the route (m)"),
    ("visibility_mean_m", "mean visibility (m)"),
    ("characteristic_dimension_m", "narrowest passage (m)"),
    ("tortuosity", "tortuosity"),
    ("unexpected_on_route", "unexpected obstacles on the route"),
)
Z95 = 1.959963984540054
#: The per-kind contact metrics of a results row, and their column labels.
CONTACT_KINDS = (("at_fault_contacts", "at fault"), ("passive_contacts", "passive"))


# ----------------------------------------------------------------------------------------------
# Statistics.


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default); (nan, nan) for 0 trials."""
    if trials == 0:
        return math.nan, math.nan
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    # Rounding can put a bound a hair on the wrong side of p = 0 or 1: the interval holds p.
    return min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half))


def median_interval(values: Sequence[float]) -> tuple[float, float, float]:
    """Median and its distribution-free 95 % interval (order statistics).

    The interval is ``[x_(j), x_(n + 1 - j)]`` with ``j`` the largest rank whose binomial(n, 1/2)
    lower tail is at most 2.5 %; with fewer than 6 values no such rank exists and the interval is
    the whole range (its coverage is then below 95 %).

    Returns:
        (median, low, high); all nan for no values.
    """
    from scipy.stats import binom

    x = np.sort(np.asarray([v for v in values if v is not None and math.isfinite(v)], float))
    n = len(x)
    if n == 0:
        return math.nan, math.nan, math.nan
    j = int(binom.ppf(0.025, n, 0.5))  # P(B <= j - 1) <= 2.5 % for B ~ binomial(n, 1/2)
    while j > 0 and binom.cdf(j - 1, n, 0.5) > 0.025:
        j -= 1
    j = max(j, 1)
    return float(np.median(x)), float(x[j - 1]), float(x[n - j])


def mean_interval(
    values: Sequence[float], lower_bound: float = -math.inf
) -> tuple[float, float, float]:
    """Mean and its 95 % t interval, cut at ``lower_bound`` (0 for counts, which the t interval
    of a mostly-zero count would take below 0); (mean, nan, nan) for one value, all nan for
    none."""
    from scipy.stats import t

    x = np.asarray(values, float)
    if len(x) == 0:
        return math.nan, math.nan, math.nan
    mean = float(x.mean())
    if len(x) < 2:
        return mean, math.nan, math.nan
    half = float(t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    return mean, max(lower_bound, mean - half), mean + half


# ----------------------------------------------------------------------------------------------
# The leaderboard.


def pair_of(row: Mapping[str, Any]) -> str:
    """``tracker+avoider`` of a results row."""
    return f"{row['tracker']}+{row['avoider']}"


def _meta(row: Mapping[str, Any], key: str) -> float | None:
    value = (row.get("meta") or {}).get(key)
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def _path_ratio(row: Mapping[str, Any]) -> float | None:
    shortest = _meta(row, "shortest_length_m")
    length = row.get("path_length_m")
    if not shortest or length is None:
        return None
    return float(length) / shortest


def leaderboard(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One entry per pair, best first (success rate, then median travel time).

    Failed rows (with an ``error``) count as episodes that did not reach the goal.
    """
    kinds = [k for k, _ in CONTACT_KINDS if any(r.get(k) is not None for r in rows)]
    out = []
    for pair in sorted({pair_of(r) for r in rows}):
        group = [r for r in rows if pair_of(r) == pair]
        ok = [r for r in group if not r.get("error")]
        reached = [r for r in ok if r.get("reached_goal")]
        n = len(group)
        contacts = [float(r["collisions"]) for r in ok if r.get("collisions") is not None]
        touched = sum(1 for c in contacts if c > 0)
        entry: dict[str, Any] = {
            "pair": pair,
            "episodes": n,
            "errors": n - len(ok),
            "reached": len(reached),
            "success_rate": len(reached) / n if n else math.nan,
            "success_ci": wilson_interval(len(reached), n),
            "contacts_mean": mean_interval(contacts, lower_bound=0.0),
            "contact_rate": touched / len(contacts) if contacts else math.nan,
            "contact_rate_ci": wilson_interval(touched, len(contacts)),
            "travel_time_s": median_interval([r.get("travel_time_s") for r in reached]),
            "path_ratio": median_interval([_path_ratio(r) for r in reached]),
            "tracking_rmse_m": median_interval([r.get("tracking_rmse_m") for r in ok]),
        }
        for kind in kinds:
            entry[kind] = mean_interval(
                [float(r[kind]) for r in ok if r.get(kind) is not None], lower_bound=0.0
            )
        out.append(entry)
    out.sort(key=lambda e: (-e["success_rate"], _nan_last(e["travel_time_s"][0]), e["pair"]))
    return out


def _nan_last(value: float) -> float:
    return math.inf if math.isnan(value) else value


def paired(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """For each tracker, the fuzzy avoider against wall-following on the same worlds.

    Returns:
        Per tracker with both avoiders: ``worlds`` (run by both), ``only_fuzzy`` and
        ``only_wall`` (worlds only that avoider solved), ``mcnemar_p`` (exact two-sided),
        ``both`` (worlds both solved) and ``time_diff_s`` (median fuzzy - wall-following travel
        time on those, with its 95 % interval) and ``fuzzy_faster`` (on how many of them the
        fuzzy avoider arrived sooner). With more than one tracker, a last entry ``all`` pools
        them: each (world, tracker) is one pair of episodes (the trackers' episodes of one world
        are not independent of each other, so its p is a summary, not a test of one design).
    """

    def world(row):
        return (row.get("key", "").split(",navigator.")[0], row.get("seed"))

    def entry(tracker: str, worlds: int, only_f: int, only_w: int, diffs: list[float]) -> dict:
        return {
            "tracker": tracker,
            "worlds": worlds,
            "only_fuzzy": only_f,
            "only_wall": only_w,
            "mcnemar_p": _mcnemar(only_f, only_w),
            "both": len(diffs),
            "time_diff_s": median_interval(diffs),
            "fuzzy_faster": sum(1 for d in diffs if d < 0),
        }

    out = []
    pooled: list[float] = []  # the travel-time differences of every tracker
    for tracker in TRACKERS:
        by = {}
        for avoider in ("fuzzy", "wall-following"):
            by[avoider] = {
                world(r): r for r in rows if r["tracker"] == tracker and r["avoider"] == avoider
            }
        common = sorted(set(by["fuzzy"]) & set(by["wall-following"]), key=str)
        if not common:
            continue
        fuzzy = [_solved(by["fuzzy"][w]) for w in common]
        wall = [_solved(by["wall-following"][w]) for w in common]
        diffs = [
            by["fuzzy"][w]["travel_time_s"] - by["wall-following"][w]["travel_time_s"]
            for w, f, a in zip(common, fuzzy, wall, strict=True)
            if f and a
        ]
        only_f = sum(f and not a for f, a in zip(fuzzy, wall, strict=True))
        only_w = sum(a and not f for f, a in zip(fuzzy, wall, strict=True))
        out.append(entry(tracker, len(common), only_f, only_w, diffs))
        pooled += diffs
    if len(out) > 1:
        out.append(
            entry(
                "all",
                sum(e["worlds"] for e in out),
                sum(e["only_fuzzy"] for e in out),
                sum(e["only_wall"] for e in out),
                pooled,
            )
        )
    return out


#: The fields that say how an episode ended: two rows alike in all of them ran alike.
OUTCOME_FIELDS = (
    "reached_goal",
    "travel_time_s",
    "collisions",
    "path_length_m",
    "final_goal_distance_m",
)


def _solved(row: Mapping[str, Any]) -> bool:
    return bool(row.get("reached_goal")) and not row.get("error")


def _contact_free(row: Mapping[str, Any]) -> bool:
    return not row.get("error") and row.get("collisions") == 0


def _mcnemar(only_a: int, only_b: int) -> float:
    """Exact two-sided McNemar p of ``only_a`` against ``only_b`` discordant pairs."""
    from scipy.stats import binomtest

    return binomtest(only_a, only_a + only_b, 0.5).pvalue if only_a + only_b else 1.0


def compare_runs(
    rows: Sequence[Mapping[str, Any]], baseline: Sequence[Mapping[str, Any]]
) -> dict[str, Any]:
    """Two runs of the same episodes, episode by episode (this run against a baseline).

    Episodes are matched by ``key``; where both rows have a ``config_sha`` it must agree too (the
    same key with another configuration is another episode). Outcomes in clutter are chaotic (a
    small change flips many episodes both ways), so what counts is how many each run alone
    solves, not the two success rates: the exact McNemar test says whether the difference is
    more than such flipping would give.

    Returns:
        ``matched`` (episodes in both), ``only_run`` and ``only_baseline`` (keys in one file
        only), ``other_config`` (same key, different ``config_sha``), and ``groups``: one entry
        per tracker+avoider pair and a last one for all of them, with ``label``, ``episodes``,
        ``identical`` (alike in every :data:`OUTCOME_FIELDS`), ``goal`` and ``free`` (each a
        dict of ``run``, ``baseline``: how many reached the goal / had no contact, ``only_run``,
        ``only_baseline`` and ``p``), ``at_fault`` and ``passive`` (``(run, baseline)`` event
        totals, ``None`` where the rows lack them), ``both_solved`` and ``time_diff_s`` (median
        run - baseline travel time on the episodes both solved, with its 95 % interval).
    """
    base = {r["key"]: r for r in baseline}
    matched, other_config = [], 0
    for row in rows:
        old = base.get(row["key"])
        if old is None:
            continue
        a, b = row.get("config_sha"), old.get("config_sha")
        if a is not None and b is not None and a != b:
            other_config += 1
            continue
        matched.append((row, old))
    keys = {r["key"] for r in rows}

    def outcome(new, old, test):
        here, there = [test(n) for n in new], [test(o) for o in old]
        only_run = sum(a and not b for a, b in zip(here, there, strict=True))
        only_base = sum(b and not a for a, b in zip(here, there, strict=True))
        return {
            "run": sum(here),
            "baseline": sum(there),
            "only_run": only_run,
            "only_baseline": only_base,
            "p": _mcnemar(only_run, only_base),
        }

    def kind_total(group, key):
        if not all(r.get(key) is not None for r in group):
            return None
        return int(sum(r[key] for r in group))

    groups = []
    labels = sorted({pair_of(n) for n, _ in matched})
    for label in [*labels, "all"]:
        pairs = [(n, o) for n, o in matched if label == "all" or pair_of(n) == label]
        if not pairs:
            continue
        new, old = [n for n, _ in pairs], [o for _, o in pairs]
        both = [(n, o) for n, o in pairs if _solved(n) and _solved(o)]
        groups.append(
            {
                "label": label,
                "episodes": len(pairs),
                "identical": sum(
                    all(n.get(f) == o.get(f) for f in OUTCOME_FIELDS) for n, o in pairs
                ),
                "goal": outcome(new, old, _solved),
                "free": outcome(new, old, _contact_free),
                "at_fault": (
                    kind_total(new, "at_fault_contacts"),
                    kind_total(old, "at_fault_contacts"),
                ),
                "passive": (
                    kind_total(new, "passive_contacts"),
                    kind_total(old, "passive_contacts"),
                ),
                "both_solved": len(both),
                "time_diff_s": median_interval(
                    [n["travel_time_s"] - o["travel_time_s"] for n, o in both]
                ),
            }
        )
    return {
        "matched": len(matched),
        "only_run": len(keys - set(base)),
        "only_baseline": len(set(base) - keys),
        "other_config": other_config,
        "groups": groups,
    }


def comparison_table(comparison: Mapping[str, Any], markdown: bool = False) -> str:
    """:func:`compare_runs` as a table: each count is this run / the baseline."""

    def pair(t):
        return "-" if t[0] is None or t[1] is None else f"{t[0]} / {t[1]}"

    def outcome(o):
        return [
            f"{o['run']} / {o['baseline']}",
            f"{o['only_run']} / {o['only_baseline']}",
            f"{o['p']:.3g}",
        ]

    header = [
        "tracker+avoider",
        "episodes",
        "goal",
        "goal only here / only there",
        "McNemar p",
        "no contact",
        "no contact only here / only there",
        "McNemar p",
        "at-fault events",
        "passive events",
        "median time here - there s [95 % CI] (both solved)",
        "identical",
    ]
    body = [
        [
            g["label"],
            str(g["episodes"]),
            *outcome(g["goal"]),
            *outcome(g["free"]),
            pair(g["at_fault"]),
            pair(g["passive"]),
            f"{_ci(g['time_diff_s'])} ({g['both_solved']})",
            str(g["identical"]),
        ]
        for g in comparison["groups"]
    ]
    return _table(header, body, markdown)


def _ci(triple: tuple[float, float, float], scale: float = 1.0, digits: int = 1) -> str:
    mid, lo, hi = triple
    if math.isnan(mid):
        return "-"
    if math.isnan(lo):
        return f"{mid * scale:.{digits}f}"
    return f"{mid * scale:.{digits}f} [{lo * scale:.{digits}f}, {hi * scale:.{digits}f}]"


def leaderboard_table(board: Sequence[Mapping[str, Any]], markdown: bool = False) -> str:
    """The leaderboard as a plain-text (or Markdown) table; brackets are 95 % intervals."""
    kinds = [(k, label) for k, label in CONTACT_KINDS if any(k in e for e in board)]
    header = [
        "rank",
        "tracker+avoider",
        "success % [95 % CI]",
        "contacts/episode",
        "episodes with contact %",
        *(f"{label} /episode" for _, label in kinds),
        "median travel s",
        "path / shortest",
        "tracking RMSE mm",
        "episodes (errors)",
    ]
    body = []
    for rank, e in enumerate(board, start=1):
        lo, hi = e["success_ci"]
        clo, chi = e["contact_rate_ci"]
        body.append(
            [
                str(rank),
                e["pair"],
                f"{100 * e['success_rate']:.0f} [{100 * lo:.0f}, {100 * hi:.0f}]",
                _ci(e["contacts_mean"], 1, 2),
                "-"
                if math.isnan(e["contact_rate"])
                else f"{100 * e['contact_rate']:.0f} [{100 * clo:.0f}, {100 * chi:.0f}]",
                *(_ci(e[k], 1, 2) for k, _ in kinds),
                _ci(e["travel_time_s"]),
                _ci(e["path_ratio"], 1, 3),
                _ci(e["tracking_rmse_m"], 1000),
                f"{e['episodes']} ({e['errors']})",
            ]
        )
    return _table(header, body, markdown)


def paired_table(pairs: Sequence[Mapping[str, Any]], markdown: bool = False) -> str:
    """The fuzzy-avoider-against-wall-following comparison as a table."""
    header = [
        "tracker",
        "worlds",
        "only fuzzy solved",
        "only wall-following solved",
        "McNemar p",
        "both solved",
        "median time fuzzy - wall s [95 % CI]",
        "fuzzy sooner",
    ]
    body = [
        [
            p["tracker"],
            str(p["worlds"]),
            str(p["only_fuzzy"]),
            str(p["only_wall"]),
            f"{p['mcnemar_p']:.3g}",
            str(p["both"]),
            _ci(p["time_diff_s"]),
            f"{p['fuzzy_faster']} of {p['both']}",
        ]
        for p in pairs
    ]
    return _table(header, body, markdown)


def _table(header: Sequence[str], body: Sequence[Sequence[str]], markdown: bool) -> str:
    if markdown:
        lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
        lines += ["| " + " | ".join(row) + " |" for row in body]
        return "\n".join(lines)
    widths = [
        max(len(h), *(len(r[i]) for r in body)) if body else len(h) for i, h in enumerate(header)
    ]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)).rstrip()]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in body]
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# Figures.


def _bins(values: np.ndarray, integer: bool) -> list[tuple[float, float, str]]:
    if integer:
        return [(v, v, f"{v:g}") for v in sorted(set(values.tolist()))]
    edges = np.unique(np.quantile(values, np.linspace(0.0, 1.0, 6)))
    if len(edges) < 2:
        return [(float(edges[0]), float(edges[0]), f"{edges[0]:.3g}")]
    return [(float(a), float(b), f"{0.5 * (a + b):.3g}") for a, b in itertools.pairwise(edges)]


def difficulty_axes(
    rows: Sequence[Mapping[str, Any]],
) -> tuple[list[tuple[str, str]], list[tuple[str, str, float]]]:
    """The difficulty metrics the rows' worlds differ in, and those they all share.

    A metric with one value in every world (a suite generated with a fixed count of unexpected
    obstacles on the route, for example) says nothing about difficulty: it gets no panel in
    :func:`plot_difficulty`, only a mention of its value.

    Returns:
        ``(varying, constant)``: ``(key, label)`` of each metric with at least two values,
        ``(key, label, value)`` of each with exactly one; metrics no row has are in neither.
    """
    varying, constant = [], []
    for key, label in DIFFICULTY_METRICS:
        values = {_meta(r, key) for r in rows} - {None}
        if len(values) > 1:
            varying.append((key, label))
        elif values:
            constant.append((key, label, float(values.pop())))
    return varying, constant


def plot_difficulty(rows: Sequence[Mapping[str, Any]], path: str | Path, title: str) -> Path:
    """Success rate and median travel time of each pair against each difficulty metric.

    The worlds are binned by the metric's quintiles (integer metrics: one bin per value); a point
    is drawn at the bin's median metric value. Error bars: the Wilson 95 % interval of the
    success rate, the inter-quartile range of the travel time. A metric that is the same in
    every world gets no panel; the title gives its value (:func:`difficulty_axes`).

    Returns:
        The written PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics, constant = difficulty_axes(rows)
    fig, panels = plt.subplots(
        2,
        max(1, len(metrics)),
        figsize=(3.4 * max(1, len(metrics)), 6.5),
        constrained_layout=True,
        squeeze=False,
    )
    pairs = sorted({pair_of(r) for r in rows})
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for col, (key, label) in enumerate(metrics):
        values = np.array([_meta(r, key) for r in rows if _meta(r, key) is not None])
        integer = key == "unexpected_on_route"
        bins = _bins(values, integer)
        for p_index, pair in enumerate(pairs):
            group = [r for r in rows if pair_of(r) == pair and _meta(r, key) is not None]
            xs, rate, lo, hi, t_med, t_lo, t_hi = [], [], [], [], [], [], []
            for b_index, (a, b, _) in enumerate(bins):
                last = b_index == len(bins) - 1
                inside = [
                    r
                    for r in group
                    if a <= _meta(r, key) <= b and (last or _meta(r, key) < b or a == b)
                ]
                if not inside:
                    continue
                xs.append(float(np.median([_meta(r, key) for r in inside])))
                solved = [r for r in inside if _solved(r)]
                rate.append(len(solved) / len(inside))
                w_lo, w_hi = wilson_interval(len(solved), len(inside))
                lo.append(rate[-1] - w_lo)
                hi.append(w_hi - rate[-1])
                times = [r["travel_time_s"] for r in solved]
                if times:
                    q1, q2, q3 = np.percentile(times, [25, 50, 75])
                    t_med.append(q2)
                    t_lo.append(q2 - q1)
                    t_hi.append(q3 - q2)
                else:
                    t_med.append(math.nan)
                    t_lo.append(0.0)
                    t_hi.append(0.0)
            colour = colours[p_index % len(colours)]
            style = "-" if pair.endswith("+fuzzy") else "--"
            shift = (p_index - (len(pairs) - 1) / 2) * 0.004 * (np.ptp(values) or 1.0)
            xs_shifted = np.asarray(xs) + shift
            for row, (ys, low, high) in enumerate(((rate, lo, hi), (t_med, t_lo, t_hi))):
                panels[row, col].errorbar(
                    xs_shifted,
                    ys,
                    yerr=[low, high],
                    color=colour,
                    linestyle=style,
                    marker="o",
                    ms=3,
                    capsize=2,
                    label=pair,
                )
        panels[0, col].set_ylim(-0.05, 1.05)
        panels[0, col].set_ylabel("success rate")
        panels[1, col].set_ylabel("median travel time (s)")
        for row in (0, 1):
            panels[row, col].set_xlabel(label)
            panels[row, col].grid(True, alpha=0.3)
    panels[0, 0].legend(fontsize=7)
    same = "; ".join(f"{label}: {value:g} in every world" for _, label, value in constant)
    fig.suptitle(
        f"{title}: success (Wilson 95 % interval) and travel time (median, IQR) against "
        "difficulty; worlds binned by quintile" + (f"\n({same})" if same else "")
    )
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(out)
    return out


# ----------------------------------------------------------------------------------------------
# The README section.


def readme_section(blocks: Sequence[str]) -> str:
    """The README text between the bench markers."""
    return "\n\n".join(blocks)


BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"


def write_readme(path: str | Path, text: str) -> None:
    """Replaces the text between ``<!-- bench:begin -->`` and ``<!-- bench:end -->``.

    Raises:
        StudyError: The file is missing or lacks the markers.
    """
    path = Path(path)
    try:
        old = path.read_text(encoding="utf-8")
    except OSError as err:
        raise StudyError(f"--readme {path}: cannot read ({err.strerror})") from None
    if BEGIN not in old or END not in old:
        raise StudyError(f"--readme {path}: no {BEGIN} ... {END} markers to write between")
    head, rest = old.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(f"{head}{BEGIN}\n{text}\n{END}{tail}", encoding="utf-8")
    tmp.replace(path)
