"""Ellipsoid intersection (paper Sec. III-B): the curve m_lambda, bisection, exact test, arc length.

For A(A, a) and B(B, b): E_l = l A + (1 - l) B and m_l = E_l^-1 (l A a + (1 - l) B b),
so m_0 = b and m_1 = a.  Some m_l lies in both ellipsoids iff they intersect.

* `intersect_many` runs the paper's bisection on lambda for many pairs at once
  and, where bisection ends without a common point, falls back to minimising
  max(level_A, level_B) along the curve, so non-monotone pairs are not lost.
* `overlap_exact` is the independent test: the Perram-Wertheim contact
  function F(s) = s (1 - s) r^T (s A^-1 + (1 - s) B^-1)^-1 r (r = b - a) is
  concave on [0, 1] and max F <= 1 iff the ellipsoids overlap
  (Gilitschenski-Hanebeck's K(s) = 1 - F(s) >= 0).
* `arc_length_many` integrates ||dm/dl|| with composite Gauss-Legendre
  quadrature in the logit of lambda (accuracy: docs/architecture.md#6-algorithms).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .curve_kernel import curve_speeds
from .ellipsoid import Ellipsoid

FloatArray = NDArray[np.float64]

INSIDE_TOL = 1e-9


@dataclass(frozen=True)
class Intersection:
    """Result of the bisection for one pair.

    intersects: a common point was found (point lies in both, within INSIDE_TOL).
    point: that point, or the certificate m_lambda (in neither ellipsoid) when disjoint.
    lam: the lambda of ``point`` on the curve.
    """

    intersects: bool
    point: FloatArray
    lam: float


def _stack(pairs: list[tuple[Ellipsoid, Ellipsoid]]) -> tuple[FloatArray, ...]:
    a_c = np.stack([p[0].center for p in pairs])
    a_m = np.stack([p[0].shape for p in pairs])
    b_c = np.stack([p[1].center for p in pairs])
    b_m = np.stack([p[1].shape for p in pairs])
    return a_c, a_m, b_c, b_m


def m_lambda_batch(
    a_c: FloatArray, a_m: FloatArray, b_c: FloatArray, b_m: FloatArray, lam: FloatArray
) -> FloatArray:
    """m_lambda for n pairs at per-pair lambdas: arrays (n, d), (n, d, d), ..., lam (n,) -> (n, d)."""
    l3 = lam[:, None, None]
    e = l3 * a_m + (1.0 - l3) * b_m
    rhs = lam[:, None] * np.einsum("nij,nj->ni", a_m, a_c) + (1.0 - lam)[:, None] * np.einsum(
        "nij,nj->ni", b_m, b_c
    )
    return np.linalg.solve(e, rhs[..., None])[..., 0]


def m_lambda(a: Ellipsoid, b: Ellipsoid, lam: float) -> FloatArray:
    return m_lambda_batch(
        a.center[None], a.shape[None], b.center[None], b.shape[None], np.array([float(lam)])
    )[0]


def _levels(centers: FloatArray, shapes: FloatArray, points: FloatArray) -> FloatArray:
    diff = points - centers
    return np.einsum("ni,nij,nj->n", diff, shapes, diff)


def intersect_many(pairs: list[tuple[Ellipsoid, Ellipsoid]], iterations: int = 60) -> list[Intersection]:
    """Bisection on lambda for every pair at once (vectorised), with a robust fallback."""
    if not pairs:
        return []
    a_c, a_m, b_c, b_m = _stack(pairs)
    n = len(pairs)
    lo = np.zeros(n)
    hi = np.ones(n)
    found = np.zeros(n, dtype=bool)
    certificate = np.zeros(n, dtype=bool)
    best_lam = np.full(n, 0.5)
    for _ in range(iterations):
        active = ~(found | certificate)
        if not active.any():
            break
        idx = np.flatnonzero(active)
        mid = 0.5 * (lo[idx] + hi[idx])
        pts = m_lambda_batch(a_c[idx], a_m[idx], b_c[idx], b_m[idx], mid)
        in_a = _levels(a_c[idx], a_m[idx], pts) <= 1.0 + INSIDE_TOL
        in_b = _levels(b_c[idx], b_m[idx], pts) <= 1.0 + INSIDE_TOL
        best_lam[idx] = mid
        found[idx[in_a & in_b]] = True
        certificate[idx[~in_a & ~in_b]] = True
        # only in B: move toward A (larger lambda); only in A: move toward B
        only_b = idx[in_b & ~in_a]
        only_a = idx[in_a & ~in_b]
        lo[only_b] = best_lam[only_b]
        hi[only_a] = best_lam[only_a]
    points = m_lambda_batch(a_c, a_m, b_c, b_m, best_lam)
    # Bisection assumes monotone levels along the curve; where it found no common
    # point, ask the exact test, and search the curve again where it says overlap.
    missed = np.flatnonzero(~found)
    overlapping = np.zeros(n, dtype=bool)
    if missed.size:
        overlapping[missed] = contact_function_max_many([pairs[k] for k in missed]) <= 1.0
    results: list[Intersection] = []
    for k, (ea, eb) in enumerate(pairs):
        if found[k]:
            results.append(Intersection(True, points[k], float(best_lam[k])))
        elif overlapping[k]:
            results.append(_minimax_fallback(ea, eb))
        else:
            results.append(Intersection(False, points[k], float(best_lam[k])))
    return results


def intersect(a: Ellipsoid, b: Ellipsoid) -> Intersection:
    return intersect_many([(a, b)])[0]


def _minimax_fallback(a: Ellipsoid, b: Ellipsoid) -> Intersection:
    """Minimise max(level_A, level_B) along m_lambda (grid + golden refinement).

    Catches pairs where the monotonicity that bisection relies on fails.
    Returns a common point if the minimum is <= 1, else the minimiser as certificate.
    """
    grid = np.linspace(0.0, 1.0, 257)
    rep = len(grid)
    pts = m_lambda_batch(
        np.repeat(a.center[None], rep, 0),
        np.repeat(a.shape[None], rep, 0),
        np.repeat(b.center[None], rep, 0),
        np.repeat(b.shape[None], rep, 0),
        grid,
    )
    worst = np.maximum(a.level(pts), b.level(pts))
    k = int(np.argmin(worst))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, rep - 1)]
    golden = (np.sqrt(5.0) - 1.0) / 2.0

    def f(lam: float) -> float:
        p = m_lambda(a, b, lam)
        return float(max(a.level(p[None])[0], b.level(p[None])[0]))

    x1, x2 = hi - golden * (hi - lo), lo + golden * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(60):
        if f1 < f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - golden * (hi - lo)
            f1 = f(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + golden * (hi - lo)
            f2 = f(x2)
    lam = x1 if f1 < f2 else x2
    lam = lam if min(f1, f2) <= worst[k] else float(grid[k])
    point = m_lambda(a, b, lam)
    inside = max(a.level(point[None])[0], b.level(point[None])[0]) <= 1.0 + INSIDE_TOL
    return Intersection(bool(inside), point, float(lam))


def contact_function_max_many(pairs: list[tuple[Ellipsoid, Ellipsoid]]) -> FloatArray:
    """max over s in [0, 1] of the Perram-Wertheim contact function, per pair (<= 1 iff overlap).

    Simultaneous diagonalisation reduces F to s (1 - s) sum_i r_i^2 / (1 + s (g_i - 1)),
    which is concave in s; maximised by a vectorised golden-section search
    (100 steps: the bracket shrinks below 1e-20).
    """
    if not pairs:
        return np.empty(0)
    a_c, a_m, b_c, b_m = _stack(pairs)
    cov_a = np.linalg.inv(a_m)
    chol = np.linalg.cholesky(np.linalg.inv(b_m))
    chol_inv = np.linalg.inv(chol)
    g, vecs = np.linalg.eigh(chol_inv @ cov_a @ np.swapaxes(chol_inv, 1, 2))
    r = np.einsum("nji,njk,nk->ni", vecs, chol_inv, b_c - a_c)
    r2 = r**2

    def contact(s: FloatArray) -> FloatArray:
        return s * (1.0 - s) * np.sum(r2 / (1.0 + s[:, None] * (g - 1.0)), axis=1)

    n = len(pairs)
    lo, hi = np.zeros(n), np.ones(n)
    golden = (np.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - golden * (hi - lo), lo + golden * (hi - lo)
    f1, f2 = contact(x1), contact(x2)
    for _ in range(100):
        left = f1 > f2  # maximum lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        nx1 = np.where(left, hi - golden * (hi - lo), x2)
        nx2 = np.where(left, x1, lo + golden * (hi - lo))
        nf1 = np.where(left, contact(nx1), f2)
        nf2 = np.where(left, f1, contact(nx2))
        x1, x2, f1, f2 = nx1, nx2, nf1, nf2
    return np.maximum(f1, f2)


def contact_function_max(a: Ellipsoid, b: Ellipsoid) -> float:
    return float(contact_function_max_many([(a, b)])[0])


def overlap_exact(a: Ellipsoid, b: Ellipsoid) -> bool:
    """Exact overlap test (closed ellipsoids): K(s) = 1 - F(s) >= 0 for all s in (0, 1)."""
    return contact_function_max(a, b) <= 1.0


# Composite Gauss-Legendre rule on [0, 1] (128 panels x 8 nodes), mapped per pair
# onto the logit s = log(l / (1 - l)): the curve's speed in s is a smooth bump
# whose width is set by the log-ratio of the two shape matrices, so a uniform
# rule in s stays accurate even when the two ellipsoids differ by orders of
# magnitude in size (a uniform rule in lambda does not: the speed spikes).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_PANELS = 128
_UNIT_NODES = ((np.arange(_PANELS)[:, None] + 0.5 * (_GL_X[None, :] + 1.0)) / _PANELS).ravel()
_UNIT_WEIGHTS = np.tile(_GL_W / (2.0 * _PANELS), _PANELS)
_TAIL_FRACTION = 1e-14  # lambda-mass left to the analytic end corrections


def arc_length_many(pairs: list[tuple[Ellipsoid, Ellipsoid]]) -> FloatArray:
    """Length of m_lambda over [0, 1] for each pair (the paper's d-hat).

    Integrated in the logit of lambda over [l_lo, l_hi] chosen per pair so that
    the end pieces are below 1e-14 of the length; those pieces are added with
    the end-point speeds (dm/dl at 0 and 1 are B^-1 A (a - b) and A^-1 B (a - b)).
    """
    if not pairs:
        return np.empty(0)
    a_c, a_m, b_c, b_m = _stack(pairs)
    aa = np.einsum("nij,nj->ni", a_m, a_c)
    bb = np.einsum("nij,nj->ni", b_m, b_c)
    chord = np.linalg.norm(a_c - b_c, axis=1)
    v0 = np.linalg.norm(np.linalg.solve(b_m, (aa - np.einsum("nij,nj->ni", a_m, b_c))[..., None])[..., 0], axis=1)
    v1 = np.linalg.norm(np.linalg.solve(a_m, (np.einsum("nij,nj->ni", b_m, a_c) - bb)[..., None])[..., 0], axis=1)
    scale = np.maximum(chord, 1e-300)
    lam_lo = np.clip(_TAIL_FRACTION * scale / np.maximum(v0, 1e-300), 1e-300, 1e-3)
    lam_hi = 1.0 - np.clip(_TAIL_FRACTION * scale / np.maximum(v1, 1e-300), 1e-16, 1e-3)
    s_lo, s_hi = np.log(lam_lo / (1 - lam_lo)), np.log(lam_hi / (1 - lam_hi))
    s = s_lo[:, None] + (s_hi - s_lo)[:, None] * _UNIT_NODES[None, :]
    lam = 1.0 / (1.0 + np.exp(-s))
    speed_s = curve_speeds(a_m, b_m, aa, bb, lam) * lam * (1.0 - lam)  # |dm/ds|
    body = (speed_s * _UNIT_WEIGHTS[None, :]).sum(axis=1) * (s_hi - s_lo)
    tails = lam_lo * v0 + (1.0 - lam_hi) * v1
    return np.where(chord > 0, body + tails, 0.0)


def arc_length(a: Ellipsoid, b: Ellipsoid) -> float:
    return float(arc_length_many([(a, b)])[0])
