"""The composed stage: simulator, NCTF controller and recorder in one process.

    ros2 run nctf_bringup stage_container [--view] [--ros-args --params-file FILE ...]

ROS 2 composition the rclpy way: each node is still its own rclpy Node with its own
name, parameters and services, and they still talk only through their topics
(stage/state, stage/current_command, ...), but those messages are handed over in-process
(nctf_common.intra_process) and spun by one EventsExecutor in one thread. DDS carries a
message only to readers outside the process (`ros2 topic echo`, a live view, a recorder
of another process), so the 5 kHz loop costs no DDS round trip, and the in-process
recorder gets every sample with no deep history in between. In realtime the tick loop
computes the controller's answer inside the tick.

--view adds the Foxglove live view (foxglove_view, docs/foxglove.md) to the process: it
takes the stage's topics in-process too, so a browser watching costs the loop no DDS
traffic.

Parameters go to each node by its name, as for separate processes: a params file with
sections `ballscrew_sim:`, `nctf_controller:`, `nctf_recorder:` (or `/**:`). The
controller's time_mode follows the simulator's here (one process, one time mode).

Separate processes (ros2 run ballscrew_sim sim_node + ros2 run nctf_controller
controller_node, or a controller of your own) talk over DDS as before and give the same
lockstep result, sample for sample (tests/graph/test_composed_stage.py).
"""

from __future__ import annotations

import os
import sys

from ballscrew_sim.sim_node import SimNode, spin_stage
from nctf_common import intra_process
from nctf_common.node_main import run_nodes
from nctf_controller.controller_node import ControllerNode
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor

from .recorder_node import RecorderNode

RECORDER_NAME = "nctf_recorder"


def main(args: list[str] | None = None) -> int:
    single = os.environ.get("NCTF_EXECUTOR") == "single"
    sim: list[SimNode] = []

    def make_sim() -> SimNode:
        sim.append(SimNode())
        return sim[0]

    def make_controller() -> ControllerNode:
        # one process, one time mode: the controller's stage/state QoS follows the stage
        return ControllerNode(time_mode=sim[0].cfg["time_mode"])

    argv = list(args if args is not None else sys.argv)
    makers = [make_sim, make_controller, lambda: RecorderNode(RECORDER_NAME)]
    own_args = argv[:argv.index("--ros-args")] if "--ros-args" in argv else argv
    if "--view" in own_args:
        from .foxglove_view_node import FoxgloveViewNode

        makers.append(FoxgloveViewNode)
    return run_nodes(
        makers,
        SingleThreadedExecutor if single else EventsExecutor,
        argv, spin_once_loop=True,
        run_first=spin_stage, before_init=intra_process.enable)


if __name__ == "__main__":
    raise SystemExit(main())
