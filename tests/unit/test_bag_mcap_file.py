"""The project's MCAP writer (nctf_bringup.bag.mcap_file) gives files every reader takes:
mcap's reader (summary, statistics, message indexes, CRCs, log-time order), rosbags and
the project's BagReader, field-equal to what was written and to what the mcap package's
own writer gives for the same messages; a recording never closed is reported clearly.
"""

from __future__ import annotations

import io
import os
import random
import signal
import struct
import subprocess
import sys
import textwrap
import zlib
from pathlib import Path

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, DataEnd, MessageIndex, Metadata, SummaryOffset
from mcap.stream_reader import StreamReader, get_chunk_data_stream
from mcap.writer import CompressionType, IndexType, Writer
from nctf_bringup.bag.reader import BagReader
from nctf_bringup.bag.writer import BagWriter
from rosbags.rosbag2 import Reader

REPO = Path(__file__).resolve().parents[2]
TYPES = {
    "/stage/state": "nctf_msgs/msg/StageState",
    "/stage/truth": "nctf_msgs/msg/StageTruth",
    "/controller/state": "nctf_msgs/msg/ControllerState",
    "/big": "nctf_msgs/msg/ExperimentMarker",
    "/never": "nctf_msgs/msg/Progress",  # added, no message: not in the statistics
}


def synthetic(n: int = 6000, seed: int = 7) -> list[tuple[str, int, int, bytes]]:
    """(topic, log_time, publish_time, payload): varied sizes (0 B to 20 kB), times
    that interleave across topics and sometimes go back (a late message)."""
    rng = random.Random(seed)
    out = []
    for k in range(n):
        topic = rng.choice(["/stage/state", "/stage/truth", "/controller/state"]
                           if k % 97 else ["/big"])
        size = rng.choice([0, 1, 12, 60, 100, 300]) if topic != "/big" else 20_000
        t = 1_000_000_000 + k * 200_000 + rng.randint(-50_000, 50_000)
        if k % 500 == 499:
            t -= 30_000_000  # late: earlier than a chunk's worth before it
        out.append((topic, t, t + 1_000 * (k % 3), rng.randbytes(size)))
    return out


def write_synthetic(folder: Path, msgs, compression: str, chunk_size: int = 32 * 1024):
    with BagWriter(folder, compression=compression, chunk_size=chunk_size) as w:
        ids = {name: w.add_topic(name, typ, stamped=False) for name, typ in TYPES.items()}
        for topic, t, pub, data in msgs:
            w.write(ids[topic], data, t, pub)
        w.add_metadata("test", {"a": "1", "b": [1, 2]})
    return w.close()


def expected(msgs):
    """(topic, log_time, publish_time, sequence, data) in log-time order, ties in write
    order (what an indexed reader gives)."""
    seq: dict[str, int] = {}
    rows = []
    for topic, t, pub, data in msgs:
        rows.append((topic, t, pub, seq.get(topic, 0), data))
        seq[topic] = seq.get(topic, 0) + 1
    return sorted(rows, key=lambda r: r[1])


@pytest.fixture(scope="module", params=["zstd", "lz4", "none"])
def bag(request, tmp_path_factory):
    msgs = synthetic()
    folder = tmp_path_factory.mktemp("mcapfile") / f"b_{request.param}"
    closed = write_synthetic(folder, msgs, request.param)
    return request.param, folder, closed, msgs


def test_mcap_reader_summary_statistics_and_log_time_order(bag):
    compression, folder, closed, msgs = bag
    want = expected(msgs)
    counts = {t: sum(1 for m in msgs if m[0] == t) for t in TYPES}
    with open(closed.mcap_path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        header = reader.get_header()
        assert (header.profile, header.library) == ("ros2", "nctf_bringup")
        s = reader.get_summary()
        st = s.statistics
        assert st.message_count == len(msgs) == closed.message_count
        assert (st.schema_count, st.channel_count) == (len(TYPES), len(TYPES))
        assert st.chunk_count == len(s.chunk_indexes) > 10
        assert st.metadata_count == 2 == len(s.metadata_indexes)  # test + rosbag2
        assert st.message_start_time == min(m[1] for m in msgs)
        assert st.message_end_time == max(m[1] for m in msgs)
        topic_of = {cid: ch.topic for cid, ch in s.channels.items()}
        assert {topic_of[c]: n for c, n in st.channel_message_counts.items()} == {
            t: n for t, n in counts.items() if n}
        assert {ci.compression for ci in s.chunk_indexes} == {
            "" if compression == "none" else compression}
        got = [(ch.topic, m.log_time, m.publish_time, m.sequence, m.data)
               for _s, ch, m in reader.iter_messages(log_time_order=True)]
        assert got == want
        for topic in ("/stage/state", "/big"):  # chunks chosen by their message indexes
            sub = [(ch.topic, m.log_time, m.publish_time, m.sequence, m.data)
                   for _s, ch, m in reader.iter_messages(topics=[topic])]
            assert sub == [r for r in want if r[0] == topic]
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["test"] == {"a": "1", "b": "- 1\n- 2"}
        assert "serialized_metadata" in meta["rosbag2"]


def test_message_indexes_point_at_every_message_of_their_chunk(bag):
    _c, _folder, closed, _msgs = bag
    with open(closed.mcap_path, "rb") as fh:
        s = make_reader(fh).get_summary()
        for ci in s.chunk_indexes:
            fh.seek(ci.chunk_start_offset)
            op, length = struct.unpack("<BQ", fh.read(9))
            assert op == 0x06 and 9 + length == ci.chunk_length
            chunk = Chunk.read(ReadDataStream(fh))
            raw, _n = get_chunk_data_stream(chunk, validate_crc=True)
            data = raw.read(chunk.uncompressed_size)
            assert zlib.crc32(data) == chunk.uncompressed_crc != 0
            assert (chunk.message_start_time, chunk.message_end_time) == (
                ci.message_start_time, ci.message_end_time)
            # the message records of the chunk: offset -> (channel, log_time)
            records, pos = {}, 0
            while pos < len(data):
                op, length = struct.unpack_from("<BQ", data, pos)
                assert op == 0x05
                cid, _seq, t = struct.unpack_from("<HIQ", data, pos + 9)
                records[pos] = (cid, t)
                pos += 9 + length
            indexed = {}
            at = ci.chunk_start_offset + ci.chunk_length  # indexes follow the chunk
            for cid, off in sorted(ci.message_index_offsets.items(), key=lambda x: x[1]):
                assert off == at
                fh.seek(off)
                op, length = struct.unpack("<BQ", fh.read(9))
                assert op == 0x07
                mi = MessageIndex.read(ReadDataStream(io.BytesIO(fh.read(length))))
                assert mi.channel_id == cid and mi.records
                indexed.update({o: (cid, t) for t, o in mi.records})
                at += 9 + length
            assert at - ci.chunk_start_offset - ci.chunk_length == ci.message_index_length
            assert indexed == records
            assert min(t for _c, t in records.values()) == ci.message_start_time
            assert max(t for _c, t in records.values()) == ci.message_end_time


def test_crcs_and_summary_offsets_are_right(bag):
    _c, _folder, closed, _msgs = bag
    blob = closed.mcap_path.read_bytes()
    records = list(StreamReader(io.BytesIO(blob), validate_crcs=True, emit_chunks=True)
                   .records)  # validates every chunk CRC and the data section CRC
    data_end = next(r for r in records if isinstance(r, DataEnd))
    assert data_end.data_section_crc != 0
    summary_start, offset_start, crc = struct.unpack_from("<QQI", blob, len(blob) - 8 - 20)
    assert crc == zlib.crc32(blob[summary_start:len(blob) - 8 - 4])
    assert zlib.crc32(blob[:summary_start - 13]) == data_end.data_section_crc
    offsets = [r for r in records if isinstance(r, SummaryOffset)]
    assert {o.group_opcode for o in offsets} == {0x03, 0x04, 0x0B, 0x08, 0x0D}
    assert offsets[0].group_start == summary_start
    assert offsets[-1].group_start + offsets[-1].group_length == offset_start
    for o in offsets:
        pos = o.group_start
        while pos < o.group_start + o.group_length:
            op, length = struct.unpack_from("<BQ", blob, pos)
            assert op == o.group_opcode
            pos += 9 + length
        assert pos == o.group_start + o.group_length
    metas = [r for r in records if isinstance(r, Metadata)]
    assert [m.name for m in metas] == ["test", "rosbag2"]


def test_rosbags_and_bag_reader_read_it_field_equal(bag):
    _c, folder, closed, msgs = bag
    want = expected(msgs)
    with Reader(folder) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == TYPES
        assert {c.topic: c.msgcount for c in reader.connections} == {
            t: sum(1 for m in msgs if m[0] == t) for t in TYPES}
        got = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
        assert sorted(got, key=lambda r: r[1]) == got
        assert sorted(got) == sorted((r[0], r[1], r[4]) for r in want)
        big = [c for c in reader.connections if c.topic == "/big"]
        assert [bytes(raw) for _c, _t, raw in reader.messages(connections=big)] == [
            r[4] for r in want if r[0] == "/big"]
    bag_reader = BagReader(folder)
    assert bag_reader.complete, bag_reader.problems
    got = [(m.topic, m.log_time_ns, m.publish_time_ns, m.sequence, m.data)
           for m in bag_reader.messages()]
    assert got == want


def test_mcap_reader_gives_the_same_as_for_the_mcap_package_writer(bag, tmp_path):
    """What the bag writer used until it had its own: same messages, same readout."""
    compression, _folder, closed, msgs = bag
    kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE}[compression]
    ref = tmp_path / "ref.mcap"
    with open(closed.mcap_path, "rb") as fh:
        ours = make_reader(fh)
        s = ours.get_summary()
        with open(ref, "wb") as out:
            w = Writer(out, chunk_size=32 * 1024, compression=kind,
                       index_types=IndexType.ALL, use_chunking=True, use_statistics=True,
                       use_summary_offsets=True)
            w.start(profile="ros2", library="nctf_bringup")
            for sch in s.schemas.values():
                w.register_schema(name=sch.name, encoding=sch.encoding, data=sch.data)
            for ch in s.channels.values():
                w.register_channel(topic=ch.topic, message_encoding=ch.message_encoding,
                                   schema_id=ch.schema_id, metadata=ch.metadata)
            seq: dict[int, int] = {}
            for topic, t, pub, data in msgs:
                cid = next(c for c, ch in s.channels.items() if ch.topic == topic)
                w.add_message(cid, t, data, pub, seq.get(cid, 0))
                seq[cid] = seq.get(cid, 0) + 1
            for m in ours.iter_metadata():
                w.add_metadata(m.name, m.metadata)
            w.finish()
        mine = [(ch.topic, m.log_time, m.publish_time, m.sequence, m.data)
                for _s, ch, m in ours.iter_messages(log_time_order=True)]
    with open(ref, "rb") as fh:
        theirs = make_reader(fh)
        rs = theirs.get_summary()
        assert [(c.topic, c.metadata) for c in rs.channels.values()] == [
            (c.topic, c.metadata) for c in s.channels.values()]
        assert [(x.name, x.data) for x in rs.schemas.values()] == [
            (x.name, x.data) for x in s.schemas.values()]
        a, b = rs.statistics, s.statistics
        assert (a.message_count, a.schema_count, a.channel_count, a.metadata_count,
                a.message_start_time, a.message_end_time, dict(a.channel_message_counts)
                ) == (b.message_count, b.schema_count, b.channel_count, b.metadata_count,
                      b.message_start_time, b.message_end_time,
                      dict(b.channel_message_counts))
        assert abs(a.chunk_count - b.chunk_count) <= 1  # chunks are cut near the same bytes
        assert [(ch.topic, m.log_time, m.publish_time, m.sequence, m.data)
                for _s, ch, m in theirs.iter_messages(log_time_order=True)] == mine


def test_empty_bag_is_valid(tmp_path):
    with BagWriter(tmp_path / "empty") as w:
        w.add_topic("/stage/state", TYPES["/stage/state"])
    closed = w.close()
    with open(closed.mcap_path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        s = reader.get_summary()
        assert s.statistics.message_count == 0 and not s.chunk_indexes
        assert list(reader.iter_messages()) == []
    with Reader(tmp_path / "empty") as r:
        assert [c.msgcount for c in r.connections] == [0]
    assert BagReader(tmp_path / "empty").complete


_KILLED_WRITER = textwrap.dedent("""
    import os, signal, sys
    from nctf_bringup.bag.writer import BagWriter
    from test_bag_mcap_file import TYPES, synthetic

    w = BagWriter(sys.argv[1], compression=sys.argv[2], chunk_size=16 * 1024)
    ids = {name: w.add_topic(name, typ, stamped=False) for name, typ in TYPES.items()}
    for topic, t, pub, data in synthetic(3000):
        w.write(ids[topic], data, t, pub)
    os.kill(os.getpid(), signal.SIGKILL)  # as a recorder killed mid-recording
""")


@pytest.mark.parametrize("compression", ["zstd", "none"])
def test_killed_recording_is_reported_and_every_closed_chunk_is_read(tmp_path, compression):
    folder = tmp_path / "killed"
    # the writer from the source tree, as in this process, and this module beside it
    path = [str(REPO / "ros2_ws/src/nctf_bringup"), str(Path(__file__).resolve().parent),
            os.environ.get("PYTHONPATH", "")]
    proc = subprocess.run([sys.executable, "-c", _KILLED_WRITER, str(folder), compression],
                          timeout=120, capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=os.pathsep.join(path)))
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    bag = BagReader(folder)
    text = " ".join(bag.problems)
    assert "metadata.yaml: missing" in text
    assert "summary unreadable" in text and "truncated or corrupt at byte" in text
    assert "killed_0.mcap" in text
    written = synthetic(3000)
    for topic in ("/stage/state", "/big"):
        sent = [d for t, _l, _p, d in written if t == topic]
        got = {m.sequence: m.data for m in bag.messages([topic])}  # time order != sent
        # every chunk closed before the kill is on disk: at most one chunk's worth lost
        assert sorted(got) == list(range(len(got)))
        assert [got[k] for k in range(len(got))] == sent[: len(got)]
        assert len(sent) - len(got) <= 16 * 1024 // 31 + 1
    assert sum(t.message_count for t in bag.topics.values()) > 2000
