"""The unicycle model and the RK4 plant integrator (ellipsoid_map.unicycle)."""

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
    unicycle_rhs,
    wrap_angle,
)

LIM = UnicycleLimits()
finite = st.floats(-10.0, 10.0, allow_nan=False)


def test_rhs_is_the_paper_model() -> None:
    w = np.array([1.0, 2.0, 0.5, 2.0, -0.3])
    f = unicycle_rhs(w, np.array([0.7, -1.1]))
    np.testing.assert_allclose(f, [2.0 * math.cos(0.5), 2.0 * math.sin(0.5), -0.3, 0.7, -1.1])


def test_rhs_symbolic_matches_numeric() -> None:
    import casadi as ca

    w, u = ca.SX.sym("w", 5), ca.SX.sym("u", 2)
    fun = ca.Function("f", [w, u], [unicycle_rhs(w, u)])
    x, a = np.array([0.3, -1.0, 2.0, 1.5, 0.4]), np.array([-0.2, 1.3])
    np.testing.assert_allclose(np.asarray(fun(x, a)).ravel(), unicycle_rhs(x, a), rtol=1e-14)


def test_straight_line_with_constant_acceleration_is_exact() -> None:
    # theta fixed, v(t) = v0 + a t: x(t) = v0 t + a t^2 / 2 (RK4 is exact for polynomials of degree <= 4)
    out = integrate_unicycle([0, 0, 0, 1.0, 0], [0.5, 0.0], 1.0, substeps=3)
    np.testing.assert_allclose(out, [1.25, 0.0, 0.0, 1.5, 0.0], atol=1e-12)


def test_circle_converges_to_the_exact_arc() -> None:
    v, omega, t = 2.0, 1.0, 1.0
    exact = [v / omega * math.sin(omega * t), v / omega * (1 - math.cos(omega * t)), omega * t, v, omega]
    coarse = integrate_unicycle([0, 0, 0, v, omega], [0, 0], t, substeps=2)
    fine = integrate_unicycle([0, 0, 0, v, omega], [0, 0], t, substeps=20)
    assert np.abs(fine - exact).max() < 1e-7 < np.abs(coarse - exact).max()


def test_substeps_start_at_the_state_and_end_at_integrate() -> None:
    w0 = np.array([1.0, -2.0, 0.3, 1.0, 0.2])
    path = integrate_unicycle_substeps(w0, [0.4, -0.5], 0.125, 7)
    assert path.shape == (8, 5)
    np.testing.assert_array_equal(path[0], w0)
    np.testing.assert_array_equal(path[-1], integrate_unicycle(w0, [0.4, -0.5], 0.125, 7))


def test_inputs_and_velocities_are_clipped() -> None:
    # a = +5 is clipped to +1; v saturates at v_max instead of growing past it
    out = integrate_unicycle([0, 0, 0, 2.95, 0], [5.0, 0.0], 0.125, 10)
    assert out[3] == pytest.approx(LIM.v_max)
    rev = integrate_unicycle([0, 0, 0, 0.05, 0], [-1.0, 0.0], 0.125, 10)
    assert rev[3] == 0.0 and rev[0] >= 0.0  # no reversing below v = 0


def test_bad_substeps_rejected() -> None:
    with pytest.raises(ValueError, match="substeps"):
        integrate_unicycle([0, 0, 0, 0, 0], [0, 0], 0.1, 0)


def test_limits_validate() -> None:
    with pytest.raises(ValueError, match="inconsistent"):
        UnicycleLimits(v_min=2.0, v_max=1.0)


@settings(max_examples=60, deadline=None)
@given(
    st.tuples(finite, finite, finite, st.floats(-1.0, 4.0), st.floats(-4.0, 4.0)),
    st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0)),
    st.integers(1, 12),
)
def test_plant_always_holds_the_bounds(state: tuple, accel: tuple, substeps: int) -> None:
    for w in integrate_unicycle_substeps(np.array(state), np.array(accel), 0.125, substeps):
        assert LIM.state_within(w)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 3.0), st.floats(-3.0, 3.0))
def test_braking_command_never_overshoots(v: float, omega: float) -> None:
    w = np.array([0.0, 0.0, 0.0, v, omega])
    u = braking_command(w, 0.125)
    assert LIM.control_within(u)
    nxt = integrate_unicycle(w, u, 0.125, 10)
    assert 0.0 <= nxt[3] <= v + 1e-12 and abs(nxt[4]) <= abs(omega) + 1e-12
    assert nxt[4] * omega >= -1e-12  # omega never flips sign (beyond rounding)


def test_wrap_angle() -> None:
    np.testing.assert_allclose(wrap_angle([0.0, math.pi, 3 * math.pi / 2, -7.0]), [0.0, -math.pi, -math.pi / 2, -7.0 + 2 * math.pi])


edge = st.sampled_from([0.0, -0.0, 1.0, -1.0, 2.0, -2.0, 3.0, -3.0, math.nan, math.inf, -math.inf])


@settings(max_examples=300, deadline=None)
@given(st.one_of(finite, edge), st.one_of(finite, edge), st.one_of(finite, edge), st.one_of(finite, edge))
def test_clipping_is_np_clip_bit_for_bit(a: float, alpha: float, v: float, omega: float) -> None:
    # The scalar clip must give exactly np.clip's bits (signed zeros on a tie, NaN): same-seed bags stay identical.
    want_u = np.array([np.clip(a, -LIM.a_max, LIM.a_max), np.clip(alpha, -LIM.alpha_max, LIM.alpha_max)])
    assert LIM.clip_control([a, alpha]).tobytes() == want_u.tobytes()
    w = np.array([0.5, -1.0, 0.3, v, omega])
    want_w = w.copy()
    want_w[3], want_w[4] = np.clip(v, LIM.v_min, LIM.v_max), np.clip(omega, -LIM.omega_max, LIM.omega_max)
    assert LIM.clip_state(w).tobytes() == want_w.tobytes()
