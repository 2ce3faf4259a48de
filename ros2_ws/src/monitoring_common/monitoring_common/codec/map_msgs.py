"""/map/obstacles, /map/ellipsoids, /map/graph <-> ObstacleMap, ellipsoids, EllipsoidGraph.

Lossless: decode(encode(x)) reproduces every float64 exactly.
* Ellipsoids: SPHERE markers for viewers (pose = centre + principal axes,
  scale = full axis lengths) that also carry the exact shape matrix M, row by
  row, in ``points`` (viewers ignore ``points`` on a SPHERE).
* Obstacles: marker ns "bounds" (points = min and max corner; ``text`` = YAML
  with name and robot_radius), then one marker per convex piece: LINE_STRIP
  (closed, ns "obstacle_2d") or TRIANGLE_LIST of the hull (ns "obstacle_3d").
* Graph: Float64MultiArray with a row per edge [i, j, weight, p_x, p_y(, p_z)];
  layout dim 0 = "edges", dim 1 = the column names.
"""

from __future__ import annotations

import numpy as np
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Quaternion
from std_msgs.msg import ColorRGBA, Float64MultiArray, MultiArrayDimension, MultiArrayLayout
from visualization_msgs.msg import Marker, MarkerArray

from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.errors import MessageError
from ellipsoid_map.free_space import FreeSpace
from ellipsoid_map.graph import Edge, EllipsoidGraph
from ellipsoid_map.obstacle_map import ObstacleMap

FRAME_ID = "map"
NS_BOUNDS = "bounds"
NS_OBSTACLE_2D, NS_OBSTACLE_3D = "obstacle_2d", "obstacle_3d"
NS_ELLIPSOID_2D, NS_ELLIPSOID_3D = "ellipsoid_2d", "ellipsoid_3d"
FLAT_THICKNESS_M = 0.02  # display thickness of 2D shapes


def _point(v: np.ndarray) -> Point:
    return Point(x=float(v[0]), y=float(v[1]), z=float(v[2]) if v.size > 2 else 0.0)


def _xyz(points: list[Point], dim: int) -> np.ndarray:
    arr = np.array([[p.x, p.y, p.z] for p in points], dtype=np.float64).reshape(-1, 3)
    return arr[:, :dim]


def rotation_to_quaternion(rot: np.ndarray) -> Quaternion:
    """Unit quaternion of a proper rotation matrix (2x2 is embedded as a z-rotation)."""
    r = np.eye(3)
    r[: rot.shape[0], : rot.shape[1]] = rot
    w = np.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2.0
    x = np.copysign(np.sqrt(max(0.0, 1.0 + r[0, 0] - r[1, 1] - r[2, 2])) / 2.0, r[2, 1] - r[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1.0 - r[0, 0] + r[1, 1] - r[2, 2])) / 2.0, r[0, 2] - r[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1.0 - r[0, 0] - r[1, 1] + r[2, 2])) / 2.0, r[1, 0] - r[0, 1])
    return Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))


def _marker(ns: str, marker_id: int, marker_type: int, stamp: Time) -> Marker:
    m = Marker()
    m.header.frame_id = FRAME_ID
    m.header.stamp = stamp
    m.ns = ns
    m.id = marker_id
    m.type = marker_type
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    return m


# --------------------------------------------------------------------- ellipsoids


def encode_ellipsoids(ellipsoids: list[Ellipsoid], stamp: Time | None = None) -> MarkerArray:
    stamp = stamp or Time()
    out = MarkerArray()
    for k, e in enumerate(ellipsoids):
        flat = e.dim == 2
        m = _marker(NS_ELLIPSOID_2D if flat else NS_ELLIPSOID_3D, k, Marker.SPHERE, stamp)
        semi, rot = e.principal_axes()
        m.pose.position = _point(e.center)
        m.pose.orientation = rotation_to_quaternion(rot)
        m.scale.x = float(2 * semi[0])
        m.scale.y = float(2 * semi[1])
        m.scale.z = FLAT_THICKNESS_M if flat else float(2 * semi[2])
        m.color = ColorRGBA(r=0.2, g=0.4, b=0.9, a=0.25)
        m.points = [_point(row) for row in e.shape]
        out.markers.append(m)
    return out


def decode_ellipsoids(msg: MarkerArray) -> list[Ellipsoid]:
    found: dict[int, Ellipsoid] = {}
    for m in msg.markers:
        if m.ns not in (NS_ELLIPSOID_2D, NS_ELLIPSOID_3D):
            continue
        dim = 2 if m.ns == NS_ELLIPSOID_2D else 3
        if len(m.points) != dim:
            raise MessageError(f"/map/ellipsoids marker {m.id}: expected {dim} shape rows in points")
        center = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z][:dim])
        found[m.id] = Ellipsoid(center, _xyz(m.points, dim))
    if sorted(found) != list(range(len(found))):
        raise MessageError("/map/ellipsoids: marker ids are not 0..n-1")
    return [found[k] for k in range(len(found))]


# ---------------------------------------------------------------------- obstacles


def encode_obstacles(obstacle_map: ObstacleMap, stamp: Time | None = None) -> MarkerArray:
    from scipy.spatial import ConvexHull

    stamp = stamp or Time()
    out = MarkerArray()
    b = _marker(NS_BOUNDS, 0, Marker.LINE_LIST, stamp)
    b.points = [_point(obstacle_map.bounds[:, 0]), _point(obstacle_map.bounds[:, 1])]
    b.text = yaml.safe_dump(
        {"name": obstacle_map.name, "robot_radius": float(obstacle_map.robot_radius), "dim": obstacle_map.dim}
    )
    b.scale.x = 0.05
    b.color = ColorRGBA(r=0.0, g=0.0, b=0.0, a=1.0)
    out.markers.append(b)
    for k, piece in enumerate(obstacle_map.convex_obstacles):
        if obstacle_map.dim == 2:
            m = _marker(NS_OBSTACLE_2D, k, Marker.LINE_STRIP, stamp)
            m.points = [_point(v) for v in piece] + [_point(piece[0])]
            m.scale.x = 0.05
        else:
            m = _marker(NS_OBSTACLE_3D, k, Marker.TRIANGLE_LIST, stamp)
            hull = ConvexHull(piece)
            m.points = [_point(piece[i]) for tri in hull.simplices for i in tri]
            m.scale.x = m.scale.y = m.scale.z = 1.0
        m.color = ColorRGBA(r=0.45, g=0.2, b=0.6, a=0.9)
        out.markers.append(m)
    return out


def decode_obstacles(msg: MarkerArray) -> ObstacleMap:
    bounds_markers = [m for m in msg.markers if m.ns == NS_BOUNDS]
    if len(bounds_markers) != 1 or len(bounds_markers[0].points) != 2:
        raise MessageError("/map/obstacles: missing the 'bounds' marker")
    info = yaml.safe_load(bounds_markers[0].text) or {}
    dim = int(info.get("dim", 2))
    corners = _xyz(bounds_markers[0].points, dim)
    pieces: dict[int, np.ndarray] = {}
    for m in msg.markers:
        if m.ns == NS_OBSTACLE_2D:
            pieces[m.id] = _xyz(m.points, 2)[:-1]  # drop the closing point
        elif m.ns == NS_OBSTACLE_3D:
            pieces[m.id] = np.unique(_xyz(m.points, 3), axis=0)
    return ObstacleMap(
        name=str(info.get("name", "map")),
        bounds=corners.T,
        convex_obstacles=tuple(pieces[k] for k in sorted(pieces)),
        robot_radius=float(info.get("robot_radius", 0.0)),
    )


# -------------------------------------------------------------------------- graph


def graph_columns(dim: int) -> list[str]:
    return ["i", "j", "weight", "p_x", "p_y"] + (["p_z"] if dim == 3 else [])


def encode_graph(graph: EllipsoidGraph) -> Float64MultiArray:
    dim = graph.ellipsoids[0].dim if graph.ellipsoids else 2
    cols = graph_columns(dim)
    rows = [[float(e.i), float(e.j), float(e.weight), *map(float, e.point)] for e in graph.edges]
    msg = Float64MultiArray()
    msg.layout = MultiArrayLayout(
        dim=[
            MultiArrayDimension(label="edges", size=len(rows), stride=len(rows) * len(cols)),
            MultiArrayDimension(label=",".join(cols), size=len(cols), stride=len(cols)),
        ],
        data_offset=0,
    )
    msg.data = [v for row in rows for v in row]
    return msg


def decode_graph(msg: Float64MultiArray, ellipsoids: list[Ellipsoid]) -> EllipsoidGraph:
    if len(msg.layout.dim) != 2:
        raise MessageError("/map/graph: layout must have 2 dimensions (edges, columns)")
    ncols = int(msg.layout.dim[1].size)
    data = np.asarray(msg.data, dtype=np.float64)
    if ncols < 5 or data.size % ncols:
        raise MessageError(f"/map/graph: {data.size} values do not fill rows of {ncols}")
    table = data.reshape(-1, ncols)
    edges = [Edge(int(r[0]), int(r[1]), float(r[2]), r[3:].copy()) for r in table]
    return EllipsoidGraph.from_edges(ellipsoids, edges)


def decode_free_space(
    obstacles: MarkerArray, ellipsoids: MarkerArray, graph: Float64MultiArray
) -> FreeSpace:
    ells = decode_ellipsoids(ellipsoids)
    return FreeSpace.from_graph(decode_obstacles(obstacles), decode_graph(graph, ells))
