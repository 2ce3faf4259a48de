"""Compiled (numba) raster query for `connectivity.FreeRaster.cells_in`: the cells of a box whose centre
lies in an ellipsoid, without forming the box's index grid in numpy.  Cached on disk."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def cells_in_box(lo: np.ndarray, hi: np.ndarray, shape: np.ndarray, centers: np.ndarray, center: np.ndarray,
                 mat: np.ndarray, level: float) -> np.ndarray:
    """Flat (row-major) indices of the cells lo..hi (inclusive, per axis) whose centre x has
    (x - center)^T mat (x - center) <= level, in row-major order."""
    dim = lo.shape[0]
    size = 1
    for r in range(dim):
        size *= hi[r] - lo[r] + 1
    out = np.empty(size, dtype=np.int64)
    idx = lo.copy()
    count = 0
    diff = np.empty(dim)
    for _ in range(size):
        flat = 0
        for r in range(dim):
            flat = flat * shape[r] + idx[r]
        for r in range(dim):
            diff[r] = centers[flat, r] - center[r]
        val = 0.0
        for r in range(dim):
            acc = 0.0
            for c in range(dim):
                acc += mat[r, c] * diff[c]
            val += diff[r] * acc
        if val <= level:
            out[count] = flat
            count += 1
        for r in range(dim - 1, -1, -1):  # next index, last axis fastest
            idx[r] += 1
            if idx[r] <= hi[r]:
                break
            idx[r] = lo[r]
    return out[:count]
