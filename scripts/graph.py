#!/usr/bin/env python3
"""Bring the NCTF stage graph up and down with one command, no ROS 2 distro needed.

    ./scripts/graph.py up [--record] [--view] [--time-mode lockstep|realtime] [--seed N]
                          [--params FILE ...] [--domain-id D] [--separate]
                          [--nodes stage,tuner | sim,controller,tuner,recorder]
    ./scripts/graph.py status
    ./scripts/graph.py down
    ./scripts/graph.py env          # export lines for a shell that talks to the graph

By default the simulator, the controller and the recorder run composed in one process
(`stage`: nctf_bringup stage_container, in-process handoff of the 5 kHz loop) beside the
tuner; --separate starts each of them as its own process instead (sim, controller,
recorder), as a user's own controller would stand in front of the stage.

`up` starts each executable from the installed workspace (ros2_ws/install/<pkg>/lib/<pkg>/<exe>,
as `ros2 run` would) as its own process in its own session and process group, with its
output in <run dir>/<node>.log, waits (with a deadline) until every node is in the graph
and serves its key services, writes the PIDs to <run dir>/graph.json and returns. `down`
stops exactly those PIDs: SIGINT, then SIGTERM, then SIGKILL of the process group, each
after a deadline, and reports any process of ours that survived or that runs our nodes on
the same domain without being in the state file ("strays"). The run dir is
.run/domain-<D>/ in the repository unless --run-dir says otherwise.

Any python3 runs this file: it builds the ROS 2 environment for its children itself
(scripts/env.sh, with the chosen ROS_DOMAIN_ID and localhost-only discovery), so it does
not need to be started from a sourced shell. The readiness probe is a child too
(`graph.py _probe`, rclpy in the ROS 2 environment).

The same machinery is a Python API for tests and the main job:

    from graph import Graph                  # with scripts/ on sys.path
    with Graph(domain_id="auto", run_dir=tmp) as g:   # "auto": a free, locked domain id
        subprocess.run([...], env=g.env)    # clients get g.env (same domain, same install)

Stdlib only (the probe imports rclpy in its own process).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import fcntl
import importlib.util
import json
import os
import queue
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_INSTALL = REPO / "ros2_ws" / "install"
RUN_BASE = REPO / ".run"

DEFAULT_DOMAIN = 215
"""Domain when neither --domain-id nor ROS_DOMAIN_ID is given. Fast DDS puts domain d on
UDP ports 7400 + 250 d + ...; on Linux the ids that keep clear of the ephemeral port range
(32768-60999) are 0-101 and 215-232. The tests take 1-101 (TEST_DOMAINS), so the
project's default graph never meets a test's."""
TEST_DOMAINS = range(1, 102)
LOCK_DIR = Path(tempfile.gettempdir()) / "nctf-ros-domains"

# Variables that tie an environment to one ROS install or graph; dropped before sourcing
# env.sh so that a child's environment holds only the install and domain asked for.
_ROS_VARS = (
    "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH", "COLCON_PREFIX_PATH", "PYTHONPATH",
    "LD_LIBRARY_PATH", "ROS_DOMAIN_ID", "_ROS_WHEELS_BOOTSTRAP_COMPLETE",
    "NCTF_WS_INSTALL", "ROS_LOCALHOST_ONLY", "ROS_AUTOMATIC_DISCOVERY_RANGE",
    "NCTF_DISCOVERY",
)
DISCOVERY_MODES = ("loopback", "localhost", "subnet")
"""scripts/env.sh's NCTF_DISCOVERY values (docs/security.md): loopback (the default) is
UDP on 127.0.0.1 only, without Fast DDS's shared memory; localhost is rmw's LOCALHOST
range; subnet reaches the network."""


@dataclasses.dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: where its executable is and what "ready" means for it."""

    key: str                      # short name: log file, --nodes, state file
    package: str
    executable: str
    node_name: str                # fully qualified name without the leading "/"
    services: tuple[str, ...]     # awaited before the node counts as ready
    optional: bool = False        # skipped with a message when not installed
    composed: tuple[str, ...] = ()  # the other nodes of a composed process

    @property
    def node_names(self) -> tuple[str, ...]:
        return (self.node_name, *self.composed)

    @property
    def label(self) -> str:
        return "+".join(self.node_names)


_SIM_SERVICES = ("/stage/reset", "/stage/release", "/stage/set_friction")
_CONTROLLER_SERVICES = ("/controller/set_mode", "/controller/load_nct",
                        "/controller/start_run", "/controller/get_run")
_RECORDER_SERVICES = ("/recorder/start", "/recorder/stop")
NODES: tuple[NodeSpec, ...] = (
    NodeSpec("stage", "nctf_bringup", "stage_container", "ballscrew_sim",
             _SIM_SERVICES + _CONTROLLER_SERVICES + _RECORDER_SERVICES,
             composed=("nctf_controller", "nctf_recorder")),
    NodeSpec("sim", "ballscrew_sim", "sim_node", "ballscrew_sim", _SIM_SERVICES),
    NodeSpec("controller", "nctf_controller", "controller_node", "nctf_controller",
             _CONTROLLER_SERVICES),
    NodeSpec("tuner", "nctf_controller", "tuner_node", "nctf_tuner",
             ("/tuner/run_open_loop", "/tuner/find_ultimate_gain",
              "/tuner/design_compensators", "/tuner/check_stability_limit",
              "/tuner/run_step", "/tuner/run_resolution_test", "/tuner/run_warm_up",
              "/tuner/run_full_tuning")),
    NodeSpec("recorder", "nctf_bringup", "recorder_node", "nctf_recorder",
             _RECORDER_SERVICES, optional=True),
    NodeSpec("view", "nctf_bringup", "foxglove_view", "foxglove_view", (), optional=True),
)
NODE_BY_KEY = {n.key: n for n in NODES}
DEFAULT_KEYS = ("stage", "tuner")
"""The composed stage (simulator, controller, recorder in one process) and the tuner."""
SEPARATE_KEYS = ("sim", "controller", "tuner")
"""The same graph with the simulator and the controller as processes of their own."""


# -- environment -------------------------------------------------------------------------
def clean_shm() -> int:
    """Remove the Fast DDS shared-memory files no live process uses (scripts/shm_clean.py:
    a graph starts on a clean SHM transport, not on ports a killed process left);
    returns how many."""
    spec = importlib.util.spec_from_file_location(
        "nctf_shm_clean", Path(__file__).resolve().with_name("shm_clean.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.clean()[0]


def resolve_discovery(discovery: str | None) -> str:
    """One of DISCOVERY_MODES: `discovery` in any case, or for None this process's
    NCTF_DISCOVERY, else loopback."""
    mode = (discovery or os.environ.get("NCTF_DISCOVERY") or "loopback").lower()
    if mode not in DISCOVERY_MODES:
        raise ValueError(f"discovery must be one of {DISCOVERY_MODES}, not {mode!r}")
    return mode


def ros_env(
    install: Path | None = DEFAULT_INSTALL,
    domain: int | None = None,
    ros_home: Path | None = None,
    extra: Mapping[str, str] | None = None,
    discovery: str | None = None,
) -> dict[str, str]:
    """The environment scripts/env.sh gives, overlaying `install` (None: no workspace),
    with `discovery` (one of DISCOVERY_MODES; None: this process's NCTF_DISCOVERY, else
    loopback), built from a copy of this process's environment without its ROS variables."""
    discovery = resolve_discovery(discovery)
    base = {k: v for k, v in os.environ.items() if k not in _ROS_VARS}
    base["NCTF_WS_INSTALL"] = str(install) if install is not None else "/nonexistent"
    base["NCTF_DISCOVERY"] = discovery
    out = subprocess.run(
        ["bash", "-c", f'source "{REPO}/scripts/env.sh" >/dev/null && env -0'],
        env=base, capture_output=True, timeout=60, check=True,
    ).stdout
    env = dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)
    env["PYTHONUNBUFFERED"] = "1"
    # rclpy reports a service reply it had to drop (the client's reply reader was not
    # matched within the writer's 100 ms) as a RuntimeWarning, shown once per process by
    # default; every one of them is wanted in the node's log.
    env.setdefault("PYTHONWARNINGS", "always:failed to send response:RuntimeWarning")
    env["NCTF_GRAPH_ENV"] = str(install)  # marks an environment made here
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    if ros_home is not None:
        env["ROS_HOME"] = str(ros_home)
        env["ROS_LOG_DIR"] = str(ros_home / "log")
    if extra:
        env.update(extra)
    return env


def default_domain() -> int:
    value = os.environ.get("ROS_DOMAIN_ID", "").strip()
    return int(value) if value else DEFAULT_DOMAIN


@contextlib.contextmanager
def hold_domain(ids: Iterable[int] = TEST_DOMAINS) -> Iterator[int]:
    """Hold a ROS_DOMAIN_ID that no other holder on this machine has (file lock) for as
    long as the context is open, so concurrent test runs never share a graph."""
    LOCK_DIR.mkdir(exist_ok=True)
    ids = list(ids)
    random.Random(os.getpid() ^ time.monotonic_ns()).shuffle(ids)
    for d in ids:
        fh = open(LOCK_DIR / f"{d}.lock", "w")  # noqa: SIM115 - held until released
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            continue
        try:
            yield d
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()
        return
    raise RuntimeError("no free ROS_DOMAIN_ID")


# -- processes ---------------------------------------------------------------------------
def _stat(pid: int) -> tuple[str, int, int] | None:
    """(state, process group, start time in clock ticks) of pid, None if it is gone."""
    try:
        raw = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    fields = raw[raw.rindex(")") + 2:].split()  # after "pid (comm) "
    return fields[0], int(fields[2]), int(fields[19])


def start_ticks(pid: int) -> int | None:
    s = _stat(pid)
    return s[2] if s else None


def is_running(pid: int, ticks: int | None = None) -> bool:
    """pid exists, is not a zombie and (if ticks given) is the same process as then."""
    s = _stat(pid)
    return s is not None and s[0] not in ("Z", "X") and (ticks is None or s[2] == ticks)


def group_members(pgid: int) -> list[int]:
    """Live (non-zombie) processes whose process group is pgid."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            s = _stat(int(entry.name))
            if s is not None and s[1] == pgid and s[0] not in ("Z", "X"):
                out.append(int(entry.name))
    return sorted(out)


@dataclasses.dataclass
class StopResult:
    pid: int
    how: str                      # "sigint", "sigterm", "sigkill", "not running"
    returncode: int | None
    survivors: list[int]          # group members still alive at the end (strays)


def _gone(pid: int, ticks: int | None, popen: subprocess.Popen | None) -> bool:
    if popen is not None:
        return popen.poll() is not None
    return not is_running(pid, ticks)


def stop_all(targets: Sequence[tuple[int, int | None, subprocess.Popen | None]],
             grace_s: float = 10.0, term_s: float = 5.0) -> list[StopResult]:
    """Stop processes that each lead their own process group, all at once: SIGINT and
    up to grace_s, then SIGTERM to those left and up to term_s, then SIGKILL to their
    groups. Whatever is left of each group afterwards (children a node started) is
    killed too and reported if it survives. A target is (pid, start ticks or None,
    Popen or None); the ticks guard against a reused PID."""
    how = {pid: ("not running" if _gone(pid, t, p) else "") for pid, t, p in targets}
    for sig, wait_s, name in ((signal.SIGINT, grace_s, "sigint"),
                              (signal.SIGTERM, term_s, "sigterm")):
        left = [(pid, t, p) for pid, t, p in targets if not how[pid]]
        if not left:
            break
        for pid, _, _ in left:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        deadline = time.monotonic() + wait_s
        while left and time.monotonic() < deadline:
            time.sleep(0.05)
            for pid, t, p in list(left):
                if _gone(pid, t, p):
                    how[pid] = name
                    left.remove((pid, t, p))
    for pid, _, _ in targets:
        if not how[pid]:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(pid, signal.SIGKILL)
            how[pid] = "sigkill"
    results = []
    for pid, _, p in targets:
        if p is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=5.0)
        if group_members(pid):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(pid, signal.SIGKILL)
            deadline = time.monotonic() + 5.0
            while group_members(pid) and time.monotonic() < deadline:
                time.sleep(0.05)
        rc = p.returncode if p is not None else None
        results.append(StopResult(pid, how[pid], rc, group_members(pid)))
    return results


def stop_pid(pid: int, *, ticks: int | None = None, popen: subprocess.Popen | None = None,
             grace_s: float = 10.0, term_s: float = 5.0) -> StopResult:
    """stop_all for one process."""
    return stop_all([(pid, ticks, popen)], grace_s, term_s)[0]


def find_strays(domain: int, install: Path, known: Iterable[int] = ()) -> list[tuple[int, str]]:
    """Processes running one of our node executables from `install` with this
    ROS_DOMAIN_ID that are not in `known`: (pid, command line)."""
    exes = {str(install / n.package / "lib" / n.package / n.executable) for n in NODES}
    known = set(known)
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) in known or int(entry.name) == os.getpid():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
            environ = (entry / "environ").read_bytes().split(b"\0")
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
        args = [a.decode(errors="replace") for a in argv if a]
        try:
            cwd = os.readlink(entry / "cwd")
        except OSError:
            cwd = "/"
        if not any(os.path.normpath(os.path.join(cwd, a)) in exes for a in args[:3]):
            continue
        if f"ROS_DOMAIN_ID={domain}".encode() in environ and is_running(int(entry.name)):
            found.append((int(entry.name), " ".join(args)))
    return sorted(found)


# -- the graph ---------------------------------------------------------------------------
class GraphError(RuntimeError):
    pass


@dataclasses.dataclass
class Proc:
    spec: NodeSpec
    pid: int
    ticks: int | None
    cmd: list[str]
    log: Path
    popen: subprocess.Popen | None = None

    def running(self) -> bool:
        return is_running(self.pid, self.ticks)

    def to_json(self) -> dict:
        return {"key": self.spec.key, "pid": self.pid, "ticks": self.ticks,
                "cmd": self.cmd, "log": str(self.log)}


class Graph:
    """The stage graph as child processes: start() brings it up and waits until it is
    ready, stop() stops exactly the processes it started. A context manager.

    domain_id: an int, None (ROS_DOMAIN_ID or DEFAULT_DOMAIN) or "auto" (a free domain
    from TEST_DOMAINS, locked for the Graph's lifetime). `env` is the environment for
    clients of this graph (same install, same domain, same discovery range).
    """

    def __init__(
        self,
        domain_id: int | str | None = None,
        *,
        install: Path = DEFAULT_INSTALL,
        run_dir: Path | None = None,
        nodes: Sequence[str] = DEFAULT_KEYS,
        record: bool = False,
        view: bool = False,
        view_params: Mapping[str, object] | None = None,
        time_mode: str | None = None,
        seed: int | None = None,
        params_files: Sequence[Path] = (),
        sim_params: Mapping[str, object] | None = None,
        discovery: str | None = None,
        ready_timeout_s: float = 90.0,
        extra_env: Mapping[str, str] | None = None,
        log: callable = lambda line: None,
    ) -> None:
        self._auto = domain_id == "auto"
        self.domain = None if self._auto else (
            default_domain() if domain_id is None else int(domain_id))
        self.install = Path(install).resolve()
        self._run_dir = run_dir
        # the composed stage holds a recorder already
        keys = list(nodes) + (["recorder"] if record and "recorder" not in nodes
                              and "stage" not in nodes else [])
        # composed: the view joins the stage process and takes its topics in-process
        self.view_in_stage = view and "stage" in keys
        keys += ["view"] if view and "view" not in keys and not self.view_in_stage else []
        unknown = [k for k in keys if k not in NODE_BY_KEY]
        if unknown:
            raise GraphError(f"unknown node(s) {unknown}; known: {list(NODE_BY_KEY)}")
        self.specs = [NODE_BY_KEY[k] for k in keys]
        if time_mode not in (None, "lockstep", "realtime"):
            raise GraphError(f"time mode {time_mode!r}: expected lockstep or realtime")
        self.time_mode, self.seed = time_mode, seed
        self.params_files = [Path(p).resolve() for p in params_files]
        self.sim_params = dict(sim_params or {})
        self.view_params = dict(view_params or {})  # the Foxglove view's, e.g. port
        self.discovery = resolve_discovery(discovery)
        self.ready_timeout_s = ready_timeout_s
        self.extra_env = dict(extra_env or {})
        self.log = log
        self.on_spawned: callable | None = None  # called once every process exists
        self.procs: list[Proc] = []
        self.skipped: list[str] = []
        self.env: dict[str, str] = {}
        self._lock_cm: contextlib.AbstractContextManager | None = None

    @property
    def run_dir(self) -> Path:
        return Path(self._run_dir) if self._run_dir else RUN_BASE / f"domain-{self.domain}"

    def executable(self, spec: NodeSpec) -> Path:
        return self.install / spec.package / "lib" / spec.package / spec.executable

    def command(self, spec: NodeSpec) -> list[str]:
        # The node name is set as launch's Node(name=...) does, so that the name the
        # readiness check waits for (and params-file sections) hold whatever the
        # executable calls itself.
        # (not for a composed process: the remap would rename every node in it)
        ros_args: list[str] = [] if spec.composed else ["-r", f"__node:={spec.node_name}"]
        for f in self.params_files:
            ros_args += ["--params-file", str(f)]
        if spec.key in ("sim", "stage"):
            # -p goes to every node of a composed process; only the simulator declares
            # these (and the controller's time_mode follows the simulator's there)
            sim = dict(self.sim_params)
            if self.time_mode is not None:
                sim["time_mode"] = self.time_mode
            if self.seed is not None:
                sim["seed"] = int(self.seed)
            for name, value in sim.items():
                ros_args += ["-p", f"{name}:={_param_text(value)}"]
        args: list[str] = []
        if spec.key == "view" or (spec.key == "stage" and self.view_in_stage):
            args = ["--view"] if spec.key == "stage" else []
            for name, value in self.view_params.items():
                ros_args += ["-p", f"{name}:={_param_text(value)}"]
        if spec.key == "controller" and self.time_mode is not None:
            ros_args += ["-p", f"time_mode:={self.time_mode}"]  # the stage's, told
        return [str(self.executable(spec)), *args, "--ros-args", *ros_args]

    # -- start ------------------------------------------------------------------------
    def start(self) -> Graph:
        if self._auto:
            self._lock_cm = hold_domain()
            self.domain = self._lock_cm.__enter__()
        try:
            self._start()
        except BaseException:
            self.stop()
            raise
        return self

    def _start(self) -> None:
        for p in self.params_files:
            if not p.is_file():
                raise GraphError(f"parameter file {p} not found")
        missing = [s for s in self.specs if not self.executable(s).exists()]
        for s in missing:
            if not s.optional:
                raise GraphError(
                    f"{self.executable(s)} not found: is the workspace built? "
                    "(./scripts/setup.sh builds ros2_ws)")
            self.skipped.append(s.key)
            self.log(f"skipping {s.key}: {s.package} {s.executable} is not installed")
        specs = [s for s in self.specs if s not in missing]
        strays = find_strays(self.domain, self.install)
        if strays:
            raise GraphError(
                f"domain {self.domain} already has node processes of this workspace "
                f"(not started by this Graph): "
                + "; ".join(f"pid {p}: {c}" for p, c in strays))
        run_dir = self.run_dir
        run_dir.mkdir(parents=True, exist_ok=True)
        removed = clean_shm()
        if removed:
            self.log(f"removed {removed} unused Fast DDS shared-memory files (shm_clean.py)")
        self.env = ros_env(self.install, self.domain, ros_home=run_dir / "ros",
                           extra=self.extra_env, discovery=self.discovery)
        for spec in specs:
            log = run_dir / f"{spec.key}.log"
            cmd = self.command(spec)
            with open(log, "wb") as fh:
                popen = subprocess.Popen(
                    cmd, env=self.env, stdout=fh, stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL, start_new_session=True, cwd=run_dir,
                )
            self.procs.append(Proc(spec, popen.pid, start_ticks(popen.pid), cmd, log, popen))
        self.log(f"started {', '.join(f'{p.spec.key} (pid {p.pid})' for p in self.procs)}"
                 f" on ROS_DOMAIN_ID={self.domain}; logs in {run_dir}")
        if self.on_spawned is not None:
            self.on_spawned(self)
        self._wait_ready(specs)

    def _wait_ready(self, specs: Sequence[NodeSpec]) -> None:
        """Run the probe (its own process, rclpy) until every node and service is seen,
        while watching that no node died; all under one deadline."""
        t0 = time.monotonic()
        deadline = t0 + self.ready_timeout_s
        want = {s.key: {"nodes": list(s.node_names), "services": list(s.services)}
                for s in specs}
        if self.view_in_stage and "stage" in want:
            want["stage"]["nodes"].append(NODE_BY_KEY["view"].node_name)
        probe = subprocess.Popen(
            [self.env_python(), str(Path(__file__).resolve()), "_probe",
             "--timeout", str(self.ready_timeout_s), "--want", json.dumps(want)],
            env=self.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, start_new_session=True, text=True,
        )
        lines: queue.Queue[str | None] = queue.Queue()

        def pump() -> None:
            for line in probe.stdout:
                lines.put(line.rstrip("\n"))
            lines.put(None)

        threading.Thread(target=pump, daemon=True).start()
        ready: set[str] = set()
        probe_out: list[str] = []
        try:
            while len(ready) < len(want):
                dead = [p for p in self.procs if p.popen is not None and p.popen.poll() is not None]
                if dead:
                    p = dead[0]
                    raise GraphError(
                        f"{p.spec.key} exited with code {p.popen.returncode} during start-up;"
                        f" last lines of {p.log}:\n{tail(p.log)}")
                if time.monotonic() > deadline:
                    raise GraphError(
                        f"not ready after {self.ready_timeout_s:.0f} s: waiting for "
                        f"{sorted(set(want) - ready)}; probe said: {probe_out[-3:]}")
                try:
                    line = lines.get(timeout=0.2)
                except queue.Empty:
                    continue
                if line is None:
                    if len(ready) < len(want):
                        probe.wait(timeout=5)
                        raise GraphError(
                            f"readiness probe ended (code {probe.returncode}) before "
                            f"{sorted(set(want) - ready)} were ready: {probe_out[-5:]}")
                    break
                probe_out.append(line)
                if line.startswith("READY "):
                    key = line.split()[1]
                    ready.add(key)
                    self.log(f"  {key} ready ({time.monotonic() - t0:.1f} s)")
        finally:
            if probe.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(probe.pid, signal.SIGKILL)
            probe.wait(timeout=10)

    def env_python(self) -> str:
        venv = os.environ.get("NCTF_VENV", str(REPO / ".venv"))
        exe = Path(venv) / "bin" / "python"
        return str(exe) if exe.exists() else "python3"

    # -- one node: kill, restart (the fault tests, restart_cycles.py) -------------------
    RESTART_MARK = "--- restarted at"

    def proc(self, key: str) -> Proc:
        """The running process of node `key` (the newest, after restarts)."""
        return next(p for p in reversed(self.procs) if p.spec.key == key)

    def kill(self, key: str) -> None:
        """SIGKILL node `key` by its PID (no clean-up on its side, as a crash)."""
        p = self.proc(key)
        os.kill(p.pid, signal.SIGKILL)
        if p.popen is not None:
            p.popen.wait(timeout=10)
        self.procs.remove(p)

    def restart(self, key: str) -> Proc:
        """Start node `key` again with its command line and environment; its output is
        appended to `<key>.restart.log` after a RESTART_MARK line. Stopped with the rest."""
        spec = NODE_BY_KEY[key]
        cmd = self.command(spec)
        log = self.run_dir / f"{key}.restart.log"
        with open(log, "ab") as fh:
            fh.write(f"{self.RESTART_MARK} {time.strftime('%H:%M:%S')}\n".encode())
            fh.flush()
            popen = subprocess.Popen(cmd, env=self.env, stdout=fh, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True,
                                     cwd=self.run_dir)
        p = Proc(spec, popen.pid, start_ticks(popen.pid), cmd, log, popen)
        self.procs.append(p)
        return p

    def newest_log(self, key: str) -> str:
        """What the newest process of node `key` has logged so far."""
        p = self.proc(key)
        text = p.log.read_text(errors="replace")
        return text.rpartition(self.RESTART_MARK)[2] if p.log.name.endswith(
            ".restart.log") else text

    # -- state, stop ------------------------------------------------------------------
    def alive(self) -> dict[str, bool]:
        return {p.spec.key: p.running() for p in self.procs}

    def stop(self, grace_s: float = 10.0) -> list[StopResult]:
        """Stop every process this Graph started, all at once, by PID (stop_all)."""
        procs, self.procs = self.procs, []
        results = stop_all([(p.pid, p.ticks, p.popen) for p in procs], grace_s)
        for p, r in zip(procs, results, strict=True):
            self.log(f"stopped {p.spec.key} (pid {p.pid}): {r.how}"
                     + (f", rc {r.returncode}" if r.returncode is not None else "")
                     + (f", SURVIVORS {r.survivors}" if r.survivors else ""))
        if self._lock_cm is not None:
            self._lock_cm.__exit__(None, None, None)
            self._lock_cm = None
        return results

    def __enter__(self) -> Graph:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def state(self) -> dict:
        return {"domain": self.domain, "install": str(self.install),
                "discovery": self.discovery, "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
                "time_mode": self.time_mode, "seed": self.seed,
                "params_files": [str(p) for p in self.params_files],
                "skipped": self.skipped, "nodes": [p.to_json() for p in self.procs]}

    @classmethod
    def from_state(cls, state: dict, run_dir: Path) -> Graph:
        g = cls(state["domain"], install=Path(state["install"]), run_dir=run_dir,
                nodes=[n["key"] for n in state["nodes"]], discovery=state["discovery"])
        g.procs = [Proc(NODE_BY_KEY[n["key"]], n["pid"], n["ticks"], n["cmd"], Path(n["log"]))
                   for n in state["nodes"]]
        return g


def _param_text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def tail(path: Path, n: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except FileNotFoundError:
        return "(no log)"


# -- the probe (runs in the ROS 2 environment) -------------------------------------------
def _probe(args: argparse.Namespace) -> int:
    """Print "READY <key>" once each node and its services are in the graph."""
    import rclpy
    from rclpy.node import Node

    want: dict[str, list[str]] = json.loads(args.want)
    rclpy.init()
    node = Node(f"_nctf_graph_probe_{os.getpid()}")  # hidden: "_" prefix
    deadline = time.monotonic() + args.timeout
    try:
        while want and time.monotonic() < deadline:
            nodes = {n.lstrip("/") if ns == "/" else f"{ns.strip('/')}/{n}"
                     for n, ns in node.get_node_names_and_namespaces()}
            services = {name for name, _ in node.get_service_names_and_types()}
            for key, w in list(want.items()):
                if set(w["nodes"]) <= nodes and set(w["services"]) <= services:
                    print(f"READY {key}", flush=True)
                    del want[key]
            if want:
                time.sleep(0.1)  # a poll under the deadline; discovery runs meanwhile
        for key, w in want.items():
            print(f"MISSING {key}: nodes not seen: "
                  f"{[n for n in w['nodes'] if n not in nodes]}, services not seen: "
                  f"{[s for s in w['services'] if s not in services]}", flush=True)
        return 0 if not want else 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


# -- command line ------------------------------------------------------------------------
def _run_dir(args: argparse.Namespace) -> Path:
    return Path(args.run_dir) if args.run_dir else RUN_BASE / f"domain-{args.domain_id}"


def _load_state(run_dir: Path) -> dict | None:
    try:
        return json.loads((run_dir / "graph.json").read_text())
    except FileNotFoundError:
        return None


def cmd_up(args: argparse.Namespace) -> int:
    run_dir = _run_dir(args)
    state = _load_state(run_dir)
    if state is not None:
        g = Graph.from_state(state, run_dir)
        alive = g.alive()
        if all(alive.values()):
            print(f"graph already up on ROS_DOMAIN_ID={state['domain']} "
                  f"({', '.join(f'{p.spec.key} pid {p.pid}' for p in g.procs)}); "
                  "nothing started")
            return 0
        print(f"a graph was started on ROS_DOMAIN_ID={state['domain']} and some of it is "
              f"gone ({', '.join(k for k, a in alive.items() if not a)}); "
              f"run `{Path(sys.argv[0]).name} down` first", file=sys.stderr)
        return 1
    keys = (args.nodes.split(",") if args.nodes else
            list(SEPARATE_KEYS if args.separate else DEFAULT_KEYS))
    g = Graph(args.domain_id, install=Path(args.install), run_dir=run_dir, nodes=keys,
              record=args.record, view=args.view,
              view_params={"port": args.view_port} if args.view_port is not None else None,
              time_mode=args.time_mode, seed=args.seed,
              params_files=args.params, discovery=args.discovery,
              ready_timeout_s=args.timeout, log=print)
    state_file = run_dir / "graph.json"
    g.on_spawned = lambda graph: state_file.write_text(json.dumps(graph.state(), indent=1))
    t0 = time.monotonic()

    def interrupted(signum, _frame):
        raise KeyboardInterrupt(signal.Signals(signum).name)

    signal.signal(signal.SIGTERM, interrupted)  # `timeout`, kill: clean up as for Ctrl-C
    signal.signal(signal.SIGHUP, interrupted)
    try:
        g.start()  # stops what it started if it fails or is interrupted
    except (GraphError, KeyboardInterrupt) as exc:
        state_file.unlink(missing_ok=True)
        print(f"graph up failed: {exc or 'interrupted'}", file=sys.stderr)
        return 1
    state_file.write_text(json.dumps(g.state(), indent=1) + "\n")
    for p in g.procs:
        p.popen = None  # the nodes outlive this command; `down` stops them by PID
    print(f"graph ready on ROS_DOMAIN_ID={g.domain} in {time.monotonic() - t0:.1f} s: "
          f"{', '.join(f'{p.spec.label} (pid {p.pid})' for p in g.procs)}; "
          f"state {state_file}")
    return 0


def cmd_down(args: argparse.Namespace) -> int:
    run_dir = _run_dir(args)
    state = _load_state(run_dir)
    install = Path(state["install"]) if state else Path(args.install).resolve()
    survivors: list[int] = []
    if state is None:
        print(f"no graph state in {run_dir}: nothing to stop")
    else:
        g = Graph.from_state(state, run_dir)
        g.log = print
        for r in g.stop(grace_s=args.grace):
            survivors += r.survivors
        (run_dir / "graph.json").unlink()
    strays = find_strays(args.domain_id, install)
    for pid, cmd in strays:
        print(f"STRAY pid {pid} on ROS_DOMAIN_ID={args.domain_id} (not ours, left running):"
              f" {cmd}", file=sys.stderr)
    if survivors:
        print(f"SURVIVORS (could not be killed): {survivors}", file=sys.stderr)
    if not strays and not survivors:
        print(f"graph down on ROS_DOMAIN_ID={args.domain_id}: no strays")
    return 1 if strays or survivors else 0


def cmd_status(args: argparse.Namespace) -> int:
    run_dir = _run_dir(args)
    state = _load_state(run_dir)
    if state is None:
        print(f"no graph started from here on ROS_DOMAIN_ID={args.domain_id} ({run_dir})")
        strays = find_strays(args.domain_id, Path(args.install).resolve())
        for pid, cmd in strays:
            print(f"  but pid {pid} runs {cmd}")
        return 3
    g = Graph.from_state(state, run_dir)
    alive = g.alive()
    print(f"ROS_DOMAIN_ID={state['domain']} started {state['started']} "
          f"(time_mode {state['time_mode'] or 'default'}, seed {state['seed']})")
    for p in g.procs:
        print(f"  {p.spec.key:<10} {p.spec.label:<16} pid {p.pid:<8} "
              f"{'running' if alive[p.spec.key] else 'GONE'}  log {p.log}")
    for key in state.get("skipped", []):
        print(f"  {key:<10} (not installed, skipped)")
    return 0 if all(alive.values()) else 1


def cmd_env(args: argparse.Namespace) -> int:
    print(f"export ROS_DOMAIN_ID={args.domain_id}")
    print(f"export NCTF_DISCOVERY={resolve_discovery(args.discovery)}")
    print(f"source {REPO / 'scripts' / 'env.sh'}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="graph.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--domain-id", type=int, default=None,
                    help=f"ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or {DEFAULT_DOMAIN})")
    ap.add_argument("--run-dir", help="logs and state (default: .run/domain-<D>)")
    ap.add_argument("--install", default=str(DEFAULT_INSTALL),
                    help="workspace install folder (default: ros2_ws/install)")
    ap.add_argument("--discovery", default=None, choices=DISCOVERY_MODES,
                    help="scripts/env.sh's NCTF_DISCOVERY (default: $NCTF_DISCOVERY, else "
                         "loopback)")
    sub = ap.add_subparsers(dest="command", required=True)
    up = sub.add_parser("up", help="start the graph and wait until it is ready")
    up.add_argument("--record", action="store_true",
                    help="also start the recorder node (composed: it is in the stage)")
    up.add_argument("--separate", action="store_true",
                    help="simulator and controller as processes of their own")
    up.add_argument("--view", action="store_true",
                    help="also start the Foxglove live view (ws://127.0.0.1:8765)")
    up.add_argument("--view-port", type=int, default=None,
                    help="the view's WebSocket port (default 8765)")
    up.add_argument("--nodes", help=f"comma-separated subset of {','.join(NODE_BY_KEY)}")
    up.add_argument("--time-mode", choices=("lockstep", "realtime"))
    up.add_argument("--seed", type=int, help="the simulator's noise seed")
    up.add_argument("--params", action="append", default=[], metavar="FILE",
                    help="ROS parameter YAML for every node (--ros-args --params-file); "
                         "repeatable, later files win")
    up.add_argument("--timeout", type=float, default=90.0, help="readiness deadline (s)")
    down = sub.add_parser("down", help="stop the graph started by `up`, by PID")
    down.add_argument("--grace", type=float, default=10.0,
                      help="seconds after SIGINT before SIGTERM (default 10)")
    sub.add_parser("status", help="which of the started nodes are alive")
    sub.add_parser("env", help="shell lines for a client of this graph")
    probe = sub.add_parser("_probe")
    probe.add_argument("--want", required=True)
    probe.add_argument("--timeout", type=float, required=True)
    args = ap.parse_args(argv)
    if args.domain_id is None:
        args.domain_id = default_domain()
    commands = {"up": cmd_up, "down": cmd_down, "status": cmd_status, "env": cmd_env,
                "_probe": _probe}
    return commands[args.command](args)


if __name__ == "__main__":
    raise SystemExit(main())
