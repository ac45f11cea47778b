"""A small MCAP file writer (https://mcap.dev/spec), fast on the per-message path.

Why its own: the stage records four per-sample topics at 5 kHz (20,000+ messages/s) in
the control loop's process and thread. The ``mcap`` package's pure-Python writer cost
about 20 us per message there (a ``Message`` object, index bookkeeping, six small
``struct.pack`` calls into a BytesIO and a seek back to patch the record length).
Here one message costs one precompiled ``struct.pack`` of its 31-byte record header,
two list appends (header, payload) and one ``array.extend`` of its (channel, log time,
offset) triple. When the chunk closes its records are joined once, and numpy turns the
triples into the Message Index records' (log time, offset) pairs (write order), the
chunk's time bounds and the per-channel counts; nothing else is kept per message.
Subclassing ``mcap.writer.Writer`` instead would mean reaching into its name-mangled
private attributes, which any release may rename.

What is written (every record and CRC of the spec the readers use):

- magic, Header (profile, library);
- data section: Schema and Channel records when added (outside chunks, so a reader of a
  cut file meets them before any chunk that needs them), Chunks (zstd, lz4 or none;
  CRC-32 of the uncompressed records) each directly followed by one Message Index
  record per channel it holds, Metadata records, DataEnd with the data section's
  CRC-32 (``mcap`` 1.6 wrote 0, "not computed"; its StreamReader checks a non-zero one);
- summary: Schema, Channel, Statistics, Chunk Index and Metadata Index groups, then one
  Summary Offset per group; Footer with the summary CRC-32; magic.

A chunk closes once its uncompressed records exceed ``chunk_size`` bytes (after the
message that crossed it, as ``mcap``'s writer did) and is written and flushed at once,
so a killed process leaves a file whose every closed chunk a sequential reader can
read. Times are ns; sizes and offsets bytes.
"""

from __future__ import annotations

import struct
import zlib
from array import array
from collections.abc import Mapping
from typing import BinaryIO

import numpy as np

__all__ = ["COMPRESSIONS", "MAGIC", "McapFileWriter"]

MAGIC = b"\x89MCAP0\r\n"

# Opcodes (spec "Records").
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_MESSAGE_INDEX, _CHUNK_INDEX, _STATISTICS, _METADATA = 0x07, 0x08, 0x0B, 0x0C
_METADATA_INDEX, _SUMMARY_OFFSET, _DATA_END = 0x0D, 0x0E, 0x0F

# opcode, record length, channel_id, sequence, log_time, publish_time (then the payload)
_MSG_HEAD = struct.Struct("<BQHIQQ")
_MSG_FIXED = _MSG_HEAD.size - 9  # record length = 22 + payload bytes
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_RECORD = struct.Struct("<BQ")
_SEQ_MASK = 0xFFFFFFFF  # sequence is uint32 in MCAP; a longer recording wraps it
_LE_U64 = np.dtype("<u8")


def _zstd() -> object:
    import zstandard

    # Level 1, not zstandard's default 3 (what mcap's writer used): on the graph's CDR
    # mix it gave 119,067 bytes per MiB of records against 120,060, at 70 % of the CPU
    # (3.8 ms against 5.4 ms per MiB here, ~0.43 us per message against 0.61).
    return zstandard.ZstdCompressor(level=1).compress


def _lz4() -> object:
    import lz4.frame

    return lz4.frame.compress


# Chunk compression name (as stored in the Chunk record) -> factory of a compress function.
COMPRESSIONS = {"zstd": _zstd, "lz4": _lz4, "none": None}


def _string(text: str) -> bytes:
    raw = text.encode("utf-8")
    return _U32.pack(len(raw)) + raw


def _map(values: Mapping[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in values.items())
    return _U32.pack(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _RECORD.pack(opcode, len(body)) + body


class McapFileWriter:
    """Write one MCAP file to a binary stream opened for writing at its start.

    Call ``add_schema``/``add_channel`` before the channel's first ``add_message``;
    ``finish`` writes the summary and footer (the stream stays open).
    """

    def __init__(self, stream: BinaryIO, *, profile: str = "", library: str = "",
                 compression: str = "zstd", chunk_size: int = 1 << 20) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression {compression!r} not in {sorted(COMPRESSIONS)}")
        factory = COMPRESSIONS[compression]
        self._compress = factory() if factory is not None else None
        self._compression = b"" if factory is None else compression.encode()
        self._chunk_size = int(chunk_size)
        self._stream = stream
        self._offset = 0  # bytes written to the stream
        self._crc = 0  # CRC-32 of the data section so far
        self._schemas: list[bytes] = []  # Schema records, for the summary
        self._channels: dict[int, bytes] = {}  # Channel records, for the summary
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}  # messages per channel in closed chunks
        self._t_min = 2**64
        self._t_max = -1
        # The open chunk: its records, their length, and per message the (channel,
        # log_time, offset in the chunk) triple its Message Index entry is made of.
        self._parts: list[bytes] = []
        self._append = self._parts.append
        self._pos = 0
        self._entries = array("Q")
        self._entry = self._entries.extend
        self._finished = False
        self._write(MAGIC + _record(_HEADER, _string(profile) + _string(library)))

    # -- data section --------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._crc = zlib.crc32(data, self._crc)
        self._offset += len(data)

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """A Schema record; returns its id (1, 2, ...)."""
        sid = len(self._schemas) + 1
        rec = _record(_SCHEMA, struct.pack("<H", sid) + _string(name) + _string(encoding)
                      + _U32.pack(len(data)) + bytes(data))
        self._schemas.append(rec)
        self._write(rec)
        return sid

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: Mapping[str, str]) -> int:
        """A Channel record; returns its id (1, 2, ...)."""
        cid = len(self._channels) + 1
        if cid > 0xFFFF:
            raise ValueError("MCAP channel ids are uint16: at most 65535 channels")
        rec = _record(_CHANNEL, struct.pack("<HH", cid, schema_id) + _string(topic)
                      + _string(message_encoding) + _map(metadata))
        self._channels[cid] = rec
        self._counts[cid] = 0
        self._write(rec)
        return cid

    def add_message(self, channel_id: int, log_time: int, publish_time: int,
                    sequence: int, data: bytes) -> None:
        """One Message record into the open chunk (``data`` kept by reference: bytes).

        Hot path: keep it to the pack, the appends and the size check.
        """
        n = len(data)
        head = _MSG_HEAD.pack(_MESSAGE, _MSG_FIXED + n, channel_id, sequence & _SEQ_MASK,
                              log_time, publish_time)  # raises before any state changes
        pos = self._pos
        self._entry((channel_id, log_time, pos))
        self._append(head)
        self._append(data)
        pos += 31 + n
        self._pos = pos
        if pos > self._chunk_size:
            self._close_chunk()

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """A Metadata record (string map) and its index entry."""
        rec = _record(_METADATA, _string(name) + _map(values))
        self._metadata_indexes.append(_record(
            _METADATA_INDEX, struct.pack("<QQ", self._offset, len(rec)) + _string(name)))
        self._write(rec)

    def flush(self) -> None:
        """Close the open chunk (if it holds messages) and flush the stream."""
        self._close_chunk()
        self._stream.flush()

    def _close_chunk(self) -> None:
        if not self._parts:
            return
        raw = b"".join(self._parts)
        self._parts.clear()
        self._pos = 0
        data = self._compress(raw) if self._compress is not None else raw
        entries = np.frombuffer(self._entries, dtype=np.uint64).reshape(-1, 3)
        self._entries = array("Q")  # the old one stays with `entries` (a view of it)
        self._entry = self._entries.extend
        t_lo, t_hi = int(entries[:, 1].min()), int(entries[:, 1].max())
        channel = entries[:, 0]
        per_channel = np.bincount(channel)
        indexes: list[tuple[int, bytes]] = []
        for cid in np.flatnonzero(per_channel).tolist():  # a few channels: a mask each
            self._counts[cid] += int(per_channel[cid])
            body = entries[channel == cid, 1:].astype(_LE_U64, copy=False).tobytes()
            indexes.append((cid, _record(_MESSAGE_INDEX, struct.pack("<HI", cid, len(body))
                                         + body)))
        self._t_min = min(self._t_min, t_lo)
        self._t_max = max(self._t_max, t_hi)
        body = (struct.pack("<QQQI", t_lo, t_hi, len(raw), zlib.crc32(raw))
                + _U32.pack(len(self._compression)) + self._compression
                + _U64.pack(len(data)))
        head = _RECORD.pack(_CHUNK, len(body) + len(data)) + body
        start = self._offset
        length = len(head) + len(data)
        at = start + length
        offsets = []
        for cid, rec in indexes:
            offsets.append(struct.pack("<HQ", cid, at))
            at += len(rec)
        index_length = at - start - length
        offset_map = b"".join(offsets)
        self._chunk_indexes.append(_record(_CHUNK_INDEX, (
            struct.pack("<QQQQI", t_lo, t_hi, start, length, len(offset_map)) + offset_map
            + _U64.pack(index_length) + _U32.pack(len(self._compression))
            + self._compression + struct.pack("<QQ", len(data), len(raw)))))
        self._write(b"".join([head, data, *(rec for _cid, rec in indexes)]))
        self._stream.flush()  # a killed process keeps every closed chunk

    # -- summary -------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        """Messages written so far (closed chunks and the open one)."""
        return sum(self._counts.values()) + len(self._entries) // 3

    @property
    def time_range(self) -> tuple[int, int]:
        """(earliest, latest) log time written so far; (0, 0) before any message."""
        lo, hi = self._t_min, self._t_max
        if self._entries:
            times = np.frombuffer(self._entries, dtype=np.uint64)[1::3]
            lo, hi = min(lo, int(times.min())), max(hi, int(times.max()))
        return (lo, hi) if hi >= 0 else (0, 0)

    def finish(self) -> None:
        """Close the open chunk, write DataEnd, the summary and the footer; idempotent."""
        if self._finished:
            return
        self._close_chunk()
        self._stream.write(_record(_DATA_END, _U32.pack(self._crc)))
        self._offset += 9 + 4
        summary_start = self._offset
        counts = {cid: n for cid, n in self._counts.items() if n}
        total = sum(counts.values())
        stats = (struct.pack("<QHIIIIQQ", total, len(self._schemas), len(self._channels),
                             0, len(self._metadata_indexes), len(self._chunk_indexes),
                             self._t_min if total else 0, self._t_max if total else 0)
                 + _U32.pack(10 * len(counts))
                 + b"".join(struct.pack("<HQ", c, n) for c, n in counts.items()))
        groups = [(_SCHEMA, self._schemas), (_CHANNEL, list(self._channels.values())),
                  (_STATISTICS, [_record(_STATISTICS, stats)]),
                  (_CHUNK_INDEX, self._chunk_indexes),
                  (_METADATA_INDEX, self._metadata_indexes)]
        parts: list[bytes] = []
        offsets: list[bytes] = []
        at = summary_start
        for opcode, records in groups:
            if not records:
                continue
            group = b"".join(records)
            offsets.append(_record(_SUMMARY_OFFSET, struct.pack("<BQQ", opcode, at,
                                                                len(group))))
            parts.append(group)
            at += len(group)
        summary_offset_start = at
        parts.extend(offsets)
        summary = b"".join(parts)
        footer_head = _RECORD.pack(_FOOTER, 8 + 8 + 4) + struct.pack(
            "<QQ", summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._stream.write(summary + footer_head + _U32.pack(crc) + MAGIC)
        self._stream.flush()
        self._finished = True
