"""The log time of a recorded message: the simulation time it belongs to.

1. A message that starts with a stamp (std_msgs/Header first, or a Clock): that stamp.
2. A contract message that carries its tick in the data (assignments, assignment, visits,
   MPC statistics, live trackers): `stamp_of_tick(tick)`, so it is filed under the tick it answers.
3. Anything else (latched map/config topics, unknown topics): the newest /clock
   received so far (0 before the first one).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable

from rclpy.serialization import deserialize_message

from ellipsoid_map.errors import EllipsoidGraphsError
from ellipsoid_map.mpc_levels import COST_MODES
from monitoring_common.codec.sim_time import DT_NS
from monitoring_common.contract import ASSIGNMENTS, CLOCK, LIVE_TRACKERS, VISITS

from .cdr_multiarray import multiarray
from .cdr_stamp import leading_stamp_ns
from .schemas import first_field_is_stamp, message_class

TickOf = Callable[[bytes], int]


def _fast_tick(data: bytes, labels: tuple[str, ...]) -> int | None:
    """data[0] of an Int32MultiArray read from its CDR (cdr_multiarray) when its layout labels are
    `labels` and it has data; None: decode it the usual way."""
    parsed = multiarray(data, float64=False)
    if parsed is None or tuple(parsed[0]) != labels or not parsed[1]:
        return None
    return int(parsed[1][0])


def _assignment_tick(data: bytes) -> int:
    fast = _fast_tick(data, ("tick", "targets"))
    if fast is not None:
        return fast
    from std_msgs.msg import Int32MultiArray

    from monitoring_common.codec.coordinator_msgs import decode_assignment

    return decode_assignment(deserialize_message(data, Int32MultiArray))[0]


def _assignments_tick(data: bytes) -> int:
    """Read from the CDR bytes (codec.cdr), with every check of the decoder: once per tick."""
    from monitoring_common.codec.coordinator_msgs import decode_assignments_cdr

    return decode_assignments_cdr(data)[0]


def _visits_tick(data: bytes) -> int:
    from monitoring_common.codec.coordinator_msgs import decode_visits_cdr

    return decode_visits_cdr(data)[0].tick


def _live_trackers_tick(data: bytes) -> int:
    fast = _fast_tick(data, ("tick", "live_trackers"))
    if fast is not None:
        return fast
    from std_msgs.msg import Int32MultiArray

    from monitoring_common.codec.world_msgs import decode_live_trackers

    return decode_live_trackers(deserialize_message(data, Int32MultiArray))[0]


def _fast_mpc_stats_tick(data: bytes) -> int | None:
    """The tick column when decode_mpc_stats would accept the message (every column it converts to
    int finite, cost_mode in range); None: decode it the usual way."""
    from monitoring_common.codec.tracker_msgs import CAUSE_PREFIX, FIXED_COLUMNS

    parsed = multiarray(data, float64=True)
    if parsed is None or len(parsed[0]) != 2 or parsed[0][0] != "stats":
        return None
    cols, values = parsed[0][1].split(","), parsed[1]
    if len(cols) != len(values):
        return None
    row = dict(zip(cols, values))
    if any(c not in row for c in FIXED_COLUMNS):
        return None
    as_int = [v for c, v in row.items() if c in FIXED_COLUMNS or c.startswith(CAUSE_PREFIX)]
    if not all(math.isfinite(v) for v in as_int) or not 0 <= int(row["cost_mode"]) < len(COST_MODES):
        return None
    return int(row["tick"])


def _mpc_stats_tick(data: bytes) -> int:
    fast = _fast_mpc_stats_tick(data)
    if fast is not None:
        return fast
    from std_msgs.msg import Float64MultiArray

    from monitoring_common.codec.tracker_msgs import decode_mpc_stats

    return int(decode_mpc_stats(deserialize_message(data, Float64MultiArray)).tick)


_TICK_IN_DATA: tuple[tuple[re.Pattern[str], TickOf], ...] = (
    (re.compile(r"^/tracker_\d+/assignment$"), _assignment_tick),
    (re.compile(rf"^{re.escape(ASSIGNMENTS)}$"), _assignments_tick),
    (re.compile(rf"^{re.escape(VISITS)}$"), _visits_tick),
    (re.compile(r"^/tracker_\d+/mpc_stats$"), _mpc_stats_tick),
    (re.compile(rf"^{re.escape(LIVE_TRACKERS)}$"), _live_trackers_tick),
)


class LogClock:
    """Assigns log times; remembers the newest /clock."""

    def __init__(self, dt_ns: int = DT_NS) -> None:
        self.dt_ns = dt_ns
        self.latest_clock_ns: int | None = None
        self._stamped: dict[str, bool] = {}
        self._tick_of: dict[str, TickOf | None] = {}

    def _has_stamp(self, type_name: str) -> bool:
        if type_name not in self._stamped:
            try:
                message_class(type_name)
                self._stamped[type_name] = first_field_is_stamp(type_name)
            except EllipsoidGraphsError:
                self._stamped[type_name] = False
        return self._stamped[type_name]

    def _tick_reader(self, topic: str) -> TickOf | None:
        if topic not in self._tick_of:
            self._tick_of[topic] = next((f for p, f in _TICK_IN_DATA if p.match(topic)), None)
        return self._tick_of[topic]

    def log_time_ns(self, topic: str, type_name: str, data: bytes) -> int:
        if self._has_stamp(type_name):
            stamp = leading_stamp_ns(data)
            if stamp is not None:
                if topic == CLOCK:
                    self.latest_clock_ns = max(stamp, self.latest_clock_ns or 0)
                return stamp
        reader = self._tick_reader(topic)
        if reader is not None:
            try:
                return int(reader(data)) * self.dt_ns
            except (EllipsoidGraphsError, ImportError, ValueError, TypeError, RuntimeError):
                pass  # malformed: fall back to the clock like any other message
        return self.latest_clock_ns or 0
