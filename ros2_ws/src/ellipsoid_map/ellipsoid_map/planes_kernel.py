"""Compiled (numba) IRIS step 1 in 2D: closest points of convex polygons in an ellipsoid's metric, and
the separating planes taken nearest-first (the same arithmetic as `iris.separating_hyperplanes`'s
numpy path, one compiled loop instead of ~10 numpy calls per plane).  Compiled once, cached on disk."""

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
def planes_2d(c: np.ndarray, c_inv: np.ndarray, center: np.ndarray, vertices: np.ndarray, seg_ends: np.ndarray,
              offsets: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Separating planes a^T x <= b (rows of the first two arrays), nearest obstacle first, skipping every
    obstacle already beyond a plane; and the smallest whitened obstacle distance (< 1: overlap)."""
    points, dists = closest_2d(c_inv, center, vertices, seg_ends, offsets, counts)
    n = offsets.shape[0]
    order = np.argsort(dists, kind="mergesort")
    excluded = np.zeros(n, dtype=np.bool_)
    normals = np.zeros((n, 2))
    rhs = np.zeros(n)
    m = 0
    for k in order:
        if excluded[k]:
            continue
        px, py = points[k, 0], points[k, 1]
        xs = c[0, 0] * px + c[0, 1] * py + center[0]
        ys = c[1, 0] * px + c[1, 1] * py + center[1]
        nx = c_inv[0, 0] * px + c_inv[1, 0] * py
        ny = c_inv[0, 1] * px + c_inv[1, 1] * py
        norm = np.sqrt(nx * nx + ny * ny)
        nx /= norm
        ny /= norm
        off = nx * xs + ny * ys
        normals[m, 0] = nx
        normals[m, 1] = ny
        rhs[m] = off
        m += 1
        for j in range(n):
            if excluded[j]:
                continue
            beyond = True
            for v in range(offsets[j], offsets[j] + counts[j]):
                if vertices[v, 0] * nx + vertices[v, 1] * ny < off - 1e-12:
                    beyond = False
                    break
            excluded[j] = beyond
        excluded[k] = True
    return normals[:m], rhs[:m], dists.min() if n else np.inf
