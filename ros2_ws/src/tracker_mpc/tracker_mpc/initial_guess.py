"""Initial guesses for the NLP when there is no useful previous solution.

A tracker at rest facing away from its goal sits on a stationary point of the
MPC problem: with v = 0 (its lower bound) turning does not move it, so the
cost has no first-order reason to turn, and an interior-point solver started
there stays there.  A rollout of a simple pursuit law (turn towards the goal,
speed up once facing it) breaks that symmetry; the NLP then refines it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ellipsoid_map.unicycle import STATE_DIM, UnicycleLimits, braking_command, integrate_unicycle, wrap_angle

FloatArray = NDArray[np.float64]


def pursuit_command(state: FloatArray, goal_xy: FloatArray, dt_s: float, limits: UnicycleLimits) -> FloatArray:
    """[a, alpha]: steer the heading at the goal, drive at a speed that falls off when misaligned or close."""
    to_goal = goal_xy - state[:2]
    dist = float(np.hypot(*to_goal))
    if dist < 1e-6:
        return braking_command(state, dt_s, limits)
    err = float(wrap_angle(math.atan2(to_goal[1], to_goal[0]) - state[2]))
    omega_des = float(np.clip(2.0 * err, -limits.omega_max, limits.omega_max))
    v_des = limits.v_max * max(math.cos(err), 0.0) * min(1.0, dist / 3.0)
    return limits.clip_control([(v_des - state[3]) / dt_s, (omega_des - state[4]) / dt_s])


def pursuit_rollout(
    state: ArrayLike,
    aims: ArrayLike,
    steps: int,
    dt_s: float,
    limits: UnicycleLimits,
    switch_radius_m: float = 0.5,
    substeps: int = 4,
) -> tuple[FloatArray, FloatArray]:
    """States (steps + 1, 5) and controls (steps, 2) of the pursuit law from ``state``.

    ``aims`` (k, 2) are pursued in order; the rollout moves on to the next aim
    once within ``switch_radius_m`` of the current one (as h_t does for the costs).
    """
    points = np.atleast_2d(np.asarray(aims, dtype=np.float64))
    states = np.empty((steps + 1, STATE_DIM))
    controls = np.empty((steps, 2))
    states[0] = np.asarray(state, dtype=np.float64)
    current = 0
    for k in range(steps):
        while current + 1 < len(points) and np.hypot(*(points[current] - states[k, :2])) <= switch_radius_m:
            current += 1
        controls[k] = pursuit_command(states[k], points[current], dt_s, limits)
        states[k + 1] = integrate_unicycle(states[k], controls[k], dt_s, substeps, limits)
    return states, controls


def is_stationary(states: ArrayLike, speed_mps: float = 0.2) -> bool:
    """True when a predicted trajectory never exceeds ``speed_mps``."""
    return bool(np.max(np.abs(np.asarray(states)[:, 3])) < speed_mps)
