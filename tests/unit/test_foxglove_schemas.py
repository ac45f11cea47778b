"""The ros2msg schemas in our bags name each dependency as rosbag2 does, so Foxglove reads
them; bags written with the old names (``MSG: std_msgs/msg/Header``) still read.

Foxglove's parser (@foxglove/rosmsg 5.0.5) looks a qualified field type (``std_msgs/Header
header``) up by its exact section name: every section must be named as the field that
uses it spells the type (a bare ``Type`` inside ``pkg`` as ``pkg/Type``), and every field
type must resolve. The check below parses the schema text itself, independently of
nctf_bringup.bag.schemas, over every type the recorder writes and every nctf_msgs message.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory
from nctf_bringup.bag import schemas
from nctf_bringup.bag.reader import BagReader
from nctf_bringup.bag.recording import DEFAULT_TOPICS
from nctf_bringup.bag.synthetic import write_step_bag
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

MSG_DIR = Path(__file__).resolve().parents[2] / "ros2_ws" / "src" / "nctf_msgs" / "msg"
PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
              "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"}
RECORDED = sorted({spec.type for spec in DEFAULT_TOPICS.values()})
ALL_TYPES = sorted(set(RECORDED) | {f"nctf_msgs/msg/{f.stem}" for f in MSG_DIR.glob("*.msg")})


def sections(text: str) -> list[tuple[str | None, str]]:
    """(section name, body) of a ros2msg schema; the top level has name None."""
    parts = re.split(r"^={80}$\n", text, flags=re.M)
    out: list[tuple[str | None, str]] = [(None, parts[0])]
    for part in parts[1:]:
        head, _, body = part.partition("\n")
        assert head.startswith("MSG: "), head
        out.append((head[5:].strip(), body))
    return out


def field_types(body: str) -> list[str]:
    """The message types of a .msg body's fields, as spelled."""
    out = []
    for raw in body.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        typ = re.sub(r"\[.*\]$", "", line.split()[0]).split("<=")[0]
        if typ not in PRIMITIVES:  # constants are primitive: left out here too
            out.append(typ)
    return out


@pytest.mark.parametrize("type_name", ALL_TYPES)
def test_every_dependency_is_named_as_its_field_spells_it_and_every_name_resolves(
        type_name):
    text = schemas.message_definition(type_name)
    secs = sections(text)
    names = [n for n, _ in secs[1:]]
    assert len(names) == len(set(names)), names  # each section once
    root_pkg = type_name.split("/")[0]
    used: set[str] = set()
    for name, body in secs:
        pkg = root_pkg if name is None else name.split("/")[0]
        for typ in field_types(body):
            spelled = typ if "/" in typ else f"{pkg}/{typ}"
            assert spelled in names, (type_name, name, typ, names)  # resolves exactly
            used.add(spelled)
    assert used == set(names), (type_name, names, used)  # no section nobody uses


def test_stage_state_names_header_and_time_as_rosbag2_does():
    blocks = schemas.message_definition("nctf_msgs/msg/StageState").split(
        "\n" + "=" * 80 + "\n")
    assert [b.splitlines()[0] for b in blocks[1:]] == [
        "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]


def test_a_bare_type_inside_its_package_is_named_with_the_package(tmp_path):
    pkg = tmp_path / "demo_msgs" / "msg"
    pkg.mkdir(parents=True)
    (pkg / "Outer.msg").write_text("Inner inner\ndemo_msgs/msg/Inner[] more\n"
                                   "int32 X=3\nstring<=8 s\n")
    (pkg / "Inner.msg").write_text("builtin_interfaces/Time t\n")
    (tmp_path / "builtin_interfaces" / "msg").mkdir(parents=True)
    (tmp_path / "builtin_interfaces" / "msg" / "Time.msg").write_text(
        "int32 sec\nuint32 nanosec\n")
    text = schemas.message_definition("demo_msgs/msg/Outer", [tmp_path])
    names = [n for n, _ in sections(text)[1:]]
    # as rosbag2: one section per spelling, bare names qualified with the package
    assert names == ["demo_msgs/Inner", "builtin_interfaces/Time", "demo_msgs/msg/Inner"]
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, "demo_msgs/msg/Outer"))
    assert "demo_msgs/msg/Inner" in store.fielddefs


@pytest.mark.parametrize("type_name", RECORDED)
def test_rosbags_parses_every_recorded_schema(type_name):
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(schemas.message_definition(type_name), type_name))
    assert type_name in store.fielddefs
    assert schemas.type_hash(type_name) in ("", store.hash_rihs01(type_name))


def old_style(text: str) -> str:
    """The schema as bags before this change named their sections: pkg/msg/Type."""
    return re.sub(r"^MSG: ([A-Za-z0-9_]+)/([A-Za-z0-9_]+)$", r"MSG: \1/msg/\2", text,
                  flags=re.M)


def test_new_bags_and_old_style_bags_both_decode_with_rosbags_and_mcap_ros2(tmp_path):
    closed, written = write_step_bag(tmp_path / "new", n=400)
    # the same messages under old-style schema names, as earlier bags hold them
    old = tmp_path / "old.mcap"
    with open(closed.mcap_path, "rb") as src, open(old, "wb") as dst:
        reader = make_reader(src)
        summary = reader.get_summary()
        assert all("MSG: std_msgs/Header" in s.data.decode() for s in summary.schemas.values()
                   if s.name.startswith("nctf_msgs/"))
        w = Writer(dst, compression=CompressionType.NONE)
        w.start(profile="ros2", library="old-style test")
        sids = {sid: w.register_schema(s.name, s.encoding,
                                       old_style(s.data.decode()).encode())
                for sid, s in summary.schemas.items()}
        cids = {cid: w.register_channel(c.topic, c.message_encoding, sids[c.schema_id],
                                        c.metadata)
                for cid, c in summary.channels.items()}
        for _s, ch, msg in reader.iter_messages(log_time_order=True):
            w.add_message(cids[ch.id], msg.log_time, msg.data, msg.publish_time)
        w.finish()
    for path in (closed.mcap_path, old):
        with open(path, "rb") as fh:
            idx = [d.sample_index for _s, c, _m, d in
                   make_reader(fh, decoder_factories=[DecoderFactory()])
                   .iter_decoded_messages(topics=["/stage/state"])]
        assert len(idx) == written["counts"]["/stage/state"], path
    # rosbags (through the project's reader) with the bag's own schemas, old names too
    store = get_typestore(Stores.EMPTY)
    with open(old, "rb") as fh:
        for s in make_reader(fh).get_summary().schemas.values():
            assert "MSG: std_msgs/msg/Header" in s.data.decode() or \
                not s.name.startswith("nctf_msgs/")
            store.register(get_types_from_msg(s.data.decode(), s.name))
    bag = BagReader(tmp_path / "new")
    first = next(bag.messages(["/stage/state"]))
    assert store.deserialize_cdr(first.data, first.type).sample_index == \
        bag.decode(first).sample_index
