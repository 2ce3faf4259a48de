"""Matplotlib drawing of maps, ellipsoids and graph edges (like the paper's Fig. 2).

Every ``draw_*`` function takes an ``ax`` (a 2D Axes, or a 3D Axes from
``projection="3d"``) so figures compose: the scorer draws trajectories on top
of the same map.  ``save_map_figure`` builds a whole PNG with the Agg backend
(no pyplot state, safe in any process).  No ROS imports.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .ellipsoid import Ellipsoid
from .obstacle_map import FloatArray, ObstacleMap

OBSTACLE_COLOR = "#6a3d9a"  # purple, as in the paper's figures
ELLIPSOID_COLOR = "#1f78b4"  # blue
EDGE_COLOR = "#e31a1c"
BOUNDS_COLOR = "#333333"
# colours of the graph components after the largest (which keeps ELLIPSOID_COLOR), cycled
COMPONENT_COLORS = ("#ff7f00", "#33a02c", "#e7298a", "#b15928", "#a6cee3", "#fb9a99", "#b2df8a", "#cab2d6")


def component_colors(graph: Any) -> list[str]:
    """A colour per ellipsoid: the largest graph component blue, every other component its own colour,
    so a cut-off region shows at a glance."""
    colors = [ELLIPSOID_COLOR] * len(graph.ellipsoids)
    comps = sorted(graph.components(), key=len, reverse=True)
    for k, comp in enumerate(comps[1:]):
        for j in comp:
            colors[j] = COMPONENT_COLORS[k % len(COMPONENT_COLORS)]
    return colors


def _is_3d(ax: Any) -> bool:
    return getattr(ax, "name", "") == "3d"


def project_ellipsoid(ellipsoid: Ellipsoid, axes: Sequence[int] = (0, 1)) -> Ellipsoid:
    """The shadow of an ellipsoid on the coordinate plane ``axes`` (itself an ellipsoid).

    {m + C u : ||u|| <= 1} projects to {P m + P C u}, whose shape matrix is
    (P M^-1 P^T)^-1: the inverse of the selected block of M^-1.
    """
    idx = list(axes)
    cov = np.linalg.inv(ellipsoid.shape)[np.ix_(idx, idx)]
    return Ellipsoid(ellipsoid.center[idx], np.linalg.inv(cov))


def ellipse_outline(ellipsoid: Ellipsoid, samples: int = 64) -> FloatArray:
    """(samples, 2) points on the boundary of a 2D ellipse (closed: first == last)."""
    t = np.linspace(0.0, 2.0 * np.pi, samples)
    circle = np.stack([np.cos(t), np.sin(t)], axis=1)
    return ellipsoid.center + circle @ ellipsoid.affine_matrix().T


def draw_bounds(ax: Any, obstacle_map: ObstacleMap, **style: Any) -> None:
    """The outline of the map's bounds (2D: rectangle; 3D: box edges)."""
    b = obstacle_map.bounds
    kw = {"color": BOUNDS_COLOR, "linewidth": 1.0, **style}
    if _is_3d(ax):
        for k in range(3):
            others = [j for j in range(3) if j != k]
            for u in b[others[0]]:
                for v in b[others[1]]:
                    seg = np.zeros((2, 3))
                    seg[:, k] = b[k]
                    seg[:, others[0]] = u
                    seg[:, others[1]] = v
                    ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], **kw)
        ax.set_xlim(*b[0])
        ax.set_ylim(*b[1])
        ax.set_zlim(*b[2])
        return
    xs = [b[0, 0], b[0, 1], b[0, 1], b[0, 0], b[0, 0]]
    ys = [b[1, 0], b[1, 0], b[1, 1], b[1, 1], b[1, 0]]
    ax.plot(xs, ys, **kw)
    margin = 0.02 * float(np.max(b[:, 1] - b[:, 0]))
    ax.set_xlim(b[0, 0] - margin, b[0, 1] + margin)
    ax.set_ylim(b[1, 0] - margin, b[1, 1] + margin)
    ax.set_aspect("equal")


def draw_obstacles(ax: Any, obstacle_map: ObstacleMap, show_pieces: bool = False, **style: Any) -> None:
    """Obstacles in purple, and the bounds.

    2D: the (inflated) obstacle polygons, holes included; ``show_pieces``
    also outlines the convex pieces the decomposition uses.  On a 2D axes a
    3D map is drawn as its x-y shadow; on a 3D axes, faces of every piece.
    """
    kw = {"facecolor": OBSTACLE_COLOR, "edgecolor": OBSTACLE_COLOR, "alpha": 0.85, "linewidth": 0.5, **style}
    if _is_3d(ax):
        _draw_polyhedra(ax, obstacle_map, kw)
    elif obstacle_map.dim == 2:
        _draw_polygons_2d(ax, obstacle_map, kw, show_pieces)
    else:
        _draw_polyhedra_shadow(ax, obstacle_map, kw)
    draw_bounds(ax, obstacle_map)


def _draw_polygons_2d(ax: Any, obstacle_map: ObstacleMap, kw: dict, show_pieces: bool) -> None:
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    patches = []
    geoms = obstacle_map.obstacle_polygons or ()
    if geoms:
        import shapely

        for polygon in geoms:
            # holes clockwise, so matplotlib's nonzero fill rule leaves them empty
            polygon = shapely.orient_polygons(polygon)
            rings = [np.asarray(polygon.exterior.coords)] + [np.asarray(r.coords) for r in polygon.interiors]
            verts = np.concatenate(rings)
            codes = np.concatenate(
                [[MplPath.MOVETO] + [MplPath.LINETO] * (len(r) - 2) + [MplPath.CLOSEPOLY] for r in rings]
            )
            patches.append(PathPatch(MplPath(verts, codes)))
    else:
        for piece in obstacle_map.convex_obstacles:
            ring = np.vstack([piece, piece[:1]])
            ring_codes = [MplPath.MOVETO] + [MplPath.LINETO] * (len(piece) - 1) + [MplPath.CLOSEPOLY]
            patches.append(PathPatch(MplPath(ring, ring_codes)))
    ax.add_collection(PatchCollection(patches, match_original=False, **{"zorder": 2, **kw}))
    if show_pieces:
        rings = [np.vstack([p, p[:1]]) for p in obstacle_map.convex_obstacles]
        ax.add_collection(LineCollection(rings, colors="white", linewidths=0.4, alpha=0.8, zorder=2.1))


def _hull_faces(vertices: FloatArray) -> list[FloatArray]:
    from scipy.spatial import ConvexHull

    hull = ConvexHull(vertices)
    return [vertices[s] for s in hull.simplices]


def _draw_polyhedra(ax: Any, obstacle_map: ObstacleMap, kw: dict) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    faces = [f for piece in obstacle_map.convex_obstacles for f in _hull_faces(piece)]
    if faces:
        style = {**kw, "linewidth": 0.0}
        ax.add_collection3d(Poly3DCollection(faces, **style))


def _draw_polyhedra_shadow(ax: Any, obstacle_map: ObstacleMap, kw: dict) -> None:
    from matplotlib.collections import PolyCollection
    from scipy.spatial import ConvexHull

    shadows = []
    for piece in obstacle_map.convex_obstacles:
        xy = piece[:, :2]
        shadows.append(xy[ConvexHull(xy).vertices])
    if shadows:
        ax.add_collection(PolyCollection(shadows, **{"zorder": 2, **kw, "alpha": 0.45}))


def draw_ellipsoids(ax: Any, ellipsoids: Sequence[Ellipsoid], colors: Sequence[str] | None = None,
                    **style: Any) -> None:
    """Ellipsoids as translucent ellipses (2D; a 3D set on a 2D axes as x-y shadows) or 3D wireframes;
    blue, or ``colors`` (one per ellipsoid, 2D axes)."""
    if not ellipsoids:
        return
    if _is_3d(ax):
        kw = {"color": ELLIPSOID_COLOR, "linewidth": 0.4, "alpha": 0.5, **style}
        for e in ellipsoids:
            x, y, z = _ellipsoid_surface(e)
            ax.plot_wireframe(x, y, z, rstride=2, cstride=2, **kw)
        return
    from matplotlib.collections import PolyCollection

    flat = [e if e.dim == 2 else project_ellipsoid(e) for e in ellipsoids]
    fill = list(colors) if colors is not None else ELLIPSOID_COLOR
    kw = {"facecolor": fill, "edgecolor": fill, "alpha": 0.18, "linewidth": 0.6}
    kw.update(style)
    ax.add_collection(PolyCollection([ellipse_outline(e) for e in flat], **{"zorder": 3, **kw}))


def _ellipsoid_surface(ellipsoid: Ellipsoid, samples: int = 17) -> tuple[FloatArray, FloatArray, FloatArray]:
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, samples), np.linspace(0, np.pi, samples))
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    pts = ellipsoid.center + sphere @ ellipsoid.affine_matrix().T
    return pts[..., 0], pts[..., 1], pts[..., 2]


def graph_edge_polylines(graph: Any) -> list[FloatArray]:
    """Per edge (i, j, point): the polyline centre_i -> point -> centre_j, shape (3, dim)."""
    centers = [e.center for e in graph.ellipsoids]
    lines = []
    for e in graph.edges:
        lines.append(np.stack([centers[e.i], np.asarray(e.point, dtype=np.float64), centers[e.j]]))
    return lines


def draw_graph_edges(ax: Any, graph: Any, **style: Any) -> None:
    """Graph edges as lines from each ellipsoid centre through the edge's intersection point."""
    lines = graph_edge_polylines(graph)
    if not lines:
        return
    kw = {"colors": EDGE_COLOR, "linewidths": 0.45, "alpha": 0.7, **style}
    if _is_3d(ax):
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        ax.add_collection3d(Line3DCollection(lines, **kw))
        return
    from matplotlib.collections import LineCollection

    ax.add_collection(LineCollection([line[:, :2] for line in lines], **{"zorder": 4, **kw}))
    centers = np.stack([e.center[:2] for e in graph.ellipsoids])
    ax.scatter(centers[:, 0], centers[:, 1], s=3, c=kw["colors"], zorder=kw.get("zorder", 4) + 0.1, linewidths=0)


def save_map_figure(
    path: str | Path,
    obstacle_map: ObstacleMap,
    ellipsoids: Sequence[Ellipsoid] | None = None,
    graph: Any = None,
    title: str | None = None,
    dpi: int = 150,
) -> Path:
    """Write a PNG of the map, its ellipsoids and graph edges; 3D maps get a 3D view and an x-y shadow.
    With a graph, each graph component has its own colour (`component_colors`).

    ``ellipsoids`` default to ``graph.ellipsoids`` when a graph is given.
    Returns the written path (parent directories are created).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if ellipsoids is None and graph is not None:
        ellipsoids = graph.ellipsoids
    ellipsoids = list(ellipsoids or [])
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    if obstacle_map.dim == 2:
        fig = Figure(figsize=(7, 7 * _aspect(obstacle_map)))
        axes = [fig.add_subplot(1, 1, 1)]
    else:
        fig = Figure(figsize=(13, 6))
        axes = [fig.add_subplot(1, 2, 1, projection="3d"), fig.add_subplot(1, 2, 2)]
        axes[1].set_title("x-y shadow", fontsize=9)
    FigureCanvasAgg(fig)
    # 3D: many overlapping wireframes/shadows hide everything; draw them faint and the obstacles on top
    faint = {} if obstacle_map.dim == 2 else {"alpha": 0.06}
    for ax in axes:
        if _is_3d(ax):
            draw_ellipsoids(ax, ellipsoids, alpha=0.12, linewidth=0.3)
            if graph is not None:
                draw_graph_edges(ax, graph, alpha=0.35)
            draw_obstacles(ax, obstacle_map, alpha=0.8)
        else:
            colors = component_colors(graph) if graph is not None and graph.ellipsoids == ellipsoids else None
            draw_ellipsoids(ax, ellipsoids, colors, **faint)
            if graph is not None:
                draw_graph_edges(ax, graph, **({} if obstacle_map.dim == 2 else {"alpha": 0.35}))
            draw_obstacles(ax, obstacle_map, zorder=5)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        if _is_3d(ax):
            ax.set_zlabel("z [m]")  # type: ignore[attr-defined]
    heading = title if title is not None else obstacle_map.name
    fig.suptitle(heading)
    fig.tight_layout()
    fig.savefig(out, dpi=dpi)
    return out


def _aspect(obstacle_map: ObstacleMap) -> float:
    span = obstacle_map.bounds[:, 1] - obstacle_map.bounds[:, 0]
    return float(np.clip(span[1] / span[0], 0.4, 1.6))
