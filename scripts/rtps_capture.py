#!/usr/bin/env python3
"""Print the RTPS discovery traffic of one ROS domain on the loopback interface: which
participant announced itself, heartbeated, acknowledged or sent discovery data to which,
and when. The tool that showed why a restarted participant sometimes waits for a peer's
periodic announcement (docs/faults.md, "Discovery").

    sudo python scripts/rtps_capture.py --domain 224 --seconds 20 > timeline.txt

Needs a raw packet socket (root or CAP_NET_RAW) and the loopback transport
(NCTF_DISCOVERY=loopback). It captures the UDP datagrams sent to the metatraffic unicast
ports of participant ids 0-31 of the domain (RTPS port mapping: 7400 + 250 domain + 10 +
2 id), decodes their DATA, HEARTBEAT, ACKNACK and GAP submessages on the builtin
participant (SPDP) and endpoint (SEDP) entities, and prints one line per submessage:

    <monotonic s> id<port's participant id> <sender> -> <addressee> <kind> <w>-><r> <detail>

Participants are named by bytes 4-7 of their GUID prefix (one per process with Fast
DDS); `*` is a message to every matched reader. User traffic (other ports) is not
captured.
"""

from __future__ import annotations

import argparse
import signal
import socket
import struct
import sys
import time
from typing import NamedTuple

BUILTIN_ENTITIES = {
    0x000100C2: "SPDPw", 0x000100C7: "SPDPr",
    0x000003C2: "PUBw", 0x000003C7: "PUBr",
    0x000004C2: "SUBw", 0x000004C7: "SUBr",
}
"""The builtin discovery entities (RTPS 2.3, 9.3.1.2) by their entity ids."""

MAX_PARTICIPANTS = 32
ETH_P_ALL = 0x0003
PACKET_OUTGOING = 4
SUBMSG_DATA, SUBMSG_HEARTBEAT, SUBMSG_ACKNACK, SUBMSG_GAP, SUBMSG_INFO_DST = (
    0x15, 0x07, 0x06, 0x08, 0x0E)


class Submessage(NamedTuple):
    kind: str
    writer: str
    reader: str
    detail: str
    addressee: str


def _name(prefix: bytes | None) -> str:
    return "*" if not prefix or prefix == bytes(12) else prefix[4:8].hex()


def _seq(endian: str, raw: bytes) -> int:
    high, low = struct.unpack(endian + "iI", raw)
    return (high << 32) + low


def decode(payload: bytes) -> tuple[str, list[Submessage]] | None:
    """The sender and the builtin-entity submessages of one RTPS datagram; None if the
    datagram is not RTPS."""
    if payload[:4] != b"RTPS" or len(payload) < 20:
        return None
    sender, out, addressee, i = payload[8:20], [], None, 20
    while i + 4 <= len(payload):
        sid, flags = payload[i], payload[i + 1]
        endian = "<" if flags & 1 else ">"
        length = struct.unpack(endian + "H", payload[i + 2:i + 4])[0]
        body = payload[i + 4:i + 4 + length] if length else payload[i + 4:]
        if sid == SUBMSG_INFO_DST:
            addressee = body[:12]
        elif sid in (SUBMSG_DATA, SUBMSG_HEARTBEAT, SUBMSG_ACKNACK, SUBMSG_GAP):
            ids = body[4:12] if sid == SUBMSG_DATA else body[0:8]
            reader, writer = (struct.unpack(">I", ids[k:k + 4])[0] for k in (0, 4))
            if writer in BUILTIN_ENTITIES or reader in BUILTIN_ENTITIES:
                if sid == SUBMSG_DATA:
                    kind, detail = "DATA", f"sn {_seq(endian, body[12:20])}"
                elif sid == SUBMSG_HEARTBEAT:
                    first, last = _seq(endian, body[8:16]), _seq(endian, body[16:24])
                    kind, detail = "HEARTBEAT", f"sn {first}-{last}"
                elif sid == SUBMSG_ACKNACK:
                    base = _seq(endian, body[8:16])
                    bits = struct.unpack(endian + "I", body[16:20])[0]
                    kind, detail = "ACKNACK", f"base {base} missing-bits {bits}"
                else:
                    kind, detail = "GAP", ""
                out.append(Submessage(kind, BUILTIN_ENTITIES.get(writer, f"{writer:08x}"),
                                      BUILTIN_ENTITIES.get(reader, f"{reader:08x}"),
                                      detail, _name(addressee)))
        if length == 0:
            break
        i += 4 + length
    return _name(sender), out


def capture(domain: int, seconds: float) -> list[tuple[float, int, bytes]]:
    """(monotonic time, receiving participant id, RTPS payload) of every datagram sent
    to a metatraffic unicast port of `domain` on lo, for `seconds` or until SIGINT."""
    base = 7400 + 250 * domain + 10
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(ETH_P_ALL))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 64 << 20)
    sock.bind(("lo", 0))
    sock.settimeout(0.2)
    stop = [False]
    signal.signal(signal.SIGINT, lambda *_: stop.__setitem__(0, True))
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__(0, True))
    frames, deadline = [], time.monotonic() + seconds
    while not stop[0] and time.monotonic() < deadline:
        try:
            frame, address = sock.recvfrom(65535)
        except (TimeoutError, InterruptedError):
            continue
        # lo shows each datagram twice (sent, received): keep the received copy; IPv4, UDP
        if address[2] == PACKET_OUTGOING or frame[12:14] != b"\x08\x00" or frame[23] != 17:
            continue
        udp = 14 + (frame[14] & 0x0F) * 4
        offset = struct.unpack("!H", frame[udp + 2:udp + 4])[0] - base
        if 0 <= offset < 2 * MAX_PARTICIPANTS and offset % 2 == 0:
            frames.append((time.monotonic(), offset // 2, frame[udp + 8:]))
    return frames


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--domain", type=int, required=True, help="ROS_DOMAIN_ID to watch")
    ap.add_argument("--seconds", type=float, default=30.0, help="capture this long")
    ap.add_argument("--with-announcements", action="store_true",
                    help="also print the periodic SPDP announcements (one per peer port)")
    args = ap.parse_args(argv)
    try:
        frames = capture(args.domain, args.seconds)
    except PermissionError:
        print("rtps_capture: a raw packet socket needs root or CAP_NET_RAW", file=sys.stderr)
        return 2
    for t, participant_id, payload in frames:
        decoded = decode(payload)
        if decoded is None:
            continue
        sender, submessages = decoded
        for m in submessages:
            if m.writer == "SPDPw" and m.addressee == "*" and not args.with_announcements:
                continue
            print(f"{t:.4f} id{participant_id:<2d} {sender} -> {m.addressee} {m.kind} "
                  f"{m.writer}->{m.reader} {m.detail}".rstrip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
