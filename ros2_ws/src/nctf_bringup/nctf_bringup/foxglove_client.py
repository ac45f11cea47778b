"""A minimal Foxglove WebSocket protocol client on the `websockets` package, as the
Foxglove app speaks it (not the SDK's own loopback): what the tests and
scripts/bench_view.py watch the live view with, and a way to script a check of it.

Subprotocol: foxglove-sdk's server (0.30.3, as foxglove_bridge 3.x) accepts only
``foxglove.sdk.v1``, the same protocol as ``foxglove.websocket.v1`` under its new name; a
client offering only the old name is refused at the handshake (HTTP 400 "Missing
expected sec-websocket-protocol header"). Current Foxglove offers the new name.

JSON text frames carry serverInfo, advertise, advertiseServices, status and
serviceCallFailure; binary frames carry message data (opcode 1: subscription id,
log time, payload), time (opcode 2) and service call responses (opcode 3). Every wait
has a deadline.
"""

from __future__ import annotations

import json
import re
import struct
import time
from dataclasses import dataclass, field
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOL = "foxglove.sdk.v1"
OLD_SUBPROTOCOL = "foxglove.websocket.v1"


@dataclass
class Received:
    """What one client has heard so far."""

    server_info: dict[str, Any] | None = None
    channels: dict[str, dict[str, Any]] = field(default_factory=dict)  # by topic
    services: dict[str, dict[str, Any]] = field(default_factory=dict)  # by name
    statuses: list[dict[str, Any]] = field(default_factory=list)
    messages: dict[int, list[tuple[int, bytes]]] = field(default_factory=dict)  # by sub id
    times: list[int] = field(default_factory=list)
    responses: dict[int, tuple[str, bytes]] = field(default_factory=dict)  # by call id
    failures: dict[int, str] = field(default_factory=dict)  # by call id
    parameters: dict[str, list[dict[str, Any]]] = field(default_factory=dict)  # by id


class FoxgloveClient:
    """One WebSocket connection to the view."""

    def __init__(self, url: str, timeout_s: float = 10.0,
                 subprotocols: tuple[str, ...] = (SUBPROTOCOL,)) -> None:
        self.ws: ClientConnection = connect(
            url, subprotocols=list(subprotocols), open_timeout=timeout_s, max_size=None,
            proxy=None, compression=None, legacy=True)
        assert self.ws.subprotocol == SUBPROTOCOL, self.ws.subprotocol
        self.got = Received()
        self._next_id = 1

    def close(self) -> None:
        self.ws.close()

    def __enter__(self) -> FoxgloveClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- receiving -----------------------------------------------------------------------
    def pump(self, seconds: float) -> None:
        """Read and file every frame that comes within `seconds`."""
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return
            self._file(frame)

    def until(self, cond, timeout_s: float, what: str) -> None:
        end = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > end:
                raise TimeoutError(f"no {what} within {timeout_s} s; statuses "
                                   f"{self.got.statuses[-3:]}, channels "
                                   f"{sorted(self.got.channels)}")
            self.pump(0.1)

    def _file(self, frame: str | bytes) -> None:
        g = self.got
        if isinstance(frame, str):
            msg = json.loads(frame)
            op = msg.get("op")
            if op == "serverInfo":
                g.server_info = msg
            elif op == "advertise":
                for ch in msg["channels"]:
                    g.channels[ch["topic"]] = ch
            elif op == "unadvertise":
                ids = set(msg["channelIds"])
                g.channels = {t: c for t, c in g.channels.items() if c["id"] not in ids}
            elif op == "advertiseServices":
                for s in msg["services"]:
                    g.services[s["name"]] = s
            elif op == "status":
                g.statuses.append(msg)
            elif op == "parameterValues":
                g.parameters[msg.get("id") or ""] = msg["parameters"]
            elif op == "serviceCallFailure":
                g.failures[msg["callId"]] = msg["message"]
            return
        opcode = frame[0]
        if opcode == 1:
            sub, log_time = struct.unpack_from("<IQ", frame, 1)
            g.messages.setdefault(sub, []).append((log_time, bytes(frame[13:])))
        elif opcode == 2:
            g.times.append(struct.unpack_from("<Q", frame, 1)[0])
        elif opcode == 3:
            _sid, call, n = struct.unpack_from("<III", frame, 1)
            enc = bytes(frame[13:13 + n]).decode()
            g.responses[call] = (enc, bytes(frame[13 + n:]))

    # -- sending -------------------------------------------------------------------------
    def subscribe(self, topic: str) -> int:
        """Subscribe to an advertised topic; returns the subscription id."""
        sub = self._next_id
        self._next_id += 1
        self.send_json({"op": "subscribe", "subscriptions": [
            {"id": sub, "channelId": self.got.channels[topic]["id"]}]})
        return sub

    def subscribe_channel_id(self, channel_id: int) -> int:
        sub = self._next_id
        self._next_id += 1
        self.send_json({"op": "subscribe", "subscriptions": [
            {"id": sub, "channelId": channel_id}]})
        return sub

    def call_service(self, name: str, payload: bytes, encoding: str = "cdr") -> int:
        """Send a service call request (binary opcode 2); returns the call id."""
        call = self._next_id
        self._next_id += 1
        service_id = self.got.services[name]["id"]
        enc = encoding.encode()
        self.ws.send(struct.pack("<BIII", 2, service_id, call, len(enc)) + enc + payload)
        return call

    def send_json(self, msg: dict[str, Any]) -> None:
        self.ws.send(json.dumps(msg))

    def send_raw(self, frame: str | bytes) -> None:
        self.ws.send(frame)

    def alive(self) -> bool:
        """True if the connection still answers a ping."""
        try:
            return self.ws.ping().wait(5.0)
        except ConnectionClosed:
            return False


def typestore_for(channel: dict[str, Any]):
    """A rosbags typestore holding the advertised schema of one channel."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if channel["encoding"] != "cdr" or channel["schemaEncoding"] != "ros2msg":
        raise ValueError(f"channel {channel.get('topic')!r} is {channel['encoding']} with a "
                         f"{channel['schemaEncoding']} schema, not cdr with ros2msg")
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(channel["schema"], channel["schemaName"]))
    return store


def view_key(graph: Any) -> str:
    """The key of the process a Graph's view runs in: the composed stage's, or its own."""
    return "stage" if graph.view_in_stage else "view"


def view_url(graph: Any, timeout_s: float = 30.0) -> str:
    """A Graph's view's ws:// address, from the line its log prints once it serves (port
    0: the system picked a free port, so tests never collide)."""
    log = next(p.log for p in graph.procs if p.spec.key == view_key(graph))
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = re.search(r"Foxglove WebSocket server on (ws://\S+)", log.read_text())
        if m:
            return m.group(1)
        time.sleep(0.1)
    raise TimeoutError(f"no server line in {log}:\n{log.read_text()[-2000:]}")
