"""Rebuild a valid bag from what an interrupted recorder left on disk.

A recorder killed with SIGKILL leaves an MCAP without summary or footer (and
maybe a half-written last chunk) and no metadata.yaml.  Every chunk it flushed
is complete and CRC-protected, so: read the file record by record, keep every
chunk whose CRC checks, stop at the first unreadable record, write a fresh MCAP
with those schemas, channels and messages, and write metadata.yaml.  The
original file is kept next to it as `<name>.mcap.damaged`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mcap.records import Channel, Chunk, Header, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from ellipsoid_map.errors import BagError

from .bag_metadata import BagInfo, TopicRecord, dump_inner, write_metadata
from .bag_reading import is_truncation, resolve_bag_dir
from .bag_writer import LIBRARY, PROFILE
from .qos_yaml import parse_profiles

DAMAGED_SUFFIX = ".damaged"


@dataclass(frozen=True)
class RecoveryReport:
    mcap_path: Path
    damaged_copy: Path
    messages: int
    topics: int
    chunks_kept: int
    chunks_skipped: int
    messages_without_channel: int
    stopped_early: str  # why reading stopped before a footer ("" if the file was complete)


def _salvage(path: Path) -> tuple[list[Schema], list[Channel], list[Message], int, int, str]:
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    kept = skipped = 0
    stopped = "no footer (recorder did not close the bag)"

    def take(record: object) -> None:
        if isinstance(record, Schema):
            schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            channels.setdefault(record.id, record)
        elif isinstance(record, Message):
            messages.append(record)

    header_seen = False
    with open(path, "rb") as stream:
        reader = StreamReader(stream, emit_chunks=True)
        try:
            for record in reader.records:
                header_seen = True
                if isinstance(record, Chunk):
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except Exception:  # CRC mismatch or undecompressible: drop this chunk only
                        skipped += 1
                        continue
                    kept += 1
                    for rec in inner:
                        take(rec)
                elif isinstance(record, Header):
                    if record.profile != PROFILE:
                        raise BagError(f"{path}: MCAP profile {record.profile!r}, expected {PROFILE!r}")
                else:
                    take(record)
            stopped = ""
        except BagError:
            raise
        except Exception as exc:
            if not header_seen:  # not even the magic and header: not a bag we wrote
                raise BagError(f"{path}: not an MCAP file ({exc.__class__.__name__}: {exc})") from None
            stopped = (
                "file ends inside a record (truncated)"
                if is_truncation(exc)
                else f"unreadable record ({exc.__class__.__name__})"
            )
    return list(schemas.values()), list(channels.values()), messages, kept, skipped, stopped


def recover_bag(path: Path | str) -> RecoveryReport:
    """Recover the bag at `path` (bag directory or its .mcap) in place; see module docstring."""
    from .msg_schema import type_hash  # installed .json files; a missing one only blanks the hash

    bag_dir, mcap_path = resolve_bag_dir(path)
    schemas, channels, messages, kept, skipped, stopped = _salvage(mcap_path)
    schema_by_id = {s.id: s for s in schemas}
    usable = {c.id: c for c in channels if c.schema_id in schema_by_id}
    damaged = mcap_path.with_name(mcap_path.name + DAMAGED_SUFFIX)
    mcap_path.replace(damaged)

    info = BagInfo(mcap_name=mcap_path.name)
    records: dict[int, TopicRecord] = {}
    orphans = 0
    with open(mcap_path, "wb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD, enable_crcs=True, enable_data_crcs=True)
        writer.start(profile=PROFILE, library=f"{LIBRARY} (recovered)")
        new_schema: dict[int, int] = {}
        new_channel: dict[int, int] = {}
        for cid, ch in sorted(usable.items()):
            schema = schema_by_id[ch.schema_id]
            if ch.schema_id not in new_schema:
                new_schema[ch.schema_id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            new_channel[cid] = writer.register_channel(ch.topic, ch.message_encoding, new_schema[ch.schema_id],
                                                       dict(ch.metadata))
            try:
                digest = type_hash(schema.name)
            except BagError:
                digest = ""
            profiles = parse_profiles(ch.metadata.get("offered_qos_profiles", ""))
            records[cid] = TopicRecord(ch.topic, schema.name, profiles, digest)
            info.topics.append(records[cid])
        for msg in messages:
            if msg.channel_id not in new_channel:
                orphans += 1
                continue
            writer.add_message(new_channel[msg.channel_id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
            records[msg.channel_id].message_count += 1
            if info.message_count == 1:
                info.start_ns = info.end_ns = msg.log_time
            info.start_ns = min(info.start_ns, msg.log_time)
            info.end_ns = max(info.end_ns, msg.log_time)
        custom = {"recovered_from": damaged.name}
        writer.add_metadata("rosbag2", {"serialized_metadata": dump_inner(info, custom)})
        writer.finish()
    write_metadata(bag_dir, info, custom)
    return RecoveryReport(mcap_path, damaged, info.message_count, len(info.topics), kept, skipped, orphans, stopped)
