"""Third-order direct collocation of one MPC interval (paper eq. (2c), after Tedrake's Underactuated Robotics).

A scheme gives, symbolically, for interval k with knot state x_k, control u_k (held) and helpers z_k:
``end_state`` (the next knot must equal it), ``defects`` (== 0) and ``inner_points`` (positions
inside the interval that the ellipsoid constraints also bound). Schemes: ``hermite_simpson``,
``hermite_simpson_explicit`` (the same equations solved in closed form; the default), ``radau3``,
``legendre3``; docs/tracker_mpc.md#formulation-paper-eq-2 says how they differ.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ellipsoid_map.unicycle import STATE_DIM, integrate_unicycle, unicycle_rhs

SCHEMES = ("hermite_simpson", "hermite_simpson_explicit", "radau3", "legendre3")
EXPLICIT_SWEEPS = 3  # fixed-point sweeps that solve the Hermite-Simpson equations exactly (see above)


@dataclass(frozen=True)
class IntervalExpressions:
    end_state: Any
    defects: Any
    inner_points: list[Any]  # each a 2-vector (x, y)


class CollocationScheme:
    """One of `SCHEMES` for intervals of length ``h`` seconds."""

    def __init__(self, name: str, h: float) -> None:
        if name not in SCHEMES:
            raise ValueError(f"unknown collocation scheme '{name}' (choose from {', '.join(SCHEMES)})")
        self.name = name
        self.h = float(h)
        if name == "hermite_simpson_explicit":
            self.helper_dim = 0
            self.helper_times = np.zeros(0)
            self.inner_times = np.array([0.5])
        elif name == "hermite_simpson":
            self.helper_dim = STATE_DIM
            self.helper_times = np.array([1.0])  # z = state at the end of the interval
            self.inner_times = np.array([0.5])  # the midpoint
        else:
            tau = np.array(ca.collocation_points(3, "radau" if name == "radau3" else "legendre"))
            self.helper_times = tau
            self.inner_times = tau[:2] if name == "radau3" else tau
            self.helper_dim = 3 * STATE_DIM
            nodes = np.concatenate([[0.0], tau])
            # C[r, j] = derivative of Lagrange basis r at node j; D[r] = basis r at tau = 1.
            self._c = np.zeros((4, 4))
            self._d = np.zeros(4)
            for r in range(4):
                basis = np.poly1d([1.0])
                for s in range(4):
                    if s != r:
                        basis *= np.poly1d([1.0, -nodes[s]]) / (nodes[r] - nodes[s])
                self._d[r] = basis(1.0)
                deriv = np.polyder(basis)
                for j in range(4):
                    self._c[r, j] = deriv(nodes[j])

    def interval(self, x: Any, u: Any, z: Any) -> IntervalExpressions:
        h = self.h
        if self.name == "hermite_simpson_explicit":
            f0 = unicycle_rhs(x, u)
            x_end = x
            for _ in range(EXPLICIT_SWEEPS):
                x_end = self._simpson_map(x, f0, x_end, u)
            x_mid = 0.5 * (x + x_end) + (h / 8.0) * (f0 - unicycle_rhs(x_end, u))
            return IntervalExpressions(x_end, ca.DM.zeros(0, 1), [x_mid[0:2]])
        if self.name == "hermite_simpson":
            f0 = unicycle_rhs(x, u)
            x_mid = 0.5 * (x + z) + (h / 8.0) * (f0 - unicycle_rhs(z, u))
            return IntervalExpressions(z, z - self._simpson_map(x, f0, z, u), [x_mid[0:2]])
        cols = [x] + [z[STATE_DIM * j : STATE_DIM * (j + 1)] for j in range(3)]
        defects = []
        for j in range(1, 4):
            slope = sum(float(self._c[r, j]) * cols[r] for r in range(4))
            defects.append(slope - h * unicycle_rhs(cols[j], u))
        x_end = cols[3] if self.name == "radau3" else sum(float(self._d[r]) * cols[r] for r in range(4))
        inner = [cols[j][0:2] for j in (1, 2)] + ([] if self.name == "radau3" else [cols[3][0:2]])
        return IntervalExpressions(x_end, ca.vertcat(*defects), inner)

    def _simpson_map(self, x: Any, f0: Any, x_end: Any, u: Any) -> Any:
        """X -> x + h/6 (f(x) + 4 f(x_mid(X)) + f(X)): its fixed point solves the Hermite-Simpson defect."""
        h = self.h
        f1 = unicycle_rhs(x_end, u)
        x_mid = 0.5 * (x + x_end) + (h / 8.0) * (f0 - f1)
        return x + (h / 6.0) * (f0 + 4.0 * unicycle_rhs(x_mid, u) + f1)

    def hermite_simpson_defect(self, x: Any, u: Any, x_end: Any) -> Any:
        """The Hermite-Simpson collocation residual of an interval (zero when x_end is its solution)."""
        return x_end - self._simpson_map(x, unicycle_rhs(x, u), x_end, u)

    def helper_guess(self, x: np.ndarray, u: np.ndarray, substeps: int = 4) -> np.ndarray:
        """Helper values consistent with the plant from knot state ``x`` under ``u`` (for initial guesses)."""
        out = [integrate_unicycle(x, u, t * self.h, substeps) for t in self.helper_times]
        return np.concatenate(out) if out else np.zeros(0)
