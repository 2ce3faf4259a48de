"""Free-space components on a raster, and bridging seeds until the graph has one component per region.

`free_raster` labels the free regions of a map (raster cells with enough clearance); `connect` adds
IRIS seeds where the graph's components differ from those regions (in 3D also at the deepest
uncovered cells, `_fill_deep`) and drops slivers and components
that cover no region. The rules and their constants: docs/architecture.md#6-algorithms. No ROS imports.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .decomposition import inflate_or_skip
from .ellipsoid import Ellipsoid
from .errors import DecompositionError
from .graph import EllipsoidGraph, PairMemo, build_graph
from .iris import IrisOptions, ObstacleSet
from .mpc_levels import MPC_EDGE_LEVEL
from .obstacle_map import ObstacleMap
from .raster_kernel import cells_in_box

FloatArray = NDArray[np.float64]
log = logging.getLogger(__name__)

MIN_PASSAGE_WIDTH_M = 0.3  # narrower passages do not join free regions (and are not bridged)
MIN_REGION_RADIUS_M = 0.25  # a region must hold a disc (ball) of this radius; smaller pockets are ignored
RASTER_CELL_M = 0.1  # raster cell edge (coarsened on large maps to stay below MAX_RASTER_CELLS)
MAX_RASTER_CELLS = 400_000
COVERAGE_TARGET = 0.94  # 2D: bridging also seeds uncovered cells until this fraction of free cells is covered
COVERAGE_TARGET_3D = 0.91  # 3D: coverage seeding (`_fill_deep`) stops at this fraction of free cells
MAX_DEEP_BATCHES = 40  # 3D coverage seeding: batches of up to MAX_SEEDS_PER_ROUND seeds
MAX_ROUNDS = 12  # bridging rounds (each: rebuild the graph, add a batch of seeds)
MAX_SEEDS_PER_ROUND = 25  # coverage seeds per round
SEEDS_PER_COMPONENT = 3  # frontier seeds per cut-off component per round
MIN_SEMI_AXIS_M = MIN_PASSAGE_WIDTH_M / 4  # thinner ellipsoids (slivers in notches) are dropped: no use to a tracker
CORE_SCALE = 0.6  # 3D coverage seeds keep out of the ellipsoids near them scaled by this (`_core`)
NEAR_LEVEL = 9.0  # near: the seed at level <= this
BRIDGE_SEED_LEVEL = 0.5  # bridging seeds end this deep inside their ellipsoid (so both overlaps survive)


@dataclass(frozen=True, eq=False)
class FreeRaster:
    """Cells of the bounds: centres (n, dim) row-major over ``shape``; free centre; clearance (m);
    region label per cell (-1: occupied or clearance below MIN_PASSAGE_WIDTH_M / 2)."""

    lower: FloatArray
    cell_m: float
    shape: tuple[int, ...]
    centers: FloatArray
    free: NDArray[np.bool_]
    clearance: FloatArray
    labels: NDArray[np.int64]
    regions: int

    def cells_in(self, ellipsoid: Ellipsoid, level: float = 1.0) -> NDArray[np.int64]:
        """Flat indices of the cells whose centre lies in ``ellipsoid`` at level <= ``level``."""
        half = np.sqrt(np.maximum(np.diag(np.linalg.inv(ellipsoid.shape)) * level, 0.0))
        lo = np.floor((ellipsoid.center - half - self.lower) / self.cell_m - 0.5).astype(int)
        hi = np.ceil((ellipsoid.center + half - self.lower) / self.cell_m - 0.5).astype(int)
        dims = np.array(self.shape, dtype=np.int64)
        lo = np.clip(lo, 0, dims - 1).astype(np.int64)
        hi = np.clip(hi, 0, dims - 1).astype(np.int64)
        return cells_in_box(lo, hi, dims, self.centers, ellipsoid.center, ellipsoid.shape, float(level))


def free_raster(obstacle_map: ObstacleMap, cell_m: float = RASTER_CELL_M,
                min_width_m: float = MIN_PASSAGE_WIDTH_M) -> FreeRaster:
    """Rasterise the free space and label its regions (see the module docstring)."""
    b = obstacle_map.bounds
    size = b[:, 1] - b[:, 0]
    cell = max(cell_m, float((np.prod(size) / MAX_RASTER_CELLS) ** (1.0 / obstacle_map.dim)))
    shape = tuple(max(1, int(np.ceil(s / cell - 1e-9))) for s in size)
    axes = [b[k, 0] + (np.arange(n) + 0.5) * cell for k, n in enumerate(shape)]
    centers = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
    centers = np.minimum(centers, b[:, 1])
    free = ~_blocked(obstacle_map, b[:, 0], cell, shape, centers)
    clearance = _depth(free, shape, cell)
    wide = (clearance >= 0.5 * min_width_m).reshape(shape)
    labels, regions = ndimage.label(wide, structure=np.ones((3,) * obstacle_map.dim))
    labels = labels.ravel().astype(np.int64)
    if regions:
        roomy = ndimage.maximum(clearance, labels, np.arange(1, regions + 1)) >= MIN_REGION_RADIUS_M
        renumber = np.concatenate([[0], np.where(roomy, np.cumsum(roomy), 0)])
        labels, regions = renumber[labels], int(roomy.sum())
    labels = labels - 1
    return FreeRaster(b[:, 0].copy(), cell, shape, centers, free, clearance, labels, int(regions))


def _depth(mask: NDArray[np.bool_], shape: tuple[int, ...], cell: float) -> FloatArray:
    """Per cell (flat), distance (m) from a ``mask`` cell's edge to the nearest cell outside ``mask``
    (the bounds count as outside); 0 outside ``mask``."""
    grid = np.pad(mask.reshape(shape), 1, constant_values=False)  # the bounds are walls
    edt = ndimage.distance_transform_edt(grid)[tuple(slice(1, -1) for _ in shape)] * cell
    return np.where(mask, np.maximum(edt.ravel() - 0.5 * cell, 0.0), 0.0)


def _blocked(obstacle_map: ObstacleMap, lower: FloatArray, cell: float, shape: tuple[int, ...],
             centers: FloatArray) -> NDArray[np.bool_]:
    """Cells an obstacle touches: centre inside, or (2D) crossed by an obstacle boundary sampled every
    cell / 4, so obstacles thinner than a cell still block; 3D: centre within a half-diagonal."""
    if obstacle_map.dim != 2:
        return obstacle_map.in_obstacle(centers, tol=-0.5 * cell * np.sqrt(obstacle_map.dim))
    import shapely

    blocked = obstacle_map.in_obstacle(centers)
    geoms = obstacle_map.obstacle_polygons or tuple(shapely.Polygon(o) for o in obstacle_map.convex_obstacles)
    for ring in shapely.get_parts(shapely.boundary(shapely.union_all(list(geoms)))) if geoms else []:
        length = ring.length
        if length <= 0:
            continue
        pts = shapely.get_coordinates(shapely.line_interpolate_point(ring, np.linspace(0.0, length, int(
            np.ceil(4 * length / cell)) + 1)))
        idx = np.floor((pts - lower) / cell).astype(int)
        idx = np.clip(idx, 0, np.array(shape) - 1)
        blocked[np.ravel_multi_index(idx.T, shape)] = True
    return blocked


@dataclass
class ConnectReport:
    """What `connect` found: free regions, graph components, coverage of free cells, what it did."""

    free_components: int
    graph_components: int
    coverage: float
    bridging_seeds: int = 0
    dropped: int = 0  # ellipsoids in passages narrower than MIN_PASSAGE_WIDTH_M (no region)
    unusable_edges: int = 0
    warnings: list[str] = field(default_factory=list)


def _thick(ellipsoid: Ellipsoid) -> bool:
    return float(ellipsoid.principal_axes()[0].min()) >= MIN_SEMI_AXIS_M


def _regions_of(raster: FreeRaster, graph: EllipsoidGraph, covers: list[NDArray[np.int64]]) -> NDArray[np.int64]:
    """Free region of each ellipsoid (-1: covers no region cell), merging raster labels joined by an
    ellipsoid or an edge (both are obstacle-free, hence connected free space)."""
    n, r = graph.size, raster.regions
    rows, cols = [], []
    for j, cells in enumerate(covers):
        lab = np.unique(raster.labels[cells])
        lab = lab[lab >= 0]
        rows.extend([r + j] * lab.size)
        cols.extend(lab.tolist())
    for e in graph.edges:
        rows.append(r + e.i)
        cols.append(r + e.j)
    mat = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(r + n, r + n))
    _, comp = connected_components(mat, directed=False)
    has_label = np.zeros(comp.max() + 1, dtype=bool)
    has_label[comp[:r]] = True
    out = comp[r:].astype(np.int64)
    out[~has_label[out]] = -1
    return out


def _pick(raster: FreeRaster, candidates: NDArray[np.int64], limit: int,
          depth: FloatArray | None = None) -> list[int]:
    """Up to ``limit`` candidate cells, deepest first, none within another's depth (``depth``: per
    cell, default the clearance)."""
    if candidates.size == 0:
        return []
    depth = raster.clearance if depth is None else depth
    order = candidates[np.argsort(-depth[candidates], kind="stable")]
    chosen: list[int] = []
    pts = raster.centers
    for c in order:
        if len(chosen) >= limit:
            break
        if chosen:
            d = np.linalg.norm(pts[chosen] - pts[c], axis=1)
            radius = np.maximum(depth[chosen], 2.0 * raster.cell_m)
            if np.any(d < radius):
                continue
        chosen.append(int(c))
    return chosen


def _frontier_seeds(
    raster: FreeRaster,
    graph: EllipsoidGraph,
    comp_of: NDArray[np.int64],
    owner: NDArray[np.int64],
    region_of: NDArray[np.int64],
    split: set[int],
    pair_a: NDArray[np.int64],
    pair_b: NDArray[np.int64],
    tried: set[int],
) -> list[int]:
    """Seeds on the border of every component but the largest of each split region: region cells of
    that component next to a cell it does not cover, and those neighbours (a few per component)."""
    out: list[int] = []
    volume = np.zeros(comp_of.max() + 1)
    np.add.at(volume, comp_of, [e.volume() for e in graph.ellipsoids])
    in_region = raster.labels >= 0
    for reg in sorted(split):
        comps = sorted({int(comp_of[j]) for j in np.flatnonzero(region_of == reg)}, key=lambda c: -volume[c])
        for c in comps[1:]:
            mine = owner == c
            edge = (mine[pair_a] != mine[pair_b]) & in_region[pair_a] & in_region[pair_b]
            cells = np.unique(np.concatenate([pair_a[edge], pair_b[edge]]))
            out.extend(_pick(raster, np.setdiff1d(cells, list(tried)), SEEDS_PER_COMPONENT))
    return out


def _neighbour_pairs(raster: FreeRaster) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Face-adjacent cell pairs (flat indices) of the raster."""
    idx = np.arange(int(np.prod(raster.shape))).reshape(raster.shape)
    a, b = [], []
    for axis in range(len(raster.shape)):
        lo = [slice(None)] * len(raster.shape)
        hi = [slice(None)] * len(raster.shape)
        lo[axis], hi[axis] = slice(0, -1), slice(1, None)
        a.append(idx[tuple(lo)].ravel())
        b.append(idx[tuple(hi)].ravel())
    return np.concatenate(a), np.concatenate(b)


def connect(
    obstacle_map: ObstacleMap,
    ellipsoids: list[Ellipsoid],
    raster: FreeRaster | None = None,
    iris: IrisOptions | None = None,
    edge_level: float = MPC_EDGE_LEVEL,
) -> tuple[EllipsoidGraph, ConnectReport]:
    """Add bridging seeds until graph components match free regions (module docstring); the graph
    (edges usable at ``edge_level``) and a report."""
    raster = raster if raster is not None else free_raster(obstacle_map)
    cover_iris = iris or IrisOptions()
    iris = replace(cover_iris, seed_level=BRIDGE_SEED_LEVEL)
    obstacles = ObstacleSet.from_pieces(obstacle_map.convex_obstacles)
    label = f"map '{obstacle_map.name}' bridging"
    ells = [e for e in ellipsoids if _thick(e)]
    slivers = len(ellipsoids) - len(ells)
    tried: set[int] = set()
    added = 0
    pair_a, pair_b = _neighbour_pairs(raster)
    free_cells = np.flatnonzero(raster.free)
    filled = False
    memo: PairMemo = {}  # pair results across the rounds' graph builds (ells only grows until the end)

    def inflate(c: int, avoid: list[FloatArray] | None = None) -> Ellipsoid | None:
        """IRIS from cell ``c``: a bridging seed, or (``avoid``: extra convex pieces) a coverage seed."""
        pieces = obstacles if avoid is None else ObstacleSet.from_pieces(list(obstacle_map.convex_obstacles) + avoid)
        ell = inflate_or_skip(raster.centers[c], pieces, obstacle_map.bounds, iris if avoid is None else cover_iris,
                              label)
        return ell if ell is not None and _thick(ell) else None

    for round_no in range(MAX_ROUNDS + 1):
        graph = build_graph(ells, edge_level, warn=False, memo=memo)
        covers = [raster.cells_in(e, edge_level) for e in ells]
        region_of = _regions_of(raster, graph, covers)
        comp_of = np.empty(len(ells), dtype=np.int64)
        for c, members in enumerate(graph.components()):
            comp_of[members] = c
        owner = np.full(raster.labels.size, -1, dtype=np.int64)  # a graph component covering the cell
        for j, cells in enumerate(covers):
            owner[cells] = comp_of[j]
        loose = np.zeros(raster.labels.size, dtype=bool)
        for e in ells:
            loose[raster.cells_in(e, 1.0)] = True
        coverage = float(loose[free_cells].mean()) if free_cells.size else 1.0
        comps_in: dict[int, set[int]] = {}
        for j, reg in enumerate(region_of):
            if reg >= 0:
                comps_in.setdefault(int(reg), set()).add(int(comp_of[j]))
        split = {reg for reg, comps in comps_in.items() if len(comps) > 1}
        # raster labels no ellipsoid reaches: their own regions, seeded at their widest cell
        seeds: list[int] = []
        for lab in _unreached(raster, covers):
            cells = np.flatnonzero(raster.labels == lab)
            seeds.append(int(cells[np.argmax(raster.clearance[cells])]))
        if split:
            seeds.extend(_frontier_seeds(raster, graph, comp_of, owner, region_of, split, pair_a, pair_b, tried))
        if coverage < COVERAGE_TARGET and obstacle_map.dim == 2:
            gaps = free_cells[~loose[free_cells] & (raster.clearance[free_cells] > raster.cell_m)]
            seeds.extend(_pick(raster, np.setdiff1d(gaps, list(tried)), MAX_SEEDS_PER_ROUND))
        deep = obstacle_map.dim != 2 and coverage < COVERAGE_TARGET_3D and not filled
        seeds = [c for c in dict.fromkeys(seeds) if c not in tried]
        if (not seeds and not deep) or round_no == MAX_ROUNDS:
            break
        for c in seeds:
            tried.add(c)
            ell = inflate(c)
            if ell is not None:
                ells.append(ell)
                added += 1
        if deep:  # 3D coverage: seeds at the deepest uncovered cells, once (later rounds connect them)
            new = _fill_deep(raster, loose, tried, inflate, ells)
            ells.extend(new)
            added += len(new)
            filled = True
    keep = [j for j in range(len(ells)) if region_of[j] >= 0]
    dropped = len(ells) - len(keep) + slivers
    if not keep:
        raise DecompositionError(
            f"map '{obstacle_map.name}': no free region at least {MIN_PASSAGE_WIDTH_M} m wide holds an ellipsoid"
        )
    if len(keep) < len(ells):
        ells = [ells[j] for j in keep]
        graph = build_graph(ells, edge_level, warn=False, memo=memo)
        covers = [covers[j] for j in keep]
        region_of = _regions_of(raster, graph, covers)
        loose = np.zeros(raster.labels.size, dtype=bool)
        for e in ells:
            loose[raster.cells_in(e, 1.0)] = True
        coverage = float(loose[free_cells].mean()) if free_cells.size else 1.0
    reached = {int(r) for r in region_of if r >= 0}
    free_components = len(reached) + len(_unreached(raster, covers))
    report = ConnectReport(free_components, len(graph.components()), coverage, added, dropped, graph.unusable_edges)
    if dropped:
        report.warnings.append(
            f"map '{obstacle_map.name}': dropped {dropped} ellipsoid(s) thinner than {MIN_SEMI_AXIS_M:g} m "
            f"(semi-axis) or in passages narrower than {MIN_PASSAGE_WIDTH_M} m (no room for a tracker)"
        )
    if report.graph_components != report.free_components:
        where = _split_places(raster, graph, region_of)
        report.warnings.append(
            f"map '{obstacle_map.name}': {report.graph_components} graph components for {free_components} free "
            f"region(s): passages narrower than {MIN_PASSAGE_WIDTH_M} m or not bridged near {where}"
        )
    for w in report.warnings:
        log.warning(w)
    return graph, report


def _core(ellipsoid: Ellipsoid) -> FloatArray:
    """Vertices of a polytope inscribed in ``ellipsoid`` scaled by CORE_SCALE: the images of the
    directions {-1, 0, 1}^dim (normalised, zero left out)."""
    dirs = np.array(np.meshgrid(*[[-1.0, 0.0, 1.0]] * ellipsoid.dim, indexing="ij")).reshape(ellipsoid.dim, -1).T
    dirs = dirs[np.any(dirs != 0, axis=1)]
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return ellipsoid.center + CORE_SCALE * dirs @ ellipsoid.affine_matrix()


def _fill_deep(raster: FreeRaster, loose: NDArray[np.bool_], tried: set[int],
               inflate: Callable[..., Ellipsoid | None], ells: list[Ellipsoid]) -> list[Ellipsoid]:
    """Coverage seeding (3D), in batches: the deepest uncovered free cells (local maxima, deeper than a
    cell, of the distance to obstacles, bounds and covered cells; spread by `_pick`), each inflated
    clear of the cores of the ellipsoids near it so it grows into the uncovered space, until the union
    covers COVERAGE_TARGET_3D of the free cells.  ``loose`` (covered cells) is kept up to date."""
    out: list[Ellipsoid] = []
    free_cells = np.flatnonzero(raster.free)
    centers = np.array([e.center for e in ells]).reshape(-1, raster.centers.shape[1])
    shapes = np.array([e.shape for e in ells]).reshape(-1, *[raster.centers.shape[1]] * 2)
    for _ in range(MAX_DEEP_BATCHES):
        if free_cells.size == 0 or loose[free_cells].mean() >= COVERAGE_TARGET_3D:
            break
        depth = _depth(raster.free & ~loose, raster.shape, raster.cell_m)
        peak = (depth > raster.cell_m) & (depth == ndimage.maximum_filter(depth.reshape(raster.shape), 3).ravel())
        picked = _pick(raster, np.setdiff1d(np.flatnonzero(peak), list(tried)), MAX_SEEDS_PER_ROUND, depth)
        if not picked:
            break
        for c in picked:
            if loose[c]:  # covered by an ellipsoid of this batch
                continue
            tried.add(c)
            d = raster.centers[c] - centers
            near = np.flatnonzero(np.einsum("ni,nij,nj->n", d, shapes, d) <= NEAR_LEVEL)
            ell = inflate(c, [_core(ells[j] if j < len(ells) else out[j - len(ells)]) for j in near])
            if ell is not None:
                out.append(ell)
                loose[raster.cells_in(ell, 1.0)] = True
                centers = np.vstack([centers, ell.center])
                shapes = np.concatenate([shapes, ell.shape[None]])
    return out


def _unreached(raster: FreeRaster, covers: list[NDArray[np.int64]]) -> NDArray[np.int64]:
    """Raster labels (regions) no ellipsoid covers."""
    reached = np.unique(raster.labels[np.concatenate(covers)]) if covers else np.empty(0, np.int64)
    return np.setdiff1d(np.arange(raster.regions), reached)


def _split_places(raster: FreeRaster, graph: EllipsoidGraph, region_of: NDArray[np.int64]) -> str:
    """Centres of the smaller components that share a region with another (for the warning)."""
    places = []
    comps = graph.components()
    for reg in set(region_of.tolist()):
        mine = [c for c in comps if region_of[c[0]] == reg]
        for c in sorted(mine, key=len)[:-1]:
            places.append(np.round(graph.ellipsoids[c[0]].center, 2).tolist())
    return "; ".join(str(p) for p in places[:6]) or "unreached regions"
