"""The faster per-tick Python gives the same bits as the numpy formulas it replaced (helpers.tick_reference):
same-seed bags stay identical (docs/benchmarks.md §3, "Bit-identical Python on the tick path")."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.unicycle import (
    UnicycleLimits,
    braking_command,
    integrate_unicycle,
    integrate_unicycle_substeps,
    wrap_angle,
)
from helpers import tick_reference as ref
from target_sim.world import _checked_command
from tracker_mpc.switching import predict_target

LIM = UnicycleLimits()
coord = st.floats(-50.0, 50.0, allow_nan=False)
angle = st.one_of(st.floats(-4.0, 4.0), st.floats(-1e4, 1e4))
speed = st.floats(-1.0, 4.0)
turn = st.floats(-4.0, 4.0)
accel = st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0))
limits = st.builds(UnicycleLimits, st.just(0.0), st.floats(0.5, 5.0), st.floats(0.5, 5.0), st.floats(0.1, 3.0),
                   st.floats(0.1, 3.0))


@settings(max_examples=400, deadline=None)
@given(st.tuples(coord, coord, angle, speed, turn), accel, st.floats(1e-3, 1.0), st.integers(1, 12), limits)
def test_plant_is_the_numpy_rk4_bit_for_bit(state: tuple, u: tuple, dt: float, substeps: int,
                                            lim: UnicycleLimits) -> None:
    want = ref.integrate_unicycle_substeps(np.array(state), np.array(u), dt, substeps, lim)
    got = integrate_unicycle_substeps(np.array(state), np.array(u), dt, substeps, lim)
    assert got.shape == want.shape and got.tobytes() == want.tobytes()
    assert integrate_unicycle(state, u, dt, substeps, lim).tobytes() == want[-1].tobytes()


@settings(max_examples=300, deadline=None)
@given(st.tuples(coord, coord, angle, speed, turn), st.floats(1e-3, 1.0))
def test_braking_command_bit_for_bit(state: tuple, dt: float) -> None:
    assert braking_command(np.array(state), dt, LIM).tobytes() == ref.braking_command(np.array(state), dt, LIM).tobytes()


def test_math_cos_sin_are_numpys_on_many_angles() -> None:
    # The float RK4 relies on math.cos/sin == np.cos/sin on float64 scalars (numpy's loops may use their own).
    x = np.random.default_rng(0).uniform(-1e3, 1e3, 200_000)
    x = np.concatenate([x, np.random.default_rng(1).uniform(-4.0, 4.0, 200_000)])
    assert np.cos(x).tobytes() == np.array([math.cos(v) for v in x.tolist()]).tobytes()
    assert np.sin(x).tobytes() == np.array([math.sin(v) for v in x.tolist()]).tobytes()
    scalars = x[:2000]
    assert all(np.cos(s) == math.cos(float(s)) and np.sin(s) == math.sin(float(s)) for s in scalars)


any_float = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=500, deadline=None)
@given(st.one_of(any_float, st.floats(-1e6, 1e6), st.sampled_from([math.pi, -math.pi, 0.0, -0.0, 3 * math.pi])))
def test_wrap_angle_of_a_float_is_numpys_remainder_bit_for_bit(a: float) -> None:
    with np.errstate(invalid="ignore"):  # inf: nan either way
        got, want = wrap_angle(a), ref.wrap_angle(a)
        assert type(got) is float
        assert np.float64(got).tobytes() == want.tobytes()
        assert wrap_angle(np.float64(a)).tobytes() == want.tobytes()  # numpy scalars keep numpy's path


def test_wrap_angle_of_many_floats() -> None:
    x = np.concatenate([np.random.default_rng(2).uniform(-20.0, 20.0, 100_000),
                        np.random.default_rng(3).normal(0.0, 1e-3, 10_000)])
    assert np.array([wrap_angle(v) for v in x.tolist()]).tobytes() == ref.wrap_angle(x).tobytes()


@settings(max_examples=300, deadline=None)
@given(st.lists(st.one_of(any_float, st.integers(-5, 5)), min_size=0, max_size=3))
def test_command_check_accepts_what_it_did(command: list) -> None:
    ok = ref.command_ok(command)
    if ok:
        assert _checked_command(0, command).tobytes() == np.asarray(command, dtype=np.float64).tobytes()
    else:
        with pytest.raises(ValueError, match="tracker 0: command must be 2 finite numbers"):
            _checked_command(0, command)


@settings(max_examples=300, deadline=None)
@given(st.tuples(coord, coord), angle, st.floats(0.0, 3.0), angle, st.integers(1, 30), st.floats(0.01, 0.5),
       st.booleans())
def test_predict_target_bit_for_bit(p: tuple, heading: float, speed: float, eta: float, n: int, dt: float,
                                    numpy_scalars: bool) -> None:
    if numpy_scalars:  # the tracker passes numpy scalars read from its message arrays
        heading, speed, eta = np.float64(heading), np.float64(speed), np.float64(eta)  # type: ignore[assignment]
    got = predict_target(np.array(p), heading, speed, eta, n, dt)
    want = ref.predict_target(np.array(p), heading, speed, eta, n, dt)
    for g, w in zip(got, want):
        assert g.shape == w.shape and g.dtype == w.dtype and g.tobytes() == w.tobytes()
