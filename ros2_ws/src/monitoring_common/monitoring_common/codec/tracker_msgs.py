"""Tracker topics: /tracker_<i>/plan (nav_msgs/Path) and /tracker_<i>/mpc_stats (std_msgs/Float64MultiArray).

plan: the MPC's predicted states of tick k; header.stamp = stamp_of_tick(k),
  pose j (j = 0..N) is the prediction for tick k + j (its stamp says so), with
  position (x, y) and the heading as a yaw quaternion.  decode_plan returns
  (k, array (N+1, 3) of x, y, yaw).

mpc_stats: one row of labelled float64 columns, laid out as /map/graph is:
  layout.dim[0] = ("stats", size 1), layout.dim[1] = (comma-joined column
  names, size = number of columns).  Columns, in this order:
    tick            the tick the command answers
    solve_time_s    wall time of this tick's solves (a retry or braking solve included)
    iterations      solver iterations of this tick's solves
    status          0 = solved, 1 = fallback: shifted previous plan, 2 = fallback: braking
    fallbacks_total fallbacks since the tracker started
    cost_mode       index into COST_MODES of the plan the command comes from
                    (0 hold, 1 waypoint, 2 adjacent = waypoint then viewpoint, 3 viewpoint)
    h_t, h_e        the cost and constraint switching indices (1..N+1; N+1 = never)
    ellipsoid_1, ellipsoid_2   graph indices of the two constraint ellipsoids
    solve_cpu_s     CPU time of the same solves (optional: NaN when a bag has no such column);
                    on a loaded machine solve_time_s also counts time the solver was not running
    fallbacks_<cause>          one column per fallback cause (running counts), e.g.
                    fallbacks_solver_failed, fallbacks_max_iter, fallbacks_timeout,
                    fallbacks_constraint_violation, fallbacks_solver_exception,
                    fallbacks_unreachable_target
  Decoding goes by column name, so readers tolerate added columns.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from numpy.typing import ArrayLike, NDArray
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from ellipsoid_map.errors import MessageError
from ellipsoid_map.mpc_levels import COST_MODES

from . import cdr
from .sim_time import pair_of_tick, stamp_of_tick, tick_of_stamp
from .world_msgs import FRAME_ID, quaternion_to_yaw

FloatArray = NDArray[np.float64]

FIXED_COLUMNS = (
    "tick",
    "solve_time_s",
    "iterations",
    "status",
    "fallbacks_total",
    "cost_mode",
    "h_t",
    "h_e",
    "ellipsoid_1",
    "ellipsoid_2",
)
CPU_COLUMN = "solve_cpu_s"
CAUSE_PREFIX = "fallbacks_"


@dataclass
class MpcStats:
    tick: int
    solve_time_s: float
    iterations: int
    status: int  # 0 ok, 1 fallback-shifted, 2 fallback-brake
    fallbacks_total: int
    fallbacks_by_cause: dict[str, int] = field(default_factory=dict)
    cost_mode: str = "hold"
    h_t: int = 0
    h_e: int = 0
    ellipsoids: tuple[int, int] = (-1, -1)
    solve_cpu_s: float = float("nan")


# ------------------------------------------------------------------ plan
def encode_plan(tick: int, states: ArrayLike, reuse: Path | None = None) -> Path:
    """Predicted states (N+1, >= 3) [x, y, theta, ...] of tick ``tick``; pose j is stamped tick + j.

    ``reuse``: a Path from an earlier call with the same number of poses, filled in place
    (building 41 PoseStamped messages from scratch every tick cost a tracker ~4 ms).
    """
    s = np.asarray(states, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] < 3:
        raise MessageError(f"plan: states must be (N+1, >= 3), got shape {s.shape}")
    if reuse is not None and len(reuse.poses) == s.shape[0]:
        msg = reuse
    else:
        msg = Path()
        msg.header.frame_id = FRAME_ID
        msg.poses = [PoseStamped() for _ in range(s.shape[0])]
        for pose in msg.poses:
            pose.header.frame_id = FRAME_ID
    msg.header.stamp = stamp_of_tick(tick)
    half = 0.5 * s[:, 2]
    sin_half, cos_half = np.sin(half).tolist(), np.cos(half).tolist()
    xs, ys = s[:, 0].tolist(), s[:, 1].tolist()
    for j, pose in enumerate(msg.poses):
        pose.header.stamp = stamp_of_tick(tick + j)
        position, orientation = pose.pose.position, pose.pose.orientation
        position.x = xs[j]
        position.y = ys[j]
        orientation.z = sin_half[j]  # rotation by yaw about +z, as world_msgs.yaw_to_quaternion
        orientation.w = cos_half[j]
    return msg


def encode_plan_cdr(tick: int, states: ArrayLike) -> bytes:
    """encode_plan's message as CDR bytes (Publisher.publish takes them as they are)."""
    s = np.asarray(states, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] < 3:
        raise MessageError(f"plan: states must be (N+1, >= 3), got shape {s.shape}")
    rows = np.zeros((s.shape[0], cdr.POSE_FIELDS))
    rows[:, 0:2] = s[:, 0:2]
    half = 0.5 * s[:, 2]
    rows[:, 5] = np.sin(half)  # as encode_plan (numpy's sin, not math.sin)
    rows[:, 6] = np.cos(half)
    n = s.shape[0]
    return cdr.encode_path(
        pair_of_tick(tick), FRAME_ID, [pair_of_tick(tick + j) for j in range(n)], [FRAME_ID] * n, rows
    )


def decode_plan(msg: Path) -> tuple[int, FloatArray]:
    """(tick, (N+1, 3) x, y, yaw) with yaw in (-pi, pi]."""
    rows = [(p.pose.position.x, p.pose.position.y, quaternion_to_yaw(p.pose.orientation)) for p in msg.poses]
    return tick_of_stamp(msg.header.stamp), np.asarray(rows, dtype=np.float64).reshape(-1, 3)


# ------------------------------------------------------------------ mpc_stats
def stats_columns(causes: list[str]) -> list[str]:
    return list(FIXED_COLUMNS) + [CPU_COLUMN] + [CAUSE_PREFIX + c for c in causes]


def encode_mpc_stats(stats: MpcStats) -> Float64MultiArray:
    cols, values = _stats_row(stats)
    msg = Float64MultiArray()
    msg.layout = MultiArrayLayout(
        dim=[MultiArrayDimension(label=lb, size=size, stride=stride) for lb, size, stride in _stats_dims(cols)],
        data_offset=0,
    )
    msg.data = values
    return msg


def encode_mpc_stats_cdr(stats: MpcStats) -> bytes:
    """encode_mpc_stats's message as CDR bytes."""
    cols, values = _stats_row(stats)
    return cdr.encode_float64_multiarray(_stats_dims(cols), np.array(values, dtype=np.float64))


def _stats_dims(cols: list[str]) -> list[cdr.Dimension]:
    return [("stats", 1, len(cols)), (",".join(cols), len(cols), len(cols))]


def _stats_row(stats: MpcStats) -> tuple[list[str], list[float]]:
    """(column names, values) of one mpc_stats row."""
    causes = list(stats.fallbacks_by_cause)
    if stats.cost_mode not in COST_MODES:
        modes = ", ".join(COST_MODES)
        raise MessageError(f"mpc_stats: unknown cost_mode '{stats.cost_mode}' (one of {modes})")
    cols = stats_columns(causes)
    values = [
        float(stats.tick),
        float(stats.solve_time_s),
        float(stats.iterations),
        float(stats.status),
        float(stats.fallbacks_total),
        float(COST_MODES.index(stats.cost_mode)),
        float(stats.h_t),
        float(stats.h_e),
        float(stats.ellipsoids[0]),
        float(stats.ellipsoids[1]),
        float(stats.solve_cpu_s),
    ] + [float(stats.fallbacks_by_cause[c]) for c in causes]
    return cols, values


def decode_mpc_stats(msg: Float64MultiArray) -> MpcStats:
    if len(msg.layout.dim) != 2 or msg.layout.dim[0].label != "stats":
        raise MessageError("mpc_stats: layout must have 2 dimensions (stats, columns)")
    cols = msg.layout.dim[1].label.split(",")
    data = list(msg.data)
    if len(cols) != len(data):
        raise MessageError(f"mpc_stats: {len(data)} values for {len(cols)} columns")
    row = dict(zip(cols, data))
    missing = [c for c in FIXED_COLUMNS if c not in row]
    if missing:
        raise MessageError(f"mpc_stats: missing columns {missing}")
    mode = int(row["cost_mode"])
    if not 0 <= mode < len(COST_MODES):
        raise MessageError(f"mpc_stats: cost_mode {mode} out of range")
    causes = {c[len(CAUSE_PREFIX) :]: int(v) for c, v in row.items() if c.startswith(CAUSE_PREFIX) and c != "fallbacks_total"}
    return MpcStats(
        tick=int(row["tick"]),
        solve_time_s=float(row["solve_time_s"]),
        iterations=int(row["iterations"]),
        status=int(row["status"]),
        fallbacks_total=int(row["fallbacks_total"]),
        fallbacks_by_cause=causes,
        cost_mode=COST_MODES[mode],
        h_t=int(row["h_t"]),
        h_e=int(row["h_e"]),
        ellipsoids=(int(row["ellipsoid_1"]), int(row["ellipsoid_2"])),
        solve_cpu_s=float(row.get(CPU_COLUMN, float("nan"))),
    )
