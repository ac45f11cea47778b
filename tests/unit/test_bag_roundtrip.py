"""A bag written by nctf_bringup opens with rosbags and with mcap + its ROS 2 decoder,
holds every message written, and gives the tuner's live metrics back from the bag alone.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nctf_bringup.bag import schemas
from nctf_bringup.bag.extract import experiment_table, list_experiments
from nctf_bringup.bag.reader import BagReader
from nctf_bringup.bag.synthetic import TOPICS, write_step_bag
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

MSG_DIR = Path(__file__).resolve().parents[2] / "ros2_ws" / "src" / "nctf_msgs" / "msg"


@pytest.fixture(scope="module")
def step_bag(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bags") / "step"
    closed, written = write_step_bag(folder)
    return folder, closed, written


def project_typestore():
    """rosbags typestore with the project's types registered from its .msg files."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for f in sorted(MSG_DIR.glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"nctf_msgs/msg/{f.stem}"))
    store.register(types)
    return store


def test_rosbags_reads_metadata_and_deserialises_every_message_typed(step_bag):
    folder, closed, written = step_bag
    store = project_typestore()
    with Reader(folder) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert {c.topic: c.msgtype for c in reader.connections} == TOPICS
        n = 0
        for conn, _t, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            assert msg.__msgtype__ == conn.msgtype
            n += 1
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    assert counts == written["counts"]
    assert n == sum(written["counts"].values()) == closed.message_count
    assert qos["/experiment_markers"].durability.name == "TRANSIENT_LOCAL"
    assert qos["/stage/state"].reliability.name == "RELIABLE"


def test_mcap_reader_with_ros2_decoder_decodes_every_message_in_time_order(step_bag):
    folder, closed, written = step_bag
    with open(closed.mcap_path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == closed.message_count
        assert summary.chunk_indexes and all(ci.compression == "zstd"
                                             for ci in summary.chunk_indexes)
        assert len(summary.chunk_indexes) > 1
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            profiles = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert profiles[0]["reliability"] == "reliable"
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
        for s in summary.schemas.values():
            assert s.encoding == "ros2msg"
        last, indexes = -1, []
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=True):
            assert message.log_time >= last
            last = message.log_time
            if channel.topic == "/stage/state":
                indexes.append(decoded.sample_index)
                assert message.log_time == decoded.sample_index * 200_000
    assert indexes == list(range(indexes[0], indexes[0] + written["counts"]["/stage/state"]))


def test_schema_is_top_level_definition_then_each_dependency_after_a_delimiter():
    text = schemas.message_definition("nctf_msgs/msg/StageState")
    first = text.splitlines()[0]
    assert not first.startswith("=")
    blocks = text.split("\n" + "=" * 80 + "\n")
    assert [b.splitlines()[0] for b in blocks[1:]] == [
        "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    assert (MSG_DIR / "StageState.msg").read_text().strip() in blocks[0]


def test_type_hash_matches_the_rihs01_hash_rosbags_computes_from_the_schema():
    for typ in ("nctf_msgs/msg/ControllerState", "nctf_msgs/msg/ExperimentMarker"):
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(schemas.message_definition(typ), typ))
        assert schemas.type_hash(typ) == store.hash_rihs01(typ)


def test_progress_with_wall_clock_stamp_does_not_stretch_the_bag_in_sim_time(step_bag):
    folder, _closed, _w = step_bag
    info = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["duration"]["nanoseconds"] < 10**9  # 3000 samples = 0.6 s of sim time
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"


def test_bag_reader_lists_the_step_run_and_its_bag_metrics_equal_the_live_ones(step_bag):
    folder, _closed, written = step_bag
    bag = BagReader(folder)
    assert bag.complete, bag.problems
    exps = list_experiments(bag)
    assert [(e.experiment, e.run_id, e.success) for e in exps] == [("step", "step-1", True)]
    assert exps[0].parameters == written["params"]
    rows = experiment_table(bag)
    assert rows[0]["mismatch"] == []
    assert rows[0]["metrics"] == written["live"]
    assert rows[0]["late_commands"] == 0
