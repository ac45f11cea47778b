"""ros2msg schema text and type hashes from the installed .msg files (no rclpy).

A bag must be readable without the project installed, so every schema carries the full
definition: the top-level .msg text first, then each dependency (recursively, each once)
after a line of 80 ``=`` and a line ``MSG: <name>``. This is the ``ros2msg`` encoding of
rosbag2's docs/message_definition_encoding.md, which the mcap ROS 2 decoder and rosbags
parse. ``<name>`` is the type as the field that uses it spells it (``std_msgs/Header``
for ``std_msgs/Header header``; ``pkg/Type`` for a bare ``Type`` inside ``pkg``), which is
what rosbag2 writes (rosbag2_cpp local_message_definition_source.cpp) and the only form
Foxglove's parser (@foxglove/rosmsg) resolves: it looks a qualified field type up by
exact name, so ``MSG: std_msgs/msg/Header`` left ``std_msgs/Header`` unresolved. A type
spelled two ways gets a section under each, as in rosbag2. Definitions are found as
``<prefix>/share/<pkg>/msg/<Type>.msg`` under the ament index (AMENT_PREFIX_PATH) or extra
search roots (a source tree, for tests); services as ``.../srv/<Type>.srv``.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Sequence
from functools import lru_cache
from pathlib import Path

__all__ = [
    "DELIMITER",
    "SchemaError",
    "dependency_names",
    "find_definition",
    "message_definition",
    "normalize_type",
    "service_definitions",
    "stamp_first",
    "type_hash",
]

DELIMITER = "=" * 80

# Field types that are not messages (rosidl primitive types).
_PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})
_FIELD = re.compile(r"^\s*([A-Za-z0-9_/]+)(?:<=\d+)?(\[[^\]]*\])?\s+([A-Za-z0-9_]+)(.*)$")


class SchemaError(LookupError):
    """A message definition could not be found or parsed; the message says which."""


def normalize_type(name: str, package: str | None = None) -> str:
    """'pkg/Type', 'pkg/msg/Type' or (inside ``package``) 'Type' -> 'pkg/msg/Type'."""
    parts = name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return name
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 1 and package:
        return f"{package}/msg/{name}"
    raise SchemaError(f"cannot resolve message type name {name!r}")


def _roots(extra: Sequence[str | Path]) -> list[Path]:
    """Share roots to look in: extra first, then every prefix of AMENT_PREFIX_PATH."""
    roots = [Path(p) for p in extra]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            roots.append(Path(prefix) / "share")
    return roots


def find_definition(type_name: str, search: Sequence[str | Path] = ()) -> Path:
    """Path of the .msg file of ``type_name`` ('pkg/msg/Type').

    ``search`` entries are share-like roots holding ``<pkg>/msg/<Type>.msg``.
    """
    pkg, _, typ = normalize_type(type_name).split("/")
    tried = []
    for root in _roots(search):
        path = root / pkg / "msg" / f"{typ}.msg"
        if path.is_file():
            return path
        tried.append(str(root))
    raise SchemaError(
        f"no definition of {type_name}: {pkg}/msg/{typ}.msg is in none of "
        f"{tried or ['(AMENT_PREFIX_PATH is empty)']}"
    )


def dependency_names(text: str, package: str) -> list[tuple[str, str]]:
    """(spelled, type) of the message-typed fields of one .msg text of ``package``, each
    once, in order of appearance: ``spelled`` is the name its ``MSG:`` section gets (the
    field's spelling, a bare name prefixed with ``package/``), ``type`` 'pkg/msg/Type'."""
    out: list[tuple[str, str]] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = _FIELD.match(line)
        if m is None:
            raise SchemaError(f"unparsable line in a {package} definition: {raw!r}")
        base, _array, _name, rest = m.groups()
        if rest.strip().startswith("=") or "=" in _name:
            continue  # a constant: primitive by definition
        if base in _PRIMITIVES:
            continue
        dep = (base if "/" in base else f"{package}/{base}", normalize_type(base, package))
        if dep not in out:
            out.append(dep)
    return out


def _full_text(text: str, package: str, search: tuple[str, ...]) -> str:
    """A top-level .msg text of ``package`` followed by its dependency sections."""
    texts: dict[str, str] = {}  # section name (as spelled) -> .msg text
    order: list[str] = []
    stack = list(dependency_names(text, package))
    while stack:  # depth-first, each spelling once, in first-seen order (as rosbag2)
        spelled, t = stack.pop(0)
        if spelled in texts:
            continue
        dep = find_definition(t, search).read_text(encoding="utf-8")
        texts[spelled] = dep.rstrip("\n")
        order.append(spelled)
        stack[0:0] = [d for d in dependency_names(dep, t.split("/")[0])
                      if d[0] not in texts]
    parts = [text.rstrip("\n")]
    for name in order:
        parts.append(f"{DELIMITER}\nMSG: {name}\n{texts[name]}")
    return "\n".join(parts) + "\n"


@lru_cache(maxsize=256)
def _definition_cached(type_name: str, search: tuple[str, ...]) -> str:
    root = normalize_type(type_name)
    text = find_definition(root, search).read_text(encoding="utf-8")
    return _full_text(text, root.split("/")[0], search)


def message_definition(type_name: str, search: Iterable[str | Path] = ()) -> str:
    """The complete ros2msg definition of ``type_name``, dependencies included."""
    return _definition_cached(normalize_type(type_name), tuple(str(p) for p in search))


def type_hash(type_name: str, search: Iterable[str | Path] = ()) -> str:
    """RIHS01 type hash from the rosidl-generated ``<Type>.json`` next to the .msg ("" if
    absent): rosbag2 writes it as ``type_description_hash`` / ``topic_type_hash``."""
    try:
        path = find_definition(type_name, tuple(search)).with_suffix(".json")
    except SchemaError:
        return ""
    if not path.is_file():
        return ""
    try:
        hashes = json.loads(path.read_text(encoding="utf-8")).get("type_hashes", [])
    except (OSError, ValueError):
        return ""
    full = normalize_type(type_name)
    for h in hashes:
        if h.get("type_name") == full:
            return str(h.get("hash_string", ""))
    return ""


def stamp_first(type_name: str, search: Iterable[str | Path] = ()) -> bool:
    """True if the first field of ``type_name`` is a std_msgs/Header or a
    builtin_interfaces/Time: then its CDR payload holds the stamp (int32 sec, uint32
    nanosec) at bytes 4..12, right after the encapsulation header."""
    text = find_definition(type_name, tuple(search)).read_text(encoding="utf-8")
    pkg = normalize_type(type_name).split("/")[0]
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = _FIELD.match(line)
        if m is None or "=" in m.group(3) or m.group(4).strip().startswith("="):
            continue
        if m.group(2):
            return False
        base = m.group(1)
        if base in _PRIMITIVES:
            return False
        return normalize_type(base, pkg) in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")
    return False


def service_definitions(srv_type: str, search: Iterable[str | Path] = ()
                        ) -> tuple[str, str]:
    """(request, response) ros2msg definitions of 'pkg/srv/Type', each with its
    dependencies, from ``share/<pkg>/srv/<Type>.srv`` (the halves around ``---``): the
    schemas a Foxglove client needs to encode a service call in CDR."""
    parts = srv_type.split("/")
    if len(parts) != 3 or parts[1] != "srv":
        raise SchemaError(f"not a service type name: {srv_type!r} (want pkg/srv/Type)")
    pkg, _, typ = parts
    roots = _roots(tuple(search))
    for root in roots:
        path = root / pkg / "srv" / f"{typ}.srv"
        if path.is_file():
            break
    else:
        raise SchemaError(f"no definition of {srv_type}: {pkg}/srv/{typ}.srv is in none "
                          f"of {[str(r) for r in roots] or ['(AMENT_PREFIX_PATH is empty)']}")
    text = path.read_text(encoding="utf-8")
    halves = re.split(r"^---\s*$", text, maxsplit=1, flags=re.M)
    if len(halves) != 2:
        raise SchemaError(f"{path}: no '---' between request and response")
    keep = tuple(str(p) for p in search)
    return tuple(_full_text(h.strip("\n") + "\n", pkg, keep) for h in halves)  # type: ignore[return-value]
