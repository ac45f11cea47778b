"""The per-sample messages packed to and read from CDR bytes by hand (little endian, XCDR1
as Fast DDS writes it), for the simulator and the controller: building and converting
rclpy message objects cost a third of the simulator's time per sample, and more than the
control law in the controller. tests/unit/test_fast_cdr.py checks every function here field for
field against rclpy's serializer.

Layout: a 4-byte encapsulation header, then the message; offsets below are from the end
of the encapsulation. Every message starts with std_msgs/Header: stamp (int32 sec, uint32
nanosec) and frame_id (uint32 length with the NUL, text, NUL), padded to 8 for the uint64
sample_index. The writers put an empty frame_id; the readers take any.
"""

from __future__ import annotations

import math
import struct

_ENCAP = b"\x00\x01\x00\x00"
_HEAD = struct.Struct("<4siII")                  # encapsulation, stamp, frame_id length
_STATE = struct.Struct("<4siIIB3xQI4xdqd??2xI")  # header with "" ... fault length
_STATE_BODY = struct.Struct("<QI4xdqd??2xI")     # sample_index ... fault length
_TRUTH = struct.Struct("<4siIIB3xQ10dI")         # ... friction_condition length
_CMD = struct.Struct("<4siIIB3xQd")
_CMD_BODY = struct.Struct("<Qd")                 # sample_index, current_a
_CS_HEAD = struct.Struct("<4siIIB3xQI")          # ..., sample_index, mode length
_CS_BODY = struct.Struct("<10d?7x2d")


def sec_nsec(t_s: float) -> tuple[int, int]:
    """A time in seconds as a builtin_interfaces/Time (sec, nanosec)."""
    sec = math.floor(t_s)
    return int(sec), int(round((t_s - sec) * 1e9)) % 1_000_000_000


def _body(data: bytes) -> int:
    """Offset in `data` of the first field after the header (any frame_id)."""
    off = 12 + _HEAD.unpack_from(data)[3]
    return 4 + off + (-off % 8)


def sample_index(data: bytes) -> int:
    """The uint64 sample_index that follows the header in every per-sample message
    (StageState, StageTruth, CurrentCommand, ControllerState), little-endian CDR."""
    return struct.unpack_from("<Q", data, _body(data))[0]


def _little_endian(data: bytes) -> bool:
    return data[1] == 1


def stage_state(sec: int, nsec: int, k: int, pos: float, enc: int, cur: float, sat: bool,
                limit: bool, fault: str, resets: int = 0) -> bytes:
    """nctf_msgs/StageState as CDR bytes (resets: its reset_count)."""
    f = fault.encode()
    return _STATE.pack(_ENCAP, sec, nsec, 1, 0, k, resets, pos, enc, cur, sat, limit,
                       len(f) + 1) + f + b"\0"


def read_stage_state(data: bytes) -> tuple:
    """(sec, nsec, sample_index, position_m, current_a, saturated, fault, reset_count) of
    a StageState in CDR bytes."""
    if not _little_endian(data):  # the slow, general way (rclpy's)
        from nctf_msgs.msg import StageState
        from rclpy.serialization import deserialize_message

        m = deserialize_message(data, StageState)
        return (m.header.stamp.sec, m.header.stamp.nanosec, m.sample_index, m.position_m,
                m.current_a, m.amplifier_saturated, m.fault, m.reset_count)
    _, sec, nsec, _ = _HEAD.unpack_from(data)
    o = _body(data)
    k, resets, pos, _enc, cur, sat, _lim, nf = _STATE_BODY.unpack_from(data, o)
    o += _STATE_BODY.size
    fault = data[o:o + nf - 1].decode(errors="replace") if nf > 1 else ""
    return sec, nsec, k, pos, cur, sat, fault, resets


def stage_truth(sec: int, nsec: int, k: int, values: tuple[float, ...], condition: str
                ) -> bytes:
    """nctf_msgs/StageTruth as CDR bytes; values in the order of the .msg's float64s."""
    c = condition.encode()
    return _TRUTH.pack(_ENCAP, sec, nsec, 1, 0, k, *values, len(c) + 1) + c + b"\0"


def current_command(sec: int, nsec: int, k: int, current_a: float) -> bytes:
    """nctf_msgs/CurrentCommand as CDR bytes."""
    return _CMD.pack(_ENCAP, sec, nsec, 1, 0, k, current_a)


def read_current_command(data: bytes) -> tuple[int, float]:
    """(sample_index, current_a) of a CurrentCommand in CDR bytes."""
    if not _little_endian(data):  # the slow, general way (rclpy's)
        from nctf_msgs.msg import CurrentCommand
        from rclpy.serialization import deserialize_message

        m = deserialize_message(data, CurrentCommand)
        return int(m.sample_index), m.current_a
    return _CMD_BODY.unpack_from(data, _body(data))


def controller_state(sec: int, nsec: int, k: int, mode: str, values: tuple[float, ...],
                     frozen: bool, kp: float, ki: float) -> bytes:
    """nctf_msgs/ControllerState as CDR bytes; values: reference, position, error,
    error_rate, nct_rate, up, uo, ui, u, command (the .msg's order)."""
    m = mode.encode() + b"\0"
    head = _CS_HEAD.pack(_ENCAP, sec, nsec, 1, 0, k, len(m)) + m
    head += b"\0" * (-(len(head) - 4) % 8)
    return head + _CS_BODY.pack(*values, frozen, kp, ki)
