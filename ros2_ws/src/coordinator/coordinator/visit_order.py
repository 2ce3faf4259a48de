"""Staleness-ordered visiting (paper Sec. V-B): t_seen per target and the heuristic h.

h_j = D-hat(tracker, target_j) - w_staleness * (t_now - t_seen_j), visited in
ascending h.  w_staleness is in m/s (a metre of detour is worth 1/w seconds
of staleness); the authors used 1 m per 0.125 s tick = 8 m/s.  A target
never seen has t_seen = 0 (the run start).  Unreachable targets (D-hat = inf)
come last; ties are broken by target id so the order is deterministic.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

DEFAULT_W_STALENESS_MPS = 8.0


class SeenTimes:
    """t_seen (s) of every target, starting at the run start (0)."""

    def __init__(self, num_targets: int, t_start_s: float = 0.0):
        self.t_seen_s = np.full(num_targets, float(t_start_s))

    def mark(self, targets: Iterable[int], t_s: float) -> None:
        for j in targets:
            self.t_seen_s[int(j)] = max(self.t_seen_s[int(j)], float(t_s))

    def ages_s(self, t_now_s: float) -> np.ndarray:
        return float(t_now_s) - self.t_seen_s


def staleness_heuristic(dhat_m: np.ndarray, ages_s: np.ndarray, w_staleness_mps: float) -> np.ndarray:
    """h per target (inf stays inf: an unreachable target is never preferred)."""
    return np.asarray(dhat_m, dtype=np.float64) - w_staleness_mps * np.asarray(ages_s, dtype=np.float64)


def visit_order(
    target_ids: np.ndarray, dhat_m: np.ndarray, ages_s: np.ndarray, w_staleness_mps: float
) -> list[int]:
    """The given targets sorted by ascending h (ties: lower id first).

    dhat_m and ages_s are indexed like target_ids (one entry per listed target).
    """
    ids = np.asarray(target_ids, dtype=np.int64)
    h = staleness_heuristic(dhat_m, ages_s, w_staleness_mps)
    return [int(ids[k]) for k in np.lexsort((ids, h))]


def visit_orders(
    owners: np.ndarray, dhat_m: np.ndarray, ages_s: np.ndarray, w_staleness_mps: float
) -> list[list[int]]:
    """Every tracker's targets in visit order, in one sort: entry i equals
    ``visit_order(mine, dhat_m[i, mine], ages_s[mine], w)`` with mine = the targets owned by i.

    owners (M,) tracker of each target (-1: none); dhat_m (N, M); ages_s (M,).
    """
    owners = np.asarray(owners, dtype=np.int64)
    dhat = np.asarray(dhat_m, dtype=np.float64)
    n = dhat.shape[0]
    ids = np.flatnonzero(owners >= 0)
    own = owners[ids]
    h = staleness_heuristic(dhat[own, ids], np.asarray(ages_s, dtype=np.float64)[ids], w_staleness_mps)
    order = np.lexsort((ids, h, own))
    sorted_ids, sorted_owner = ids[order].tolist(), own[order]
    bounds = np.searchsorted(sorted_owner, np.arange(n + 1)).tolist()
    return [sorted_ids[bounds[i]:bounds[i + 1]] for i in range(n)]
