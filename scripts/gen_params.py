#!/usr/bin/env python3
"""Render the packaged params YAMLs and the docs' parameter tables from the node tables.

Usage: python scripts/gen_params.py [--check]   (--check: exit 1 listing stale files, write nothing)
"""

from __future__ import annotations

import argparse
import sys

from monitoring_bringup.launch.param_files import ROOT, stale, write


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only list the stale files (exit 1 if any)")
    args = parser.parse_args(argv)
    files = stale() if args.check else write()
    for path in files:
        print(path.relative_to(ROOT))
    return 1 if args.check and files else 0


if __name__ == "__main__":
    sys.exit(main())
