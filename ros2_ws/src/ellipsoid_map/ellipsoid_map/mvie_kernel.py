"""Compiled (numba) log-barrier interior-point solver for the maximum-volume inscribed ellipsoid.

Problem: maximise log det C over symmetric C > 0 and centre d subject to
||C a_i|| + a_i^T d <= b_i (the ellipsoid {C u + d : ||u|| <= 1} inside
{x | A x <= b}).  x packs the upper triangle of C, then d.

Barrier: phi_t = -t log det C - sum_i log s_i with s_i = b_i - a_i^T d - ||C a_i||.
With u_i = C a_i, n_i = ||u_i|| and B_i = [E_k a_i]_k (E_k the symmetric basis):
  grad_C s_i = -B_i^T u_i / n_i,   hess_C s_i = -B_i^T (I - u_i u_i^T / n_i^2) B_i / n_i,
  grad_C log det C = [tr(C^-1 E_k)]_k,   hess = -[tr(C^-1 E_k C^-1 E_l)]_kl.
Damped Newton centring with a closed-form fraction-to-boundary step and
Armijo backtracking; t grows by 50 per stage until m / t < gap (the duality
gap bounds the log-volume error).  Compiled once and cached on disk.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _basis_pairs(dim: int) -> np.ndarray:
    n_c = dim * (dim + 1) // 2
    pairs = np.empty((n_c, 2), dtype=np.int64)
    k = 0
    for p in range(dim):
        for q in range(p, dim):
            pairs[k, 0] = p
            pairs[k, 1] = q
            k += 1
    return pairs


@njit(cache=True)
def _unpack(x: np.ndarray, dim: int, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = np.zeros((dim, dim))
    _unpack_into(x, pairs, c)
    return c, x[pairs.shape[0] :].copy()


@njit(cache=True)
def _unpack_into(x: np.ndarray, pairs: np.ndarray, c: np.ndarray) -> None:
    """C (symmetric) from the packed x into ``c``; d is the view x[n_c:]."""
    for k in range(pairs.shape[0]):
        p, q = pairs[k, 0], pairs[k, 1]
        c[p, q] = x[k]
        c[q, p] = x[k]


@njit(cache=True)
def _cholesky(mat: np.ndarray, low: np.ndarray) -> bool:
    """Lower L with L L^T = mat (small, symmetric) into ``low``; False if mat is not positive definite."""
    n = mat.shape[0]
    for j in range(n):
        acc = mat[j, j]
        for k in range(j):
            acc -= low[j, k] * low[j, k]
        if not acc > 0.0:
            return False
        low[j, j] = np.sqrt(acc)
        for i in range(j + 1, n):
            acc = mat[i, j]
            for k in range(j):
                acc -= low[i, k] * low[j, k]
            low[i, j] = acc / low[j, j]
    return True


@njit(cache=True)
def _logdet(low: np.ndarray) -> float:
    total = 0.0
    for j in range(low.shape[0]):
        total += np.log(low[j, j])
    return 2.0 * total


@njit(cache=True)
def _lower_inverse(low: np.ndarray, inv: np.ndarray) -> None:
    """L^-1 of a lower-triangular L (forward substitution) into ``inv``."""
    n = low.shape[0]
    for j in range(n):
        for i in range(j):
            inv[i, j] = 0.0
        inv[j, j] = 1.0 / low[j, j]
        for i in range(j + 1, n):
            acc = 0.0
            for k in range(j, i):
                acc -= low[i, k] * inv[k, j]
            inv[i, j] = acc / low[i, i]


@njit(cache=True)
def _spd_solve(mat: np.ndarray, rhs: np.ndarray, low: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    """out = mat^-1 rhs for a symmetric positive-definite mat (Cholesky; LU if that fails numerically)."""
    if not _cholesky(mat, low):
        out[:] = np.linalg.solve(mat, rhs)
        return
    n = rhs.shape[0]
    for i in range(n):
        acc = rhs[i]
        for k in range(i):
            acc -= low[i, k] * y[k]
        y[i] = acc / low[i, i]
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= low[k, i] * out[k]
        out[i] = acc / low[i, i]


@njit(cache=True)
def _constraint_terms(c: np.ndarray, a: np.ndarray, i: int, x: np.ndarray, n_c: int,
                      u: np.ndarray) -> tuple[float, float]:
    """For constraint i: u = C a_i (into ``u``), ||u|| and a_i^T d (d = x[n_c:])."""
    nn = 0.0
    ad = 0.0
    for p in range(a.shape[1]):
        up = 0.0
        for q in range(a.shape[1]):
            up += c[p, q] * a[i, q]
        u[p] = up
        nn += up * up
        ad += a[i, p] * x[n_c + p]
    return np.sqrt(nn), ad


@njit(cache=True)
def _barrier_value(x: np.ndarray, a: np.ndarray, b: np.ndarray, t: float, pairs: np.ndarray,
                   c: np.ndarray, low: np.ndarray) -> float:
    """phi_t(x), or +inf when x is not strictly feasible (``c``, ``low``: dim x dim scratch)."""
    dim = a.shape[1]
    n_c = pairs.shape[0]
    _unpack_into(x, pairs, c)
    if not _cholesky(c, low):
        return np.inf
    total = -t * _logdet(low)
    u = np.empty(dim)
    for i in range(a.shape[0]):
        norm, ad = _constraint_terms(c, a, i, x, n_c, u)
        s = b[i] - ad - norm
        if s <= 0.0:
            return np.inf
        total -= np.log(s)
    return total


@njit(cache=True)
def _gram(a: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """B_i^T B_i per constraint (constant over the solve): array (m, n_c, n_c)."""
    m, dim = a.shape
    n_c = pairs.shape[0]
    out = np.zeros((m, n_c, n_c))
    col = np.zeros((n_c, dim))
    for i in range(m):
        for k in range(n_c):
            p, q = pairs[k, 0], pairs[k, 1]
            for r in range(dim):
                col[k, r] = 0.0
            if p != q:
                col[k, p] = a[i, q]
                col[k, q] = a[i, p]
            else:
                col[k, p] = a[i, p]
        for k in range(n_c):
            for l in range(n_c):
                acc = 0.0
                for r in range(dim):
                    acc += col[k, r] * col[l, r]
                out[i, k, l] = acc
    return out


@njit(cache=True)
def _newton_system(x: np.ndarray, a: np.ndarray, b: np.ndarray, t: float, pairs: np.ndarray, gram: np.ndarray,
                   c: np.ndarray, low: np.ndarray, low_inv: np.ndarray, c_inv: np.ndarray, grad: np.ndarray,
                   hess: np.ndarray, ds: np.ndarray, unit: np.ndarray, bu: np.ndarray) -> float:
    """phi_t(x); its gradient and Hessian into ``grad`` and ``hess`` (the rest: scratch)."""
    dim = a.shape[1]
    n_c = pairs.shape[0]
    nv = n_c + dim
    _unpack_into(x, pairs, c)
    _cholesky(c, low)  # x is strictly feasible: C > 0
    _lower_inverse(low, low_inv)
    for p in range(dim):
        for q in range(dim):
            acc = 0.0
            for r in range(dim):
                acc += low_inv[r, p] * low_inv[r, q]
            c_inv[p, q] = acc
    phi = -t * _logdet(low)
    grad[:] = 0.0
    hess[:, :] = 0.0
    # log det part
    for k in range(n_c):
        p, q = pairs[k, 0], pairs[k, 1]
        grad[k] -= t * (2.0 * c_inv[p, q] if p != q else c_inv[p, p])
        for l in range(n_c):
            r, s = pairs[l, 0], pairs[l, 1]
            # tr(C^-1 E_k C^-1 E_l) for symmetric basis E = e_p e_q^T + e_q e_p^T (once if p == q)
            if p != q and r != s:
                val = 2.0 * (c_inv[q, r] * c_inv[s, p] + c_inv[q, s] * c_inv[r, p])
            elif p != q:
                val = 2.0 * c_inv[q, r] * c_inv[r, p]
            elif r != s:
                val = 2.0 * c_inv[p, r] * c_inv[s, p]
            else:
                val = c_inv[p, r] * c_inv[r, p]
            hess[k, l] += t * val
    for i in range(a.shape[0]):
        n, ad = _constraint_terms(c, a, i, x, n_c, unit)
        for p in range(dim):
            unit[p] /= n
        s = b[i] - ad - n
        phi -= np.log(s)
        for k in range(n_c):  # bu = B_i^T unit with B_i = [E_k a_i]_k
            p, q = pairs[k, 0], pairs[k, 1]
            bu[k] = a[i, q] * unit[p] + a[i, p] * unit[q] if p != q else a[i, p] * unit[p]
        for k in range(n_c):
            ds[k] = -bu[k]
        for r in range(dim):
            ds[n_c + r] = -a[i, r]
        inv_s = 1.0 / s
        for k in range(nv):
            grad[k] -= ds[k] * inv_s
            for l in range(nv):
                hess[k, l] += ds[k] * ds[l] * inv_s * inv_s
        # B^T (I - unit unit^T) B / (s n)
        scale = inv_s / n
        for k in range(n_c):
            for l in range(n_c):
                hess[k, l] += (gram[i, k, l] - bu[k] * bu[l]) * scale
    return phi


@njit(cache=True)
def _min_eig_sym3(w: np.ndarray) -> float:
    """Smallest eigenvalue of the symmetric part of a 3 x 3 matrix (trigonometric closed form)."""
    a01, a02, a12 = 0.5 * (w[0, 1] + w[1, 0]), 0.5 * (w[0, 2] + w[2, 0]), 0.5 * (w[1, 2] + w[2, 1])
    off = a01 * a01 + a02 * a02 + a12 * a12
    if off == 0.0:
        return min(w[0, 0], w[1, 1], w[2, 2])
    q = (w[0, 0] + w[1, 1] + w[2, 2]) / 3.0
    b00, b11, b22 = w[0, 0] - q, w[1, 1] - q, w[2, 2] - q
    p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0)
    det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02))
    r = min(max(det / (2.0 * p * p * p), -1.0), 1.0)
    return q + 2.0 * p * np.cos(np.arccos(r) / 3.0 + 2.0 * np.pi / 3.0)


@njit(cache=True)
def _max_step(x: np.ndarray, step: np.ndarray, a: np.ndarray, b: np.ndarray, pairs: np.ndarray,
              c: np.ndarray, dc: np.ndarray, low: np.ndarray, low_inv: np.ndarray, w: np.ndarray) -> float:
    """Largest alpha keeping x + alpha step strictly feasible (closed form per constraint)."""
    dim = a.shape[1]
    n_c = pairs.shape[0]
    _unpack_into(x, pairs, c)
    _unpack_into(step, pairs, dc)
    alpha = np.inf
    for i in range(a.shape[0]):
        uu = 0.0
        ww = 0.0
        uw = 0.0
        ad = 0.0
        gamma = 0.0
        for p in range(dim):
            up = 0.0
            wp = 0.0
            for q in range(dim):
                up += c[p, q] * a[i, q]
                wp += dc[p, q] * a[i, q]
            uu += up * up
            ww += wp * wp
            uw += up * wp
            ad += a[i, p] * x[n_c + p]
            gamma += a[i, p] * step[n_c + p]
        beta = b[i] - ad
        qa = gamma * gamma - ww
        qb = -2.0 * (beta * gamma + uw)
        qc = beta * beta - uu
        if gamma > 0.0:
            alpha = min(alpha, beta / gamma)
        if abs(qa) < 1e-300:
            if qb < 0.0:
                alpha = min(alpha, -qc / qb)
            continue
        disc = qb * qb - 4.0 * qa * qc
        if disc < 0.0:
            continue
        sq = np.sqrt(disc)
        r1 = (-qb - sq) / (2.0 * qa)
        r2 = (-qb + sq) / (2.0 * qa)
        if r1 > 0.0:
            alpha = min(alpha, r1)
        if r2 > 0.0:
            alpha = min(alpha, r2)
    # smallest generalised eigenvalue of (dC, C): that of W = L^-1 dC L^-T
    _cholesky(c, low)
    _lower_inverse(low, low_inv)
    for p in range(dim):
        for q in range(dim):
            acc = 0.0
            for r in range(dim):
                for s in range(dim):
                    acc += low_inv[p, r] * dc[r, s] * low_inv[q, s]
            w[p, q] = acc
    if dim == 2:
        half_tr = 0.5 * (w[0, 0] + w[1, 1])
        diff = 0.5 * (w[0, 0] - w[1, 1])
        mu_min = half_tr - np.sqrt(diff * diff + w[0, 1] * w[1, 0])
    else:
        mu_min = _min_eig_sym3(w)
    if mu_min < 0.0:
        alpha = min(alpha, -1.0 / mu_min)
    return alpha


@njit(cache=True)
def solve_mvie(a: np.ndarray, b: np.ndarray, x0: np.ndarray, gap_tolerance: float, t0: float = 1.0,
               growth: float = 50.0) -> np.ndarray:
    """Barrier method from the strictly feasible x0 (barrier weight t0, times ``growth`` per stage);
    returns the packed optimum."""
    dim = a.shape[1]
    m = a.shape[0]
    pairs = _basis_pairs(dim)
    nv = pairs.shape[0] + dim
    gram = _gram(a, pairs)
    c, dc, low = np.zeros((dim, dim)), np.zeros((dim, dim)), np.zeros((dim, dim))
    low_inv, c_inv, w = np.zeros((dim, dim)), np.zeros((dim, dim)), np.zeros((dim, dim))
    grad, step, ds, y = np.zeros(nv), np.zeros(nv), np.zeros(nv), np.zeros(nv)
    hess, hess_low = np.zeros((nv, nv)), np.zeros((nv, nv))
    unit, bu = np.zeros(dim), np.zeros(pairs.shape[0])
    x = x0.copy()
    cand = x0.copy()
    t = t0
    for _outer in range(40):
        final = m / t < gap_tolerance
        threshold = 1e-9 if final else 1e-2  # coarse centring until the last stage
        for _step in range(80):
            phi = _newton_system(x, a, b, t, pairs, gram, c, low, low_inv, c_inv, grad, hess, ds, unit, bu)
            _spd_solve(hess, grad, hess_low, y, step)
            step[:] = -step
            decrement = -(grad @ step)
            if decrement < threshold:
                break
            alpha = min(1.0, 0.99 * _max_step(x, step, a, b, pairs, c, dc, low, low_inv, w))
            accepted = False
            while alpha > 1e-10:
                for k in range(nv):
                    cand[k] = x[k] + alpha * step[k]
                if _barrier_value(cand, a, b, t, pairs, c, low) <= phi - 0.25 * alpha * decrement:
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:
                break
            x, cand = cand, x
        if final:
            break
        t = min(growth * t, 2.0 * m / gap_tolerance)
    return x


@njit(cache=True)
def mvie_affine(a_matrix: np.ndarray, b_vector: np.ndarray, c0: np.ndarray, d0: np.ndarray,
                gap_tolerance: float, t0: float = 1.0, growth: float = 50.0) -> tuple[np.ndarray, np.ndarray, bool]:
    """MVIE {C u + d : ||u|| <= 1} of {x | A x <= b} from the start ellipsoid (c0, d0) (rows of A are
    normalised first): (C, d, True), or (c0, d0, False) when the start is not strictly inside."""
    m, dim = a_matrix.shape
    a = np.empty((m, dim))
    b = np.empty(m)
    for i in range(m):
        norm = np.sqrt(np.sum(a_matrix[i] ** 2))
        a[i] = a_matrix[i] / norm
        b[i] = b_vector[i] / norm
    pairs = _basis_pairs(dim)
    x0 = np.empty(pairs.shape[0] + dim)
    for k in range(pairs.shape[0]):
        x0[k] = c0[pairs[k, 0], pairs[k, 1]]
    x0[pairs.shape[0]:] = d0
    if not np.isfinite(_barrier_value(x0, a, b, 1.0, pairs, np.zeros((dim, dim)), np.zeros((dim, dim)))):
        return c0, d0, False
    c, d = _unpack(solve_mvie(a, b, x0, gap_tolerance, t0, growth), dim, pairs)
    return c, d, True
