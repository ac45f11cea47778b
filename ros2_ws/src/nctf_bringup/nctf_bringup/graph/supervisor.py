"""The stage graph as child processes: started from the workspace install, awaited
until every node serves its key services (the readiness probe), stopped by PID."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import queue
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from .domains import default_domain, hold_domain
from .environment import DEFAULT_INSTALL, RUN_BASE, env_python, resolve_discovery, ros_env
from .nodes import DEFAULT_KEYS, NODE_BY_KEY, NodeSpec
from .processes import StopResult, find_strays, is_running, start_ticks, stop_all
from .shm import clean as clean_shm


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
        log: Callable[[str], None] = lambda line: None,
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
        self.on_spawned: Callable[[Graph], None] | None = None  # called once every process exists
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
        removed = clean_shm()[0]
        if removed:
            self.log(f"removed {removed} unused Fast DDS shared-memory files (graph.shm)")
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
            [env_python(), "-m", "nctf_bringup.graph.probe",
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


STATE_FILE = "graph.json"
"""The file in a run dir that `graph up` writes (PIDs, command lines, logs)."""


def load_state(run_dir: Path) -> dict | None:
    """The state `graph up` left in run_dir, None if there is none."""
    try:
        return json.loads((run_dir / STATE_FILE).read_text())
    except FileNotFoundError:
        return None


def _param_text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def tail(path: Path, n: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except FileNotFoundError:
        return "(no log)"
