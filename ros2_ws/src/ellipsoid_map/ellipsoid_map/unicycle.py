"""Second-order unicycle of the trackers (paper Sec. V-A) and its RK4 plant integrator.

State w = [x, y, theta, v, omega], control u = [a, alpha];
dw/dt = f(w, u) = [v cos(theta), v sin(theta), omega, a, alpha].

`unicycle_rhs` is the one definition of f: it works on numpy arrays and on
casadi symbols alike (the MPC's collocation constraints and the plant
integrator both call it).  `integrate_unicycle` is the plant: the world
simulator steps every tracker with it, and the MPC's tests use it as ground
truth.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

STATE_DIM = 5
CONTROL_DIM = 2
STATE_NAMES = ("x", "y", "theta", "v", "omega")
CONTROL_NAMES = ("a", "alpha")


def _clip(x: float, lo: float, hi: float) -> float:
    """np.clip(x, lo, hi) of one float, bit for bit (NaN and, on a tie, x kept as numpy does), without its
    per-call overhead (the plant and the controller clip every substep)."""
    m = lo if x < lo else x
    return hi if m > hi else m


@dataclass(frozen=True)
class UnicycleLimits:
    """Box bounds of the paper (SI units): v in [0, 3] m/s, |omega| <= 3 rad/s, |a| <= 1 m/s^2, |alpha| <= 2 rad/s^2."""

    v_min: float = 0.0
    v_max: float = 3.0
    omega_max: float = 3.0
    a_max: float = 1.0
    alpha_max: float = 2.0

    def __post_init__(self) -> None:
        if not (self.v_min <= self.v_max and self.omega_max >= 0 and self.a_max >= 0 and self.alpha_max >= 0):
            raise ValueError(f"inconsistent unicycle limits: {self}")

    def clip_control(self, accel: ArrayLike) -> FloatArray:
        return np.array(self._clipped_control(accel))

    def _clipped_control(self, accel: ArrayLike) -> tuple[float, float]:
        """`clip_control` as two Python floats."""
        a, alpha = np.asarray(accel, dtype=np.float64).reshape(CONTROL_DIM).tolist()
        return _clip(a, -self.a_max, self.a_max), _clip(alpha, -self.alpha_max, self.alpha_max)

    def clip_state(self, state: FloatArray) -> FloatArray:
        """Velocities clipped to their bounds (in place on a copy)."""
        w = np.array(state, dtype=np.float64)
        w[3], w[4] = self._clipped_velocities(float(w[3]), float(w[4]))
        return w

    def _clipped_velocities(self, v: float, omega: float) -> tuple[float, float]:
        """v and omega clipped to their bounds (Python floats)."""
        return _clip(v, self.v_min, self.v_max), _clip(omega, -self.omega_max, self.omega_max)

    def state_within(self, state: ArrayLike, tol: float = 1e-9) -> bool:
        w = np.asarray(state, dtype=np.float64)
        return bool(self.v_min - tol <= w[3] <= self.v_max + tol and abs(w[4]) <= self.omega_max + tol)

    def control_within(self, accel: ArrayLike, tol: float = 1e-9) -> bool:
        u = np.asarray(accel, dtype=np.float64)
        return bool(abs(u[0]) <= self.a_max + tol and abs(u[1]) <= self.alpha_max + tol)


def _f(state: Any, accel: Any, cos: Callable[[Any], Any], sin: Callable[[Any], Any]) -> tuple[Any, ...]:
    """The five components of f(w, u), with the given cos and sin: the one formula of the dynamics."""
    return (state[3] * cos(state[2]), state[3] * sin(state[2]), state[4], accel[0], accel[1])


def unicycle_rhs(state: Any, accel: Any) -> Any:
    """f(w, u) for numpy arrays (returns an array) or casadi SX/MX (returns a column vector)."""
    if isinstance(state, (np.ndarray, list, tuple)):
        return np.array(_f(np.asarray(state, dtype=np.float64), np.asarray(accel, dtype=np.float64), np.cos, np.sin))
    import casadi as ca

    return ca.vertcat(*_f(state, accel, ca.cos, ca.sin))


Floats = list[float]


def _rk4_step(w: Floats, u: Floats, h: float) -> Floats:
    """One RK4 step on Python floats, in exactly the operation order of the array expressions
    ``k2 = f(w + 0.5 * h * k1)``, ..., ``w + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)`` (numpy's elementwise
    + and * and np.cos/np.sin give the same float64 bits as Python's and math's, so the results are identical)."""
    hh = 0.5 * h
    k1 = _f(w, u, math.cos, math.sin)
    k2 = _f([a + hh * b for a, b in zip(w, k1)], u, math.cos, math.sin)
    k3 = _f([a + hh * b for a, b in zip(w, k2)], u, math.cos, math.sin)
    k4 = _f([a + h * b for a, b in zip(w, k3)], u, math.cos, math.sin)
    h6 = h / 6.0
    return [a + h6 * (((b1 + 2.0 * b2) + 2.0 * b3) + b4) for a, b1, b2, b3, b4 in zip(w, k1, k2, k3, k4)]


def _substep_states(state: ArrayLike, accel: ArrayLike, dt: float, substeps: int,
                    limits: UnicycleLimits | None) -> list[Floats]:
    """The ``substeps + 1`` plant states of `integrate_unicycle_substeps`, as lists of Python floats."""
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    lim = limits or UnicycleLimits()
    u = list(lim._clipped_control(accel))
    w = np.asarray(state, dtype=np.float64).reshape(STATE_DIM).tolist()
    w[3], w[4] = lim._clipped_velocities(w[3], w[4])
    out = [w]
    h = float(dt) / substeps
    for _ in range(substeps):
        w = _rk4_step(w, u, h)
        w[3], w[4] = lim._clipped_velocities(w[3], w[4])
        out.append(w)
    return out


def integrate_unicycle_substeps(
    state: ArrayLike,
    accel: ArrayLike,
    dt: float,
    substeps: int = 10,
    limits: UnicycleLimits | None = None,
) -> FloatArray:
    """The plant over one step of ``dt`` s with ``accel`` held: all ``substeps + 1`` states (first = ``state``).

    ``accel`` is clipped to its bounds; after every RK4 substep v and omega are
    clipped to theirs (the actuators saturate, so the plant never leaves the box
    even when a command would push it out).
    """
    return np.array(_substep_states(state, accel, dt, substeps, limits))


def integrate_unicycle(
    state: ArrayLike,
    accel: ArrayLike,
    dt: float,
    substeps: int = 10,
    limits: UnicycleLimits | None = None,
) -> FloatArray:
    """The plant's state after ``dt`` s with ``accel`` = [a, alpha] held (see `integrate_unicycle_substeps`)."""
    return np.array(_substep_states(state, accel, dt, substeps, limits)[-1])


def braking_command(state: ArrayLike, dt_s: float, limits: UnicycleLimits | None = None) -> FloatArray:
    """[a, alpha] driving v and omega towards 0 as fast as the bounds allow, without overshoot in one step."""
    lim = limits or UnicycleLimits()
    w = np.asarray(state, dtype=np.float64).reshape(-1).tolist()
    return lim.clip_control([-w[3] / dt_s, -w[4] / dt_s])


def wrap_angle(angle: ArrayLike) -> Any:
    """Angle(s) wrapped to [-pi, pi); a Python float stays one (Python's float % is numpy's remainder, bit for bit,
    without the array overhead: the plants and targets wrap one angle at a time)."""
    a = angle if type(angle) is float else np.asarray(angle, dtype=np.float64)
    return (a + np.pi) % (2.0 * np.pi) - np.pi
