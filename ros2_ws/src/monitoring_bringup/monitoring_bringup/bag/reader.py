"""Open and fully validate a recorded bag; hand out raw and deserialized messages.

`open_bag` accepts a bag directory, a run directory holding `bag/`, or the
`.mcap` file itself.  It reads the whole MCAP once with every CRC checked and
compares it with metadata.yaml; any problem is a one-line `BagError` naming
the file (missing, truncated, corrupt, inconsistent, or a required topic absent).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.records import Channel, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader

from ellipsoid_map.errors import BagError

from .metadata import METADATA_FILE, VERSION
from .qos_yaml import QosDict, parse_profiles
from .schemas import message_class

RECOVER_HINT = "recover it with: python scripts/recover_bag.py {bag_dir}"


@dataclass(frozen=True)
class BagTopic:
    name: str
    type_name: str
    offered_qos_profiles: list[QosDict]
    message_count: int


@dataclass(frozen=True)
class BagMessage:
    log_time_ns: int
    data: bytes


@dataclass
class Bag:
    """A validated bag held in memory (messages per topic in log-time order, ties in file order)."""

    bag_dir: Path
    mcap_path: Path
    profile: str
    topics: dict[str, BagTopic]
    metadata: dict[str, Any]
    _messages: dict[str, list[BagMessage]] = field(repr=False, default_factory=dict)

    def messages(self, topic: str) -> list[BagMessage]:
        return self._messages.get(topic, [])

    def require(self, topic: str) -> list[BagMessage]:
        """Messages of a topic the caller cannot do without (BagError if it has none)."""
        msgs = self._messages.get(topic)
        if not msgs:
            state = "has no messages" if topic in self.topics else "is not in the bag"
            raise BagError(f"{self.mcap_path}: required topic {topic} {state}")
        return msgs

    def decoded(self, topic: str, *, required: bool = True) -> list[tuple[int, Any]]:
        """(log time, rclpy message) pairs of a topic."""
        from rclpy.serialization import deserialize_message

        msgs = self.require(topic) if required else self.messages(topic)
        if not msgs:
            return []
        cls = message_class(self.topics[topic].type_name)
        out = []
        for m in msgs:
            try:
                out.append((m.log_time_ns, deserialize_message(m.data, cls)))
            except Exception as exc:  # rclpy raises bare RuntimeError/TypeError on bad CDR
                raise BagError(f"{self.mcap_path}: topic {topic}: undecodable message ({exc})") from None
        return out

    def in_log_order(self) -> Iterator[tuple[str, BagMessage]]:
        """Every message of every topic by log time (stable: topic order, then file order)."""
        merged = [(m.log_time_ns, i, k, t, m) for i, t in enumerate(self._messages)
                  for k, m in enumerate(self._messages[t])]
        merged.sort(key=lambda e: (e[0], e[1], e[2]))
        for _, _, _, topic, msg in merged:
            yield topic, msg

    @property
    def message_count(self) -> int:
        return sum(len(v) for v in self._messages.values())


def resolve_bag_dir(path: Path | str) -> tuple[Path, Path]:
    """(bag directory, its .mcap file) for a bag dir, a run dir with `bag/`, or an .mcap path."""
    p = Path(path)
    if not p.exists():
        if p.is_symlink():
            raise BagError(f"{p}: broken symlink or symlink loop")
        raise BagError(f"{p}: no such file or directory")
    if p.is_file():
        if p.suffix != ".mcap":
            raise BagError(f"{p}: not a bag (expected a bag directory or an .mcap file)")
        return p.parent, p
    if not any(p.glob("*.mcap")) and (p / "bag").is_dir():
        p = p / "bag"
    files = sorted(p.glob("*.mcap"))
    if not files:
        raise BagError(f"{p}: no .mcap file (not a bag directory or run directory)")
    if len(files) > 1:
        raise BagError(f"{p}: {len(files)} .mcap files, expected one")
    return p, files[0]


def check_not_empty(mcap_path: Path) -> None:
    """An empty .mcap holds nothing to read or recover: say so (recovery advice would not help)."""
    try:
        empty = mcap_path.stat().st_size == 0
    except OSError as exc:
        raise BagError(f"{mcap_path}: cannot read ({exc.strerror})") from None
    if empty:
        raise BagError(f"{mcap_path}: empty file (the recorder wrote nothing); nothing to read or recover")


def read_metadata(bag_dir: Path) -> dict[str, Any]:
    path = bag_dir / METADATA_FILE
    if not path.is_file():
        raise BagError(f"{path}: missing (recording did not finish); {RECOVER_HINT.format(bag_dir=bag_dir)}")
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise BagError(f"{path}: unreadable YAML ({exc.__class__.__name__})") from None
    except UnicodeDecodeError:
        raise BagError(f"{path}: not a text file (binary content)") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{path}: no rosbag2_bagfile_information mapping")
    if info.get("version") != VERSION:
        raise BagError(f"{path}: version {info.get('version')!r}, expected {VERSION}")
    if info.get("storage_identifier") != "mcap":
        raise BagError(f"{path}: storage_identifier {info.get('storage_identifier')!r}, expected 'mcap'")
    return info


def is_truncation(exc: BaseException) -> bool:
    """mcap reports a file that ends inside a record as EndOfFile or a short struct read."""
    import struct

    return exc.__class__.__name__ == "EndOfFile" or isinstance(exc, struct.error)


def _read_mcap(mcap_path: Path) -> tuple[Header, dict[int, Schema], dict[int, Channel], list[Message]]:
    header: Header | None = None
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    footer = False
    bag_dir = mcap_path.parent
    try:
        with open(mcap_path, "rb") as stream:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Header):
                    header = record
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append(record)
                elif isinstance(record, Footer):
                    footer = True
    except OSError as exc:
        raise BagError(f"{mcap_path}: cannot read ({exc.strerror})") from None
    except Exception as exc:  # mcap raises McapError, ValueError, struct.error, zstd errors...
        what = str(exc) or exc.__class__.__name__
        where = f"after {len(messages)} readable messages"
        if is_truncation(exc):
            raise BagError(
                f"{mcap_path}: truncated MCAP ({where}); {RECOVER_HINT.format(bag_dir=bag_dir)}"
            ) from None
        raise BagError(f"{mcap_path}: corrupt MCAP ({what}; {where})") from None
    if header is None or not footer:
        raise BagError(f"{mcap_path}: incomplete MCAP (no footer); {RECOVER_HINT.format(bag_dir=bag_dir)}")
    return header, schemas, channels, messages


def open_bag(path: Path | str) -> Bag:
    """Read and validate a bag (see module docstring)."""
    bag_dir, mcap_path = resolve_bag_dir(path)
    check_not_empty(mcap_path)
    info = read_metadata(bag_dir)
    header, schemas, channels, records = _read_mcap(mcap_path)
    if header.profile != "ros2":
        raise BagError(f"{mcap_path}: MCAP profile {header.profile!r}, expected 'ros2'")
    topics: dict[str, BagTopic] = {}
    by_channel: dict[int, list[BagMessage]] = {cid: [] for cid in channels}
    for rec in records:
        if rec.channel_id not in by_channel:
            raise BagError(f"{mcap_path}: message on unknown channel {rec.channel_id}")
        by_channel[rec.channel_id].append(BagMessage(rec.log_time, bytes(rec.data)))
    messages: dict[str, list[BagMessage]] = {}
    for cid, ch in channels.items():
        schema = schemas.get(ch.schema_id)
        if schema is None or schema.encoding != "ros2msg" or ch.message_encoding != "cdr":
            raise BagError(f"{mcap_path}: channel {ch.topic} is not a ros2msg/cdr channel")
        msgs = sorted(by_channel[cid], key=lambda m: m.log_time_ns)  # sort is stable: file order on ties
        profiles = parse_profiles(ch.metadata.get("offered_qos_profiles", ""))
        topics[ch.topic] = BagTopic(ch.topic, schema.name, profiles, len(msgs))
        messages[ch.topic] = msgs
    listed = {
        t["topic_metadata"]["name"]: int(t["message_count"])
        for t in info.get("topics_with_message_count") or []
    }
    actual = {name: t.message_count for name, t in topics.items()}
    if listed != actual:
        diff = sorted(set(listed.items()) ^ set(actual.items()))
        raise BagError(f"{bag_dir / METADATA_FILE}: topic counts disagree with {mcap_path.name}: {diff[:4]}")
    return Bag(bag_dir, mcap_path, header.profile, topics, info, messages)
