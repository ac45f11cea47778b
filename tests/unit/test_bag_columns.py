"""The vectorised decoder of bag.columns gives field for field what rclpy and rosbags
decode from the same bytes, for every per-sample type, with empty and non-empty
frame_ids, faults, modes and non-ASCII strings; big-endian and malformed messages take the
general decoder; load_samples equals the message-by-message decoding it replaced."""

from __future__ import annotations

import math
import random
import shutil
import struct
from operator import attrgetter

import numpy as np
import pytest
from nctf_bringup.bag.columns import decode, flat_fields, read_columns
from nctf_bringup.bag.extract import (
    COMMAND_TOPIC,
    CONTROLLER_TOPIC,
    STATE_TOPIC,
    TIMING_TOPIC,
    load_samples,
)
from nctf_bringup.bag.reader import BagReader
from nctf_bringup.bag.synthetic import write_step_bag
from nctf_bringup.bag.writer import BagWriter
from test_bag_roundtrip import project_typestore

TYPES = {
    "/stage/state": "nctf_msgs/msg/StageState",
    "/stage/truth": "nctf_msgs/msg/StageTruth",
    "/stage/current_command": "nctf_msgs/msg/CurrentCommand",
    "/controller/state": "nctf_msgs/msg/ControllerState",
    "/stage/timing": "nctf_msgs/msg/TimingStats",
    "/experiment_markers": "nctf_msgs/msg/ExperimentMarker",
}
FRAMES = ["", "", "", "base_link", "ü", "laser_frame_x"]
STRINGS = ["", "", "end_stop_low", "end_stop_high", "numerical", "ü" * 3, "warm"]
MODES = ["idle", "open_loop", "p_nctf", "nctf", "nctf", "pid", ""]
POOL = [0.0, -0.0, 1e-300, -1e300, math.inf, -math.inf, math.nan, 1.2345e-9, 6.0]


def _f(rng: random.Random) -> float:
    return rng.choice(POOL) if rng.random() < 0.3 else rng.uniform(-1, 1)


def _message(rng: random.Random, topic: str, k: int):
    from nctf_msgs.msg import (
        ControllerState,
        CurrentCommand,
        ExperimentMarker,
        StageState,
        StageTruth,
        TimingStats,
    )

    if topic == "/stage/state":
        m = StageState(sample_index=k, reset_count=rng.randrange(2**32), position_m=_f(rng),
                       encoder_count=rng.randrange(-2**63, 2**63), current_a=_f(rng),
                       amplifier_saturated=rng.random() < 0.5,
                       travel_limit_active=rng.random() < 0.5, fault=rng.choice(STRINGS))
    elif topic == "/stage/truth":
        names = [n for n in StageTruth.get_fields_and_field_types()
                 if n not in ("header", "sample_index", "friction_condition")]
        m = StageTruth(sample_index=k, friction_condition=rng.choice(STRINGS),
                       **{n: _f(rng) for n in names})
    elif topic == "/stage/current_command":
        m = CurrentCommand(sample_index=k, current_a=_f(rng))
    elif topic == "/controller/state":
        names = [n for n, t in ControllerState.get_fields_and_field_types().items()
                 if t == "double"]
        m = ControllerState(sample_index=k, mode=rng.choice(MODES),
                            integrator_frozen=rng.random() < 0.5,
                            **{n: _f(rng) for n in names})
    elif topic == "/experiment_markers":  # many distinct strings of many lengths
        m = ExperimentMarker(experiment=rng.choice(["step", "open_loop", "ü"]),
                             run_id=f"run-{rng.randrange(10**rng.randrange(1, 9))}",
                             phase=rng.choice(["start", "stop"]),
                             parameters_yaml=f"start_index: {k}\nn_samples: {k % 977}\n",
                             result_yaml=rng.choice(["", "x: 1.5\n", f"k: {k}\n"]),
                             success=rng.random() < 0.5)
    else:
        m = TimingStats(time_mode=rng.choice(["lockstep", "realtime"]), samples=k,
                        late_commands=rng.randrange(2**64), missing_commands=k % 3,
                        watchdog_trips=rng.randrange(2**64), max_command_latency_s=_f(rng),
                        mean_command_latency_s=_f(rng), real_time_factor=_f(rng))
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 200_000, 1_000_000_000)
    m.header.frame_id = rng.choice(FRAMES)
    return m


@pytest.fixture(scope="module")
def variants_bag(tmp_path_factory):
    """Every per-sample type in many variants; every 9th message big-endian (rosbags'
    serializer), the rest as rclpy serializes them."""
    from rclpy.serialization import serialize_message

    store = project_typestore()
    rng = random.Random(7)
    folder = tmp_path_factory.mktemp("bags") / "variants"
    big = dict.fromkeys(TYPES, 0)
    with BagWriter(folder, chunk_size=16 * 1024) as w:
        ids = {t: w.add_topic(t, typ) for t, typ in TYPES.items()}
        for k in range(1500):
            for topic, typ in TYPES.items():
                if topic in ("/stage/timing", "/experiment_markers") and k % 10:
                    continue
                data = serialize_message(_message(rng, topic, 10_000 + k))
                if (k + len(topic)) % 9 == 0:
                    m = store.deserialize_cdr(data, typ)
                    data = store.serialize_cdr(m, typ, little_endian=False)
                    assert data[:2] == b"\x00\x00"
                    big[topic] += 1
                w.write(ids[topic], data)
                if topic == STATE_TOPIC and k % 100 == 0:  # a duplicate: the first stays
                    w.write(ids[topic], serialize_message(_message(rng, topic, 10_000 + k)))
    return folder, big


def _same(a, b) -> bool:
    """Equal value and kind; floats bit for bit (NaN, -0.0)."""
    if isinstance(b, float):
        return struct.pack("<d", float(a)) == struct.pack("<d", b)
    if isinstance(b, bool):
        return isinstance(a, (bool, np.bool_)) and bool(a) == b
    if isinstance(b, str):
        return isinstance(a, str) and a == b
    return int(a) == b


def test_every_field_of_every_message_equals_rclpy_and_rosbags_decoding(variants_bag):
    import importlib

    from rclpy.serialization import deserialize_message

    folder, big = variants_bag
    bag = BagReader(folder)
    assert bag.complete, bag.problems
    cols = read_columns(bag, list(TYPES))
    store = bag.typestore()
    for topic, typ in TYPES.items():
        c = cols[topic]
        raws = list(bag.messages([topic]))
        assert len(c) == len(raws) == bag.topics[topic].message_count
        assert c.general == big[topic] > 0  # only the big-endian ones left the fast path
        assert c.log_time_ns.tolist() == [m.log_time_ns for m in raws]
        cls = getattr(importlib.import_module("nctf_msgs.msg"), typ.rsplit("/", 1)[1])
        names = [n for n, _ in flat_fields(store, typ)]
        assert set(c.values) == set(names)
        frames = set()
        for i, raw in enumerate(raws):
            by_rosbags = store.deserialize_cdr(raw.data, typ)
            by_rclpy = deserialize_message(raw.data, cls)
            frames.add(by_rclpy.header.frame_id)
            for name in names:
                want = attrgetter(name)(by_rclpy)
                assert _same(c[name][i], want), (topic, i, name, c[name][i], want)
                assert _same(c[name][i], attrgetter(name)(by_rosbags)), (topic, i, name)
        assert frames == set(FRAMES)


def test_big_endian_messages_alone_all_go_through_the_general_decoder(variants_bag):
    folder, big = variants_bag
    bag = BagReader(folder)
    p = bag.payloads([STATE_TOPIC])[STATE_TOPIC]
    be = np.flatnonzero(p.buffer[p.starts + 1] == 0)
    assert be.size == big[STATE_TOPIC]
    from nctf_bringup.bag.reader import Payloads

    only = Payloads(p.topic, p.type, p.buffer, p.starts[be], p.lengths[be],
                    p.log_time_ns[be])
    c = decode(bag.typestore(), only)
    assert c.general == be.size
    full = read_columns(bag, [STATE_TOPIC])[STATE_TOPIC]
    for name, col in c.values.items():
        assert all(_same(a, b) for a, b in zip(col.tolist(), full[name][be].tolist(),
                                                strict=True)), name


def test_malformed_message_raises_the_general_decoders_error(tmp_path):
    from nctf_common.cdr import stage_state
    from rosbags.serde import SerdeError

    good = stage_state(0, 0, 1, 5e-3, 0, 0.0, False, False, "")
    cut = good[:-1]  # the fault's terminator lost
    with BagWriter(tmp_path / "bad") as w:
        cid = w.add_topic(STATE_TOPIC, TYPES[STATE_TOPIC])
        w.write(cid, good)
        w.write(cid, cut)
    bag = BagReader(tmp_path / "bad")
    with pytest.raises(SerdeError):
        bag.decode(list(bag.messages([STATE_TOPIC]))[1])
    with pytest.raises(SerdeError):
        read_columns(bag, [STATE_TOPIC])


def test_payloads_are_the_messages_in_the_order_messages_yields_them(variants_bag, tmp_path):
    folder, _big = variants_bag
    bag = BagReader(folder)
    p = bag.payloads(list(TYPES) + ["/absent"])
    assert len(p["/absent"]) == 0
    for topic in TYPES:
        assert [p[topic].data(i) for i in range(len(p[topic]))] == \
            [m.data for m in bag.messages([topic])]
    # a bag cut in half: no summary, the messages read up to the cut
    cut = tmp_path / "cut"
    shutil.copytree(folder, cut)
    mcap = cut / "variants_0.mcap"
    with open(mcap, "r+b") as fh:
        fh.truncate(mcap.stat().st_size // 2)
    damaged = BagReader(cut)
    assert not damaged.complete
    q = damaged.payloads([STATE_TOPIC])[STATE_TOPIC]
    assert 0 < len(q) < len(p[STATE_TOPIC])
    assert [q.data(i) for i in range(len(q))] == \
        [m.data for m in damaged.messages([STATE_TOPIC])]


def test_chunks_without_message_indexes_are_walked_record_by_record(tmp_path):
    from mcap.writer import CompressionType, IndexType, Writer
    from nctf_bringup.bag import schemas
    from nctf_common.cdr import current_command

    path = tmp_path / "noindex.mcap"
    sent = [current_command(0, k * 200_000, k, 0.01 * k) for k in range(5000)]
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=8 * 1024, compression=CompressionType.LZ4,
                   index_types=IndexType.CHUNK)
        w.start(profile="ros2", library="test")
        typ = "nctf_msgs/msg/CurrentCommand"
        sid = w.register_schema(typ, "ros2msg", schemas.message_definition(typ).encode())
        cid = w.register_channel(COMMAND_TOPIC, "cdr", sid)
        other = w.register_channel("/other", "cdr", sid)
        for k, data in enumerate(sent):
            w.add_message(cid, k * 200_000, data, k * 200_000, k)
            w.add_message(other, k * 200_000, data, k * 200_000, k)
        w.finish()
    bag = BagReader(path)
    p = bag.payloads([COMMAND_TOPIC])[COMMAND_TOPIC]
    assert [p.data(i) for i in range(len(p))] == sent
    c = read_columns(bag, [COMMAND_TOPIC])[COMMAND_TOPIC]
    assert c["sample_index"].tolist() == list(range(5000)) and c.general == 0


def test_a_bag_of_an_older_definition_decodes_by_its_own_schema(tmp_path):
    # StageState before reset_count: the fields after sample_index sit 8 bytes earlier
    from nctf_bringup.bag.schemas import find_definition
    from nctf_bringup.bag.writer import write_bag
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    old = tmp_path / "share" / "nctf_msgs" / "msg"
    old.mkdir(parents=True)
    text = find_definition("nctf_msgs/msg/StageState").read_text()
    before = "\n".join(line for line in text.splitlines()
                       if not line.startswith("uint32 reset_count"))
    old.joinpath("StageState.msg").write_text(before)
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(before, "nctf_msgs/msg/StageState"))
    cls = store.types["nctf_msgs/msg/StageState"]
    hcls, tcls = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    data = [(STATE_TOPIC, store.serialize_cdr(cls(
        header=hcls(stamp=tcls(sec=0, nanosec=k * 200_000), frame_id=""), sample_index=k,
        position_m=1e-3 * k, encoder_count=k, current_a=0.5, amplifier_saturated=True,
        travel_limit_active=False, fault="numerical" if k == 2 else ""),
        "nctf_msgs/msg/StageState")) for k in range(4)]
    import json

    old.joinpath("StageState.json").write_text(json.dumps({"type_hashes": [{
        "type_name": "nctf_msgs/msg/StageState",
        "hash_string": store.hash_rihs01("nctf_msgs/msg/StageState")}]}))
    write_bag(tmp_path / "old", {STATE_TOPIC: "nctf_msgs/msg/StageState"}, data,
              search=[tmp_path / "share"])
    c = read_columns(BagReader(tmp_path / "old"), [STATE_TOPIC])[STATE_TOPIC]
    assert "reset_count" not in c and c.general == 0
    assert c["position_m"].tolist() == [1e-3 * k for k in range(4)]
    assert c["fault"].tolist() == ["", "", "numerical", ""]


def _reference_samples(bag: BagReader) -> dict:
    """load_samples as it was: each message decoded by rosbags, in log-time order."""
    cols: dict[str, list] = {}
    for raw, m in bag.decoded([STATE_TOPIC, CONTROLLER_TOPIC, COMMAND_TOPIC, TIMING_TOPIC]):
        stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        if raw.topic == STATE_TOPIC:
            row = {"state_index": m.sample_index, "position_m": m.position_m,
                   "current_a": m.current_a, "saturated": m.amplifier_saturated,
                   "fault": m.fault, "state_stamp_ns": stamp}
        elif raw.topic == CONTROLLER_TOPIC:
            row = {"ctrl_index": m.sample_index, "reference_m": m.reference_m,
                   "error_m": m.error_m, "error_rate_m_s": m.error_rate_m_s,
                   "nct_rate_m_s": m.nct_rate_m_s, "frozen": m.integrator_frozen}
        elif raw.topic == COMMAND_TOPIC:
            row = {"cmd_index": m.sample_index, "command_a": m.current_a}
        else:
            row = {"timing": (stamp, int(m.late_commands), int(m.missing_commands))}
        for k, v in row.items():
            cols.setdefault(k, []).append(v)
    out = {}
    for key, group in (("state_index", ("position_m", "current_a", "saturated", "fault",
                                        "state_stamp_ns")),
                       ("ctrl_index", ("reference_m", "error_m", "error_rate_m_s",
                                       "nct_rate_m_s", "frozen")),
                       ("cmd_index", ("command_a",))):
        idx = cols.get(key, [])
        order = sorted(range(len(idx)), key=lambda i, idx=idx: idx[i])  # stable
        seen, keep = set(), []
        for i in order:
            if idx[i] not in seen:
                seen.add(idx[i])
                keep.append(i)
        out[key] = [idx[i] for i in keep]
        for g in group:
            out[g] = [cols[g][i] for i in keep]
    out["timing"] = sorted(cols.get("timing", []))
    return out


@pytest.mark.parametrize("which", ["step", "variants"])
def test_load_samples_equals_the_message_by_message_decoding(which, variants_bag, tmp_path):
    if which == "step":
        folder = tmp_path / "step"
        write_step_bag(folder, n=3000)
    else:
        folder = variants_bag[0]
    bag = BagReader(folder)
    s = load_samples(bag)
    ref = _reference_samples(bag)
    for name, want in ref.items():
        got = getattr(s, name)
        got = got if isinstance(got, list) else got.tolist()
        assert len(got) == len(want) > 0, name
        assert all(_same(a, b) if not isinstance(b, tuple) else a == b
                   for a, b in zip(got, want, strict=True)), name
    for name in ("state_index", "ctrl_index", "cmd_index", "state_stamp_ns"):
        assert getattr(s, name).dtype == np.int64
    for name in ("position_m", "current_a", "reference_m", "command_a"):
        assert getattr(s, name).dtype == np.float64
    assert s.saturated.dtype == bool and s.frozen.dtype == bool


def test_a_topic_on_two_channels_gives_the_messages_of_both_in_time_order(tmp_path):
    from mcap.writer import IndexType, Writer
    from nctf_bringup.bag import schemas
    from nctf_common.cdr import current_command

    path = tmp_path / "two.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=4 * 1024, index_types=IndexType.ALL)
        w.start(profile="ros2", library="test")
        typ = "nctf_msgs/msg/CurrentCommand"
        sid = w.register_schema(typ, "ros2msg", schemas.message_definition(typ).encode())
        a = w.register_channel(COMMAND_TOPIC, "cdr", sid)
        b = w.register_channel(COMMAND_TOPIC, "cdr", sid, {"offered_qos_profiles": "x"})
        for k in range(3000):
            t = (k // 2) * 200_000  # pairs of equal log time: ties in file order
            w.add_message(a if k % 3 else b, t, current_command(0, t, k, 0.5 * k), t, k)
        w.finish()
    bag = BagReader(path)
    p = bag.payloads([COMMAND_TOPIC])[COMMAND_TOPIC]
    assert [p.data(i) for i in range(len(p))] == \
        [m.data for m in bag.messages([COMMAND_TOPIC])]
    assert len(p) == 3000


def test_a_corrupt_chunk_under_an_intact_summary_is_a_bag_error_naming_it(tmp_path):
    from nctf_bringup.bag.extract import experiment_table
    from nctf_bringup.bag.reader import BagError
    from test_bag_errors import _middle_chunk_with

    folder = tmp_path / "sound"
    closed, _written = write_step_bag(folder, n=4000, chunk_size=32 * 1024)
    chunk = _middle_chunk_with(closed.mcap_path, STATE_TOPIC)
    data = bytearray(closed.mcap_path.read_bytes())
    header = 1 + 8 + 8 + 8 + 8 + 4 + 4 + len(chunk.compression) + 8
    mid = chunk.chunk_start_offset + header + chunk.compressed_size // 2
    data[mid:mid + 64] = bytes(b ^ 0xFF for b in data[mid:mid + 64])
    closed.mcap_path.write_bytes(bytes(data))  # summary intact: the seeking path
    bag = BagReader(folder)
    with pytest.raises(BagError, match=rf"sound_0.mcap: corrupt chunk at byte "
                                       rf"{chunk.chunk_start_offset} while reading"):
        load_samples(bag)
    rows = experiment_table(bag)  # the markers alone still read: the run says why not
    assert "corrupt chunk at byte" in rows[0]["error"] and rows[0]["live"] is not None
