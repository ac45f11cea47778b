"""The whole stage graph: simulator, NCTF controller, tuner (and the recorder).

    ros2 launch nctf_bringup stage.launch.py
    ros2 launch nctf_bringup stage.launch.py time_mode:=realtime seed:=3 record:=true
    ros2 launch nctf_bringup stage.launch.py view:=true     # + Foxglove on ws://127.0.0.1:8765
    ros2 launch nctf_bringup stage.launch.py params_file:=/path/to/overrides.yaml
    ros2 launch nctf_bringup stage.launch.py composed:=false

composed:=true (the default) runs the simulator, the controller and the recorder in one
process (nctf_bringup stage_container: the 5 kHz loop handed over in-process, the
recorder there whether or not record is set); composed:=false starts them as processes
of their own, as when a controller of your own stands in front of the stage.

Each node loads its parameter YAML from this package's config/ (stage_table1.yaml,
controller.yaml, tuner.yaml: the nodes' defaults, written out), then params_file if
given (a ROS parameter file with sections per node name, or `/**` for all), then the
time_mode argument (it goes to the controller too: its stage/state QoS follows it) and
the seed argument if given (otherwise the seed of the files stands, as with graph.py).
Without a ROS 2 distro, ./scripts/graph.py up starts the same graph from the same
executables.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGS = {
    "time_mode": ("lockstep", "lockstep (deterministic) or realtime (5 kHz wall clock)"),
    "seed": ("", "the simulator's laser noise seed; '': the parameter files' (0)"),
    "composed": ("true", "simulator, controller and recorder in one process"),
    "record": ("false", "separate processes: also start the recorder node (composed: the "
               "recorder is always in the stage process)"),
    "view": ("false", "also start the Foxglove live view (foxglove_view, docs/foxglove.md)"),
    "view_port": ("8765", "the view's WebSocket port (on 127.0.0.1; docs/security.md)"),
    "params_file": ("", "extra ROS parameter YAML for every node, applied last"),
    "stage_params": ("", "stage parameter YAML; '': config/stage_table1.yaml"),
    "controller_params": ("", "controller parameter YAML; '': config/controller.yaml"),
    "tuner_params": ("", "tuner parameter YAML; '': config/tuner.yaml"),
    "log_level": ("info", "log level of every node"),
}


def _nodes(context):
    cfg = Path(get_package_share_directory("nctf_bringup")) / "config"

    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    def files(own: str, default: str) -> list[str]:
        out = [arg(own) or str(cfg / default)]
        return out + ([arg("params_file")] if arg("params_file") else [])

    if arg("time_mode") not in ("lockstep", "realtime"):
        raise ValueError(f"time_mode:={arg('time_mode')}: expected lockstep or realtime")
    ros_args = ["--log-level", arg("log_level")]
    seed = {"seed": int(arg("seed"))} if arg("seed") else {}
    tuner = Node(package="nctf_controller", executable="tuner_node", name="nctf_tuner",
                 parameters=files("tuner_params", "tuner.yaml"),
                 output="screen", ros_arguments=ros_args)
    view = arg("view").lower() in ("true", "1", "yes")
    if arg("composed").lower() in ("true", "1", "yes"):
        # no name=: it would rename every node of the process; the files' sections are
        # keyed by the node names, and -p-style dict entries go to every node (only the
        # simulator declares seed; the controller's time_mode follows the simulator's)
        # (the view joins the process: it takes the stage's topics in-process)
        stage = Node(package="nctf_bringup", executable="stage_container",
                     arguments=["--view"] if view else [],
                     parameters=[*files("stage_params", "stage_table1.yaml"),
                                 *files("controller_params", "controller.yaml"),
                                 {"time_mode": arg("time_mode"), **seed,
                                  **({"port": int(arg("view_port"))} if view else {})}],
                     output="screen", ros_arguments=ros_args)
        return [stage, tuner]
    nodes = _separate(files, arg, seed, ros_args) + [tuner]
    if view:
        nodes.append(Node(package="nctf_bringup", executable="foxglove_view",
                          name="foxglove_view",
                          parameters=[*([arg("params_file")] if arg("params_file") else []),
                                      {"port": int(arg("view_port"))}],
                          output="screen", ros_arguments=ros_args))
    return nodes


def _separate(files, arg, seed: dict, ros_args: list[str]) -> list:
    """Simulator, controller (and with record:=true the recorder) as processes apart."""
    nodes = [
        Node(package="ballscrew_sim", executable="sim_node", name="ballscrew_sim",
             parameters=[*files("stage_params", "stage_table1.yaml"),
                         {"time_mode": arg("time_mode"), **seed}],
             output="screen", ros_arguments=ros_args),
        Node(package="nctf_controller", executable="controller_node", name="nctf_controller",
             parameters=[*files("controller_params", "controller.yaml"),
                         {"time_mode": arg("time_mode")}],
             output="screen", ros_arguments=ros_args),
    ]
    if arg("record").lower() in ("true", "1", "yes"):
        nodes.append(Node(package="nctf_bringup", executable="recorder_node",
                          name="nctf_recorder",
                          parameters=[arg("params_file")] if arg("params_file") else [],
                          output="screen", ros_arguments=ros_args))
    return nodes


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [DeclareLaunchArgument(n, default_value=d, description=h) for n, (d, h) in ARGS.items()]
        + [OpaqueFunction(function=_nodes)]
    )
