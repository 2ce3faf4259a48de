"""Statistics of per-run values: bootstrap confidence intervals and paired differences by seed.

Pure numpy/scipy. Confidence intervals are percentile bootstrap intervals (BOOT_RESAMPLES
resamples, a fixed seed, so a report is reproducible); paired differences use the seeds two
methods share, with the two-sided Wilcoxon signed-rank test (exact for small n).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from scipy import stats as sps

BOOT_RESAMPLES = 10_000
BOOT_SEED = 20240613
CI_LEVEL = 0.95


@dataclass(frozen=True)
class Estimate:
    value: float
    lo: float | None  # None when n < 2 (no interval)
    hi: float | None


def bootstrap_ci(values: np.ndarray | list[float], stat: Callable[[np.ndarray], float] = np.median,
                 level: float = CI_LEVEL, resamples: int = BOOT_RESAMPLES, seed: int = BOOT_SEED) -> Estimate:
    """stat(values) with its percentile bootstrap interval."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        raise ValueError("no values")
    value = float(stat(x))
    if x.size < 2:
        return Estimate(value, None, None)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(resamples, x.size))
    boot = np.apply_along_axis(stat, 1, x[idx]) if stat not in (np.mean, np.median) else stat(x[idx], axis=1)
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(boot, [tail, 100 - tail])
    return Estimate(value, float(lo), float(hi))


@dataclass(frozen=True)
class PairedDifference:
    """a - b over the seeds both have (negative: a is lower, i.e. better for ages)."""

    n: int
    seeds: list[int]
    median: float | None
    median_ci: Estimate | None
    mean: float | None
    a_lower: int  # seeds where a < b
    b_lower: int
    p_value: float | None  # Wilcoxon signed-rank, two-sided; None when n == 0


def paired_difference(a: Mapping[int, float], b: Mapping[int, float]) -> PairedDifference:
    seeds = sorted(set(a) & set(b))
    d = np.array([a[s] - b[s] for s in seeds], dtype=np.float64)
    if d.size == 0:
        return PairedDifference(0, [], None, None, None, 0, 0, None)
    return PairedDifference(
        n=int(d.size), seeds=seeds, median=float(np.median(d)), median_ci=bootstrap_ci(d, np.median),
        mean=float(d.mean()), a_lower=int((d < 0).sum()), b_lower=int((d > 0).sum()), p_value=wilcoxon_p(d),
    )


def wilcoxon_p(d: np.ndarray) -> float:
    """Two-sided Wilcoxon signed-rank p-value of paired differences d (1.0 when all are zero)."""
    d = np.asarray(d, dtype=np.float64)
    if not np.any(d != 0):
        return 1.0
    return float(sps.wilcoxon(d, zero_method="wilcox", alternative="two-sided").pvalue)
