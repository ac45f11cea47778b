"""Taking queued messages from a raw subscription without the executor.

One rclpy executor dispatch costs about 50 us; at 20k messages per second the recorder
and the live view take what is queued themselves, as serialized CDR.
"""

from __future__ import annotations


def take_raw(sub) -> bytes | None:
    """The next message queued on `sub` (a subscription made with raw=True) as its CDR
    bytes, or None when none is queued."""
    with sub.handle:
        got = sub.handle.take_message(sub.msg_type, True)
    return None if got is None else got[0]
