#!/usr/bin/env python3
"""Are two bags the same run? Every topic's message bytes and log times, mpc_stats by count.

  python scripts/compare_bags.py BAG_A BAG_B

mpc_stats carry wall-clock solve times, so they are compared by count only.  Exit 0 when identical,
1 when not (one line per differing topic), 2 on bad input.
"""

from __future__ import annotations

import argparse

from ellipsoid_map.cli import cli_main
from monitoring_bringup.bag.compare import compare_bags
from monitoring_bringup.bag.reader import open_bag


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("bag_a", help="bag directory (or run directory with bag/)")
    parser.add_argument("bag_b")
    args = parser.parse_args(argv)
    only, diffs = compare_bags(open_bag(args.bag_a), open_bag(args.bag_b))
    for topic in only:
        print(f"{topic}: in one bag only")
    for d in diffs:
        if not d.same:
            print(f"{d.topic}: {d.count_a} vs {d.count_b} messages, first differing message "
                  f"{d.first_data_diff}, log times {'equal' if d.times_equal else 'differ'}")
    bad = len(only) + sum(not d.same for d in diffs)
    messages = sum(d.count_a for d in diffs)
    print(f"{'IDENTICAL' if not bad else 'DIFFERENT'}: {len(diffs)} common topics, {messages} messages in the first "
          f"bag, {bad} topics differ (mpc_stats by count)")
    return 0 if not bad else 1


if __name__ == "__main__":
    raise SystemExit(main())
