"""The rosbag2 `metadata.yaml` (version 9) of a one-file MCAP bag."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .qos_yaml import QosDict

METADATA_FILE = "metadata.yaml"
VERSION = 9


@dataclass
class TopicRecord:
    """A recorded topic: what metadata.yaml lists for it."""

    name: str
    type_name: str
    offered_qos_profiles: list[QosDict]
    type_hash: str
    message_count: int = 0
    serialization_format: str = "cdr"


@dataclass
class BagInfo:
    """Totals over the bag (log times in nanoseconds of simulation time)."""

    mcap_name: str
    topics: list[TopicRecord] = field(default_factory=list)
    start_ns: int = 0
    end_ns: int = 0

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics)


def metadata_dict(info: BagInfo, custom_data: dict[str, str] | None = None) -> dict[str, Any]:
    """The inner `rosbag2_bagfile_information` mapping."""
    duration = max(0, info.end_ns - info.start_ns) if info.message_count else 0
    return {
        "version": VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": info.start_ns},
        "message_count": info.message_count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type_name,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": list(t.offered_qos_profiles),
                    "type_description_hash": t.type_hash,
                },
                "message_count": t.message_count,
            }
            for t in info.topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [info.mcap_name],
        "files": [
            {
                "path": info.mcap_name,
                "starting_time": {"nanoseconds_since_epoch": info.start_ns},
                "duration": {"nanoseconds": duration},
                "message_count": info.message_count,
            }
        ],
        "custom_data": dict(custom_data or {}),
        "ros_distro": "jazzy",
    }


def dump_inner(info: BagInfo, custom_data: dict[str, str] | None = None) -> str:
    """YAML of the inner mapping (what rosbag2 stores in the MCAP `rosbag2` metadata record)."""
    return yaml.safe_dump(metadata_dict(info, custom_data), sort_keys=False)


def write_metadata(bag_dir: Path, info: BagInfo, custom_data: dict[str, str] | None = None) -> Path:
    """Write `bag_dir/metadata.yaml` atomically (a crash never leaves half a file)."""
    path = Path(bag_dir) / METADATA_FILE
    tmp = path.with_suffix(".yaml.tmp")
    text = yaml.safe_dump({"rosbag2_bagfile_information": metadata_dict(info, custom_data)}, sort_keys=False)
    tmp.write_text(text)
    tmp.replace(path)
    return path
