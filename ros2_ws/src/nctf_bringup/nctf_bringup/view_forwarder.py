"""The Foxglove view's forwarding: a tap per topic while a client subscribes to its
channel, each poll's messages logged to the channel with a sim-time log time, the
server's time broadcast, a status line of the forwarded rates; and the thread that
does it. No rclpy: the taps come from a TapSource (view_taps) or a fake."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

from . import view
from .view_channels import Listing, TopicChannels


class Source(Protocol):
    """Where the taps come from (view_taps.TapSource)."""

    def open(self, topic: str, plan: view.ChannelPlan) -> Any: ...
    def close(self, topic: str, source: Any) -> None: ...
    def take(self, source: Any) -> bytes | None: ...


class Forwarder:
    """Client subscriptions -> taps; taps -> Channel.log. `broadcast_time` is the
    server's; `clock` is time.monotonic but for tests."""

    def __init__(self, channels: TopicChannels, source: Source, log: Any,
                 broadcast_time: Callable[[int], None], *, max_rate_hz: float,
                 status_period_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.channels = channels
        self._source = source
        self._log = log
        self._broadcast_time = broadcast_time
        self._period = 1.0 / max_rate_hz
        self._status_period = status_period_s
        self._clock = clock
        self.taps: dict[str, tuple[Any, view.Tap]] = {}
        self.sim_clock = view.SimClock()
        self._sent_time = -1
        self._meter = view.RateMeter()
        self._last_status = clock()
        self._lock = threading.Lock()  # channels and taps: discovery vs the poll thread
        self._running = threading.Event()
        self._thread: threading.Thread | None = None

    def advertise(self, topics: Listing) -> None:
        """The graph's topic listing -> channels (TopicChannels.update), out of the poll's
        way; a tap on a channel that is replaced is closed first."""
        with self._lock:
            self.channels.update(topics, retire=self.close_tap)

    def follow_clients(self) -> None:
        """Open and close taps as clients subscribe and leave."""
        wanted = [t for t, ch in self.channels.channels.items() if ch.has_sinks()]
        to_open, to_close = view.reconcile(wanted, self.taps)
        for topic in to_close:
            self.close_tap(topic)
        for topic in to_open:
            plan = self.channels.plans[topic]
            self.taps[topic] = (self._source.open(topic, plan), view.Tap(plan))

    def poll(self) -> None:
        """Forward what the taps hold."""
        for topic, (sub, tap) in self.taps.items():
            channel = self.channels.channels[topic]
            for data in tap.poll(lambda s=sub: self._source.take(s)):
                channel.log(data, log_time=self.sim_clock.log_time(tap.plan, data))
        if self.sim_clock.latest_ns != self._sent_time and self.taps:
            self._sent_time = self.sim_clock.latest_ns
            self._broadcast_time(self._sent_time)
        self._status()

    def close_tap(self, topic: str) -> None:
        entry = self.taps.pop(topic, None)
        if entry is not None:
            self._source.close(topic, entry[0])

    def _status(self) -> None:
        now = self._clock()
        if self._status_period <= 0 or now - self._last_status < self._status_period:
            return
        rates = self._meter.rates({t: tap for t, (_s, tap) in self.taps.items()},
                                  now - self._last_status)
        self._last_status = now
        if rates:
            self._log.info("forwarded msg/s: " + ", ".join(
                f"{t} {r:.0f}" for t, r in sorted(rates.items())))

    # -- the poll thread -----------------------------------------------------------------
    def start(self) -> None:
        """The taps are followed and polled by a thread of their own, not by executor
        timers: with timers the view took about 10% of a core for one subscribed stream,
        with the thread 6.5% (the rest is DDS receiving the 5 kHz samples)."""
        self._running.set()
        self._thread = threading.Thread(target=self._loop, name="foxglove_view_poll",
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and close every tap."""
        self._running.clear()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        for topic in list(self.taps):
            self.close_tap(topic)

    def _loop(self) -> None:
        """Follow the clients at 10 Hz; while any topic has one, poll at max_rate_hz.
        An unwatched view sleeps."""
        next_follow = next_poll = time.monotonic()
        while self._running.is_set():
            now = time.monotonic()
            try:
                if now >= next_follow:
                    next_follow = now + 0.1
                    with self._lock:
                        self.follow_clients()
                if self.taps:
                    with self._lock:
                        self.poll()
                    next_poll = max(next_poll + self._period, now)
                else:
                    next_poll = next_follow
            except Exception as exc:  # the view goes on; the reason is in the log
                self._log.error(f"poll failed: {exc!r}", throttle_duration_sec=5.0)
            time.sleep(max(0.0, min(next_poll, next_follow) - time.monotonic()))
