"""Shared helpers for tests that build the workspace or start ROS 2 processes.

Hygiene that every graph test gets from here:
- `ros_env()`: the project's ROS 2 environment (scripts/env.sh) for a chosen workspace
  install, built from a clean copy of this process's environment, with its own
  ROS_DOMAIN_ID and localhost-only discovery.
- `domain_id()`: a ROS_DOMAIN_ID held exclusively (file lock) for as long as the context
  is open, so concurrent test runs on the same machine never share a graph.
- `RosProcess`: a child started in its own session/process group, always with a deadline,
  stopped by its PID (SIGINT, then SIGKILL) in a finally.
- `colcon_build()`: colcon build of a source tree into given build/install/log folders.
No fixed sleeps: waiting is done on a condition with a deadline.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WS_SRC = REPO / "ros2_ws" / "src"
REPO_INSTALL = REPO / "ros2_ws" / "install"
PEERS = Path(__file__).resolve().parent / "ros_peers.py"
PACKAGES = ("nctf_msgs", "ballscrew_sim", "nctf_controller")
EXECUTABLES = {
    "ballscrew_sim": ("sim_node",),
    "nctf_controller": ("controller_node", "tuner_node"),
}

# Variables that tie an environment to one ROS install or graph; dropped before sourcing
# env.sh so that a test's environment holds only the install it asked for.
_ROS_VARS = (
    "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH", "COLCON_PREFIX_PATH", "PYTHONPATH",
    "LD_LIBRARY_PATH", "ROS_DOMAIN_ID", "_ROS_WHEELS_BOOTSTRAP_COMPLETE",
    "NCTF_WS_INSTALL", "ROS_LOCALHOST_ONLY", "ROS_AUTOMATIC_DISCOVERY_RANGE",
)

# Fast DDS maps domain d to UDP ports 7400 + 250*d + ...; ids up to 232 are valid.
_DOMAIN_RANGE = range(1, 200)
_LOCK_DIR = Path(tempfile.gettempdir()) / "nctf-ros-domains"


@contextlib.contextmanager
def domain_id() -> Iterator[int]:
    """Hold a ROS_DOMAIN_ID no other process using this helper holds at the same time."""
    _LOCK_DIR.mkdir(exist_ok=True)
    ids = list(_DOMAIN_RANGE)
    random.Random(os.getpid() ^ time.monotonic_ns()).shuffle(ids)
    for d in ids:
        fh = open(_LOCK_DIR / f"{d}.lock", "w")  # noqa: SIM115 - held until released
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


def ros_env(
    install: Path | None = REPO_INSTALL,
    domain: int | None = None,
    ros_home: Path | None = None,
    extra: Mapping[str, str] | None = None,
) -> dict[str, str]:
    """The environment scripts/env.sh gives, overlaying `install` (None: no workspace)."""
    base = {k: v for k, v in os.environ.items() if k not in _ROS_VARS}
    base["NCTF_WS_INSTALL"] = str(install) if install is not None else "/nonexistent"
    out = subprocess.run(
        ["bash", "-c", f'source "{REPO}/scripts/env.sh" >/dev/null && env -0'],
        env=base, capture_output=True, timeout=60, check=True,
    ).stdout
    env = dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    if ros_home is not None:
        env["ROS_HOME"] = str(ros_home)
        env["ROS_LOG_DIR"] = str(ros_home / "log")
    if extra:
        env.update(extra)
    return env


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
        self.cmd = ["timeout", "-s", "KILL", str(int(deadline_s)), *cmd]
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
        """SIGINT to our PID (`timeout`, which passes it on to the command once), then
        SIGKILL to the process group our PID leads after grace_s."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=grace_s)
        # Whatever is left of the group (the child of `timeout`), by the same PID.
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        return self.proc.returncode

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
