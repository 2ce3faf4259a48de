"""IRIS (Deits & Tedrake) region inflation implemented here: separating hyperplanes + MVIE.

`inflate_ellipsoid` grows an obstacle-free ellipsoid around a seed by
alternating (1) hyperplanes that separate the current ellipsoid from every
convex obstacle piece, found in the ellipsoid's own metric, nearest obstacle
first, and (2) the maximum-volume ellipsoid inscribed in the resulting
polytope (`max_volume_inscribed_ellipsoid`), until the volume stops growing.
2D and 3D share the code; the closest-point step is exact per dimension.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .ellipsoid import Ellipsoid
from .errors import DecompositionError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class IrisOptions:
    """Tuning of one inflation.  Defaults follow IRIS's (2% volume growth stop)."""

    max_iterations: int = 8
    relative_volume_tolerance: float = 0.02
    initial_radius: float = 1e-3  # radius of the starting ball at the seed
    require_seed_containment: bool = True


@dataclass(frozen=True)
class IrisRegion:
    """The inflated ellipsoid, its polytope {x | A x <= b} and how many iterations it took."""

    ellipsoid: Ellipsoid
    a_matrix: FloatArray
    b_vector: FloatArray
    iterations: int


# ----------------------------------------------------------------------------- MVIE


@functools.lru_cache(maxsize=None)
def _symmetric_basis(dim: int) -> FloatArray:
    """Basis E_k (n_c, dim, dim) of symmetric matrices for the upper-triangle packing."""
    iu = np.triu_indices(dim)
    basis = np.zeros((len(iu[0]), dim, dim))
    for k, (p, q) in enumerate(zip(*iu)):
        basis[k, p, q] = 1.0
        basis[k, q, p] = 1.0
    return basis


class _MvieBarrier:
    """phi_t(C, d) = -t log det C - sum_i log(b_i - a_i^T d - ||C a_i||) with exact derivatives.

    x packs the upper triangle of the symmetric C and the centre d.  With
    u_i = C a_i and n_i = ||u_i||, the slack's C-gradient is B_i^T u_i / n_i and
    its C-Hessian B_i^T (I - u_i u_i^T / n_i^2) B_i / n_i, where B_i = [E_k a_i]_k.
    """

    def __init__(self, a: FloatArray, b: FloatArray) -> None:
        self.a, self.b = a, b
        self.dim = a.shape[1]
        self.n_c = self.dim * (self.dim + 1) // 2
        self.basis = _symmetric_basis(self.dim)
        self.b_mats = np.einsum("kpq,iq->ipk", self.basis, a)  # (m, dim, n_c)

    def unpack(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        return np.einsum("k,kpq->pq", x[: self.n_c], self.basis), x[self.n_c :]

    def probe(self, x: FloatArray, t: float) -> float:
        """phi_t at x, or +inf when x is not strictly feasible."""
        c, d = self.unpack(x)
        try:
            chol = np.linalg.cholesky(c)
        except np.linalg.LinAlgError:
            return np.inf
        slack = self.b - self.a @ d - np.linalg.norm(self.a @ c, axis=1)
        if np.any(slack <= 0):
            return np.inf
        return float(-2.0 * t * np.sum(np.log(np.diag(chol))) - np.sum(np.log(slack)))

    def max_step(self, x: FloatArray, step: FloatArray) -> float:
        """Largest alpha keeping x + alpha * step strictly feasible (closed form).

        Slack i along the step is beta - alpha gamma - ||u + alpha w||, which
        stays >= 0 up to the smallest positive root of
        (gamma^2 - w.w) alpha^2 - 2 (beta gamma + u.w) alpha + (beta^2 - u.u);
        C + alpha dC stays positive definite while 1 + alpha mu_min > 0 for the
        eigenvalues mu of C^-1/2 dC C^-1/2.
        """
        c, d = self.unpack(x)
        dc, dd = self.unpack(step)
        u = self.a @ c
        w = self.a @ dc
        beta = self.b - self.a @ d
        gamma = self.a @ dd
        qa = gamma**2 - np.einsum("ij,ij->i", w, w)
        qb = -2.0 * (beta * gamma + np.einsum("ij,ij->i", u, w))
        qc = beta**2 - np.einsum("ij,ij->i", u, u)
        limit = np.full(qa.shape, np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            disc = qb**2 - 4.0 * qa * qc
            sq = np.sqrt(np.maximum(disc, 0.0))
            roots = np.stack([(-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa)])
            linear = np.abs(qa) < 1e-300
            roots[:, linear] = np.where(qb[linear] < 0, -qc[linear] / qb[linear], np.inf)
            roots[:, disc < 0] = np.inf
            roots[roots <= 0] = np.inf
            limit = np.minimum(limit, roots.min(axis=0))
            limit = np.where(gamma > 0, np.minimum(limit, beta / gamma), limit)
        evals, evecs = np.linalg.eigh(c)
        half_inv = evecs @ np.diag(evals**-0.5) @ evecs.T
        mu_min = float(np.linalg.eigvalsh(half_inv @ dc @ half_inv).min())
        alpha = float(limit.min())
        if mu_min < 0:
            alpha = min(alpha, -1.0 / mu_min)
        return alpha

    def newton(self, x: FloatArray, t: float) -> tuple[float, FloatArray, FloatArray]:
        c, d = self.unpack(x)
        n_c = self.n_c
        c_inv = np.linalg.inv(c)
        u = self.a @ c
        norms = np.linalg.norm(u, axis=1)
        unit = u / norms[:, None]
        slack = self.b - self.a @ d - norms
        phi = float(-t * np.log(np.linalg.det(c)) - np.sum(np.log(slack)))
        ds_c = -np.einsum("ipk,ip->ik", self.b_mats, unit)  # (m, n_c)
        ds = np.hstack([ds_c, -self.a])  # gradient of each slack
        inv_s = 1.0 / slack
        grad = -(ds * inv_s[:, None]).sum(axis=0)
        # log det: gradient tr(C^-1 E_k), Hessian -tr(C^-1 E_k C^-1 E_l)
        ce = np.einsum("pq,kqr->kpr", c_inv, self.basis)
        grad[:n_c] -= t * np.einsum("kpp->k", ce)
        hess = np.einsum("i,ik,il->kl", inv_s**2, ds, ds)
        hess[:n_c, :n_c] += t * np.einsum("kpq,lqp->kl", ce, ce)
        proj = np.eye(self.dim)[None] - unit[:, :, None] * unit[:, None, :]
        hn = np.einsum("ipk,ipq,iql->kl", self.b_mats * (inv_s / norms)[:, None, None], proj, self.b_mats)
        hess[:n_c, :n_c] += hn
        return phi, grad, hess


def _pack(c_matrix: FloatArray, center: FloatArray) -> FloatArray:
    iu = np.triu_indices(c_matrix.shape[0])
    return np.concatenate([c_matrix[iu], center])


def _unpack(x: FloatArray, dim: int) -> tuple[FloatArray, FloatArray]:
    n_c = dim * (dim + 1) // 2
    c = np.zeros((dim, dim))
    iu = np.triu_indices(dim)
    c[iu] = x[:n_c]
    c = c + c.T - np.diag(np.diag(c))
    return c, x[n_c:].copy()


def max_volume_inscribed_ellipsoid(
    a_matrix: ArrayLike,
    b_vector: ArrayLike,
    start: Ellipsoid | None = None,
    gap_tolerance: float = 1e-6,
) -> Ellipsoid:
    """Maximum-volume ellipsoid {C u + d : ||u|| <= 1} inside {x | A x <= b}.

    Log-barrier interior-point method with damped Newton centring on exact
    casadi derivatives.  ``start`` must lie strictly inside the polytope; by
    default a small ball at the Chebyshev centre is used.  On return the
    barrier's duality gap bounds the log-volume error by ``gap_tolerance``.
    """
    a = np.asarray(a_matrix, dtype=np.float64)
    b = np.asarray(b_vector, dtype=np.float64)
    m, dim = a.shape
    norms = np.linalg.norm(a, axis=1)
    a, b = a / norms[:, None], b / norms
    barrier = _MvieBarrier(a, b)
    x = _chebyshev_start(a, b) if start is None else _pack(start.affine_matrix(), start.center)
    if not np.isfinite(barrier.probe(x, 1.0)):
        raise DecompositionError("MVIE start is not strictly inside the polytope")
    t = 1.0
    for _outer in range(40):
        final = m / t < gap_tolerance
        for _step in range(60):
            phi, grad, hess = barrier.newton(x, t)
            try:
                step = -np.linalg.solve(hess, grad)
            except np.linalg.LinAlgError:
                step = -grad
            decrement = -float(grad @ step)
            if decrement < (1e-9 if final else 1e-2):  # coarse centring until the last stage
                break
            alpha = min(1.0, 0.99 * barrier.max_step(x, step))
            while alpha > 1e-10:
                cand = x + alpha * step
                if barrier.probe(cand, t) <= phi - 0.25 * alpha * decrement:
                    break
                alpha *= 0.5
            else:
                break  # no progress possible at this precision
            x = cand
        if final:
            break
        t = min(50.0 * t, 2.0 * m / gap_tolerance)
    c, d = _unpack(x, dim)
    return Ellipsoid.from_affine(c, d)


def _chebyshev_start(a: FloatArray, b: FloatArray) -> FloatArray:
    """Small ball at the Chebyshev centre (LP), strictly feasible."""
    from scipy.optimize import linprog

    m, dim = a.shape
    res = linprog(
        c=np.r_[np.zeros(dim), -1.0],
        A_ub=np.hstack([a, np.ones((m, 1))]),
        b_ub=b,
        bounds=[(None, None)] * dim + [(0, None)],
        method="highs",
    )
    if not res.success or res.x[-1] <= 1e-12:
        raise DecompositionError("polytope is empty or has no interior")
    radius = 0.5 * res.x[-1]
    return _pack(radius * np.eye(dim), res.x[:dim])


# ------------------------------------------------------------------ separating planes


def _closest_points_2d(vertex_lists: list[FloatArray]) -> tuple[FloatArray, FloatArray]:
    """Closest point of each convex polygon (already in whitened coordinates) to the origin.

    Returns (points (n, 2), distances (n,)); distance 0 where the origin is inside.
    """
    starts = np.concatenate(vertex_lists)
    ends = np.concatenate([np.roll(v, -1, axis=0) for v in vertex_lists])
    counts = np.array([len(v) for v in vertex_lists])
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
    seg = ends - starts
    seg_len2 = np.einsum("ij,ij->i", seg, seg)
    u = np.clip(-np.einsum("ij,ij->i", starts, seg) / np.maximum(seg_len2, 1e-300), 0.0, 1.0)
    pts = starts + u[:, None] * seg
    dist2 = np.einsum("ij,ij->i", pts, pts)
    best = np.empty(len(vertex_lists), dtype=np.int64)
    mins = np.minimum.reduceat(dist2, offsets)
    for k, (o, n) in enumerate(zip(offsets, counts)):
        best[k] = o + int(np.argmin(dist2[o : o + n]))
    # inside test: origin left of every edge of a CCW polygon (sign-agnostic: same side of all edges)
    cross = starts[:, 0] * seg[:, 1] - starts[:, 1] * seg[:, 0]
    pos = np.add.reduceat((cross <= 0).astype(np.int64), offsets) == counts
    neg = np.add.reduceat((cross >= 0).astype(np.int64), offsets) == counts
    inside = pos | neg
    dists = np.sqrt(mins)
    dists[inside] = 0.0
    return pts[best], dists


def _closest_point_hull(vertices: FloatArray) -> tuple[FloatArray, float]:
    """Closest point of conv(vertices) to the origin (any dimension) via NNLS on the weights."""
    from scipy.optimize import nnls

    rho = 1e4 * max(1.0, float(np.abs(vertices).max()))
    mat = np.vstack([vertices.T, rho * np.ones((1, vertices.shape[0]))])
    rhs = np.r_[np.zeros(vertices.shape[1]), rho]
    weights, _ = nnls(mat, rhs, maxiter=50 * vertices.shape[0])
    weights = weights / weights.sum()
    point = weights @ vertices
    return point, float(np.linalg.norm(point))


def _closest_in_metric(
    c_inv: FloatArray, center: FloatArray, obstacles: list[FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """Closest point of each obstacle to ``center`` in the metric ||C^-1 (x - center)||,
    in whitened coordinates, and its whitened distance (1 = on the ellipsoid's surface)."""
    whitened = [(v - center) @ c_inv.T for v in obstacles]
    if center.size == 2:
        return _closest_points_2d(whitened)
    pairs = [_closest_point_hull(w) for w in whitened]
    return np.array([p for p, _ in pairs]), np.array([s for _, s in pairs])


def separating_hyperplanes(
    ellipsoid: Ellipsoid, obstacles: list[FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """IRIS step 1: planes a^T x <= b separating ``ellipsoid`` from every obstacle piece.

    Obstacles are taken nearest-first in the ellipsoid's metric; each plane is
    tangent to the scaled ellipsoid through the obstacle's closest point, and
    every obstacle already entirely beyond some plane is skipped.
    """
    dim = ellipsoid.dim
    if not obstacles:
        return np.empty((0, dim)), np.empty(0)
    c = ellipsoid.affine_matrix()
    c_inv = np.linalg.inv(c)
    d = ellipsoid.center
    points, dists = _closest_in_metric(c_inv, d, obstacles)
    if np.any(dists < 1.0 - 1e-7):
        raise DecompositionError("ellipsoid overlaps an obstacle while inflating (numerical failure)")
    order = np.argsort(dists, kind="stable")
    excluded = np.zeros(len(obstacles), dtype=bool)
    normals: list[FloatArray] = []
    offsets: list[float] = []
    all_vertices = np.concatenate(obstacles)
    counts = np.array([len(v) for v in obstacles])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    for k in order:
        if excluded[k]:
            continue
        x_star = c @ points[k] + d
        normal = c_inv.T @ points[k]
        normal = normal / np.linalg.norm(normal)
        offset = float(normal @ x_star)
        normals.append(normal)
        offsets.append(offset)
        beyond = all_vertices @ normal >= offset - 1e-12
        excluded |= np.add.reduceat(beyond.astype(np.int64), starts) == counts
        excluded[k] = True
    return np.array(normals), np.array(offsets)


def bounds_halfspaces(bounds: FloatArray) -> tuple[FloatArray, FloatArray]:
    dim = bounds.shape[0]
    eye = np.eye(dim)
    return np.vstack([eye, -eye]), np.concatenate([bounds[:, 1], -bounds[:, 0]])


# ----------------------------------------------------------------------- inflation


def inflate_ellipsoid(
    seed: ArrayLike,
    obstacles: list[FloatArray],
    bounds: FloatArray,
    options: IrisOptions = IrisOptions(),
) -> IrisRegion:
    """Grow an obstacle-free ellipsoid from ``seed`` (paper's InflateEllipsoid, IRIS).

    With ``require_seed_containment`` the result always contains the seed: a
    new MVIE that has drifted off the seed is pulled back toward the starting
    ball along the (convex) segment between them, which stays inside the
    polytope and hence obstacle-free.
    """
    s = np.asarray(seed, dtype=np.float64)
    dim = s.size
    bounds = np.asarray(bounds, dtype=np.float64)
    a_box, b_box = bounds_halfspaces(bounds)
    if np.any(a_box @ s >= b_box):
        raise DecompositionError(f"seed {s.tolist()} is not strictly inside the bounds")
    if obstacles:
        clearance = float(_closest_in_metric(np.eye(dim), s, obstacles)[1].min())
        if clearance <= 1e-12:
            raise DecompositionError(f"seed {s.tolist()} lies inside an obstacle")
    else:
        clearance = np.inf
    current = Ellipsoid.from_axes(s, np.full(dim, min(options.initial_radius, 0.5 * clearance)))
    volume = current.volume()
    a_poly, b_poly = a_box, b_box
    iterations = 0
    for iterations in range(1, options.max_iterations + 1):
        a_sep, b_sep = separating_hyperplanes(current, obstacles)
        a_poly = np.vstack([a_sep, a_box]) if len(a_sep) else a_box
        b_poly = np.concatenate([b_sep, b_box]) if len(b_sep) else b_box
        if iterations == 1:
            # Largest ball at the seed inside the first polytope (shrunk to be strictly
            # interior): obstacle-free, contains the seed, and a good MVIE start.
            radius = 0.9 * float(np.min((b_poly - a_poly @ s) / np.linalg.norm(a_poly, axis=1)))
            current = Ellipsoid.from_axes(s, np.full(dim, radius))
            volume = current.volume()
        shrunk = Ellipsoid(current.center, current.shape / 0.98**2)  # strictly interior start
        candidate = max_volume_inscribed_ellipsoid(a_poly, b_poly, start=shrunk)
        if options.require_seed_containment and not candidate.contains(s[None, :], tol=0.0)[0]:
            # `current` lies in this polytope too and contains the seed
            candidate = _pull_toward_seed(candidate, current, s)
        new_volume = candidate.volume()
        grew = new_volume > volume * (1.0 + options.relative_volume_tolerance)
        if new_volume > volume:
            current, volume = candidate, new_volume
        if not grew:
            break
    return IrisRegion(current, a_poly, b_poly, iterations)


def _pull_toward_seed(candidate: Ellipsoid, ball: Ellipsoid, seed: FloatArray) -> Ellipsoid:
    """Largest t in [0, 1] with seed in E_t = (t C1 + (1-t) C0, t d1 + (1-t) d0) (bisection)."""
    c1, d1 = candidate.affine_matrix(), candidate.center
    c0, d0 = ball.affine_matrix(), ball.center

    def blend(t: float) -> Ellipsoid:
        return Ellipsoid.from_affine(t * c1 + (1 - t) * c0, t * d1 + (1 - t) * d0)

    lo, hi = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if blend(mid).level(seed[None, :])[0] <= 1.0 - 1e-9:
            lo = mid
        else:
            hi = mid
    return blend(lo)
