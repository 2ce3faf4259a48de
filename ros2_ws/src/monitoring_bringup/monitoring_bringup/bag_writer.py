"""Write a rosbag2-layout MCAP bag: `<dir>/metadata.yaml` + `<dir>/<dir name>_0.mcap`.

MCAP: profile `ros2`, one `ros2msg` schema per type (built from the installed
.msg files), channels with `cdr` encoding and `offered_qos_profiles` metadata,
zstd chunks with CRCs (chunk and data section).  Crash safety: `flush()` closes
the current chunk and hands it to the OS, so a writer killed with SIGKILL leaves
every flushed chunk readable; `bag_recovery.recover_bag` rebuilds the summary and
metadata.yaml from them.  The recorder calls `flush()` a few times per second.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import BinaryIO

from mcap.writer import CompressionType, Writer

from ellipsoid_map.errors import BagError

from .bag_metadata import BagInfo, TopicRecord, dump_inner, write_metadata
from .msg_schema import ros2msg_schema, type_hash
from .qos_yaml import QosDict, dump_profiles

PROFILE = "ros2"
LIBRARY = "monitoring_bringup"
DEFAULT_CHUNK_BYTES = 256 * 1024


def mcap_name_for(bag_dir: Path) -> str:
    """rosbag2 names the first (only) file of bag `<dir>` `<dir>_0.mcap`."""
    return f"{Path(bag_dir).name}_0.mcap"


class BagWriter:
    """One open bag.  Topics are added before their first message (`add_topic`)."""

    def __init__(
        self,
        bag_dir: Path | str,
        *,
        chunk_bytes: int = DEFAULT_CHUNK_BYTES,
        compression: CompressionType = CompressionType.ZSTD,
    ) -> None:
        self.bag_dir = Path(bag_dir)
        if self.bag_dir.exists() and any(self.bag_dir.iterdir()):
            raise BagError(f"{self.bag_dir}: exists and is not empty, not overwriting a bag")
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        self.mcap_path = self.bag_dir / mcap_name_for(self.bag_dir)
        self._stream: BinaryIO = open(self.mcap_path, "wb")  # noqa: SIM115 (closed in close())
        self._writer = Writer(
            self._stream,
            chunk_size=chunk_bytes,
            compression=compression,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._records: dict[str, TopicRecord] = {}
        self._sequence: dict[str, int] = {}
        self.info = BagInfo(mcap_name=self.mcap_path.name)
        self._written = 0
        self._closed = False

    def has_topic(self, topic: str) -> bool:
        return topic in self._channel_ids

    @property
    def topics(self) -> list[TopicRecord]:
        return list(self._records.values())

    def add_topic(self, topic: str, type_name: str, offered_qos_profiles: Sequence[QosDict]) -> None:
        """Register the schema (once per type) and the channel of `topic`."""
        if topic in self._channel_ids:
            raise BagError(f"{self.mcap_path}: topic {topic} added twice")
        if type_name not in self._schema_ids:
            schema = ros2msg_schema(type_name).encode()
            self._schema_ids[type_name] = self._writer.register_schema(type_name, "ros2msg", schema)
        profiles = list(offered_qos_profiles)
        self._channel_ids[topic] = self._writer.register_channel(
            topic=topic,
            message_encoding="cdr",
            schema_id=self._schema_ids[type_name],
            metadata={"offered_qos_profiles": dump_profiles(profiles)},
        )
        record = TopicRecord(topic, type_name, profiles, type_hash(type_name))
        self._records[topic] = record
        self.info.topics.append(record)
        self._sequence[topic] = 0

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized message; publish time = log time (simulation time)."""
        channel = self._channel_ids.get(topic)
        if channel is None:
            raise BagError(f"{self.mcap_path}: write to unregistered topic {topic}")
        if self._written == 0:
            self.info.start_ns = self.info.end_ns = int(log_time_ns)
        else:
            self.info.start_ns = min(self.info.start_ns, int(log_time_ns))
            self.info.end_ns = max(self.info.end_ns, int(log_time_ns))
        self._written += 1
        self._sequence[topic] += 1
        self._writer.add_message(
            channel_id=channel,
            log_time=int(log_time_ns),
            data=bytes(data),
            publish_time=int(log_time_ns),
            sequence=self._sequence[topic] % 2**32,
        )
        self._records[topic].message_count += 1

    def flush(self) -> None:
        """Close the open chunk and pass everything to the OS (survives SIGKILL)."""
        if not self._closed:
            self._writer.flush()

    def close(self, custom_data: dict[str, str] | None = None) -> BagInfo:
        """Finish the MCAP (summary, rosbag2 metadata record) and write metadata.yaml."""
        if self._closed:
            return self.info
        self._writer.add_metadata("rosbag2", {"serialized_metadata": dump_inner(self.info, custom_data)})
        self._writer.finish()
        self._stream.close()
        self._closed = True
        write_metadata(self.bag_dir, self.info, custom_data)
        return self.info
