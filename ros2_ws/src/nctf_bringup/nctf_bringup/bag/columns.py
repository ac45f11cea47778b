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

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from operator import attrgetter
from typing import Any

import numpy as np

from .reader import BagError, BagReader, Payloads, rows_at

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


def read_columns(bag: BagReader, topics: Sequence[str] | Mapping[str, Sequence[str] | None]
                 ) -> dict[str, Columns]:
    """Columns of each topic (chunks decompressed once for all): every field, or, when
    ``topics`` maps topics to field names, those the type has (``decode``)."""
    store = bag.typestore()
    names = topics if isinstance(topics, Mapping) else dict.fromkeys(topics)
    return {t: decode(store, p, names[t]) for t, p in bag.payloads(list(names)).items()}


def decode(store: Any, p: Payloads, names: Sequence[str] | None = None) -> Columns:
    """Columns of ``p``'s messages (all fields, or those of ``names`` the type has: a bag
    of an older definition may lack one) by their type in ``store``.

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
    types = dict(fields)
    want = [n for n, _ in fields] if names is None else [n for n in names if n in types]
    out: dict[str, np.ndarray] = {
        n: np.empty(len(p), object) if types[n] == "string" else
        np.zeros(len(p), _DTYPES[types[n]]) for n in want}
    ok = np.zeros(len(p), bool)
    for length in _values(p.lengths):
        sel = np.flatnonzero(p.lengths == length)
        rows = rows_at(p.buffer, p.starts[sel], int(length))
        for these, at in _layouts(rows, fields):
            block = rows if these.size == rows.shape[0] else rows[these]
            good = _fill(block, at, types, want, out, sel[these])
            ok[sel[these[good]]] = True
    rest = np.flatnonzero(~ok)
    return _general(store, p, want, out, rest) if rest.size else \
        Columns(p.topic, p.type, out, p.log_time_ns)


def _values(a: np.ndarray) -> list[int]:
    """The distinct values of an int array; one value (the usual case) without a sort."""
    lo, hi = int(a.min()), int(a.max())
    return [lo] if lo == hi else np.unique(a).tolist()


def _u32(rows: np.ndarray, these: np.ndarray, at: int) -> np.ndarray:
    part = rows[:, at:at + 4] if these.size == rows.shape[0] else rows[these, at:at + 4]
    return np.ascontiguousarray(part).view("<u4").ravel().astype(np.int64)


def _layouts(rows: np.ndarray, fields: list[tuple[str, str]]
             ) -> list[tuple[np.ndarray, dict[str, tuple[int, int]]]]:
    """Split messages of one length by the lengths of their strings: (row numbers,
    {field: (offset in the message, string length with the NUL or 0)}) per layout.
    Rows whose strings do not fit, or miss their terminator, are in none (general)."""
    size = rows.shape[1] - 4  # offsets count from the end of the encapsulation
    if size < 0:
        return []
    start = np.flatnonzero((rows[:, 0] == 0) & (rows[:, 1] == 1))  # CDR_LE
    branches: list[tuple[np.ndarray, int, dict[str, tuple[int, int]]]] = [(start, 0, {})]
    for name, typ in fields:
        nxt = []
        for these, pos, at in branches:
            if typ != "string":
                s = _SIZES[typ]
                pos = (pos + s - 1) & -s
                nxt.append((these, pos + s, {**at, name: (4 + pos, 0)}))
                continue
            pos = (pos + 3) & -4  # uint32 length (with the NUL) aligned to 4, text, NUL
            if pos + 4 > size or these.size == 0:
                continue
            k = _u32(rows, these, 4 + pos)
            for kk in _values(k):
                if kk < 1 or pos + 4 + kk > size:
                    continue
                sub = these[k == kk]
                sub = sub[rows[sub, 4 + pos + 4 + kk - 1] == 0]
                nxt.append((sub, pos + 4 + kk, {**at, name: (4 + pos + 4, kk)}))
        branches = nxt
    # the general decoder allows up to 3 bytes of padding after the last field
    return [(these, at) for these, pos, at in branches
            if these.size and pos <= size <= pos + 3]


def _fill(block: np.ndarray, at: dict[str, tuple[int, int]], types: dict[str, str],
          want: list[str], out: dict[str, np.ndarray], dest: np.ndarray) -> np.ndarray:
    """Decode the fields ``want`` of the rows of ``block`` (one layout) into out[...][dest];
    returns the rows decoded (a string that is not UTF-8 leaves its row to the general
    decoder, which raises as before)."""
    good = np.ones(block.shape[0], bool)
    plain = [n for n in want if types[n] != "string"]
    view = block.view(np.dtype({
        "names": plain, "offsets": [at[n][0] for n in plain], "itemsize": block.shape[1],
        "formats": ["u1" if types[n] == "bool" else _DTYPES[types[n]] for n in plain],
    })).ravel() if plain else None
    span = dest.size and dest[-1] - dest[0] + 1 == dest.size  # dest is a range
    to = slice(int(dest[0]), int(dest[-1]) + 1) if span else dest
    for name in want:
        off, k = at[name]
        if types[name] != "string":
            out[name][to] = view[name] != 0 if types[name] == "bool" else view[name]
        elif k == 1:
            out[name][to] = ""
        else:
            for text, where in _distinct(block[:, off:off + k - 1]):
                try:
                    out[name][dest[where]] = text.decode()
                except UnicodeDecodeError:
                    good[where] = False
    return np.flatnonzero(good)


def _distinct(raw: np.ndarray, peel: int = 32) -> list[tuple[bytes, np.ndarray]]:
    """(value, row numbers) of each distinct row of ``raw``. A field such as mode or
    fault takes a handful of values: peeling them off one comparison at a time is much
    faster than sorting; np.unique takes whatever is left after ``peel`` values."""
    out = []
    left = np.arange(raw.shape[0])
    while left.size and len(out) < peel:
        first = raw[left[0]]
        same = (raw[left] == first).all(axis=1)
        out.append((first.tobytes(), left[same]))
        left = left[~same]
    if left.size:
        uniq, inverse = np.unique(np.ascontiguousarray(raw[left]).view(f"V{raw.shape[1]}")
                                  .ravel(), return_inverse=True)
        inverse = inverse.ravel()
        groups = np.split(left[np.argsort(inverse, kind="stable")],
                          np.cumsum(np.bincount(inverse, minlength=uniq.size))[:-1])
        out += [(u.tobytes(), g) for u, g in zip(uniq, groups, strict=True)]
    return out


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
