"""The weighted ellipsoid graph (paper Sec. III-B): edges, metric update, all-pairs distances."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra, shortest_path

from .ellipsoid import Ellipsoid
from .errors import PlanningError
from .intersection import arc_length_many, intersect_many
from .mpc_levels import MPC_EDGE_LEVEL

FloatArray = NDArray[np.float64]
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Edge:
    """Ellipsoids i < j intersect at ``point``; ``weight`` is d-hat after the metric update."""

    i: int
    j: int
    weight: float
    point: FloatArray


@dataclass(frozen=True)
class ConnectivityReport:
    components: list[list[int]]

    @property
    def connected(self) -> bool:
        return len(self.components) <= 1

    def warning(self) -> str | None:
        """One line naming the regions cut off from the largest component, or None."""
        if self.connected:
            return None
        main = max(self.components, key=len)
        cut = [c for c in self.components if c is not main]
        names = "; ".join(f"{len(c)} ellipsoid(s) {c[:8]}{'...' if len(c) > 8 else ''}" for c in cut)
        return f"free space is split into {len(self.components)} components; cut off from the rest: {names}"


@dataclass(eq=False)
class EllipsoidGraph:
    """Vertices = ellipsoids, edges = intersecting pairs; ``dist`` = all-pairs shortest path."""

    ellipsoids: list[Ellipsoid]
    edges: list[Edge]
    unusable_edges: int = 0  # touching pairs dropped because their overlap does not survive the MPC tightening
    dist: FloatArray = field(init=False)
    _pred: NDArray[np.int32] = field(init=False, repr=False)
    _edge_index: dict[tuple[int, int], Edge] = field(init=False, repr=False)
    _neighbors: list[list[int]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = len(self.ellipsoids)
        self._edge_index = {(e.i, e.j): e for e in self.edges}
        self._neighbors = [[] for _ in range(n)]
        for e in self.edges:
            self._neighbors[e.i].append(e.j)
            self._neighbors[e.j].append(e.i)
        self.dist, self._pred = shortest_path(self.weight_matrix(), method="D", directed=False,
                                              return_predecessors=True)

    @classmethod
    def from_edges(cls, ellipsoids: list[Ellipsoid], edges: list[Edge]) -> EllipsoidGraph:
        return cls(list(ellipsoids), sorted(edges, key=lambda e: (e.i, e.j)))

    @property
    def size(self) -> int:
        return len(self.ellipsoids)

    def weight_matrix(self) -> csr_matrix:
        return _weight_matrix(len(self.ellipsoids), self.edges)

    def neighbors(self, i: int) -> list[int]:
        return self._neighbors[i]

    def has_edge(self, i: int, j: int) -> bool:
        return (min(i, j), max(i, j)) in self._edge_index

    def edge_point(self, i: int, j: int) -> FloatArray:
        return self._edge_index[(min(i, j), max(i, j))].point

    def path(self, i: int, j: int) -> list[int]:
        """Ellipsoid indices of a shortest path from i to j (PlanningError if unreachable)."""
        if not np.isfinite(self.dist[i, j]):
            raise PlanningError(f"ellipsoid {j} is unreachable from ellipsoid {i} (separate components)")
        out = [j]
        while out[-1] != i:
            out.append(int(self._pred[i, out[-1]]))
        return out[::-1]

    def components(self) -> list[list[int]]:
        count, labels = connected_components(self.weight_matrix(), directed=False)
        return [np.flatnonzero(labels == c).tolist() for c in range(count)]

    def connectivity_report(self) -> ConnectivityReport:
        return ConnectivityReport(self.components())


def _weight_matrix(n: int, edges: list[Edge]) -> csr_matrix:
    """Sparse upper-triangular weights of ``edges`` on n vertices."""
    if not edges:
        return csr_matrix((n, n))
    rows = np.array([e.i for e in edges])
    cols = np.array([e.j for e in edges])
    # zero-length edges (coincident centres) would vanish from a sparse matrix
    w = np.maximum(np.array([e.weight for e in edges]), 1e-12)
    return csr_matrix((w, (rows, cols)), shape=(n, n))


def candidate_pairs(ellipsoids: list[Ellipsoid]) -> list[tuple[int, int]]:
    """Pairs whose bounding balls overlap (a cheap necessary condition for intersection)."""
    if len(ellipsoids) < 2:
        return []
    centers = np.stack([e.center for e in ellipsoids])
    radii = np.array([e.principal_axes()[0].max() for e in ellipsoids])
    gap = np.linalg.norm(centers[:, None] - centers[None], axis=2) - radii[:, None] - radii[None]
    i, j = np.nonzero(np.triu(gap <= 1e-9, k=1))
    return list(zip(i.tolist(), j.tolist()))


def tightened(ellipsoid: Ellipsoid, level: float) -> Ellipsoid:
    """The sub-level set {x | level_E(x) <= level} as an ellipsoid."""
    return Ellipsoid(ellipsoid.center, ellipsoid.shape / level)


def _pair_status(
    ellipsoids: list[Ellipsoid], pairs: list[tuple[int, int]], edge_level: float
) -> tuple[list[bool], dict[tuple[int, int], FloatArray]]:
    """Per pair: intersects at level 1; and the common point of the pairs that still intersect at ``edge_level``."""
    touches = [h.intersects for h in intersect_many([(ellipsoids[i], ellipsoids[j]) for i, j in pairs])]
    touching = [p for p, t in zip(pairs, touches) if t]
    tight = intersect_many([(tightened(ellipsoids[i], edge_level), tightened(ellipsoids[j], edge_level))
                            for i, j in touching])
    return touches, {p: h.point for p, h in zip(touching, tight) if h.intersects}


def usable_pairs(
    ellipsoids: list[Ellipsoid], pairs: list[tuple[int, int]], edge_level: float = MPC_EDGE_LEVEL
) -> tuple[list[tuple[tuple[int, int], FloatArray]], int]:
    """(pairs whose ``edge_level`` sub-level sets intersect, with a common point; how many more only touch).

    A pair that intersects at level 1 but not at ``edge_level`` gives an edge
    the MPC (which bounds levels by ``MPC_EDGE_LEVEL``) could never cross.
    """
    touches, points = _pair_status(ellipsoids, pairs, edge_level)
    kept = [(p, points[p]) for p in pairs if p in points]
    return kept, sum(touches) - len(kept)


# (id(A), id(B), edge level) -> (A, B, touches, common point or None, arc length): results of `build_graph`
# per ellipsoid pair, reusable while the objects live (the entry holds them, so the ids stay theirs)
PairMemo = dict[tuple[int, int, float], tuple[Ellipsoid, Ellipsoid, bool, "FloatArray | None", float]]


def _edges_of(ellipsoids: list[Ellipsoid], pairs: list[tuple[int, int]], edge_level: float,
              memo: PairMemo) -> tuple[list[tuple[int, int, FloatArray, float]], int]:
    """(i, j, common point, arc length) of the usable pairs and the count of touching-only ones; only pairs
    not in ``memo`` are computed (and added)."""
    key = lambda i, j: (id(ellipsoids[i]), id(ellipsoids[j]), edge_level)  # noqa: E731
    new = [p for p in pairs if key(*p) not in memo]
    touches, points = _pair_status(ellipsoids, new, edge_level)
    usable = [p for p in new if p in points]
    lengths = dict(zip(usable, arc_length_many([(ellipsoids[i], ellipsoids[j]) for i, j in usable]).tolist()))
    for p, t in zip(new, touches):
        memo[key(*p)] = (ellipsoids[p[0]], ellipsoids[p[1]], t, points.get(p), lengths.get(p, 0.0))
    out, unusable = [], 0
    for i, j in pairs:
        _, _, t, point, w = memo[key(i, j)]
        if point is not None:
            out.append((i, j, point, w))
        elif t:
            unusable += 1
    return out, unusable

def build_graph(ellipsoids: list[Ellipsoid], edge_level: float = MPC_EDGE_LEVEL, warn: bool = True,
                memo: PairMemo | None = None) -> EllipsoidGraph:
    """Edges by bisection, weights d-hat = arc length of m_lambda, then the metric update.

    Only pairs that still overlap when both are tightened to ``edge_level``
    (the MPC's constraint level) become edges; the edge point is a common
    point of the tightened pair.  The metric update replaces each edge weight
    by the lowest-weight path between its endpoints in the original graph,
    so weights obey the triangle inequality (paper Sec. III-B).  ``memo``: pair results kept across
    calls on growing ellipsoid lists (`connectivity.connect`'s rounds).
    """
    kept, unusable = _edges_of(ellipsoids, candidate_pairs(ellipsoids), edge_level, {} if memo is None else memo)
    raw = [Edge(i, j, float(w), point) for i, j, point, w in kept]
    # The metric update needs raw shortest paths only between the ends of an edge, no longer than that edge:
    # a Dijkstra bounded by the longest edge (the same relaxations, so the same sums, as a full search).  The
    # one all-pairs search is the metric graph's own, the one a receiver of the graph repeats (map codec).
    limit = max((e.weight for e in raw), default=0.0) * (1.0 + 1e-9)
    near = dijkstra(_weight_matrix(len(ellipsoids), raw), directed=False, limit=limit)
    metric = [Edge(e.i, e.j, float(min(e.weight, near[e.i, e.j])), e.point) for e in raw]
    result = EllipsoidGraph(list(ellipsoids), metric, unusable)
    warning = result.connectivity_report().warning() if warn else None
    if warning:
        log.warning(warning)
    return result
