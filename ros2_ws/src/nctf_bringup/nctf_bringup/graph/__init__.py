"""The stage graph as processes: bring-up, readiness, stopping by PID, the environment
and the domain it runs on. Stdlib only (the readiness probe imports rclpy in a process
of its own), so any python3 can start a graph.

    from nctf_bringup.graph import Graph
    with Graph(domain_id="auto", run_dir=tmp) as g:   # "auto": a free, locked domain id
        subprocess.run([...], env=g.env)              # clients: same install and domain

The command line is nctf_bringup.graph.cli (`ros2 run nctf_bringup graph up`).
"""

from .domains import DEFAULT_DOMAIN, TEST_DOMAINS, default_domain, hold_domain
from .environment import (
    DEFAULT_INSTALL,
    DISCOVERY_MODES,
    REPO,
    RUN_BASE,
    env_python,
    resolve_discovery,
    ros_env,
)
from .nodes import DEFAULT_KEYS, NODE_BY_KEY, NODES, SEPARATE_KEYS, NodeSpec
from .processes import (
    StopResult,
    find_strays,
    group_members,
    is_running,
    start_ticks,
    stop_all,
    stop_pid,
)
from .supervisor import STATE_FILE, Graph, GraphError, Proc, load_state, tail

__all__ = [
    "DEFAULT_DOMAIN", "DEFAULT_INSTALL", "DEFAULT_KEYS", "DISCOVERY_MODES", "NODES",
    "NODE_BY_KEY", "REPO", "RUN_BASE", "SEPARATE_KEYS", "STATE_FILE", "TEST_DOMAINS", "Graph",
    "GraphError", "NodeSpec", "Proc", "StopResult", "default_domain", "env_python",
    "find_strays", "group_members", "hold_domain", "is_running", "load_state", "resolve_discovery",
    "ros_env", "start_ticks", "stop_all", "stop_pid", "tail",
]
