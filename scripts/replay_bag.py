#!/usr/bin/env python3
"""Republish a recorded bag (every topic, /clock included) with its recorded QoS.

  python scripts/replay_bag.py RUN_OR_BAG [--rate 1|N|max] [--delay S] [--linger S] [--topics T ...]

Run it in the ROS domain of the consumer (e.g. Foxglove bridge, RViz, another node).
"""

from __future__ import annotations

import argparse
import sys

from ellipsoid_map.cli import cli_main
from monitoring_bringup.bag.reader import open_bag
from monitoring_bringup.launch.preflight import domain_id_from_env
from monitoring_bringup.record.replay import parse_rate, plan_replay


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("bag", help="bag directory, run directory (with bag/) or .mcap file")
    parser.add_argument("--rate", default="1", help="1 = real time, N = N times faster, max = no waiting")
    parser.add_argument("--delay", type=float, default=1.0, help="wall seconds before the first message")
    parser.add_argument("--linger", type=float, default=0.0, help="wall seconds to stay up at the end")
    parser.add_argument("--topics", nargs="+", default=[], help="replay only these topics")
    args = parser.parse_args(argv)
    rate = parse_rate(args.rate)
    domain_id_from_env()  # rclpy would fail on a bad ROS_DOMAIN_ID with a traceback
    bag = open_bag(args.bag)  # validate before starting ROS: a bad bag is one clear line
    plan_replay(bag, rate, args.topics or None)  # so is a topic the bag does not have
    ros_args = [
        "replay", "--ros-args",
        "-p", f"bag:={bag.mcap_path}",
        "-p", f"rate:={0.0 if rate is None else rate}",
        "-p", f"delay_s:={float(args.delay)}",
        "-p", f"linger_s:={float(args.linger)}",
    ]
    if args.topics:
        ros_args += ["-p", "topics:=[" + ",".join(f"'{t}'" for t in args.topics) + "]"]
    from monitoring_bringup.record.replay_node import main as replay_main

    return replay_main(ros_args)


if __name__ == "__main__":
    sys.exit(main())
