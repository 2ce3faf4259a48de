"""GIF of a run like the paper's Fig. 7: obstacles (purple), trackers (black dots), targets
(red dots) with their viewing-cone triangles, MPC plans (green), and a dark-blue line
from each tracker to the first target of its assignment."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection, PolyCollection
from PIL import Image

from .figures import draw_map, new_figure
from .run_data import RunData
from .scoring import viewing_cone


def frame_indices(num_ticks: int, max_frames: int) -> np.ndarray:
    """Evenly spaced tick indices, first and last included, at most max_frames."""
    stride = max(1, math.ceil(num_ticks / max(1, max_frames)))
    idx = np.arange(0, num_ticks, stride)
    if idx[-1] != num_ticks - 1:
        idx = np.append(idx, num_ticks - 1)
    return idx


def cone_triangles(target_xy: np.ndarray, eta: np.ndarray, r_max_m: float, half_angle_rad: float) -> list:
    """Per target the triangle (target, two far corners of the viewing cone)."""
    tris = []
    for (x, y), e in zip(target_xy, eta, strict=True):
        if not (np.isfinite(x) and np.isfinite(e)):
            continue
        a, b = e - half_angle_rad, e + half_angle_rad
        tris.append([(x, y), (x + r_max_m * math.cos(a), y + r_max_m * math.sin(a)),
                     (x + r_max_m * math.cos(b), y + r_max_m * math.sin(b))])
    return tris


def write_animation(run: RunData, path: Path, max_frames: int = 120, frame_s: float = 0.1,
                    size_in: float = 6.0, dpi: int = 80) -> Path:
    r_max, half = viewing_cone(run.config)
    fig, ax = new_figure(size_in, size_in)
    draw_map(ax, run, regions=False)
    cones = PolyCollection([], facecolor="#d62728", edgecolor="#d62728", alpha=0.35, zorder=6)
    plans = LineCollection([], colors="#2ca02c", linewidths=1.2, zorder=7)
    links = LineCollection([], colors="#08306b", linewidths=1.0, zorder=7.5)
    ax.add_collection(cones)
    ax.add_collection(plans)
    ax.add_collection(links)
    targets = ax.scatter([], [], s=12, c="#d62728", zorder=8)
    trackers = ax.scatter([], [], s=22, c="black", zorder=9)
    title = ax.set_title("", fontsize=9)
    fig.tight_layout()
    frames: list[Image.Image] = []
    for k in frame_indices(len(run.ticks), max_frames):
        tick = int(run.ticks[k])
        txy = run.target_xy[k]
        xy = run.tracker_states[k, :, :2]
        live = np.isfinite(xy[:, 0])
        cones.set_verts(cone_triangles(txy, run.eta[k], r_max, half))
        targets.set_offsets(txy[np.isfinite(txy[:, 0])])
        trackers.set_offsets(xy[live] if live.any() else np.empty((0, 2)))
        plans.set_segments([run.plans[i][tick][:, :2] for i in range(run.num_trackers)
                            if i < len(run.plans) and tick in run.plans[i]])
        segs = []
        for i in np.flatnonzero(live):
            ids = run.assignment[i].get(tick)
            if ids and 0 <= ids[0] < run.num_targets and np.isfinite(txy[ids[0], 0]):
                segs.append([xy[i], txy[ids[0]]])
        links.set_segments(segs)
        title.set_text(f"{run.method}   t = {(tick - run.first_tick) * run.dt_s:.2f} s")
        fig.canvas.draw()
        rgba = np.asarray(fig.canvas.buffer_rgba())  # type: ignore[attr-defined]
        frames.append(Image.fromarray(rgba[..., :3]).convert("P", palette=Image.Palette.ADAPTIVE, colors=64))
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(frame_s * 1000), loop=0,
                   optimize=False)
    return path
