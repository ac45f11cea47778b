"""When a recording may start: every publisher the graph lists for a topic is sending to
the recorder.

The subscription matching a writer is only half of it: the writer must match the
subscription too before it sends, and under load that half came seconds later (a bag
lacked the first 5865 of 7500 /stage/state samples of a run). So a per-sample stream
counts only once a message of it has arrived: one is taken here, which needs no
executor. It is kept, not dropped: it can be the first message a publisher sends (a
replay that appeared while the recorder started lost its first of 25000 messages when
this one was dropped); the messages after it stay queued in the subscription
(KEEP_ALL), so the stream is unbroken.
"""

from __future__ import annotations

import time
from collections.abc import Mapping

from nctf_common import intra_process
from nctf_common.take import take_raw

Watched = Mapping[str, tuple[object, bool]]
"""topic -> (its raw subscription, whether it is a per-sample stream)."""


def not_receiving(node, topics: Watched, flowing: set[str]) -> list[str]:
    """Topics not yet received from every publisher `node`'s graph lists for them: a
    subscription that has matched fewer, or a per-sample stream from which no message
    has come yet (not in `flowing`)."""
    late = []
    for t, (sub, stream) in topics.items():
        listed = node.count_publishers(t)
        matched = sub.get_publisher_count() + intra_process.local_publishers(t)
        if matched < listed:
            late.append(f"{t} (matched {matched} of {listed})")
        elif listed and stream and t not in flowing:
            late.append(f"{t} (no message yet)")
    return late


def wait_receiving(node, topics: Watched, timeout_s: float
                   ) -> tuple[list[str], list[tuple[str, bytes]]]:
    """Wait up to timeout_s (wall) until every listed publisher is sending; returns what
    is still late and the messages taken meanwhile, to be written first."""
    # an in-process publisher's messages reach the recorder from its first on
    flowing = {t for t in topics if intra_process.local_publishers(t)}
    taken: list[tuple[str, bytes]] = []
    end = time.monotonic() + timeout_s
    while True:
        for t, (sub, stream) in topics.items():
            if stream and t not in flowing:
                data = take_raw(sub)
                if data is not None:
                    flowing.add(t)
                    taken.append((t, data))
        late = not_receiving(node, topics, flowing)
        if not late or time.monotonic() > end:
            return late, taken
        time.sleep(0.01)
