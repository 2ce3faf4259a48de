"""Paper Algorithm 1: ellipsoid decomposition of free space from a seed lattice."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .ellipsoid import Ellipsoid
from .errors import DecompositionError
from .iris import IrisOptions, ObstacleSet, inflate_ellipsoid
from .obstacle_map import ObstacleMap

FloatArray = NDArray[np.float64]
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DecompositionOptions:
    """spacing_m: lattice spacing d.  seed_order: "clearance" (largest clearance first,
    which yields fewer, larger ellipsoids) or "lattice" (row-major, as in Alg. 1)."""

    spacing_m: float = 1.0
    seed_order: str = "clearance"
    iris: IrisOptions = field(default_factory=IrisOptions)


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


def decompose(
    obstacle_map: ObstacleMap,
    spacing: float = 1.0,
    options: DecompositionOptions | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[Ellipsoid]:
    """Ellipsoids whose union covers every free lattice point (paper Alg. 1).

    Each uncovered free lattice point seeds an IRIS inflation; every lattice
    point inside the new ellipsoid is then culled.  ``progress(done, total)``
    is called after each seed is consumed.
    """
    opts = options or DecompositionOptions(spacing_m=spacing)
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
    obstacles = ObstacleSet.from_pieces(obstacle_map.convex_obstacles)
    remaining = np.ones(seeds.shape[0], dtype=bool)
    ellipsoids: list[Ellipsoid] = []
    total = seeds.shape[0]
    for k in range(total):
        if not remaining[k]:
            continue
        remaining[k] = False
        region = inflate_ellipsoid(seeds[k], obstacles, obstacle_map.bounds, opts.iris)
        ellipsoids.append(region.ellipsoid)
        idx = np.flatnonzero(remaining)
        if idx.size:
            remaining[idx[region.ellipsoid.contains(seeds[idx])]] = False
        if progress is not None:
            progress(total - int(remaining.sum()), total)
    log.info("decomposed '%s' into %d ellipsoids from %d free seeds", obstacle_map.name, len(ellipsoids), total)
    return ellipsoids
