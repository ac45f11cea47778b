"""Listener: subscriptions that are made again on a new participant when they hear
nothing for `silence_s`, and give up with TimeoutError after `tries` renewals (the
lost-path mode of docs/faults.md cannot be made to happen on purpose; a publisher that
pauses and then stops stands in for it). The publisher runs in this process, its own
context, on a private domain."""

from __future__ import annotations

import time

import pytest
from graph_helpers import own_context_node
from nctf_bringup.client import Listener
from std_msgs.msg import UInt64


@pytest.fixture()
def publisher():
    """(domain, publish(n)): sends UInt64 n on "probe", from a node of its own."""
    with own_context_node("probe_publisher") as (domain, node):
        pub = node.create_publisher(UInt64, "probe", 10)
        yield domain, lambda n: pub.publish(UInt64(data=n))


def poll_until(listener: Listener, cond, timeout_s: float, publish=None) -> None:
    end = time.monotonic() + timeout_s
    k = 0
    while not cond():
        assert time.monotonic() < end, "condition not met"
        if publish is not None:
            k += 1
            publish(k)
        listener.poll(0.05)


def test_a_listener_that_hears_its_topic_is_not_renewed(publisher):
    domain, publish = publisher
    got: list[int] = []
    logged: list[str] = []
    listener = Listener(domain, [(UInt64, "probe", lambda m: got.append(m.data), 10)],
                        silence_s=3.0, log=logged.append)
    try:
        poll_until(listener, lambda: len(got) >= 5, 30, publish)
        t_end = time.monotonic() + 4.0  # longer than silence_s, messages all along
        while time.monotonic() < t_end:
            publish(0)
            listener.poll(0.05)
        assert listener.renewals == 0 and logged == []
    finally:
        listener.close()


def test_a_silent_listener_is_renewed_hears_again_and_gives_up_after_its_tries(publisher):
    domain, publish = publisher
    got: list[int] = []
    logged: list[str] = []
    # silence_s well above a renewed participant's discovery (under 1 s here), so the
    # one renewal hears the publisher before it could be renewed again
    listener = Listener(domain, [(UInt64, "probe", lambda m: got.append(m.data), 10)],
                        silence_s=5.0, tries=1, log=logged.append)
    try:
        poll_until(listener, lambda: bool(got), 30, publish)
        # silence: the first renewal, said so
        poll_until(listener, lambda: listener.renewals == 1, 15)
        assert "nothing on probe for over 5 s; listening from a new participant" in logged[0]
        # the new participant hears the publisher again
        n = len(got)
        poll_until(listener, lambda: len(got) > n, 30, publish)
        assert listener.renewals == 1
        # then silence for good: no renewal left, TimeoutError naming the topic
        with pytest.raises(TimeoutError, match="nothing on probe for 5 s on each of 2 "
                                               "participants"):
            poll_until(listener, lambda: False, 20)
        assert listener.renewals == 1
    finally:
        listener.close()
