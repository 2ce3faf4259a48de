"""Rebuild a valid bag from what an interrupted recorder left on disk.

A recorder killed with SIGKILL leaves an MCAP without summary or footer (and
maybe a half-written last chunk) and no metadata.yaml.  Every chunk it flushed
is complete and CRC-protected, so: read the file record by record, keep every
chunk whose CRC checks, stop at the first unreadable record, write a fresh MCAP
with those schemas, channels and messages, and write metadata.yaml.  The
original file is kept next to it as `<name>.mcap.damaged` (`.damaged.1`, `.2`...
if that exists: an original is never overwritten).  The new file is written
under a temporary name first, so a failure (disk full) leaves the bag as it was.
A bag that is already valid is left alone.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Channel, Chunk, Header, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from ellipsoid_map.errors import BagError

from .metadata import BagInfo, TopicRecord, dump_inner, write_metadata
from .qos_yaml import parse_profiles
from .reader import check_not_empty, is_truncation, open_bag, resolve_bag_dir
from .writer import LIBRARY, PROFILE, RESERVE_NAME, disk_of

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
    already_valid: bool = False  # nothing was done: the bag opened fine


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
    bag_dir, mcap_path = resolve_bag_dir(path)
    try:
        bag = open_bag(bag_dir)
    except BagError:
        pass
    else:
        return RecoveryReport(mcap_path, mcap_path, bag.message_count, len(bag.topics), 0, 0, 0, "",
                              already_valid=True)
    check_not_empty(mcap_path)
    (bag_dir / RESERVE_NAME).unlink(missing_ok=True)  # a killed recorder's reserve: room for the copy
    schemas, channels, messages, kept, skipped, stopped = _salvage(mcap_path)
    damaged = _free_name(mcap_path.with_name(mcap_path.name + DAMAGED_SUFFIX))
    partial = mcap_path.with_name(mcap_path.name + ".recovering")
    try:
        info, orphans = _write_recovered(partial, schemas, channels, messages, {"recovered_from": damaged.name})
        os.link(mcap_path, damaged)  # fails rather than replace an existing file
        os.replace(partial, mcap_path)
        write_metadata(bag_dir, info, {"recovered_from": damaged.name})
    except OSError as exc:
        partial.unlink(missing_ok=True)
        state = "unchanged" if not damaged.exists() else f"recovered, original kept as {damaged.name}"
        raise BagError(f"{mcap_path}: cannot write the recovered bag ({exc.strerror}; {disk_of(bag_dir)}); "
                       f"{mcap_path.name} is {state}") from None
    return RecoveryReport(mcap_path, damaged, info.message_count, len(info.topics), kept, skipped, orphans, stopped)


def _free_name(path: Path) -> Path:
    """`path`, or `path.1`, `path.2`... whichever does not exist yet."""
    k, candidate = 0, path
    while candidate.exists() or candidate.is_symlink():
        k += 1
        candidate = path.with_name(f"{path.name}.{k}")
    return candidate


def _write_recovered(out_path: Path, schemas: list[Schema], channels: list[Channel], messages: list[Message],
                     custom: dict[str, str]) -> tuple[BagInfo, int]:
    """A fresh MCAP with these records; (its totals, messages dropped for want of a channel)."""
    from .schemas import type_hash  # installed .json files; a missing one only blanks the hash

    schema_by_id = {s.id: s for s in schemas}
    usable = {c.id: c for c in channels if c.schema_id in schema_by_id}
    info = BagInfo(mcap_name=out_path.name.removesuffix(".recovering"))
    records: dict[int, TopicRecord] = {}
    orphans = 0
    with open(out_path, "wb") as out:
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
        writer.add_metadata("rosbag2", {"serialized_metadata": dump_inner(info, custom)})
        writer.finish()
    return info, orphans
