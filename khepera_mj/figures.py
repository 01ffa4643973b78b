"""Figures like the paper's, drawn with matplotlib (Agg backend, PNG files).

- :func:`plot_plan`: the off-line phase (Figs. 4-8): nodes, edge control points, roadmap, route,
  and the route's curvature against arc length in a panel below.
- :func:`plot_episode`: trajectory over the reference with obstacles and avoidance segments
  (Figs. 27-43), tracking errors x_e, y_e, a_e (Figs. 15, 18) and wheel speeds (Figs. 16, 19).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib import patches

from khepera_mj.navigation import Mode, mode_family
from khepera_mj.output import atomic_output
from khepera_mj.scenario import Scenario
from planners.trajectory import ReferenceTrajectory
from planners.world import Box, Circle

KNOWN_COLOUR = "#8c5ac0"
UNEXPECTED_COLOUR = "#3a9b4a"
MOVING_COLOUR = "#e08a26"


def _draw_shape(ax, shape: Box | Circle, colour: str, filled: bool = True, **kwargs) -> None:
    style = {"facecolor": colour if filled else "none", "edgecolor": colour, "lw": 1.5}
    style.update(kwargs)
    if isinstance(shape, Box):
        ax.add_patch(
            patches.Rectangle(
                (shape.x_min_m, shape.y_min_m),
                shape.x_max_m - shape.x_min_m,
                shape.y_max_m - shape.y_min_m,
                **style,
            )
        )
    else:
        ax.add_patch(patches.Circle((shape.x_m, shape.y_m), shape.radius_m, **style))


def draw_world(ax, scenario: Scenario, unexpected: bool = True) -> None:
    """Arena outline, known obstacles (purple) and, optionally, unexpected ones (green)."""
    width, height = scenario.arena_size_m
    ax.add_patch(patches.Rectangle((0, 0), width, height, fill=False, edgecolor="k", lw=2))
    for shape in scenario.known:
        _draw_shape(ax, shape, KNOWN_COLOUR, alpha=0.85)
    if unexpected:
        for item in scenario.unexpected:
            colour = MOVING_COLOUR if item.moving is not None else UNEXPECTED_COLOUR
            _draw_shape(ax, item.shape, colour, alpha=0.85)
            if item.moving is not None:
                path = np.asarray(item.moving.path_m)
                ax.plot(path[:, 0], path[:, 1], ls=":", color=MOVING_COLOUR, lw=1.5)
    sx, sy, _ = scenario.start_pose
    gx, gy = scenario.goal_xy_m
    ax.plot(sx, sy, "o", color="tab:blue", mec="white", mew=1.5, ms=10, label="start", zorder=9)
    ax.plot(gx, gy, "X", color="tab:red", mec="black", mew=1.0, ms=13, label="goal", zorder=9)
    ax.set_xlim(-0.1, width + 0.1)
    ax.set_ylim(-0.1, height + 0.1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def obstacle_handles(scenario: Scenario, unexpected: bool = True) -> list:
    """Legend entries (proxy patches) for the obstacle kinds present in the scenario."""
    handles = [
        patches.Patch(color=KNOWN_COLOUR, alpha=0.85, label="known obstacle (planned around)")
    ]
    if unexpected:
        if any(item.moving is None for item in scenario.unexpected):
            handles.append(
                patches.Patch(color=UNEXPECTED_COLOUR, alpha=0.85, label="unexpected obstacle")
            )
        if any(item.moving is not None for item in scenario.unexpected):
            handles.append(
                patches.Patch(color=MOVING_COLOUR, alpha=0.85, label="moving obstacle (: its path)")
            )
    return handles


def _legend_outside(ax, extra: Sequence = (), **kwargs) -> None:
    """The axes' legend (plus ``extra`` handles) to the right of the axes, outside them."""
    handles, _ = ax.get_legend_handles_labels()
    ax.legend(
        handles=[*handles, *extra],
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        borderaxespad=0.0,
        fontsize=8,
        **kwargs,
    )


NODE_LABELS_UP_TO = 20
"""The plan figure labels its nodes P1, P2, ... up to this many nodes."""


def plot_plan(scenario: Scenario, plan, trajectory, path: str | Path) -> Path:
    """The off-line phase as in the paper's Figs. 4-8, written to a PNG.

    Args:
        scenario: The scenario (for the map, start and goal).
        plan: The :class:`planners.roadmap.Plan`.
        trajectory: The :class:`planners.trajectory.ReferenceTrajectory` built from it.
        path: Output PNG path.
    """
    fig = plt.figure(figsize=(9.5, 8.8), layout="constrained")
    grid = fig.add_gridspec(2, 1, height_ratios=(7.0, 1.6))
    ax = fig.add_subplot(grid[0])
    draw_world(ax, scenario, unexpected=False)
    draw_curvature(fig.add_subplot(grid[1]), plan, trajectory)
    for k, edge in enumerate(plan.edges):
        pts = _edge_curve(edge)
        label = f"roadmap ({len(plan.edges)} B-spline edges)" if k == 0 else None
        ax.plot(pts[:, 0], pts[:, 1], color="0.55", lw=0.5, alpha=0.7, zorder=1, label=label)
    nodes = np.asarray(plan.nodes)
    ax.plot(
        nodes[:, 0],
        nodes[:, 1],
        "o",
        color="0.25",
        ms=3.5,
        label=f"{len(nodes)} nodes",
        zorder=3,
    )
    if len(nodes) <= NODE_LABELS_UP_TO:
        for i, (x, y) in enumerate(nodes):
            ax.annotate(f"P{i + 1}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=8)
    route = trajectory.polyline(step_m=0.01)
    ax.plot(route[:, 0], route[:, 1], color="tab:red", lw=2.2, label="route (B-spline)", zorder=4)
    cps = np.asarray(plan.control_points)
    ax.plot(
        cps[:, 0],
        cps[:, 1],
        "s",
        mfc="none",
        color="tab:green",
        ms=4 if len(cps) <= 150 else 1.5,  # a smoothed route has one every centimetre or so
        mew=0.8,
        label=f"{len(cps)} control points",
        zorder=5,
    )
    ax.set_title(
        f"{scenario.name}: route {plan.length_m:.2f} m, "
        f"{plan.ratio:.3f} x the shortest ({plan.optimal_length_m:.2f} m)"
    )
    _legend_outside(ax, obstacle_handles(scenario, unexpected=False))
    return _save(fig, path)


def draw_curvature(ax, plan, trajectory, step_m: float = 0.002) -> None:
    """The route's signed curvature against arc length (a small panel under the plan), so a
    reader sees where it is continuous; the title gives the largest sharpness |dkappa/ds| on
    the planner's 1 mm check samples and the bound it was planned for."""
    s = np.linspace(0.0, trajectory.length_m, max(2, int(trajectory.length_m / step_m)) + 1)
    kappa = [trajectory.sample_at_arclength(float(v)).curvature_1pm for v in s]
    ax.plot(s, kappa, color="tab:red", lw=1.0)
    ax.axhline(0.0, color="0.6", lw=0.6)
    bound = plan.params.sharpness_1pm2 if plan.method == "smoothed" else None
    limit = f" (bound {bound:.0f})" if bound is not None else " (not smoothed)"
    ax.set_title(
        f"curvature along the route: max |dk/ds| {plan.max_sharpness_1pm2:.0f} 1/m^2{limit}",
        fontsize=9,
    )
    ax.set_xlabel("arc length s (m)")
    ax.set_ylabel("curvature (1/m)")
    ax.set_xlim(0.0, trajectory.length_m)
    ax.grid(alpha=0.3)


def _edge_curve(edge) -> np.ndarray:
    samples = getattr(edge, "samples", None)
    if samples is not None:
        return np.asarray(samples)
    return np.asarray(edge.control_points)


def plot_episode(
    scenario: Scenario,
    trajectory,
    series: dict[str, np.ndarray],
    path: str | Path,
    title: str = "",
    replanned: Sequence[ReferenceTrajectory] = (),
) -> Path:
    """Trajectory, tracking errors and wheel speeds of one episode, written to a PNG.

    ``replanned``: the routes planned anew after a stall (``NavigationTask.replanned_routes``),
    drawn dashed over the off-line ``trajectory``. Where the robot navigated on its own estimate
    (odometry), the estimated path is drawn beside the true one."""
    fig = plt.figure(figsize=(15, 7.5), layout="constrained")
    grid = fig.add_gridspec(3, 2, width_ratios=(1.45, 1.0))
    ax = fig.add_subplot(grid[:, 0])
    draw_world(ax, scenario)
    ref = trajectory.polyline(step_m=0.01)
    ax.plot(ref[:, 0], ref[:, 1], color="tab:red", lw=1.6, label="reference")
    for k, route in enumerate(replanned):
        line = route.polyline(step_m=0.01)
        label = "replanned" if k == 0 else None
        ax.plot(line[:, 0], line[:, 1], color="tab:orange", lw=1.4, ls="--", label=label)
    pose = series["pose"]
    mode = series["mode"]
    if len(pose):
        for segment, avoiding in _segments(mode_family(mode) == Mode.AVOIDING):
            pts = pose[segment]
            ax.plot(
                pts[:, 0],
                pts[:, 1],
                color="tab:blue" if avoiding else "tab:green",
                lw=2.0 if avoiding else 1.4,
            )
        ax.plot([], [], color="tab:green", label="driven, tracking")
        ax.plot([], [], color="tab:blue", lw=2.0, label="driven, avoiding")
        estimate = series.get("pose_estimate")
        if (
            estimate is not None
            and len(estimate)
            and not np.allclose(estimate[:, :2], pose[:, :2], atol=1e-4)
        ):
            ax.plot(
                estimate[:, 0],
                estimate[:, 1],
                color="0.2",
                lw=1.1,
                ls="--",
                label="where it believed it was (odometry)",
            )
            ax.plot(estimate[-1, 0], estimate[-1, 1], "o", mfc="none", mec="0.2", ms=8)
            ax.plot(pose[-1, 0], pose[-1, 1], "o", color="tab:green", ms=5)
    _legend_outside(ax, obstacle_handles(scenario))
    ax.set_title(_wrap(title or scenario.name, 70), fontsize=11)

    t = series["time_s"]
    err = series["error"]
    ax1 = fig.add_subplot(grid[0, 1])
    if len(t):
        ax1.plot(t, err[:, 0] * 1000, label="x_e")
        ax1.plot(t, err[:, 1] * 1000, label="y_e")
    ax1.set_ylabel("error (mm)")
    _shade(ax1, t, mode)
    ax1.legend(
        handles=[
            *ax1.get_legend_handles_labels()[0],
            patches.Patch(color="tab:blue", alpha=0.12, label="avoiding (shaded)"),
        ],
        fontsize=8,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        borderaxespad=0.0,
    )
    ax2 = fig.add_subplot(grid[1, 1], sharex=ax1)
    if len(t):
        ax2.plot(t, np.degrees(err[:, 2]), color="tab:purple", label="a_e")
    ax2.set_ylabel("heading error (deg)")
    ax2.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    _shade(ax2, t, mode)
    ax3 = fig.add_subplot(grid[2, 1], sharex=ax1)
    wheels = series["wheel_speed_mps"]
    if len(t):
        ax3.plot(t, wheels[:, 0], label="V_L")
        ax3.plot(t, wheels[:, 1], label="V_R")
    ax3.set_ylabel("wheel speed (m/s)")
    ax3.set_xlabel("time (s)")
    ax3.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    _shade(ax3, t, mode)
    return _save(fig, path)


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width, break_on_hyphens=False))


def _segments(flags: np.ndarray) -> list[tuple[slice, bool]]:
    """Runs of equal flags as (slice, flag), each overlapping the next by one sample."""
    if len(flags) == 0:
        return []
    edges = np.flatnonzero(np.diff(flags.astype(int))) + 1
    starts = np.concatenate(([0], edges))
    ends = np.concatenate((edges, [len(flags)]))
    return [
        (slice(s, min(e + 1, len(flags))), bool(flags[s]))
        for s, e in zip(starts, ends, strict=True)
    ]


def _shade(ax, t: np.ndarray, mode: np.ndarray) -> None:
    for segment, avoiding in _segments(mode_family(mode) == Mode.AVOIDING):
        if avoiding:
            ax.axvspan(t[segment][0], t[segment][-1], color="tab:blue", alpha=0.12, lw=0)
    ax.grid(alpha=0.3)


COMPARISON_PANELS = (
    ("travel_time_s", "travel time (s)", 1.0),
    ("tracking_rmse_m", "tracking_rmse (mm):\nto the reference point, while tracking", 1000.0),
    ("collisions", "contacts", 1.0),
)


def plot_comparison(rows: Sequence[dict], path: str | Path, title: str = "") -> Path:
    """Bars per tracker x avoider pair for each scenario: travel time, tracking error, contacts.

    A pair that missed the goal has no travel-time bar and a red x where it would stand; bars
    of runs with a contact are hatched and their count is written above them."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    pairs = list(dict.fromkeys(f"{r['tracker']} + {r['avoider']}" for r in rows))
    fig, axes = plt.subplots(
        len(COMPARISON_PANELS),
        1,
        figsize=(max(7, 1.3 * len(scenarios) * len(pairs) / 2 + 3), 8),
        sharex=True,
        layout="constrained",
    )
    width = 0.8 / max(len(pairs), 1)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (metric, ylabel, scale) in zip(axes, COMPARISON_PANELS, strict=True):
        for j, pair in enumerate(pairs):
            xs = np.arange(len(scenarios)) + j * width
            for x, name in zip(xs, scenarios, strict=True):
                match = [
                    r
                    for r in rows
                    if r["scenario"] == name and f"{r['tracker']} + {r['avoider']}" == pair
                ]
                if not match:
                    continue
                r = match[0]
                value = r.get(metric)
                hatch = "//" if r.get("collisions") else None
                if value is None or (isinstance(value, float) and np.isnan(value)):
                    ax.plot(x, 0, "x", color="tab:red", ms=9, mew=2)
                    continue
                ax.bar(
                    x,
                    value * scale,
                    width,
                    color=colours[j % len(colours)],
                    hatch=hatch,
                    edgecolor="white" if hatch else None,
                )
                if metric == "collisions" and value:
                    ax.annotate(f"{value}", (x, value), ha="center", va="bottom", fontsize=8)
        ax.set_ylabel(ylabel, fontsize=9)
        ax.grid(axis="y", alpha=0.3)
        ax.set_ylim(bottom=0, top=max(ax.get_ylim()[1], 1.0))
        if metric == "collisions":
            ax.yaxis.get_major_locator().set_params(integer=True)
    axes[-1].set_xticks(np.arange(len(scenarios)) + 0.4 - width / 2, scenarios)
    handles = [
        patches.Patch(color=colours[j % len(colours)], label=pair) for j, pair in enumerate(pairs)
    ]
    handles += [
        plt.Line2D([], [], ls="", marker="x", color="tab:red", mew=2, label="missed the goal"),
        patches.Patch(facecolor="0.6", hatch="//", edgecolor="white", label="run with contacts"),
    ]
    axes[0].legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=8,
        borderaxespad=0.0,
    )
    fig.suptitle("tracker x avoider pairs" + (f", {title}" if title else ""))
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    """Saves and closes the figure; the file appears complete or not at all."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_output(out) as tmp:
            # Tight: a legend placed outside its axes is kept whole (constrained layout does
            # not always make room for it).
            fig.savefig(tmp, dpi=110, bbox_inches="tight", pad_inches=0.1)
    finally:
        plt.close(fig)
    return out
