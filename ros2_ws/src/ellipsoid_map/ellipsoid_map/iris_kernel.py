"""Compiled (numba) pieces of the IRIS inflation (`iris.inflate_ellipsoid`): closest points of convex
polygons in an ellipsoid's metric (2D), the separating planes taken nearest-first, and the pull of an
MVIE back toward the seed.  Ellipsoids here are affine pairs (C, d): {C u + d : ||u|| <= 1}, C
symmetric.  Compiled once, cached on disk."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def closest_2d(c_inv: np.ndarray, center: np.ndarray, vertices: np.ndarray, seg_ends: np.ndarray,
               offsets: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per polygon (edges vertices -> seg_ends, pieces by offsets/counts): its closest point to
    ``center`` in the metric ||c_inv (x - center)||, whitened, and the whitened distance (0 inside;
    a degenerate piece, a point or a segment, has no inside)."""
    n = offsets.shape[0]
    points = np.zeros((n, 2))
    dists = np.zeros(n)
    for k in range(n):
        best = np.inf
        pos = True
        neg = True
        solid = False
        for v in range(offsets[k], offsets[k] + counts[k]):
            x0 = vertices[v, 0] - center[0]
            y0 = vertices[v, 1] - center[1]
            x1 = seg_ends[v, 0] - center[0]
            y1 = seg_ends[v, 1] - center[1]
            sx = c_inv[0, 0] * x0 + c_inv[0, 1] * y0
            sy = c_inv[1, 0] * x0 + c_inv[1, 1] * y0
            ex = c_inv[0, 0] * x1 + c_inv[0, 1] * y1
            ey = c_inv[1, 0] * x1 + c_inv[1, 1] * y1
            gx = ex - sx
            gy = ey - sy
            len2 = gx * gx + gy * gy
            u = -(sx * gx + sy * gy) / max(len2, 1e-300)
            u = min(max(u, 0.0), 1.0)
            px = sx + u * gx
            py = sy + u * gy
            d2 = px * px + py * py
            if d2 < best:
                best = d2
                points[k, 0] = px
                points[k, 1] = py
            cross = sx * gy - sy * gx
            pos = pos and cross <= 0.0
            neg = neg and cross >= 0.0
            solid = solid or cross != 0.0
        dists[k] = 0.0 if (pos or neg) and solid else np.sqrt(best)
    return points, dists


@njit(cache=True)
def planes(c: np.ndarray, c_inv: np.ndarray, center: np.ndarray, points: np.ndarray, dists: np.ndarray,
           vertices: np.ndarray, offsets: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Separating planes a^T x <= b (rows of the two arrays) from the obstacles' closest points
    (whitened, with their whitened distances), nearest first, skipping every obstacle already
    entirely beyond a plane.  Each plane is tangent to the scaled ellipsoid at the closest point."""
    n, dim = points.shape
    order = np.argsort(dists, kind="mergesort")
    excluded = np.zeros(n, dtype=np.bool_)
    normals = np.zeros((n, dim))
    rhs = np.zeros(n)
    normal = np.zeros(dim)
    m = 0
    for k in order:
        if excluded[k]:
            continue
        off = 0.0
        norm = 0.0
        for r in range(dim):
            acc = 0.0
            for q in range(dim):
                acc += c_inv[q, r] * points[k, q]
            normal[r] = acc
            norm += acc * acc
        norm = np.sqrt(norm)
        for r in range(dim):
            normal[r] /= norm
            x_star = center[r]
            for q in range(dim):
                x_star += c[r, q] * points[k, q]
            off += normal[r] * x_star
        normals[m] = normal
        rhs[m] = off
        m += 1
        for j in range(n):
            if excluded[j]:
                continue
            beyond = True
            for v in range(offsets[j], offsets[j] + counts[j]):
                acc = 0.0
                for r in range(dim):
                    acc += vertices[v, r] * normal[r]
                if acc < off - 1e-12:
                    beyond = False
                    break
            excluded[j] = beyond
        excluded[k] = True
    return normals[:m], rhs[:m]


@njit(cache=True)
def seed_level(c: np.ndarray, d: np.ndarray, seed: np.ndarray) -> float:
    """Level ||C^-1 (seed - d)||^2 of ``seed`` in the ellipsoid (C, d)."""
    u = np.linalg.solve(c, seed - d)
    return float(u @ u)


@njit(cache=True)
def pull_toward_seed(c1: np.ndarray, d1: np.ndarray, c0: np.ndarray, d0: np.ndarray, seed: np.ndarray,
                     level: float) -> tuple[np.ndarray, np.ndarray]:
    """E_t = (t C1 + (1-t) C0, t d1 + (1-t) d0) for the largest t in [0, 1] (bisection, 25 halvings) with
    ``seed`` at level <= ``level`` (E_0, which holds the seed, at t = 0)."""
    lo, hi = 0.0, 1.0
    bound = min(level, 1.0 - 1e-9)
    for _ in range(25):
        mid = 0.5 * (lo + hi)
        if seed_level(mid * c1 + (1 - mid) * c0, mid * d1 + (1 - mid) * d0, seed) <= bound:
            lo = mid
        else:
            hi = mid
    return lo * c1 + (1 - lo) * c0, lo * d1 + (1 - lo) * d0


@njit(cache=True)
def _dot(x: np.ndarray, y: np.ndarray) -> float:
    acc = 0.0
    for r in range(x.shape[0]):
        acc += x[r] * y[r]
    return acc


@njit(cache=True)
def _solve_small(mat: np.ndarray, rhs: np.ndarray, n: int, out: np.ndarray) -> bool:
    """out[:n] = mat[:n, :n]^-1 rhs[:n] by Gaussian elimination with partial pivoting (mat and rhs are
    overwritten); False when a pivot vanishes (singular)."""
    for col in range(n):
        piv = col
        for a in range(col + 1, n):
            if abs(mat[a, col]) > abs(mat[piv, col]):
                piv = a
        if not abs(mat[piv, col]) > 1e-300:
            return False
        if piv != col:
            for b in range(n):
                mat[col, b], mat[piv, b] = mat[piv, b], mat[col, b]
            rhs[col], rhs[piv] = rhs[piv], rhs[col]
        for a in range(col + 1, n):
            f = mat[a, col] / mat[col, col]
            for b in range(col, n):
                mat[a, b] -= f * mat[col, b]
            rhs[a] -= f * rhs[col]
    for a in range(n - 1, -1, -1):
        acc = rhs[a]
        for b in range(a + 1, n):
            acc -= mat[a, b] * out[b]
        out[a] = acc / mat[a, a]
    return True


@njit(cache=True)
def min_norm_point(pts: np.ndarray) -> tuple[np.ndarray, bool]:
    """Closest point of conv(pts) to the origin, any dimension, by Wolfe's min-norm-point algorithm;
    ok False when it did not certify optimality (the caller then uses another method)."""
    k, dim = pts.shape
    norms = np.empty(k)
    scale = 0.0
    best = 0
    for i in range(k):
        norms[i] = _dot(pts[i], pts[i])
        scale = max(scale, norms[i])
        if norms[i] < norms[best]:
            best = i
    eps = 1e-12 * max(scale, 1e-300)
    support = np.zeros(dim + 1, dtype=np.int64)
    weights = np.zeros(dim + 1)
    mat = np.zeros((dim + 2, dim + 2))
    rhs = np.zeros(dim + 2)
    sol = np.zeros(dim + 2)
    support[0], weights[0], size = best, 1.0, 1
    x = pts[best].copy()
    for _major in range(50 * k + 10):
        xx = _dot(x, x)
        j, low = 0, np.inf
        for i in range(k):
            v = _dot(x, pts[i])
            if v < low:
                j, low = i, v
        if xx - low <= eps:
            return x, True
        for s in range(size):
            if support[s] == j:
                return x, False  # cannot improve numerically
        if size == dim + 1:
            return x, False
        support[size], weights[size] = j, 0.0
        size += 1
        for _minor in range(dim + 2):
            # affine minimiser of the support: [G 1; 1^T 0] [v; mu] = [0; 1]
            for a in range(size):
                for b in range(a, size):
                    g = _dot(pts[support[a]], pts[support[b]])
                    mat[a, b] = g
                    mat[b, a] = g
                mat[a, size] = 1.0
                mat[size, a] = 1.0
                rhs[a] = 0.0
            mat[size, size] = 0.0
            rhs[size] = 1.0
            if not _solve_small(mat, rhs, size + 1, sol):
                return x, False
            vmin = np.inf
            for s in range(size):
                vmin = min(vmin, sol[s])
            if vmin > 1e-14:
                weights[:size] = sol[:size]
                break
            theta = 1.0
            for s in range(size):
                if sol[s] <= 1e-14:
                    theta = min(theta, weights[s] / (weights[s] - sol[s]))
            kept = 0
            for s in range(size):
                w = theta * sol[s] + (1.0 - theta) * weights[s]
                if w > 1e-14:
                    support[kept], weights[kept] = support[s], w
                    kept += 1
            size = kept
            if size == 0:
                return x, False
        total = 0.0
        for s in range(size):
            total += weights[s]
        x[:] = 0.0
        for s in range(size):
            f = weights[s] / total
            for r in range(dim):
                x[r] += f * pts[support[s], r]
    return x, False


@njit(cache=True)
def closest_hulls(c_inv: np.ndarray, center: np.ndarray, vertices: np.ndarray, offsets: np.ndarray,
                  counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per piece (vertices by offsets/counts): the closest point of its hull to ``center`` in the metric
    ||c_inv (x - center)||, whitened, its whitened distance, and whether `min_norm_point` certified it."""
    n, dim = offsets.shape[0], vertices.shape[1]
    points = np.zeros((n, dim))
    dists = np.zeros(n)
    ok = np.zeros(n, dtype=np.bool_)
    scratch = np.zeros((counts.max() if n else 0, dim))
    for k in range(n):
        white = scratch[:counts[k]]
        for v in range(counts[k]):
            for r in range(dim):
                acc = 0.0
                for q in range(dim):
                    acc += c_inv[r, q] * (vertices[offsets[k] + v, q] - center[q])
                white[v, r] = acc
        p, good = min_norm_point(white)
        points[k] = p
        dists[k] = np.sqrt(_dot(p, p))
        ok[k] = good
    return points, dists, ok
