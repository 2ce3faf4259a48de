"""The faster per-tick Python gives the same bits as the numpy formulas it replaced (helpers.tick_reference):
same-seed bags stay identical (docs/benchmarks.md §3, "Bit-identical Python on the tick path")."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.unicycle import UnicycleLimits, braking_command, integrate_unicycle, integrate_unicycle_substeps
from helpers import tick_reference as ref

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
