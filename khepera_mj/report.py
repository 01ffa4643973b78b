"""Summaries and figures of a study's results rows (see :mod:`khepera_mj.sweep`).

The table groups rows by controller (tracker + avoider) and by the value of one swept axis at a
time, pooling the other axes and the seeds. An axis is a parameter column (a ``section.key``
name) that takes more than one value in the rows; ``navigator.tracker`` and
``navigator.avoider`` form the controller instead. A failed row (one with an ``error``) counts
as an episode that did not reach the goal and adds nothing to the other statistics.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from khepera_mj.output import atomic_output

CONTROLLER_KEYS = ("navigator.tracker", "navigator.avoider")
SPREAD_METRICS = (
    "tracking_rmse_m",
    "travel_time_s",
    "collisions",
    "mean_slip_ratio",
    "max_slip_ratio",
    "odometry_drift_m",
    "cross_track_rmse_m",
)
"""Metrics summarised by median, quartiles and inter-quartile range."""

SAMPLE_KEYS = ("generate.seed",)
"""Parameter columns that draw samples (a generated world's map seed), pooled like the seeds."""

RATE_METRICS = ("success_rate", "collision_rate")
"""Fractions of the episodes (drawn without a band): medians of rare counts would read 0."""

FIGURE_PANELS = (
    ("success_rate", "success rate", 1.0),
    ("tracking_rmse_m", "tracking_rmse (mm), while tracking", 1000.0),
    ("travel_time_s", "travel time (s)", 1.0),
    ("collision_rate", "episodes with a contact", 1.0),
    ("mean_slip_ratio", "mean |slip ratio|", 1.0),
    ("odometry_drift_m", "odometry drift at the end (mm)", 1000.0),
)


def controller(row: Mapping[str, Any]) -> str:
    """``tracker+avoider`` of a row (``smc+fuzzy``)."""
    return f"{row['tracker']}+{row['avoider']}"


def swept_axes(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Parameter columns (``section.key``) that take more than one value, in column order."""
    names: list[str] = []
    for row in rows:
        names.extend(k for k in row if "." in k and k not in names)
    return [
        name
        for name in names
        if name not in CONTROLLER_KEYS
        and name not in SAMPLE_KEYS
        and len({_canonical(r.get(name)) for r in rows}) > 1
    ]


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True)


def _sort_key(value: Any) -> tuple:
    if isinstance(value, bool) or value is None:
        return (1, str(value))
    if isinstance(value, int | float):
        return (0, float(value), "")
    return (1, str(value))


def spread(values: Sequence[float | None]) -> dict[str, float | int | None]:
    """``n``, ``median``, ``q25``, ``q75`` and ``iqr`` of the values that are not None/NaN.

    Quartiles are numpy's default (linear interpolation between order statistics).
    """
    data = np.asarray(
        [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))],
        dtype=float,
    )
    if not len(data):
        return {"n": 0, "median": None, "q25": None, "q75": None, "iqr": None}
    q25, median, q75 = (float(q) for q in np.percentile(data, [25, 50, 75]))
    return {"n": len(data), "median": median, "q25": q25, "q75": q75, "iqr": q75 - q25}


def _group_stats(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if not r.get("error")]
    reached = sum(1 for r in ok if r.get("reached_goal"))
    collided = [r for r in ok if r.get("collisions") is not None]
    out: dict[str, Any] = {
        "episodes": len(rows),
        "errors": len(rows) - len(ok),
        "reached": reached,
        "success_rate": reached / len(rows) if rows else None,
        "collisions_mean": (
            sum(r["collisions"] for r in collided) / len(collided) if collided else None
        ),
        "collision_rate": (
            sum(1 for r in collided if r["collisions"] > 0) / len(collided) if collided else None
        ),
        # Totals of the two kinds (rows written before the kinds existed have neither).
        "at_fault_contacts": sum(int(r.get("at_fault_contacts") or 0) for r in collided),
        "passive_contacts": sum(int(r.get("passive_contacts") or 0) for r in collided),
    }
    for metric in SPREAD_METRICS:
        values = [r.get(metric) for r in ok]
        if metric == "travel_time_s":
            values = [r.get(metric) for r in ok if r.get("reached_goal")]
        for stat, value in spread(values).items():
            out[f"{metric}_{stat}"] = value
    return out


def summarise(
    rows: Sequence[Mapping[str, Any]], axes: Sequence[str] | None = None
) -> list[dict[str, Any]]:
    """The summary table: one entry per axis, per axis value, per controller.

    Args:
        rows: Results rows (see :func:`khepera_mj.sweep.read_results`).
        axes: The parameter columns to group by, one at a time (default: :func:`swept_axes`);
            with none, one group per controller (``axis`` and ``value`` None).

    Returns:
        Entries sorted by axis (in ``axes`` order), value (numbers ascending) and controller,
        each with ``axis``, ``value``, ``controller``, ``episodes``, ``errors``, ``reached``,
        ``success_rate`` (reached / episodes, failed rows included), ``collisions_mean`` and
        ``collision_rate`` (fraction with at least one collision) over rows without an error,
        and for each of :data:`SPREAD_METRICS` the keys ``METRIC_n``, ``_median``, ``_q25``,
        ``_q75`` and ``_iqr`` (``travel_time_s`` over the episodes that reached the goal).
    """
    axes = swept_axes(rows) if axes is None else list(axes)
    controllers = sorted({controller(r) for r in rows})
    table = []
    for axis in axes or [None]:
        values: dict[str, Any] = {}
        for row in rows:
            value = row.get(axis) if axis else None
            values.setdefault(_canonical(value), value)
        for value in sorted(values.values(), key=_sort_key):
            for name in controllers:
                group = [
                    r
                    for r in rows
                    if controller(r) == name
                    and (axis is None or _canonical(r.get(axis)) == _canonical(value))
                ]
                if group:
                    table.append(
                        {"axis": axis, "value": value, "controller": name, **_group_stats(group)}
                    )
    return table


def format_summary(table: Sequence[Mapping[str, Any]]) -> str:
    """The summary as plain text: one block per axis."""

    def num(value, scale=1.0, digits=1):
        return "-" if value is None else f"{value * scale:.{digits}f}"

    header = (
        "controller",
        "value",
        "episodes",
        "errors",
        "success %",
        "collisions",
        "collided %",
        "at fault",
        "passive",
        "tracking_rmse mm [IQR]",
        "travel s [IQR]",
    )
    lines: list[str] = []
    for axis, entries in itertools.groupby(table, key=lambda e: e["axis"]):
        entries = list(entries)
        body = [
            (
                e["controller"],
                "all" if axis is None else _value_text(e["value"]),
                str(e["episodes"]),
                str(e["errors"]),
                num(e["success_rate"], 100, 0),
                num(e["collisions_mean"], 1, 2),
                num(e["collision_rate"], 100, 0),
                str(e["at_fault_contacts"]),
                str(e["passive_contacts"]),
                f"{num(e['tracking_rmse_m_median'], 1000)} [{num(e['tracking_rmse_m_iqr'], 1000)}]",
                f"{num(e['travel_time_s_median'])} [{num(e['travel_time_s_iqr'])}]",
            )
            for e in entries
        ]
        widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(header)]
        if lines:
            lines.append("")
        lines.append(f"by {axis}" if axis else "all episodes")
        lines.append("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)).rstrip())
        lines.append("  ".join("-" * w for w in widths))
        lines.extend(
            "  ".join(c.ljust(w) for c, w in zip(b, widths, strict=True)).rstrip() for b in body
        )
    lines += [
        "",
        "key: success %: episodes that reached the goal; collisions: mean contact events per "
        "episode; collided %: episodes with a contact; at fault / passive: contact events in all "
        "(the robot drove into the obstacle faster than 0.02 m/s / it was at rest or moving "
        "away); tracking_rmse: median over the episodes "
        "of the RMS distance to the reference point while tracking (mm), [inter-quartile "
        "range]; travel s: median time to the goal of the episodes that reached it",
    ]
    return "\n".join(lines)


def _value_text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value)


def _numeric(rows: Sequence[Mapping[str, Any]], axis: str) -> bool:
    values = [r.get(axis) for r in rows]
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def figure_notes(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """What :func:`plot_study` will draw for these rows and why, one sentence per line."""
    axes = swept_axes(rows)
    numeric = [a for a in axes if _numeric(rows, a)]
    categorical = [a for a in axes if a not in numeric]
    notes = []
    if numeric:
        notes.append("one figure per numeric axis: " + ", ".join(numeric) + " (metrics against it)")
    if categorical:
        notes.append(
            "no figure against "
            + ", ".join(categorical)
            + ": not numeric (the table above compares its values)"
        )
    if not axes:
        notes.append("no figure: no parameter takes more than one value in these rows")
    return notes


MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def plot_study(
    rows: Sequence[Mapping[str, Any]], figure_dir: str | Path, title: str | None = None
) -> list[Path]:
    """Writes one PNG per numeric axis: each metric of :data:`FIGURE_PANELS` against the axis.

    One line per controller (and per value of the other non-numeric axes, as line styles, when
    they have at most four combinations); the band is the inter-quartile range across the
    pooled episodes. A numeric axis whose positive values span a factor of ten or more is drawn
    on a log scale. A panel whose values are the same everywhere (odometry drift under ground
    truth) is left out. Each line has its own marker, drawn smaller than the one before, so
    that lines with identical values stay visible one inside the other.

    Returns:
        The written files, ``<figure_dir>/<study>_<axis>.png`` (none without a numeric axis:
        :func:`figure_notes` says why).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure_dir = Path(figure_dir)
    figure_dir.mkdir(parents=True, exist_ok=True)
    study = title or str(rows[0].get("study", "study"))
    axes = swept_axes(rows)
    numeric = [a for a in axes if _numeric(rows, a)]
    categorical = [a for a in axes if a not in numeric]
    combos = sorted(
        {tuple(_canonical(r.get(a)) for a in categorical) for r in rows}, key=lambda c: c
    )
    split = categorical if 1 < len(combos) <= 4 else []
    styles = ("-", "--", ":", "-.")
    written = []
    for axis in numeric:
        xs = sorted({float(r[axis]) for r in rows})
        lines = sorted({(controller(r), tuple(_canonical(r.get(a)) for a in split)) for r in rows})
        controllers = sorted({c for c, _ in lines})
        style_of = {combo: styles[i % 4] for i, combo in enumerate(sorted({s for _, s in lines}))}
        # Every line's values per panel first, to leave out the panels that do not vary.
        curves: dict[str, list[tuple[str, tuple, list, list, list]]] = {
            m: [] for m, _, _ in FIGURE_PANELS
        }
        for name, combo in lines:
            group = [
                r
                for r in rows
                if controller(r) == name and tuple(_canonical(r.get(a)) for a in split) == combo
            ]
            for metric, _, scale in FIGURE_PANELS:
                med, low, high = [], [], []
                for x in xs:
                    at = [r for r in group if float(r[axis]) == x]
                    stats = _group_stats(at) if at else {}
                    if metric in RATE_METRICS:
                        value = stats.get(metric)
                        med.append(value if value is not None else math.nan)
                        low.append(math.nan)
                        high.append(math.nan)
                        continue
                    med.append(_or_nan(stats.get(f"{metric}_median"), scale))
                    low.append(_or_nan(stats.get(f"{metric}_q25"), scale))
                    high.append(_or_nan(stats.get(f"{metric}_q75"), scale))
                curves[metric].append((name, combo, med, low, high))
        shown = [
            panel
            for panel in FIGURE_PANELS
            if _varies([v for c in curves[panel[0]] for v in (*c[2], *c[3], *c[4])])
        ]
        if not shown:
            continue
        cols = {1: 1, 2: 2, 4: 2}.get(len(shown), 3)
        n_rows = math.ceil(len(shown) / cols)
        fig, panels = plt.subplots(
            n_rows,
            cols,
            figsize=(4.2 * cols + 2.6, 3.4 * n_rows + 0.6),
            squeeze=False,
            constrained_layout=True,
        )
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for panel, (metric, ylabel, _) in zip(panels.flat, shown, strict=False):
            for k, (name, combo, med, low, high) in enumerate(curves[metric]):
                label = name + "".join(
                    f", {json.loads(v) if isinstance(json.loads(v), str) else v}" for v in combo
                )
                colour = colours[controllers.index(name) % len(colours)]
                panel.plot(
                    xs,
                    med,
                    marker=MARKERS[k % len(MARKERS)],
                    ms=max(3.0, 9.0 - 1.5 * k),
                    mfc="none" if k % 2 else colour,
                    lw=max(0.8, 2.2 - 0.4 * k),
                    color=colour,
                    linestyle=style_of[combo],
                    label=label,
                )
                if metric not in RATE_METRICS:
                    panel.fill_between(xs, low, high, color=colour, alpha=0.15, linewidth=0)
            panel.set_ylabel(ylabel)
            panel.set_xlabel(axis)
            if min(xs) > 0 and max(xs) / min(xs) >= 10:
                panel.set_xscale("log")
                panel.set_xticks(xs, [f"{x:g}" for x in xs])
                panel.minorticks_off()
            panel.grid(True, alpha=0.3)
            if metric in RATE_METRICS:
                panel.set_ylim(-0.05, 1.05)
        for panel in list(panels.flat)[len(shown) :]:
            panel.set_visible(False)
        handles, labels = panels.flat[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside right upper", fontsize=8)
        left_out = [label for metric, label, _ in FIGURE_PANELS if (metric, label, _) not in shown]
        fig.suptitle(
            f"{study}: metrics against {axis} (median, band: inter-quartile range; rates are"
            " fractions of the episodes)"
            + (f"\nthe same in every group, not drawn: {', '.join(left_out)}" if left_out else "")
        )
        path = figure_dir / f"{study}_{axis}.png"
        try:
            with atomic_output(path) as tmp:
                fig.savefig(tmp, dpi=110, bbox_inches="tight", pad_inches=0.1)
        finally:
            plt.close(fig)
        written.append(path)
    return written


def _varies(values: Sequence[float]) -> bool:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return len(finite) > 0 and max(finite) - min(finite) > 1e-12 * max(1.0, abs(max(finite)))


def _or_nan(value: float | None, scale: float) -> float:
    return math.nan if value is None else value * scale
