"""Figures of a run from its RunData/RunScore: trajectories, target ages, metric box plots.

Agg backend objects only (no pyplot state): safe in any process, headless.
Map drawing is ellipsoid_map.drawing's.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ellipsoid_map import drawing

from .run_data import RunData
from .scoring import RunScore, age_series, visited_ticks_by_target

# Paper Fig. 1 region colours first (red, green, blue, cyan), then more.
TRACKER_COLORS = ("#e41a1c", "#33a02c", "#1f78b4", "#17becf", "#ff7f00", "#984ea3", "#a65628", "#f781bf")


def tracker_color(i: int) -> str:
    return TRACKER_COLORS[i % len(TRACKER_COLORS)]


def new_figure(width_in: float, height_in: float) -> tuple[Figure, Any]:
    fig = Figure(figsize=(width_in, height_in))
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot(1, 1, 1)


def map_extent(run: RunData) -> tuple[float, float, float, float]:
    b = run.obstacle_map.bounds
    return float(b[0, 0]), float(b[0, 1]), float(b[1, 0]), float(b[1, 1])


def draw_regions(ax: Any, run: RunData) -> bool:
    """Ellipsoids coloured by static owner (partition); neutral when no static owner. True if coloured."""
    owners = run.partition
    if owners is None or len(owners) != len(run.ellipsoids) or not np.any(owners >= 0):
        drawing.draw_ellipsoids(ax, run.ellipsoids, facecolor="#999999", edgecolor="#999999", alpha=0.12)
        return False
    for i in sorted(set(int(o) for o in owners)):
        group = [e for e, o in zip(run.ellipsoids, owners, strict=True) if int(o) == i]
        color = "#999999" if i < 0 else tracker_color(i)
        drawing.draw_ellipsoids(ax, group, facecolor=color, edgecolor=color, alpha=0.16)
    return True


def draw_map(ax: Any, run: RunData, regions: bool = True) -> bool:
    drawing.draw_bounds(ax, run.obstacle_map)
    coloured = draw_regions(ax, run) if regions else False
    drawing.draw_obstacles(ax, run.obstacle_map)
    x0, x1, y0, y1 = map_extent(run)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return coloured


def trajectories_figure(run: RunData, path: Path) -> Path:
    fig, ax = new_figure(7.5, 7.5)
    coloured = draw_map(ax, run)
    for j in range(run.num_targets):
        xy = run.target_xy[:, j]
        ax.plot(xy[:, 0], xy[:, 1], color="#555555", linewidth=0.6, alpha=0.7, zorder=5)
        ax.plot(xy[-1, 0], xy[-1, 1], "o", color="#d62728", markersize=3, zorder=6)
    for i in range(run.num_trackers):
        xy = run.tracker_states[:, i, :2]
        ax.plot(xy[:, 0], xy[:, 1], color=tracker_color(i), linewidth=1.3, zorder=7, label=f"tracker {i}")
        ok = np.flatnonzero(np.isfinite(xy[:, 0]))
        if ok.size:
            ax.plot(*xy[ok[0]], "s", color=tracker_color(i), markersize=6, zorder=8)
            ax.plot(*xy[ok[-1]], "o", color="black", markersize=5, zorder=8)
    regions = "static regions by colour" if coloured else "no static regions"
    ax.set_title(f"{run.method}: trajectories ({regions}; targets grey, end red)", fontsize=9)
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    return path


def ages_figure(run: RunData, score: RunScore, path: Path) -> Path:
    events = {(v.tick, v.tracker, v.target) for v in run.visits_topic}
    visited = visited_ticks_by_target(events, run.num_targets)
    t = (run.ticks - run.first_tick) * run.dt_s
    fig, ax = new_figure(9, 4.5)
    cmap = __import__("matplotlib").colormaps["tab20"]
    for j in range(run.num_targets):
        ax.plot(t, age_series(visited[j], run.first_tick, run.last_tick, run.dt_s), linewidth=0.9,
                color=cmap(j % 20), label=f"{j}")
    m = score.monitoring
    ax.axhline(m.age_mean_s, color="black", linestyle="--", linewidth=1, label=f"mean {m.age_mean_s:.1f} s")
    ax.set_xlabel("simulated time [s]")
    ax.set_ylabel("age: time since last visit [s]")
    ax.set_title(f"{run.method}: age of each target (max {m.age_max_s:.1f} s)", fontsize=9)
    ax.legend(ncol=8, fontsize=6, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    return path


def metric_boxplots(scores: Sequence[RunScore], path: Path) -> Path:
    """Box plots of the per-target age/gap metrics, one box per method (all runs of it pooled)."""
    methods = sorted({s.method for s in scores})
    metrics = (("age_mean_s", "mean age [s]"), ("age_max_s", "max age [s]"),
               ("gap_mean_s", "mean gap between visits [s]"), ("gap_max_s", "max gap between visits [s]"))
    fig = Figure(figsize=(3.2 * len(metrics), 4.2))
    FigureCanvasAgg(fig)
    runs = {m: sum(1 for s in scores if s.method == m) for m in methods}
    for k, (name, label) in enumerate(metrics):
        ax = fig.add_subplot(1, len(metrics), k + 1)
        data = [[getattr(t, name) for s in scores if s.method == m for t in s.monitoring.per_target] for m in methods]
        ax.boxplot(data, tick_labels=[f"{m}\n({runs[m]} runs)" for m in methods])
        ax.set_ylabel(label)
        ax.tick_params(axis="x", labelsize=6, rotation=20)
    fig.suptitle("per-target metrics by method", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    return path
