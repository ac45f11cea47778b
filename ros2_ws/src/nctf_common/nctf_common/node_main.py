"""One `main()` body for the project's nodes, alone or composed in one process: init,
spin, clean stop on SIGINT/SIGTERM."""

from __future__ import annotations

import signal
import threading
import warnings
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from . import intra_process


def start_or_destroy(node, start: Callable[[], None]) -> None:
    """Run a node's start-up after its Node.__init__; if it raises, destroy the node
    first. A node that refuses to start must leave nothing on the graph: its participant
    would otherwise go on announcing it for as long as the exception is referenced."""
    try:
        start()
    except BaseException:
        node.destroy_node()
        raise


def run_node(make_node: Callable[[], object], make_executor: Callable[[], Executor],
             args=None, spin_once_loop: bool = False,
             run_first: Callable[[Executor, object, threading.Event], None] | None = None
             ) -> int:
    """Run one node until SIGINT/SIGTERM (run_nodes with one node)."""
    first = None if run_first is None else (
        lambda executor, nodes, stop: run_first(executor, nodes[0], stop))
    return run_nodes([make_node], make_executor, args, spin_once_loop, first)


def run_nodes(makers: Sequence[Callable[[], object]], make_executor: Callable[[], Executor],
              args=None, spin_once_loop: bool = False,
              run_first: Callable[[Executor, list, threading.Event], None] | None = None,
              before_init: Callable[[], None] | None = None) -> int:
    """Run nodes in one executor until SIGINT/SIGTERM; exit code 0 for those normal
    stops. The nodes are made in order and destroyed in reverse order.

    run_first(executor, nodes, stop): a loop of the nodes' own that spins the executor
    until `stop` is set or the context ends (the simulator's realtime ticks), run before
    the plain spin. before_init: called before rclpy.init (intra_process.enable).

    The plain spin is intra_process.spin_once in a loop: it also delivers the in-process
    messages of composed nodes (nothing to deliver otherwise).

    spin_once_loop: spin with spin_once(0.1) in a loop, for rclpy's EventsExecutor whose
    spin() does not return on SIGINT. The signal then only sets a flag that the loop
    reads between callbacks, and the node is torn down before the context: with rclpy's
    own handler the context went down under a running 5 kHz callback, whose publish
    failed with a [FATAL] "publisher's context is invalid" on every other stop. During
    teardown a second SIGINT (ros2 launch sends one after the terminal's) is ignored.
    """
    stop = threading.Event()
    # rclpy reports a service reply it had to drop (the client's reply reader was not
    # matched within the writer's 100 ms) as a RuntimeWarning, shown once per process by
    # default; every one of them belongs in the node's log. (Set here, not with
    # PYTHONWARNINGS: that makes the interpreter import warnings at start-up, and a
    # SIGINT in that import is swallowed, so a node stopped as it starts ran on.)
    warnings.filterwarnings("always", message="failed to send response",
                            category=RuntimeWarning)
    if before_init is not None:
        before_init()
    if spin_once_loop:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    else:
        # SIGINT only shuts the context down (rclpy's handler chains to this no-op
        # instead of raising KeyboardInterrupt inside whatever callback is running)
        signal.signal(signal.SIGINT, lambda *_: None)
        rclpy.init(args=args)
    nodes: list = []
    executor = make_executor()
    try:
        for make in makers:
            nodes.append(make())
            executor.add_node(nodes[-1])
        if run_first is not None:
            run_first(executor, nodes, stop)
        if spin_once_loop:
            while rclpy.ok() and not stop.is_set():
                intra_process.spin_once(executor, 0.1)
        else:
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # SIGINT / SIGTERM: a normal way to stop
    except Exception:
        if rclpy.ok():
            raise
        # a callback that was running when SIGINT shut the context down failed to
        # publish: part of stopping, not an error
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        executor.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
