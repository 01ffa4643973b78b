"""The text of ``khepera-mj run`` and ``compare``: the summary line and the comparison table."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any


def _fmt(value: Any, scale: float = 1.0, digits: int = 1, unit: str = "") -> str:
    """A number for a summary line; None and NaN (nothing measured) read ``n/a``."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value * scale:.{digits}f}{unit}"


def episode_failure(m: dict[str, Any]) -> str | None:
    """Why an episode's run failed (physics unstable, left the arena), from its metrics."""
    where = f"{m['scenario']} ({m['tracker']} + {m['avoider']}, seed {m['seed']})"
    if m.get("physics_error"):
        return (
            f"{where}: the physics went unstable at t = {_fmt(m['episode_time_s'], unit=' s')} "
            f"({m['physics_error']})"
        )
    if m.get("left_arena"):
        return (
            f"{where}: the robot was pushed out of the arena at t = "
            f"{_fmt(m['episode_time_s'], unit=' s')}"
        )
    return None


def _title(m: dict[str, Any], overrides: Sequence[str], seed: int) -> str:
    """``paper-s1: smc + fuzzy, seed 0 (navigator.speed=0.2)``: the run and its overrides."""
    title = f"{m['scenario']}: {m['tracker']} + {m['avoider']}, seed {seed}"
    return title + (f" ({', '.join(overrides)})" if overrides else "")


def summary_line(metrics: dict[str, Any], series: dict[str, Any], scenario) -> str:
    """One line on an episode: outcome, contacts, the error metrics (named as in the README)."""
    import numpy as np

    m = metrics
    if m.get("physics_error"):
        status = f"stopped: physics unstable at {_fmt(m['episode_time_s'], unit=' s')}"
    elif m.get("left_arena"):
        status = f"stopped: pushed out of the arena at {_fmt(m['episode_time_s'], unit=' s')}"
    elif m["reached_goal"]:
        status = f"reached the goal in {m['travel_time_s']:.1f} s"
    else:
        status = (
            f"did not reach the goal ({m['final_goal_distance_m']:.2f} m away after "
            f"{m['episode_time_s']:.1f} s"
        )
        estimate = series.get("pose_estimate")
        if m["localization"] != "ground-truth" and estimate is not None and len(estimate):
            believed = float(np.hypot(*(estimate[-1][:2] - np.asarray(scenario.goal_xy_m))))
            x, y = estimate[-1][:2]
            status += (
                f"; it believed it was at ({x:.2f}, {y:.2f}) m, {believed:.2f} m from the goal: "
                f"odometry drift {m['odometry_drift_m']:.2f} m"
            )
        status += ")"
    return (
        f"{m['scenario']} ({m['tracker']} + {m['avoider']}): {status}; "
        f"contacts {_contacts(m)}, tracking_rmse {_mm(m['tracking_rmse_m'])} "
        f"(to the reference point, while tracking), cross_track_rmse "
        f"{_mm(m['cross_track_rmse_m'])} (to the planned path, whole run), "
        f"avoiding {m['avoidance_time_s']:.1f} s, replans {m['replans']}, "
        f"wall time {m['wall_time_s']:.1f} s"
    )


def _contacts(m: dict[str, Any]) -> str:
    """``N`` or, with any, ``N (A at fault, P passive)``."""
    total = m["collisions"]
    if not total or "at_fault_contacts" not in m:
        return f"{total}"
    return f"{total} ({m['at_fault_contacts']} at fault, {m['passive_contacts']} passive)"


def _mm(value: float | None) -> str:
    return "-" if value is None or value != value else f"{1000 * value:.1f} mm"


COMPARE_COLUMNS: tuple[tuple[str, str, float, int, str], ...] = (
    # (header, metric key, scale, digits, what it is)
    ("reached", "reached_goal", 1.0, 0, "reached the goal within the time limit"),
    ("time_s", "travel_time_s", 1.0, 1, "time to reach the goal (s); - if missed"),
    ("contacts", "collisions", 1.0, 0, "contact events with walls or obstacles"),
    ("at_fault", "at_fault_contacts", 1.0, 0, "of them, the robot drove into (> 0.02 m/s)"),
    ("passive", "passive_contacts", 1.0, 0, "of them, the robot at rest or moving away was hit"),
    (
        "tracking_rmse_mm",
        "tracking_rmse_m",
        1000.0,
        1,
        "RMS distance to the reference point, over the tracking stretches only (mm)",
    ),
    (
        "cross_track_rmse_mm",
        "cross_track_rmse_m",
        1000.0,
        1,
        "RMS distance to the planned path, over the whole run (mm)",
    ),
    (
        "wheel_accel_mps2",
        "wheel_speed_variation",
        1.0,
        3,
        "mean |dV/dt| of both measured wheel speeds (m/s^2): lower is steadier",
    ),
    ("avoiding_s", "avoidance_time_s", 1.0, 1, "time spent avoiding (s)"),
    ("clearance_mm", "min_clearance_m", 1000.0, 0, "smallest body-to-obstacle gap (mm)"),
)
"""The columns of ``khepera-mj compare``: one definition per metric, as in ``run``."""

COMPARE_KEYS = tuple(key for _, key, _, _, _ in COMPARE_COLUMNS)
FORMATS = ("text", "markdown", "csv", "json")


def format_table(rows: Sequence[dict[str, Any]], fmt: str = "text") -> str:
    """The comparison rows as a table (the paper's section VI, measured).

    Args:
        rows: Metrics dictionaries (``evaluate(...).metrics``).
        fmt: ``text`` (aligned columns and a key), ``markdown`` (a pipe table and a key),
            ``csv`` (the metric keys as headers, SI values) or ``json`` (a list of objects).
    """
    if fmt not in FORMATS:
        raise ValueError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    names = ("scenario", "tracker", "avoider")
    if fmt == "json":
        return json.dumps(
            [{k: r.get(k) for k in (*names, "seed", *COMPARE_KEYS)} for r in rows], indent=2
        )
    if fmt == "csv":
        import csv
        import io

        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow((*names, "seed", *COMPARE_KEYS))
        for r in rows:
            writer.writerow([r.get(k) for k in (*names, "seed", *COMPARE_KEYS)])
        return out.getvalue().rstrip("\n")

    def cell(r: dict[str, Any], key: str, scale: float, digits: int) -> str:
        value = r.get(key)
        if key == "reached_goal":
            return "yes" if value else "no"
        if value is None:
            return "-"
        return f"{value * scale:.{digits}f}" if digits else f"{round(value * scale)}"

    header = (*names, *(h for h, _, _, _, _ in COMPARE_COLUMNS))
    body = [
        (
            *(str(r[k]) for k in names),
            *(cell(r, key, scale, digits) for _, key, scale, digits, _ in COMPARE_COLUMNS),
        )
        for r in rows
    ]
    widths = [max(len(row[i]) for row in (header, *body)) for i in range(len(header))]
    numeric = [False] * (len(names) + 1) + [True] * (len(COMPARE_COLUMNS) - 1)

    def line(cells: Sequence[str]) -> list[str]:
        return [
            c.rjust(w) if right else c.ljust(w)
            for c, w, right in zip(cells, widths, numeric, strict=True)
        ]

    key = [
        "scenario: the scenario's name; tracker, avoider: the pair that drove",
        *(f"{h}: {what}" for h, _, _, _, what in COMPARE_COLUMNS),
    ]
    if fmt == "markdown":
        rule = [
            ("-" * (w - 1) + ":") if right else "-" * w
            for w, right in zip(widths, numeric, strict=True)
        ]
        lines = ["| " + " | ".join(line(c)) + " |" for c in (header, *body)]
        lines.insert(1, "| " + " | ".join(rule) + " |")
        return "\n".join([*lines, "", *(f"- {k}" for k in key)])
    lines = ["  ".join(line(c)).rstrip() for c in (header, *body)]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join([*lines, "", "key:", *(f"  {k}" for k in key)])
