"""NCTF_DISCOVERY: what scripts/env.sh gives for each mode (docs/security.md).

The running node's side (loopback: every UDP socket on 127.0.0.1, no shared memory) is
test_faults_requests.py::test_loopback_discovery_binds_127_0_0_1_only_and_maps_no_shared_memory;
here only the environment and the profile, without DDS.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest
from graph_helpers import REPO, graph

PROFILE = REPO / "ros2_ws/src/nctf_bringup/config/fastdds_loopback_udp.xml"
NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def env_for(mode: str | None) -> dict[str, str]:
    return graph.ros_env(None, 7, discovery=mode)


def test_loopback_is_the_default(monkeypatch):
    monkeypatch.delenv("NCTF_DISCOVERY", raising=False)
    env = env_for(None)
    assert env["NCTF_DISCOVERY"] == "loopback"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(PROFILE)


def test_loopback_uses_the_profile(monkeypatch):
    monkeypatch.setenv("NCTF_DISCOVERY", "subnet")  # the argument wins over the variable
    env = env_for("loopback")
    assert env["NCTF_DISCOVERY"] == "loopback"
    # rmw_fastrtps keeps a profile's transports only in the SUBNET range
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(PROFILE)
    assert "ROS_LOCALHOST_ONLY" not in env


@pytest.mark.parametrize("mode, scope", [("localhost", "LOCALHOST"), ("subnet", "SUBNET")])
def test_the_other_modes_drop_our_profile(monkeypatch, mode, scope):
    monkeypatch.setenv("FASTRTPS_DEFAULT_PROFILES_FILE", str(PROFILE))  # an earlier sourcing
    env = env_for(mode)
    assert env["NCTF_DISCOVERY"] == mode
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == scope
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in env


def test_a_profile_of_ones_own_is_kept_outside_loopback(monkeypatch, tmp_path):
    own = tmp_path / "mine.xml"
    monkeypatch.setenv("FASTRTPS_DEFAULT_PROFILES_FILE", str(own))
    assert env_for("localhost")["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(own)
    assert env_for("loopback")["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(PROFILE)


def test_loopback_without_fast_dds_falls_back_to_localhost(monkeypatch):
    """The profile is Fast DDS's: another rmw with the SUBNET range would reach the network."""
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp")
    env = env_for("loopback")
    assert env["NCTF_DISCOVERY"] == "localhost"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in env


def test_an_unknown_mode_is_refused_by_name():
    with pytest.raises(ValueError, match="'lan'"):
        env_for("lan")


def test_the_profile_confines_fast_dds_to_loopback_udp():
    root = ET.parse(PROFILE).getroot()
    (participant,) = root.findall("f:participant", NS)
    assert participant.get("is_default_profile") == "true"
    rtps = participant.find("f:rtps", NS)
    assert rtps.findtext("f:useBuiltinTransports", namespaces=NS) == "false"
    used = [t.text for t in rtps.findall("f:userTransports/f:transport_id", NS)]
    descriptors = {d.findtext("f:transport_id", namespaces=NS): d
                   for d in root.findall("f:transport_descriptors/f:transport_descriptor", NS)}
    assert [descriptors[t].findtext("f:type", namespaces=NS) for t in used] == ["UDPv4"]
    assert [a.text for t in used
            for a in descriptors[t].findall("f:interfaceWhiteList/f:address", NS)] == ["127.0.0.1"]
    peers = rtps.findall("f:builtin/f:initialPeersList/f:locator/f:udpv4/f:address", NS)
    assert [p.text for p in peers] == ["127.0.0.1"]
    assert rtps.find("f:builtin/f:metatrafficMulticastLocatorList", NS) is None
