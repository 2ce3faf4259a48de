"""Paper Algorithm 1: ellipsoid decomposition of free space from a seed lattice."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from .ellipsoid import Ellipsoid
from .errors import DecompositionError
from .iris import IrisOptions, IrisRegion, ObstacleSet, inflate_ellipsoid
from .obstacle_map import ObstacleMap

FloatArray = NDArray[np.float64]
log = logging.getLogger(__name__)


AUTO_SEEDS = {2: 400, 3: 125}  # free lattice points the adaptive spacing aims for, per dimension
AUTO_SPACING_RANGE = {2: (0.25, 1.0), 3: (0.5, 2.0)}  # m: the adaptive spacing is clipped to this
# IrisOptions.seed_rule per dimension: in 2D "hold" covers more than Drake's rule; in 3D "polytope"
# (IRIS's own rule plus a seed-holding copy where the MVIE misses its seed) does (docs/benchmarks.md §1)
SEED_RULE = {2: "hold", 3: "polytope"}
SEED_RETRIES = 2  # fresh attempts (jittered seed, smaller start ball) after a numerical failure


def auto_spacing(obstacle_map: ObstacleMap, free_fraction: float | None = None) -> float:
    """The default lattice spacing d when the user gives none (docs/architecture.md §6).

    d = (free measure / AUTO_SEEDS[dim]) ** (1 / dim), clipped to AUTO_SPACING_RANGE[dim]:
    a small arena gets a fine lattice, a large warehouse a coarse one (at most
    about AUTO_SEEDS seeds where d is not clipped).
    """
    dim = obstacle_map.dim
    box = float(np.prod(obstacle_map.bounds[:, 1] - obstacle_map.bounds[:, 0]))
    if free_fraction is None:
        probe = lattice_points(obstacle_map.bounds, (box / 4096.0) ** (1.0 / dim))
        free_fraction = float(np.mean(~obstacle_map.in_obstacle(probe)))
    lo, hi = AUTO_SPACING_RANGE[dim]
    return float(np.clip((max(free_fraction, 1e-9) * box / AUTO_SEEDS[dim]) ** (1.0 / dim), lo, hi))


@dataclass(frozen=True)
class DecompositionOptions:
    """spacing_m: lattice spacing d.  seed_order: "clearance" (largest clearance first,
    which yields fewer, larger ellipsoids) or "lattice" (row-major, as in Alg. 1).
    iris None: IrisOptions() with seed_rule SEED_RULE[dim]."""

    spacing_m: float = 1.0
    seed_order: str = "clearance"
    iris: IrisOptions | None = None


def lattice_points(bounds: FloatArray, spacing_m: float) -> FloatArray:
    """Lattice with spacing d over the bounds, offset d/2 from the walls (row-major order)."""
    axes = []
    for lo, hi in bounds:
        n = max(1, int(np.floor((hi - lo) / spacing_m + 1e-9)))
        start = lo + 0.5 * ((hi - lo) - (n - 1) * spacing_m)
        axes.append(start + spacing_m * np.arange(n))
    grids = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def free_lattice_points(obstacle_map: ObstacleMap, spacing_m: float) -> FloatArray:
    """The lattice points not inside (or on the boundary of) any obstacle piece."""
    points = lattice_points(obstacle_map.bounds, spacing_m)
    inside = obstacle_map.in_obstacle(points, tol=-1e-9)  # boundary points count as blocked
    return points[~inside]


def inflate_or_skip(
    seed: FloatArray, obstacles: ObstacleSet, bounds: FloatArray, iris: IrisOptions, label: str
) -> Ellipsoid | None:
    """IRIS from ``seed``; on a numerical failure retry (jittered seed, fresh smaller start ball,
    deterministic), then give up with one warning naming the seed (None)."""
    region = inflate_region_or_skip(seed, obstacles, bounds, iris, label)
    return None if region is None else region.ellipsoid


def inflate_region_or_skip(
    seed: FloatArray, obstacles: ObstacleSet, bounds: FloatArray, iris: IrisOptions, label: str
) -> IrisRegion | None:
    """`inflate_or_skip` returning the whole `IrisRegion` (its ``held`` copy included)."""
    rng = None  # made on the first failure only (its construction costs as much as a small inflation)
    point, opts = np.asarray(seed, dtype=np.float64), iris
    for attempt in range(SEED_RETRIES + 1):
        try:
            return inflate_ellipsoid(point, obstacles, bounds, opts)
        except DecompositionError as exc:
            error = exc
        if rng is None:
            rng = np.random.default_rng(abs(hash(tuple(np.round(seed, 9).tolist()))) % (2**32))
        jitter = 1e-3 * (attempt + 1) * max(1.0, float(np.abs(bounds).max()) * 1e-3)
        point = np.asarray(seed, dtype=np.float64) + rng.uniform(-jitter, jitter, size=point.size)
        point = np.clip(point, bounds[:, 0] + 1e-9, bounds[:, 1] - 1e-9)
        opts = replace(iris, initial_radius=iris.initial_radius * 0.1 ** (attempt + 1))
    log.warning("%s: seed %s skipped after %d attempts (%s)", label, np.round(seed, 4).tolist(),
                SEED_RETRIES + 1, error)
    return None


def decompose(
    obstacle_map: ObstacleMap,
    spacing: float | None = None,
    options: DecompositionOptions | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[Ellipsoid]:
    """Ellipsoids whose union covers every free lattice point (paper Alg. 1).

    Each uncovered free lattice point seeds an IRIS inflation; every lattice
    point inside the new ellipsoid is then culled.  Under seed_rule "polytope"
    (3D default, `SEED_RULE`) an MVIE that misses its seed comes with a
    seed-holding ellipsoid (`IrisRegion.held`), added after it.  A seed that fails
    numerically is retried and then skipped with a warning
    (`inflate_or_skip`); `DecompositionError` only if no ellipsoid at all
    results.  ``spacing`` None: `auto_spacing`.  ``progress(done, total)`` is
    called after each seed is consumed.
    """
    if options is None:
        options = DecompositionOptions(spacing_m=auto_spacing(obstacle_map) if spacing is None else spacing)
    opts = options
    seeds = free_lattice_points(obstacle_map, opts.spacing_m)
    if seeds.shape[0] == 0:
        raise DecompositionError(
            f"map '{obstacle_map.name}': no free lattice point at spacing {opts.spacing_m} m"
        )
    if opts.seed_order == "clearance":
        order = np.argsort(-obstacle_map.clearance(seeds), kind="stable")
        seeds = seeds[order]
    elif opts.seed_order != "lattice":
        raise DecompositionError(f"unknown seed_order '{opts.seed_order}' (use clearance or lattice)")
    iris = opts.iris if opts.iris is not None else IrisOptions(seed_rule=SEED_RULE[obstacle_map.dim])
    obstacles = ObstacleSet.from_pieces(obstacle_map.convex_obstacles)
    remaining = np.ones(seeds.shape[0], dtype=bool)
    ellipsoids: list[Ellipsoid] = []
    total = seeds.shape[0]
    for k in range(total):
        if not remaining[k]:
            continue
        remaining[k] = False
        region = inflate_region_or_skip(seeds[k], obstacles, obstacle_map.bounds, iris, f"map '{obstacle_map.name}'")
        for ellipsoid in () if region is None else (region.ellipsoid, region.held):
            if ellipsoid is None:
                continue
            ellipsoids.append(ellipsoid)
            idx = np.flatnonzero(remaining)
            if idx.size:
                remaining[idx[ellipsoid.contains(seeds[idx])]] = False
        if progress is not None:
            progress(total - int(remaining.sum()), total)
    if not ellipsoids:
        raise DecompositionError(
            f"map '{obstacle_map.name}': no ellipsoid could be made from {total} free seeds "
            f"at spacing {opts.spacing_m:g} m"
        )
    log.info("decomposed '%s' into %d ellipsoids from %d free seeds", obstacle_map.name, len(ellipsoids), total)
    return ellipsoids
