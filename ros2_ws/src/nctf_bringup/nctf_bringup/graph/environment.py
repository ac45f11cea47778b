"""The ROS 2 environment of the graph's processes: scripts/env.sh sourced for one
install, domain and discovery mode, in a copy of this process's environment."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Mapping
from pathlib import Path


def repo_root() -> Path:
    """The repository this package belongs to: the nearest parent of this file with
    scripts/env.sh (the source tree, or the workspace install inside it), else
    $NCTF_REPO (scripts/env.sh sets it)."""
    for parent in Path(__file__).resolve().parents:
        if (parent / "scripts" / "env.sh").is_file():
            return parent
    if os.environ.get("NCTF_REPO"):
        return Path(os.environ["NCTF_REPO"])
    raise RuntimeError(f"{__file__} is not inside the project's repository and NCTF_REPO "
                       "is not set: source scripts/env.sh of the repository")


REPO = repo_root()
DEFAULT_INSTALL = REPO / "ros2_ws" / "install"
RUN_BASE = REPO / ".run"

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
    env["NCTF_GRAPH_ENV"] = str(install)  # marks an environment made here
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    if ros_home is not None:
        env["ROS_HOME"] = str(ros_home)
        env["ROS_LOG_DIR"] = str(ros_home / "log")
    if extra:
        env.update(extra)
    return env


def env_python() -> str:
    """The venv's python (scripts/setup.sh's), else python3."""
    venv = os.environ.get("NCTF_VENV", str(REPO / ".venv"))
    exe = Path(venv) / "bin" / "python"
    return str(exe) if exe.exists() else "python3"
