"""Target speeds from consecutive poses (the topics carry positions and headings, not speeds)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


class TargetSpeedEstimator:
    """Speed of each target = distance between its last two poses / time between them.

    Until a target has two poses (or after the target count changes) the
    ``default_mps`` is used.
    """

    def __init__(self, default_mps: float, dt_s: float) -> None:
        self.default_mps = float(default_mps)
        self.dt_s = float(dt_s)
        self._tick: int | None = None
        self._positions: FloatArray | None = None
        self._speeds: FloatArray | None = None

    def update(self, tick: int, positions: ArrayLike) -> FloatArray:
        p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        if self._positions is None or self._tick is None or self._positions.shape != p.shape or tick <= self._tick:
            speeds = np.full(p.shape[0], self.default_mps)
        else:
            speeds = np.linalg.norm(p - self._positions, axis=1) / (self.dt_s * (tick - self._tick))
        if self._tick is None or tick > self._tick:
            self._tick, self._positions = int(tick), p.copy()
        self._speeds = speeds
        return speeds
