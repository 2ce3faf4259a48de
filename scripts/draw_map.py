#!/usr/bin/env python3
"""Draw a map's obstacles, free-space ellipsoids and graph edges to a PNG (like the paper's Fig. 2).

    python scripts/draw_map.py jagged                 # -> out/jagged.png
    python scripts/draw_map.py path/to/map.yaml --spacing 0.8 --out out/map.png
    python scripts/draw_map.py depot --obstacles-only

MAP is a shipped map name (jagged, spiral, box3d, depot) or a map file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ellipsoid_map.cli import add_map_arguments, cli_main, load_map_arguments
from ellipsoid_map.drawing import save_map_figure
from ellipsoid_map.errors import ConfigError
from ellipsoid_map.map_loading import summarize_map


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_map_arguments(parser)
    parser.add_argument("--out", type=Path, default=None, help="PNG to write (default out/<map name>.png)")
    parser.add_argument(
        "--obstacles-only", action="store_true", help="draw the obstacles without decomposing"
    )
    parser.add_argument("--title", default=None, help="figure title (default: map name and counts)")
    return parser.parse_args(argv)


@cli_main
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    obstacle_map = load_map_arguments(args)
    summary = summarize_map(obstacle_map)
    out = args.out if args.out is not None else Path("out") / f"{obstacle_map.name}.png"
    if not out.suffix:
        out = out.with_name(out.name + ".png")  # what matplotlib would write
    elif out.suffix.lower() != ".png":
        raise ConfigError(f"--out {out}: expected a .png file")
    graph = None
    counts = f"{summary.convex_pieces} convex obstacle pieces, free fraction {summary.free_fraction:.3f}"
    if not args.obstacles_only:
        from ellipsoid_map.free_space import build_free_space

        graph = build_free_space(obstacle_map, spacing=args.spacing).graph
        counts += f", {len(graph.ellipsoids)} ellipsoids, {len(graph.edges)} edges, {len(graph.components())} component(s)"
    title = args.title if args.title is not None else f"{obstacle_map.name}: {counts}"
    try:
        save_map_figure(out, obstacle_map, graph=graph, title=title)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot write ({exc.strerror})") from None
    print(f"{obstacle_map.name}: {counts} -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
