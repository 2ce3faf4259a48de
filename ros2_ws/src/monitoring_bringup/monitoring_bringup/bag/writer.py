"""Write a rosbag2-layout MCAP bag: `<dir>/metadata.yaml` + `<dir>/<dir name>_0.mcap`.

MCAP: profile `ros2`, one `ros2msg` schema per type (built from the installed
.msg files), channels with `cdr` encoding and `offered_qos_profiles` metadata,
zstd chunks with CRCs (chunk and data section).  Crash safety: `flush()` closes
the current chunk and hands it to the OS, so a writer killed with SIGKILL leaves
every flushed chunk readable; `bag_recovery.recover_bag` rebuilds the summary and
metadata.yaml from them.  The recorder calls `flush()` a few times per second.

Write errors (disk full, I/O error): the file is cut back to the end of the last
successful flush and closed there (data end + footer, no summary) with a matching
metadata.yaml, using the space of a small reserve file kept in the bag directory
while recording; then `BagWriteError` names the file system.  So a full disk
costs at most the last flush period, and the bag stays valid without recovery.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from mcap.records import DataEnd, Footer, Metadata, RecordBuilder
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer

from ellipsoid_map.errors import BagError

from .metadata import BagInfo, TopicRecord, dump_inner, write_metadata
from .qos_yaml import QosDict, dump_profiles
from .schemas import ros2msg_schema, type_hash

PROFILE = "ros2"
LIBRARY = "monitoring_bringup"
DEFAULT_CHUNK_BYTES = 256 * 1024
RESERVE_NAME = ".space_reserve"  # freed to close the bag when the disk is full
RESERVE_BYTES = 256 * 1024  # the footer is ~100 bytes; metadata.yaml ~1 kB per topic


class BagWriteError(BagError):
    """The bag could not be written (disk full, I/O error); what was flushed before is kept, closed."""


class _File:
    """An unbuffered output file for mcap.Writer: every write reaches the OS or raises, and the
    position is known exactly (a Python buffer would write unknown bytes after a failure)."""

    def __init__(self, path: Path) -> None:
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.pos = 0

    def write(self, data: bytes | memoryview) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self.fd, view)
            self.pos += n
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        """Nothing buffered here."""

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def disk_of(path: Path) -> str:
    """'file system at <mount point>, <n> bytes free' for the disk holding `path` (for messages)."""
    try:
        p = Path(path).resolve()
        dev = p.stat().st_dev
        while p != p.parent and p.parent.stat().st_dev == dev:
            p = p.parent
        return f"file system at {p}, {shutil.disk_usage(path).free} bytes free"
    except OSError:
        return f"file system of {path}"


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
        self._reserve = self.bag_dir / RESERVE_NAME
        try:
            with open(self._reserve, "wb") as reserve:
                reserve.write(bytes(RESERVE_BYTES))
            self._stream = _File(self.mcap_path)
        except OSError as exc:
            self._reserve.unlink(missing_ok=True)
            raise BagWriteError(f"{self.mcap_path}: cannot create ({exc.strerror}; {disk_of(self.bag_dir)})") from None
        self._writer = Writer(
            self._stream,  # type: ignore[arg-type]  # a file-like object: write() and tell()
            chunk_size=chunk_bytes,
            compression=compression,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._records: dict[str, TopicRecord] = {}
        self._sequence: dict[str, int] = {}
        self.info = BagInfo(mcap_name=self.mcap_path.name)
        self._written = 0
        self._closed = False
        self.failed = ""  # the write error, once one happened (the bag is then closed)
        # After the last flush: (bytes, start_ns, end_ns, message count per topic); see _flushed_info
        self._on_disk: tuple[int, int, int, list[int]] = (0, 0, 0, [])
        self._guarded(lambda: self._writer.start(profile=PROFILE, library=LIBRARY))
        self._mark_flushed()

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
        t = int(log_time_ns)
        info = self.info
        if self._written == 0:
            info.start_ns = info.end_ns = t
        elif t < info.start_ns:
            info.start_ns = t
        elif t > info.end_ns:
            info.end_ns = t
        self._written += 1
        sequence = self._sequence[topic] + 1
        self._sequence[topic] = sequence
        self._guarded(lambda: self._writer.add_message(channel_id=channel, log_time=t, data=bytes(data),
                                                       publish_time=t, sequence=sequence % 2**32))
        self._records[topic].message_count += 1

    def flush(self) -> None:
        """Close the open chunk and pass everything to the OS (survives SIGKILL)."""
        if not self._closed:
            self._guarded(self._writer.flush)
            self._mark_flushed()

    def close(self, custom_data: dict[str, str] | None = None) -> BagInfo:
        """Finish the MCAP (summary, rosbag2 metadata record) and write metadata.yaml."""
        if self._closed:
            return self._flushed_info() if self.failed else self.info

        def finish() -> None:
            self._writer.add_metadata("rosbag2", {"serialized_metadata": dump_inner(self.info, custom_data)})
            self._writer.finish()
            write_metadata(self.bag_dir, self.info, custom_data)

        self._guarded(finish)
        self._stream.close()
        self._reserve.unlink(missing_ok=True)
        self._closed = True
        return self.info

    # -- write errors ------------------------------------------------------------------------------
    def _mark_flushed(self) -> None:
        """Remember what is on disk now (numbers only: the recorder flushes a few times a second)."""
        info = self.info
        self._on_disk = (self._stream.tell(), info.start_ns, info.end_ns, [t.message_count for t in info.topics])

    def _flushed_info(self) -> BagInfo:
        """The bag's content as of the last flush (topics added since then left out)."""
        _, start_ns, end_ns, counts = self._on_disk
        topics = [replace(t, message_count=n) for t, n in zip(self.info.topics, counts)]
        return replace(self.info, topics=topics, start_ns=start_ns, end_ns=end_ns)

    def _guarded(self, action: Callable[[], object]) -> None:
        """Run a write; on an OSError close the bag at the last flush and raise BagWriteError."""
        if self.failed:
            raise BagWriteError(self.failed)
        try:
            action()
        except OSError as exc:
            self._close_after_error(exc)
            raise BagWriteError(self.failed) from None

    def _close_after_error(self, exc: OSError) -> None:
        good, info = self._on_disk[0], self._flushed_info()
        self._closed = True
        disk = disk_of(self.bag_dir)  # before the reserve is freed
        self._reserve.unlink(missing_ok=True)  # room for the footer and metadata.yaml
        kept = f"the bag keeps the {info.message_count} messages flushed before"
        try:
            os.ftruncate(self._stream.fd, good)
            if good == 0:  # not even the header is on disk
                kept = "nothing was written"
                return
            end = RecordBuilder()
            Metadata("rosbag2", {"serialized_metadata": dump_inner(info, None)}).write(end)
            DataEnd(0).write(end)  # 0: no data-section CRC (the chunks carry their own)
            Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(end)
            os.pwrite(self._stream.fd, end.end() + MCAP0_MAGIC, good)
            write_metadata(self.bag_dir, info, None)
        except OSError as again:
            kept = (f"closing it failed too ({again.strerror}): recover it with "
                    f"scripts/recover_bag.py {self.bag_dir} once there is space")
        finally:
            self._stream.close()
            self.failed = f"cannot write {self.mcap_path} ({exc.strerror}; {disk}): recording stopped, {kept}"
