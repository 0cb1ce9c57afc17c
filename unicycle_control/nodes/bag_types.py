"""Message types of recorded topics: their names (``pkg/msg/Name``), rclpy
classes, QoS in rosbags' terms, and the definitions and hashes a bag's
schemas carry (the rosbags Jazzy type store, extended from the installed
``.msg`` files). The recorder's and the player's common ground."""
from __future__ import annotations

import importlib
import re
import sys
import time
from pathlib import Path

_TYPE_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*/(msg/)?[A-Za-z][A-Za-z0-9_]*$")


def default_bag_path() -> Path:
    return Path("bags") / time.strftime("%Y%m%d-%H%M%S")


def normalize_type(msgtype: str) -> str:
    """``pkg/Name`` or ``pkg/msg/Name`` -> ``pkg/msg/Name``; ValueError if neither."""
    if not _TYPE_RE.match(msgtype):
        raise ValueError(f"not a message type: {msgtype!r} (expected package/msg/Name)")
    pkg, *_, name = msgtype.split("/")
    return f"{pkg}/msg/{name}"


def parse_topics(text: str) -> list[tuple[str, str | None]]:
    """``"odom:nav_msgs/msg/Odometry, cmd_vel"`` -> [(name, type or None), ...]."""
    out: list[tuple[str, str | None]] = []
    for item in re.split(r"[\s,]+", text.strip()):
        if not item:
            continue
        name, sep, msgtype = item.partition(":")
        if not name:
            raise ValueError(f"topic entry {item!r} has no name")
        out.append((name, normalize_type(msgtype) if sep else None))
    return out


def message_class(msgtype: str):
    """The rclpy message class of ``pkg/msg/Name`` (ImportError/AttributeError if not installed)."""
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def ros_qos_to_rosbags(qos):
    """rclpy QoSProfile -> rosbags Qos (the enums share the rmw numbering)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    def t(d) -> QosTime:
        ns = d.nanoseconds
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(QosHistory(int(qos.history)), int(qos.depth), QosReliability(int(qos.reliability)),
               QosDurability(int(qos.durability)), t(qos.deadline), t(qos.lifespan),
               QosLiveliness(int(qos.liveliness)), t(qos.liveliness_lease_duration),
               bool(qos.avoid_ros_namespace_conventions))


class TypeDefinitions:
    """Message definitions (ros2msg text) and RIHS01 hashes for the bag's schemas:
    the rosbags Jazzy type store, extended from the installed ``.msg`` files
    for types it does not know."""

    def __init__(self) -> None:
        from rosbags.typesys import Stores, get_typestore

        self.store = get_typestore(Stores.ROS2_JAZZY)

    def definition(self, msgtype: str) -> tuple[str, str]:
        """(message definition, RIHS01 hash); LookupError if the type is unknown."""
        if msgtype not in self.store.fielddefs:
            self._load(msgtype)
        msgdef, _ = self.store.generate_msgdef(msgtype, ros_version=2)
        return msgdef, self.store.hash_rihs01(msgtype)

    def stamped(self, msgtype: str) -> bool:
        """True if the type's first field is a std_msgs/Header or a builtin_interfaces/Time."""
        from rosbags.interfaces import Nodetype

        fields = self.store.fielddefs[msgtype][1]
        return bool(fields) and fields[0][1] in ((Nodetype.NAME, "std_msgs/msg/Header"),
                                                 (Nodetype.NAME, "builtin_interfaces/msg/Time"))

    def _load(self, msgtype: str, seen: set[str] | None = None) -> None:
        from rosbags.typesys import get_types_from_msg

        seen = set() if seen is None else seen
        if msgtype in seen or msgtype in self.store.fielddefs:
            return
        seen.add(msgtype)
        text = msg_file_text(msgtype)
        types = get_types_from_msg(text, msgtype)
        for _, fields in types.values():
            for _, desc in fields:
                for ref in _referenced_types(desc):
                    self._load(normalize_type(ref), seen)
        self.store.register(types)


def msg_file_text(msgtype: str) -> str:
    """The installed ``share/<pkg>/msg/<Name>.msg`` (AMENT_PREFIX_PATH, then this
    Python's prefix, where the PyPI wheels put them); LookupError if none."""
    import os

    pkg, _, name = msgtype.split("/")
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [sys.prefix]
    for prefix in prefixes:
        path = Path(prefix) / "share" / pkg / "msg" / f"{name}.msg"
        if path.is_file():
            return path.read_text()
    raise LookupError(f"no definition of {msgtype}: not in the rosbags type store and no {pkg}/msg/{name}.msg installed")


def _referenced_types(desc) -> list[str]:
    """Message types a rosbags field description refers to."""
    from rosbags.interfaces import Nodetype

    kind, ref = desc
    if kind == Nodetype.NAME:
        return [ref]
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return _referenced_types(ref[0])
    return []
