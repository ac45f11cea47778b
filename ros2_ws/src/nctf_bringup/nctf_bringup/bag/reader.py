"""Read a rosbag2 MCAP bag from the bag alone, with clear errors; no rclpy.

The normal path seeks through the MCAP summary (chunk indexes) and yields messages in
log-time order; ``payloads`` gives a topic's messages all at once instead (each chunk
decompressed once, the records located through the message indexes with numpy), for
the vectorised decoding of bag.columns. A bag that was cut short or damaged has no
usable summary: then the file is read record by record from the start, each chunk
decompressed on its own, and everything up to the damage (and any intact chunk after
it, when the record framing survives) is returned in time order; every problem met is
kept in ``problems`` with the file and byte offset. Types are decoded with rosbags from
the schemas stored in the bag, so the project need not be installed to analyse a bag.
"""

from __future__ import annotations

import struct
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader, breakup_chunk
from mcap.records import Channel, Chunk, ChunkIndex, Message, Schema
from mcap.stream_reader import StreamReader, get_chunk_data_stream

from .metadata import METADATA_FILE, MetadataError, read_metadata

__all__ = ["BagError", "BagReader", "MissingTopicError", "Payloads", "RawMessage",
           "TopicSummary", "rows_at"]


class BagError(RuntimeError):
    """The bag cannot be read (at all, or as asked); the message names the problem."""


class MissingTopicError(BagError):
    """A topic the analysis needs is not in the bag."""


@dataclass(frozen=True)
class RawMessage:
    """One serialized message as stored: topic, type, times (ns), CDR bytes, sequence."""

    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    sequence: int


@dataclass(frozen=True)
class Payloads:
    """The serialized messages of one topic in log-time order, as offsets into one byte
    buffer: numpy can then read a field of every message at once (bag.columns) instead
    of one Python object per message."""

    topic: str
    type: str
    buffer: np.ndarray
    """uint8; may hold other topics' bytes too (the decompressed chunks, shared)."""
    starts: np.ndarray
    """int64: offset in ``buffer`` of each message's CDR bytes."""
    lengths: np.ndarray
    """int64: each message's CDR length."""
    log_time_ns: np.ndarray
    """int64: each message's log time."""

    def __len__(self) -> int:
        return int(self.starts.size)

    def data(self, i: int) -> bytes:
        """The CDR bytes of message ``i``."""
        a = int(self.starts[i])
        return self.buffer[a:a + int(self.lengths[i])].tobytes()


@dataclass
class TopicSummary:
    """A topic as the bag knows it."""

    name: str
    type: str
    message_count: int
    metadata: dict[str, str] = field(default_factory=dict)


# What a damaged file can raise while parsed: mcap's own errors, short reads, and the
# decompressors' errors (zstandard.ZstdError, lz4's RuntimeError) which share no base.
_READ_ERRORS: tuple[type[BaseException], ...] = (
    McapError, EOFError, struct.error, ValueError, OSError, KeyError, IndexError,
    RuntimeError)
try:
    from zstandard import ZstdError

    _READ_ERRORS += (ZstdError,)
except ImportError:  # pragma: no cover - mcap depends on zstandard
    pass


class BagReader:
    """A bag folder (or a bare .mcap file) opened for reading.

    Attributes
    ----------
    path : Path
        The folder (or file) given.
    mcap_path : Path
        The MCAP file read.
    metadata : dict or None
        ``rosbag2_bagfile_information`` of metadata.yaml, None if missing or unreadable.
    problems : list of str
        What was wrong with the bag; empty for a sound bag.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.problems: list[str] = []
        self.metadata: dict[str, Any] | None = None
        self.mcap_path = self._locate()
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._counts: dict[int, int] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._seekable = False
        self._fallback: list[RawMessage] | None = None
        self._typestore: Any = None
        self._open()

    # -- opening -------------------------------------------------------------------------
    def _locate(self) -> Path:
        if not self.path.exists():
            raise BagError(f"{self.path}: no such bag folder or file")
        if self.path.is_file():
            if self.path.suffix != ".mcap":
                raise BagError(f"{self.path}: not an .mcap file or a bag folder")
            return self.path
        try:
            self.metadata = read_metadata(self.path)
        except MetadataError as exc:
            self.problems.append(str(exc))
        if self.metadata is not None:
            if self.metadata.get("storage_identifier") != "mcap":
                raise BagError(f"{self.path / METADATA_FILE}: storage "
                               f"{self.metadata.get('storage_identifier')!r} is not mcap")
            files = [self.path / f for f in self.metadata.get("relative_file_paths", [])]
            present = [f for f in files if f.is_file()]
            if len(present) != len(files):
                missing = [str(f) for f in files if not f.is_file()]
                self.problems.append(f"{self.path}: files listed in {METADATA_FILE} are "
                                     f"missing: {missing}")
            if len(present) > 1:
                raise BagError(f"{self.path}: split bags ({len(present)} files) are not "
                               "supported by this reader")
            if present:
                return present[0]
        found = sorted(self.path.glob("*.mcap"))
        if not found:
            raise BagError(f"{self.path}: no .mcap file in the bag folder")
        if len(found) > 1:
            raise BagError(f"{self.path}: {len(found)} .mcap files and no usable "
                           f"{METADATA_FILE} to say which to read")
        return found[0]

    def _open(self) -> None:
        with open(self.mcap_path, "rb") as fh:
            magic = fh.read(8)
        if magic[:5] != b"\x89MCAP":
            raise BagError(f"{self.mcap_path}: not an MCAP file (bad magic {magic[:8]!r})")
        try:
            with open(self.mcap_path, "rb") as fh:
                summary = SeekingReader(fh).get_summary()
            if summary is None or summary.statistics is None or not summary.chunk_indexes \
                    and summary.statistics.message_count:
                raise McapError("no summary section")
            self._schemas = dict(summary.schemas)
            self._channels = dict(summary.channels)
            self._counts = dict(summary.statistics.channel_message_counts)
            self._chunk_indexes = sorted(summary.chunk_indexes,
                                         key=lambda c: c.chunk_start_offset)
            self._seekable = True
        except _READ_ERRORS as exc:
            self.problems.append(f"{self.mcap_path}: summary unreadable ({_why(exc)}); "
                                 "reading the file sequentially up to the damage")
            self._fallback = self._read_sequentially()
        self._check_metadata_counts()

    def _read_sequentially(self) -> list[RawMessage]:
        """Every message of every intact chunk, in log-time order."""
        out: list[RawMessage] = []
        size = self.mcap_path.stat().st_size
        with open(self.mcap_path, "rb") as fh:
            reader = StreamReader(fh, emit_chunks=True)
            records = reader.records
            while True:
                pos = fh.tell()
                try:
                    rec = next(records)
                except StopIteration:
                    break
                except _READ_ERRORS as exc:
                    self.problems.append(
                        f"{self.mcap_path}: truncated or corrupt at byte {pos} of {size} "
                        f"({_why(exc)}); {len(out)} messages before it were read")
                    break
                if isinstance(rec, Chunk):
                    try:
                        inner = breakup_chunk(rec, validate_crc=True)
                    except _READ_ERRORS as exc:
                        self.problems.append(f"{self.mcap_path}: chunk at byte {pos} is "
                                             f"corrupt ({_why(exc)}); skipped")
                        continue
                    for r in inner:
                        self._take(r, out)
                else:
                    self._take(rec, out)
        out.sort(key=lambda m: m.log_time_ns)
        per_topic = Counter(m.topic for m in out)
        self._counts = {cid: per_topic[ch.topic] for cid, ch in self._channels.items()}
        return out

    def _take(self, rec: Any, out: list[RawMessage]) -> None:
        if isinstance(rec, Schema):
            self._schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            self._channels[rec.id] = rec
        elif isinstance(rec, Message):
            ch = self._channels.get(rec.channel_id)
            if ch is None:
                self.problems.append(f"{self.mcap_path}: message on unknown channel "
                                     f"{rec.channel_id}; skipped")
                return
            out.append(RawMessage(ch.topic, self._type_of(ch), rec.log_time,
                                  rec.publish_time, bytes(rec.data), rec.sequence))

    def _check_metadata_counts(self) -> None:
        if self.metadata is None:
            return
        stored = {t.name: t.message_count for t in self.topics.values()}
        for entry in self.metadata.get("topics_with_message_count", []):
            name = entry.get("topic_metadata", {}).get("name")
            want = int(entry.get("message_count", 0))
            got = stored.get(name, 0)
            if got != want:
                self.problems.append(f"{self.mcap_path}: {name} has {got} messages, "
                                     f"{METADATA_FILE} says {want}")

    def _type_of(self, ch: Channel) -> str:
        s = self._schemas.get(ch.schema_id)
        return s.name if s is not None else ""

    # -- what is in it -------------------------------------------------------------------
    @property
    def complete(self) -> bool:
        """True when nothing was wrong with the bag."""
        return not self.problems

    @property
    def topics(self) -> dict[str, TopicSummary]:
        """Topics of the bag, with the messages actually readable per topic."""
        return {ch.topic: TopicSummary(ch.topic, self._type_of(ch),
                                       int(self._counts.get(cid, 0)), dict(ch.metadata))
                for cid, ch in self._channels.items()}

    def require(self, topics: Iterable[str]) -> None:
        """Raise MissingTopicError naming every topic in ``topics`` the bag lacks (or
        holds no readable message of)."""
        have = {name for name, t in self.topics.items() if t.message_count > 0}
        missing = [t for t in topics if t not in have]
        if missing:
            raise MissingTopicError(
                f"{self.path}: missing topic(s) {', '.join(missing)} "
                f"(the bag has {', '.join(sorted(have)) or 'no messages'})")

    def messages(self, topics: Sequence[str] | None = None) -> Iterator[RawMessage]:
        """Serialized messages in log-time order (optionally of ``topics`` only)."""
        want = None if topics is None else set(topics)
        if self._fallback is not None:
            for m in self._fallback:
                if want is None or m.topic in want:
                    yield m
            return
        with open(self.mcap_path, "rb") as fh:
            reader = SeekingReader(fh)
            try:
                for schema, ch, msg in reader.iter_messages(
                        topics=None if want is None else sorted(want), log_time_order=True):
                    yield RawMessage(ch.topic, schema.name if schema else "", msg.log_time,
                                     msg.publish_time, bytes(msg.data), msg.sequence)
            except _READ_ERRORS as exc:
                raise BagError(f"{self.mcap_path}: corrupt chunk while reading "
                               f"({_why(exc)})") from exc

    def payloads(self, topics: Sequence[str]) -> dict[str, Payloads]:
        """Every message of each of ``topics`` at once, in log-time order (ties in file
        order, as ``messages`` yields them); a topic the bag lacks has none.

        Each chunk holding one of the topics is decompressed once; its records are found
        through the chunk's message indexes (read with numpy, a record walk for a chunk
        without them), and the shared buffer is every such chunk's records end to end.
        """
        if self._fallback is not None:
            return {t: self._payloads_of_list(t) for t in topics}
        want = {cid: ch.topic for cid, ch in self._channels.items() if ch.topic in topics}
        pieces: list[bytes] = []
        found: dict[int, list[np.ndarray]] = {cid: [] for cid in want}
        ends: dict[int, list[np.ndarray]] = {cid: [] for cid in want}
        base = 0
        with open(self.mcap_path, "rb") as fh:
            for ci in self._chunk_indexes:
                chans = [c for c in want if c in ci.message_index_offsets] \
                    if ci.message_index_offsets else list(want)
                if not chans:
                    continue
                try:
                    fh.seek(ci.chunk_start_offset + 1 + 8)
                    chunk = Chunk.read(ReadDataStream(fh))
                    stream, size = get_chunk_data_stream(chunk)
                    records = stream.read(size)
                    if ci.message_index_offsets:
                        fh.seek(ci.chunk_start_offset + ci.chunk_length)
                        index = fh.read(ci.message_index_length)
                        offs = _index_offsets(index, ci, chans)
                    else:
                        offs = _walk_records(records, chans)
                except _READ_ERRORS as exc:
                    raise BagError(f"{self.mcap_path}: corrupt chunk at byte "
                                   f"{ci.chunk_start_offset} while reading "
                                   f"({_why(exc)})") from exc
                for cid, off in offs.items():
                    found[cid].append(base + off)
                    ends[cid].append(np.full(off.size, base + len(records), np.int64))
                pieces.append(records)
                base += len(records)
        buf = np.frombuffer(b"".join(pieces), np.uint8)
        out = {}
        for topic in topics:  # a topic may have several channels (one per publisher QoS)
            cids = [c for c, t in want.items() if t == topic]
            rec = np.concatenate([np.zeros(0, np.int64)] + [r for c in cids for r in found[c]])
            end = np.concatenate([np.zeros(0, np.int64)] + [e for c in cids for e in ends[c]])
            cid = np.concatenate([np.zeros(0, np.int64)] + [
                np.full(r.size, c, np.int64) for c in cids for r in found[c]])
            typ = self._type_of(self._channels[cids[0]]) if cids else ""
            out[topic] = self._payloads_of_records(topic, typ, cid, buf, rec, end)
        return out

    def _payloads_of_records(self, topic: str, typ: str, cid: np.ndarray, buf: np.ndarray,
                             rec: np.ndarray, end: np.ndarray) -> Payloads:
        """Payloads of the Message records at ``rec`` (their chunk ending at ``end``),
        checked to be Message records of channel ``cid`` inside their chunk."""
        if rec.size == 0:
            return Payloads(topic, typ, buf, *(np.zeros(0, np.int64),) * 3)
        ok = rec + 31 <= end  # opcode, length, channel, sequence, log and publish time
        head = np.where(ok, rec, 0)
        if buf.size < 31:
            ok[:] = False
        else:
            view = rows_at(buf, head, 31)
            length = view[:, 1:9].copy().view("<u8").ravel().astype(np.int64)
            channel = view[:, 9:11].copy().view("<u2").ravel()
            log_time = view[:, 15:23].copy().view("<u8").ravel().astype(np.int64)
            ok &= (view[:, 0] == 0x05) & (channel == cid) & (length >= 22) & \
                (rec + 9 + length <= end)
        if not np.all(ok):
            bad = int(rec[~ok][0])
            raise BagError(f"{self.mcap_path}: corrupt chunk while reading (the message "
                           f"index of {topic} points at no message record of it, at byte "
                           f"{bad} of the decompressed chunks)")
        order = np.lexsort((rec, log_time))
        return Payloads(topic, typ, buf, rec[order] + 31, length[order] - 22,
                        log_time[order])

    def _payloads_of_list(self, topic: str) -> Payloads:
        """Payloads of a damaged bag's messages (already read, in log-time order)."""
        msgs = [m for m in self._fallback or () if m.topic == topic]
        lengths = np.fromiter((len(m.data) for m in msgs), np.int64, len(msgs))
        times = np.fromiter((m.log_time_ns for m in msgs), np.int64, len(msgs))
        typ = msgs[0].type if msgs else next(
            (self._type_of(c) for c in self._channels.values() if c.topic == topic), "")
        return Payloads(topic, typ, np.frombuffer(b"".join(m.data for m in msgs), np.uint8),
                        np.cumsum(lengths) - lengths, lengths, times)

    # -- decoding ------------------------------------------------------------------------
    def typestore(self) -> Any:
        """A rosbags typestore holding every type defined by the bag's schemas."""
        if self._typestore is None:
            from rosbags.typesys import Stores, get_types_from_msg, get_typestore

            store = get_typestore(Stores.EMPTY)
            for s in self._schemas.values():
                if s.encoding != "ros2msg":
                    self.problems.append(f"{self.mcap_path}: schema {s.name} has encoding "
                                         f"{s.encoding!r}, not ros2msg; not decodable")
                    continue
                try:
                    store.register(get_types_from_msg(s.data.decode("utf-8"), s.name))
                except Exception as exc:  # rosbags raises several parser errors
                    raise BagError(f"{self.mcap_path}: schema {s.name} does not parse "
                                   f"({_why(exc)})") from exc
            self._typestore = store
        return self._typestore

    def decode(self, msg: RawMessage) -> Any:
        """Typed deserialisation of one message with the bag's own definitions."""
        return self.typestore().deserialize_cdr(msg.data, msg.type)

    def decoded(self, topics: Sequence[str] | None = None) -> Iterator[tuple[RawMessage, Any]]:
        """(raw, typed) pairs in log-time order."""
        store = self.typestore()
        for m in self.messages(topics):
            yield m, store.deserialize_cdr(m.data, m.type)


def rows_at(buf: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """(n, length) uint8: the message at each start, copied into one dense block.

    Messages a writer put at a constant distance from each other (the usual case: the
    per-sample topics take turns in a chunk) are copied as one strided view per such run,
    several times faster than a gather; the rest are gathered at once.
    """
    n = starts.size
    out = np.empty((n, length), np.uint8)
    if n == 0 or length == 0:
        return out
    d = np.diff(starts)
    head = np.ones(n, bool)  # head[t]: message t starts a run
    head[1:] = d < length
    head[2:] |= d[1:] != d[:-1]
    heads = np.flatnonzero(head)
    sizes = np.diff(np.append(heads, n))
    runs = sizes >= 8
    short = np.repeat(~runs, sizes)
    if short.any():
        out[short] = np.lib.stride_tricks.sliding_window_view(buf, length)[starts[short]]
    for a, m in zip(heads[runs].tolist(), sizes[runs].tolist(), strict=True):
        out[a:a + m] = np.ndarray((m, length), np.uint8, buf, int(starts[a]),
                                  (int(starts[a + 1] - starts[a]), 1))
    return out


def _index_offsets(index: bytes, ci: ChunkIndex, chans: list[int]) -> dict[int, np.ndarray]:
    """Record offsets (in the decompressed chunk) of ``chans``' messages, from the
    MessageIndex records that follow the chunk: opcode 0x07, uint64 length, uint16
    channel, uint32 byte length, then (uint64 log time, uint64 offset) pairs."""
    start = ci.chunk_start_offset + ci.chunk_length
    out = {}
    for cid in chans:
        at = ci.message_index_offsets[cid] - start
        op, _length, channel, nbytes = struct.unpack_from("<BQHI", index, at)
        if op != 0x07 or channel != cid or at + 15 + nbytes > len(index):
            raise McapError(f"no message index of channel {cid} at byte "
                            f"{ci.message_index_offsets[cid]}")
        pairs = np.frombuffer(index, "<u8", count=nbytes // 8, offset=at + 15)
        out[cid] = pairs[1::2].astype(np.int64)
    return out


def _walk_records(records: bytes, chans: list[int]) -> dict[int, np.ndarray]:
    """Record offsets of ``chans``' messages in a chunk that has no message indexes."""
    want = set(chans)
    out: dict[int, list[int]] = {c: [] for c in chans}
    pos, n = 0, len(records)
    while pos + 9 <= n:
        op, length = struct.unpack_from("<BQ", records, pos)
        if op == 0x05:
            cid = struct.unpack_from("<H", records, pos + 9)[0]
            if cid in want:
                out[cid].append(pos)
        pos += 9 + length
    return {c: np.asarray(v, dtype=np.int64) for c, v in out.items()}


def _why(exc: BaseException) -> str:
    text = str(exc) or exc.__class__.__name__
    return f"{exc.__class__.__name__}: {text}" if text != exc.__class__.__name__ else text
