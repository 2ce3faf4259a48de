"""One tracker's receding-horizon controller (paper Sec. IV and V-C): plan, switch, solve, fall back.

Every tick `TrackerController.step`:
1. plans the ellipsoid path from the tracker to its first assigned target
   (ellipsoid_map's Planner), takes the two collision ellipsoids M_1 = E*[0]
   (contains the tracker and waypoint 1) and M_2 = E*[1] (waypoints 1 and 2)
   and the next two waypoints;
2. picks the cost: viewpoint cost when the target shares the tracker's
   ellipsoid (one-ellipsoid path), waypoint 1 then viewpoint when it is in
   the adjacent one (two ellipsoids), else waypoint 1 then waypoint 2;
   no assignment -> hold (brake to rest inside the current ellipsoid);
3. shifts the previous solution by one step (the warm start), computes h_t
   and h_e on it (see `switching`), solves the parametric NLP;
4. on a failed, non-converged, constraint-violating or (optionally) slow
   solve falls back to the previous plan shifted (while it still has
   computed steps and still matches the measured state), else brakes inside
   the current ellipsoid (a braking solve of the same NLP, or the open-loop
   braking command if even that fails); every fallback is counted by cause.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from ellipsoid_map.errors import PlanningError
from ellipsoid_map.planning import Planner
from numpy.typing import ArrayLike, NDArray

from .dynamics import STATE_DIM, braking_command, integrate_unicycle
from .initial_guess import is_stationary, pursuit_rollout
from .nlp import MpcConfig, MpcNlp, NlpParameters, NlpSolution
from .switching import (
    constraint_switch_index,
    cost_selector,
    ellipsoid_activity,
    predict_target,
    viewpoint_switch_index,
    waypoint_switch_index,
)

FloatArray = NDArray[np.float64]
log = logging.getLogger(__name__)

STATUS_OK, STATUS_SHIFTED, STATUS_BRAKE = 0, 1, 2
COST_MODES = ("hold", "waypoint", "adjacent", "viewpoint")
FALLBACK_CAUSES = (
    "solver_failed",  # the solver reported failure (infeasible, restoration failed, numerical trouble)
    "max_iter",  # iteration cap reached: the deterministic "slow solve"
    "timeout",  # wall-clock cap reached (only when max_solve_time_s > 0)
    "constraint_violation",  # reported success but the point violates the constraints
    "solver_exception",  # the solver raised
    "unreachable_target",  # the planner found no path to the target
)


@dataclass(frozen=True)
class TargetObservation:
    """What the tracker knows about one assigned target at this tick."""

    position: FloatArray
    heading_rad: float
    eta_rad: float  # desired viewing direction (world frame), from the target towards the viewpoint
    speed_mps: float


@dataclass(frozen=True)
class ControllerConfig:
    mpc: MpcConfig = field(default_factory=MpcConfig)
    waypoint_radius_m: float = 0.5  # h_t: predicted knot this close to waypoint 1 switches to cost 2
    visit_radius_m: float = 2.0  # viewing cone (h_t in viewpoint mode), as the coordinator's visit test
    visit_half_angle_rad: float = math.pi / 6
    plan_match_tol_m: float = 0.3  # a shifted plan is reused only if it predicted the position this well
    violation_tol: float = 1e-3  # largest bound/constraint violation accepted from a solve
    guess_substeps: int = 4  # RK4 substeps when extending a guess


@dataclass
class Trajectory:
    states: FloatArray  # (N+1, 5), states[0] = now
    controls: FloatArray  # (N, 2)
    helpers: FloatArray  # (N, nz)


@dataclass
class StepStats:
    status: int
    cause: str | None
    solve_time_s: float  # wall time of the solves this tick (sum, incl. a braking solve)
    iterations: int
    cost_mode: str
    h_t: int
    h_e: int
    ellipsoids: tuple[int, int]  # (M_1, M_2) graph indices, -1 if none
    fallbacks_total: int
    fallbacks_by_cause: dict[str, int]


@dataclass
class ControlResult:
    accel: FloatArray  # [a, alpha] to apply for this tick
    predicted_states: FloatArray  # (N+1, 5) the plan the command comes from
    stats: StepStats


@dataclass
class _Setup:
    mode: str
    ellipsoids: tuple[int, int]
    waypoints: FloatArray  # (2, 2)
    targets: FloatArray  # (2, N, 2)
    etas: FloatArray  # (2, N, 2)
    eta_angles: FloatArray  # (N,) slot 1
    slot_waypoint: FloatArray  # (2,)
    slot_viewpoint: FloatArray  # (2,)
    brake: float
    aim: FloatArray  # where cost 1 pulls (waypoint 1 or the desired viewpoint): goal of a pursuit guess


class TrackerController:
    """Stateful per-tracker MPC; build once per map (the NLP is built in the constructor)."""

    def __init__(self, config: ControllerConfig, planner: Planner, nlp: MpcNlp | None = None) -> None:
        self.config = config
        self.planner = planner
        self.nlp = nlp if nlp is not None else MpcNlp(config.mpc)
        self.n = self.nlp.n
        self.dt = config.mpc.dt_s
        self.fallbacks_by_cause: dict[str, int] = {c: 0 for c in FALLBACK_CAUSES}
        self._plan: Trajectory | None = None
        self._fresh_steps = 0  # leading steps of _plan that come from a solve (not extrapolated)

    @property
    def fallbacks_total(self) -> int:
        return sum(self.fallbacks_by_cause.values())

    def reset(self) -> None:
        """Forget the previous plan (e.g. after the tracker was lost and rejoined)."""
        self._plan = None
        self._fresh_steps = 0

    # ------------------------------------------------------------------ the tick
    def step(self, state: ArrayLike, targets: Sequence[TargetObservation]) -> ControlResult:
        x = np.asarray(state, dtype=np.float64).reshape(STATE_DIM).copy()
        guess = self._aligned_guess(x)
        cause: str | None = None
        try:
            setup = self._setup(x, targets)
        except PlanningError as exc:
            log.warning("tracker cannot reach its target: %s", exc)
            setup, cause = self._hold_setup(x), "unreachable_target"
        if setup.mode != "hold" and (self._plan is None or is_stationary(guess.states)):
            guess = self._pursuit_guess(x, setup.aim)
        prm, h_t, h_e = self._parameters(x, setup, guess)
        solve_time, iterations = 0.0, 0
        sol = None
        if cause is None:
            sol, cause = self._solve(prm, guess)
            solve_time, iterations = sol.solve_time_s if sol else 0.0, sol.iterations if sol else 0
        if cause is None and sol is not None:
            return self._finish(x, Trajectory(sol.states, sol.controls, sol.helpers), self.n, STATUS_OK, None,
                                solve_time, iterations, setup, h_t, h_e)
        self.fallbacks_by_cause[cause] = self.fallbacks_by_cause.get(cause, 0) + 1
        if self._plan is not None and self._fresh_steps >= 1 and self._plan_matches(x):
            return self._finish(x, self._aligned(self._plan, x), self._fresh_steps, STATUS_SHIFTED, cause,
                                solve_time, iterations, setup, h_t, h_e)
        hold = self._hold_setup(x)
        hold_prm, _, hold_he = self._parameters(x, hold, guess)
        brake_sol, brake_cause = self._solve(hold_prm, guess)
        if brake_sol is not None:
            solve_time += brake_sol.solve_time_s
            iterations += brake_sol.iterations
        if brake_cause is None and brake_sol is not None:
            traj = Trajectory(brake_sol.states, brake_sol.controls, brake_sol.helpers)
            return self._finish(x, traj, self.n, STATUS_BRAKE, cause, solve_time, iterations, hold, self.n + 1, hold_he)
        traj = self._brake_rollout(x)
        return self._finish(x, traj, 0, STATUS_BRAKE, cause, solve_time, iterations, hold, self.n + 1, hold_he)

    # ------------------------------------------------------------------ pieces
    def _finish(self, x: FloatArray, traj: Trajectory, fresh: int, status: int, cause: str | None,
                solve_time: float, iterations: int, setup: _Setup, h_t: int, h_e: int) -> ControlResult:
        accel = np.clip(traj.controls[0], -self._u_max(), self._u_max())
        stats = StepStats(status, cause, solve_time, iterations, setup.mode, int(h_t), int(h_e), setup.ellipsoids,
                          self.fallbacks_total, dict(self.fallbacks_by_cause))
        predicted = traj.states.copy()
        self._plan = self._shift(traj)
        self._fresh_steps = max(fresh - 1, 0)
        return ControlResult(np.array(accel), predicted, stats)

    def _u_max(self) -> FloatArray:
        lim = self.config.mpc.limits
        return np.array([lim.a_max, lim.alpha_max])

    def _solve(self, prm: NlpParameters, guess: Trajectory) -> tuple[NlpSolution | None, str | None]:
        """(solution, None) if usable, else (solution or None, fallback cause)."""
        try:
            sol = self.nlp.solve(prm, self.nlp.flatten(guess.states, guess.controls, guess.helpers))
        except Exception as exc:  # noqa: BLE001 - any solver crash must fall back, never stop the tracker
            log.warning("MPC solver raised: %s", exc)
            return None, "solver_exception"
        cfg = self.config.mpc
        if cfg.max_solve_time_s > 0 and sol.solve_time_s > cfg.max_solve_time_s:
            return sol, "timeout"
        if not sol.success:
            if "WallTime" in sol.status:
                return sol, "timeout"
            return sol, "max_iter" if sol.iterations >= cfg.max_iter else "solver_failed"
        if not np.isfinite(sol.max_violation) or sol.max_violation > self.config.violation_tol:
            return sol, "constraint_violation"
        return sol, None

    def _setup(self, x: FloatArray, targets: Sequence[TargetObservation]) -> _Setup:
        if not targets:
            return self._hold_setup(x)
        tgt = targets[0]
        plan = self.planner.plan(x[:2], np.asarray(tgt.position, dtype=np.float64))
        seq, wps = plan.ellipsoids, plan.waypoints
        e1 = seq[0]
        e2 = seq[1] if len(seq) >= 2 else seq[0]
        wp1 = wps[0]
        wp2 = wps[1] if len(wps) >= 2 else wps[0]
        pos, etas, angles = predict_target(tgt.position, tgt.heading_rad, tgt.speed_mps, tgt.eta_rad, self.n, self.dt)
        targets_arr = np.stack([pos, pos])
        etas_arr = np.stack([etas, etas])
        aim = wp1
        if len(seq) == 1:
            mode, w_wp, w_vp = "viewpoint", [0.0, 0.0], [1.0, 1.0]
            aim = pos[0] + self.config.mpc.view_distance_m * etas[0]
        elif len(seq) == 2:
            mode, w_wp, w_vp = "adjacent", [1.0, 0.0], [0.0, 1.0]
        else:
            mode, w_wp, w_vp = "waypoint", [1.0, 1.0], [0.0, 0.0]
        return _Setup(mode, (e1, e2), np.stack([wp1, wp2]), targets_arr, etas_arr, angles,
                      np.array(w_wp), np.array(w_vp), 0.0, np.asarray(aim, dtype=np.float64))

    def _hold_setup(self, x: FloatArray) -> _Setup:
        e = self.planner.nearest_ellipsoid(x[:2])
        n = self.n
        here = np.tile(x[:2], (2, 1))
        return _Setup("hold", (e, e), here, np.tile(x[:2], (2, n, 1)), np.tile([1.0, 0.0], (2, n, 1)),
                      np.zeros(n), np.zeros(2), np.zeros(2), 1.0, x[:2].copy())

    def _parameters(self, x: FloatArray, setup: _Setup, guess: Trajectory) -> tuple[NlpParameters, int, int]:
        ells = self.planner.graph.ellipsoids
        m1, m2 = ells[setup.ellipsoids[0]], ells[setup.ellipsoids[1]]
        same = setup.ellipsoids[0] == setup.ellipsoids[1]
        knots = guess.states[1:, :2]
        lmax = self.config.mpc.level_max
        h_e = constraint_switch_index(knots, m1, m2, lmax, same)
        if setup.mode == "viewpoint":
            h_t = viewpoint_switch_index(knots, setup.targets[0], setup.eta_angles,
                                         self.config.visit_radius_m, self.config.visit_half_angle_rad)
        elif setup.mode == "hold":
            h_t = self.n + 1
        else:
            h_t = waypoint_switch_index(knots, setup.waypoints[0], self.config.waypoint_radius_m)
        knot_active, inner_active = ellipsoid_activity(h_e, self.n, same)
        start_levels = np.array([m1.level(x[:2])[0], m2.level(x[:2])[0]])
        # The funnel may only loosen ellipsoid 2 while the tracker is inside it (else it could admit points
        # outside both); ellipsoid 1 is the tracker's own (or nearest) one.
        if start_levels[1] > 1.0:
            start_levels[1] = lmax
        slot = np.where(cost_selector(h_t, self.n) > 0.5, 0, 1)  # cost l^1 before h_t, l^2 from it on
        knots_idx = np.arange(self.n)
        prm = NlpParameters(
            x_init=x,
            ellipsoid_centers=np.stack([m1.center, m2.center]),
            ellipsoid_shapes=np.stack([m1.shape, m2.shape]),
            knot_active=knot_active,
            inner_active=inner_active,
            knot_goals=setup.waypoints[slot],
            knot_waypoint_weight=setup.slot_waypoint[slot],
            knot_targets=setup.targets[slot, knots_idx],
            knot_etas=setup.etas[slot, knots_idx],
            knot_viewpoint_weight=setup.slot_viewpoint[slot],
            start_levels=start_levels,
            brake=setup.brake,
        )
        return prm, h_t, h_e

    # ------------------------------------------------------------------ guesses and plans
    def _aligned(self, traj: Trajectory, x: FloatArray) -> Trajectory:
        """``traj`` with theta unwrapped to the measured heading and its first state = the measurement."""
        offset = 2.0 * math.pi * round((traj.states[0, 2] - x[2]) / (2.0 * math.pi))
        states = traj.states.copy()
        states[:, 2] -= offset
        helpers = traj.helpers.copy()
        helpers[:, 2::STATE_DIM] -= offset
        states[0] = x
        return Trajectory(states, traj.controls.copy(), helpers)

    def _aligned_guess(self, x: FloatArray) -> Trajectory:
        if self._plan is None:
            return self._brake_rollout(x)
        return self._aligned(self._plan, x)

    def _plan_matches(self, x: FloatArray) -> bool:
        assert self._plan is not None
        return bool(np.linalg.norm(self._plan.states[0, :2] - x[:2]) <= self.config.plan_match_tol_m)

    def _shift(self, traj: Trajectory) -> Trajectory:
        """The plan one step later: drop stage 0, extend the tail with zero control (coasting)."""
        zero = np.zeros(2)
        last = integrate_unicycle(traj.states[-1], zero, self.dt, self.config.guess_substeps, self.config.mpc.limits)
        states = np.vstack([traj.states[1:], last])
        controls = np.vstack([traj.controls[1:], zero])
        tail = self.nlp.scheme.helper_guess(traj.states[-1], zero, self.config.guess_substeps)
        helpers = np.vstack([traj.helpers[1:], tail])
        return Trajectory(states, controls, helpers)

    def _pursuit_guess(self, x: FloatArray, aim: FloatArray) -> Trajectory:
        lim, sub = self.config.mpc.limits, self.config.guess_substeps
        states, controls = pursuit_rollout(x, aim, self.n, self.dt, lim, sub)
        helpers = np.stack([self.nlp.scheme.helper_guess(states[k], controls[k], sub) for k in range(self.n)])
        return Trajectory(states, controls, helpers.reshape(self.n, self.nlp.nz))

    def _brake_rollout(self, x: FloatArray) -> Trajectory:
        """Open-loop braking from x (the last-resort command and the cold-start guess)."""
        lim = self.config.mpc.limits
        states = np.empty((self.n + 1, STATE_DIM))
        controls = np.empty((self.n, 2))
        helpers = np.empty((self.n, self.nlp.nz))
        states[0] = x
        for k in range(self.n):
            u = braking_command(states[k], self.dt, lim)
            controls[k] = u
            helpers[k] = self.nlp.scheme.helper_guess(states[k], u, self.config.guess_substeps)
            states[k + 1] = integrate_unicycle(states[k], u, self.dt, self.config.guess_substeps, lim)
        return Trajectory(states, controls, helpers)
