"""Summarises the crossings studies: a Markdown table, the worst cases and a figure.

Usage (from the repository root)::

    python benchmarks/crossings/summarise.py benchmarks/crossings/*.jsonl \
        --figure docs/media/crossings.png

Rows whose world the generator could not draw (``GenerateError``: no room for every mover to
cross the route) are left out of the tables and listed apart. Each row's world is drawn again
from its ``[meta]`` (generator, seed, options: the generator is deterministic) to read what the
row itself does not hold: each mover's speed and the angle at which its path crosses the planned
route. An episode is then described by its fastest mover and its most acute crossing; the
figure plots the contact events of each kind per episode against both.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

SPEED_BINS_MPS = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3)
ANGLE_BINS_DEG = (30.0, 45.0, 60.0, 75.0, 90.0)


def read_rows(paths: list[Path]) -> list[dict]:
    rows = []
    for path in paths:
        for line in path.read_text(encoding="utf-8").splitlines():
            if line.strip():
                rows.append(json.loads(line))
    return rows


def mover_facts(meta: dict) -> list[tuple[float, float]]:
    """(speed m/s, crossing angle deg in [0, 90]) of each mover of the row's world."""
    from khepera_mj.task import plan_reference
    from khepera_mj.worlds import OPTIONS, generate_world

    kind = meta["generator"]
    options = {
        k: v for k, v in meta.items() if k in OPTIONS and kind in OPTIONS[k].kinds and v is not None
    }
    scenario = generate_world(kind, int(meta["seed"]), options)
    _, reference = plan_reference(scenario)
    route = reference.polyline(step_m=0.005)
    facts = []
    for u in scenario.unexpected:
        if u.moving is None:
            continue
        (ax, ay), (bx, by) = u.moving.path_m[0], u.moving.path_m[-1]
        line = np.linspace((ax, ay), (bx, by), 200)
        gaps = np.hypot(*(line[:, None, :] - route[None, :, :]).transpose(2, 0, 1))
        _, j = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
        tangent = route[min(j + 1, len(route) - 1)] - route[max(j - 1, 0)]
        direction = np.array([bx - ax, by - ay])
        cosine = abs(float(tangent @ direction)) / max(
            float(np.hypot(*tangent) * np.hypot(*direction)), 1e-12
        )
        facts.append((u.moving.speed_mps, math.degrees(math.acos(min(cosine, 1.0)))))
    return facts


def pct(part: int, whole: int) -> str:
    return "-" if whole == 0 else f"{100.0 * part / whole:.1f}"


def table(rows: list[dict]) -> str:
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        groups["all"].append(r)
        groups[f"{r['tracker']}+{r['avoider']}"].append(r)
        movers = r.get("meta", {}).get("movers", "?")
        groups[f"{r['study']}, {movers} mover(s)"].append(r)
    lines = [
        "| episodes | n | goal % | no contact % | at-fault contacts | passive contacts "
        "| episodes with an at-fault contact | left arena | errors |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, group in groups.items():
        ok = [r for r in group if not r.get("error")]
        reached = sum(bool(r["reached_goal"]) for r in ok)
        clean = sum(r["collisions"] == 0 for r in ok)
        fault = sum(r["at_fault_contacts"] for r in ok)
        lines.append(
            f"| {name} | {len(group)} | {pct(reached, len(group))} | {pct(clean, len(group))} "
            f"| {fault} | {sum(r['passive_contacts'] for r in ok)} "
            f"| {sum(r['at_fault_contacts'] > 0 for r in ok)} "
            f"| {sum(bool(r['left_arena']) for r in ok)} | {len(group) - len(ok)} |"
        )
    return "\n".join(lines)


def worst(rows: list[dict], count: int = 6) -> str:
    bad = [r for r in rows if r.get("error") or not r["reached_goal"] or r["collisions"] > 0]
    bad.sort(
        key=lambda r: (
            bool(r.get("error")),
            r.get("at_fault_contacts", 0),
            not r.get("reached_goal", False),
            r.get("collisions", 0),
        ),
        reverse=True,
    )
    lines = [
        "| study | key | goal | contacts (at fault, passive) | travel s |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in bad[:count]:
        if r.get("error"):
            lines.append(f"| {r['study']} | `{r['key']}` | error: {r['error']} | - | - |")
            continue
        travel = "-" if r["travel_time_s"] is None else f"{r['travel_time_s']:.1f}"
        lines.append(
            f"| {r['study']} | `{r['key']}` | {'yes' if r['reached_goal'] else 'no'} "
            f"| {r['collisions']} ({r['at_fault_contacts']}, {r['passive_contacts']}) | {travel} |"
        )
    return "\n".join(lines)


def figure(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if not r.get("error")]
    facts = [mover_facts(r["meta"]) for r in ok]
    fastest = np.array([max(s for s, _ in f) for f in facts])
    acute = np.array([min(a for _, a in f) for f in facts])
    fault = np.array([r["at_fault_contacts"] for r in ok], dtype=float)
    passive = np.array([r["passive_contacts"] for r in ok], dtype=float)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    for ax, values, bins, label in (
        (axes[0], fastest, SPEED_BINS_MPS, "fastest mover's speed (m/s)"),
        (axes[1], acute, ANGLE_BINS_DEG, "most acute crossing angle (deg)"),
    ):
        index = np.clip(np.digitize(values, bins[1:-1]), 0, len(bins) - 2)
        centres = np.arange(len(bins) - 1)
        n = np.array([np.sum(index == i) for i in centres])
        f = np.array([fault[index == i].sum() for i in centres]) / np.maximum(n, 1)
        p = np.array([passive[index == i].sum() for i in centres]) / np.maximum(n, 1)
        ax.bar(centres, f, color="tab:red", label="at fault")
        ax.bar(centres, p, bottom=f, color="tab:orange", label="passive")
        ax.set_xticks(
            centres, [f"{bins[i]:g}-{bins[i + 1]:g}\n({n[i]})" for i in centres], fontsize=8
        )
        ax.set_xlabel(label + " (episodes)")
        ax.set_ylabel("contact events per episode")
    axes[0].legend(frameon=False)
    fig.suptitle(f"crossings: contacts by kind, {len(ok)} episodes")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", type=Path, help="results files (JSON lines)")
    parser.add_argument("--figure", type=Path, help="write the figure to this PNG")
    args = parser.parse_args()
    rows = read_rows(args.results)
    # A world the generator could not draw (no room for every mover to cross the route) is
    # no episode: it is counted apart, not as a failure of the navigation.
    undrawn = [r for r in rows if str(r.get("error") or "").startswith("GenerateError")]
    rows = [r for r in rows if r not in undrawn]
    print(table(rows))
    if undrawn:
        print(
            f"\n{len(undrawn)} rows are worlds the generator could not draw and are left out: "
            + ", ".join(sorted({r["key"].split(",navigator")[0] for r in undrawn}))
        )
    print()
    print(worst(rows))
    if args.figure:
        figure(rows, args.figure)
        print(f"\nwrote {args.figure}")


if __name__ == "__main__":
    main()
