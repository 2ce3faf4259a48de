"""The paper's MPC (eq. (2)) as one parametric NLP, built once and solved every tick.

Decision variables, stage by stage (the order FATROP's manual structure needs):
  [x_0, u_0, z_0,  x_1, u_1, z_1,  ...,  x_{N-1}, u_{N-1}, z_{N-1},  x_N]
with x_k the knot states, u_k = [a, alpha] held over interval k and z_k the
collocation helpers (see `collocation`).

Constraints of stage k, in order: the gap-closing rows x_{k+1} - end(x_k, z_k)
= 0, then (stage 0 only) x_0 = x_init, the collocation defects, and the
ellipsoid rows ||p - m_i||^2_{M_i} <= d_k^i for the inner points of interval
k and its end point x_{k+1}, for both ellipsoids i = 1, 2.  The switch d_k^i
(the paper's h_e) is given per solve through the upper bounds ubg (level_max
or +inf), so switching never rebuilds anything.  Bounds on a, alpha, v and
omega are variable bounds.

Cost (sum over the knots k = 1..N):
  sigma_k l^1(x_k) + (1 - sigma_k) l^2(x_k) + b w_brake (v_k^2 + omega_k^2) + w_omega omega_k^2
  + sum over k = 0..N-1 of w_a a_k^2 + w_alpha alpha_k^2,
where sigma_k = 1(k < h_t), b = 0/1 switches the braking term on, and each "slot" cost l^s is
  w_wp^s * sqrt(||p_k - waypoint_s||^2 + eps^2)                      (waypoint)
+ w_vp^s * (-w_dir x~^T eta / ||x~|| + w_dist (||x~||^2 - r^2)^2)     (viewpoint)
with x~ = p_k - target_s(k) and eta = eta_s(k) (unit vector from the target
towards the desired viewpoint: the sign decision of DESIGN §5; minimising it
pulls the tracker onto the eta side of the target).  The slot weights are
parameters, so waypoint/viewpoint/brake modes are parameter values.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .collocation import CollocationScheme
from .dynamics import CONTROL_DIM, STATE_DIM, UnicycleLimits

FloatArray = NDArray[np.float64]

SOLVERS = ("fatrop", "ipopt")
INF = float("inf")


@dataclass(frozen=True)
class CostWeights:
    control_a: float = 0.1
    control_alpha: float = 0.1
    waypoint: float = 1.0
    view_direction: float = 1.0
    view_distance: float = 1.0
    brake: float = 10.0
    omega: float = 0.05  # small cost on omega^2: without it spinning in place is free at a viewpoint (degenerate NLP)
    distance_smoothing_m: float = 0.1


@dataclass(frozen=True)
class MpcConfig:
    """Everything the NLP is built from (fixed for the life of a solver)."""

    horizon_steps: int = 40
    dt_s: float = 0.125
    limits: UnicycleLimits = field(default_factory=UnicycleLimits)
    weights: CostWeights = field(default_factory=CostWeights)
    collocation: str = "hermite_simpson_explicit"
    level_max: float = 0.98  # ellipsoid rows: level <= level_max (< 1 leaves room for the plant between points)
    view_distance_m: float = 1.0
    solver: str = "fatrop"
    tol: float = 1e-4
    max_iter: int = 100
    max_solve_time_s: float = 0.0  # wall-clock cap (0 = off: lockstep runs stay deterministic)
    ipopt_paper_defaults: bool = True  # IPOPT: keep its default tolerances (the paper's configuration)
    jit: bool = False
    mu_init: float = 1e-1  # FATROP's initial barrier parameter
    recovery_knots: int = 8  # funnel length when the tracker starts above level_max (see MpcNlp.ubg)

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(f"unknown solver '{self.solver}' (choose from {', '.join(SOLVERS)})")
        if self.horizon_steps < 2:
            raise ValueError(f"horizon_steps must be >= 2, got {self.horizon_steps}")
        if not 0.0 < self.level_max <= 1.0:
            raise ValueError(f"level_max must be in (0, 1], got {self.level_max}")


@dataclass
class NlpParameters:
    """Per-solve values (arrays over the knots k = 1..N are indexed 0..N-1)."""

    x_init: FloatArray  # (5,)
    ellipsoid_centers: FloatArray  # (2, 2): M_1, M_2 centres
    ellipsoid_shapes: FloatArray  # (2, 2, 2)
    knot_active: NDArray[np.bool_]  # (2, N): knot k+1 bound by ellipsoid i
    inner_active: NDArray[np.bool_]  # (2, N): inside of interval k bound by ellipsoid i
    waypoints: FloatArray  # (2, 2): slot 1, slot 2
    slot_waypoint_weight: FloatArray  # (2,)
    slot_viewpoint_weight: FloatArray  # (2,)
    sigma: FloatArray  # (N,) 1 = slot 1 cost at knot k+1, 0 = slot 2
    targets: FloatArray  # (2, N, 2) predicted target position per slot and knot
    etas: FloatArray  # (2, N, 2) unit viewing direction per slot and knot
    start_levels: FloatArray = field(default_factory=lambda: np.zeros(2))  # level of x_init in each ellipsoid
    brake: float = 0.0  # 1 = add the braking cost (hold / brake fallback), 0 = off


@dataclass
class NlpSolution:
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    states: FloatArray  # (N+1, 5)
    controls: FloatArray  # (N, 2)
    helpers: FloatArray  # (N, nz)
    objective: float
    max_violation: float  # of g bounds and variable bounds, at the returned point


class MpcNlp:
    """Builds the NLP and its solver once; `solve` maps parameters + initial guess to a solution."""

    def __init__(self, config: MpcConfig) -> None:
        self.config = config
        self.n = config.horizon_steps
        self.scheme = CollocationScheme(config.collocation, config.dt_s)
        self.nz = self.scheme.helper_dim
        self.n_inner = len(self.scheme.interval(ca.SX.sym("x", 5), ca.SX.sym("u", 2), ca.SX.sym("z", self.nz)).inner_points)
        self.stage_width = STATE_DIM + CONTROL_DIM + self.nz
        self.n_var = self.n * self.stage_width + STATE_DIM
        self._build()

    # ----- layout helpers -------------------------------------------------
    def _param_layout(self) -> dict[str, tuple[int, int]]:
        n = self.n
        sizes = [
            ("x_init", 5),
            ("centers", 4),
            ("shapes", 6),  # per ellipsoid m11, m12, m22
            ("waypoints", 4),
            ("w_wp", 2),
            ("w_vp", 2),
            ("w_brake", 1),
            ("sigma", n),
            ("targets", 4 * n),  # slot-major, knot, xy
            ("etas", 4 * n),
        ]
        out, off = {}, 0
        for name, size in sizes:
            out[name] = (off, size)
            off += size
        self.n_param = off
        return out

    def _build(self) -> None:
        cfg, n, w = self.config, self.n, self.config.weights
        layout = self._param_layout()
        p = ca.SX.sym("p", self.n_param)

        def par(name: str) -> ca.SX:
            off, size = layout[name]
            return p[off : off + size]

        x_init = par("x_init")
        centers = ca.reshape(par("centers"), 2, 2)  # column i = centre i
        sh = par("shapes")
        shapes = [ca.vertcat(ca.horzcat(sh[3 * i], sh[3 * i + 1]), ca.horzcat(sh[3 * i + 1], sh[3 * i + 2])) for i in range(2)]
        wps = ca.reshape(par("waypoints"), 2, 2)
        w_wp, w_vp, w_brake, sigma = par("w_wp"), par("w_vp"), par("w_brake"), par("sigma")
        targets, etas = par("targets"), par("etas")
        eps2 = w.distance_smoothing_m**2
        r2 = cfg.view_distance_m**2

        xs = [ca.SX.sym(f"x{k}", STATE_DIM) for k in range(n + 1)]
        us = [ca.SX.sym(f"u{k}", CONTROL_DIM) for k in range(n)]
        zs = [ca.SX.sym(f"z{k}", self.nz) for k in range(n)]

        def level(pt: ca.SX, i: int) -> ca.SX:
            d = pt - centers[:, i]
            return ca.dot(d, ca.mtimes(shapes[i], d))

        def slot_cost(pos: ca.SX, s: int, k: int) -> ca.SX:
            off = (s * n + k) * 2
            tgt = targets[off : off + 2]
            eta = etas[off : off + 2]
            dist_wp = ca.sqrt(ca.sumsqr(pos - wps[:, s]) + eps2)
            rel = pos - tgt
            norm_rel = ca.sqrt(ca.sumsqr(rel) + eps2)
            view = -w.view_direction * ca.dot(rel, eta) / norm_rel + w.view_distance * (ca.sumsqr(rel) - r2) ** 2
            return w.waypoint * w_wp[s] * dist_wp + w_vp[s] * view

        g, rows_kind = [], []  # kind: ("eq",), ("ell", i, k)
        cost = 0
        variables = []
        for k in range(n):
            variables += [xs[k], us[k], zs[k]]
            iv = self.scheme.interval(xs[k], us[k], zs[k])
            g.append(xs[k + 1] - iv.end_state)
            rows_kind += [("eq",)] * STATE_DIM
            if k == 0:
                g.append(xs[0] - x_init)
                rows_kind += [("eq",)] * STATE_DIM
            g.append(iv.defects)
            rows_kind += [("eq",)] * self.nz
            points = [(pt, tau, False) for pt, tau in zip(iv.inner_points, self.scheme.inner_times)]
            for pt, tau, is_end in points + [(iv.end_state[0:2], 1.0, True)]:
                for i in range(2):
                    g.append(level(pt, i))
                    rows_kind.append(("ell", i, k, is_end, k + tau))
            cost += w.control_a * us[k][0] ** 2 + w.control_alpha * us[k][1] ** 2
            pos = xs[k + 1][0:2]
            cost += sigma[k] * slot_cost(pos, 0, k) + (1 - sigma[k]) * slot_cost(pos, 1, k)
            cost += w.brake * w_brake * (xs[k + 1][3] ** 2 + xs[k + 1][4] ** 2) + w.omega * xs[k + 1][4] ** 2
        variables.append(xs[n])
        xvec = ca.vertcat(*variables)
        gvec = ca.vertcat(*g)
        self._rows_kind = rows_kind
        self._layout = layout
        self.n_g = gvec.shape[0]
        ell_rows = [j for j, r in enumerate(rows_kind) if r[0] == "ell"]
        self._ell_rows = np.array(ell_rows, dtype=int)
        self._ell_index = np.array([(rows_kind[j][1], rows_kind[j][2]) for j in ell_rows], dtype=int)
        self._ell_is_end = np.array([rows_kind[j][3] for j in ell_rows], dtype=bool)
        self._ell_time = np.array([rows_kind[j][4] for j in ell_rows], dtype=np.float64)  # in intervals

        self._nlp = {"x": xvec, "p": p, "f": cost, "g": gvec}
        self._solver = self._make_solver(self._nlp)

        # Constant bounds.
        lim = cfg.limits
        lbx = np.full(self.n_var, -INF)
        ubx = np.full(self.n_var, INF)
        for k in range(n + 1):
            off = k * self.stage_width
            if k >= 1:  # x_0 is pinned by its equality row; bounding it too would clash with a measured state
                lbx[off + 3], ubx[off + 3] = lim.v_min, lim.v_max
                lbx[off + 4], ubx[off + 4] = -lim.omega_max, lim.omega_max
            if k < n:
                lbx[off + 5], ubx[off + 5] = -lim.a_max, lim.a_max
                lbx[off + 6], ubx[off + 6] = -lim.alpha_max, lim.alpha_max
        self._lbx, self._ubx = lbx, ubx
        self._lbg = np.zeros(self.n_g)
        self._lbg[self._ell_rows] = -INF
        self._ubg_base = np.zeros(self.n_g)

    def _make_solver(self, nlp: dict) -> ca.Function:
        cfg = self.config
        common: dict = {"print_time": False, "expand": True}
        if cfg.jit:
            common.update({"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"], "verbose": False}})
        if cfg.solver == "ipopt":
            ipopt = {"print_level": 0, "sb": "yes", "max_iter": int(cfg.max_iter)}
            if not cfg.ipopt_paper_defaults:
                ipopt.update({"tol": cfg.tol, "acceptable_tol": 10 * cfg.tol})
            if cfg.max_solve_time_s > 0:
                ipopt["max_wall_time"] = float(cfg.max_solve_time_s)
            return ca.nlpsol("mpc_ipopt", "ipopt", nlp, {**common, "ipopt": ipopt})
        opts = {
            **common,
            "structure_detection": "manual",
            **self.stage_structure(),
            "fatrop": {"print_level": 0, "tol": float(cfg.tol), "max_iter": int(cfg.max_iter), "mu_init": float(cfg.mu_init)},
        }
        return ca.nlpsol("mpc_fatrop", "fatrop", nlp, opts)

    def stage_structure(self) -> dict:
        """FATROP's manual OCP structure: N stages, state/control/path-constraint counts per stage."""
        n = self.n
        ng_stage = self.nz + 2 * (self.n_inner + 1)
        return {
            "N": n,
            "nx": [STATE_DIM] * (n + 1),
            "nu": [CONTROL_DIM + self.nz] * n + [0],
            "ng": [STATE_DIM + ng_stage] + [ng_stage] * (n - 1) + [0],
        }

    # ----- per-solve ---------------------------------------------------------
    def pack(self, prm: NlpParameters) -> FloatArray:
        n, lay = self.n, self._layout
        p = np.zeros(self.n_param)

        def put(name: str, values: np.ndarray) -> None:
            off, size = lay[name]
            p[off : off + size] = np.asarray(values, dtype=np.float64).reshape(size)

        put("x_init", prm.x_init)
        put("centers", prm.ellipsoid_centers)  # row i = centre i = column i of the casadi reshape
        s = np.asarray(prm.ellipsoid_shapes)
        put("shapes", [s[0, 0, 0], s[0, 0, 1], s[0, 1, 1], s[1, 0, 0], s[1, 0, 1], s[1, 1, 1]])
        put("waypoints", prm.waypoints)
        put("w_wp", prm.slot_waypoint_weight)
        put("w_vp", prm.slot_viewpoint_weight)
        put("w_brake", [prm.brake])
        put("sigma", prm.sigma)
        put("targets", np.asarray(prm.targets).reshape(2, n, 2))
        put("etas", np.asarray(prm.etas).reshape(2, n, 2))
        return p

    def ubg(self, prm: NlpParameters) -> FloatArray:
        """Upper bounds: equality rows 0; ellipsoid rows the paper's d_k^i (level bound where active, +inf off).

        The level bound is ``level_max``, except that an ellipsoid whose
        ``start_levels`` value exceeds it (the tracker starts near or outside its
        boundary) gets a funnel that tightens linearly from that level to
        ``level_max`` over ``recovery_knots`` knots, so the problem stays feasible.
        """
        ub = self._ubg_base.copy()
        i, k = self._ell_index[:, 0], self._ell_index[:, 1]
        knot_on = np.asarray(prm.knot_active, dtype=bool)[i, k]
        inner_on = np.asarray(prm.inner_active, dtype=bool)[i, k]
        on = np.where(self._ell_is_end, knot_on, inner_on)
        lmax = self.config.level_max
        start = np.maximum(np.asarray(prm.start_levels, dtype=np.float64)[i], lmax)
        frac = np.clip(self._ell_time / max(self.config.recovery_knots, 1), 0.0, 1.0)
        bound = start - (start - lmax) * frac
        ub[self._ell_rows] = np.where(on, bound, INF)
        return ub

    def flatten(self, states: FloatArray, controls: FloatArray, helpers: FloatArray) -> FloatArray:
        w = np.empty(self.n_var)
        sw = self.stage_width
        for k in range(self.n):
            w[k * sw : k * sw + 5] = states[k]
            w[k * sw + 5 : k * sw + 7] = controls[k]
            w[k * sw + 7 : (k + 1) * sw] = helpers[k]
        w[self.n * sw :] = states[self.n]
        return w

    def unflatten(self, w: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        sw, n = self.stage_width, self.n
        stages = w[: n * sw].reshape(n, sw)
        states = np.vstack([stages[:, :5], w[n * sw :].reshape(1, 5)])
        return states, stages[:, 5:7].copy(), stages[:, 7:].copy()

    def solve(self, prm: NlpParameters, guess: FloatArray) -> NlpSolution:
        """One solve from the primal ``guess`` (flattened, see `flatten`)."""
        p = self.pack(prm)
        ubg = self.ubg(prm)
        t0 = time.perf_counter()
        res = self._solver(x0=guess, p=p, lbx=self._lbx, ubx=self._ubx, lbg=self._lbg, ubg=ubg)
        elapsed = time.perf_counter() - t0
        stats = self._solver.stats()
        w = np.asarray(res["x"]).reshape(-1)
        gval = np.asarray(res["g"]).reshape(-1)
        viol = max(
            float(np.max(np.maximum(self._lbg - gval, gval - ubg), initial=0.0)),
            float(np.max(np.maximum(self._lbx - w, w - self._ubx), initial=0.0)),
        )
        states, controls, helpers = self.unflatten(w)
        status = str(stats.get("return_status", "unknown"))
        iterations = int(stats.get("iter_count", -1))
        success = bool(stats.get("success", False)) and np.all(np.isfinite(w))
        return NlpSolution(success, status, iterations, elapsed, states, controls, helpers, float(res["f"]), viol)
