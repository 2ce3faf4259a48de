"""One tracker's receding-horizon controller (paper Sec. IV and V-C): route, switch, solve, fall back.

`TrackerController.step` runs one tick: route to the first target, pick the two constraint
ellipsoids and the costs, warm-start and solve the NLP, and fall back (shifted previous plan, then
braking) when the solve fails. The steps and why: docs/tracker_mpc.md#per-tick-controller.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ellipsoid_map.errors import PlanningError
from ellipsoid_map.memo import Memo
from ellipsoid_map.planning import Planner
from ellipsoid_map.unicycle import STATE_DIM, braking_command, integrate_unicycle
from monitoring_common.ros_params import R_MAX_M, VIEW_HALF_ANGLE_DEG

from .initial_guess import is_stationary, pursuit_rollout
from .nlp import MpcConfig, MpcNlp, NlpParameters, NlpSolution
from .route import Route, choose_route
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
FALLBACK_CAUSES = (
    "solver_failed",  # the solver reported failure (infeasible, restoration failed, numerical trouble)
    "max_iter",  # iteration cap reached: the deterministic "slow solve"
    "timeout",  # wall-clock cap reached (only when max_solve_time_s > 0)
    "constraint_violation",  # reported success but the point violates the constraints
    "solver_exception",  # the solver raised
    "unreachable_target",  # the planner found no route to the target
)


def _close(a: FloatArray, b: FloatArray) -> bool:
    """np.allclose(a, b) for finite arrays, without its overhead (called every tick)."""
    return bool(np.all(np.abs(a - b) <= 1e-8 + 1e-5 * np.abs(b)))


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
    waypoint_radius_m: float = 0.5  # h_t: a predicted knot this close to waypoint 1 switches to cost 2
    waypoint_reached_m: float = 1.0  # the tracker this close to waypoint 1: cost 2 from the first knot
    viewpoint_range_m: float = 4.0  # the viewpoint cost is used only this close (route length) to the cone
    visit_radius_m: float = R_MAX_M.default  # viewing cone for h_t in viewpoint mode (the coordinator's test)
    visit_half_angle_rad: float = math.radians(VIEW_HALF_ANGLE_DEG.default)
    route_switch_margin_m: float = 1.0  # a fresh route replaces the current pair only if this much shorter
    plan_match_tol_m: float = 0.3  # a shifted plan is reused only if it predicted the position this well
    second_target: bool = True  # l^2 after h_t steers for the second target of the visit order (paper Sec. V-C)
    second_term_hold: bool = True  # l^2 stays off for an approach once it made a plan skip the visit (False: as before)
    second_term_goal_tol_m: float = 0.25  # the same approach: the first target's route goal moved at most this per tick
    violation_tol: float = 1e-3  # largest bound/constraint violation accepted from a solve
    guess_substeps: int = 1  # RK4 substeps when extending or rolling out a guess (a guess need not be exact)
    hard_start_max_iter: int = 30  # iteration cap of a solve that is most likely infeasible (_iteration_cap); 0 = off


@dataclass
class Trajectory:
    states: FloatArray  # (N+1, 5), states[0] = now
    controls: FloatArray  # (N, 2)
    helpers: FloatArray  # (N, nz)


@dataclass
class StepStats:
    status: int  # STATUS_OK / STATUS_SHIFTED / STATUS_BRAKE
    cause: str | None  # fallback cause of this tick (None when status is OK)
    solve_time_s: float  # wall time of this tick's solves (incl. a retry or a braking solve)
    cpu_time_s: float  # their CPU time (the same without other load on the machine)
    iterations: int  # solver iterations of this tick's solves
    cost_mode: str  # one of ellipsoid_map.mpc_levels.COST_MODES, of the plan the command comes from
    h_t: int
    h_e: int
    ellipsoids: tuple[int, int]  # (M_1, M_2) graph indices the applied plan keeps to
    fallbacks_total: int
    fallbacks_by_cause: dict[str, int]


@dataclass
class ControlResult:
    accel: FloatArray  # [a, alpha] to apply for this tick
    predicted_states: FloatArray  # (N+1, 5) the plan the command comes from
    stats: StepStats
    second_read: bool = True  # the step read the second target (False: any other second target, or none, gives this)


@dataclass
class _Setup:
    mode: str
    ellipsoids: tuple[int, int]
    waypoints: FloatArray  # (2, 2): goal of cost 1 and cost 2 in waypoint terms
    targets: FloatArray  # (2, N, 2) predicted target of cost 1 and cost 2
    etas: FloatArray  # (2, N, 2)
    eta_angles: FloatArray  # (N,) of cost 1
    slot_waypoint: FloatArray  # (2,) waypoint-term weight of cost 1, cost 2
    slot_viewpoint: FloatArray  # (2,) viewpoint-term weight
    brake: float
    aims: FloatArray  # (k, 2) where the costs pull, in order (waypoints / desired viewpoint): a pursuit guess's goals
    second_target: bool = False  # viewpoint mode with l^2 = the second target's term
    reads_second: bool = False  # made where a second target enters the setup (ControlResult.second_read)
    first_only: bool = False  # ... held off for this approach (h_t = N + 1): it made a plan skip the visit


@dataclass
class _Applied:
    """The plan being executed, with what it was solved for (reported again on a shifted fallback)."""

    traj: Trajectory
    fresh_steps: int  # leading steps that come from a solve (the rest is extrapolated)
    mode: str
    ellipsoids: tuple[int, int]
    h_t: int
    h_e: int
    waypoint: FloatArray  # waypoint 1 of the plan's cost
    solved: bool = False  # the plan is a solution of the NLP with these indices (so its knot h_e is in both)
    second_term: bool = False  # solved with the second target's l^2 weighing from h_t <= N
    first_only: bool = False  # solved with the second target's l^2 held off (_second_term_held_off)


@dataclass(frozen=True)
class ControllerCheckpoint:
    """What `TrackerController.step` changes, to undo a step whose command is not used."""

    applied: _Applied | None
    fallbacks_by_cause: dict[str, int]
    retries: int
    unreachable: bool


class TrackerController:
    """Stateful per-tracker MPC; build once per map (the NLP is built in the constructor)."""

    def __init__(self, config: ControllerConfig, planner: Planner, nlp: MpcNlp | None = None) -> None:
        self.config = config
        self.planner = planner
        self.nlp = nlp if nlp is not None else MpcNlp(config.mpc)
        self.n = self.nlp.n
        self.dt = config.mpc.dt_s
        self.fallbacks_by_cause: dict[str, int] = {c: 0 for c in FALLBACK_CAUSES}
        self.retries = 0  # extra solves that rescued a tick (free switch time or the alternative route)
        self._applied: _Applied | None = None
        self._unreachable = False  # the target was unreachable last tick (log once per episode)
        self._cone_polar = self._cone_candidates(config.mpc.view_distance_m, config.visit_radius_m,
                                                 config.visit_half_angle_rad)
        self._recent_cones: Memo[FloatArray] = Memo(8)  # _cone_offsets by viewing direction
        # h_e and h_t take at most N + 1 values each: these stay small
        self._recent_activity: Memo[tuple[NDArray[np.bool_], NDArray[np.bool_]]] = Memo()
        self._recent_slots: Memo[NDArray[np.intp]] = Memo()
        self._knots = np.arange(self.n)
        self._braking_path: tuple[bytes, FloatArray] | None = None  # (state, positions) for _iteration_cap
        self._component = np.empty(planner.graph.size, dtype=int)  # free-space component of each ellipsoid
        for c, members in enumerate(planner.graph.components()):
            self._component[members] = c

    @property
    def fallbacks_total(self) -> int:
        return sum(self.fallbacks_by_cause.values())

    def reset(self) -> None:
        """Forget the previous plan (e.g. after the tracker was lost and rejoined)."""
        self._applied = None

    def checkpoint(self) -> ControllerCheckpoint:
        """The controller's state before a step (plans are never changed in place, so no deep copy)."""
        return ControllerCheckpoint(self._applied, dict(self.fallbacks_by_cause), self.retries, self._unreachable)

    def restore(self, checkpoint: ControllerCheckpoint) -> None:
        """Undo the steps since ``checkpoint``.  The solver's internal memory (FATROP keeps some between
        solves) is not undone: a caller that must stay deterministic makes the undone solves depend only
        on its data, as the tracker node does (or starts afresh with MpcNlp.renew_solver)."""
        self._applied = checkpoint.applied
        self.fallbacks_by_cause = dict(checkpoint.fallbacks_by_cause)
        self.retries = checkpoint.retries
        self._unreachable = checkpoint.unreachable

    # ------------------------------------------------------------------ the tick
    def step(self, state: ArrayLike, targets: Sequence[TargetObservation]) -> ControlResult:
        x = np.asarray(state, dtype=np.float64).reshape(STATE_DIM).copy()
        guess = self._aligned_guess(x)
        solve_time, cpu_time, iterations = 0.0, 0.0, 0
        cause: str | None = None
        unreachable = False
        setups: list[_Setup] = []
        if targets:
            second = targets[1] if self.config.second_target and len(targets) > 1 else None
            try:
                setups = self._target_setups(x, targets[0], second)
            except PlanningError as exc:
                if not self._unreachable:
                    log.warning("tracker cannot reach its target, holding: %s", exc)
                setups, unreachable = [self._hold_setup(x)], True
        else:
            setups = [self._hold_setup(x)]
        self._unreachable = unreachable
        second_read = any(s.reads_second for s in setups)
        attempts = 0
        for setup in setups:
            if self._second_term_held_off(setup):
                setup = replace(setup, first_only=True)
            start = guess
            at_aim = np.linalg.norm(x[:2] - setup.aims[-1]) <= self.config.waypoint_radius_m
            if setup.mode != "hold" and (self._applied is None or (is_stationary(guess.states) and not at_aim)):
                start = self._pursuit_guess(x, setup.aims)
            prm, h_t, h_e, kept = self._parameters(x, setup, start, True)
            # Retries, built only when needed (most ticks solve at the first try).
            candidates: list[Callable[[], tuple[NlpParameters, int, int, bool]]] = [
                partial(tuple, (prm, h_t, h_e, kept))]  # type: ignore[list-item]
            if kept:  # if holding the switch time fails, try the switch knot recomputed from positions
                candidates.append(partial(self._parameters, x, setup, start, False))
            if setup.ellipsoids[0] != setup.ellipsoids[1] and h_e <= self.n:
                # Last, keep the whole horizon in M_1 (feasible from inside it): a guess that sweeps through a
                # small M_2 too fast to stop in it gives an h_e no plan can meet (knots h_e..N all in M_2).
                candidates.append(partial(self._parameters, x, setup, start, False, stay_in_first=True))
            for make in candidates:
                prm, h_t, h_e, _ = make()
                sol, why = self._solve(prm, start, self._iteration_cap(x, setup, prm, h_e, start))
                attempts += 1
                if sol is not None:
                    solve_time += sol.solve_time_s
                    cpu_time += sol.cpu_time_s
                    iterations += max(sol.iterations, 0)
                if why is None and sol is not None:
                    self.retries += attempts - 1
                    traj, skipped = self._skip_idle_start(Trajectory(sol.states, sol.controls, sol.helpers))
                    applied = _Applied(traj, self.n - skipped, setup.mode, setup.ellipsoids, max(h_t - skipped, 1),
                                       max(h_e - skipped, 1), setup.waypoints[0], solved=True,
                                       second_term=setup.second_target and not setup.first_only and h_t <= self.n,
                                       first_only=setup.first_only)
                    if unreachable:  # holding instead of pursuing: a braking fallback by design
                        self.fallbacks_by_cause["unreachable_target"] += 1
                        return self._finish(x, applied, STATUS_BRAKE, "unreachable_target", solve_time, cpu_time,
                                            iterations, second_read)
                    return self._finish(x, applied, STATUS_OK, None, solve_time, cpu_time, iterations, second_read)
                cause = cause or why
        if unreachable:
            cause = "unreachable_target"
        assert cause is not None
        self.fallbacks_by_cause[cause] += 1
        prev = self._applied
        if prev is not None and prev.fresh_steps >= 1 and self._plan_matches(prev.traj, x):
            shifted = replace(prev, traj=self._aligned(prev.traj, x))
            return self._finish(x, shifted, STATUS_SHIFTED, cause, solve_time, cpu_time, iterations, second_read)
        hold = self._hold_setup(x)
        prm, h_t, h_e, _ = self._parameters(x, hold, guess, False)
        sol, why = self._solve(prm, guess)
        if sol is not None:
            solve_time += sol.solve_time_s
            cpu_time += sol.cpu_time_s
            iterations += max(sol.iterations, 0)
        if why is None and sol is not None:
            traj = Trajectory(sol.states, sol.controls, sol.helpers)
        else:
            traj = self._brake_rollout(x)
        braking = _Applied(traj, self.n if why is None else 0, hold.mode, hold.ellipsoids, h_t, h_e,
                           hold.waypoints[0], solved=why is None)
        return self._finish(x, braking, STATUS_BRAKE, cause, solve_time, cpu_time, iterations, second_read)

    # ------------------------------------------------------------------ pieces
    def _finish(self, x: FloatArray, applied: _Applied, status: int, cause: str | None,
                solve_time: float, cpu_time: float, iterations: int, second_read: bool) -> ControlResult:
        lim = self.config.mpc.limits
        accel = lim.clip_control(applied.traj.controls[0])
        stats = StepStats(status, cause, solve_time, cpu_time, iterations, applied.mode, int(applied.h_t),
                          int(applied.h_e), applied.ellipsoids, self.fallbacks_total, dict(self.fallbacks_by_cause))
        predicted = applied.traj.states.copy()
        # Indices refer to the horizon, which moves one step on: a switch that was due keeps its time.
        h_t_next = applied.h_t - 1 if applied.h_t <= self.n else applied.h_t
        h_e_next = applied.h_e - 1 if applied.h_e <= self.n else applied.h_e
        self._applied = replace(applied, traj=self._shift(applied.traj), fresh_steps=max(applied.fresh_steps - 1, 0),
                                h_t=max(h_t_next, 1), h_e=max(h_e_next, 1))
        return ControlResult(accel, predicted, stats, second_read)

    def _skip_idle_start(self, traj: Trajectory) -> tuple[Trajectory, int]:
        """Drop leading steps that leave a resting tracker at rest (zero command), if the plan moves later.

        At rest with a zero first command the state after that step is the
        state before it, so the plan from its first active step is an equally
        feasible plan from now.  Without this a plan whose optimal start is a
        zero command (a smooth turn-in-place profile starts at alpha = 0) is an
        equilibrium of the closed loop: every tick re-solves the same problem
        and the tracker never leaves.
        """
        tol_state, tol_u = 1e-4, 1e-3
        x0 = traj.states[0]
        if abs(x0[3]) > tol_state or abs(x0[4]) > tol_state:
            return traj, 0
        active = np.flatnonzero(np.abs(traj.controls).max(axis=1) > tol_u)
        if active.size == 0 or active[0] == 0:
            return traj, 0
        skip = int(active[0])
        for _ in range(skip):
            traj = self._shift(traj)
        return traj, skip

    def _iteration_cap(self, x: FloatArray, setup: _Setup, prm: NlpParameters, h_e: int,
                       guess: Trajectory) -> int | None:
        """A lower iteration cap (`hard_start_max_iter`) for a solve that is most likely infeasible, else None.

        That is a solve that keeps the whole horizon in M_1 (h_e = N + 1, or one
        ellipsoid) from inside it, whose warm start leaves M_1 (the previous
        plan followed another pair: a route or ellipsoid change) and whose
        straight braking rollout leaves M_1 too (a fast tracker that cannot
        stop in it).  In the whole system such solves failed in 385 of 570 cases
        after a median of 48-68 iterations, and the ones that succeed did so in
        at most ~30 (p90 28); a failed one goes on to the next candidate or to
        the shifted plan, as before (docs/tracker_mpc.md, "Solve, then fall back").
        """
        cap = self.config.hard_start_max_iter
        if cap <= 0 or setup.mode == "hold" or h_e <= self.n or prm.start_levels[0] > self.config.mpc.level_max:
            return None
        m1 = self.planner.graph.ellipsoids[setup.ellipsoids[0]]
        if float(m1.level(guess.states[1:, :2]).max()) <= 1.0:
            return None
        key = x.tobytes()
        if self._braking_path is None or self._braking_path[0] != key:  # retries and re-solves ask again
            self._braking_path = (key, self._brake_rollout(x, helpers=False).states[1:, :2])
        if float(m1.level(self._braking_path[1]).max()) <= 1.0:
            return None
        return cap

    def _solve(self, prm: NlpParameters, guess: Trajectory,
               max_iter: int | None = None) -> tuple[NlpSolution | None, str | None]:
        """(solution, None) if usable, else (solution or None, fallback cause)."""
        try:
            flat = self.nlp.flatten(guess.states, guess.controls, guess.helpers)
            sol = self.nlp.solve(prm, flat, max_iter)
        except Exception as exc:  # noqa: BLE001 - any solver crash must fall back, never stop the tracker
            log.warning("MPC solver raised: %s", exc)
            return None, "solver_exception"
        cfg = self.config.mpc
        if cfg.max_solve_time_s > 0 and sol.solve_time_s > cfg.max_solve_time_s:
            return sol, "timeout"
        if not sol.success:
            if "WallTime" in sol.status:
                return sol, "timeout"
            return sol, "max_iter" if sol.iterations >= min(cfg.max_iter, max_iter or cfg.max_iter) else "solver_failed"
        if not np.isfinite(sol.max_violation) or sol.max_violation > self.config.violation_tol:
            return sol, "constraint_violation"
        return sol, None

    def _target_setups(self, x: FloatArray, target: TargetObservation,
                       second: TargetObservation | None = None) -> list[_Setup]:
        """The setup of the chosen route, then (if any) of the alternative route to retry with."""
        previous = self._applied.ellipsoids if self._applied is not None and self._applied.mode != "hold" else None
        goal = self._route_goal(x[:2], target)
        chosen, alternative = choose_route(self.planner, x[:2], goal, previous,
                                           self.config.mpc.level_max, self.config.route_switch_margin_m)
        routes = [chosen] + ([alternative] if alternative is not None else [])
        pos = np.asarray(target.position, dtype=np.float64)
        detour = not (_close(goal, pos + self._cone_offsets(target.eta_rad)[0]) or _close(goal, pos))
        return [self._route_setup(r, target, second, detour) for r in routes]

    def _route_goal(self, tracker_xy: FloatArray, target: TargetObservation) -> FloatArray:
        """Where the route leads: the point of the viewing cone nearest the desired viewpoint that lies in free
        space reachable from the tracker (inside an ellipsoid of its component); the target itself if none is.

        Routing to the target (the paper's choice) can end in an ellipsoid that
        holds the target but none of its viewing cone (a target near an
        obstacle or an ellipsoid's edge); the cone point's own ellipsoid does.
        """
        pos = np.asarray(target.position, dtype=np.float64)
        here = self._applied.ellipsoids[0] if self._applied is not None else self.planner.nearest_ellipsoid(tracker_xy)
        mine = self._component == self._component[here]
        lmax = self.config.mpc.level_max
        offsets = self._cone_offsets(target.eta_rad)
        desired = pos + offsets[0]
        if (self.planner.point_levels(desired)[mine] <= lmax).any():  # the usual case: one point to test
            return desired
        cands = pos + offsets[1:]
        levels = self.planner.levels(cands).T[mine]
        hits: NDArray[np.intp] | list[int] = np.flatnonzero(levels.min(axis=0) <= lmax) if levels.size else []
        return cands[hits[0]] if len(hits) else pos

    def _cone_offsets(self, eta_rad: float) -> FloatArray:
        """Candidate viewing positions relative to the target, the desired viewpoint (r, eta) first
        (read-only, remembered for the last few directions: a tick asks for each target's more than once)."""
        d, a = self._cone_polar[:, 0], self._cone_polar[:, 1]
        return self._recent_cones.get(
            eta_rad, lambda: np.stack([d * np.cos(eta_rad + a), d * np.sin(eta_rad + a)], axis=1))

    @staticmethod
    def _cone_candidates(r: float, r_max: float, half: float) -> FloatArray:
        """(distance, angle offset) pairs inside the viewing cone, ordered by closeness to (r, 0)."""
        radii = np.unique(np.concatenate([np.linspace(0.25 * r_max, 0.9 * r_max, 6), [r]]))
        angles = np.linspace(-0.8 * half, 0.8 * half, 5)
        pairs = sorted(((d, a) for d in radii for a in angles), key=lambda p: (abs(p[0] - r) + r * abs(p[1]), p))
        return np.asarray(pairs, dtype=np.float64)

    def _route_setup(self, route: Route, tgt: TargetObservation, second: TargetObservation | None = None,
                     cone_detour: bool = False) -> _Setup:
        """Costs and constraints for ``route``.  ``cone_detour``: the route ends at another point of the
        viewing cone because the desired viewpoint lies in no reachable ellipsoid (a target near a wall), so
        the plan drives to that point by the waypoint cost (the viewpoint cost would pull it out of the
        ellipsoids towards the unreachable viewpoint, against the constraint, and outside the cone)."""
        seq, wps = route.ellipsoids, route.waypoints
        e1 = seq[0]
        e2 = seq[1] if len(seq) >= 2 else seq[0]
        wp1 = wps[0]
        wp2 = wps[1] if len(wps) >= 2 else wps[0]
        pos, etas, angles = predict_target(tgt.position, tgt.heading_rad, tgt.speed_mps, tgt.eta_rad, self.n, self.dt)
        viewpoint = pos[0] + self.config.mpc.view_distance_m * etas[0]
        if route.length > self.config.viewpoint_range_m or cone_detour:
            # Far from the target even if an ellipsoid is shared (long corridors): the quartic viewpoint cost
            # would dominate by orders of magnitude and stall the solver, so drive there by waypoints first.
            return _Setup("waypoint", (e1, e2), np.stack([wp1, wp2]), np.stack([pos, pos]), np.stack([etas, etas]),
                          angles, np.array([1.0, 1.0]), np.zeros(2), 0.0, np.stack([wp1, wp2]))
        if len(seq) == 1:
            if second is not None:
                setup = self._second_target_setup(e1, wp1, pos, etas, angles, viewpoint, second)
                if setup is not None:
                    return setup
            mode, w_wp, w_vp = "viewpoint", [0.0, 0.0], [1.0, 1.0]
            aims = viewpoint[None]
        elif len(seq) == 2:
            mode, w_wp, w_vp = "adjacent", [1.0, 0.0], [0.0, 1.0]
            aims = np.stack([wp1, viewpoint])
        else:
            mode, w_wp, w_vp = "waypoint", [1.0, 1.0], [0.0, 0.0]
            aims = np.stack([wp1, wp2])
        return _Setup(mode, (e1, e2), np.stack([wp1, wp2]), np.stack([pos, pos]), np.stack([etas, etas]), angles,
                      np.array(w_wp), np.array(w_vp), 0.0, aims, reads_second=len(seq) == 1)

    def _second_target_setup(self, e1: int, goal1: FloatArray, pos: FloatArray, etas: FloatArray,
                             angles: FloatArray, viewpoint: FloatArray, second: TargetObservation) -> _Setup | None:
        """Viewpoint mode with l^2 = the second target (None: it is unreachable, keep l^2 = l^1).

        l^2 is the second target's viewpoint cost when its reachable cone point lies in the tracker's
        ellipsoid within `viewpoint_range_m` of the first goal (the quartic cost stalls the solver from
        further away), else the waypoint cost toward that cone point (same ellipsoid) or toward the
        first waypoint of the route there.  The constraint stays the tracker's ellipsoid.
        """
        pos2, etas2, _ = predict_target(second.position, second.heading_rad, second.speed_mps, second.eta_rad,
                                        self.n, self.dt)
        goal2 = self._route_goal(goal1, second)
        inside = self.planner.graph.ellipsoids[e1].level(goal2)[0] <= self.config.mpc.level_max
        try:
            near = inside and self.planner.distance(goal1, goal2) <= self.config.viewpoint_range_m
            aim2 = goal2 if inside else self.planner.plan(goal1, goal2).waypoints[0]
        except PlanningError:
            return None
        w_wp, w_vp = ([0.0, 0.0], [1.0, 1.0]) if near else ([0.0, 1.0], [1.0, 0.0])
        aim_view = pos2[0] + self.config.mpc.view_distance_m * etas2[0] if near else aim2
        return _Setup("viewpoint", (e1, e1), np.stack([goal1, aim2]), np.stack([pos, pos2]), np.stack([etas, etas2]),
                      angles, np.array(w_wp), np.array(w_vp), 0.0, np.stack([viewpoint, aim_view]), second_target=True,
                      reads_second=True)

    def _second_term_held_off(self, setup: _Setup) -> bool:
        """Whether the second target's l^2 stays off (h_t = N + 1) for this approach to the first target.

        l^2 is meant to weigh only after the predicted trajectory visits the
        first target (paper Sec. V-C).  When the previous plan was solved with
        l^2 from its h_t and does not enter the first target's cone, l^2 made
        the plan skip the visit: with h_t = N + 1 the next plan visits again,
        then l^2 weighs again and the plan skips again, and the tracker
        alternates between the two without moving (jagged, a second target
        behind the tracker: at rest 1.05 m from the first, 38 degrees off).
        So once that happens l^2 stays off while the approach lasts (the same
        ellipsoid and route goal within `second_term_goal_tol_m`).
        """
        prev = self._applied
        if not self.config.second_term_hold or not setup.second_target or prev is None or not prev.solved \
                or prev.mode != "viewpoint" \
                or prev.ellipsoids != setup.ellipsoids \
                or np.linalg.norm(prev.waypoint - setup.waypoints[0]) > self.config.second_term_goal_tol_m:
            return False
        if prev.first_only:
            return True
        return prev.second_term and viewpoint_switch_index(
            prev.traj.states[1:, :2], setup.targets[0], setup.eta_angles, self.config.visit_radius_m,
            self.config.visit_half_angle_rad) > self.n

    def _hold_setup(self, x: FloatArray) -> _Setup:
        """Brake to rest: M_1 = the ellipsoid around the tracker that best holds its straight stopping point,
        M_2 = the neighbour holding that point best if M_1 does not (a fast tracker needs the room)."""
        ells = self.planner.graph.ellipsoids
        lim = self.config.mpc.limits
        stop = x[:2] + x[3] ** 2 / (2.0 * lim.a_max) * np.array([math.cos(x[2]), math.sin(x[2])])
        around = self.planner.containing(x[:2])
        if around.size == 0:
            around = np.array([self.planner.nearest_ellipsoid(x[:2])])
        e1 = int(min(around, key=lambda e: ells[e].level(stop)[0]))
        e2 = e1
        if ells[e1].level(stop)[0] > self.config.mpc.level_max:
            options = [e1] + list(self.planner.graph.neighbors(e1))
            e2 = int(min(options, key=lambda e: ells[e].level(stop)[0]))
        n = self.n
        here = np.tile(x[:2], (2, 1))
        return _Setup("hold", (e1, e2), here, np.tile(x[:2], (2, n, 1)), np.tile([1.0, 0.0], (2, n, 1)),
                      np.zeros(n), np.zeros(2), np.zeros(2), 1.0, x[None, :2].copy())

    def _parameters(self, x: FloatArray, setup: _Setup, guess: Trajectory, keep_switch_time: bool,
                    stay_in_first: bool = False) -> tuple[NlpParameters, int, int, bool]:
        """NLP parameters for ``setup``, h_t and h_e computed on the guess (the shifted previous plan), and
        whether h_e was held to the previous solution's switch time.

        With ``keep_switch_time`` and the same ellipsoid pair as the previous
        solution, h_e is at most that solution's switch knot (one step
        earlier now, as the horizon moved on).  That solution put its knot h_e
        in both ellipsoids, so the switch time is feasible; recomputing it from
        positions alone lets a plan postpone reaching the lens forever (wait
        at the start, arrive exactly at h_e, repeat).  With ``stay_in_first``
        h_e = N + 1: the whole horizon keeps to ellipsoid 1.
        """
        ells = self.planner.graph.ellipsoids
        m1, m2 = ells[setup.ellipsoids[0]], ells[setup.ellipsoids[1]]
        same = setup.ellipsoids[0] == setup.ellipsoids[1]
        knots = guess.states[1:, :2]
        lmax = self.config.mpc.level_max
        h_e = self.n + 1 if stay_in_first else constraint_switch_index(knots, m1, m2, lmax, same)
        kept = False
        prev = self._applied
        if keep_switch_time and not same and prev is not None and prev.solved and prev.mode == setup.mode \
                and prev.ellipsoids == setup.ellipsoids and prev.h_e < h_e:
            h_e, kept = prev.h_e, True
        if setup.first_only:
            h_t = self.n + 1
        elif setup.mode == "viewpoint":
            h_t = viewpoint_switch_index(knots, setup.targets[0], setup.eta_angles,
                                         self.config.visit_radius_m, self.config.visit_half_angle_rad)
        elif setup.mode == "hold":
            h_t = self.n + 1
        elif np.linalg.norm(x[:2] - setup.waypoints[0]) <= self.config.waypoint_reached_m:
            # The tracker itself is at waypoint 1: cost 2 over the whole horizon.  Without this a plan whose
            # first knots hover just outside waypoint_radius_m (waypoint 1 behind the tracker, cost 2 ahead)
            # is a fixed point of the receding horizon and the tracker never leaves.
            h_t = 1
        else:
            h_t = waypoint_switch_index(knots, setup.waypoints[0], self.config.waypoint_radius_m)
        knot_active, inner_active = self._activity(h_e, same)
        start_levels = np.array([m1.level(x[:2])[0], m2.level(x[:2])[0]])
        # The recovery funnel may loosen ellipsoid 2 only while the tracker is inside it (else it could admit
        # points outside both); ellipsoid 1 is the tracker's own (or, outside all, the nearest) one.
        if start_levels[1] > 1.0:
            start_levels[1] = lmax
        slot = self._slots(h_t)
        knot = self._knots
        prm = NlpParameters(
            x_init=x,
            ellipsoid_centers=np.stack([m1.center, m2.center]),
            ellipsoid_shapes=np.stack([m1.shape, m2.shape]),
            knot_active=knot_active,
            inner_active=inner_active,
            knot_goals=setup.waypoints[slot],
            knot_waypoint_weight=setup.slot_waypoint[slot],
            knot_targets=setup.targets[slot, knot],
            knot_etas=setup.etas[slot, knot],
            knot_viewpoint_weight=setup.slot_viewpoint[slot],
            start_levels=start_levels,
            brake=setup.brake,
        )
        return prm, h_t, h_e, kept

    def _activity(self, h_e: int, same: bool) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """switching.ellipsoid_activity(h_e, N, same), remembered (read-only: NlpParameters only read it)."""
        return self._recent_activity.get((h_e, same), lambda: ellipsoid_activity(h_e, self.n, same))

    def _slots(self, h_t: int) -> NDArray[np.intp]:
        """The cost slot of each knot (0 = l^1 before h_t, 1 = l^2 from it on), remembered (read-only)."""
        return self._recent_slots.get(h_t, lambda: np.where(cost_selector(h_t, self.n) > 0.5, 0, 1))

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
        if self._applied is None:
            return self._brake_rollout(x)
        return self._aligned(self._applied.traj, x)

    def _plan_matches(self, traj: Trajectory, x: FloatArray) -> bool:
        return bool(np.linalg.norm(traj.states[0, :2] - x[:2]) <= self.config.plan_match_tol_m)

    def _shift(self, traj: Trajectory) -> Trajectory:
        """The plan one step later: drop stage 0, extend the tail with zero control (coasting)."""
        zero = np.zeros(2)
        sub, lim = self.config.guess_substeps, self.config.mpc.limits
        last = integrate_unicycle(traj.states[-1], zero, self.dt, sub, lim)
        states = np.vstack([traj.states[1:], last])
        controls = np.vstack([traj.controls[1:], zero])
        tail = self.nlp.scheme.helper_guess(traj.states[-1], zero, sub).reshape(1, self.nlp.nz)
        helpers = np.vstack([traj.helpers[1:], tail])
        return Trajectory(states, controls, helpers)

    def _pursuit_guess(self, x: FloatArray, aims: FloatArray) -> Trajectory:
        lim, sub = self.config.mpc.limits, self.config.guess_substeps
        states, controls = pursuit_rollout(x, aims, self.n, self.dt, lim, self.config.waypoint_radius_m, sub)
        return Trajectory(states, controls, self._helpers_along(states, controls))

    def _brake_rollout(self, x: FloatArray, helpers: bool = True) -> Trajectory:
        """Open-loop braking from x (the last-resort command and the cold-start guess; ``helpers`` False: the
        collocation helpers are left empty, for a test of where braking leads)."""
        lim, sub = self.config.mpc.limits, self.config.guess_substeps
        states = np.empty((self.n + 1, STATE_DIM))
        controls = np.empty((self.n, 2))
        states[0] = x
        for k in range(self.n):
            controls[k] = braking_command(states[k], self.dt, lim)
            states[k + 1] = integrate_unicycle(states[k], controls[k], self.dt, sub, lim)
        return Trajectory(states, controls, self._helpers_along(states, controls) if helpers else np.empty((0,)))

    def _helpers_along(self, states: FloatArray, controls: FloatArray) -> FloatArray:
        sub = self.config.guess_substeps
        rows = [self.nlp.scheme.helper_guess(states[k], controls[k], sub) for k in range(self.n)]
        return np.asarray(rows, dtype=np.float64).reshape(self.n, self.nlp.nz)
