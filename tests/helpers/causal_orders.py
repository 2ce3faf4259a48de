"""Deliver a protocol's messages in a random order that the real system could produce (tests only)."""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import TypeVar

from hypothesis import strategies as st

M = TypeVar("M", bound=Hashable)


def deliver_in_random_causal_order(
    messages: list[M],
    available: Callable[[M, list[M]], bool],
    deliver: Callable[[M], None],
    data: st.DataObject,
) -> None:
    """Deliver every message once, in an order drawn from ``data`` among the messages ``available``
    (given those still pending); any delivered one may come once more later (a duplicate, or a late
    repeat).  Fails if pending messages are left and none is available: the protocol stalls."""
    pending = list(messages)
    repeats: list[M] = []
    while pending or repeats:
        ready = [m for m in pending if available(m, pending)]
        assert ready or not pending, f"the protocol stalls; pending {pending}"
        choices = ready + repeats
        msg = choices[data.draw(st.integers(0, len(choices) - 1))]
        if msg in pending:
            pending.remove(msg)
            if data.draw(st.booleans()):
                repeats.append(msg)
        else:
            repeats.remove(msg)
        deliver(msg)
