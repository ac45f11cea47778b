"""rosbag2 metadata.yaml (version 9, the layout rosbags 0.11 and ROS 2 Jazzy write).

``ros2 bag info/play`` read the bag folder through this file: storage identifier, the
relative path of the .mcap file, start time and duration (ns), and per topic its type,
serialization format, offered QoS profiles (a YAML list in version 9) and type hash with
the message count. QoS profiles use rosbag2's field names and lower-case enum names.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "METADATA_FILE",
    "METADATA_VERSION",
    "MetadataError",
    "TopicInfo",
    "bag_metadata",
    "qos_profile",
    "qos_yaml",
    "read_metadata",
    "write_metadata",
]

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
# rosbag2 writes "infinite" durations as this sec/nsec pair (RMW_DURATION_INFINITE).
_INFINITE = {"sec": 9223372036, "nsec": 854775807}
_UNSPECIFIED = {"sec": 0, "nsec": 0}


class MetadataError(ValueError):
    """metadata.yaml is missing or malformed; the message names the file and the field."""


def qos_profile(
    reliability: str = "reliable",
    durability: str = "volatile",
    history: str = "keep_last",
    depth: int = 0,
) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 serialises it (deadline/lifespan/lease: default)."""
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(_INFINITE),
        "lifespan": dict(_INFINITE),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(_INFINITE),
        "avoid_ros_namespace_conventions": False,
    }


def qos_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """The offered_qos_profiles string of an MCAP channel: the same list, as YAML text."""
    if not profiles:
        return ""
    return yaml.safe_dump([dict(p) for p in profiles], default_flow_style=False,
                          sort_keys=False).strip()


@dataclass
class TopicInfo:
    """What metadata.yaml says about one topic."""

    name: str
    type: str
    message_count: int = 0
    qos: list[dict[str, Any]] = field(default_factory=list)
    type_hash: str = ""
    serialization_format: str = "cdr"


def bag_metadata(
    mcap_name: str,
    topics: Sequence[TopicInfo],
    start_ns: int,
    end_ns: int,
    custom: Mapping[str, str] | None = None,
    ros_distro: str = "jazzy",
    compression_format: str = "",
    compression_mode: str = "",
) -> dict[str, Any]:
    """The metadata.yaml document (a dict). Chunk compression inside MCAP is the storage's
    own business: rosbag2's compression fields stay empty, as ``ros2 bag record`` leaves
    them with ``--storage-preset-profile`` zstd."""
    count = sum(t.message_count for t in topics)
    duration = max(0, int(end_ns) - int(start_ns)) if count else 0
    start = int(start_ns) if count else 0
    return {
        "rosbag2_bagfile_information": {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.type,
                        "serialization_format": t.serialization_format,
                        "offered_qos_profiles": [dict(q) for q in t.qos],
                        "type_description_hash": t.type_hash,
                    },
                    "message_count": int(t.message_count),
                }
                for t in topics
            ],
            "compression_format": compression_format,
            "compression_mode": compression_mode,
            "relative_file_paths": [mcap_name],
            "files": [
                {
                    "path": mcap_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": dict(custom) if custom else None,
            "ros_distro": ros_distro,
        }
    }


def write_metadata(folder: Path, doc: Mapping[str, Any]) -> Path:
    """Write metadata.yaml atomically (a reader never sees half a file)."""
    path = Path(folder) / METADATA_FILE
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump(dict(doc), default_flow_style=False, sort_keys=False),
                   encoding="utf-8")
    tmp.replace(path)
    return path


def read_metadata(folder: Path) -> dict[str, Any]:
    """Parse a bag folder's metadata.yaml; MetadataError names what is wrong."""
    path = Path(folder) / METADATA_FILE
    if not path.is_file():
        raise MetadataError(f"{path}: missing (the bag was not closed, or this is not a "
                            "rosbag2 folder)")
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise MetadataError(f"{path}: not valid YAML: {exc}") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise MetadataError(f"{path}: no 'rosbag2_bagfile_information' mapping")
    for key in ("version", "storage_identifier", "relative_file_paths",
                "topics_with_message_count"):
        if key not in info:
            raise MetadataError(f"{path}: field '{key}' missing")
    return info
