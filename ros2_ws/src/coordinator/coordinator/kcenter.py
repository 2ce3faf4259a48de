"""Greedy k-center (Gonzalez farthest-first) over a metric graph, and the regions it induces.

Paper Sec. V-B: start from one random vertex, then k - 1 times add the vertex
farthest from the chosen centres.  On a metric (the ellipsoid graph's
all-pairs shortest distances) the covering radius is at most twice the
optimum.  Unreachable pairs (dist = inf, a disconnected map) are farthest of
all, so every further component receives a centre before any vertex of a
covered one (assignment.build_static_regions therefore runs it on the
largest component only).
"""

from __future__ import annotations

import numpy as np

from ellipsoid_map.errors import ConfigError


def greedy_k_center(dist: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (k,) of the centres in the order chosen; the first is uniform from `rng`.

    Ties for the farthest vertex go to the lowest index, so a seed fixes the result.
    """
    dist = np.asarray(dist, dtype=np.float64)
    n = dist.shape[0]
    if dist.ndim != 2 or dist.shape != (n, n) or n == 0:
        raise ConfigError(f"k-center: distance matrix of shape {dist.shape} is not square and non-empty")
    if not 1 <= k <= n:
        raise ConfigError(f"k-center: num_trackers = {k} must be between 1 and the number of ellipsoids ({n})")
    centers = [int(rng.integers(n))]
    to_nearest = dist[centers[0]].copy()
    for _ in range(k - 1):
        to_nearest[centers] = -1.0  # a centre is never chosen twice (it matters only when all are 0)
        nxt = int(np.argmax(to_nearest))
        centers.append(nxt)
        to_nearest = np.minimum(to_nearest, dist[nxt])
    return np.asarray(centers, dtype=np.int64)


def nearest_center(dist: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """For every vertex, the index into `centers` (= tracker) of its nearest centre (ties: lowest)."""
    return np.argmin(np.asarray(dist)[np.asarray(centers)], axis=0).astype(np.int64)


def covering_radius(dist: np.ndarray, centers: np.ndarray) -> float:
    """max over vertices of the distance to the nearest centre."""
    return float(np.max(np.min(np.asarray(dist)[np.asarray(centers)], axis=0)))
