"""The nodes of the stage graph: which executable each is and what "ready" means for it
(the services awaited before the node counts as up)."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: where its executable is and what "ready" means for it."""

    key: str                      # short name: log file, --nodes, state file
    package: str
    executable: str
    node_name: str                # fully qualified name without the leading "/"
    services: tuple[str, ...]     # awaited before the node counts as ready
    optional: bool = False        # skipped with a message when not installed
    composed: tuple[str, ...] = ()  # the other nodes of a composed process

    @property
    def node_names(self) -> tuple[str, ...]:
        return (self.node_name, *self.composed)

    @property
    def label(self) -> str:
        return "+".join(self.node_names)


_SIM_SERVICES = ("/stage/reset", "/stage/release", "/stage/set_friction")
_CONTROLLER_SERVICES = ("/controller/set_mode", "/controller/load_nct",
                        "/controller/start_run", "/controller/get_run")
_RECORDER_SERVICES = ("/recorder/start", "/recorder/stop")
NODES: tuple[NodeSpec, ...] = (
    NodeSpec("stage", "nctf_bringup", "stage_container", "ballscrew_sim",
             _SIM_SERVICES + _CONTROLLER_SERVICES + _RECORDER_SERVICES,
             composed=("nctf_controller", "nctf_recorder")),
    NodeSpec("sim", "ballscrew_sim", "sim_node", "ballscrew_sim", _SIM_SERVICES),
    NodeSpec("controller", "nctf_controller", "controller_node", "nctf_controller",
             _CONTROLLER_SERVICES),
    NodeSpec("tuner", "nctf_controller", "tuner_node", "nctf_tuner",
             ("/tuner/run_open_loop", "/tuner/find_ultimate_gain",
              "/tuner/design_compensators", "/tuner/check_stability_limit",
              "/tuner/run_step", "/tuner/run_resolution_test", "/tuner/run_warm_up",
              "/tuner/run_full_tuning")),
    NodeSpec("recorder", "nctf_bringup", "recorder_node", "nctf_recorder",
             _RECORDER_SERVICES, optional=True),
    NodeSpec("view", "nctf_bringup", "foxglove_view", "foxglove_view", (), optional=True),
)
NODE_BY_KEY = {n.key: n for n in NODES}
DEFAULT_KEYS = ("stage", "tuner")
"""The composed stage (simulator, controller, recorder in one process) and the tuner."""
SEPARATE_KEYS = ("sim", "controller", "tuner")
"""The same graph with the simulator and the controller as processes of their own."""
