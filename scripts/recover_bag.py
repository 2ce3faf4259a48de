#!/usr/bin/env python3
"""Rebuild a valid bag (.mcap summary + metadata.yaml) after the recorder was killed.

  python scripts/recover_bag.py BAG_DIR

Keeps every chunk the recorder had flushed (it flushes a few times per second) and
keeps the damaged file as <name>.mcap.damaged (.damaged.1, ... on later recoveries:
never overwritten).  A valid bag is left alone.
"""

from __future__ import annotations

import argparse
import sys

from ellipsoid_map.cli import cli_main
from monitoring_bringup.bag.recovery import recover_bag


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("bag", help="bag directory (or run directory with bag/)")
    args = parser.parse_args(argv)
    report = recover_bag(args.bag)
    if report.already_valid:
        print(f"{report.mcap_path}: already a valid bag ({report.messages} messages on {report.topics} topics); "
              "nothing to do")
        return 0
    print(
        f"recovered {report.messages} messages on {report.topics} topics into {report.mcap_path} "
        f"({report.chunks_kept} chunks kept, {report.chunks_skipped} corrupt chunks dropped"
        f"{', ' + str(report.messages_without_channel) + ' messages without channel dropped' if report.messages_without_channel else ''}"
        f"{'; stopped at: ' + report.stopped_early if report.stopped_early else ''}); "
        f"original kept as {report.damaged_copy}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
