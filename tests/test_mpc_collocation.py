"""Third-order collocation schemes (tracker_mpc.collocation)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.unicycle import integrate_unicycle
from tracker_mpc.collocation import SCHEMES, CollocationScheme

H = 0.125
states = st.tuples(
    st.floats(-10, 10), st.floats(-10, 10), st.floats(-4, 4), st.floats(0, 3), st.floats(-3, 3)
).map(np.array)
controls = st.tuples(st.floats(-1, 1), st.floats(-2, 2)).map(np.array)


def _functions(name: str) -> tuple[CollocationScheme, ca.Function]:
    scheme = CollocationScheme(name, H)
    x, u, z = ca.SX.sym("x", 5), ca.SX.sym("u", 2), ca.SX.sym("z", scheme.helper_dim)
    iv = scheme.interval(x, u, z)
    outs = [iv.end_state, iv.defects, ca.vertcat(*iv.inner_points)]
    return scheme, ca.Function(name, [x, u, z], outs)


EXPLICIT = _functions("hermite_simpson_explicit")
IMPLICIT = _functions("hermite_simpson")


@settings(max_examples=80, deadline=None)
@given(states, controls)
def test_explicit_hermite_simpson_solves_the_collocation_equations_exactly(x: np.ndarray, u: np.ndarray) -> None:
    scheme, fun = EXPLICIT
    end = np.asarray(fun(x, u, np.zeros(0))[0]).ravel()
    defect = ca.Function("d", [], [scheme.hermite_simpson_defect(ca.DM(x), ca.DM(u), ca.DM(end))])()["o0"]
    assert np.abs(np.asarray(defect)).max() < 1e-12
    # and the implicit scheme (helpers = x_{k+1}) has zero defect at the same point
    _, implicit = IMPLICIT
    assert np.abs(np.asarray(implicit(x, u, end)[1])).max() < 1e-12


@settings(max_examples=40, deadline=None)
@given(states, controls)
def test_hermite_simpson_is_close_to_the_plant(x: np.ndarray, u: np.ndarray) -> None:
    _, fun = EXPLICIT
    end = np.asarray(fun(x, u, np.zeros(0))[0]).ravel()
    exact = integrate_unicycle(x, u, H, 50)
    if exact[3] in (0.0, 3.0) or abs(exact[4]) == 3.0:
        return  # the plant saturated inside the step; the model does not (the NLP's bounds prevent it)
    assert np.abs(end - exact).max() < 1e-5


@pytest.mark.parametrize("name", ["radau3", "legendre3", "hermite_simpson"])
def test_implicit_schemes_vanish_on_the_plant_trajectory(name: str) -> None:
    scheme = CollocationScheme(name, H)
    _, fun = _functions(name)
    x, u = np.array([0.5, -1.0, 0.7, 2.0, 1.5]), np.array([0.5, -1.0])
    z = scheme.helper_guess(x, u, substeps=200)
    end, defects, _ = (np.asarray(o).ravel() for o in fun(x, u, z))
    np.testing.assert_allclose(end, integrate_unicycle(x, u, H, 200), atol=1e-4)
    assert np.abs(defects).max() < 1e-4  # interpolation error of a degree-3 polynomial over h = 0.125


def test_inner_points_lie_inside_the_interval() -> None:
    for name in SCHEMES:
        scheme, fun = _functions(name)
        x, u = np.array([0.0, 0.0, 0.0, 2.0, 0.0]), np.array([0.0, 0.0])
        z = scheme.helper_guess(x, u, 20)
        inner = np.asarray(fun(x, u, z)[2]).reshape(-1, 2)
        assert inner.shape[0] == len(scheme.inner_times)
        np.testing.assert_allclose(inner[:, 0], 2.0 * H * np.asarray(scheme.inner_times), atol=1e-9)


def test_unknown_scheme_rejected() -> None:
    with pytest.raises(ValueError, match="unknown collocation scheme"):
        CollocationScheme("euler", H)
