"""Compiled (numba) speed ||dm/dl|| of the curve m_lambda at many lambdas per ellipsoid pair, for
`intersection.arc_length_many` (the quadrature's inner loop; ~1000 nodes per pair).  Cached on disk."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def curve_speeds(a_m: np.ndarray, b_m: np.ndarray, aa: np.ndarray, bb: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """||dm/dl|| with dm/dl = E_l^-1 ((A a - B b) - (A - B) m_l), E_l = l A + (1 - l) B, m_l = E_l^-1 (l A a +
    (1 - l) B b): pairs (n, d, d) / (n, d), lam (n, q) -> (n, q).  E_l is inverted by its adjugate (d <= 3)."""
    n, q = lam.shape
    dim = aa.shape[1]
    out = np.empty((n, q))
    e = np.empty((dim, dim))
    inv = np.empty((dim, dim))
    rhs = np.empty(dim)
    m = np.empty(dim)
    r2 = np.empty(dim)
    for k in range(n):
        for j in range(q):
            t = lam[k, j]
            for r in range(dim):
                rhs[r] = t * aa[k, r] + (1.0 - t) * bb[k, r]
                for c in range(dim):
                    e[r, c] = t * a_m[k, r, c] + (1.0 - t) * b_m[k, r, c]
            if dim == 2:
                det = e[0, 0] * e[1, 1] - e[0, 1] * e[1, 0]
                inv[0, 0] = e[1, 1] / det
                inv[0, 1] = -e[0, 1] / det
                inv[1, 0] = -e[1, 0] / det
                inv[1, 1] = e[0, 0] / det
            else:
                c00 = e[1, 1] * e[2, 2] - e[1, 2] * e[2, 1]
                c01 = e[1, 2] * e[2, 0] - e[1, 0] * e[2, 2]
                c02 = e[1, 0] * e[2, 1] - e[1, 1] * e[2, 0]
                det = e[0, 0] * c00 + e[0, 1] * c01 + e[0, 2] * c02
                inv[0, 0] = c00 / det
                inv[1, 0] = c01 / det
                inv[2, 0] = c02 / det
                inv[0, 1] = (e[0, 2] * e[2, 1] - e[0, 1] * e[2, 2]) / det
                inv[1, 1] = (e[0, 0] * e[2, 2] - e[0, 2] * e[2, 0]) / det
                inv[2, 1] = (e[0, 1] * e[2, 0] - e[0, 0] * e[2, 1]) / det
                inv[0, 2] = (e[0, 1] * e[1, 2] - e[0, 2] * e[1, 1]) / det
                inv[1, 2] = (e[0, 2] * e[1, 0] - e[0, 0] * e[1, 2]) / det
                inv[2, 2] = (e[0, 0] * e[1, 1] - e[0, 1] * e[1, 0]) / det
            for r in range(dim):
                acc = 0.0
                for c in range(dim):
                    acc += inv[r, c] * rhs[c]
                m[r] = acc
            for r in range(dim):
                acc = aa[k, r] - bb[k, r]
                for c in range(dim):
                    acc -= (a_m[k, r, c] - b_m[k, r, c]) * m[c]
                r2[r] = acc
            speed = 0.0
            for r in range(dim):
                acc = 0.0
                for c in range(dim):
                    acc += inv[r, c] * r2[c]
                speed += acc * acc
            out[k, j] = np.sqrt(speed)
    return out
