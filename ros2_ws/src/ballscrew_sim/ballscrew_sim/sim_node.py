"""ROS 2 node of the emulated stage (skeleton: starts, logs, spins, stops cleanly).

The physics lives in the plain-Python core modules of this package; this node will only
translate topics, parameters and services into calls on them.
"""

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

NODE_NAME = "ballscrew_sim"


class SimNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.get_logger().info("ballscrew_sim started (skeleton: no topics yet)")


def main(args=None) -> int:
    rclpy.init(args=args)
    node = None
    try:
        node = SimNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # SIGINT / SIGTERM: a normal way to stop
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
