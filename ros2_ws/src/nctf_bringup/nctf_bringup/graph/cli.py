"""`graph up|down|status|env`: bring the NCTF stage graph up and down with one command.

    graph up [--record] [--view] [--time-mode lockstep|realtime] [--seed N]
             [--params FILE ...] [--domain-id D] [--separate]
             [--nodes stage,tuner | sim,controller,tuner,recorder]
    graph status
    graph down
    graph env          # export lines for a shell that talks to the graph

The same command is `ros2 run nctf_bringup graph`, `graph` on the venv's PATH after
scripts/setup.sh, and `./scripts/graph.py` (any python3: it needs no sourced shell).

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
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from .domains import DEFAULT_DOMAIN, default_domain
from .environment import DEFAULT_INSTALL, DISCOVERY_MODES, REPO, RUN_BASE, resolve_discovery
from .nodes import DEFAULT_KEYS, NODE_BY_KEY, SEPARATE_KEYS
from .processes import find_strays
from .supervisor import Graph, GraphError, load_state


def _run_dir(args: argparse.Namespace) -> Path:
    return Path(args.run_dir) if args.run_dir else RUN_BASE / f"domain-{args.domain_id}"


def cmd_up(args: argparse.Namespace) -> int:
    run_dir = _run_dir(args)
    state = load_state(run_dir)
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
    state = load_state(run_dir)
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
    state = load_state(run_dir)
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
    ap = argparse.ArgumentParser(prog="graph", description=__doc__.split("\n\n")[0])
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
    args = ap.parse_args(argv)
    if args.domain_id is None:
        args.domain_id = default_domain()
    commands = {"up": cmd_up, "down": cmd_down, "status": cmd_status, "env": cmd_env}
    return commands[args.command](args)


if __name__ == "__main__":
    raise SystemExit(main())
