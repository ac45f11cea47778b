"""The project's Fast DDS profile against the failure it is for: a participant that dies
without a goodbye (SIGKILL) is dropped by the others within its lease (5 s, Fast DDS's
default 20 s), so reliable writers stop serving its readers that much sooner."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from graph_helpers import REPO, own_context_node

pytestmark = pytest.mark.slow
PROFILE = REPO / "ros2_ws/src/nctf_bringup/config/fastdds.xml"
VICTIM = """
import rclpy
from std_msgs.msg import String
rclpy.init()
n = rclpy.create_node('lease_victim')
n.create_subscription(String, 'lease_probe', lambda m: None, 10)
while True:
    rclpy.spin_once(n, timeout_sec=0.1)
"""


def test_a_sigkilled_participant_is_dropped_within_its_5_s_lease():
    assert os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE") == str(PROFILE)  # env.sh's
    with own_context_node("lease_watch") as (domain, node):
        env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
        victim = subprocess.Popen([sys.executable, "-c", VICTIM], env=env,
                                  start_new_session=True)
        try:
            def listed() -> bool:
                return any(s.node_name == "lease_victim"
                           for s in node.get_subscriptions_info_by_topic("/lease_probe"))

            deadline = time.monotonic() + 30.0
            while not listed() and time.monotonic() < deadline:
                time.sleep(0.05)
            assert listed(), "the victim never appeared"
            os.kill(victim.pid, signal.SIGKILL)
            victim.wait(timeout=10)
            t0 = time.monotonic()
            while listed() and time.monotonic() < t0 + 30.0:
                time.sleep(0.05)
            gone_s = time.monotonic() - t0
        finally:
            if victim.poll() is None:
                victim.kill()
                victim.wait(timeout=10)
    # the lease is 5 s; the default 20 s would fail this by far
    assert 2.0 < gone_s < 8.0, f"dropped {gone_s:.1f} s after SIGKILL"
