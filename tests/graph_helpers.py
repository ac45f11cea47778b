"""Shared helpers for tests that build the workspace or start ROS 2 processes.

Hygiene that every graph test gets from here (the environment, the domain locks and the
stopping by PID are nctf_bringup.graph's, shared with `graph up/down` and the main job):
- `ros_env()`: the project's ROS 2 environment (scripts/env.sh) for a chosen workspace
  install, built from a clean copy of this process's environment, with its own
  ROS_DOMAIN_ID and discovery on this host only (NCTF_DISCOVERY, localhost by default).
- `domain_id()`: a ROS_DOMAIN_ID held exclusively (file lock) for as long as the context
  is open, so concurrent test runs on the same machine never share a graph.
- `RosProcess`: a child started in its own session/process group, always with a deadline,
  stopped by its PID (SIGINT, then SIGKILL) in a finally.
- `colcon_build()`: colcon build of a source tree into given build/install/log folders.
No fixed sleeps: waiting is done on a condition with a deadline.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

from nctf_bringup import graph  # environment, domain locks, stopping by PID

REPO = Path(__file__).resolve().parents[1]

WS_SRC = REPO / "ros2_ws" / "src"
REPO_INSTALL = REPO / "ros2_ws" / "install"
PEERS = Path(__file__).resolve().parent / "ros_peers.py"
PACKAGES = ("nctf_msgs", "nctf_common", "ballscrew_sim", "nctf_controller")
EXECUTABLES = {
    "ballscrew_sim": ("sim_node",),
    "nctf_controller": ("controller_node", "tuner_node"),
}
Graph = graph.Graph
stop_pid = graph.stop_pid
group_members = graph.group_members


def domain_id() -> contextlib.AbstractContextManager[int]:
    """Hold a ROS_DOMAIN_ID no other process using this helper holds at the same time."""
    return graph.hold_domain()


@contextlib.contextmanager
def own_context_node(name: str):
    """A plain rclpy node on a context of its own (as another process's would be) on a
    private domain: yields (domain, node); destroyed with its context afterwards."""
    import rclpy
    from rclpy.context import Context

    with domain_id() as domain:
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        node = rclpy.create_node(name, context=ctx)
        try:
            yield domain, node
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)


@contextlib.contextmanager
def in_process_node(make_node, args: list[str] | None = None):
    """A node of ours built in this process on a private domain (its callbacks called
    directly by the test, no DDS timing), destroyed with its context afterwards."""
    import rclpy

    with domain_id() as dom:
        rclpy.init(domain_id=dom, args=args)
        node = None
        try:
            node = make_node()  # may raise (a refused parameter): the context still ends
            yield node
        finally:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()


def ros_env(
    install: Path | None = REPO_INSTALL,
    domain: int | None = None,
    ros_home: Path | None = None,
    extra: Mapping[str, str] | None = None,
) -> dict[str, str]:
    """The environment scripts/env.sh gives, overlaying `install` (None: no workspace)."""
    return graph.ros_env(install, domain, ros_home=ros_home, extra=extra)


def dds_footprint(pids: list[int]) -> tuple[set[str], list[str]]:
    """What the processes `pids` hold of the DDS layer: the local IPv4 addresses their UDP
    sockets are bound to, and the Fast DDS shared-memory files they have mapped."""
    inodes: set[str] = set()
    shm: list[str] = []
    for pid in pids:
        with contextlib.suppress(FileNotFoundError, ProcessLookupError):
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                with contextlib.suppress(OSError):
                    target = os.readlink(fd)
                    if target.startswith("socket:["):
                        inodes.add(target[8:-1])
            shm += [line.split()[-1] for line in Path(f"/proc/{pid}/maps").read_text()
                    .splitlines() if "/dev/shm/fastrtps" in line]
    addresses = set()
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes:  # local_address is hex, little-endian: 0100007F = 127.0.0.1
            ip = bytes.fromhex(fields[1].split(":")[0])[::-1]
            addresses.add(".".join(str(b) for b in ip))
    return addresses, sorted(set(shm))


def python_exe() -> str:
    """The interpreter of the venv the environment uses (the one running the tests)."""
    return sys.executable


def colcon_build(
    src: Path, base: Path, env: Mapping[str, str], timeout: float = 1200,
    packages: tuple[str, ...] = (),
) -> subprocess.CompletedProcess[str]:
    """colcon build of `src` into base/build, base/install, base/log; output captured."""
    cmd = [
        "colcon", "--log-base", str(base / "log"), "build",
        "--base-paths", str(src),
        "--build-base", str(base / "build"),
        "--install-base", str(base / "install"),
        "--event-handlers", "console_cohesion+", "summary+",
        "--cmake-args", "-DBUILD_TESTING=OFF",
        f"-DPython3_EXECUTABLE={python_exe()}", f"-DPYTHON_EXECUTABLE={python_exe()}",
    ]
    if packages:
        cmd[cmd.index("--event-handlers"):cmd.index("--event-handlers")] = [
            "--packages-select", *packages]
    return subprocess.run(
        cmd, cwd=base, env=dict(env), capture_output=True, text=True, timeout=timeout,
    )


class RosProcess:
    """A child process in its own session, with a deadline, stopped by its PID.

    Use as a context manager; output goes to a log file (never a pipe a test might not
    drain), readable with `.output()`.
    """

    def __init__(self, cmd: list[str], env: Mapping[str, str], log: Path,
                 deadline_s: float = 120.0) -> None:
        # --foreground: `timeout` passes a signal on to the command only; without it, it
        # also signals its whole process group, so the node would get each SIGINT twice
        # (the second one lands in its shutdown as a KeyboardInterrupt).
        self.cmd = ["timeout", "--foreground", "-s", "KILL", str(int(deadline_s)), *cmd]
        self.env = dict(env)
        self.log = log
        self.proc: subprocess.Popen[bytes] | None = None

    def __enter__(self) -> RosProcess:
        self.log.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log, "wb") as fh:
            self.proc = subprocess.Popen(
                self.cmd, env=self.env, stdout=fh, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, start_new_session=True,
            )
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    def stop(self, grace_s: float = 10.0) -> int | None:
        """SIGINT to our PID (`timeout`, which passes it on to the command once), SIGTERM
        after grace_s, then SIGKILL to the process group our PID leads (graph.stop_pid)."""
        if self.proc is None:
            return None
        return stop_pid(self.proc.pid, popen=self.proc, grace_s=grace_s).returncode

    def wait(self, timeout: float) -> int:
        assert self.proc is not None
        return self.proc.wait(timeout=timeout)

    def output(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""


def run_peer(args: list[str], env: Mapping[str, str], timeout: float = 60.0
             ) -> subprocess.CompletedProcess[str]:
    """Run tests/ros_peers.py in a fresh process (its own session) with a deadline."""
    return subprocess.run(
        ["timeout", "-s", "KILL", str(int(timeout) + 5), python_exe(), str(PEERS), *args],
        env=dict(env), capture_output=True, text=True, timeout=timeout + 10,
        start_new_session=True, stdin=subprocess.DEVNULL,
    )


def peer_cmd(args: list[str]) -> list[str]:
    """Command line of a long-running tests/ros_peers.py role, for RosProcess."""
    return [python_exe(), str(PEERS), *args]
