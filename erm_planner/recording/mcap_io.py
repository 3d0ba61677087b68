"""Writing and reading ROS 2 MCAP files the way rosbag2 does.

Conventions (what ``ros2 bag info`` and Foxglove expect): profile ``ros2``; each
schema named ``pkg/msg/Type`` with encoding ``ros2msg`` and, as data, the type's
``.msg`` text followed by every dependency's text once, each after a line of 80
``=`` and ``MSG: pkg/Type`` (the definitions are read from the installed
``share/<pkg>/msg/*.msg`` files); messages encoded ``cdr`` (rclpy's own
serialization); each channel's metadata holds ``offered_qos_profiles`` as rosbag2
Jazzy writes it (YAML list, policies as strings) and ``topic_type_hash``, the type's
RIHS01 hash (REP-2011; read from the ``share/<pkg>/msg/<Type>.json`` type description
installed with the message package, see :func:`type_description_hash`); a finished
file ends with the ``rosbag2`` metadata record (``serialized_metadata``: the bag's
metadata as rosbag2 Jazzy's MCAP storage writes it when a recording is closed).

``tf2_msgs`` is not among the ROS 2 wheels on PyPI, so ``tf2_msgs/msg/TFMessage``
(for ``/tf_static``) is written from its one-line definition with mcap-ros2's CDR
encoder; readers see the same schema and bytes a rosbag2 recording would hold.
"""

from __future__ import annotations

import os
import re
import struct
import sys
import time
from collections.abc import Callable
from pathlib import Path

import yaml
from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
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
# Type descriptions (REP-2011, as in share/<pkg>/msg/<Type>.json) of the builtin
# definitions: their fields; what they reference is read from the installed packages.
BUILTIN_TYPE_FIELDS: dict[str, list[dict]] = {
    "tf2_msgs/msg/TFMessage": [
        {"name": "transforms", "type": {"type_id": 145, "capacity": 0, "string_capacity": 0,
                                        "nested_type_name": "geometry_msgs/msg/TransformStamped"}},
    ],
}
RIHS01_PREFIX = "RIHS01_"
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


def _type_description_file(type_name: str) -> dict | None:
    """The installed ``share/<pkg>/msg/<Type>.json`` of ``type_name`` (None if absent)."""
    import json

    pkg, name = _short(type_name).split("/")
    for share in share_directories():
        path = share / pkg / "msg" / f"{name}.json"
        if path.exists():
            return json.loads(path.read_text())
    return None


def rihs01_hash(description: dict) -> str:
    """The RIHS01 hash (REP-2011) of a type description ``{"type_description": ...,
    "referenced_type_descriptions": [...]}``: SHA-256 of its JSON without the fields'
    default values, with the separators rosidl uses."""
    import copy
    import hashlib
    import json

    hashable = copy.deepcopy(description)
    for td in [hashable["type_description"]] + hashable["referenced_type_descriptions"]:
        for f in td["fields"]:
            f.pop("default_value", None)
    text = json.dumps(hashable, ensure_ascii=True, allow_nan=False, indent=None,
                      separators=(", ", ": "), sort_keys=False)
    return RIHS01_PREFIX + hashlib.sha256(text.encode("utf-8")).hexdigest()


def type_description_hash(type_name: str) -> str:
    """The RIHS01 type hash of ``type_name`` (``pkg/msg/Type``) as rosbag2 records it
    (``topic_type_hash``, ``type_description_hash``): the one its installed type
    description names; for a builtin definition (tf2_msgs/msg/TFMessage) computed from
    its fields and the installed descriptions of the types it references."""
    full = _full(type_name)
    data = _type_description_file(full)
    if data is not None:
        for entry in data.get("type_hashes", []):
            if entry.get("type_name") == full:
                return str(entry["hash_string"])
    if full not in BUILTIN_TYPE_FIELDS:
        raise FileNotFoundError(f"no type description of {full}: {_short(full)}.json is not "
                                f"in {[str(s) for s in share_directories()]}")
    fields = BUILTIN_TYPE_FIELDS[full]
    referenced: dict[str, dict] = {}
    for f in fields:
        nested = f["type"]["nested_type_name"]
        if nested:
            sub = _type_description_file(nested)
            if sub is None:
                raise FileNotFoundError(f"no type description of {nested} (for {full})")
            msg = sub["type_description_msg"]
            for td in [msg["type_description"]] + msg["referenced_type_descriptions"]:
                referenced[td["type_name"]] = td
    return rihs01_hash({
        "type_description": {"type_name": full,
                             "fields": [{**f, "default_value": ""} for f in fields]},
        "referenced_type_descriptions": [referenced[k] for k in sorted(referenced)]})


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


DEFAULT_CHUNK_SIZE = 256 * 1024     # bytes of message data per chunk (before compression)
DEFAULT_FLUSH_PERIOD = 1.0          # s: a chunk open longer than this is closed at the next write


class _WriteThroughFile:
    """A file whose every write goes to the OS at once (no user-space buffer).

    The MCAP writer writes a chunk (and its message indexes) in a few ``write``
    calls when it closes the chunk; with this file under it, a closed chunk is in
    the kernel's page cache as soon as the writer returns, so a process killed with
    SIGKILL loses nothing it had closed. (``fsync`` on close guards against an OS
    crash too.) Not an ``io.RawIOBase``: the MCAP writer would wrap that in a buffer.
    """

    def __init__(self, path: Path):
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        self._pos = 0
        self.closed = False

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self):
        pass

    def fsync(self):
        os.fsync(self._fd)

    def close(self):
        if not self.closed:
            self.closed = True
            os.close(self._fd)


# rclpy's serialize_message (rmw_serialize) sizes its buffer by the type support's
# estimate, which counts the alignment padding of empty float64[] fields that is never
# written: up to 4 trailing bytes per empty array (20 for an empty TerrainProfile), which
# strict CDR readers (rosbags) refuse. This package's own messages (one per plan or
# replay, not per time step) are therefore encoded exactly, by mcap_ros2's encoder from
# the same definition; the high-rate standard messages keep rclpy's encoder.
EXACT_ENCODING_PREFIX = "erm_planner_msgs/"


class McapRecorder:
    """Writes one MCAP file as it goes, so that a crash loses little of it.

    Crash safety: messages are written to ``path`` (its final name) in the order
    they are given, in chunks. A chunk is closed, and written through to the OS
    (:class:`_WriteThroughFile`), when it holds ``chunk_size`` bytes, when it has been
    open ``flush_period`` seconds (checked at each write) and at each
    :meth:`checkpoint`. A process killed at any moment (SIGKILL included) leaves a
    file whose every message up to the last closed chunk reads back with a
    streaming reader (:func:`recover_messages`, or ``mcap``'s ``StreamReader``); it
    has no summary or index. :meth:`close` writes the summary, the indexes and a
    ``recording`` metadata record with ``status`` (complete / interrupted / failed)
    and the message count, and fsyncs.

    Messages need not be in time order (readers order by log time through the
    chunk and message indexes, as rosbag2's recordings need them to).
    """

    def __init__(self, path: str | os.PathLike, metadata: dict | None = None,
                 compression: CompressionType = CompressionType.ZSTD,
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_period: float = DEFAULT_FLUSH_PERIOD):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = _WriteThroughFile(self.path)
        # a file-like object (write, tell, flush), not one of the types mcap's hints name
        self._writer = McapWriter(self._file,  # type: ignore[arg-type]
                                  compression=compression,
                                  chunk_size=int(chunk_size))
        self._flush_period = float(flush_period)
        self._chunk_opened: float | None = None
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._pending: dict[str, tuple[str, QoSProfile]] = {}   # declared, no message yet
        self._encoders: dict[str, Callable[[dict], bytes]] = {}
        self._type_hashes: dict[str, str] = {}
        self._topics: dict[str, dict] = {}      # per channel: type, qos, hash, count
        self._time_range: list[int] = []        # [first, last] log time
        self._sequence = 0
        self._closed = False
        self.checkpoints = 0
        try:
            self._writer.start(profile="ros2", library="erm_planner mcap writer")
            if metadata:
                self._writer.add_metadata("erm_planner",
                                          {k: str(v) for k, v in metadata.items()})
        except BaseException:
            self._file.close()
            raise

    @property
    def messages(self) -> int:
        return self._sequence

    def channel(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        """Declare ``topic``; its schema and channel records are written with its first
        message. (mcap 1.6.0's writer puts channel records inside the open chunk and
        drops a chunk without messages, records and all, while the summary still lists
        the channel: a channel registered without a message, e.g. the replays' topics
        when every replay fails, made the summary name channels the file never holds.)"""
        if topic not in self._channels and topic not in self._pending:
            self._pending[topic] = (type_name, qos)

    def _register(self, topic: str, type_name: str, qos: QoSProfile) -> int:
        full = _full(type_name)
        if full not in self._schemas:
            self._schemas[full] = self._writer.register_schema(
                name=full, encoding=SchemaEncoding.ROS2,
                data=message_definition(full).encode())
        if full not in self._type_hashes:
            self._type_hashes[full] = type_description_hash(full)
        type_hash = self._type_hashes[full]
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=MessageEncoding.CDR, schema_id=self._schemas[full],
            metadata={"offered_qos_profiles": qos_metadata(qos),
                      "topic_type_hash": type_hash})
        self._channels[topic] = (channel_id, full)
        self._topics[topic] = {"type": full, "qos": qos, "type_hash": type_hash, "count": 0}
        return channel_id

    def write(self, topic: str, msg, log_time_ns: int, publish_time_ns: int | None = None):
        """Write ``msg`` (an rclpy message, or a dict for a builtin-definition type)."""
        if topic not in self._channels:
            self._register(topic, *self._pending.pop(topic))
        channel_id, full = self._channels[topic]
        if isinstance(msg, dict) or full.startswith(EXACT_ENCODING_PREFIX):
            data = self._encode_dynamic(full, msg)
        else:
            data = serialize_message(msg)
        self._sequence += 1
        self._topics[topic]["count"] += 1
        t = int(log_time_ns)
        self._time_range = [min(self._time_range[0], t), max(self._time_range[1], t)] \
            if self._time_range else [t, t]
        now = time.monotonic()
        if self._chunk_opened is None:
            self._chunk_opened = now
        self._writer.add_message(channel_id=channel_id, log_time=int(log_time_ns),
                                 publish_time=int(publish_time_ns if publish_time_ns is not None
                                                  else log_time_ns),
                                 data=data, sequence=self._sequence)
        if self._flush_period >= 0 and now - self._chunk_opened >= self._flush_period:
            self.checkpoint()

    def checkpoint(self):
        """Close the open chunk now: everything written so far survives a crash."""
        self._writer.flush()
        self._chunk_opened = None
        self.checkpoints += 1

    def _encode_dynamic(self, full: str, msg: dict) -> bytes:
        encoder = self._encoders.get(full)
        if encoder is None:
            from mcap_ros2._dynamic import serialize_dynamic
            encoder = serialize_dynamic(full, message_definition(full))[full]
            self._encoders[full] = encoder
        return encoder(msg)

    def close(self, status: str = "complete", **info) -> Path:
        """Finish the file: summary, indexes, a ``recording`` metadata record, fsync."""
        if self._closed:
            return self.path
        self._closed = True
        try:
            self._writer.add_metadata("recording", {"status": status,
                                                    "messages": str(self._sequence),
                                                    **{k: str(v) for k, v in info.items()}})
            self._writer.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(
                self.bag_metadata(), sort_keys=False)})
            self._writer.finish()
            self._file.fsync()
        finally:
            self._file.close()
        return self.path

    def bag_metadata(self) -> dict:
        """The rosbag2 bag metadata of what was written (rosbag2_storage's BagMetadata,
        version 9, as its YAML encoding has it: the ``rosbag2`` metadata record's
        ``serialized_metadata``, and metadata.yaml's ``rosbag2_bagfile_information``)."""
        start, end = self._time_range or [0, 0]
        topics = [{"topic_metadata": {"name": topic, "type": t["type"],
                                      "serialization_format": MessageEncoding.CDR,
                                      "offered_qos_profiles": yaml.safe_load(
                                          qos_metadata(t["qos"])),
                                      "type_description_hash": t["type_hash"]},
                   "message_count": t["count"]} for topic, t in self._topics.items()]
        return bag_metadata_dict([self.path.name], start, end, self._sequence, topics)

    def abort(self):
        """Stop writing (after a write error): the file stays as far as it got, readable
        up to its last closed chunk."""
        self._closed = True
        self._file.close()


BAG_METADATA_VERSION = 9     # rosbag2 Jazzy


def bag_metadata_dict(files: list[str], start: int, end: int, count: int,
                      topics: list[dict]) -> dict:
    """rosbag2 Jazzy's BagMetadata as a dict (its YAML encoding), for one storage file."""
    duration = max(0, end - start) if count else 0
    start = start if count else 0
    return {
        "version": BAG_METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": topics,
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": list(files),
        "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count}
                  for name in files],
        "custom_data": {},
        "ros_distro": "jazzy",
    }


def recover_messages(path: str | os.PathLike):
    """(schema, channel, message) for every message of an MCAP file, complete or not.

    Reads the file front to back with ``mcap``'s StreamReader, which needs no summary
    or index, and stops quietly at a torn end (a file whose writer was killed):
    every message of every complete chunk is returned. Raises McapError only when the
    file does not start as an MCAP file.
    """
    schemas: dict = {}
    channels: dict = {}
    with open(path, "rb") as f:
        reader = StreamReader(f, record_size_limit=1 << 30)
        records = reader.records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except InvalidMagic:
                if not schemas and not channels:
                    raise
                return                # the end magic of a file cut after its footer
            except (EndOfFile, McapError, struct.error, ValueError, EOFError):
                return                # the torn end of an unfinished file
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                yield (schemas.get(channel.schema_id) if channel else None), channel, record


def read_messages(path: str | os.PathLike, msg_type, schema_name: str | None = None):
    """(topic, log_time_ns, message) for every message of ``msg_type`` in an MCAP file,
    deserialized with rclpy (the type must be installed).

    A complete file is read through its index in log-time order; a file without a
    readable summary (its writer was killed) is read front to back with
    :func:`recover_messages`, in file order.
    """
    module = msg_type.__module__.split(".")
    wanted = schema_name or f"{module[0]}/msg/{msg_type.__name__}"
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            if reader.get_summary() is not None:
                found = [(channel.topic, message.log_time, message.data)
                         for schema, channel, message in reader.iter_messages(
                             log_time_order=True)
                         if schema is not None and schema.name == wanted]
            else:
                found = None
    except (McapError, struct.error, ValueError, EOFError):
        found = None
    if found is None:
        found = [(channel.topic, message.log_time, message.data)
                 for schema, channel, message in recover_messages(path)
                 if schema is not None and schema.name == wanted]
    for topic, log_time, data in found:
        yield topic, log_time, deserialize_message(data, msg_type)


def now_ns() -> int:
    return time.time_ns()
