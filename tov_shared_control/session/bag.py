"""rosbag2 bags with MCAP storage: write serialized messages, read them back, session summaries.

Layout of a bag directory (what ``ros2 bag record -s mcap`` writes, version 9)::

    <bag>/metadata.yaml          written when the bag is closed
    <bag>/<name>_0.mcap          profile ``ros2``; schemas ``ros2msg`` (message definition text);
                                 messages ``cdr``; channel metadata ``offered_qos_profiles``
                                 (YAML) and ``topic_type_hash`` (RIHS01)
    <bag>/summary.json           the session summary (:data:`SUMMARY_KEYS`), written by tov_session

:class:`BagWriter` finishes an MCAP chunk at every :meth:`BagWriter.flush` (the recorder calls
it at least once a second) and pushes it to the operating system, so a writer that is killed
loses at most the chunk in progress. :func:`read_messages` reads a finalised bag, and also a
bag whose writer was killed (no ``metadata.yaml``, MCAP without summary or cut mid-record): it
then yields every complete chunk and warns once (:class:`IncompleteBagWarning`).

Readable by ``rosbags.rosbag2.Reader``, by ``mcap`` + ``mcap_ros2`` and by Foxglove.
"""
from __future__ import annotations

import importlib
import json
import struct
import warnings
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Iterator

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from ..contract import RECORDED_TYPES, TOPICS

METADATA_FILE = "metadata.yaml"
SUMMARY_FILE = "summary.json"
BAG_VERSION = 9
MCAP_MAGIC = b"\x89MCAP0\r\n"


def node_status(message: Any, node: str) -> Any | None:
    """The DiagnosticStatus of ``node`` (its hardware_id) in a DiagnosticArray, or None."""
    return next((status for status in message.status if status.hardware_id == node), None)


# summary.json: one JSON object with exactly these keys.
#   trajectory, operator, guidance: the session's options (str, str, "on"|"off")
#   duration_s: recorded duration (s); H_start, H_end: first and last /tov/cost (null if none)
#   joint_velocity_integral: ∫|dq/ds| ds of the final grasp (null if unknown)
#   final_grasp: {"position": [x, y, z], "orientation": [x, y, z, w]} = oTg at the end (or null)
#   exit_code: the session's exit code; failed_node: name of the node that died, or null
#   end_reason: duration | settled | stopped | node_died | startup_failed (null if unknown)
#   released_s, ended_s: when the operator and cue were released and when the run phase ended,
#     in s since the bag's first message (null if never reached); samples outside this window
#     are start-up hold and shutdown, not the trial
#   bag: the bag directory
SUMMARY_KEYS: tuple[str, ...] = (
    "trajectory", "operator", "guidance", "duration_s", "H_start", "H_end",
    "joint_velocity_integral", "final_grasp", "exit_code", "failed_node",
    "end_reason", "released_s", "ended_s", "bag",
)
OPTIONAL_SUMMARY_KEYS: tuple[str, ...] = ("end_reason", "released_s", "ended_s")
"""Keys a summary written before they existed may lack (read as ``None``). ``released_s``: when
the session released the operator and the cue, in seconds since the bag's first message."""


class IncompleteBagWarning(UserWarning):
    """The bag's writer did not finish it (killed): only its complete chunks are read."""


# -- message types ----------------------------------------------------------------------------
@lru_cache(maxsize=None)
def message_class(type_name: str) -> type:
    """The rclpy message class of ``pkg/msg/Name``."""
    try:
        package, kind, name = type_name.split("/")
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ValueError, ImportError, AttributeError) as error:
        raise ValueError(f"unknown message type {type_name!r}") from error


@lru_cache(maxsize=1)
def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def message_definition(type_name: str) -> tuple[str, str]:
    """(``ros2msg`` definition text with its dependencies, RIHS01 type hash) of a type."""
    store = _typestore()
    if type_name not in store.types:
        raise ValueError(f"no message definition for {type_name!r}")
    text, _ = store.generate_msgdef(type_name, ros_version=2)
    return text, store.hash_rihs01(type_name)


# -- QoS as rosbag2 writes it -------------------------------------------------------------------
@dataclass(frozen=True)
class QosProfile:
    """An offered QoS profile, in the words of rosbag2's metadata (version 9)."""

    reliability: str = "reliable"         # reliable | best_effort
    durability: str = "volatile"          # volatile | transient_local
    history: str = "keep_last"            # keep_last | keep_all
    depth: int = 10

    def to_dict(self) -> dict[str, Any]:
        never = {"sec": 9223372036, "nsec": 854775807}
        return {"history": self.history, "depth": self.depth, "reliability": self.reliability,
                "durability": self.durability, "deadline": dict(never), "lifespan": dict(never),
                "liveliness": "automatic", "liveliness_lease_duration": dict(never),
                "avoid_ros_namespace_conventions": False}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "QosProfile":
        def word(value: Any, default: str) -> str:
            # version 8 metadata stores enum values as integers (1 = reliable/transient_local)
            if isinstance(value, int):
                return {"reliability": ("reliable", "best_effort"),
                        "durability": ("transient_local", "volatile")}[default][0 if value == 1 else 1]
            return str(value)
        return cls(reliability=word(data.get("reliability", "reliable"), "reliability"),
                   durability=word(data.get("durability", "volatile"), "durability"),
                   history=str(data.get("history", "keep_last")), depth=int(data.get("depth", 10)))


def default_qos(topic: str) -> QosProfile:
    """What the contract's publisher of ``topic`` offers (rclpy's default for a topic outside it)."""
    spec = TOPICS.get(topic)
    if spec is None:
        return QosProfile()
    return QosProfile(reliability=spec.qos.reliability, durability=spec.qos.durability, depth=spec.qos.depth)


def _dump_qos(profiles: Iterable[QosProfile]) -> str:
    return yaml.safe_dump([p.to_dict() for p in profiles], default_flow_style=False, sort_keys=False).strip()


def _load_qos(text: str) -> list[QosProfile]:
    try:
        data = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    return [QosProfile.from_dict(d) for d in data or [] if isinstance(d, dict)]


# -- writing --------------------------------------------------------------------------------------
@dataclass
class _TopicEntry:
    channel_id: int
    type_name: str
    qos: list[QosProfile]
    type_hash: str
    count: int = 0


class BagWriter:
    """Writes serialized (CDR) messages into a new rosbag2/MCAP bag directory."""

    def __init__(self, bag_dir: str | Path, compression: str = "zstd", chunk_size: int = 4 * 1024 * 1024):
        self.path = Path(bag_dir)
        if self.path.exists() and any(self.path.iterdir()):
            raise FileExistsError(f"{self.path}: bag directory exists and is not empty")
        self.path.mkdir(parents=True, exist_ok=True)
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._file = open(self.mcap_path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size,
                              compression=CompressionType.ZSTD if compression == "zstd" else CompressionType.NONE)
        self._writer.start(profile="ros2", library="tov_shared_control")
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _TopicEntry] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        self._closed = False

    @property
    def topics(self) -> dict[str, str]:
        return {topic: entry.type_name for topic, entry in self._topics.items()}

    def add_topic(self, topic: str, type_name: str, qos: Iterable[QosProfile] = ()) -> None:
        """Register ``topic`` (once) with its type and the publishers' offered QoS profiles."""
        if topic in self._topics:
            return
        definition, type_hash = message_definition(type_name)
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg", data=definition.encode())
        profiles = list(qos) or [default_qos(topic)]
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": _dump_qos(profiles), "topic_type_hash": type_hash})
        self._topics[topic] = _TopicEntry(channel_id, type_name, profiles, type_hash)

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        """Append one serialized message received at ``t_ns`` (ns since the epoch)."""
        entry = self._topics[topic]
        self._writer.add_message(channel_id=entry.channel_id, log_time=t_ns, data=data,
                                 publish_time=t_ns, sequence=entry.count)
        entry.count += 1
        if self._start_ns is None or t_ns < self._start_ns:
            self._start_ns = t_ns
        self._end_ns = max(self._end_ns, t_ns)

    def flush(self) -> None:
        """Finish the chunk in progress and hand it to the OS (survives a SIGKILL of this process)."""
        if not self._closed:
            self._writer.flush()

    def close(self) -> None:
        """Write the MCAP summary and footer, then ``metadata.yaml``."""
        if self._closed:
            return
        self._closed = True
        self._writer.finish()
        self._file.close()
        write_metadata(self.path, self.mcap_path.name, self._start_ns or 0, self._end_ns,
                       {t: (e.type_name, e.count, e.qos, e.type_hash) for t, e in self._topics.items()})

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_metadata(bag_dir: Path, mcap_name: str, start_ns: int, end_ns: int,
                   topics: dict[str, tuple[str, int, list[QosProfile], str]]) -> None:
    """``metadata.yaml`` of a one-file MCAP bag, rosbag2 version 9."""
    duration = max(0, end_ns - start_ns)
    count = sum(t[1] for t in topics.values())
    info = {
        "version": BAG_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start_ns},
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": type_name, "serialization_format": "cdr",
                                "offered_qos_profiles": [p.to_dict() for p in qos],
                                "type_description_hash": type_hash},
             "message_count": n}
            for name, (type_name, n, qos, type_hash) in topics.items()],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [mcap_name],
        "files": [{"path": mcap_name, "starting_time": {"nanoseconds_since_epoch": start_ns},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": None,
        "ros_distro": "jazzy",
    }
    temporary = bag_dir / (METADATA_FILE + ".tmp")
    temporary.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
    temporary.replace(bag_dir / METADATA_FILE)


# -- reading --------------------------------------------------------------------------------------
@dataclass
class TopicInfo:
    type_name: str
    count: int
    qos: list[QosProfile] = field(default_factory=list)


@dataclass
class BagInfo:
    """What a bag holds. ``complete`` is false for a bag whose writer was killed."""

    path: Path
    topics: dict[str, TopicInfo]
    start_ns: int
    end_ns: int
    complete: bool
    problems: list[str]

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) * 1e-9


def _mcap_files(bag_dir: Path) -> list[Path]:
    if not bag_dir.is_dir():
        raise FileNotFoundError(f"{bag_dir}: no such bag directory")
    metadata = bag_dir / METADATA_FILE
    if metadata.is_file():
        try:
            info = yaml.safe_load(metadata.read_text())["rosbag2_bagfile_information"]
            files = [bag_dir / name for name in info["relative_file_paths"]]
            if all(f.is_file() for f in files):
                return files
        except (yaml.YAMLError, KeyError, TypeError):
            pass
    files = sorted(bag_dir.glob("*.mcap"))
    if not files:
        raise FileNotFoundError(f"{bag_dir}: no .mcap file in the bag directory")
    return files


def _is_finalised(path: Path) -> bool:
    size = path.stat().st_size
    if size < 2 * len(MCAP_MAGIC) + 30:
        return False
    with open(path, "rb") as stream:
        stream.seek(-len(MCAP_MAGIC), 2)
        return stream.read() == MCAP_MAGIC


def _problems(bag_dir: Path, files: list[Path]) -> list[str]:
    problems = []
    if not (bag_dir / METADATA_FILE).is_file():
        problems.append(f"no {METADATA_FILE}")
    problems += [f"{f.name} has no MCAP summary/footer (truncated)" for f in files if not _is_finalised(f)]
    return problems


_TRUNCATION_ERRORS = (McapError, EOFError, struct.error, ValueError, IndexError, KeyError)


def _iter_file(path: Path, topics: set[str] | None) -> Iterator[tuple[Schema | None, Channel, Message]]:
    if _is_finalised(path):
        with open(path, "rb") as stream:
            yield from make_reader(stream).iter_messages(topics=list(topics) if topics else None,
                                                         log_time_order=True)
        return
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    with open(path, "rb") as stream:
        records = StreamReader(stream, skip_magic=False, emit_chunks=False).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except _TRUNCATION_ERRORS:  # the record cut by the kill: everything before it is intact
                return
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is not None and (topics is None or channel.topic in topics):
                    yield schemas.get(channel.schema_id), channel, record


def _warn_incomplete(bag_dir: Path, problems: list[str]) -> None:
    warnings.warn(f"{bag_dir}: writer did not finish the bag ({'; '.join(problems)}); "
                  "reading the complete chunks only", IncompleteBagWarning, stacklevel=3)


def read_raw(bag_dir: str | Path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
    """``(topic, type_name, t_ns, cdr_bytes)`` of every message, in log-time order per file."""
    bag_dir = Path(bag_dir)
    files = _mcap_files(bag_dir)
    problems = _problems(bag_dir, files)
    if problems:
        _warn_incomplete(bag_dir, problems)
    wanted = set(topics) if topics is not None else None
    for path in files:
        for schema, channel, message in _iter_file(path, wanted):
            type_name = schema.name if schema is not None else RECORDED_TYPES.get(channel.topic, "")
            yield channel.topic, type_name, message.log_time, message.data


def read_messages(bag_dir: str | Path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, Any]]:
    """``(topic, t_ns, message)`` of every message, in time order.

    Messages are rclpy message objects, or rosbags' dataclasses (same field names) for a type
    with no Python package here (tf2_msgs). ``t_ns`` is the receive time (ns since the epoch).
    A bag whose writer was killed is read up to its last complete chunk, with one
    :class:`IncompleteBagWarning`.
    """
    from rclpy.serialization import deserialize_message

    for topic, type_name, t_ns, data in read_raw(bag_dir, topics):
        try:
            kind = message_class(type_name)
        except ValueError:
            yield topic, t_ns, _typestore().deserialize_cdr(data, type_name)
            continue
        yield topic, t_ns, deserialize_message(data, kind)


def bag_info(bag_dir: str | Path) -> BagInfo:
    """Topics (type, message count, offered QoS) and time span, scanning the bag if needed."""
    bag_dir = Path(bag_dir)
    files = _mcap_files(bag_dir)
    problems = _problems(bag_dir, files)
    topics: dict[str, TopicInfo] = {}
    start, end = None, 0
    for path in files:
        for schema, channel, message in _iter_file(path, None):
            info = topics.get(channel.topic)
            if info is None:
                type_name = schema.name if schema is not None else RECORDED_TYPES.get(channel.topic, "")
                info = topics[channel.topic] = TopicInfo(
                    type_name, 0, _load_qos(channel.metadata.get("offered_qos_profiles", "")))
            info.count += 1
            start = message.log_time if start is None else min(start, message.log_time)
            end = max(end, message.log_time)
    return BagInfo(bag_dir, topics, start or 0, end, not problems, problems)


# -- session summary ------------------------------------------------------------------------------
def write_summary(bag_dir: str | Path, summary: dict[str, Any]) -> Path:
    """Save ``summary`` (exactly :data:`SUMMARY_KEYS`) as ``<bag_dir>/summary.json``."""
    keys = set(summary)
    if keys != set(SUMMARY_KEYS):
        raise ValueError(f"summary: missing {sorted(set(SUMMARY_KEYS) - keys)}, "
                         f"unknown {sorted(keys - set(SUMMARY_KEYS))}")
    path = Path(bag_dir) / SUMMARY_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    ordered = {key: summary[key] for key in SUMMARY_KEYS}
    temporary = path.with_suffix(".json.tmp")
    temporary.write_text(json.dumps(ordered, indent=2, allow_nan=False) + "\n")
    temporary.replace(path)
    return path


def read_summary(bag_dir: str | Path) -> dict[str, Any]:
    """The session summary of a bag (``<bag_dir>/summary.json``), checked against the schema."""
    path = Path(bag_dir) / SUMMARY_FILE
    try:
        summary = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no session summary") from None
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: not JSON: {error}") from None
    for key in OPTIONAL_SUMMARY_KEYS:
        summary.setdefault(key, None)
    missing = [key for key in SUMMARY_KEYS if key not in summary]
    if missing:
        raise ValueError(f"{path}: missing key {missing[0]!r}")
    return summary
