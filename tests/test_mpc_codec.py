"""monitoring_common.codec.tracker_msgs: /tracker_<i>/plan and /tracker_<i>/mpc_stats."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.errors import MessageError
from monitoring_common.codec.sim_time import tick_of_stamp
from monitoring_common.codec.tracker_msgs import (
    MpcStats,
    decode_mpc_stats,
    decode_plan,
    encode_mpc_stats,
    encode_plan,
)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 100_000), st.integers(2, 41), st.integers(0, 2**31 - 1))
def test_plan_round_trip(tick: int, n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    states = np.column_stack([rng.uniform(-15, 15, (n, 2)), rng.uniform(-9, 9, n), rng.uniform(0, 3, (n, 2))])
    msg = encode_plan(tick, states)
    assert msg.header.frame_id == "map" and len(msg.poses) == n
    assert [tick_of_stamp(p.header.stamp) for p in msg.poses] == list(range(tick, tick + n))
    got_tick, xyyaw = decode_plan(msg)
    assert got_tick == tick
    np.testing.assert_allclose(xyyaw[:, :2], states[:, :2])
    dyaw = (xyyaw[:, 2] - states[:, 2] + math.pi) % (2 * math.pi) - math.pi
    assert np.abs(dyaw).max() < 1e-9


def test_plan_rejects_bad_shape() -> None:
    with pytest.raises(MessageError, match="plan: states must be"):
        encode_plan(0, np.zeros((3, 2)))


def _stats() -> MpcStats:
    return MpcStats(
        tick=17,
        solve_time_s=0.0031,
        iterations=12,
        status=1,
        fallbacks_total=3,
        fallbacks_by_cause={"solver_failed": 2, "max_iter": 1, "timeout": 0},
        cost_mode="adjacent",
        h_t=9,
        h_e=41,
        ellipsoids=(4, 7),
        solve_cpu_s=0.0028,
    )


def test_stats_round_trip_with_labelled_columns() -> None:
    msg = encode_mpc_stats(_stats())
    cols = msg.layout.dim[1].label.split(",")
    assert cols[:5] == ["tick", "solve_time_s", "iterations", "status", "fallbacks_total"]
    assert "fallbacks_solver_failed" in cols and len(cols) == len(msg.data) == msg.layout.dim[1].size
    assert decode_mpc_stats(msg) == _stats()


def test_stats_without_cpu_column_decode_cpu_as_nan() -> None:
    """Bags recorded before the solve_cpu_s column existed still decode."""
    msg = encode_mpc_stats(_stats())
    cols = msg.layout.dim[1].label.split(",")
    keep = [i for i, c in enumerate(cols) if c != "solve_cpu_s"]
    msg.layout.dim[1].label = ",".join(cols[i] for i in keep)
    msg.data = [msg.data[i] for i in keep]
    msg.layout.dim[1].size = len(keep)
    decoded = decode_mpc_stats(msg)
    assert math.isnan(decoded.solve_cpu_s) and decoded.solve_time_s == _stats().solve_time_s


def test_stats_decoding_goes_by_column_name() -> None:
    msg = encode_mpc_stats(_stats())
    cols = msg.layout.dim[1].label.split(",")
    order = list(reversed(range(len(cols))))
    msg.layout.dim[1].label = ",".join(cols[i] for i in order) + ",extra_column"
    msg.data = [msg.data[i] for i in order] + [99.0]
    msg.layout.dim[1].size = len(msg.data)
    assert decode_mpc_stats(msg) == _stats()


def test_stats_errors() -> None:
    bad = _stats()
    bad.cost_mode = "flying"
    with pytest.raises(MessageError, match="unknown cost_mode 'flying'"):
        encode_mpc_stats(bad)
    msg = encode_mpc_stats(_stats())
    msg.data = list(msg.data)[:-1]
    with pytest.raises(MessageError, match="values for"):
        decode_mpc_stats(msg)
    msg = encode_mpc_stats(_stats())
    msg.layout.dim[1].label = msg.layout.dim[1].label.replace("h_e", "h_x")
    with pytest.raises(MessageError, match="missing columns \\['h_e'\\]"):
        decode_mpc_stats(msg)
