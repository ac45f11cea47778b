"""What the Foxglove view offers, from the graph's listings: which topics are advertised
as which channel (TopicChannels) and which services are offered to Foxglove's Service
Call panel (ServiceOffers). No rclpy: the node passes the listings in, and the SDK's
objects are made by the factories given (sdk_channel, sdk_service), so fakes test it."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any, Protocol

from foxglove import Schema
from foxglove.channel import Channel
from foxglove.websocket import MessageSchema, Service, ServiceRequest, ServiceSchema

from . import view

Listing = list[tuple[str, tuple[str, ...]]]


def listing(names_and_types: Iterable[tuple[str, Sequence[str]]]) -> Listing:
    """A get_*_names_and_types answer in a form that compares equal while the graph is
    unchanged, so an unchanged graph is not planned again."""
    return sorted((n, tuple(t)) for n, t in names_and_types)


class SdkChannel(Protocol):
    """What the view asks of a foxglove Channel."""

    def has_sinks(self) -> bool: ...
    def log(self, data: bytes, *, log_time: int) -> None: ...
    def close(self) -> None: ...


def sdk_channel(plan: view.ChannelPlan) -> Channel:
    """A cdr channel with the topic's ros2msg schema (the recorder's)."""
    return Channel(plan.topic, message_encoding="cdr", schema=Schema(
        name=plan.type, encoding="ros2msg", data=plan.schema.encode("utf-8")))


def sdk_service(name: str, type_name: str, req: str, res: str,
                call: Callable[[str, str, ServiceRequest], bytes]) -> Service:
    """A Foxglove service with CDR request/response schemas; a call goes to `call`."""
    def schema(suffix: str, text: str) -> MessageSchema:
        return MessageSchema(encoding="cdr", schema=Schema(
            name=f"{type_name}_{suffix}", encoding="ros2msg", data=text.encode()))

    return Service(name, schema=ServiceSchema(
        type_name, request=schema("Request", req), response=schema("Response", res)),
        handler=lambda request: call(name, type_name, request))


class TopicChannels:
    """Topic -> its advertised channel, kept in step with the graph's topic list: a new
    topic gets a channel, one whose type changed a new one with the new schema. A topic
    that leaves the graph keeps its channel (a replay started again reuses it)."""

    def __init__(self, log: Any, make_channel: Callable[[view.ChannelPlan], SdkChannel],
                 *, streams: Iterable[str], exclude: Iterable[str]) -> None:
        self._log = log
        self._make = make_channel
        self._streams, self._exclude = list(streams), list(exclude)
        self._listed: Listing = []
        self.plans: dict[str, view.ChannelPlan] = {}
        self.channels: dict[str, SdkChannel] = {}
        self.skipped: dict[str, str] = {}

    def update(self, topics: Listing, retire: Callable[[str], None]) -> None:
        """Advertise new topics (and ones whose type changed; `retire` first closes what
        reads the old channel); nothing is planned while the listing is unchanged."""
        if topics == self._listed:
            return
        self._listed = topics
        plans, skipped = view.plan_channels(topics, streams=self._streams,
                                            exclude=self._exclude)
        for topic, why in skipped.items():
            if self.skipped.get(topic) != why and why != "excluded":
                self._log.warning(f"not advertising {topic}: {why}")
        self.skipped = skipped
        for topic, plan in plans.items():
            old = self.plans.get(topic)
            if old is not None and old.type == plan.type:
                continue
            if old is not None:  # the type changed: a new channel with the new schema
                retire(topic)
                self.channels.pop(topic).close()
            self.plans[topic] = plan
            self.channels[topic] = self._make(plan)
            self._log.info(f"advertising {topic} ({plan.type}"
                           f"{', rate-limited' if plan.stream else ''})")


class ServiceOffers:
    """The graph's own services (view.SERVICE_PREFIXES) offered to Foxglove, each once.

    The graph also lists services that only have clients (the tuner's of recorder/*):
    one is offered only once `count_services` finds a server, and looked at again at
    every update until then. One that cannot be offered is warned about once."""

    def __init__(self, log: Any, count_services: Callable[[str], int],
                 make_service: Callable[[str, str, str, str], Any],
                 add_services: Callable[[list[Any]], None]) -> None:
        self._log = log
        self._count = count_services
        self._make = make_service
        self._add = add_services
        self._listed: Listing = []
        self._unserved = False
        self.offered: dict[str, str] = {}  # name -> type
        self.skipped: dict[str, str] = {}  # name -> why not offered

    def update(self, services: Listing) -> None:
        if services == self._listed and not self._unserved:
            return
        self._listed = services
        served, self._unserved = [], False
        for n, t in services:
            if n in self.offered:
                continue
            if self._count(n) > 0:
                served.append((n, t))
            elif n.startswith(view.SERVICE_PREFIXES):
                self._unserved = True
        found, skipped = view.service_plan(served)
        for name, why in skipped.items():
            if self.skipped.get(name) != why:
                self._log.warning(f"not offering service {name}: {why}")
        self.skipped.update(skipped)
        new = sorted(found)
        if not new:
            return
        self._add([self._make(n, *found[n]) for n in new])
        for n in new:
            self.offered[n] = found[n][0]
        self._log.info(f"offering services {', '.join(new)}")
