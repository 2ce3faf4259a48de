"""Simulation ticks and ROS time stamps.  One tick = DT_NS (0.125 s, the MPC's 8 Hz)."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock

DT_S = 0.125
DT_NS = 125_000_000


def stamp_of_tick(tick: int, dt_ns: int = DT_NS) -> Time:
    ns = int(tick) * dt_ns
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ns_of_stamp(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def tick_of_stamp(stamp: Time, dt_ns: int = DT_NS) -> int:
    """Nearest tick of a stamp (stamps written by stamp_of_tick are exact)."""
    return (ns_of_stamp(stamp) + dt_ns // 2) // dt_ns


def clock_of_tick(tick: int, dt_ns: int = DT_NS) -> Clock:
    return Clock(clock=stamp_of_tick(tick, dt_ns))
