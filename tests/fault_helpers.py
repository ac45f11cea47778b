"""Helpers for the fault tests: kill and restart one node of a running Graph, and watch
the per-sample topics from the test process (raw CDR, KEEP_ALL, so nothing is missed).

Processes are killed and restarted by PID only (Graph.kill, Graph.restart); a restarted
node joins `graph.procs`, so the Graph stops it with the others, pass or fail.
"""

from __future__ import annotations

import contextlib
import re
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

from nctf_common.cdr import read_current_command, read_stage_state
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

RAW_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def open_loop_and_design(client) -> None:
    """The tuner's set-up experiments for step tests: an open-loop run (its NCT) and
    compensators designed from the paper's KPu (2.4 A s/mm)."""
    from nctf_msgs.srv import DesignCompensators, RunOpenLoop

    for srv, name, req, timeout_s in (
            (RunOpenLoop, "run_open_loop", RunOpenLoop.Request(), 120),
            (DesignCompensators, "design_compensators",
             DesignCompensators.Request(kpu_a_s_per_mm=2.4), 60)):
        res = client.call(srv, f"tuner/{name}", req, timeout_s)
        assert res.success, res.message


@contextlib.contextmanager
def designed_graph(run_dir: Path, nodes: Sequence[str] = ("sim", "controller", "tuner")
                   ) -> Iterator[tuple]:
    """(graph, client): a lockstep graph of separate processes with an NCT and
    compensators made (open_loop_and_design). Separate processes, because the fault
    tests read the stage's samples from a watch in the test process, which the composed
    stage's 100-deep DDS history does not promise to a reader outside it."""
    from graph_helpers import Graph
    from nctf_bringup.client import GraphClient

    with Graph("auto", nodes=nodes, time_mode="lockstep", run_dir=run_dir) as g:
        client = GraphClient(g.domain)
        try:
            open_loop_and_design(client)
            yield g, client
        finally:
            client.close()


def controller_link_report(g) -> str:
    """Which link of the loop a restarted controller is missing, from the nodes' own
    words: its "first stage sample" line (it hears the stage) and the simulator's
    "commands resumed" lines (the stage hears it)."""
    heard = re.findall(r"first stage sample: .*", g.newest_log("controller"))
    sim = g.proc("sim").log.read_text(errors="replace")
    resumed = re.findall(r"commands (?:resumed|started): .*", sim)
    return (f"the new controller logged {heard[0]!r}" if heard else
            "the new controller logged no stage sample (it hears nothing from the "
            "simulator)") + "; the simulator's last commands line: " + (
            repr(resumed[-1]) if resumed else "none")


def open_loop_in_background(domain: int, record_s: float, started_within_s: float = 90.0,
                            call_timeout_s: float = 120.0) -> tuple[threading.Thread, dict]:
    """tuner/run_open_loop (1 A for 50 ms, then `record_s` of stage time), called from a
    client of its own in a thread, so the test can act while it runs; the response lands
    in out["res"] (or the TimeoutError after `call_timeout_s` in out["timeout"]). Returns
    once the tuner has said "started" on tuner/progress: a fixed sleep is not enough, a
    new client's discovery alone can take seconds."""
    from nctf_bringup.client import GraphClient
    from nctf_msgs.msg import Progress
    from nctf_msgs.srv import RunOpenLoop

    out: dict = {}
    started = threading.Event()

    def on_progress(m: Progress) -> None:
        if m.experiment == "run_open_loop" and m.message == "started":
            started.set()

    def run() -> None:
        c = GraphClient(domain)
        try:
            sub = c.node.create_subscription(Progress, "tuner/progress", on_progress, 10)
            end = time.monotonic() + started_within_s
            while sub.get_publisher_count() < 1 and time.monotonic() < end:
                time.sleep(0.05)
            out["res"] = c.call(RunOpenLoop, "tuner/run_open_loop", RunOpenLoop.Request(
                current_a=1.0, duration_s=0.05, record_s=record_s), call_timeout_s)
        except TimeoutError as exc:
            out["timeout"] = str(exc)
        finally:
            c.close()

    th = threading.Thread(target=run)
    th.start()
    if not started.wait(started_within_s):
        th.join(timeout=150)
        raise TimeoutError(f"tuner/run_open_loop not started within {started_within_s} s: "
                           f"{out.get('res')}")
    return th, out


class ControllerModes:
    """The modes controller/state reports, seen by a best-effort, shallow subscription (so
    this watcher never holds the controller back). Made before the run it watches: it
    returns once a first controller/state has arrived, so a run of a few seconds cannot
    come and go before the path is up (a subscription made after the run had started
    once waited 90 s for a 3 s open-loop run that had already ended)."""

    def __init__(self, client, heard_within_s: float = 60.0) -> None:
        from nctf_msgs.msg import ControllerState

        self.client, self.modes = client, set()
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._sub = client.node.create_subscription(
            ControllerState, "controller/state", lambda m: self.modes.add(m.mode), qos)
        client.spin_until(lambda: bool(self.modes), heard_within_s, "a first controller/state")

    def wait(self, mode: str, timeout_s: float = 90.0) -> None:
        """Return once controller/state has reported `mode` (a tuner run is going, not
        just asked for)."""
        self.client.spin_until(lambda: mode in self.modes, timeout_s,
                               f"controller/state with mode {mode!r}")

    def close(self) -> None:
        self.client.node.destroy_subscription(self._sub)


def wait_service(client, srv_type, name: str, timeout_s: float = 60.0) -> None:
    cli = client.node.create_client(srv_type, name)
    try:
        if not cli.wait_for_service(timeout_sec=timeout_s):
            raise TimeoutError(f"{name} not available after {timeout_s} s")
    finally:
        client.node.destroy_client(cli)


class StateWatch:
    """Every stage/state (and stage/current_command sample index), seen by a client of
    its own (its own context and executor): a 5 kHz stream on the executor that waits for
    service responses would starve them.

    `depth` None: KEEP_ALL, every sample, for a watch that is spun while the stream
    flows. A watch left unread for seconds must be given a depth (KEEP_LAST): a full
    KEEP_ALL reader refuses new samples and the simulator's writer resends them to it,
    which slowed a lockstep open-loop run of 7,500 samples from 2.2 s to 8-14 s wall
    (one unread watch of stage/state and stage/current_command)."""

    def __init__(self, domain: int, depth: int | None = None) -> None:
        from nctf_bringup.client import GraphClient
        from nctf_msgs.msg import CurrentCommand, StageState

        client = GraphClient(domain)
        self.client = client
        self.states: list[tuple] = []   # (k, position_m, current_a, saturated, fault)
        self.commands: list[int] = []

        def on_state(data: bytes) -> None:
            _, _, k, x, cur, sat, fault, _resets = read_stage_state(data)
            self.states.append((k, x, cur, sat, fault))

        def on_cmd(data: bytes) -> None:
            self.commands.append(read_current_command(data)[0])

        qos = RAW_QOS if depth is None else QoSProfile(
            depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self._subs = [
            client.node.create_subscription(StageState, "stage/state", on_state, qos,
                                            raw=True),
            client.node.create_subscription(CurrentCommand, "stage/current_command", on_cmd,
                                            qos, raw=True)]

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.client.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, cond, timeout_s: float, what: str) -> None:
        self.client.spin_until(cond, timeout_s, what)

    def close(self) -> None:
        """Stop watching; a second call does nothing."""
        if not self._subs:
            return
        for s in self._subs:
            self.client.node.destroy_subscription(s)
        self._subs = []
        self.client.close()
