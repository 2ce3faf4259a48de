"""Simulation ticks and ROS time stamps.  One tick = DT_NS (0.125 s, the MPC's 8 Hz)."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock

from . import cdr

DT_S = 0.125
DT_NS = 125_000_000


def pair_of_tick(tick: int, dt_ns: int = DT_NS) -> tuple[int, int]:
    """(sec, nanosec) of tick's stamp (the CDR codec's stamp)."""
    return divmod(int(tick) * dt_ns, 1_000_000_000)


def stamp_of_tick(tick: int, dt_ns: int = DT_NS) -> Time:
    sec, nanosec = pair_of_tick(tick, dt_ns)
    return Time(sec=sec, nanosec=nanosec)


def ns_of_stamp(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def tick_of_stamp(stamp: Time, dt_ns: int = DT_NS) -> int:
    """Nearest tick of a stamp (stamps written by stamp_of_tick are exact)."""
    return tick_of_pair((stamp.sec, stamp.nanosec), dt_ns)


def tick_of_pair(stamp: tuple[int, int], dt_ns: int = DT_NS) -> int:
    """tick_of_stamp of a (sec, nanosec) pair."""
    return (int(stamp[0]) * 1_000_000_000 + int(stamp[1]) + dt_ns // 2) // dt_ns


def clock_of_tick(tick: int, dt_ns: int = DT_NS) -> Clock:
    return Clock(clock=stamp_of_tick(tick, dt_ns))


def clock_cdr_of_tick(tick: int, dt_ns: int = DT_NS) -> bytes:
    """clock_of_tick as CDR bytes (Publisher.publish takes them as they are)."""
    return cdr.encode_clock(pair_of_tick(tick, dt_ns))
