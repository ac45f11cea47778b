"""Which of the graph's services may be asked twice: the one list the tuner's RosStage and
the scripts' GraphClient both retry from.

A DDS service response is sometimes lost on a saturated 2-core machine (the server logged
the request, the client never saw the reply); a call to one of these is sent again rather
than left to hang, because a second request has the same effect as the first.
Experiments (tuner/*) are not in the list: doing them twice is not doing them once. The
recorder's start and stop are, when they name their bag: a start naming the open bag, or a
stop naming the bag just closed, is answered as the first was (without a name, a repeated
start would open a second bag and a repeated stop answer "not recording").
"""

from __future__ import annotations

IDEMPOTENT_SERVICES = frozenset({
    "controller/set_mode", "controller/load_nct", "controller/get_run",
    "controller/start_run",  # a repeated run id is answered "already armed"
    "stage/reset", "stage/release", "stage/set_friction",
    "stage/run_until",  # to an absolute sample index
})
IDEMPOTENT_WHEN_NAMED = {"recorder/start": "bag_path", "recorder/stop": "bag_path"}
"""Services idempotent when the request's field (here the bag) is not empty."""


def is_idempotent(service_name: str, request: object = None) -> bool:
    """True for a service in IDEMPOTENT_SERVICES, under any namespace ("/ns/stage/reset"),
    or in IDEMPOTENT_WHEN_NAMED with that field of ``request`` set."""
    name = service_name.strip("/")

    def named(s: str) -> bool:
        return name == s or name.endswith("/" + s)

    return any(named(s) for s in IDEMPOTENT_SERVICES) or any(
        named(s) and bool(getattr(request, field, "")) for s, field in
        IDEMPOTENT_WHEN_NAMED.items())
