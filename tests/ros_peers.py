"""Small ROS 2 peers that tests run as separate processes (python tests/ros_peers.py ROLE).

Roles:
  publish-stage-state            publish nctf_msgs/StageState on /stage/state at 50 Hz
                                 until SIGINT/SIGTERM (sample_index k, position_m k*1.24e-9)
  echo-stage-state --timeout S   print the first StageState received as JSON, exit 0;
                                 exit 1 if none arrives within S seconds
  serve-reset                    serve nctf_msgs/ResetStage on /stage/reset until stopped
  call-reset --position M --timeout S
                                 call /stage/reset, print the response as JSON
  wait-node NAME --timeout S     exit 0 once a node called NAME is in the graph
  serve-all-types                publish every nctf_msgs message type (a default one, its
                                 header stamp sec 7 if it has one) on /all/<Type> at 20 Hz,
                                 serve every nctf_msgs service type on /all/<Type> (answer:
                                 success true, message "<Type> served") until stopped
  check-all-types --timeout S    hear one of each and call each; print
                                 {"heard": [...], "answered": {Type: message}} as JSON
Each prints "READY" (flushed) once its entities exist.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

STATE_TOPIC = "/stage/state"
RESET_SERVICE = "/stage/reset"


def _ready() -> None:
    print("READY", flush=True)


def _all_types(kind: str) -> dict[str, type]:
    """Every nctf_msgs message (kind "msg") or service ("srv") type, by name."""
    import importlib

    mod = importlib.import_module(f"nctf_msgs.{kind}")
    types = {n: getattr(mod, n) for n in dir(mod) if n[0].isupper()}
    # nctf_msgs.srv also holds each service's _Request, _Response and _Event messages
    return {n: t for n, t in types.items() if kind == "msg" or hasattr(t, "Request")}


def serve_all_types(node: Node, _args: argparse.Namespace) -> int:
    """Publish one of each message type and serve each service type, until stopped."""
    pubs = {n: node.create_publisher(t, f"/all/{n}", 10) for n, t in _all_types("msg").items()}

    def tick() -> None:
        for pub in pubs.values():
            msg = pub.msg_type()
            if hasattr(msg, "header"):
                msg.header.stamp.sec = 7
            pub.publish(msg)

    def answer(name: str):
        def handle(_req, res):
            res.success, res.message = True, f"{name} served"
            return res
        return handle

    node.create_timer(0.05, tick)
    for name, srv in _all_types("srv").items():
        node.create_service(srv, f"/all/{name}", answer(name))
    _ready()
    rclpy.spin(node)
    return 0


def check_all_types(node: Node, args: argparse.Namespace) -> int:
    """Hear one message of each type and get an answer from each service."""
    heard: set[str] = set()
    for name, t in _all_types("msg").items():
        node.create_subscription(t, f"/all/{name}", lambda _m, n=name: heard.add(n), 10)
    pending = {}
    for name, srv in _all_types("srv").items():
        cli = node.create_client(srv, f"/all/{name}")
        if cli.wait_for_service(timeout_sec=args.timeout):
            pending[name] = cli.call_async(srv.Request())
    end = time.monotonic() + args.timeout
    msgs = _all_types("msg")
    while time.monotonic() < end and (len(heard) < len(msgs) or
                                      not all(f.done() for f in pending.values())):
        rclpy.spin_once(node, timeout_sec=0.05)
    answered = {n: f.result().message for n, f in pending.items() if f.done()}
    print(json.dumps({"heard": sorted(heard), "answered": answered}), flush=True)
    return 0


def publish_stage_state(node: Node, _args: argparse.Namespace) -> int:
    from nctf_msgs.msg import StageState

    pub = node.create_publisher(StageState, STATE_TOPIC, 10)
    k = 0

    def tick() -> None:
        nonlocal k
        msg = StageState()
        msg.header.stamp.sec = k // 50
        msg.sample_index = k
        msg.position_m = k * 1.24e-9
        msg.encoder_count = -k
        msg.current_a = 0.5
        msg.amplifier_saturated = k % 2 == 1
        pub.publish(msg)
        k += 1

    node.create_timer(0.02, tick)
    _ready()
    rclpy.spin(node)
    return 0


def echo_stage_state(node: Node, args: argparse.Namespace) -> int:
    from nctf_msgs.msg import StageState

    got: list[StageState] = []
    node.create_subscription(StageState, STATE_TOPIC, got.append, 10)
    _ready()
    deadline = time.monotonic() + args.timeout
    while not got and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    if not got:
        print(f"no StageState on {STATE_TOPIC} within {args.timeout} s", file=sys.stderr)
        return 1
    m = got[0]
    print(json.dumps({
        "type": type(m).__module__ + "." + type(m).__name__,
        "sample_index": m.sample_index, "position_m": m.position_m,
        "encoder_count": m.encoder_count, "current_a": m.current_a,
        "amplifier_saturated": m.amplifier_saturated,
    }), flush=True)
    return 0


def serve_reset(node: Node, _args: argparse.Namespace) -> int:
    from nctf_msgs.srv import ResetStage

    def handle(request: ResetStage.Request, response: ResetStage.Response):
        response.success = True
        response.message = f"reset to {request.position_m!r} m"
        response.sample_index = 0
        return response

    node.create_service(ResetStage, RESET_SERVICE, handle)
    _ready()
    rclpy.spin(node)
    return 0


def call_reset(node: Node, args: argparse.Namespace) -> int:
    from nctf_msgs.srv import ResetStage

    client = node.create_client(ResetStage, RESET_SERVICE)
    _ready()
    if not client.wait_for_service(timeout_sec=args.timeout):
        print(f"{RESET_SERVICE} not available within {args.timeout} s", file=sys.stderr)
        return 1
    request = ResetStage.Request(position_m=args.position, reset_friction_state=True)
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=args.timeout)
    if not future.done():
        print("no response in time", file=sys.stderr)
        return 1
    r = future.result()
    print(json.dumps({"success": r.success, "message": r.message,
                      "sample_index": r.sample_index}), flush=True)
    return 0


def wait_node(node: Node, args: argparse.Namespace) -> int:
    _ready()
    deadline = time.monotonic() + args.timeout
    names: list[str] = []
    while time.monotonic() < deadline:
        names = node.get_node_names()
        if args.name in names:
            print(json.dumps({"found": args.name, "nodes": sorted(names)}), flush=True)
            return 0
        rclpy.spin_once(node, timeout_sec=0.1)
    print(f"node {args.name!r} not seen within {args.timeout} s; saw {sorted(names)}",
          file=sys.stderr)
    return 1


ROLES = {
    "publish-stage-state": publish_stage_state,
    "echo-stage-state": echo_stage_state,
    "serve-reset": serve_reset,
    "call-reset": call_reset,
    "wait-node": wait_node,
    "serve-all-types": serve_all_types,
    "check-all-types": check_all_types,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("role", choices=sorted(ROLES))
    parser.add_argument("name", nargs="?", default="")
    parser.add_argument("--timeout", type=float, default=30.0)
    parser.add_argument("--position", type=float, default=0.0)
    args = parser.parse_args(argv)
    rclpy.init()
    node = None
    try:
        node = Node("peer_" + args.role.replace("-", "_"))
        return ROLES[args.role](node, args)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
