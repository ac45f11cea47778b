"""nctf_common.intra_process without DDS: the order and depth of in-process delivery,
and the Fast DDS profile a composing process gets (ignore_local_endpoints over the
project's or the user's own profile, which keeps its settings)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from graph_helpers import REPO
from nctf_common import intra_process
from nctf_common.intra_process import _Bus, composed_profile

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
CONFIG = REPO / "ros2_ws/src/nctf_bringup/config"


def test_delivery_is_in_order_and_a_callback_that_publishes_only_queues():
    """A lockstep loop through the bus: each callback posts the next message; the drain
    delivers them one after another instead of recursing (depth stays 1)."""
    bus = _Bus()
    seen: list[tuple[str, int]] = []
    depth = [0, 0]  # current, max

    def make(name: str, other: list):
        def cb(data: bytes) -> None:
            depth[0] += 1
            depth[1] = max(depth[1], depth[0])
            k = int(data)
            seen.append((name, k))
            if k < 1000:
                bus.post(other.subscribers, str(k + 1).encode())
            depth[0] -= 1
        return cb

    sim, ctl = bus.topic("/stage/state"), bus.topic("/stage/current_command")
    ctl.subscribers = (make("controller", sim),)
    sim.subscribers = (make("sim", ctl),)
    bus.post(ctl.subscribers, b"0")
    assert bus.drain(10) == 10  # a bounded turn leaves the rest queued
    assert bus.drain() == 991
    assert [k for _, k in seen] == list(range(1001))
    assert [n for n, _ in seen[:4]] == ["controller", "sim", "controller", "sim"]
    assert depth[1] == 1
    assert not bus.queue


def test_a_drain_inside_a_delivery_returns_at_once():
    bus = _Bus()
    inner: list[int] = []
    subs = (lambda data: inner.append(bus.drain()),)
    bus.post(subs, b"a")
    bus.post(subs, b"b")
    assert bus.drain() == 2
    assert inner == [0, 0]


def _default_participant(path) -> ET.Element:
    root = ET.parse(path).getroot()
    return next(p for p in root.findall("f:participant", NS)
                if p.get("is_default_profile") == "true")


def _properties(part: ET.Element) -> dict[str, str]:
    return {p.findtext("f:name", namespaces=NS): p.findtext("f:value", namespaces=NS)
            for p in part.findall("f:rtps/f:propertiesPolicy/f:properties/f:property", NS)}


def test_the_composed_profile_adds_ignore_local_endpoints_and_keeps_the_base(tmp_path):
    base = CONFIG / "fastdds_loopback_udp.xml"  # NCTF_DISCOVERY=loopback's profile
    part = _default_participant(composed_profile(str(base), tmp_path))
    assert _properties(part) == {"fastdds.ignore_local_endpoints": "true"}
    # the transports of the base stay as they were
    assert part.findtext("f:rtps/f:useBuiltinTransports", namespaces=NS) == "false"


def test_the_composed_profile_without_a_base_is_a_profile_of_its_own(tmp_path):
    part = _default_participant(composed_profile(None, tmp_path))
    assert _properties(part) == {"fastdds.ignore_local_endpoints": "true"}


def test_a_property_already_there_is_not_doubled(tmp_path):
    once = composed_profile(str(CONFIG / "fastdds_loopback_udp.xml"), tmp_path)
    twice = composed_profile(str(once), tmp_path)
    props = _default_participant(twice).findall(
        "f:rtps/f:propertiesPolicy/f:properties/f:property", NS)
    assert len(props) == 1


def test_without_enable_the_nodes_get_rclpys_own_endpoints():
    assert not intra_process.enabled()
    assert intra_process.local_publishers("/stage/state") == 0
