"""The per-tick Python as it was at 2e62be5 (numpy formulas), kept as the bit-for-bit reference of the faster
versions (tests/test_tick_python.py) and as the "old" side of scripts/bench_tick_python.py."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ellipsoid_map.unicycle import UnicycleLimits

FloatArray = NDArray[np.float64]


def rhs(state: ArrayLike, accel: ArrayLike) -> FloatArray:
    w = np.asarray(state, dtype=np.float64)
    u = np.asarray(accel, dtype=np.float64)
    return np.array([w[3] * np.cos(w[2]), w[3] * np.sin(w[2]), w[4], u[0], u[1]])


def rk4_step(w: FloatArray, u: FloatArray, h: float) -> FloatArray:
    k1 = rhs(w, u)
    k2 = rhs(w + 0.5 * h * k1, u)
    k3 = rhs(w + 0.5 * h * k2, u)
    k4 = rhs(w + h * k3, u)
    return w + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def clip_state(lim: UnicycleLimits, state: FloatArray) -> FloatArray:
    w = np.array(state, dtype=np.float64)
    w[3] = np.clip(w[3], lim.v_min, lim.v_max)
    w[4] = np.clip(w[4], -lim.omega_max, lim.omega_max)
    return w


def integrate_unicycle_substeps(state: ArrayLike, accel: ArrayLike, dt: float, substeps: int = 10,
                                limits: UnicycleLimits | None = None) -> FloatArray:
    lim = limits or UnicycleLimits()
    u = np.asarray(accel, dtype=np.float64).reshape(2)
    u = np.array([np.clip(u[0], -lim.a_max, lim.a_max), np.clip(u[1], -lim.alpha_max, lim.alpha_max)])
    w = clip_state(lim, np.asarray(state, dtype=np.float64).reshape(5))
    out = np.empty((substeps + 1, 5))
    out[0] = w
    h = float(dt) / substeps
    for s in range(substeps):
        w = clip_state(lim, rk4_step(w, u, h))
        out[s + 1] = w
    return out


def braking_command(state: ArrayLike, dt_s: float, limits: UnicycleLimits | None = None) -> FloatArray:
    lim = limits or UnicycleLimits()
    w = np.asarray(state, dtype=np.float64)
    u = np.array([-w[3] / dt_s, -w[4] / dt_s])
    return np.array([np.clip(u[0], -lim.a_max, lim.a_max), np.clip(u[1], -lim.alpha_max, lim.alpha_max)])


def wrap_angle(angle: ArrayLike) -> FloatArray:
    return (np.asarray(angle, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def command_ok(command: ArrayLike) -> bool:
    """target_sim.world._checked_command's test (True: accepted)."""
    cmd = np.asarray(command, dtype=np.float64).reshape(-1)
    return not (cmd.shape != (2,) or not np.all(np.isfinite(cmd)))


def predict_target(position: ArrayLike, heading_rad: float, speed_mps: float, eta_rad: float, horizon_steps: int,
                   dt_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    p = np.asarray(position, dtype=np.float64).reshape(2)
    t = dt_s * np.arange(1, horizon_steps + 1)
    direction = np.array([np.cos(heading_rad), np.sin(heading_rad)])
    positions = p[None, :] + speed_mps * t[:, None] * direction[None, :]
    angles = np.full(horizon_steps, float(eta_rad))
    etas = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return positions, etas, angles
