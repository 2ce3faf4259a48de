#!/usr/bin/env python3
"""Score recorded runs from their bags only: metrics JSON + table + figures.

  python scripts/score_run.py RUN_OR_BAG [RUN_OR_BAG ...] [--out DIR] [--no-figures] [--animation/--no-animation]

One run: OUT (default RUN/score) gets score.json, score.txt, trajectories.png, ages.png,
boxplots.png, animation.gif.  Several runs: OUT (default ./score_summary) gets
summary.json / summary.txt (per run and per method) and boxplots.png, plus one
folder per run.  A missing, truncated or corrupt bag is reported in one line (exit 2).
"""

from __future__ import annotations

import argparse
import sys

from ellipsoid_map.cli import cli_main
from monitoring_bringup.analysis.score_outputs import score_paths


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", help="run directories (with bag/) or bag directories")
    parser.add_argument("--out", default=None, help="output directory")
    parser.add_argument("--no-figures", action="store_true", help="JSON and table only")
    parser.add_argument("--animation", action=argparse.BooleanOptionalAction, default=None,
                        help="write animation.gif (default: on for one run, off for several)")
    parser.add_argument("--max-frames", type=int, default=120, help="animation frames at most")
    args = parser.parse_args(argv)
    result = score_paths(args.runs, args.out, figures=not args.no_figures,
                         animation=False if args.no_figures else args.animation, max_frames=args.max_frames)
    for note in result.notes:
        print(note, file=sys.stderr)
    print(result.table, end="")
    print(f"\nscore: {result.json_path}\ntable: {result.table_path}")
    for f in result.figures:
        print(f"figure: {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
