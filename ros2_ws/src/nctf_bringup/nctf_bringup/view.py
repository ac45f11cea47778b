"""What the Foxglove live view forwards, and how often; no rclpy, no foxglove.

The view node (foxglove_view_node) only wires this to DDS and to the WebSocket server:
``plan_channels`` turns the graph's topic list into the channels to advertise (one
ros2msg schema per type, from bag.schemas, as the recorder writes them), ``reconcile``
says which DDS subscriptions to open or close as clients subscribe and leave, ``Tap``
decides per topic what a poll forwards, and ``SimClock`` gives every forwarded message a
sim-time log time (the bag's rule), so the live view and a replayed bag line up.

Rate limit, per topic: a per-sample stream (5 kHz) is read from a depth-1 best-effort
subscription at each poll (``max_rate_hz``), so the newest sample is forwarded and the
rest never reach Python; other topics (markers, progress, timing) are forwarded whole.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from .bag import schemas
from .bag.recording import DEFAULT_TOPICS
from .bag.writer import cdr_stamp_ns

__all__ = [
    "DEFAULT_EXCLUDE",
    "DEFAULT_STREAMS",
    "SERVICE_PREFIXES",
    "ChannelPlan",
    "SimClock",
    "Tap",
    "plan_channels",
    "reconcile",
    "service_plan",
]

DEFAULT_STREAMS: tuple[str, ...] = tuple(t for t, s in DEFAULT_TOPICS.items() if s.stream)
"""The graph's per-sample topics: rate-limited."""
DEFAULT_EXCLUDE: tuple[str, ...] = ("/parameter_events",)
"""Topics never advertised (rclpy's own chatter; every node publishes it)."""


@dataclass(frozen=True)
class ChannelPlan:
    """One topic as the view advertises it."""

    topic: str
    type: str           # 'pkg/msg/Type'
    schema: str         # full ros2msg definition (bag.schemas.message_definition)
    stream: bool        # per-sample: newest sample per poll, depth 1
    sim_stamped: bool   # log time from the header stamp (else: the latest sim time)


def plan_channels(
    topics: Iterable[tuple[str, Sequence[str]]],
    *,
    streams: Iterable[str] = DEFAULT_STREAMS,
    exclude: Iterable[str] = DEFAULT_EXCLUDE,
    search: Sequence[str] = (),
) -> tuple[dict[str, ChannelPlan], dict[str, str]]:
    """Channels for the graph's topics (get_topic_names_and_types output) and, for each
    topic left out, why: more than one type, an excluded name, no definition found.

    Kept out rather than guessed: a topic with two types would be decoded with the wrong
    schema by half its readers."""
    streams, exclude = set(streams), set(exclude)
    plans: dict[str, ChannelPlan] = {}
    skipped: dict[str, str] = {}
    for topic, types in topics:
        if topic in exclude:
            skipped[topic] = "excluded"
            continue
        if len(types) != 1:
            skipped[topic] = f"{len(types)} types: {', '.join(types)}"
            continue
        try:
            typ = schemas.normalize_type(types[0])
            text = schemas.message_definition(typ, search)
        except schemas.SchemaError as exc:
            skipped[topic] = str(exc)
            continue
        known = DEFAULT_TOPICS.get(topic)
        stamped = (known.sim_stamped if known is not None and known.type == typ
                   else schemas.stamp_first(typ, search))
        plans[topic] = ChannelPlan(topic, typ, text, topic in streams, stamped)
    return plans, skipped


def reconcile(wanted: Iterable[str], open_: Iterable[str]) -> tuple[list[str], list[str]]:
    """(to open, to close): DDS subscriptions follow the clients' subscriptions, so a
    topic nobody watches costs the graph nothing (no extra reader on its writer)."""
    wanted, open_ = set(wanted), set(open_)
    return sorted(wanted - open_), sorted(open_ - wanted)


@dataclass
class SimClock:
    """Log times in sim time, as the bags have them: a stamped message's own header
    stamp, any other the latest sim stamp seen (0 before the first)."""

    latest_ns: int = 0

    def log_time(self, plan: ChannelPlan, data: bytes) -> int:
        if plan.sim_stamped:
            try:
                t = cdr_stamp_ns(data)
            except ValueError:
                return self.latest_ns
            if t > self.latest_ns:
                self.latest_ns = t
            return t
        return self.latest_ns


@dataclass
class Tap:
    """What one poll of a topic forwards: for a stream only the newest message taken,
    for other topics every one (at most ``max_batch``, the rest next poll).

    ``take`` returns the next queued message or None. Counts are kept for the node's
    status line and the benchmark."""

    plan: ChannelPlan
    max_batch: int = 1000
    taken: int = 0
    forwarded: int = 0

    def poll(self, take) -> list[bytes]:
        out: list[bytes] = []
        for _ in range(self.max_batch):
            data = take()
            if data is None:
                break
            self.taken += 1
            if self.plan.stream:
                out[:] = [data]
            else:
                out.append(data)
        self.forwarded += len(out)
        return out


@dataclass
class RateMeter:
    """Messages forwarded per second over the last report period (status log)."""

    counts: dict[str, int] = field(default_factory=dict)

    def rates(self, taps: Mapping[str, Tap], elapsed_s: float) -> dict[str, float]:
        out = {}
        for topic, tap in taps.items():
            before = self.counts.get(topic, 0)
            out[topic] = (tap.forwarded - before) / elapsed_s if elapsed_s > 0 else 0.0
            self.counts[topic] = tap.forwarded
        return out


SERVICE_PREFIXES: tuple[str, ...] = ("/tuner/", "/stage/", "/controller/", "/recorder/")
"""The graph's own services, offered to Foxglove."""


def service_plan(
    services: Iterable[tuple[str, Sequence[str]]],
    *,
    prefixes: Iterable[str] = SERVICE_PREFIXES,
    search: Sequence[str] = (),
) -> tuple[dict[str, tuple[str, str, str]], dict[str, str]]:
    """Services the view offers to Foxglove's Service Call panel: name -> (type,
    request definition, response definition), and the ones left out with why.

    Only the graph's own services (``prefixes``): the per-node parameter services are
    rclpy's and reached through Foxglove's parameters instead."""
    prefixes = tuple(prefixes)
    out: dict[str, tuple[str, str, str]] = {}
    skipped: dict[str, str] = {}
    for name, types in services:
        if not name.startswith(prefixes):
            continue
        if len(types) != 1:
            skipped[name] = f"{len(types)} types"
            continue
        try:
            req, res = schemas.service_definitions(types[0], search)
        except schemas.SchemaError as exc:
            skipped[name] = str(exc)
            continue
        out[name] = (types[0], req, res)
    return out, skipped
