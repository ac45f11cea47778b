"""The Foxglove view's offers and forwarding without ROS or a server: which topics get a
channel as the graph's listing changes (view_channels.TopicChannels), which services are
offered and when they are looked at again (ServiceOffers), and what the forwarder does
with client subscriptions, taps and polls (view_forwarder.Forwarder), on fakes of the
SDK's channels and of the taps."""

from __future__ import annotations

import time
from collections import deque

from nctf_bringup import view
from nctf_bringup.view_channels import ServiceOffers, TopicChannels, listing
from nctf_bringup.view_forwarder import Forwarder
from rclpy.serialization import serialize_message

STATE = ("/stage/state", ("nctf_msgs/msg/StageState",))
MARKERS = ("/experiment_markers", ("nctf_msgs/msg/ExperimentMarker",))


class Log:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, msg: str) -> None:
        self.lines.append(("info", msg))

    def warning(self, msg: str) -> None:
        self.lines.append(("warning", msg))

    def error(self, msg: str, **_throttle) -> None:
        self.lines.append(("error", msg))

    def texts(self, level: str) -> list[str]:
        return [m for lv, m in self.lines if lv == level]


class FakeChannel:
    def __init__(self, plan: view.ChannelPlan) -> None:
        self.plan = plan
        self.sinks = False
        self.logged: list[tuple[int, bytes]] = []
        self.closed = False

    def has_sinks(self) -> bool:
        return self.sinks

    def log(self, data: bytes, *, log_time: int) -> None:
        self.logged.append((log_time, data))

    def close(self) -> None:
        self.closed = True


class FakeSource:
    """Taps named by their topic; `queues` holds what each would take."""

    def __init__(self) -> None:
        self.queues: dict[str, deque[bytes]] = {}
        self.opened: list[str] = []
        self.closed: list[str] = []

    def open(self, topic: str, plan: view.ChannelPlan) -> str:
        self.opened.append(topic)
        self.queues.setdefault(topic, deque())
        return topic

    def close(self, topic: str, source: str) -> None:
        self.closed.append(source)

    def take(self, source: str) -> bytes | None:
        q = self.queues[source]
        return q.popleft() if q else None


def channels(log: Log) -> TopicChannels:
    return TopicChannels(log, FakeChannel, streams=view.DEFAULT_STREAMS,
                         exclude=view.DEFAULT_EXCLUDE)


def test_a_listing_compares_equal_whatever_the_graphs_order_and_sequence_types():
    assert listing([("/b", ["x/msg/B"]), ("/a", ("x/msg/A",))]) == listing(
        [("/a", ["x/msg/A"]), ("/b", ("x/msg/B",))]) == [("/a", ("x/msg/A",)),
                                                         ("/b", ("x/msg/B",))]


def test_topics_get_a_channel_once_and_a_new_one_when_their_type_changes():
    log, retired = Log(), []
    book = channels(log)
    twice = ("/twice", ("nctf_msgs/msg/StageState", "nctf_msgs/msg/StageTruth"))
    book.update([STATE, MARKERS, twice, ("/parameter_events", ("x/msg/P",))], retired.append)
    state = book.channels["/stage/state"]
    assert state.plan.type == "nctf_msgs/msg/StageState" and state.plan.stream
    assert sorted(book.channels) == ["/experiment_markers", "/stage/state"]
    assert "advertising /stage/state (nctf_msgs/msg/StageState, rate-limited)" in log.texts(
        "info")
    assert "advertising /experiment_markers (nctf_msgs/msg/ExperimentMarker)" in log.texts(
        "info")
    # the two-typed topic is warned about; the excluded one is not
    assert log.texts("warning") == [
        "not advertising /twice: 2 types: nctf_msgs/msg/StageState, nctf_msgs/msg/StageTruth"]
    n = len(log.lines)
    book.update([STATE, twice, ("/other", ("nctf_msgs/msg/Progress",))], retired.append)
    # the new topic is advertised; /twice, skipped for the same reason, is not warned
    # again; /experiment_markers left the graph and keeps its channel
    assert log.lines[n:] == [("info", "advertising /other (nctf_msgs/msg/Progress)")]
    assert book.channels["/stage/state"] is state and "/experiment_markers" in book.channels
    assert retired == []
    book.update([("/stage/state", ("nctf_msgs/msg/StageTruth",))], retired.append)
    assert retired == ["/stage/state"] and state.closed
    assert book.channels["/stage/state"].plan.type == "nctf_msgs/msg/StageTruth"


def test_an_unchanged_listing_is_not_planned_again():
    log = Log()
    book = channels(log)
    book.update([STATE], lambda _t: None)
    n, state = len(log.lines), book.channels["/stage/state"]
    book.update(listing([("/stage/state", ["nctf_msgs/msg/StageState"])]), lambda _t: None)
    assert len(log.lines) == n and book.channels["/stage/state"] is state


class Graph:
    """count_services and the server's add_services, recorded."""

    def __init__(self, servers: dict[str, int]) -> None:
        self.servers = servers
        self.counted: list[str] = []
        self.added: list[list[tuple]] = []

    def count(self, name: str) -> int:
        self.counted.append(name)
        return self.servers.get(name, 0)

    def offers(self, log: Log) -> ServiceOffers:
        return ServiceOffers(log, self.count, lambda *spec: spec, self.added.append)


RUN = ("/tuner/run_open_loop", ("nctf_msgs/srv/RunOpenLoop",))
START = ("/recorder/start_recording", ("nctf_msgs/srv/StartRecording",))
BROKEN = ("/tuner/broken", ("nctf_msgs/srv/NoSuchService",))
FOREIGN = ("/someone/else", ("std_srvs/srv/Trigger",))


def test_a_service_is_offered_once_a_server_answers_and_looked_at_until_then():
    log, graph = Log(), Graph({RUN[0]: 1, BROKEN[0]: 1})
    offers = graph.offers(log)
    services = [BROKEN, START, RUN, FOREIGN]
    offers.update(services)
    # only the served one of the graph's own; the recorder's has only the tuner's client
    assert [[s[:2] for s in batch] for batch in graph.added] == [
        [("/tuner/run_open_loop", "nctf_msgs/srv/RunOpenLoop")]]
    assert offers.offered == {"/tuner/run_open_loop": "nctf_msgs/srv/RunOpenLoop"}
    assert "offering services /tuner/run_open_loop" in log.texts("info")
    [warned] = log.texts("warning")
    assert warned.startswith("not offering service /tuner/broken: ")
    # the same listing: the unserved one is looked at again (the offered one is not)
    graph.counted.clear()
    offers.update(services)
    assert START[0] in graph.counted and RUN[0] not in graph.counted
    assert len(graph.added) == 1
    graph.servers[START[0]] = 1  # the recorder came up
    offers.update(services)
    assert [s[0] for s in graph.added[-1]] == ["/recorder/start_recording"]
    assert log.texts("info")[-1] == "offering services /recorder/start_recording"
    # everything of the graph's own served: an unchanged listing is not looked at
    graph.counted.clear()
    offers.update(services)
    assert graph.counted == [] and len(graph.added) == 2
    # the broken service was planned at every look but warned about once
    assert len(log.texts("warning")) == 1


def test_a_foreign_service_without_a_server_does_not_keep_the_listing_looked_at():
    graph = Graph({})
    offers = graph.offers(Log())
    offers.update([FOREIGN])
    graph.counted.clear()
    offers.update([FOREIGN])
    assert graph.counted == [] and graph.added == [] and offers.offered == {}


def state_bytes(sec: int, index: int) -> bytes:
    from nctf_msgs.msg import StageState

    msg = StageState(sample_index=index)
    msg.header.stamp.sec = sec
    return serialize_message(msg)


def forwarder(log: Log, source: FakeSource, times: list[int], clock=time.monotonic,
              status_period_s: float = 0.0) -> Forwarder:
    fw = Forwarder(channels(log), source, log, times.append, max_rate_hz=100.0,
                   status_period_s=status_period_s, clock=clock)
    fw.advertise([STATE, MARKERS])
    return fw


def test_taps_follow_the_clients_and_a_poll_forwards_the_newest_sample_in_sim_time():
    log, source, times = Log(), FakeSource(), []
    fw = forwarder(log, source, times)
    fw.follow_clients()
    assert source.opened == [] and fw.taps == {}  # nobody watches: no tap
    state = fw.channels.channels["/stage/state"]
    state.sinks = True
    fw.follow_clients()
    assert source.opened == ["/stage/state"] and list(fw.taps) == ["/stage/state"]
    source.queues["/stage/state"].extend([state_bytes(1, 1), state_bytes(2, 2)])
    fw.poll()
    assert state.logged == [(2_000_000_000, state_bytes(2, 2))]  # newest, its stamp
    assert times == [2_000_000_000]
    fw.poll()  # nothing new: the server's time is not sent again
    assert times == [2_000_000_000] and len(state.logged) == 1
    state.sinks = False
    fw.follow_clients()
    assert source.closed == ["/stage/state"] and fw.taps == {}


def test_a_channel_replaced_for_a_new_type_closes_its_tap_first():
    log, source = Log(), FakeSource()
    fw = forwarder(log, source, [])
    fw.channels.channels["/stage/state"].sinks = True
    fw.follow_clients()
    fw.advertise([("/stage/state", ("nctf_msgs/msg/StageTruth",)), MARKERS])
    assert source.closed == ["/stage/state"] and fw.taps == {}
    fw.channels.channels["/stage/state"].sinks = True
    fw.follow_clients()  # opened again, with the new type's plan
    assert fw.taps["/stage/state"][1].plan.type == "nctf_msgs/msg/StageTruth"


def test_the_status_line_gives_the_forwarded_rates_once_a_period():
    log, source, now = Log(), FakeSource(), [0.0]
    fw = forwarder(log, source, [], clock=lambda: now[0], status_period_s=10.0)
    fw.channels.channels["/experiment_markers"].sinks = True
    fw.follow_clients()
    source.queues["/experiment_markers"].extend([b"m"] * 50)  # events: forwarded whole
    now[0] = 9.0
    fw.poll()
    assert not any(m.startswith("forwarded") for m in log.texts("info"))
    now[0] = 10.0
    fw.poll()
    assert log.texts("info")[-1] == "forwarded msg/s: /experiment_markers 5"


def test_the_poll_thread_forwards_until_stopped_and_closes_every_tap():
    log, source = Log(), FakeSource()
    fw = forwarder(log, source, [])
    markers = fw.channels.channels["/experiment_markers"]
    markers.sinks = True
    source.queues["/experiment_markers"] = deque([b"a", b"b"])
    fw.start()
    try:
        deadline = time.monotonic() + 10.0
        while len(markers.logged) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        fw.stop()
    assert [d for _t, d in markers.logged] == [b"a", b"b"]
    assert source.closed == ["/experiment_markers"] and fw.taps == {}
    assert log.texts("error") == []
