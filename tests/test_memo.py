"""ellipsoid_map.memo.Memo: computed once per key, frozen, forgotten at its limit."""

from __future__ import annotations

import numpy as np
import pytest

from ellipsoid_map.memo import Memo


def test_a_value_is_made_once_per_key_and_frozen() -> None:
    made: list[int] = []
    memo: Memo[tuple[np.ndarray, np.ndarray]] = Memo()

    def make() -> tuple[np.ndarray, np.ndarray]:
        made.append(1)
        return np.zeros(3), np.ones(2)

    first = memo.get("k", make)
    assert memo.get("k", make) is first and len(made) == 1 and len(memo) == 1
    for array in first:
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 5.0


def test_at_its_limit_it_forgets_every_key_at_once() -> None:
    memo: Memo[np.ndarray] = Memo(limit=2)
    memo.get(1, lambda: np.zeros(1))
    memo.get(2, lambda: np.zeros(1))
    assert len(memo) == 2
    third = memo.get(3, lambda: np.ones(1))
    assert len(memo) == 1 and memo.get(3, lambda: np.zeros(1)) is third
