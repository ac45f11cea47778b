"""Columns of a topic's messages, decoded all at once with numpy; no rclpy.

Why: a main-job bag holds ~1.7 M per-sample messages (StageState, StageTruth,
CurrentCommand, ControllerState at 5 kHz); one Python deserialisation per message took
most of the 90 s the paper table and the figures each spent on the bag. These types are
flat (a Header, primitives and strings), so the CDR offset of every field follows from
the lengths of the strings before it; numpy finds those lengths for every message at
once, then reads each field of every message with one gather.

The layout comes from the bag's own schema (``BagReader.typestore``), as the general
decoder's does, so a bag recorded with an older definition decodes by that definition.
Vectorised: little-endian CDR (encapsulation 00 01) with any frame_id, mode, fault or
other string. Everything else — big endian, a string without its terminator or not
UTF-8, a length that does not match the layout, a type with arrays or sequences — goes
message by message through the general decoder (rosbags, ``deserialize_cdr``), which
gives the same values or raises the same error as before. Values equal the general
decoder's: bool is "byte != 0", strings are the UTF-8 text before the terminator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from operator import attrgetter
from typing import Any

import numpy as np

from .reader import BagError, BagReader, Payloads

__all__ = ["Columns", "decode", "flat_fields", "read_columns"]

_SIZES = {"bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
          "int32": 4, "uint32": 4, "int64": 8, "uint64": 8, "float32": 4, "float64": 8}
# As rosbags unpacks them: byte signed ('b'), char unsigned ('B').
_DTYPES = {"bool": np.dtype(bool), "byte": np.dtype("i1"), "char": np.dtype("u1"),
           "int8": np.dtype("i1"), "uint8": np.dtype("u1"), "int16": np.dtype("<i2"),
           "uint16": np.dtype("<u2"), "int32": np.dtype("<i4"), "uint32": np.dtype("<u4"),
           "int64": np.dtype("<i8"), "uint64": np.dtype("<u8"), "float32": np.dtype("<f4"),
           "float64": np.dtype("<f8")}


@dataclass
class Columns:
    """One array per field (dotted names, e.g. ``header.stamp.sec``), message order as
    in the Payloads (log time). String fields are object arrays of str."""

    topic: str
    type: str
    values: dict[str, np.ndarray]
    log_time_ns: np.ndarray
    general: int = 0
    """Messages that went through the general decoder (0 for a bag the project wrote)."""

    def __len__(self) -> int:
        return int(self.log_time_ns.size)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[name]

    def __contains__(self, name: str) -> bool:
        return name in self.values

    def stamp_ns(self) -> np.ndarray:
        """header.stamp as int64 ns (sec * 1e9 + nanosec)."""
        return (self.values["header.stamp.sec"].astype(np.int64) * 1_000_000_000
                + self.values["header.stamp.nanosec"].astype(np.int64))


def flat_fields(store: Any, type_name: str) -> list[tuple[str, str]] | None:
    """(dotted name, base type) of each field of ``type_name`` in CDR order, nested
    messages flattened; None when it holds an array or a sequence (no flat layout)."""
    from rosbags.interfaces import Nodetype

    out: list[tuple[str, str]] = []
    for name, (node, spec) in store.fielddefs[type_name][1]:
        if node == Nodetype.BASE:
            out.append((name, spec[0]))
        elif node == Nodetype.NAME:
            sub = flat_fields(store, spec)
            if sub is None:
                return None
            out += [(f"{name}.{n}", t) for n, t in sub]
        else:
            return None
    return out


def read_columns(bag: BagReader, topics: Sequence[str]) -> dict[str, Columns]:
    """Columns of every field of each of ``topics`` (chunks decompressed once for all)."""
    store = bag.typestore()
    return {t: decode(store, p) for t, p in bag.payloads(topics).items()}


def decode(store: Any, p: Payloads, names: Sequence[str] | None = None) -> Columns:
    """Columns of ``p``'s messages (all fields, or ``names``) by their type in ``store``.

    Messages the vectorised path cannot take (module doc) are decoded one by one.
    """
    if len(p) == 0:
        return Columns(p.topic, p.type, {}, p.log_time_ns)
    try:
        fields = flat_fields(store, p.type)
    except KeyError:
        raise BagError(f"{p.topic}: type {p.type!r} has no schema in the bag") from None
    if fields is None:  # arrays or sequences: the general decoder, for the names asked
        if names is None:
            raise BagError(f"{p.topic}: {p.type} is not flat; name the fields to read")
        return _general(store, p, names, {}, np.arange(len(p)))
    if names is not None:
        unknown = set(names) - {n for n, _ in fields}
        if unknown:
            raise BagError(f"{p.topic}: {p.type} has no field {sorted(unknown)}")
    buf, body = p.buffer, p.starts + 4
    size = p.lengths - 4  # bytes after the encapsulation; offsets count from there
    ok = size >= 0
    enc = np.where(ok, p.starts, 0)
    ok &= (_bytes(buf, enc, 2) == (0, 1)).all(axis=1)  # CDR_LE
    pos = np.zeros(len(p), np.int64)
    at: dict[str, tuple[np.ndarray, np.ndarray | None]] = {}
    for name, typ in fields:
        if typ == "string":  # uint32 length (with the NUL) aligned to 4, text, NUL
            pos = (pos + 3) & -4
            ok &= pos + 4 <= size
            k = _bytes(buf, np.where(ok, body + pos, 0), 4).view("<u4").ravel()
            k = np.where(ok, k.astype(np.int64), 1)
            ok &= (k >= 1) & (pos + 4 + k <= size)
            ok &= buf[np.where(ok, body + pos + 3 + k, 0)] == 0
            at[name] = (pos, k)
            pos = pos + 4 + k
        else:
            s = _SIZES[typ]
            pos = (pos + s - 1) & -s
            at[name] = (pos, None)
            pos = pos + s
    ok &= (pos <= size) & (pos + 3 >= size)  # rosbags allows up to 3 bytes of padding
    types = dict(fields)
    want = [n for n, _ in fields] if names is None else list(names)
    good = np.flatnonzero(ok)
    out: dict[str, np.ndarray] = {}
    for name in want:
        off, k = at[name]
        if k is None:
            col = np.zeros(len(p), _DTYPES[types[name]])
            raw = _bytes(buf, body[good] + off[good], _SIZES[types[name]])
            col[good] = raw[:, 0] != 0 if types[name] == "bool" else \
                raw.view(_DTYPES[types[name]]).ravel()
        else:
            col = np.empty(len(p), object)
            bad = _strings(buf, body[good] + off[good] + 4, k[good] - 1, col, good)
            ok[bad] = False
        out[name] = col
    rest = np.flatnonzero(~ok)
    return _general(store, p, want, out, rest) if rest.size else \
        Columns(p.topic, p.type, out, p.log_time_ns)


def _bytes(buf: np.ndarray, at: np.ndarray, n: int) -> np.ndarray:
    """(len(at), n) uint8: the n bytes at each offset, one gather."""
    if at.size == 0 or buf.size < n:
        return np.zeros((at.size, n), np.uint8)
    return np.lib.stride_tricks.sliding_window_view(buf, n)[at]


def _strings(buf: np.ndarray, at: np.ndarray, n: np.ndarray, col: np.ndarray,
             rows: np.ndarray) -> np.ndarray:
    """Fill col[rows] with the UTF-8 text of n bytes at ``at``; rows not UTF-8 returned
    (the general decoder then raises on them as before)."""
    bad: list[np.ndarray] = []
    for length in np.unique(n):
        sel = np.flatnonzero(n == length)
        if length == 0:
            col[rows[sel]] = ""
            continue
        raw = _bytes(buf, at[sel], int(length)).view(f"V{int(length)}").ravel()
        uniq, inverse = np.unique(raw, return_inverse=True)
        for j, u in enumerate(uniq):
            these = rows[sel[inverse == j]] if uniq.size > 1 else rows[sel]
            try:
                col[these] = u.tobytes().decode()
            except UnicodeDecodeError:
                bad.append(these)
    return np.concatenate(bad) if bad else np.zeros(0, np.int64)


def _general(store: Any, p: Payloads, names: Sequence[str], out: dict[str, np.ndarray],
             rows: np.ndarray) -> Columns:
    """Decode ``rows`` of ``p`` one by one with rosbags into ``out`` (created when
    missing: numpy dtype of the first value, object for str)."""
    getters = {n: attrgetter(n) for n in names}
    for i in rows:
        m = store.deserialize_cdr(p.data(int(i)), p.type)
        for name, get in getters.items():
            v = get(m)
            if name not in out:
                out[name] = np.empty(len(p), object) if isinstance(v, str) else \
                    np.zeros(len(p), np.asarray(v).dtype)
            out[name][i] = v
    return Columns(p.topic, p.type, out, p.log_time_ns, general=int(rows.size))
