"""One `main()` body for the project's nodes: init, spin, clean stop on SIGINT/SIGTERM."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.signals import SignalHandlerOptions


def run_node(make_node: Callable[[], object], make_executor: Callable[[], Executor],
             args=None, spin_once_loop: bool = False,
             run_first: Callable[[Executor, object, threading.Event], None] | None = None
             ) -> int:
    """Run a node until SIGINT/SIGTERM; exit code 0 for those normal stops.

    run_first(executor, node, stop): a loop of the node's own that spins the executor
    until `stop` is set or the context ends (the simulator's realtime ticks), run before
    the plain spin.

    spin_once_loop: spin with spin_once(0.1) in a loop, for rclpy's EventsExecutor whose
    spin() does not return on SIGINT. The signal then only sets a flag that the loop
    reads between callbacks, and the node is torn down before the context: with rclpy's
    own handler the context went down under a running 5 kHz callback, whose publish
    failed with a [FATAL] "publisher's context is invalid" on every other stop. During
    teardown a second SIGINT (ros2 launch sends one after the terminal's) is ignored.
    """
    stop = threading.Event()
    if spin_once_loop:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    else:
        # SIGINT only shuts the context down (rclpy's handler chains to this no-op
        # instead of raising KeyboardInterrupt inside whatever callback is running)
        signal.signal(signal.SIGINT, lambda *_: None)
        rclpy.init(args=args)
    node = None
    executor = make_executor()
    try:
        node = make_node()
        executor.add_node(node)
        if run_first is not None:
            run_first(executor, node, stop)
        if spin_once_loop:
            while rclpy.ok() and not stop.is_set():
                executor.spin_once(timeout_sec=0.1)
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
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
