"""The parametric NLP (tracker_mpc.nlp): structure, switching by bounds, costs, solver agreement."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.unicycle import UnicycleLimits, integrate_unicycle
from tracker_mpc.nlp import FUNNEL_ALLOWANCE, KNOT_LEVEL_OFFSET, MpcConfig, MpcNlp, NlpParameters
from tracker_mpc.switching import ellipsoid_activity

N = 40
BIG = Ellipsoid.from_axes(np.array([0.0, 0.0]), np.array([6.0, 3.0]))
SMALL = Ellipsoid.from_axes(np.array([0.0, 0.0]), np.array([2.0, 1.0]))


@pytest.fixture(scope="module")
def fatrop() -> MpcNlp:
    return MpcNlp(MpcConfig(codegen=False))


@pytest.fixture(scope="module")
def ipopt() -> MpcNlp:
    return MpcNlp(MpcConfig(solver="ipopt", collocation="hermite_simpson", codegen=False))


def params(x0, first: Ellipsoid, second: Ellipsoid | None = None, goal=(4.0, 1.0), he: int | None = None,
           view_target=None, eta=0.0, brake=0.0) -> NlpParameters:
    second = second or first
    knot_active, inner_active = ellipsoid_activity(he if he is not None else N + 1, N, he is None)
    goals = np.tile(goal, (N, 1))
    view = view_target is not None
    return NlpParameters(
        x_init=np.asarray(x0, dtype=np.float64),
        ellipsoid_centers=np.stack([first.center, second.center]),
        ellipsoid_shapes=np.stack([first.shape, second.shape]),
        knot_active=knot_active,
        inner_active=inner_active,
        knot_goals=goals,
        knot_waypoint_weight=np.full(N, 0.0 if view or brake else 1.0),
        knot_targets=np.tile(view_target if view else (0.0, 0.0), (N, 1)),
        knot_etas=np.tile([math.cos(eta), math.sin(eta)], (N, 1)),
        knot_viewpoint_weight=np.full(N, 1.0 if view else 0.0),
        start_levels=np.array([first.level(np.asarray(x0)[:2])[0], second.level(np.asarray(x0)[:2])[0]]),
        brake=brake,
    )


def rest_guess(nlp: MpcNlp, x0) -> np.ndarray:
    x0 = np.asarray(x0, dtype=np.float64)
    states = np.tile(x0, (N + 1, 1))
    controls = np.zeros((N, 2))
    helpers = np.tile(nlp.scheme.helper_guess(x0, np.zeros(2)), (N, 1)).reshape(N, nlp.nz)
    return nlp.flatten(states, controls, helpers)


def check_feasible(nlp: MpcNlp, sol, ellipsoid: Ellipsoid) -> None:
    lim = UnicycleLimits()
    assert sol.success and sol.max_violation < 1e-4
    assert ellipsoid.level(sol.states[1:, :2]).max() <= nlp.config.level_max + 1e-4
    assert all(lim.state_within(w, 1e-6) for w in sol.states[1:])
    assert all(lim.control_within(u, 1e-6) for u in sol.controls)


def test_layout_matches_the_stage_structure(fatrop: MpcNlp) -> None:
    st = fatrop.stage_structure()
    assert st["N"] == N and fatrop.n_var == sum(st["nx"]) + sum(st["nu"])
    assert fatrop.n_g == sum(st["nx"][1:]) + sum(st["ng"])
    states = np.arange((N + 1) * 5, dtype=float).reshape(N + 1, 5)
    controls = -np.arange(N * 2, dtype=float).reshape(N, 2)
    s, c, _ = fatrop.unflatten(fatrop.flatten(states, controls, np.zeros((N, 0))))
    np.testing.assert_array_equal(s, states)
    np.testing.assert_array_equal(c, controls)


def test_fatrop_and_ipopt_reach_the_same_optimum(fatrop: MpcNlp, ipopt: MpcNlp) -> None:
    x0 = [-4.0, 0.0, 0.3, 0.0, 0.0]
    prm = params(x0, BIG)
    a = fatrop.solve(prm, rest_guess(fatrop, x0))
    b = ipopt.solve(prm, rest_guess(ipopt, x0))
    check_feasible(fatrop, a, BIG)
    check_feasible(ipopt, b, BIG)
    assert a.objective == pytest.approx(b.objective, rel=1e-4)
    np.testing.assert_allclose(a.states[:, :2], b.states[:, :2], atol=2e-2)
    # the plan is dynamically consistent with the plant
    np.testing.assert_allclose(integrate_unicycle(a.states[0], a.controls[0], 0.125, 20), a.states[1], atol=1e-5)


def test_the_active_ellipsoid_binds_and_an_inactive_one_does_not(fatrop: MpcNlp) -> None:
    x0 = [-1.0, 0.0, 0.0, 0.0, 0.0]
    inside = fatrop.solve(params(x0, SMALL, goal=(5.0, 0.0)), rest_guess(fatrop, x0))
    check_feasible(fatrop, inside, SMALL)
    assert SMALL.level(inside.states[1:, :2]).max() > fatrop.config.level_max - 0.01  # pressed to the edge
    # switch ellipsoid 1 off from knot 10 on and let a big ellipsoid 2 take over: the plan leaves SMALL
    both = fatrop.solve(params(x0, SMALL, BIG, goal=(5.0, 0.0), he=10), rest_guess(fatrop, x0))
    assert both.success
    assert SMALL.level(both.states[1:11, :2]).max() <= fatrop.config.level_max + 1e-4
    assert BIG.level(both.states[10:, :2]).max() <= fatrop.config.level_max + 1e-4
    assert np.linalg.norm(both.states[:, :2] - [5.0, 0.0], axis=1).min() < 0.2  # it gets to the goal outside SMALL


def test_viewpoint_cost_pulls_to_the_eta_side(fatrop: MpcNlp) -> None:
    # docs/architecture.md#10-decisions-the-paper-leaves-open: minimising -x~^T eta/||x~|| + (||x~||^2 - r^2)^2 puts the tracker at target + r eta.
    x0 = [-3.0, -2.0, 0.0, 0.0, 0.0]
    for eta in (0.0, math.pi / 2, math.pi):
        sol = fatrop.solve(params(x0, BIG, view_target=(0.0, 0.0), eta=eta), rest_guess(fatrop, x0))
        assert sol.success
        rel = sol.states[-1, :2]
        angle = math.atan2(abs(rel[0] * math.sin(eta) - rel[1] * math.cos(eta)), rel @ [math.cos(eta), math.sin(eta)])
        assert angle < 0.35 and abs(np.hypot(*rel) - 1.0) < 0.15  # at r = 1 m on the eta side


def test_brake_mode_stops_inside(fatrop: MpcNlp) -> None:
    x0 = [0.0, 0.0, 0.0, 2.5, 1.0]
    sol = fatrop.solve(params(x0, BIG, brake=1.0), rest_guess(fatrop, x0))
    check_feasible(fatrop, sol, BIG)
    assert abs(sol.states[-1, 3]) < 1e-2 and abs(sol.states[-1, 4]) < 1e-2


@pytest.mark.parametrize("fixed_rows", [True, False])
def test_upper_bounds_are_the_paper_d_values(fixed_rows: bool, fatrop: MpcNlp) -> None:
    nlp = fatrop if fixed_rows else MpcNlp(MpcConfig(codegen=False, fixed_rows=False))
    assert nlp.fixed_rows == fixed_rows
    x0 = [0.0, 0.0, 0.0, 0.0, 0.0]
    for prm in (params(x0, SMALL, BIG, he=10), params(x0, SMALL, BIG, he=1), params(x0, SMALL)):
        ub = nlp.ubg(prm)
        rows, interval, is_end = nlp._ell_rows, nlp._ell_index[:, 1], nlp._ell_is_end
        ell = nlp.row_ellipsoids(prm)
        on = ell >= 0
        # off rows: no bound (dropped), or with fixed rows the bound of a zero row
        assert (ub[rows[~on]] == (1.0 if fixed_rows else math.inf)).all()
        lmax = nlp.config.level_max
        np.testing.assert_allclose(ub[rows[on & is_end]], lmax - KNOT_LEVEL_OFFSET)
        np.testing.assert_allclose(ub[rows[on & ~is_end]], lmax)
        others = np.setdiff1d(np.arange(nlp.n_g), rows)
        assert (ub[others] == 0).all()  # equality rows
        # exactly the (ellipsoid, interval) pairs of the activity masks are bounded, each once
        for end, mask in ((True, prm.knot_active), (False, prm.inner_active)):
            got = {(int(e), int(k)) for e, k, b in zip(ell, interval, is_end == end) if b and e >= 0}
            assert got == {(int(e), int(k)) for e, k in zip(*np.nonzero(mask))}
    if fixed_rows:
        assert nlp.stage_structure()["ng"][1] == nlp.nz + nlp.n_inner + 2  # the same rows every solve
        with pytest.raises(ValueError, match="interval 3 is in both ellipsoids"):
            both = params(x0, SMALL, BIG, he=10)
            both.inner_active[:, 3] = True
            nlp.ubg(both)


@settings(max_examples=60, deadline=None)
@given(h_e=st.integers(1, N + 1), same=st.booleans(), start_level=st.floats(0.0, 1.3))
def test_fixed_rows_bound_what_the_activity_masks_say(fatrop: MpcNlp, h_e: int, same: bool,
                                                      start_level: float) -> None:
    """Property: for every switch knot, the fixed rows bound exactly the (ellipsoid, point) pairs of
    switching.ellipsoid_activity with the same bounds (funnel included) as one row per pair, and every other
    row is a zero row (factors 0, bound 1: never binds); the rows per stage do not depend on h_e."""
    switched = _switched_nlp()
    knot_active, inner_active = ellipsoid_activity(h_e, N, same)
    prm = params([math.sqrt(start_level) * 2.0, 0.0, 0.0, 0.0, 0.0], SMALL, SMALL if same else BIG)
    prm.knot_active, prm.inner_active = knot_active, inner_active
    ell_f, ell_s = fatrop.row_ellipsoids(prm), switched.row_ellipsoids(prm)
    ub_f, ub_s = fatrop.ubg(prm), switched.ubg(prm)

    def bounds(nlp: MpcNlp, ell: np.ndarray, ub: np.ndarray) -> dict:
        on = ell >= 0
        keys = zip(ell[on], nlp._ell_index[on, 1], nlp._ell_is_end[on])
        return {(int(e), int(k), bool(end)): b for (e, k, end), b in zip(keys, ub[nlp._ell_rows[on]])}

    assert bounds(fatrop, ell_f, ub_f) == bounds(switched, ell_s, ub_s)
    off = fatrop._ell_rows[ell_f < 0]
    assert (ub_f[off] == 1.0).all()
    off0, size = fatrop._layout["row_factors"]
    factors = fatrop.pack(prm)[off0 : off0 + size].reshape(-1, 2)
    np.testing.assert_array_equal(factors, np.stack([ell_f == 0, ell_f == 1], axis=1).astype(float))
    # casadi drops rows whose bounds are both infinite: none here, so FATROP sees the same rows every solve
    assert np.isfinite(ub_f).all() and not np.isfinite(ub_s).all()


_SWITCHED: list[MpcNlp] = []


def _switched_nlp() -> MpcNlp:
    """The rows-dropped transcription (fixed_rows off), built once."""
    if not _SWITCHED:
        _SWITCHED.append(MpcNlp(MpcConfig(codegen=False, fixed_rows=False)))
    return _SWITCHED[0]


def test_fixed_rows_and_dropped_rows_reach_the_same_optimum(fatrop: MpcNlp) -> None:
    """The zero rows change nothing but the solver's path: same optimum as the rows-dropped NLP."""
    switched = _switched_nlp()
    for x0, prm in (([-1.0, 0.0, 0.0, 1.0, 0.0], params([-1.0, 0.0, 0.0, 1.0, 0.0], BIG, SMALL, he=12)),
                    ([0.0, 0.0, 0.0, 0.0, 0.0], params([0.0, 0.0, 0.0, 0.0, 0.0], SMALL, BIG, goal=(5.0, 0.0), he=10)),
                    ([0.5, 0.2, 1.0, 0.5, 0.2], params([0.5, 0.2, 1.0, 0.5, 0.2], SMALL, goal=(1.5, 0.5)))):
        a = fatrop.solve(prm, rest_guess(fatrop, x0))
        b = switched.solve(prm, rest_guess(switched, x0))
        assert a.success and b.success and a.max_violation < 1e-4
        assert a.objective == pytest.approx(b.objective, rel=1e-3, abs=1e-3)
        np.testing.assert_allclose(a.states, b.states, atol=2e-2)


def test_recovery_funnel_starts_at_the_trackers_level(fatrop: MpcNlp) -> None:
    x0 = [2.0 * math.sqrt(1.2), 0.0, math.pi, 0.0, 0.0]  # level 1.2: outside SMALL, at rest, facing inwards
    prm = params(x0, SMALL)
    ub = fatrop.ubg(prm)
    first = fatrop._ell_rows[(fatrop.row_ellipsoids(prm) == 0) & fatrop._ell_is_end]
    bounds = ub[first]
    lmax = fatrop.config.level_max - KNOT_LEVEL_OFFSET
    assert 1.2 < bounds[0] <= 1.2 + FUNNEL_ALLOWANCE and np.all(np.diff(bounds) <= 1e-12)
    k = fatrop.config.recovery_knots
    assert bounds[k - 1] == pytest.approx(lmax) and bounds[k - 2] > lmax and np.allclose(bounds[k:], lmax)
    sol = fatrop.solve(prm, rest_guess(fatrop, x0))
    assert sol.success and SMALL.level(sol.states[k:, :2]).max() <= fatrop.config.level_max
    # no funnel when the tracker is inside: the plain bound from the first knot on
    inside = fatrop.ubg(params([0.0, 0.0, 0.0, 0.0, 0.0], SMALL))[first]
    np.testing.assert_allclose(inside, lmax)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="unknown solver"):
        MpcConfig(solver="snopt")
    with pytest.raises(ValueError, match="level_max"):
        MpcConfig(level_max=0.0)


@pytest.mark.slow
def test_compiled_functions_give_the_same_solution(fatrop: MpcNlp, tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("TRACKER_MPC_CACHE_DIR", str(tmp_path))
    compiled = MpcNlp(MpcConfig(codegen=True))
    assert compiled.compiled and list(tmp_path.glob("*.so"))
    x0 = [-4.0, 0.0, 0.3, 0.0, 0.0]
    prm = params(x0, BIG)
    fresh = MpcNlp(MpcConfig(codegen=False))  # a new casadi instance: the module's has solved before (options)
    a, b = fresh.solve(prm, rest_guess(fresh, x0)), compiled.solve(prm, rest_guess(compiled, x0))
    assert a.iterations == b.iterations
    np.testing.assert_allclose(a.states, b.states, atol=1e-9)
    again = MpcNlp(MpcConfig(codegen=True))  # from the cache this time
    assert again.compiled and len(list(tmp_path.glob("*.so"))) == 1


@pytest.mark.slow
def test_compiled_fatrop_solver_matches_casadi_and_forgets_history(fatrop: MpcNlp) -> None:
    """The ctypes FATROP solver (the default with codegen) gives casadi's fresh-instance solution with the
    same iteration count, honours the options after the active rows change (casadi's own instance falls
    back to FATROP's defaults then), and a solve does not depend on the solves before it."""
    compiled = MpcNlp(MpcConfig(codegen=True))  # the user cache: compiled once (~1 min), then loaded
    if compiled._direct is None:
        pytest.skip("no C compiler or no FATROP headers: the casadi solver is used")
    problems = [(params([-4.0, 0.0, 0.3, 0.0, 0.0], BIG), [-4.0, 0.0, 0.3, 0.0, 0.0]),
                (params([-1.0, 0.0, 0.0, 1.0, 0.0], BIG, SMALL, he=12), [-1.0, 0.0, 0.0, 1.0, 0.0]),
                (params([0.5, 0.2, 1.0, 0.5, 0.2], SMALL, goal=(1.5, 0.5)), [0.5, 0.2, 1.0, 0.5, 0.2])]
    first = [compiled.solve(prm, rest_guess(compiled, x0)) for prm, x0 in problems]
    for (prm, x0), got in zip(problems, first):
        fresh = MpcNlp(MpcConfig(codegen=False))  # a new casadi instance: its first solve has the options
        want = fresh.solve(prm, rest_guess(fresh, x0))
        assert got.success and got.iterations == want.iterations
        np.testing.assert_allclose(got.states, want.states, atol=1e-9)
    again = [compiled.solve(prm, rest_guess(compiled, x0)) for prm, x0 in reversed(problems)][::-1]
    for a, b in zip(first, again):
        assert a.iterations == b.iterations
        np.testing.assert_array_equal(a.states, b.states)
    # a lower cap for one solve (the controller's hard_start_max_iter), then the configured cap again
    prm, x0 = problems[0]
    capped = compiled.solve(prm, rest_guess(compiled, x0), max_iter=3)
    assert not capped.success and 3 <= capped.iterations <= 4 < first[0].iterations  # FATROP counts iteration 0
    after = compiled.solve(prm, rest_guess(compiled, x0))
    assert after.iterations == first[0].iterations
    np.testing.assert_array_equal(after.states, first[0].states)


@pytest.mark.slow
@pytest.mark.parametrize("fixed_rows", [True, False])
def test_compiled_solver_is_never_recreated_with_fixed_rows(fixed_rows: bool) -> None:
    """With fixed_rows a new switch knot keeps FATROP's solver object (no re-creation, ~0.5 ms each); without,
    every change of the rows per stage makes a new one, and that one still gets the options (the solution and
    iterations of a fresh casadi instance, whose first solve has them)."""
    compiled = MpcNlp(MpcConfig(codegen=True, fixed_rows=fixed_rows))
    if compiled._direct is None:
        pytest.skip("no C compiler or no FATROP headers: the casadi solver is used")
    x0 = [-1.0, 0.0, 0.0, 1.0, 0.0]
    compiled.solve(params(x0, BIG, SMALL, he=12), rest_guess(compiled, x0))
    before = compiled._direct.creations()
    switch_knots = (11, 10, 9, 20)
    sols = [compiled.solve(params(x0, BIG, SMALL, he=he), rest_guess(compiled, x0)) for he in switch_knots]
    assert compiled._direct.creations() - before == (0 if fixed_rows else len(switch_knots))
    for he, got in zip(switch_knots, sols):
        fresh = MpcNlp(MpcConfig(codegen=False, fixed_rows=fixed_rows))
        want = fresh.solve(params(x0, BIG, SMALL, he=he), rest_guess(fresh, x0))
        assert got.success and got.iterations == want.iterations
        np.testing.assert_allclose(got.states, want.states, atol=1e-9)
