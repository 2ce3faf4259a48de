"""Tracker liveness from odometry (lockstep protocol, docs/architecture.md §3).

Tracker i is live at tick k iff it has odometry for some tick >= k - timeout_ticks.
The world stops publishing the odometry of a tracker it marked lost, so a
tracker that stops answering loses its targets after the timeout and gets
work again from the first tick its odometry is back.  Which odometry to wait
for at a tick is the world's word (`awaited_odometry`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

NEVER = -(2**62)  # "no odometry yet" as a tick: never live


def timeout_ticks(odom_timeout_s: float, dt_s: float) -> int:
    """Whole ticks covered by the timeout (0.5 s at 0.125 s -> 4); the epsilon absorbs float division."""
    return max(0, math.ceil(odom_timeout_s / dt_s - 1e-9))


def live_mask(last_odom_tick: np.ndarray, tick: int, timeout: int) -> np.ndarray:
    """(N,) bool: newest odometry tick (NEVER if none) within `timeout` ticks of `tick`."""
    last = np.asarray(last_odom_tick, dtype=np.int64)
    return (last != NEVER) & (last >= tick - timeout)


def awaited_odometry(
    num_trackers: int,
    tick: int,
    world_live: dict[int, list[int]],
    world_reports_live: bool,
    newest_before: Callable[[], np.ndarray],
    timeout: int,
    first_tick: bool,
) -> list[int] | None:
    """The trackers whose odometry of `tick` the coordinator waits for; None: the world's live set of `tick` first.

    The world publishes the trackers it holds live at each tick (/world/live_trackers) and odometry
    for exactly those, so with that topic the coordinator waits for nothing the world will not send
    (a tracker the world just lost no longer holds up the others; indices out of range are ignored).
    Without it (a world that does not publish it), the coordinator's own rule: every tracker at the
    first tick, else the trackers live at `tick - 1` by their newest odometry, `newest_before()` (ticks
    <= tick - 1, NEVER if none; called only then: the assembly asks on every odometry message, and that
    scan over every tracker is O(N) each).
    """
    if world_reports_live:
        if tick not in world_live:
            return None
        return [i for i in world_live[tick] if 0 <= i < num_trackers]
    if first_tick:
        return list(range(num_trackers))
    return np.flatnonzero(live_mask(newest_before(), tick - 1, timeout)).tolist()
