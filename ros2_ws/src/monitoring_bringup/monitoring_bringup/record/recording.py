"""What the recorder does with each message, without ROS: log time, channel, write, status.

The node (recorder_node) only subscribes and forwards raw CDR bytes here.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ellipsoid_map.errors import MessageError
from monitoring_common.codec.coordinator_msgs import decode_visits_cdr
from monitoring_common.contract import CLOCK, VISITS

from ..bag.log_time import LogClock
from ..bag.metadata import BagInfo
from ..bag.qos_yaml import QosDict
from ..bag.writer import BagWriter

ProfilesOf = Callable[[], Sequence[QosDict]]


@dataclass
class RecordingStatus:
    """Progress of a recording (what the launcher shows)."""

    sim_time_s: float = 0.0
    messages: int = 0
    topics: int = 0
    visits: int = 0
    closed: bool = False
    foreign_nodes: list[str] = field(default_factory=list)  # nodes of another run in this ROS domain
    write_error: str = ""  # the bag could not be written (disk full): recording stopped, bag closed


class RecordingSession:
    """One bag being recorded."""

    def __init__(self, writer: BagWriter, log_clock: LogClock | None = None) -> None:
        self.writer = writer
        self.log_clock = log_clock or LogClock()
        self.status = RecordingStatus()
        self.on_first_message: Callable[[str, int], None] | None = None

    def record(self, topic: str, type_name: str, data: bytes, offered_profiles: ProfilesOf) -> int:
        """Write one message; the channel is created at its first message. Returns the log time."""
        first = not self.writer.has_topic(topic)
        if first:
            # Asked only now: by the first message every publisher of the topic has been discovered.
            self.writer.add_topic(topic, type_name, offered_profiles())
            self.status.topics += 1
        log_time = self.log_clock.log_time_ns(topic, type_name, data)
        if first and self.on_first_message is not None:
            self.on_first_message(topic, log_time)
        self.writer.write(topic, log_time, data)
        self.status.messages += 1
        if topic == CLOCK:
            self.status.sim_time_s = max(self.status.sim_time_s, log_time * 1e-9)
        elif topic == VISITS:
            self.status.visits += _visit_count(data)
        return log_time

    def flush(self) -> None:
        self.writer.flush()

    def close(self) -> BagInfo:
        info = self.writer.close()
        self.status.closed = True
        return info


def _visit_count(data: bytes) -> int:
    """Visits in one /coordinator/visits message (every visit of a tick); 0 for one that does not decode
    (it is still recorded as it came)."""
    try:
        return len(decode_visits_cdr(data))
    except MessageError:
        return 0


def write_status(path: Path, status: RecordingStatus) -> None:
    """Replace `path` with the status as JSON (atomic: readers never see half a file)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(asdict(status)))
    os.replace(tmp, path)


def read_status(path: Path) -> RecordingStatus | None:
    try:
        return RecordingStatus(**json.loads(path.read_text()))
    except (OSError, ValueError, TypeError):
        return None
