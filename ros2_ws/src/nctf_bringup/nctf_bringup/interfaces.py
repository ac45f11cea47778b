"""Generated ROS interface classes by their type names, as the graph lists them."""

from __future__ import annotations

import importlib
from typing import Any


def interface_class(type_name: str) -> Any:
    """'pkg/msg/Type' or 'pkg/srv/Type' -> the generated Python class (ImportError or
    AttributeError when that package or type is not installed)."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
