#!/usr/bin/env python3
"""Report a matrix run by scripts/run_experiments.py: DIR/report.md with figures beside it.

  python scripts/report_experiments.py DIR

Per map and method: median and mean of the per-run mean and max age with 95 % bootstrap
intervals; paired differences by seed with Wilcoxon p-values; the paper's Fig. 5/6 as box
plots of per-run values (fig5_mean_age.png, fig6_max_age.png); the paper's claims checked.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ellipsoid_map.cli import cli_main
from monitoring_bringup.experiments.report import write_report


@cli_main
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dir", type=Path, help="the --out directory of run_experiments.py")
    a = p.parse_args(argv)
    path = write_report(a.dir)
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
