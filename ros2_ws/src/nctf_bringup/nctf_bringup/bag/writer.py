"""rosbag2-compatible MCAP bag writer for serialized (CDR) messages; no rclpy.

One bag is a folder ``<name>/`` holding ``<name>_0.mcap`` (as ``ros2 bag record`` names
it) and, once closed, ``metadata.yaml``. The MCAP file uses the ``ros2`` profile, one
``ros2msg`` schema per type with the full definition, ``cdr`` channels whose metadata
carries ``offered_qos_profiles`` and ``topic_type_hash`` (as rosbag2_storage_mcap writes
them), zstd- or lz4-compressed chunks with message indexes, and a summary (statistics,
chunk and metadata indexes) so readers can seek and read in time order. The MCAP records
are built by ``mcap_file.McapFileWriter`` (the project's own: ``mcap``'s pure-Python
writer cost ~20 us per message, too much beside a 5 kHz loop; see that module).

Time: log_time and publish_time are the sim-time header stamp (read from the CDR bytes,
no deserialisation) for types whose first field is a Header or Time, so the bag is in
sim time and replays on sim time; other messages get the latest stamp written so far.
The class is plain Python so that a node can also write its own messages in-process.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from . import schemas
from .mcap_file import COMPRESSIONS, McapFileWriter
from .metadata import TopicInfo, bag_metadata, qos_profile, qos_yaml, write_metadata

__all__ = ["BagWriter", "ClosedBag", "WriterError", "cdr_stamp_ns", "write_bag"]

_STAMP_LE = struct.Struct("<iI").unpack_from  # builtin_interfaces/Time after the header
_STAMP_BE = struct.Struct(">iI").unpack_from


class WriterError(RuntimeError):
    """The bag cannot be written as asked; the message says why."""


def cdr_stamp_ns(data: bytes | memoryview) -> int:
    """Stamp (ns) of a CDR message whose first field is builtin_interfaces/Time (directly
    or as std_msgs/Header.stamp): int32 sec, uint32 nanosec after the 4-byte header."""
    if len(data) < 12:
        raise ValueError("CDR payload shorter than encapsulation header + stamp")
    # encapsulation kind: 0x0001 CDR_LE, 0x0000 CDR_BE
    sec, nsec = (_STAMP_LE if data[1] & 1 else _STAMP_BE)(data, 4)
    return sec * 1_000_000_000 + nsec


@dataclass(frozen=True)
class ClosedBag:
    """What a closed bag holds: folder, .mcap path and messages written per topic."""

    path: Path
    mcap_path: Path
    message_count: int
    counts: dict[str, int]


@dataclass
class _Topic:
    info: TopicInfo
    channel_id: int
    stamped: bool


class BagWriter:
    """Write serialized messages of known ROS 2 types into a new bag folder.

    Parameters
    ----------
    folder : path
        The bag folder; it must not exist yet or be empty.
    compression : {"zstd", "lz4", "none"}
        Chunk compression.
    chunk_size : int
        Uncompressed bytes per chunk (the unit a reader can lose when a file is cut).
    search : paths
        Extra share roots for .msg lookup (see ``schemas.find_definition``).
    """

    def __init__(self, folder: str | Path, *, compression: str = "zstd",
                 chunk_size: int = 1 << 20, search: Sequence[str | Path] = (),
                 ros_distro: str = "jazzy") -> None:
        self.path = Path(folder)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise WriterError(f"{self.path}: exists and is not an empty folder")
        if compression not in COMPRESSIONS:
            raise WriterError(f"compression {compression!r} not in {sorted(COMPRESSIONS)}")
        self.path.mkdir(parents=True, exist_ok=True)
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._search = tuple(str(p) for p in search)
        self._distro = ros_distro
        self._fh = open(self.mcap_path, "wb")  # noqa: SIM115 - closed in close()
        self._mcap = McapFileWriter(self._fh, profile="ros2", library="nctf_bringup",
                                    compression=compression, chunk_size=chunk_size)
        self._add_message = self._mcap.add_message
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._by_channel: dict[int, _Topic] = {}  # emptied on close: write then refuses
        self._custom: dict[str, str] = {}
        self._last_ns = 0
        self._closed: ClosedBag | None = None

    # -- topics --------------------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str,
                  qos: Sequence[Mapping[str, Any]] | None = None,
                  stamped: bool | None = None) -> int:
        """Register a topic (once) and return its channel id.

        ``qos``: offered QoS profiles (rosbag2 dicts, see ``metadata.qos_profile``);
        default one reliable/volatile profile. ``stamped``: take log_time from the header
        stamp; default: yes when the type starts with a Header/Time.
        """
        if topic in self._topics:
            t = self._topics[topic]
            if t.info.type != schemas.normalize_type(type_name):
                raise WriterError(f"{topic}: already added with type {t.info.type}")
            return t.channel_id
        type_name = schemas.normalize_type(type_name)
        if type_name not in self._schemas:
            text = schemas.message_definition(type_name, self._search)
            self._schemas[type_name] = self._mcap.add_schema(
                type_name, "ros2msg", text.encode("utf-8"))
        profiles = [dict(q) for q in (qos if qos is not None else [qos_profile()])]
        thash = schemas.type_hash(type_name, self._search)
        if self._closed is not None:
            raise WriterError(f"{self.path}: already closed")
        cid = self._mcap.add_channel(
            topic, "cdr", self._schemas[type_name],
            {"offered_qos_profiles": qos_yaml(profiles), "topic_type_hash": thash})
        if stamped is None:
            stamped = schemas.stamp_first(type_name, self._search)
        t = _Topic(TopicInfo(topic, type_name, 0, profiles, thash), cid, bool(stamped))
        self._topics[topic] = t
        self._by_channel[cid] = t
        return cid

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        return {name: t.info.message_count for name, t in self._topics.items()}

    # -- messages ------------------------------------------------------------------------
    def write(self, channel_id: int, data: bytes, log_time_ns: int | None = None,
              publish_time_ns: int | None = None) -> int:
        """Write one CDR message; returns the log time used (ns).

        ``log_time_ns`` None: the header stamp for stamped topics, else the latest time
        written so far.
        """
        t = self._by_channel.get(channel_id)
        if t is None:
            if self._closed is not None:
                raise WriterError(f"{self.path}: already closed")
            raise WriterError(f"unknown channel id {channel_id}")
        if type(data) is not bytes:
            data = bytes(data)  # kept until its chunk closes: no mutable buffer
        if log_time_ns is None:
            if t.stamped:  # cdr_stamp_ns inlined (a call is a tenth of this method)
                if len(data) < 12:
                    raise ValueError("CDR payload shorter than encapsulation header + stamp")
                sec, nsec = (_STAMP_LE if data[1] & 1 else _STAMP_BE)(data, 4)
                log_time_ns = sec * 1_000_000_000 + nsec
            else:
                log_time_ns = self._last_ns
        if log_time_ns > self._last_ns:
            self._last_ns = log_time_ns
        info = t.info
        seq = info.message_count
        info.message_count = seq + 1
        self._add_message(channel_id, log_time_ns,
                          log_time_ns if publish_time_ns is None else publish_time_ns,
                          seq, data)
        return log_time_ns

    # -- annotations ---------------------------------------------------------------------
    def add_metadata(self, name: str, values: Mapping[str, Any], custom: bool = True) -> None:
        """An MCAP metadata record (string map); with ``custom`` also kept for
        metadata.yaml custom_data under ``name.key``. Non-strings are stored as YAML."""
        flat = {str(k): v if isinstance(v, str) else yaml.safe_dump(v).strip()
                for k, v in values.items()}
        self._mcap.add_metadata(name, flat)
        if custom:
            self._custom.update({f"{name}.{k}": v for k, v in flat.items()})

    # -- closing -------------------------------------------------------------------------
    def close(self, extra_counts: Mapping[str, int] | None = None) -> ClosedBag:
        """Finish the MCAP file (indexes, summary) and write metadata.yaml; idempotent.

        ``extra_counts``: received counts per topic to store in custom_data next to the
        written ones (a recorder's own loss check).
        """
        if self._closed is not None:
            return self._closed
        if extra_counts:
            self._custom.update({f"received.{k}": str(v) for k, v in extra_counts.items()})
        infos = [t.info for t in self._topics.values()]
        t_min, t_max = self._mcap.time_range
        doc = bag_metadata(self.mcap_path.name, infos, t_min, t_max,
                           self._custom, ros_distro=self._distro)
        inner = doc["rosbag2_bagfile_information"]
        self._mcap.add_metadata("rosbag2", {
            "serialized_metadata": yaml.safe_dump(inner, default_flow_style=False,
                                                  sort_keys=False),
            "ROS_DISTRO": self._distro,
        })
        self._mcap.finish()
        self._fh.close()
        self._by_channel = {}
        write_metadata(self.path, doc)
        self._closed = ClosedBag(self.path, self.mcap_path, inner["message_count"],
                                 self.counts)
        return self._closed

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_bag(folder: str | Path, topics: Mapping[str, str],
              messages: Iterable[tuple[str, bytes]], **kwargs: Any) -> ClosedBag:
    """Convenience: write ``(topic, cdr)`` pairs for ``topics`` {name: type} and close."""
    with BagWriter(folder, **kwargs) as w:
        ids = {name: w.add_topic(name, typ) for name, typ in topics.items()}
        for topic, data in messages:
            w.write(ids[topic], data)
    return w.close()
