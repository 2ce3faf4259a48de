#!/usr/bin/env python3
"""Decompose a map into free-space ellipsoids and export the graph as JSON (and optionally a PNG).

    python scripts/decompose_map.py MAP [--spacing D] --out FILE.json [--png FILE.png] [--strict]

MAP is a shipped map name (jagged, spiral, box3d, depot) or a map file.  The
JSON holds ``bounds``, ``ellipsoids`` ({center, shape}: shape is M of
||x - m||_M <= 1), ``edges`` ([i, j, weight]), ``components`` (lists of
ellipsoid indices), ``free_components`` (the free space's own region count),
``seconds`` and ``warnings``.  The same summary line the map node logs is
printed.  An existing --out/--png is never overwritten.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from ellipsoid_map.cli import add_map_arguments, cli_main, load_map_arguments
from ellipsoid_map.errors import ConfigError


class _Collect(logging.Handler):
    """Keeps the warnings the loader and the decomposition log (they go into the JSON)."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_map_arguments(parser)
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write (must not exist)")
    parser.add_argument("--png", type=Path, default=None, help="also draw the graph, one colour per component")
    return parser.parse_args(argv)


@cli_main
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    for flag, path in (("--out", args.out), ("--png", args.png)):
        if path is not None and path.exists():
            raise ConfigError(f"{flag} {path}: already exists (not overwritten)")
    collect = _Collect()
    logging.getLogger("ellipsoid_map").addHandler(collect)
    obstacle_map = load_map_arguments(args)
    from ellipsoid_map.free_space import build_free_space, summary_line

    t0 = time.perf_counter()
    free_space = build_free_space(obstacle_map, args.spacing)
    seconds = time.perf_counter() - t0
    graph, report = free_space.graph, free_space.report
    doc = {
        "map": obstacle_map.name,
        "bounds": obstacle_map.bounds.tolist(),
        "ellipsoids": [{"center": e.center.tolist(), "shape": e.shape.tolist()} for e in graph.ellipsoids],
        "edges": [[e.i, e.j, e.weight] for e in graph.edges],
        "components": graph.components(),
        "free_components": report.free_components if report else len(graph.components()),
        "seconds": seconds,
        "warnings": list(dict.fromkeys(collect.lines)),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    if args.png is not None:
        from ellipsoid_map.drawing import save_map_figure

        save_map_figure(args.png, obstacle_map, graph=graph, title=summary_line(free_space, seconds))
    print(summary_line(free_space, seconds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
