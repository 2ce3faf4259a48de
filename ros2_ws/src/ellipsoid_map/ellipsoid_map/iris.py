"""IRIS (Deits & Tedrake) region inflation implemented here: separating hyperplanes + MVIE.

`inflate_ellipsoid` grows an obstacle-free ellipsoid around a seed by
alternating (1) hyperplanes that separate the current ellipsoid from every
convex obstacle piece, found in the ellipsoid's own metric, nearest obstacle
first, and (2) the maximum-volume ellipsoid inscribed in the resulting
polytope (`max_volume_inscribed_ellipsoid`), until the volume stops growing.
2D and 3D share the code; the closest-point step is exact per dimension.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .ellipsoid import Ellipsoid
from .errors import DecompositionError
from .iris_kernel import closest_2d, closest_hulls, planes, pull_toward_seed, seed_level
from .mvie_kernel import mvie_affine

FloatArray = NDArray[np.float64]
GAP_TOLERANCE = 1e-6  # MVIE: the barrier's duality gap bound on the log-volume error
# MVIE barrier schedule (first weight t0, growth per stage) per dimension.  3D starts further along the
# central path, as its starts are the previous round's ellipsoid (28 % faster, same optimum to 3e-11 in
# log det on 821 box3d / rooms3d solves); 2D keeps (1, 50) so its output stays bit-identical.
MVIE_SCHEDULE = {2: (1.0, 50.0), 3: (100.0, 100.0)}


@dataclass(frozen=True)
class IrisOptions:
    """Tuning of one inflation.  Defaults follow IRIS's (2% volume growth stop)."""

    max_iterations: int = 8
    relative_volume_tolerance: float = 0.02
    initial_radius: float = 1e-3  # radius of the starting ball at the seed
    require_seed_containment: bool = True
    seed_level: float = 1.0  # with containment: the seed ends at level <= this (< 1: deep inside, for bridging)
    # With containment, how: "hold" = every iterate is held to contain the seed (pulled back toward the
    # previous one); "polytope" = IRIS/Drake's rule (the polytope must contain the seed, the ellipsoid is
    # the MVIE), plus a seed-holding ellipsoid (`IrisRegion.held`) when the MVIE misses the seed.
    seed_rule: str = "hold"
    # MVIE solver (A, b, start) -> Ellipsoid; None = max_volume_inscribed_ellipsoid.
    # Benchmarks swap in a generic conic solver here as the baseline.
    mvie: Callable[[FloatArray, FloatArray, Ellipsoid], Ellipsoid] | None = None


@dataclass(frozen=True)
class IrisRegion:
    """The inflated ellipsoid, its polytope {x | A x <= b} and how many iterations it took; ``held``
    (seed_rule "polytope" only, when ``ellipsoid`` misses the seed): the largest seed-holding ellipsoid
    of the rounds (a round's MVIE if it holds the seed, else that MVIE pulled toward the ball at the
    seed in the round's polytope, `hold_seed`), obstacle-free as each round's polytope is."""

    ellipsoid: Ellipsoid
    a_matrix: FloatArray
    b_vector: FloatArray
    iterations: int
    held: Ellipsoid | None = None


# ----------------------------------------------------------------------------- MVIE


def max_volume_inscribed_ellipsoid(
    a_matrix: ArrayLike,
    b_vector: ArrayLike,
    start: Ellipsoid | None = None,
    gap_tolerance: float = GAP_TOLERANCE,
) -> Ellipsoid:
    """Maximum-volume ellipsoid {C u + d : ||u|| <= 1} inside {x | A x <= b}.

    Log-barrier interior-point method with damped Newton centring on exact
    derivatives, compiled with numba (`ellipsoid_map.mvie_kernel`).  ``start`` must lie strictly inside the polytope; by
    default a small ball at the Chebyshev centre is used.  On return the
    barrier's duality gap bounds the log-volume error by ``gap_tolerance``.
    """
    a = np.asarray(a_matrix, dtype=np.float64)
    b = np.asarray(b_vector, dtype=np.float64)
    if start is None:
        c0, d0 = _chebyshev_start(a / np.linalg.norm(a, axis=1)[:, None], b / np.linalg.norm(a, axis=1))
    else:
        c0, d0 = start.affine_matrix(), start.center
    return Ellipsoid.from_affine(*_mvie(a, b, c0, d0, gap_tolerance))


def _mvie(a: FloatArray, b: FloatArray, c0: FloatArray, d0: FloatArray,
          gap_tolerance: float = GAP_TOLERANCE) -> tuple[FloatArray, FloatArray]:
    """The MVIE as an affine pair (C, d) from the strictly interior start (c0, d0)."""
    t0, growth = MVIE_SCHEDULE[d0.size]
    try:
        c, d, ok = mvie_affine(a, b, c0, d0, gap_tolerance, t0, growth)
    except np.linalg.LinAlgError:  # a singular Newton system far along the path: from the path's start
        c, d, ok = mvie_affine(a, b, c0, d0, gap_tolerance, *MVIE_SCHEDULE[2])
    if not ok:
        raise DecompositionError("MVIE start is not strictly inside the polytope")
    return c, d


def _chebyshev_start(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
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
    return 0.5 * res.x[-1] * np.eye(dim), res.x[:dim]


# ------------------------------------------------------------------ separating planes


@dataclass(frozen=True, eq=False)
class ObstacleSet:
    """Convex obstacle pieces flattened once for the vectorised closest-point queries.

    vertices: all pieces' vertices stacked; seg_ends: each vertex's successor in
    its (2D) polygon; piece_of: piece index of each vertex; offsets/counts: slices.
    """

    pieces: tuple[FloatArray, ...]
    vertices: FloatArray
    seg_ends: FloatArray
    piece_of: NDArray[np.int64]
    offsets: NDArray[np.int64]
    counts: NDArray[np.int64]

    @classmethod
    def from_pieces(cls, pieces: list[FloatArray] | tuple[FloatArray, ...] | ObstacleSet) -> ObstacleSet:
        if isinstance(pieces, ObstacleSet):
            return pieces
        pieces = tuple(np.asarray(p, dtype=np.float64) for p in pieces)
        if not pieces:
            empty = np.empty((0, 2))
            return cls((), empty, empty, np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int64))
        counts = np.array([len(p) for p in pieces], dtype=np.int64)
        return cls(
            pieces,
            np.concatenate(pieces),
            np.concatenate([np.roll(p, -1, axis=0) for p in pieces]),
            np.repeat(np.arange(len(pieces)), counts),
            np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64),
            counts,
        )

    def __len__(self) -> int:
        return len(self.pieces)


def _closest_points_2d(starts: FloatArray, ends: FloatArray, obstacles: ObstacleSet) -> tuple[FloatArray, FloatArray]:
    """Closest point of each convex polygon (edges starts -> ends, whitened) to the origin.

    Returns (points (n, 2), distances (n,)); distance 0 where the origin is inside.
    """
    return closest_2d(_EYE2, _ZERO2, starts, ends, obstacles.offsets, obstacles.counts)


_EYE2, _ZERO2 = np.eye(2), np.zeros(2)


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
    c_inv: FloatArray, center: FloatArray, obstacles: ObstacleSet
) -> tuple[FloatArray, FloatArray]:
    """Closest point of each obstacle to ``center`` in the metric ||C^-1 (x - center)||,
    in whitened coordinates, and its whitened distance (1 = on the ellipsoid's surface)."""
    if center.size == 2:
        return closest_2d(c_inv, center, obstacles.vertices, obstacles.seg_ends, obstacles.offsets, obstacles.counts)
    points, dists, ok = closest_hulls(c_inv, center, obstacles.vertices, obstacles.offsets, obstacles.counts)
    for k in np.flatnonzero(~ok):  # Wolfe's algorithm gave no certificate (degenerate piece): NNLS
        points[k], dists[k] = _closest_point_hull((obstacles.pieces[k] - center) @ c_inv.T)
    return points, dists


def separating_hyperplanes(
    ellipsoid: Ellipsoid, obstacles: ObstacleSet | list[FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """IRIS step 1: planes a^T x <= b separating ``ellipsoid`` from every obstacle piece.

    Obstacles are taken nearest-first in the ellipsoid's metric; each plane is
    tangent to the scaled ellipsoid through the obstacle's closest point, and
    every obstacle already entirely beyond some plane is skipped.
    """
    return _separating(ellipsoid.affine_matrix(), ellipsoid.center, ObstacleSet.from_pieces(obstacles))


def _separating(c: FloatArray, d: FloatArray, obstacles: ObstacleSet) -> tuple[FloatArray, FloatArray]:
    """`separating_hyperplanes` for the affine pair (C, d)."""
    if not len(obstacles):
        return np.empty((0, d.size)), np.empty(0)
    c_inv = np.linalg.inv(c)
    points, dists = _closest_in_metric(c_inv, d, obstacles)  # type: ignore[arg-type]
    if dists.min() < 1.0 - 1e-7:
        raise DecompositionError("ellipsoid overlaps an obstacle while inflating (numerical failure)")
    return planes(c, c_inv, d, points, dists, obstacles.vertices, obstacles.offsets, obstacles.counts)


def bounds_halfspaces(bounds: FloatArray) -> tuple[FloatArray, FloatArray]:
    dim = bounds.shape[0]
    eye = np.eye(dim)
    return np.vstack([eye, -eye]), np.concatenate([bounds[:, 1], -bounds[:, 0]])


# ----------------------------------------------------------------------- inflation


def inflate_ellipsoid(
    seed: ArrayLike,
    obstacles: ObstacleSet | list[FloatArray],
    bounds: FloatArray,
    options: IrisOptions = IrisOptions(),
) -> IrisRegion:
    """Grow an obstacle-free ellipsoid from ``seed`` (paper's InflateEllipsoid, IRIS).

    With ``require_seed_containment`` and seed_rule "hold" the result always
    contains the seed: a new MVIE that has drifted off the seed is pulled back
    toward the previous ellipsoid along the (convex) segment between them,
    which stays inside the polytope and hence obstacle-free.  With "polytope"
    (IRIS's rule) the polytope contains the seed, a round whose polytope would
    lose it is dropped, and where the MVIE misses the seed ``IrisRegion.held``
    holds it.
    """
    s = np.asarray(seed, dtype=np.float64)
    dim = s.size
    bounds = np.asarray(bounds, dtype=np.float64)
    a_box, b_box = bounds_halfspaces(bounds)
    if np.any(a_box @ s >= b_box):
        raise DecompositionError(f"seed {s.tolist()} is not strictly inside the bounds")
    obstacles = ObstacleSet.from_pieces(obstacles)
    if len(obstacles):
        clearance = float(_closest_in_metric(np.eye(dim), s, obstacles)[1].min())
        if clearance <= 1e-12:
            raise DecompositionError(f"seed {s.tolist()} lies inside an obstacle")
    else:
        clearance = np.inf
    if options.seed_rule not in ("hold", "polytope"):
        raise DecompositionError(f"unknown seed_rule '{options.seed_rule}' (use hold or polytope)")
    hold = options.require_seed_containment and options.seed_rule == "hold"
    in_polytope = options.require_seed_containment and options.seed_rule == "polytope"
    eye = np.eye(dim)
    unit = np.pi if dim == 2 else 4.0 / 3.0 * np.pi  # volume = unit * det C
    c, d = min(options.initial_radius, 0.5 * clearance) * eye, s.copy()  # the current ellipsoid (C, d)
    volume = unit * float(np.linalg.det(c))
    a_poly, b_poly = a_box, b_box
    best_held: tuple[float, tuple[FloatArray, FloatArray]] | None = None
    iterations = 0
    for iterations in range(1, options.max_iterations + 1):
        a_sep, b_sep = _separating(c, d, obstacles)
        a_new = np.vstack([a_sep, a_box]) if len(a_sep) else a_box
        b_new = np.concatenate([b_sep, b_box]) if len(b_sep) else b_box
        if in_polytope and iterations > 1 and np.any(a_new @ s >= b_new):
            break  # IRIS's rule: the polytope would lose the seed; keep the last one
        a_poly, b_poly = a_new, b_new
        if iterations == 1:
            # Largest ball at the seed inside the first polytope (shrunk to be strictly
            # interior): obstacle-free, contains the seed, and a good MVIE start.
            c = seed_ball(s, a_poly, b_poly)
            volume = unit * float(np.linalg.det(c))
        if options.mvie is None:  # from the current ellipsoid shrunk by 0.98: strictly interior
            c_new, d_new = _mvie(a_poly, b_poly, 0.98 * c, d)
        else:
            given = options.mvie(a_poly, b_poly, Ellipsoid.from_affine(0.98 * c, d))
            c_new, d_new = given.affine_matrix(), given.center
        if hold and seed_level(c_new, d_new, s) > options.seed_level:
            # the current ellipsoid lies in this polytope too and contains the seed
            c_new, d_new = pull_toward_seed(c_new, d_new, c, d, s, options.seed_level)
        if in_polytope:  # this round's best seed-holding ellipsoid (no further MVIE)
            pair = (c_new, d_new) if seed_level(c_new, d_new, s) <= options.seed_level else hold_seed(
                c_new, d_new, s, a_poly, b_poly, options.seed_level)
            held_volume = float(np.linalg.det(pair[0]))
            if best_held is None or held_volume > best_held[0]:
                best_held = (held_volume, pair)
        new_volume = unit * float(np.linalg.det(c_new))
        grew = new_volume > volume * (1.0 + options.relative_volume_tolerance)
        if new_volume > volume:
            c, d, volume = c_new, d_new, new_volume
        if not grew:
            break
    held = None
    if best_held is not None and seed_level(c, d, s) > options.seed_level:
        held = Ellipsoid.from_affine(*best_held[1])
    return IrisRegion(Ellipsoid.from_affine(c, d), a_poly, b_poly, iterations, held)


def seed_ball(seed: FloatArray, a_poly: FloatArray, b_poly: FloatArray) -> FloatArray:
    """C of the ball at ``seed`` of 0.9 x its distance to the polytope's boundary: strictly interior."""
    radius = 0.9 * float(np.min((b_poly - a_poly @ seed) / np.linalg.norm(a_poly, axis=1)))
    return radius * np.eye(seed.size)


def hold_seed(c: FloatArray, d: FloatArray, seed: FloatArray, a_poly: FloatArray, b_poly: FloatArray,
              level: float = 1.0) -> tuple[FloatArray, FloatArray]:
    """The ellipsoid (C, d) of {x | A x <= b} pulled toward the ball at ``seed`` (`seed_ball`) until it
    holds the seed at level <= ``level``: on the segment between two ellipsoids of the polytope."""
    return pull_toward_seed(c, d, seed_ball(seed, a_poly, b_poly), seed.copy(), seed, level)
