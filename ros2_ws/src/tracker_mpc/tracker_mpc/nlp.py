"""The paper's MPC (eq. (2)) as one parametric NLP, built once and solved every tick.

Variables are ordered stage by stage ([x_0, u_0, z_0, x_1, ...], the structure FATROP needs); the
h_e switch is passed per solve as the ellipsoid rows' upper bounds and the h_t switch as per-knot
cost parameters, so nothing is rebuilt. Formulation, cost and solvers:
docs/tracker_mpc.md#formulation-paper-eq-2 and docs/tracker_mpc.md#solvers.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any, cast

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ellipsoid_map.mpc_levels import KNOT_LEVEL_OFFSET, MPC_LEVEL_MAX
from ellipsoid_map.unicycle import CONTROL_DIM, STATE_DIM, UnicycleLimits
from monitoring_common.ros_params import VIEW_DISTANCE_M

from . import blasfeo
from .codegen import compiled_fatrop_solver, compiled_library
from .collocation import CollocationScheme
from .fatrop_c import CompiledFatrop

FloatArray = NDArray[np.float64]
log = logging.getLogger(__name__)

SOLVERS = ("fatrop", "ipopt")
INF = float("inf")
FUNNEL_ALLOWANCE = 0.01  # the recovery funnel starts this far above the tracker's level
RENEW_AFTER_ITERATIONS = 30  # a FATROP solve this long (or failed) gets a fresh solver instance (MpcNlp.renew_solver)


@dataclass(frozen=True)
class CostWeights:
    control_a: float = 0.1  # q(u) = w_a a^2 + w_alpha alpha^2
    control_alpha: float = 0.1
    waypoint: float = 1.0
    view_direction: float = 1.0  # the paper's eq. (3) has both terms with weight 1
    view_distance: float = 1.0
    brake: float = 10.0
    omega: float = 0.05
    distance_smoothing_m: float = 0.1  # eps in the smoothed norms (the cost stays twice differentiable at 0)


@dataclass(frozen=True)
class MpcConfig:
    """Everything the NLP and its solver are built from (fixed for the life of a solver)."""

    horizon_steps: int = 40
    dt_s: float = 0.125
    limits: UnicycleLimits = field(default_factory=UnicycleLimits)
    weights: CostWeights = field(default_factory=CostWeights)
    collocation: str = "hermite_simpson_explicit"
    level_max: float = MPC_LEVEL_MAX  # ellipsoid rows: level <= level_max (< 1 leaves room for the plant between points)
    recovery_knots: int = 16  # funnel length when the tracker starts above level_max (see MpcNlp.ubg)
    view_distance_m: float = VIEW_DISTANCE_M.default  # r of the viewpoint cost
    solver: str = "fatrop"
    tol: float = 3e-4  # FATROP's tolerance (IPOPT keeps its defaults unless ipopt_paper_defaults is False)
    max_iter: int = 100
    mu_init: float = 1e-1  # FATROP's initial barrier parameter
    max_solve_time_s: float = 0.0  # wall-clock cap (0 = off: lockstep runs stay deterministic)
    ipopt_paper_defaults: bool = True
    codegen: bool = True  # compile the NLP functions to C (cached on disk, see `codegen`)
    compiled_solver: bool = True  # with FATROP and codegen: the whole solver in C via ctypes (False: casadi's nlpsol)
    # FATROP: three ellipsoid rows per interval always (midpoint, knot, knot's second ellipsoid), each ellipsoid
    # picked per solve by 0/1 factors (a zero row when off), so the rows per stage never change and FATROP's
    # solver is not re-created (False: one row per point and ellipsoid, dropped by an infinite bound when off).
    fixed_rows: bool = True
    iterative_refinement: bool = False  # FATROP refines each linear solve (its default; same iterations, ~6 % slower)

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(f"unknown solver '{self.solver}' (choose from {', '.join(SOLVERS)})")
        if self.horizon_steps < 2:
            raise ValueError(f"horizon_steps must be >= 2, got {self.horizon_steps}")
        if not 0.0 < self.level_max <= 1.0:
            raise ValueError(f"level_max must be in (0, 1], got {self.level_max}")
        if self.dt_s <= 0:
            raise ValueError(f"dt_s must be > 0, got {self.dt_s}")


@dataclass
class NlpParameters:
    """Per-solve values.  Arrays over the knots k = 1..N are indexed 0..N-1."""

    x_init: FloatArray  # (5,)
    ellipsoid_centers: FloatArray  # (2, 2): row i = centre of M_i
    ellipsoid_shapes: FloatArray  # (2, 2, 2)
    knot_active: NDArray[np.bool_]  # (2, N): knot k+1 bound by ellipsoid i
    inner_active: NDArray[np.bool_]  # (2, N): inside of interval k bound by ellipsoid i
    knot_goals: FloatArray  # (N, 2) waypoint of the cost at each knot
    knot_waypoint_weight: FloatArray  # (N,)
    knot_targets: FloatArray  # (N, 2) predicted target position
    knot_etas: FloatArray  # (N, 2) unit viewing direction
    knot_viewpoint_weight: FloatArray  # (N,)
    start_levels: FloatArray = field(default_factory=lambda: np.zeros(2))  # level of x_init in each ellipsoid
    brake: float = 0.0  # 1 = add the braking cost (hold / brake fallback), 0 = off


@dataclass
class NlpSolution:
    success: bool
    status: str
    iterations: int
    solve_time_s: float  # wall time
    cpu_time_s: float  # CPU time of this thread (insensitive to other load on the machine)
    states: FloatArray  # (N+1, 5)
    controls: FloatArray  # (N, 2)
    helpers: FloatArray  # (N, nz)
    objective: float
    max_violation: float  # of the g bounds and variable bounds, at the returned point


class MpcNlp:
    """Builds the NLP and its solver once; `solve` maps parameters + initial guess to a solution."""

    def __init__(self, config: MpcConfig) -> None:
        self.config = config
        self.n = config.horizon_steps
        self.scheme = CollocationScheme(config.collocation, config.dt_s)
        self.nz = self.scheme.helper_dim
        self.n_inner = len(self.scheme.inner_times)
        self.stage_width = STATE_DIM + CONTROL_DIM + self.nz
        self.n_var = self.n * self.stage_width + STATE_DIM
        self.compiled = False
        self.fixed_rows = config.fixed_rows and config.solver == "fatrop"  # see MpcConfig.fixed_rows
        self._spare: ca.Function | None = None
        self._direct: CompiledFatrop | None = None  # the whole FATROP solver in C, called through ctypes
        self._build()
        self.replenish()

    # ------------------------------------------------------------------ building
    def _param_layout(self) -> dict[str, tuple[int, int]]:
        n = self.n
        sizes = [
            ("x_init", STATE_DIM),
            ("centers", 4),
            ("shapes", 6),  # per ellipsoid m11, m12, m22
            ("w_brake", 1),
            ("goals", 2 * n),
            ("w_wp", n),
            ("targets", 2 * n),
            ("etas", 2 * n),
            ("w_vp", n),
        ]
        if self.fixed_rows:
            sizes.append(("row_factors", 2 * n * (self.n_inner + 2)))  # per row: factor of M_1's and M_2's level
        out, off = {}, 0
        for name, size in sizes:
            out[name] = (off, size)
            off += size
        self.n_param = off
        return out

    def _build(self) -> None:
        cfg, n, w = self.config, self.n, self.config.weights
        self._layout = self._param_layout()
        p = ca.SX.sym("p", self.n_param)

        def par(name: str) -> ca.SX:
            off, size = self._layout[name]
            return p[off : off + size]

        x_init, centers, sh = par("x_init"), par("centers"), par("shapes")
        shapes = [ca.vertcat(ca.horzcat(sh[3 * i], sh[3 * i + 1]), ca.horzcat(sh[3 * i + 1], sh[3 * i + 2])) for i in range(2)]
        goals, w_wp, targets, etas, w_vp = par("goals"), par("w_wp"), par("targets"), par("etas"), par("w_vp")
        w_brake = par("w_brake")
        factors = par("row_factors") if self.fixed_rows else None
        eps2, r2 = w.distance_smoothing_m**2, cfg.view_distance_m**2

        def level(pt: ca.SX, i: int) -> ca.SX:
            d = pt - centers[2 * i : 2 * i + 2]
            return ca.dot(d, ca.mtimes(shapes[i], d))

        def knot_cost(pos: ca.SX, k: int) -> ca.SX:
            to_goal = ca.sqrt(ca.sumsqr(pos - goals[2 * k : 2 * k + 2]) + eps2)
            rel = pos - targets[2 * k : 2 * k + 2]
            dist2 = ca.sumsqr(rel)
            view = -w.view_direction * ca.dot(rel, etas[2 * k : 2 * k + 2]) / ca.sqrt(dist2 + eps2)
            view += w.view_distance * (dist2 - r2) ** 2
            return w.waypoint * w_wp[k] * to_goal + w_vp[k] * view

        xs = [ca.SX.sym(f"x{k}", STATE_DIM) for k in range(n + 1)]
        us = [ca.SX.sym(f"u{k}", CONTROL_DIM) for k in range(n)]
        zs = [ca.SX.sym(f"z{k}", self.nz) for k in range(n)]
        g: list[ca.SX] = []
        # (row, ellipsoid or -1 = picked per solve, interval, is_end, time in intervals)
        ell_rows: list[tuple[int, int, int, bool, float]] = []
        n_rows = 0
        cost: Any = 0  # becomes a casadi expression
        variables = []
        for k in range(n):
            variables += [xs[k], us[k], zs[k]]
            iv = self.scheme.interval(xs[k], us[k], zs[k])
            g.append(xs[k + 1] - iv.end_state)
            n_rows += STATE_DIM
            if k == 0:
                g.append(xs[0] - x_init)
                n_rows += STATE_DIM
            g.append(iv.defects)
            n_rows += self.nz
            points = [(pt, tau, False) for pt, tau in zip(iv.inner_points, self.scheme.inner_times)]
            end = iv.end_state[0:2]
            slots: list[tuple[Any, Any, bool, int, tuple[int, ...]]]  # (point, tau, is_end, ellipsoid, factors)
            if factors is None:
                slots = [(pt, tau, is_end, i, (i,)) for pt, tau, is_end in points + [(end, 1.0, True)] for i in range(2)]
            else:  # midpoints and the knot in M_1 or M_2, then the knot in M_2 as well (knot h_e)
                slots = [(pt, tau, False, -1, (0, 1)) for pt, tau, _ in points]
                slots += [(end, 1.0, True, -1, (0, 1)), (end, 1.0, True, -1, (1,))]
            for pt, tau, is_end, i, uses in slots:
                if factors is None:
                    g.append(level(pt, i))
                else:
                    g.append(cast(ca.SX, sum(factors[2 * len(ell_rows) + j] * level(pt, j) for j in uses)))
                ell_rows.append((n_rows, i, k, is_end, k + float(tau)))
                n_rows += 1
            cost += w.control_a * us[k][0] ** 2 + w.control_alpha * us[k][1] ** 2
            nxt = xs[k + 1]
            cost += knot_cost(nxt[0:2], k)
            cost += w.brake * w_brake * (nxt[3] ** 2 + nxt[4] ** 2) + w.omega * nxt[4] ** 2
        variables.append(xs[n])
        self._nlp = {"x": ca.vertcat(*variables), "p": p, "f": cost, "g": ca.vertcat(*g)}
        self.n_g = n_rows
        rows = np.array(ell_rows, dtype=np.float64)
        self._ell_rows = rows[:, 0].astype(int)
        self._ell_index = rows[:, 1:3].astype(int)
        self._ell_is_end = rows[:, 3].astype(bool)
        self._ell_time = rows[:, 4]
        # Knots get a slightly tighter bound than the inner points: a tracker at rest on the boundary would
        # otherwise have two identical active rows per interval (degenerate, slow interior-point solves).
        self._ell_lmax = np.where(self._ell_is_end, cfg.level_max - KNOT_LEVEL_OFFSET, cfg.level_max)
        u = np.clip(self._ell_time / max(cfg.recovery_knots, 1), 0.0, 1.0)
        self._ell_smooth = u * u * (3.0 - 2.0 * u)  # flat start: a resting tracker leaves the edge quadratically

        lim = cfg.limits
        lbx, ubx = np.full(self.n_var, -INF), np.full(self.n_var, INF)
        for k in range(n + 1):
            off = k * self.stage_width
            if k >= 1:  # x_0 is pinned by its equality row (a measured state may sit a hair outside the box)
                lbx[off + 3], ubx[off + 3] = lim.v_min, lim.v_max
                lbx[off + 4], ubx[off + 4] = -lim.omega_max, lim.omega_max
            if k < n:
                lbx[off + 5], ubx[off + 5] = -lim.a_max, lim.a_max
                lbx[off + 6], ubx[off + 6] = -lim.alpha_max, lim.alpha_max
        self._lbx, self._ubx = lbx, ubx
        self._lbg = np.zeros(self.n_g)
        self._lbg[self._ell_rows] = -INF
        self._solver = self._make_solver()

    def stage_structure(self) -> dict:
        """FATROP's manual OCP structure: N stages, state/control/path-constraint counts per stage."""
        n = self.n
        ng_stage = self.nz + (self.n_inner + 2 if self.fixed_rows else 2 * (self.n_inner + 1))
        return {
            "N": n,
            "nx": [STATE_DIM] * (n + 1),
            "nu": [CONTROL_DIM + self.nz] * n + [0],
            "ng": [STATE_DIM + ng_stage] + [ng_stage] * (n - 1) + [0],
        }

    def _solver_options(self, direct: bool = False) -> tuple[str, dict]:
        cfg = self.config
        common: dict = {"print_time": False, "expand": True, "oracle_options": {"cse": True}}
        if cfg.solver == "ipopt":
            ipopt: dict = {"print_level": 0, "sb": "yes", "max_iter": int(cfg.max_iter)}
            if not cfg.ipopt_paper_defaults:
                ipopt.update({"tol": cfg.tol, "acceptable_tol": 10 * cfg.tol})
            if cfg.max_solve_time_s > 0:
                ipopt["max_wall_time"] = float(cfg.max_solve_time_s)
            return "ipopt", {**common, "ipopt": ipopt}
        fatrop = {"print_level": 0, "tol": float(cfg.tol), "max_iter": int(cfg.max_iter), "mu_init": float(cfg.mu_init)}
        if not cfg.iterative_refinement and not direct:  # the compiled solver gets it per slot (CompiledFatrop)
            fatrop["linsol_it_ref"] = False
        return "fatrop", {**common, "structure_detection": "manual", **self.stage_structure(), "fatrop": fatrop}

    def _make_solver(self) -> ca.Function:
        plugin, opts = self._solver_options()
        if plugin == "fatrop":
            blasfeo.preload()  # before casadi loads libfatrop, which then takes this BLASFEO
        if self.config.codegen and self.config.compiled_solver and plugin == "fatrop" and self._direct is None:
            plugin, opts = self._solver_options(direct=True)
            name = f"mpc_fatrop_{self.config.collocation}_solver"  # also the C prefix of the compiled solver
            solver = ca.nlpsol(name, plugin, self._nlp, {**opts, "calc_lam_p": False})
            self._direct = self._compiled_fatrop(solver)
            if self._direct is not None:
                self.compiled = True
                return solver  # kept for its metadata only: solve() goes through self._direct
        else:
            solver = ca.nlpsol(f"mpc_{plugin}", plugin, self._nlp, opts)
        self._library = None
        if self.config.codegen:
            self._library = compiled_library(solver, f"mpc_{plugin}_{self.config.collocation}")
        self.compiled = self._library is not None
        return self._load_compiled() if self.compiled else solver

    def _compiled_fatrop(self, solver: ca.Function) -> CompiledFatrop | None:
        """The whole FATROP ``solver`` compiled to C (None: not available, casadi's nlpsol is used)."""
        library = compiled_fatrop_solver(solver, solver.name())
        if library is None:
            return None
        cfg = self.config
        try:
            direct = CompiledFatrop(library, solver.name(), self.n_var, self.n_param, self.n_g, cfg.tol,
                                    cfg.mu_init, cfg.max_iter, it_ref=-1 if cfg.iterative_refinement else 0)
        except (OSError, AttributeError, RuntimeError) as exc:
            log.warning("cannot load the compiled FATROP solver %s (%s); using casadi's", library, exc)
            return None
        direct.lbx[:], direct.ubx[:], direct.lbg[:] = self._lbx, self._ubx, self._lbg
        return direct

    def _load_compiled(self) -> ca.Function:
        plugin, opts = self._solver_options()
        loaded = {k: v for k, v in opts.items() if k not in ("expand", "oracle_options")}
        return ca.nlpsol(f"mpc_{plugin}_compiled", plugin, str(self._library), {**loaded, "calc_lam_p": False})

    def _new_instance(self) -> ca.Function:
        return self._load_compiled() if self.compiled else self._make_solver()

    def renew_solver(self) -> None:
        """Switch to a solver with fresh memory.  FATROP keeps state between solves (its inertia-correction
        regularisation among it): after a hard solve the next ones start badly regularised and can take
        hundreds of iterations; a new instance starts clean.  The spare instance made by `replenish` makes
        the switch free; without one a new instance is built now (a few ms compiled, ~0.3 s uncompiled).
        The ctypes solver drops its FATROP solver instead (a fresh one costs ~0.5 ms in the next solve)."""
        if self._direct is not None:
            self._direct.reset()
            return
        self._solver = self._spare if self._spare is not None else self._new_instance()
        self._spare = None

    def replenish(self) -> None:
        """Build the spare FATROP instance if it was used up; call it off the critical path (after a command
        went out).  A no-op for IPOPT and when the spare is still there."""
        if self.config.solver == "fatrop" and self._spare is None and self._direct is None:
            self._spare = self._new_instance()

    # ------------------------------------------------------------------ per solve
    def pack(self, prm: NlpParameters, rows: NDArray[np.intp] | None = None) -> FloatArray:
        """The parameter vector p of one solve (``rows``: row_ellipsoids(prm) if the caller has it)."""
        p = np.zeros(self.n_param)

        def put(name: str, values: object) -> None:
            off, size = self._layout[name]
            p[off : off + size] = np.asarray(values, dtype=np.float64).reshape(size)

        s = np.asarray(prm.ellipsoid_shapes, dtype=np.float64)
        put("x_init", prm.x_init)
        put("centers", prm.ellipsoid_centers)
        put("shapes", [s[0, 0, 0], s[0, 0, 1], s[0, 1, 1], s[1, 0, 0], s[1, 0, 1], s[1, 1, 1]])
        put("w_brake", [prm.brake])
        put("goals", prm.knot_goals)
        put("w_wp", prm.knot_waypoint_weight)
        put("targets", prm.knot_targets)
        put("etas", prm.knot_etas)
        put("w_vp", prm.knot_viewpoint_weight)
        if self.fixed_rows:
            ell = self.row_ellipsoids(prm) if rows is None else rows
            put("row_factors", np.stack([ell == 0, ell == 1], axis=1))
        return p

    def ubg(self, prm: NlpParameters, rows: NDArray[np.intp] | None = None) -> FloatArray:
        """Upper bounds: equality rows 0; ellipsoid rows the paper's d_k^i (a level bound where active, +inf off).

        The level bound is ``level_max``, except that an ellipsoid whose
        ``start_levels`` value exceeds it (the tracker starts near or outside its
        boundary) gets a funnel that tightens smoothly (flat start, smoothstep)
        from just above that level to ``level_max`` over ``recovery_knots``
        knots, so the problem stays feasible.
        """
        ub = np.zeros(self.n_g)
        i = self.row_ellipsoids(prm) if rows is None else rows
        on = i >= 0
        lmax, smooth = self._ell_lmax, self._ell_smooth
        level0 = np.asarray(prm.start_levels, dtype=np.float64)[np.maximum(i, 0)]
        start = np.where(level0 > lmax, level0 + FUNNEL_ALLOWANCE, lmax)
        # A row switched off: no bound (casadi drops it), or with fixed_rows a zero row 0 <= 1 (always inactive).
        ub[self._ell_rows] = np.where(on, start - (start - lmax) * smooth, 1.0 if self.fixed_rows else INF)
        return ub

    def row_ellipsoids(self, prm: NlpParameters) -> NDArray[np.intp]:
        """The ellipsoid (0 = M_1, 1 = M_2) each ellipsoid row bounds in this solve, -1 = off (knot rows from
        knot_active, midpoint rows from inner_active)."""
        knot = np.asarray(prm.knot_active, dtype=bool)
        inner = np.asarray(prm.inner_active, dtype=bool)
        if not self.fixed_rows:
            i, k = self._ell_index[:, 0], self._ell_index[:, 1]
            return np.where(np.where(self._ell_is_end, knot[i, k], inner[i, k]), i, -1)
        if np.any(inner[0] & inner[1]):
            bad = int(np.flatnonzero(inner[0] & inner[1])[0])
            raise ValueError(f"inner_active: interval {bad} is in both ellipsoids, which fixed_rows cannot express "
                             "(an interval lies in one convex set: switching.ellipsoid_activity)")
        mid = np.where(inner[0], 0, np.where(inner[1], 1, -1))
        first = np.where(knot[0], 0, np.where(knot[1], 1, -1))
        second = np.where(knot[0] & knot[1], 1, -1)
        return np.column_stack([mid] * self.n_inner + [first, second]).reshape(-1)

    def flatten(self, states: FloatArray, controls: FloatArray, helpers: FloatArray) -> FloatArray:
        n = self.n
        stages = np.hstack([states[:n], controls, np.asarray(helpers).reshape(n, self.nz)])
        return np.concatenate([stages.reshape(-1), states[n]])

    def unflatten(self, w: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        sw, n = self.stage_width, self.n
        stages = w[: n * sw].reshape(n, sw)
        states = np.vstack([stages[:, :STATE_DIM], w[n * sw :].reshape(1, STATE_DIM)])
        return states, stages[:, STATE_DIM : STATE_DIM + CONTROL_DIM].copy(), stages[:, STATE_DIM + CONTROL_DIM :].copy()

    def solve(self, prm: NlpParameters, guess: FloatArray, max_iter: int | None = None) -> NlpSolution:
        """One solve from the primal ``guess`` (flattened, see `flatten`).  ``max_iter``: a lower iteration cap
        for this solve than the configured one (the compiled solver only; casadi's nlpsol keeps its options)."""
        rows = self.row_ellipsoids(prm)
        p = self.pack(prm, rows)
        ubg = self.ubg(prm, rows)
        if self._direct is not None:
            self._direct.set_max_iter(self.config.max_iter if max_iter is None else min(max_iter, self.config.max_iter))
            return self._solve_direct(p, ubg, guess)
        t0, c0 = time.perf_counter(), time.thread_time()
        res = self._solver(x0=guess, p=p, lbx=self._lbx, ubx=self._ubx, lbg=self._lbg, ubg=ubg)
        elapsed, cpu = time.perf_counter() - t0, time.thread_time() - c0
        stats = self._solver.stats()
        w = np.asarray(res["x"]).reshape(-1)
        gval = np.asarray(res["g"]).reshape(-1)
        viol = max(
            float(np.max(np.maximum(self._lbg - gval, gval - ubg), initial=0.0)),
            float(np.max(np.maximum(self._lbx - w, w - self._ubx), initial=0.0)),
        )
        states, controls, helpers = self.unflatten(w)
        success = bool(stats.get("success", False)) and bool(np.all(np.isfinite(w)))
        iterations = int(stats.get("iter_count", -1))
        if self.config.solver == "fatrop" and (not success or iterations > RENEW_AFTER_ITERATIONS):
            self.renew_solver()
            elapsed, cpu = time.perf_counter() - t0, time.thread_time() - c0  # the renewal is part of the cost
        return NlpSolution(
            success=success,
            status=str(stats.get("return_status", "unknown")),
            iterations=iterations,
            solve_time_s=elapsed,
            cpu_time_s=cpu,
            states=states,
            controls=controls,
            helpers=helpers,
            objective=float(res["f"]),
            max_violation=viol if np.isfinite(viol) else INF,
        )

    def _solve_direct(self, p: FloatArray, ubg: FloatArray, guess: FloatArray) -> NlpSolution:
        """`solve` through the ctypes solver (same result fields)."""
        d = self._direct
        assert d is not None
        d.x0[:], d.p[:], d.ubg[:] = guess, p, ubg
        t0, c0 = time.perf_counter(), time.thread_time()
        r = d.solve()
        elapsed, cpu = time.perf_counter() - t0, time.thread_time() - c0
        w, gval = r.x.copy(), r.g
        viol = max(
            float(np.max(np.maximum(self._lbg - gval, gval - ubg), initial=0.0)),
            float(np.max(np.maximum(self._lbx - w, w - self._ubx), initial=0.0)),
        )
        states, controls, helpers = self.unflatten(w)
        success = r.success and bool(np.all(np.isfinite(w)))
        # With fixed rows the solver object is never re-created for a new row count; a solve does not depend on
        # the solves before it (tests/test_mpc_nlp.py), so only a failed one drops it (the old rule: also long ones).
        if not success or (r.iterations > RENEW_AFTER_ITERATIONS and not self.fixed_rows):
            d.reset()
        return NlpSolution(success=success, status=str(r.return_status), iterations=r.iterations,
                           solve_time_s=elapsed, cpu_time_s=cpu, states=states, controls=controls, helpers=helpers,
                           objective=r.f, max_violation=viol if np.isfinite(viol) else INF)
