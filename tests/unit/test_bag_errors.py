"""Damaged bags give clear errors naming the problem, and their readable part is read."""

from __future__ import annotations

import os
import shutil

import pytest
from mcap.reader import make_reader
from nctf_bringup.bag.extract import ExtractError, experiment_table, list_experiments
from nctf_bringup.bag.reader import BagError, BagReader, MissingTopicError
from nctf_bringup.bag.synthetic import write_step_bag


@pytest.fixture(scope="module")
def sound_bag(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bags") / "sound"
    closed, written = write_step_bag(folder, n=4000, chunk_size=32 * 1024)
    return folder, closed, written


def copy_bag(src, dst):
    shutil.copytree(src, dst)
    return dst, dst / f"{src.name}_0.mcap"


def test_truncated_bag_names_the_cut_and_reads_every_chunk_before_it(sound_bag, tmp_path):
    src, closed, written = sound_bag
    folder, mcap = copy_bag(src, tmp_path / "sound")
    size = mcap.stat().st_size
    with open(mcap, "r+b") as fh:
        fh.truncate(size // 2)
    bag = BagReader(folder)
    text = " ".join(bag.problems)
    assert "summary unreadable" in text and "truncated or corrupt at byte" in text
    assert "sound_0.mcap" in text
    got = [m for m in bag.messages(["/stage/state"])]
    total = written["counts"]["/stage/state"]
    assert 0 < len(got) < total
    assert [m.data for m in got] == written["state_cdr"][: len(got)]  # an exact prefix
    assert "has" in text and "metadata.yaml says" in text  # counts differ from metadata


def test_random_bytes_are_refused_as_not_an_mcap_file(tmp_path):
    folder = tmp_path / "junk"
    folder.mkdir()
    (folder / "junk_0.mcap").write_bytes(os.urandom(4096))
    with pytest.raises(BagError, match="not an MCAP file"):
        BagReader(folder)


def test_corrupt_chunk_is_skipped_and_named_and_the_later_chunks_still_read(
        sound_bag, tmp_path):
    src, closed, written = sound_bag
    folder, mcap = copy_bag(src, tmp_path / "sound")
    data = bytearray(mcap.read_bytes())
    # Damage the compressed payload of the middle chunk that holds /stage/state (framing
    # intact): 64 bytes inverted. (Random bytes at the file's middle could land in a
    # chunk of other topics only, and then no /stage/state message was lost.)
    chunk = _middle_chunk_with(mcap, "/stage/state")
    header = 1 + 8 + 8 + 8 + 8 + 4 + 4 + len(chunk.compression) + 8  # Chunk record fields
    mid = chunk.chunk_start_offset + header + chunk.compressed_size // 2
    data[mid:mid + 64] = bytes(b ^ 0xFF for b in data[mid:mid + 64])
    with open(mcap, "wb") as fh:
        fh.write(data[: len(data) - 200])  # also lose the summary
    bag = BagReader(folder)
    text = " ".join(bag.problems)
    assert "corrupt" in text
    got = [m.data for m in bag.messages(["/stage/state"])]
    assert 0 < len(got) < written["counts"]["/stage/state"]
    assert set(got) <= set(written["state_cdr"])


def _middle_chunk_with(mcap_path, topic: str):
    """The chunk index of the middle one of the chunks holding messages of `topic`."""
    with open(mcap_path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    channel = next(i for i, c in summary.channels.items() if c.topic == topic)
    chunks = [c for c in summary.chunk_indexes if channel in c.message_index_offsets]
    return chunks[len(chunks) // 2]


def test_missing_metadata_yaml_is_reported_and_the_mcap_is_still_read(sound_bag, tmp_path):
    src, _closed, written = sound_bag
    folder, _mcap = copy_bag(src, tmp_path / "sound")
    (folder / "metadata.yaml").unlink()
    bag = BagReader(folder)
    assert any("metadata.yaml: missing" in p for p in bag.problems)
    assert bag.topics["/stage/state"].message_count == written["counts"]["/stage/state"]
    assert [e.run_id for e in list_experiments(bag)] == ["step-1"]


def test_missing_topic_error_names_the_topic(tmp_path):
    folder = tmp_path / "nocmd"
    write_step_bag(folder, n=1000, skip_topics=("/stage/current_command",
                                                "/experiment_markers"))
    bag = BagReader(folder)
    with pytest.raises(MissingTopicError, match="/experiment_markers"):
        list_experiments(bag)


def test_run_without_command_samples_reports_which_topic_is_missing(tmp_path):
    folder = tmp_path / "nocmd"
    write_step_bag(folder, n=1000, skip_topics=("/stage/current_command",))
    rows = experiment_table(BagReader(folder))
    assert "no /stage/current_command messages" in rows[0]["error"]
    assert rows[0]["live"] is not None  # the live result is still listed


def test_missing_bag_folder_error_names_the_path(tmp_path):
    with pytest.raises(BagError, match="no such bag"):
        BagReader(tmp_path / "absent")
    assert issubclass(ExtractError, BagError)


def _state_bag(folder, search=()):
    from nctf_bringup.bag.writer import write_bag
    from nctf_common.cdr import stage_state

    data = [("/stage/state", stage_state(0, k * 200_000, k, 5e-3, 0, 0.0, False, False, ""))
            for k in range(3)]
    write_bag(folder, {"/stage/state": "nctf_msgs/msg/StageState"}, data, search=search)
    return folder


def test_replay_refuses_a_bag_whose_message_type_changed_since(tmp_path):
    # StageState as it was before reset_count: replayed under today's type its bytes
    # would be misread (reset_count where position_m was), so the replay must refuse it,
    # naming the topic; a bag of today's type is accepted
    import json

    from graph_helpers import in_process_node
    from nctf_bringup.bag.schemas import find_definition, type_hash
    from nctf_bringup.replay_node import ReplayNode
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    old = tmp_path / "share" / "nctf_msgs" / "msg"
    old.mkdir(parents=True)
    text = find_definition("nctf_msgs/msg/StageState").read_text()
    assert "uint32 reset_count" in text
    before = "\n".join(line for line in text.splitlines()
                       if not line.startswith("uint32 reset_count"))
    old.joinpath("StageState.msg").write_text(before)
    # its RIHS01 hash as rosidl would have generated it (rosbags computes the same:
    # checked on today's definition against the installed .json)
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(text, "nctf_msgs/msg/StageState"))
    assert store.hash_rihs01("nctf_msgs/msg/StageState") == type_hash(
        "nctf_msgs/msg/StageState")
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(before, "nctf_msgs/msg/StageState"))
    old.joinpath("StageState.json").write_text(json.dumps({"type_hashes": [{
        "type_name": "nctf_msgs/msg/StageState",
        "hash_string": store.hash_rihs01("nctf_msgs/msg/StageState")}]}))
    stale = _state_bag(tmp_path / "stale", search=[tmp_path / "share"])
    with pytest.raises(BagError, match=r"^/stage/state: the bag's nctf_msgs/msg/StageState "
                       r"\(RIHS01_.*\) is not the installed one .*another version"), \
            in_process_node(ReplayNode, ["--ros-args", "-p", f"bag:={stale}"]):
        pass
    current = _state_bag(tmp_path / "current")
    with in_process_node(ReplayNode, ["--ros-args", "-p", f"bag:={current}"]) as node:
        assert set(node.pubs) == {"/stage/state"}
