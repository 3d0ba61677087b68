"""Writing and reading ROS 2 MCAP files the way rosbag2 does.

Conventions (what ``ros2 bag info`` and Foxglove expect): profile ``ros2``; each
schema named ``pkg/msg/Type`` with encoding ``ros2msg`` and, as data, the type's
``.msg`` text followed by every dependency's text once, each after a line of 80
``=`` and ``MSG: pkg/Type`` (the definitions are read from the installed
``share/<pkg>/msg/*.msg`` files); messages encoded ``cdr`` (rclpy's own
serialization); each channel's metadata holds ``offered_qos_profiles`` as rosbag2
Jazzy writes it (YAML list, policies as strings).

``tf2_msgs`` is not among the ROS 2 wheels on PyPI, so ``tf2_msgs/msg/TFMessage``
(for ``/tf_static``) is written from its one-line definition with mcap-ros2's CDR
encoder; readers see the same schema and bytes a rosbag2 recording would hold.
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
import time
from pathlib import Path

import yaml
from mcap.reader import make_reader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

SEPARATOR = "=" * 80
PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
              "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"}
# Definitions of types whose Python package is not installed.
BUILTIN_DEFINITIONS = {
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
}
# rmw's "infinite" duration, as rosbag2 Jazzy records unset deadlines / lifespans.
INFINITE = {"sec": 9223372036, "nsec": 854775807}


def _short(type_name: str) -> str:
    """``pkg/msg/Type`` or ``pkg/Type`` -> ``pkg/Type``."""
    parts = type_name.split("/")
    if len(parts) == 3:
        return f"{parts[0]}/{parts[2]}"
    if len(parts) == 2:
        return type_name
    raise ValueError(f"not a ROS message type name: {type_name!r}")


def _full(type_name: str) -> str:
    pkg, name = _short(type_name).split("/")
    return f"{pkg}/msg/{name}"


def share_directories() -> list[Path]:
    """Where installed packages' share/ folders are: AMENT_PREFIX_PATH, then this
    Python's prefix (the ROS wheels install there)."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes += [sys.prefix]
    seen, out = set(), []
    for prefix in prefixes:
        share = Path(prefix) / "share"
        if share not in seen and share.is_dir():
            seen.add(share)
            out.append(share)
    return out


def msg_file_text(type_name: str) -> str:
    short = _short(type_name)
    if short in BUILTIN_DEFINITIONS:
        for share in share_directories():
            pkg, name = short.split("/")
            path = share / pkg / "msg" / f"{name}.msg"
            if path.exists():
                return path.read_text()
        return BUILTIN_DEFINITIONS[short]
    pkg, name = short.split("/")
    for share in share_directories():
        path = share / pkg / "msg" / f"{name}.msg"
        if path.exists():
            return path.read_text()
    raise FileNotFoundError(f"no definition of {type_name}: {pkg}/msg/{name}.msg is not in "
                            f"{[str(s) for s in share_directories()]}")


_FIELD = re.compile(r"^\s*([A-Za-z][A-Za-z0-9_/]*)(?:<=\d+)?(?:\[[^\]]*\])?\s+"
                    r"([A-Za-z][A-Za-z0-9_]*)\s*(=)?")


def dependencies(text: str, package: str) -> list[str]:
    """The message types ``text`` uses, as ``pkg/Type``, in order of appearance."""
    out: list[str] = []
    for line in text.splitlines():
        line = line.split("#", 1)[0]
        match = _FIELD.match(line)
        if not match or match.group(3):      # no field, or a constant
            continue
        type_name = match.group(1)
        if type_name in PRIMITIVES:
            continue
        if "/" not in type_name:
            type_name = "std_msgs/Header" if type_name == "Header" else f"{package}/{type_name}"
        if type_name not in out:
            out.append(type_name)
    return out


def message_definition(type_name: str) -> str:
    """The ros2msg schema text of ``type_name`` with all its dependencies (rosbag2 form)."""
    root = _short(type_name)
    seen = {root}

    def expand(name: str) -> str:
        text = msg_file_text(name)
        result = text
        for dep in sorted(dependencies(text, name.split("/")[0])):
            if dep in seen:
                continue
            seen.add(dep)
            result += f"\n{SEPARATOR}\nMSG: {dep}\n" + expand(dep)
        return result

    return expand(root)


def qos_metadata(qos: QoSProfile) -> str:
    """``offered_qos_profiles`` channel metadata for one publisher with ``qos``."""
    history = {HistoryPolicy.KEEP_LAST: "keep_last", HistoryPolicy.KEEP_ALL: "keep_all"}
    reliability = {ReliabilityPolicy.RELIABLE: "reliable",
                   ReliabilityPolicy.BEST_EFFORT: "best_effort"}
    durability = {DurabilityPolicy.TRANSIENT_LOCAL: "transient_local",
                  DurabilityPolicy.VOLATILE: "volatile"}
    profile = {
        "history": history.get(qos.history, "keep_last"),
        "depth": int(qos.depth),
        "reliability": reliability.get(qos.reliability, "reliable"),
        "durability": durability.get(qos.durability, "volatile"),
        "deadline": dict(INFINITE),
        "lifespan": dict(INFINITE),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(INFINITE),
        "avoid_ros_namespace_conventions": False,
    }
    return yaml.safe_dump([profile], sort_keys=False, default_flow_style=False)


class McapRecorder:
    """Writes one MCAP file (atomically: to a temporary name, renamed on close).

    Messages may be added in any order; they are written sorted by log time on
    :meth:`close`, so a reader sees a time-ordered file.
    """

    def __init__(self, path: str | os.PathLike, metadata: dict | None = None,
                 compression: CompressionType = CompressionType.ZSTD):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, self._tmp = tempfile.mkstemp(prefix=f".{self.path.stem}-", suffix=".mcap.tmp",
                                         dir=self.path.parent)
        self._file = os.fdopen(fd, "wb")
        self._writer = McapWriter(self._file, compression=compression)
        self._writer.start(profile="ros2", library="erm_planner mcap writer")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._encoders: dict[str, object] = {}
        self._pending: list[tuple[int, int, int, int, bytes]] = []
        self._sequence = 0
        self._closed = False
        if metadata:
            self._writer.add_metadata("erm_planner", {k: str(v) for k, v in metadata.items()})

    def channel(self, topic: str, type_name: str, qos: QoSProfile) -> int:
        if topic in self._channels:
            return self._channels[topic][0]
        full = _full(type_name)
        if full not in self._schemas:
            self._schemas[full] = self._writer.register_schema(
                name=full, encoding=SchemaEncoding.ROS2,
                data=message_definition(full).encode())
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=MessageEncoding.CDR, schema_id=self._schemas[full],
            metadata={"offered_qos_profiles": qos_metadata(qos)})
        self._channels[topic] = (channel_id, full)
        return channel_id

    def write(self, topic: str, msg, log_time_ns: int, publish_time_ns: int | None = None):
        """Queue ``msg`` (an rclpy message, or a dict for a builtin-definition type)."""
        channel_id, full = self._channels[topic]
        if isinstance(msg, dict):
            data = self._encode_dynamic(full, msg)
        else:
            data = serialize_message(msg)
        self._sequence += 1
        self._pending.append((int(log_time_ns), self._sequence, channel_id,
                              int(publish_time_ns if publish_time_ns is not None
                                  else log_time_ns), data))

    def _encode_dynamic(self, full: str, msg: dict) -> bytes:
        encoder = self._encoders.get(full)
        if encoder is None:
            from mcap_ros2._dynamic import serialize_dynamic
            encoder = serialize_dynamic(full, message_definition(full))[full]
            self._encoders[full] = encoder
        return encoder(msg)

    def close(self) -> Path:
        if self._closed:
            return self.path
        self._closed = True
        try:
            for log_time, sequence, channel_id, publish_time, data in sorted(self._pending):
                self._writer.add_message(channel_id=channel_id, log_time=log_time,
                                         publish_time=publish_time, data=data,
                                         sequence=sequence)
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self._tmp, 0o666 & ~umask)     # mkstemp makes it 0600
            os.replace(self._tmp, self.path)
        except BaseException:
            self.abort()
            raise
        return self.path

    def abort(self):
        self._closed = True
        try:
            self._file.close()
        finally:
            if os.path.exists(self._tmp):
                os.unlink(self._tmp)


def read_messages(path: str | os.PathLike, msg_type, schema_name: str | None = None):
    """(topic, log_time_ns, message) for every message of ``msg_type`` in an MCAP file,
    deserialized with rclpy (the type must be installed)."""
    module = msg_type.__module__.split(".")
    wanted = schema_name or f"{module[0]}/msg/{msg_type.__name__}"
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if schema is None or schema.name != wanted:
                continue
            yield channel.topic, message.log_time, deserialize_message(message.data, msg_type)


def now_ns() -> int:
    return time.time_ns()
