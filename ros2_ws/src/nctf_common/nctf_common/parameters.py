"""Declaring a node's parameters from its table of defaults and descriptions.

Every node keeps its parameters as one table, `name -> (default, description)` or
`name -> (default, description, (min, max) or None)`, beside the checks that read them
(ROS-free); this declares the table with those descriptions, so that `ros2 param
describe` shows the same text the code and docs/interfaces.md do.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor


def declare_parameters(node, table: Mapping[str, tuple], read_only: Collection[str] = (),
                       defaults: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Declare every parameter of `table` on `node` and return their values in force
    (overrides from the command line or a launch file included).

    An entry's optional third item is a floating-point range (min, max), enforced by
    rcl on every set; `defaults` replaces a table default that is decided at start-up
    (the stream depth in the composed stage)."""
    defaults = defaults or {}
    values = {}
    for name, (default, text, *rest) in table.items():
        d = ParameterDescriptor(description=text, read_only=name in read_only)
        if rest and rest[0] is not None:
            lo, hi = rest[0]
            d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
        values[name] = node.declare_parameter(name, defaults.get(name, default), d).value
    return values
