"""The README's results section: the paper's claims beside what this package measures.

``khepera-mj results`` runs the episodes behind each claim (headless, seed 0), prints a Markdown
table and, with ``--readme README.md``, rewrites the block between the markers
``<!-- results:begin -->`` and ``<!-- results:end -->`` in place.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from khepera_mj.errors import UserInputError
from khepera_mj.output import check_output_path, write_text

BEGIN = "<!-- results:begin -->"
END = "<!-- results:end -->"
COMMAND = "khepera-mj results --readme README.md"


def _fmt(value: Any, scale: float = 1.0, digits: int = 1, unit: str = "") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "not reached"
    return f"{value * scale:.{digits}f}{unit}"


PAPER_ROUTE = {"planner.shortcut": False}
"""Overrides that give the paper's own planner (no shortcutting of the Dijkstra route)."""


def collect(
    run: Callable[..., dict[str, Any]] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Runs every episode the claims need and returns their metrics, keyed by name.

    The tracking claims are measured on two references: the default route (the optimum found
    by shortcutting, its corners clothoid transitions of bounded sharpness) and the paper's own
    planner's route
    (a B-spline through the roadmap nodes, keyed ``paper-tracking@paper-route``).

    Args:
        run: ``run(scenario, tracker, avoider, overrides) -> metrics``; default: a headless
            episode.
        progress: Called with a label before each episode.
    """
    if run is None:
        from khepera_mj.evaluation import evaluate

        def run(scenario: str, tracker: str, avoider: str, overrides: dict) -> dict[str, Any]:
            return evaluate(
                scenario, tracker=tracker, avoider=avoider, seed=0, overrides=overrides
            ).metrics

    wanted = [("paper-tracking", t, "fuzzy", "", {}) for t in ("smc", "fuzzy", "kanayama")]
    wanted += [
        ("paper-tracking", t, "fuzzy", "@paper-route", PAPER_ROUTE) for t in ("smc", "fuzzy")
    ]
    for scenario in ("paper-s1", "paper-s2", "paper-s3", "paper-s4"):
        wanted += [(scenario, "smc", a, "", {}) for a in ("fuzzy", "wall-following")]
    out: dict[str, Any] = {}
    for scenario, tracker, avoider, variant, overrides in wanted:
        if progress is not None:
            progress(f"{scenario}{variant} {tracker} + {avoider}")
        out[f"{scenario}{variant}/{tracker}/{avoider}"] = run(scenario, tracker, avoider, overrides)
    out["plans"] = _plans()
    return out


def _plans() -> dict[str, tuple[float, float, int]]:
    """Planned length over the optimum for paper-s1, with and without shortcutting."""
    from khepera_mj.scenario import apply_overrides, load_scenario
    from khepera_mj.task import plan_reference

    result = {}
    for shortcut in (False, True):
        scenario = apply_overrides(load_scenario("paper-s1"), {"planner.shortcut": shortcut})
        plan, _ = plan_reference(scenario)
        result["on" if shortcut else "off"] = (
            plan.ratio,
            plan.length_m,
            len(plan.control_points),
        )
    return result


def markdown(data: dict[str, Any]) -> str:
    """The results table in Markdown, from :func:`collect`'s output."""
    smc = data["paper-tracking/smc/fuzzy"]
    fuzzy = data["paper-tracking/fuzzy/fuzzy"]
    kan = data["paper-tracking/kanayama/fuzzy"]
    psmc = data["paper-tracking@paper-route/smc/fuzzy"]
    pfuzzy = data["paper-tracking@paper-route/fuzzy/fuzzy"]

    def mm(m: dict[str, Any], key: str) -> str:
        return f"{_fmt(m[key], 1000)} mm"

    def accel(m: dict[str, Any]) -> str:
        return f"{_fmt(m['wheel_speed_variation'], 1, 3)}"

    steadier = [a["wheel_speed_variation"] < b["wheel_speed_variation"] for a, b in
                ((smc, fuzzy), (psmc, pfuzzy))]  # fmt: skip
    rows = [
        "| paper's claim | paper's figure | measured here | holds? |",
        "| --- | --- | --- | --- |",
        (
            "| SMC tracks the reference more precisely than the fuzzy tracker (tracking-only "
            "scenario) | errors smaller and steadier (Figs. 15, 18) | RMS error to the reference "
            f"point: SMC {mm(smc, 'tracking_rmse_m')}, fuzzy {mm(fuzzy, 'tracking_rmse_m')} "
            f"(Kanayama {mm(kan, 'tracking_rmse_m')}); to the path: SMC "
            f"{mm(smc, 'cross_track_rmse_m')}, fuzzy {mm(fuzzy, 'cross_track_rmse_m')}. On the "
            f"paper's planner's route: SMC {mm(psmc, 'tracking_rmse_m')}, fuzzy "
            f"{mm(pfuzzy, 'tracking_rmse_m')} | "
            f"{_yes(smc['tracking_rmse_m'] < fuzzy['tracking_rmse_m'])} / "
            f"{_yes(psmc['tracking_rmse_m'] < pfuzzy['tracking_rmse_m'])} |"
        ),
        (
            "| SMC's wheel velocities are steadier | Figs. 16, 19 | mean abs wheel acceleration "
            f"(m/s^2), default route (clothoid corners): SMC {accel(smc)}, fuzzy {accel(fuzzy)}, "
            f"the reference itself {_fmt(smc['reference_wheel_speed_variation'], 1, 3)}; "
            f"paper's planner's route: SMC {accel(psmc)}, fuzzy {accel(pfuzzy)}, "
            f"the reference {_fmt(psmc['reference_wheel_speed_variation'], 1, 3)} | "
            f"{_yes(steadier[0])} / {_yes(steadier[1])} |"
        ),
        (
            "| SMC reaches the target sooner | 1.2 vs 8.2 (unit as printed) | SMC "
            f"{_fmt(smc['travel_time_s'], unit=' s')}, fuzzy "
            f"{_fmt(fuzzy['travel_time_s'], unit=' s')}; paper's planner's route: SMC "
            f"{_fmt(psmc['travel_time_s'], unit=' s')}, fuzzy "
            f"{_fmt(pfuzzy['travel_time_s'], unit=' s')} | "
            f"{_yes(_sooner(smc, fuzzy))} / {_yes(_sooner(psmc, pfuzzy))} |"
        ),
    ]
    paper_times = {
        "paper-s1": "1447.4 s vs 1699.8 s",
        "paper-s2": "1970.7 s vs 2080.6 s",
        "paper-s3": "40.8 s vs 41.88 s",
    }
    for scenario, printed in paper_times.items():
        fz = data[f"{scenario}/smc/fuzzy"]
        wf = data[f"{scenario}/smc/wall-following"]
        rows.append(
            f"| {scenario}: SMC + fuzzy avoidance reaches the goal sooner than SMC + "
            f"wall-following | {printed} | {_fmt(fz['travel_time_s'], unit=' s')} "
            f"({fz['collisions']} contacts) vs {_fmt(wf['travel_time_s'], unit=' s')} "
            f"({wf['collisions']} contacts) | {_yes(_sooner(fz, wf))} |"
        )
    s4 = data["paper-s4/smc/fuzzy"]
    rows.append(
        "| paper-s4: the robot avoids a moving obstacle (0.3 m/s) and returns to its reference "
        f"| qualitative (Figs. 41-43) | reached: {_yes(s4['reached_goal'])}, contacts: "
        f"{s4['collisions']}, avoiding or yielding for {_fmt(s4['avoidance_time_s'], unit=' s')}, "
        f"min clearance {_fmt(s4['min_clearance_m'], 1000, 0, ' mm')} | "
        f"{_yes(s4['reached_goal'] and s4['collisions'] == 0)} |"
    )
    off, on = data["plans"]["off"], data["plans"]["on"]
    rows.append(
        "| the B-spline/Dijkstra route is distance-optimal (paper-s1) | 24 control points | "
        f"paper's method: {off[0]:.3f} x the shortest path ({off[2]} control points); "
        f"shortcut with clothoid corners (default): {on[0]:.3f} x ({on[2]} control points) | "
        f"{_yes(off[0] < 1.05)} / {_yes(on[0] < 1.05)} |"
    )
    return "\n".join(rows)


def _sooner(a: dict[str, Any], b: dict[str, Any]) -> bool:
    if a["travel_time_s"] is None:
        return False
    return b["travel_time_s"] is None or a["travel_time_s"] < b["travel_time_s"]


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


def _read_readme(path: str | Path) -> str:
    readme = Path(path)
    if readme.is_dir():
        raise UserInputError(f"--readme {path}: is a directory (expected a Markdown file)")
    try:
        text = readme.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserInputError(f"--readme {path}: no such file") from None
    except OSError as err:
        raise UserInputError(f"--readme {path}: cannot read ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise UserInputError(
            f"--readme {path}: not UTF-8 text (byte 0x{err.object[err.start]:02x} at offset "
            f"{err.start})"
        ) from None
    if BEGIN not in text or END not in text:
        raise UserInputError(f"--readme {path}: expected the markers {BEGIN} and {END}")
    return text


def check_readme(path: str | Path) -> None:
    """Checks, before any episode runs, that the README can be read, has the markers and can be
    rewritten.

    Raises:
        UserInputError: One line naming the file and what is wrong.
    """
    _read_readme(path)
    check_output_path(path, "--readme")


def write_readme(path: str | Path, table: str) -> None:
    """Replaces the results block of a README in place (atomically)."""
    text = _read_readme(path)
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    block = (
        f"{BEGIN}\nRegenerate with `{COMMAND}` (seed 0, about 40 s here). Where two "
        "verdicts stand, the first is on the default route (shortcut, clothoid corners), the "
        "second on the "
        f"paper's planner's route (`--set planner.shortcut=false`).\n\n{table}\n{END}"
    )
    write_text(path, head + block + tail, "--readme")
