"""The readiness probe: a process of its own in the graph's ROS 2 environment that prints
`READY <key>` once each node and its services are in the graph.

    python -m nctf_bringup.graph.probe --timeout 60 \
        --want '{"sim": {"nodes": ["ballscrew_sim"], "services": ["/stage/reset"]}}'
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--want", required=True, help="JSON: key -> {nodes, services}")
    ap.add_argument("--timeout", type=float, required=True, help="seconds")
    return _probe(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
