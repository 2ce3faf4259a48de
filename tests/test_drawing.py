"""Drawing: obstacles, ellipsoids and graph edges land where they should; PNGs are written (2D and 3D)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from PIL import Image

from ellipsoid_map.drawing import (
    ELLIPSOID_COLOR,
    OBSTACLE_COLOR,
    draw_ellipsoids,
    draw_graph_edges,
    draw_obstacles,
    ellipse_outline,
    graph_edge_polylines,
    project_ellipsoid,
    save_map_figure,
)
from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.graph import Edge, EllipsoidGraph
from ellipsoid_map.map_loading import load_map

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data" / "maps"
SCRIPT = REPO / "scripts" / "draw_map.py"


def render(draw) -> tuple[object, np.ndarray]:  # noqa: ANN001 - a callable taking ax
    fig = Figure(figsize=(5, 4), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    draw(ax)
    canvas.draw()
    return ax, np.asarray(canvas.buffer_rgba())[..., :3].astype(float) / 255.0


def pixel(ax, image: np.ndarray, xy) -> np.ndarray:  # noqa: ANN001
    x, y = ax.transData.transform(xy)
    return image[int(round(image.shape[0] - y)), int(round(x))]


def hue_close(rgb: np.ndarray, color: str, alpha: float) -> bool:
    """rgb equals ``color`` blended with ``alpha`` over white (within rounding)."""
    expected = alpha * np.asarray(to_rgb(color)) + (1 - alpha)
    return bool(np.all(np.abs(rgb - expected) < 0.04))


WHITE = np.ones(3)


def test_obstacles_are_purple_where_the_map_has_obstacles() -> None:
    m = load_map(DATA / "overlap.yaml")
    ax, image = render(lambda ax: draw_obstacles(ax, m))
    for xy in ([1.5, 5.0], [4.6, 1.8], [7.5, 4.5], [7.5, 6.4]):  # L arm, L/U overlap, U arm, triangle
        assert hue_close(pixel(ax, image, xy), OBSTACLE_COLOR, 0.85), xy
    for xy in ([6.0, 4.0], [3.0, 4.0], [9.5, 1.0]):
        assert np.allclose(pixel(ax, image, xy), WHITE), xy
    assert ax.get_xlim()[0] < 0 < 10 < ax.get_xlim()[1]


def test_obstacle_holes_stay_white() -> None:
    import shapely

    from ellipsoid_map.map_loading import convex_pieces
    from ellipsoid_map.obstacle_map import ObstacleMap

    # both rings counter-clockwise on purpose: drawing must not depend on the hole's orientation
    holed = shapely.Polygon([[2, 2], [8, 2], [8, 8], [2, 8]], holes=[[[4, 4], [6, 4], [6, 6], [4, 6]]])
    m = ObstacleMap("holed", [[0, 10], [0, 10]], tuple(convex_pieces(holed)), 0.0, (holed,), "")
    ax, image = render(lambda ax: draw_obstacles(ax, m))
    assert np.allclose(pixel(ax, image, [5, 5]), WHITE)
    assert hue_close(pixel(ax, image, [3, 5]), OBSTACLE_COLOR, 0.85)


def test_ellipses_are_drawn_with_their_axes() -> None:
    rot = np.array([[np.cos(0.5), -np.sin(0.5)], [np.sin(0.5), np.cos(0.5)]])
    e = Ellipsoid.from_axes([5.0, 4.0], [0.5, 2.0], rot)  # long axis along rot[:, 1]
    def draw(ax) -> None:  # noqa: ANN001
        ax.set_xlim(0, 10)
        ax.set_ylim(0, 8)
        ax.set_aspect("equal")
        draw_ellipsoids(ax, [e])

    ax, image = render(draw)
    long_axis, short_axis = rot[:, 1], rot[:, 0]
    for inside in (e.center, e.center + 1.7 * long_axis, e.center - 0.35 * short_axis):
        assert hue_close(pixel(ax, image, inside), ELLIPSOID_COLOR, 0.18), inside
    for outside in (e.center + 2.3 * long_axis, e.center + 0.75 * short_axis):
        assert np.allclose(pixel(ax, image, outside), WHITE), outside


def test_ellipse_outline_lies_on_the_boundary() -> None:
    e = Ellipsoid([1.0, -2.0], np.array([[2.0, 0.7], [0.7, 0.5]]))
    ring = ellipse_outline(e, samples=50)
    assert ring.shape == (50, 2) and np.allclose(ring[0], ring[-1])
    assert np.allclose(e.level(ring), 1.0)


def random_spd(values: list[float], angles: list[float]) -> np.ndarray:
    a, b, c = angles
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rx = np.array([[1, 0, 0], [0, np.cos(c), -np.sin(c)], [0, np.sin(c), np.cos(c)]])
    r = rz @ ry @ rx
    return r @ np.diag(values) @ r.T


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(0.05, 20.0), min_size=3, max_size=3),
    st.lists(st.floats(-np.pi, np.pi), min_size=3, max_size=3),
    st.floats(0, 2 * np.pi),
)
def test_projected_ellipsoid_is_the_exact_shadow(
    values: list[float], angles: list[float], phi: float
) -> None:
    """Support function of the shadow = support function of the 3D ellipsoid for in-plane directions."""
    e = Ellipsoid(np.array([1.0, 2.0, 3.0]), random_spd(values, angles))
    shadow = project_ellipsoid(e, (0, 1))
    u2 = np.array([np.cos(phi), np.sin(phi)])
    u3 = np.array([u2[0], u2[1], 0.0])
    support_3d = u3 @ e.center + np.sqrt(u3 @ np.linalg.inv(e.shape) @ u3)
    support_2d = u2 @ shadow.center + np.sqrt(u2 @ np.linalg.inv(shadow.shape) @ u2)
    assert support_2d == pytest.approx(support_3d, rel=1e-9, abs=1e-9)


def two_ellipse_graph() -> EllipsoidGraph:
    a = Ellipsoid.from_axes([3.0, 4.0], [1.5, 1.0])
    b = Ellipsoid.from_axes([5.5, 4.0], [1.5, 1.0])
    return EllipsoidGraph.from_edges([a, b], [Edge(0, 1, 2.5, np.array([4.25, 4.2]))])


def test_graph_edges_run_from_centre_through_the_edge_point() -> None:
    graph = two_ellipse_graph()
    (line,) = graph_edge_polylines(graph)
    assert np.allclose(line, [[3.0, 4.0], [4.25, 4.2], [5.5, 4.0]])
    fig = Figure()
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    draw_graph_edges(ax, graph)
    (collection,) = ax.collections[:1]
    (segments,) = collection.get_segments()
    assert np.allclose(segments, line)


def test_save_map_figure_2d_png(tmp_path: Path) -> None:
    m = load_map(DATA / "overlap.yaml")
    path = tmp_path / "sub" / "map.png"
    out = save_map_figure(path, m, graph=two_ellipse_graph(), title="overlap test", dpi=80)
    assert out == path
    image = np.asarray(Image.open(out).convert("RGB")).astype(float) / 255.0
    assert image.shape[1] == 7 * 80
    purple = np.all(np.abs(image - (0.85 * np.asarray(to_rgb(OBSTACLE_COLOR)) + 0.15)) < 0.04, axis=2)
    blue = np.all(np.abs(image - (0.18 * np.asarray(to_rgb(ELLIPSOID_COLOR)) + 0.82)) < 0.04, axis=2)
    assert purple.sum() > 1000 and blue.sum() > 200  # obstacles and the (graph's) ellipsoids are drawn


def test_save_map_figure_3d_png(tmp_path: Path) -> None:
    m = load_map("box3d")
    a = Ellipsoid.from_axes([5.0, 5.0, 5.0], [1.5, 1.0, 0.8])
    b = Ellipsoid.from_axes([5.0, 7.0, 8.0], [1.0, 1.0, 1.0])
    graph = EllipsoidGraph.from_edges([a, b], [Edge(0, 1, 2.0, np.array([5.0, 5.8, 6.0]))])
    out = save_map_figure(tmp_path / "box3d.png", m, graph=graph, dpi=60)
    with Image.open(out) as im:
        assert im.size == (13 * 60, 6 * 60)


def test_save_map_figure_of_the_depot_without_ellipsoids(tmp_path: Path) -> None:
    out = save_map_figure(tmp_path / "depot.png", load_map("depot"), dpi=60)
    with Image.open(out) as im:
        assert im.size[0] == 7 * 60


@pytest.mark.slow
@pytest.mark.parametrize("name", ["jagged", "spiral"])
def test_draw_map_script_end_to_end(tmp_path: Path, name: str) -> None:
    out = tmp_path / f"{name}.png"
    proc = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "draw_map.py"), name, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert out.exists() and f"{name}: " in proc.stdout and " ellipsoids, " in proc.stdout


def test_draw_map_script_obstacles_only(tmp_path: Path) -> None:
    out = tmp_path / "overlap.png"
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), str(DATA / "overlap.yaml"), "--obstacles-only", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert out.exists()
    # obstacle area: L 8 + U 9 - their overlap 0.5 + triangle 2.25 = 18.75 of 80 m^2 -> free 0.766
    expected = rf"overlap: \d+ convex obstacle pieces, free fraction 0.766 -> {re.escape(str(out))}"
    assert re.fullmatch(expected, proc.stdout.strip())


def test_draw_map_script_rejects_a_bad_spacing() -> None:
    proc = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "draw_map.py"), "jagged", "--spacing", "0"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stderr.strip() == "error: --spacing: must be > 0, got 0"


def test_each_graph_component_gets_its_own_colour() -> None:
    from ellipsoid_map.drawing import COMPONENT_COLORS, component_colors
    from ellipsoid_map.graph import build_graph

    chain = [Ellipsoid.from_axes([1.5 * k, 0.0], [1.0, 1.0]) for k in range(3)]
    islands = [Ellipsoid.from_axes([20.0, 0.0], [1.0, 1.0]), Ellipsoid.from_axes([40.0, 0.0], [1.0, 1.0])]
    colors = component_colors(build_graph(chain + islands, warn=False))
    assert colors[:3] == [ELLIPSOID_COLOR] * 3  # the largest component stays blue
    assert colors[3] != colors[4] and {colors[3], colors[4]} <= set(COMPONENT_COLORS)
