"""Read-only results remembered by key: the per-tick queries a tracker repeats (planning, controller)."""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

import numpy as np

V = TypeVar("V")


def _freeze(value: object) -> None:
    """Make the arrays of ``value`` (an array or a tuple of them) read-only: a caller that wrote to a
    remembered result would change every later answer."""
    for item in value if isinstance(value, tuple) else (value,):
        if isinstance(item, np.ndarray):
            item.flags.writeable = False


class Memo(Generic[V]):
    """``make()``'s value per key, computed once and frozen; with ``limit``, forgotten all at once when
    ``limit`` keys are held (the keys of a tick repeat within the tick, not across many)."""

    def __init__(self, limit: int | None = None) -> None:
        self._values: dict[Hashable, V] = {}
        self._limit = limit

    def __len__(self) -> int:
        return len(self._values)

    def get(self, key: Hashable, make: Callable[[], V]) -> V:
        value = self._values.get(key)
        if value is None:
            value = make()
            _freeze(value)
            if self._limit is not None and len(self._values) >= self._limit:
                self._values.clear()
            self._values[key] = value
        return value
