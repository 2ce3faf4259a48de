"""Tracker plants: the second-order unicycle [x, y, theta, v, omega] driven by [a, alpha].

The dynamics and bounds are `ellipsoid_map.unicycle` (one implementation, shared with the MPC's
prediction); this module fixes the paper's bounds for the braking command the world applies when a
tracker's command is missing, and adds the plant step with theta wrapped to [-pi, pi).  No ROS imports.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ellipsoid_map.unicycle import UnicycleLimits, integrate_unicycle, wrap_angle
from ellipsoid_map.unicycle import braking_command as _braking_command

FloatArray = NDArray[np.float64]

LIMITS = UnicycleLimits()  # the paper's bounds (Sec. V-A)


def braking_command(state: ArrayLike, dt_s: float, limits: UnicycleLimits = LIMITS) -> FloatArray:
    """[a, alpha] that drives v and omega towards 0 as fast as the bounds allow, without overshoot
    (ellipsoid_map.unicycle.braking_command with the paper's bounds)."""
    return _braking_command(state, dt_s, limits)


def step_plant(state: ArrayLike, accel: ArrayLike, dt_s: float, substeps: int) -> FloatArray:
    """One tick of a tracker plant (RK4 substeps and clipping in integrate_unicycle)."""
    nxt = integrate_unicycle(state, accel, dt_s, substeps, LIMITS)  # a new array each call
    nxt[2] = wrap_angle(float(nxt[2]))
    return nxt
