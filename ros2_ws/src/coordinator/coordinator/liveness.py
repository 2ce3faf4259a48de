"""Tracker liveness from odometry (lockstep protocol, docs/architecture.md §3).

Tracker i is live at tick k iff it has odometry for some tick >= k - timeout_ticks.
The world stops publishing the odometry of a tracker it marked lost, so a
tracker that stops answering loses its targets after the timeout and gets
work again from the first tick its odometry is back.
"""

from __future__ import annotations

import math

import numpy as np

NEVER = -(2**62)  # "no odometry yet" as a tick: never live


def timeout_ticks(odom_timeout_s: float, dt_s: float) -> int:
    """Whole ticks covered by the timeout (0.5 s at 0.125 s -> 4); the epsilon absorbs float division."""
    return max(0, math.ceil(odom_timeout_s / dt_s - 1e-9))


def live_mask(last_odom_tick: np.ndarray, tick: int, timeout: int) -> np.ndarray:
    """(N,) bool: newest odometry tick (NEVER if none) within `timeout` ticks of `tick`."""
    last = np.asarray(last_odom_tick, dtype=np.int64)
    return (last != NEVER) & (last >= tick - timeout)
