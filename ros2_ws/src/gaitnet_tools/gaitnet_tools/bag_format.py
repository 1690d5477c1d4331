"""rosbag2-compatible MCAP bags: writer, reader, schemas and metadata (no rosbag2 needed).

The layout is the one the rosbag2 MCAP storage plugin of ROS 2 Jazzy writes:

- a bag folder `NAME/` holding `NAME_0.mcap` and `metadata.yaml` (BagMetadata version 9);
- MCAP header profile `ros2`; one schema per type, encoding `ros2msg`, named `pkg/msg/Type`,
  data = the type's .msg text, then for every dependency (recursively, each once) a line of
  80 `=`, `MSG: pkg/Type` and that type's .msg text, read from the installed share/ folders;
- one channel per topic, message encoding `cdr`, metadata `offered_qos_profiles` (the YAML
  string rosbag2 writes) and `topic_type_hash` (`RIHS01_...` from share/<pkg>/msg/<T>.json);
- message data = the CDR bytes as rclpy serialized them (4-byte encapsulation header included);
- zstd chunks of 64 KiB, flushed at least every 0.25 s so that a crash loses little;
- a `rosbag2` metadata record (key `serialized_metadata`) at open and at close, and a summary
  with a Statistics record, chunk and message indexes.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
import heapq
import json
import os
from pathlib import Path
import time
from typing import Any, BinaryIO

import mcap
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Schema, Statistics
from mcap.stream_reader import StreamReader, get_chunk_data_stream
from mcap.writer import CompressionType, Writer
import yaml

BAG_VERSION = 9  # rosbag2_storage BagMetadata::version in Jazzy
STORAGE_ID = 'mcap'
ROS_DISTRO = 'jazzy'
MCAP_MAGIC = b'\x89MCAP0\r\n'
DELIMITER = '=' * 80
CHUNK_SIZE = 64 * 1024
FLUSH_PERIOD_S = 0.25
LIBRARY = f'gaitnet_tools-bag/0.1.0; mcap/{mcap.__version__}'

PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
INFINITE_NS = 9223372036854775807  # RMW_DURATION_INFINITE: sec 9223372036, nsec 854775807


class BagError(Exception):
    """A bag that cannot be opened, written or played: printed without traceback, exit `code`."""

    def __init__(self, message: str, code: int = 2) -> None:
        super().__init__(message)
        self.code = code


# ------------------------------------------------------------------------ definitions
def normalize_type(type_name: str) -> tuple[str, str]:
    """'pkg/msg/Type' or 'pkg/Type' -> ('pkg', 'Type'); BagError for anything else."""
    parts = type_name.strip('/').split('/')
    if len(parts) == 3 and parts[1] == 'msg' and parts[0] and parts[2]:
        return parts[0], parts[2]
    if len(parts) == 2 and all(parts):
        return parts[0], parts[1]
    raise BagError(f"Invalid message type name '{type_name}' (expected pkg/msg/Type)")


def _share(pkg: str) -> Path:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(pkg))
    except PackageNotFoundError:
        raise BagError(f"Unknown message type '{pkg}/msg/...': package '{pkg}' is not "
                       'installed (source the workspace that provides it)') from None


def _msg_file(pkg: str, name: str) -> Path:
    path = _share(pkg) / 'msg' / f'{name}.msg'
    if not path.is_file():
        raise BagError(f"Unknown message type '{pkg}/msg/{name}': no {path}")
    return path


def _dependencies(text: str, pkg: str) -> list[tuple[str, str]]:
    """The (pkg, Type) of every non-primitive field of a .msg text, in field order."""
    deps = []
    for line in text.splitlines():
        tokens = line.split('#', 1)[0].split()
        if len(tokens) < 2:
            continue
        base = tokens[0].split('[', 1)[0].split('<', 1)[0]
        if base in PRIMITIVES:
            continue
        parts = base.split('/')
        deps.append((parts[0], parts[-1]) if len(parts) > 1 else (pkg, base))
    return deps


def message_definition(type_name: str) -> str:
    """The `ros2msg` schema text of a type: its .msg, then every dependency once (rosbag2)."""
    pkg, name = normalize_type(type_name)
    top = _msg_file(pkg, name).read_text()
    sections = [top if top.endswith('\n') else top + '\n']
    seen = {(pkg, name)}
    stack = list(reversed(_dependencies(top, pkg)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        text = _msg_file(*dep).read_text()
        text = text if text.endswith('\n') else text + '\n'
        sections.append(f'{DELIMITER}\nMSG: {dep[0]}/{dep[1]}\n{text}')
        stack.extend(reversed(_dependencies(text, dep[0])))
    return ''.join(sections)


def type_hash(type_name: str) -> str:
    """The RIHS01 type hash from share/<pkg>/msg/<Type>.json, or '' if there is none."""
    pkg, name = normalize_type(type_name)
    path = _share(pkg) / 'msg' / f'{name}.json'
    try:
        hashes = json.loads(path.read_text())['type_hashes']
    except (OSError, ValueError, KeyError):
        return ''
    full = f'{pkg}/msg/{name}'
    return next((h['hash_string'] for h in hashes if h.get('type_name') == full), '')


# -------------------------------------------------------------------------------- QoS
def _duration(ns: int) -> dict[str, int]:
    sec, nsec = divmod(min(int(ns), INFINITE_NS), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def qos_to_dict(qos: Any) -> dict[str, Any]:
    """An rclpy QoSProfile as one entry of rosbag2's v9 `offered_qos_profiles`."""
    return {
        'history': qos.history.name.lower(),
        'depth': int(qos.depth),
        'reliability': qos.reliability.name.lower(),
        'durability': qos.durability.name.lower(),
        'deadline': _duration(qos.deadline.nanoseconds),
        'lifespan': _duration(qos.lifespan.nanoseconds),
        'liveliness': qos.liveliness.name.lower(),
        'liveliness_lease_duration': _duration(qos.liveliness_lease_duration.nanoseconds),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def default_qos_dict() -> dict[str, Any]:
    """rclpy's default publisher QoS (reliable, volatile, keep last 10) as a dict."""
    from rclpy.qos import QoSProfile

    return qos_to_dict(QoSProfile(depth=10))


def qos_yaml(profiles: Sequence[dict[str, Any]]) -> str:
    """The offered_qos_profiles string of an MCAP channel (a YAML sequence, as rosbag2)."""
    if not profiles:
        return ''
    return yaml.safe_dump(list(profiles), sort_keys=False, default_flow_style=False).rstrip('\n')


def parse_qos(value: str | list[Any] | None) -> list[dict[str, Any]]:
    """offered_qos_profiles (string or list, int or string enums) -> list of dicts."""
    if not value:
        return []
    try:
        items = yaml.safe_load(value) if isinstance(value, str) else value
    except yaml.YAMLError as exc:
        raise BagError(f'Invalid offered_qos_profiles: {exc}') from None
    return [dict(i) for i in items or [] if isinstance(i, dict)]


_INT_ENUMS = {  # rmw enum values used by metadata version <= 8
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                    4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                   4: 'best_available'},
}


def _policy(entry: dict[str, Any], key: str) -> str:
    value = entry.get(key, 'unknown')
    if isinstance(value, int):
        return _INT_ENUMS[key].get(value, 'unknown')
    return str(value).lower()


def playback_qos(profiles: Sequence[dict[str, Any]], default_depth: int = 10) -> Any:
    """The QoS a player offers for recorded publishers (rosbag2's adaptation).

    Best effort only if every recorded publisher was (a mixed recording offers reliable, as
    rosbag2's default does), transient local only if every one was; keep last with the
    largest recorded depth (at least `default_depth`).
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    depth = max([default_depth] + [int(p.get('depth', 0) or 0) for p in profiles])
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth)
    reliable = [_policy(p, 'reliability') for p in profiles]
    durable = [_policy(p, 'durability') for p in profiles]
    qos.reliability = ReliabilityPolicy.BEST_EFFORT \
        if profiles and all(r == 'best_effort' for r in reliable) else ReliabilityPolicy.RELIABLE
    qos.durability = DurabilityPolicy.TRANSIENT_LOCAL \
        if profiles and all(d == 'transient_local' for d in durable) \
        else DurabilityPolicy.VOLATILE
    return qos


_OVERRIDE_ENUMS = ('history', 'reliability', 'durability', 'liveliness')  # by short name
_OVERRIDE_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
_MAX_DEPTH = 2**31 - 1  # rmw's depth is a size_t, rclpy's binding takes a C int


def qos_overrides(path: str | os.PathLike) -> dict[str, Any]:
    """Topic -> rclpy QoSProfile from a `--qos-profile-overrides-path` file (rosbag2's schema).

    A mapping of topic names (matched exactly, as rosbag2 does: `/gaitnet/robot_state`) to
    policies: history, depth, reliability, durability, liveliness (short names), deadline,
    lifespan, liveliness_lease_duration ({sec, nsec}, both given) and
    avoid_ros_namespace_conventions. As in ros2bag, a profile is built by rclpy from what is
    given: it needs a history or a depth, and keep_last needs a depth; the policies left out
    take rclpy's defaults (reliable, volatile). Raises BagError naming what is wrong.
    """
    from rclpy.duration import Duration
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        InvalidQoSProfileException,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )

    enums = dict(zip(_OVERRIDE_ENUMS, (HistoryPolicy, ReliabilityPolicy, DurabilityPolicy,
                                       LivelinessPolicy)))
    # rclpy's short names (those of `ros2 topic pub --help`), less 'unknown' (not a setting)
    names = {k: [n for n in e.short_keys() if n != 'unknown'] for k, e in enums.items()}
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise BagError(f'Cannot read QoS overrides {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' (line {mark.line + 1})' if mark is not None else ''
        problem = getattr(exc, 'problem', None) or type(exc).__name__
        raise BagError(f'QoS overrides {path} is not YAML{where}: {problem}') from None
    if not isinstance(doc, dict):
        raise BagError(f'QoS overrides {path}: expected a mapping of topic names to policies, '
                       f'got {type(doc).__name__}')
    out: dict[str, Any] = {}
    for topic, policies in doc.items():
        where = f'QoS overrides {path}, topic {topic!r}'
        if not isinstance(topic, str) or not topic:
            raise BagError(f'{where}: a topic name must be a non-empty string')
        if not isinstance(policies, dict):
            raise BagError(f'{where}: expected a mapping of policies')
        kwargs: dict[str, Any] = {}
        for key, value in policies.items():
            if key in enums:
                name = str(value).lower()
                if name not in names[key]:
                    raise BagError(f'{where}: {key} {value!r} is not one of '
                                   f'{", ".join(names[key])}')
                kwargs[key] = enums[key].get_from_short_key(name)
            elif key == 'depth':
                if isinstance(value, bool) or not isinstance(value, int) \
                        or not 0 <= value <= _MAX_DEPTH:
                    raise BagError(f'{where}: depth {value!r} is not a count from 0 to '
                                   f'{_MAX_DEPTH}')
                kwargs[key] = value
            elif key in _OVERRIDE_DURATIONS:
                if not (isinstance(value, dict) and set(value) == {'sec', 'nsec'}
                        and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0
                                for v in value.values())):
                    raise BagError(f'{where}: {key} needs both sec and nsec, integers >= 0')
                try:
                    kwargs[key] = Duration(seconds=value['sec'], nanoseconds=value['nsec'])
                except OverflowError:
                    raise BagError(f'{where}: {key} {value} is too long for a ROS '
                                   'duration') from None
            elif key == 'avoid_ros_namespace_conventions':
                if not isinstance(value, bool):
                    raise BagError(f'{where}: {key} {value!r} is not true or false')
                kwargs[key] = value
            else:
                raise BagError(f'{where}: unknown policy {key!r}')
        if kwargs.get('depth') == 0 and kwargs.get('history') != HistoryPolicy.KEEP_ALL:
            raise BagError(f'{where}: depth 0 with keep_last would store nothing')
        try:
            out[topic] = QoSProfile(**kwargs)
        except InvalidQoSProfileException as exc:
            raise BagError(f'{where}: {exc.args[-1]}') from None
    return out


# --------------------------------------------------------------------------- metadata
@dataclass
class TopicInfo:
    """One topic of a bag (a rosbag2 TopicMetadata with its message count)."""

    name: str
    type: str
    serialization_format: str = 'cdr'
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ''
    message_count: int = 0


def metadata_dict(topics: Iterable[TopicInfo], files: Sequence[tuple[str, int, int, int]],
                  ) -> dict[str, Any]:
    """A rosbag2 v9 `rosbag2_bagfile_information` mapping.

    files: (relative path, start ns, duration ns, message count) per storage file.
    """
    topics = list(topics)
    count = sum(t.message_count for t in topics)
    starts = [f[1] for f in files if f[3]]
    ends = [f[1] + f[2] for f in files if f[3]]
    start = min(starts) if starts else 0
    duration = max(ends) - start if ends else 0
    return {
        'version': BAG_VERSION,
        'storage_identifier': STORAGE_ID,
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.type,
                                'serialization_format': t.serialization_format,
                                'offered_qos_profiles': t.offered_qos_profiles,
                                'type_description_hash': t.type_description_hash},
             'message_count': t.message_count}
            for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f[0] for f in files],
        'files': [{'path': f[0], 'starting_time': {'nanoseconds_since_epoch': f[1]},
                   'duration': {'nanoseconds': f[2]}, 'message_count': f[3]} for f in files],
        'custom_data': None,
        'ros_distro': ROS_DISTRO,
    }


def dump_yaml(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, width=1 << 20)


def write_metadata_yaml(folder: Path, info: dict[str, Any]) -> Path:
    """Write folder/metadata.yaml atomically (temporary file, then rename)."""
    path = folder / 'metadata.yaml'
    tmp = folder / '.metadata.yaml.tmp'
    tmp.write_text(dump_yaml({'rosbag2_bagfile_information': info}))
    os.replace(tmp, path)
    return path


# ------------------------------------------------------------------------------ writer
class BagWriter:
    """Writes one rosbag2-compatible bag folder (`uri/` with `uri.name`_0.mcap).

    Not thread-safe: call every method from one thread (the recorder's executor thread).
    """

    def __init__(self, uri: str | Path, chunk_size: int = CHUNK_SIZE,
                 flush_period_s: float = FLUSH_PERIOD_S) -> None:
        self.uri = Path(uri)
        if self.uri.exists():
            raise BagError(f"Output folder '{self.uri}' already exists.")
        self.uri.mkdir(parents=True)
        self.path = self.uri / f'{self.uri.name}_0.mcap'
        self._chunk_size = chunk_size
        self._flush_period = flush_period_s
        self._definitions: dict[str, str] = {}
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, tuple[int, TopicInfo]] = {}
        self.closed = False
        self._file: BinaryIO = open(self.path, 'xb')
        self._start_file()

    def _start_file(self) -> None:
        self._mcap = Writer(self._file, chunk_size=self._chunk_size,
                            compression=CompressionType.ZSTD)
        self._mcap.start(profile='ros2', library=LIBRARY)
        self._last_flush = time.monotonic()
        self._dirty = False
        self._first_ns: int | None = None
        self._last_ns: int | None = None
        self._mcap.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(self._metadata())})
        self.flush()

    def restart(self) -> None:
        """Drop every message written so far: the file starts again with the same topics."""
        self._file.close()
        self._file = open(self.path, 'wb')
        topics, self._topics, self._schemas = self.topics, {}, {}
        self._start_file()
        for t in topics:
            self.add_topic(t.name, t.type, t.offered_qos_profiles, self._definitions[t.type],
                           t.type_description_hash)

    @property
    def topics(self) -> list[TopicInfo]:
        return [info for _, info in self._topics.values()]

    def add_topic(self, name: str, type_name: str,
                  offered_qos_profiles: Sequence[dict[str, Any]] = (),
                  definition: str | None = None, type_description_hash: str | None = None,
                  ) -> int:
        """Register a topic (once); returns its channel id.

        Definition and hash default to the installed ones (share/); no QoS given means rclpy's
        default publisher profile (rosbag2 rejects an empty offered_qos_profiles).
        """
        if name in self._topics:
            return self._topics[name][0]
        pkg, short = normalize_type(type_name)
        full = f'{pkg}/msg/{short}'
        if full not in self._schemas:
            text = message_definition(full) if definition is None else definition
            self._definitions[full] = text
            self._schemas[full] = self._mcap.register_schema(
                name=full, encoding='ros2msg', data=text.encode())
        digest = type_hash(full) if type_description_hash is None else type_description_hash
        profiles = list(offered_qos_profiles) or [default_qos_dict()]
        info = TopicInfo(name, full, 'cdr', profiles, digest)
        channel = self._mcap.register_channel(
            topic=name, message_encoding='cdr', schema_id=self._schemas[full],
            metadata={'offered_qos_profiles': qos_yaml(info.offered_qos_profiles),
                      'topic_type_hash': digest})
        self._topics[name] = (channel, info)
        return channel

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message of a registered topic."""
        channel, info = self._topics[topic]
        self._mcap.add_message(channel_id=channel, log_time=log_time_ns, data=data,
                               publish_time=log_time_ns if publish_time_ns is None
                               else publish_time_ns, sequence=0)
        info.message_count += 1
        self._first_ns = log_time_ns if self._first_ns is None else min(self._first_ns,
                                                                        log_time_ns)
        self._last_ns = log_time_ns if self._last_ns is None else max(self._last_ns, log_time_ns)
        self._dirty = True
        if time.monotonic() - self._last_flush >= self._flush_period:
            self.flush()

    def flush_if_due(self) -> None:
        """Close the open chunk if it is older than the flush period (call from a timer)."""
        if self._dirty and time.monotonic() - self._last_flush >= self._flush_period:
            self.flush()

    def flush(self) -> None:
        """Write the open chunk and flush the file: a crash after this loses nothing before."""
        self._mcap.flush()
        self._last_flush = time.monotonic()
        self._dirty = False

    def _metadata(self) -> dict[str, Any]:
        count = sum(t.message_count for t in self.topics)
        start = self._first_ns or 0
        duration = (self._last_ns - start) if self._last_ns is not None else 0
        return metadata_dict(self.topics, [(self.path.name, start, duration, count)])

    def close(self) -> dict[str, Any]:
        """Finish the MCAP (summary, statistics, indexes) and write metadata.yaml."""
        if self.closed:
            return self._metadata()
        self.closed = True
        info = self._metadata()
        self._mcap.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(info)})
        self._mcap.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        write_metadata_yaml(self.uri, info)
        return info


# ------------------------------------------------------------------------------ reader
def resolve_bag(path: str | Path) -> tuple[Path, list[Path], dict[str, Any] | None]:
    """A bag folder or .mcap file -> (folder, storage files, metadata.yaml mapping or None).

    Raises BagError (exit 2) for a missing path, a folder without bag files, or a non-MCAP file.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"Bag path '{path}' does not exist")
    metadata = None
    if path.is_dir():
        meta_path = path / 'metadata.yaml'
        if meta_path.is_file():
            try:
                metadata = yaml.safe_load(meta_path.read_text())['rosbag2_bagfile_information']
                names = [Path(p).name for p in metadata['relative_file_paths']]
            except (yaml.YAMLError, KeyError, TypeError) as exc:
                raise BagError(f"'{meta_path}' is not a rosbag2 metadata file: {exc}") from None
            if metadata.get('storage_identifier') != STORAGE_ID:
                raise BagError(f"Unsupported storage '{metadata.get('storage_identifier')}' in "
                               f"'{meta_path}' (only mcap is supported)")
            files = [path / n for n in names]
            missing = [str(f) for f in files if not f.is_file()]
            if missing:
                raise BagError(f'Bag files listed in {meta_path} are missing: {missing}')
        else:
            files = sorted(path.glob('*.mcap'))
            if not files:
                raise BagError(f"No storage could be initialized from '{path}': no metadata.yaml "
                               'and no .mcap file in it')
        folder = path
    else:
        folder, files = path.parent, [path]
    for f in files:
        with open(f, 'rb') as stream:
            if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise BagError(f"'{f}' is not an MCAP file (bad magic)")
    return folder, files, metadata


@dataclass
class RawMessage:
    """One message as stored: topic, type, log/publish time (ns) and CDR bytes."""

    topic: str
    type: str
    log_time: int
    publish_time: int
    data: bytes


class BagReader:
    """Reads a rosbag2 MCAP bag (folder or single .mcap) through its summary and indexes."""

    def __init__(self, path: str | Path) -> None:
        self.folder, self.files, self.metadata = resolve_bag(path)
        self.topics: dict[str, TopicInfo] = {}
        self.start_ns = 0
        self.end_ns = 0
        self.message_count = 0
        self._schemas: dict[int, dict[int, Schema]] = {}
        self._channels: dict[int, dict[int, Channel]] = {}
        starts, ends = [], []
        for index, f in enumerate(self.files):
            schemas, channels, stats = self._summary(f)
            self._schemas[index], self._channels[index] = schemas, channels
            for cid, channel in channels.items():
                schema = schemas.get(channel.schema_id)
                if schema is None:
                    raise BagError(f"Could not find schema for topic '{channel.topic}' in '{f}'")
                topic = self.topics.setdefault(channel.topic, TopicInfo(
                    channel.topic, schema.name, channel.message_encoding,
                    parse_qos(channel.metadata.get('offered_qos_profiles')),
                    channel.metadata.get('topic_type_hash', '')))
                topic.message_count += stats.channel_message_counts.get(cid, 0)
            self.message_count += stats.message_count
            if stats.message_count:
                starts.append(stats.message_start_time)
                ends.append(stats.message_end_time)
        if starts:
            self.start_ns, self.end_ns = min(starts), max(ends)

    @staticmethod
    def _summary(path: Path) -> tuple[dict[int, Schema], dict[int, Channel], Statistics]:
        try:
            with open(path, 'rb') as stream:
                summary = make_reader(stream).get_summary()
        except (McapError, OSError, ValueError, EOFError) as exc:
            summary, error = None, exc
        else:
            error = None
        if summary is None or summary.statistics is None:
            reason = f' ({error})' if error else ''
            raise BagError(f"'{path}' has no summary{reason}: the recorder did not finish (was it "
                           f"killed?). Recover it with: ros2 bag reindex {path.parent}")
        return summary.schemas, summary.channels, summary.statistics

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns

    @property
    def size_bytes(self) -> int:
        return sum(f.stat().st_size for f in self.files)

    @property
    def ros_distro(self) -> str:
        return (self.metadata or {}).get('ros_distro') or ROS_DISTRO

    def schema(self, topic: str) -> Schema:
        """The MCAP Schema record of a topic (name, encoding, definition bytes)."""
        for index, channels in self._channels.items():
            for channel in channels.values():
                if channel.topic == topic:
                    return self._schemas[index][channel.schema_id]
        raise KeyError(topic)

    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[RawMessage]:
        """Messages in log-time order, optionally for some topics, with start <= t < end."""
        wanted = None if topics is None else list(topics)
        iterators = [self._file_messages(i, wanted, start_ns, end_ns)
                     for i in range(len(self.files))]
        if len(iterators) == 1:
            yield from iterators[0]
        else:
            yield from heapq.merge(*iterators, key=lambda m: m.log_time)

    def _file_messages(self, index: int, topics: list[str] | None, start_ns: int | None,
                       end_ns: int | None) -> Iterator[RawMessage]:
        path = self.files[index]
        with open(path, 'rb') as stream:
            reader = make_reader(stream)
            messages = reader.iter_messages(topics=topics, starting_at=start_ns,
                                            ending_before=end_ns, log_time_order=True)
            while True:
                try:
                    schema, channel, message = next(messages)
                except StopIteration:
                    return
                except Exception as exc:  # zstd, CRC, truncated records: a corrupt file
                    raise BagError(f"'{path}': corrupt data near byte offset {stream.tell()} "
                                   f'({type(exc).__name__}: {exc}); `ros2 bag info {path}` '
                                   'lists the corrupt chunks') from None
                yield RawMessage(channel.topic, schema.name if schema else '',
                                 message.log_time, message.publish_time, message.data)

    def corrupt_chunks(self) -> list[str]:
        """Every chunk that does not decompress or fails its CRC: 'file: offset N: why'."""
        problems = []
        for path in self.files:
            with open(path, 'rb') as stream:
                summary = make_reader(stream).get_summary()
                for index in summary.chunk_indexes if summary else []:
                    offset = index.chunk_start_offset
                    try:
                        stream.seek(offset)
                        reader = StreamReader(stream, skip_magic=True, emit_chunks=True)
                        record = next(reader.records)
                        if not isinstance(record, Chunk):
                            raise ValueError(f'a {type(record).__name__} record, not a chunk')
                        get_chunk_data_stream(record, validate_crc=True)
                    except Exception as exc:  # any failure is a corrupt chunk
                        problems.append(f'{path}: chunk at byte offset {offset}: '
                                        f'{type(exc).__name__}: {exc}')
        return problems
