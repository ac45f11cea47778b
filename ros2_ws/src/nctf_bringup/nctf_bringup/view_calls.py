"""The Foxglove view's service calls and parameters, made on the graph: a Foxglove
Service Call is decoded, made with nctf_bringup.client.GraphClient (one at a time, on a
participant of its own, made at the first call) and its response encoded back; the
graph nodes' parameters are got and set as ``/<node>.<name>`` (ParameterListener passes
Foxglove's requests on). Called on the WebSocket server's threads."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from foxglove.websocket import Parameter, ServerListener, ServiceRequest
from rclpy.serialization import deserialize_message, serialize_message

from .interfaces import interface_class


def by_node(names: list[str]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for n in names:
        node, _, pname = n.partition(".")  # node names have no dots, parameters may
        if node.startswith("/") and pname:
            out.setdefault(node, []).append(pname)
    return out


def native(value: Any) -> Any:
    """rcl_interfaces ParameterValue -> a Python value Foxglove shows (None: not set)."""
    from rclpy.parameter import parameter_value_to_python

    try:
        v = parameter_value_to_python(value)
    except Exception:  # an unset or unknown-type value: not shown
        return None
    return list(v) if isinstance(v, (tuple,)) or hasattr(v, "tolist") else v


class GraphCalls:
    """See the module docstring. `graph_nodes()` lists the graph's nodes (fully
    qualified, the view's own and hidden ones left out)."""

    def __init__(self, domain: int, log: Any, graph_nodes: Callable[[], list[str]],
                 timeout_s: float) -> None:
        self._domain = domain
        self._log = log
        self._graph_nodes = graph_nodes
        self.timeout_s = timeout_s
        self._client = None
        self._lock = threading.Lock()

    def _graph_client(self) -> Any:
        if self._client is None:
            from .client import GraphClient

            self._client = GraphClient(self._domain, name="_foxglove_view_calls")
        return self._client

    def call(self, name: str, type_name: str, request: ServiceRequest) -> bytes:
        """A Foxglove service call made on the graph; an exception's text is what the
        client is told (the SDK answers a raised error with a call failure)."""
        srv = interface_class(type_name)
        try:
            req = deserialize_message(bytes(request.payload), srv.Request)
        except Exception as exc:
            raise ValueError(f"{name}: the request is not a CDR {type_name} "
                             f"request ({exc})") from exc
        self._log.info(f"Foxglove client {request.client_id} calls {name}")
        with self._lock:
            res = self._graph_client().call(
                srv, name, req, self.timeout_s)
        if res is None:
            raise RuntimeError(f"{name}: no answer")
        return serialize_message(res)

    def get_parameters(self, names: list[str]) -> list[Parameter]:
        """Parameters of the graph's nodes as '/<node>.<name>' (all of them when names
        is empty)."""
        from rcl_interfaces.srv import GetParameters, ListParameters

        out: list[Parameter] = []
        wanted = by_node(names)
        with self._lock:
            client = self._graph_client()
            nodes = wanted or {name: [] for name in self._graph_nodes()}
            for node, params in nodes.items():
                if not params:
                    listed = client.call(ListParameters, f"{node}/list_parameters",
                                         ListParameters.Request(), 5.0)
                    params = list(listed.result.names) if listed else []
                if not params:
                    continue
                got = client.call(GetParameters, f"{node}/get_parameters",
                                  GetParameters.Request(names=params), 5.0)
                if got is None:
                    continue
                for pname, value in zip(params, got.values, strict=False):
                    shown = native(value)
                    if shown is not None:
                        out.append(Parameter(f"{node}.{pname}", value=shown))
        return out

    def set_parameters(self, params: list[Parameter]) -> list[Parameter]:
        """Set '/<node>.<name>' parameters on their nodes; a refused value is logged
        with the node's reason and the current value is returned."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter as RosParameter

        current = {p.name: p.get_value() for p in self.get_parameters(
            [p.name for p in params])}
        with self._lock:
            client = self._graph_client()
            for p in params:
                node, _, pname = p.name.partition(".")  # node names have no dots
                value = p.get_value()
                if isinstance(current.get(p.name), float) and isinstance(value, int) \
                        and not isinstance(value, bool):
                    value = float(value)  # JSON's 960 for a double parameter
                res = client.call(SetParameters, f"{node}/set_parameters",
                                  SetParameters.Request(parameters=[
                                      RosParameter(pname, value=value).to_parameter_msg()]),
                                  5.0)
                if res is None or not res.results[0].successful:
                    self._log.warning(
                        f"set {p.name} = {value!r} refused: "
                        f"{res.results[0].reason if res else 'no answer'}")
        return self.get_parameters([p.name for p in params])

    def close(self) -> None:
        if self._client is not None:
            self._client.close()


class ParameterListener(ServerListener):
    """Foxglove parameter requests -> GraphCalls (the SDK calls these on its threads); the
    protocol's other callbacks keep ServerListener's defaults (subscriptions are read
    from Channel.has_sinks in the poll)."""

    def __init__(self, calls: GraphCalls, log: Any) -> None:
        self.calls = calls
        self._log = log

    def on_get_parameters(self, client: Any, param_names: list[str],
                          request_id: str | None = None) -> list[Parameter]:
        try:
            return self.calls.get_parameters(list(param_names))
        except Exception as exc:  # never let a client's request take the server down
            self._log.warning(f"get parameters failed: {exc}")
            return []

    def on_set_parameters(self, client: Any, parameters: list[Parameter],
                          request_id: str | None = None) -> list[Parameter]:
        try:
            return self.calls.set_parameters(list(parameters))
        except Exception as exc:
            self._log.warning(f"set parameters failed: {exc}")
            return []
