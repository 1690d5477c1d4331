"""Read decoded messages from rosbag2 MCAP bags, by topic and time window (no ROS graph).

    from gaitnet_training import bagio
    summary = bagio.info('bags/sample_all_types')
    for m in bagio.read_messages('bags/sample_all_types', topics=['/gaitnet/heightmap'],
                                 start=0.5, end=1.5):
        m.t, m.msg.header.stamp.sec, list(m.msg.heights)

Decoding: mcap's indexed reader with the mcap_ros2 decoder, which builds the decoder from the
`ros2msg` schema stored in the bag. So a bag decodes without its message packages installed
(a training machine needs only `mcap` and `mcap-ros2-support`), and an old bag keeps decoding
after our .msg files change. Decoded messages are plain Python objects with the message's
field names (arrays are lists); `to_dict` turns one into nested dicts and lists. For the rclpy
message classes instead, deserialize `RawMessage.data` of `gaitnet_tools.bag_format.BagReader`
with `rclpy.serialization.deserialize_message` (needs the overlay).

Time: `log_time` is the recorder's time base (sim time when the graph ran on /clock, see
gaitnet_tools/bag_record.py); `start`/`end` are seconds from the bag's first message.
A bag whose recorder was killed has no index: `ros2 bag reindex DIR` first (the error says so).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gaitnet_tools.bag_format import BagError, BagReader
from mcap_ros2.decoder import DecoderFactory

__all__ = ['BagError', 'BagSummary', 'Message', 'info', 'read_messages', 'to_dict']


@dataclass(frozen=True)
class Message:
    """One decoded message."""

    topic: str
    type: str          # 'pkg/msg/Type'
    log_time: int      # ns, the recorder's time base
    publish_time: int  # ns, the publisher's (DDS source) time stamp
    t: float           # s since the bag's first message
    msg: Any           # decoded message (attributes named as the .msg fields)


@dataclass(frozen=True)
class BagSummary:
    """What `ros2 bag info` shows: time range, counts and types."""

    path: Path
    start_ns: int
    end_ns: int
    message_count: int
    topics: dict[str, tuple[str, int]]  # topic -> (type, message count)

    @property
    def duration(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9


def info(bag: str | Path) -> BagSummary:
    """Summary of a bag folder or .mcap file (BagError if it is missing or not a bag)."""
    reader = BagReader(bag)
    return BagSummary(Path(bag), reader.start_ns, reader.end_ns, reader.message_count,
                      {n: (t.type, t.message_count) for n, t in sorted(reader.topics.items())})


def read_messages(bag: str | Path, topics: Iterable[str] | None = None,
                  start: float | None = None, end: float | None = None) -> Iterator[Message]:
    """Decoded messages in log-time order.

    bag: a bag folder (with or without metadata.yaml) or a .mcap file.
    topics: only these topics (None: all). Unknown topics are simply absent.
    start, end: keep messages with start <= t < end, t in seconds from the first message.
    Raises BagError for a missing path, a non-bag file, an unindexed (crashed) bag, or a topic
    whose schema cannot be decoded.
    """
    reader = BagReader(bag)
    wanted = None if topics is None else [t if t.startswith('/') else '/' + t for t in topics]
    start_ns = None if start is None else reader.start_ns + int(round(start * 1e9))
    end_ns = None if end is None else reader.start_ns + int(round(end * 1e9))
    factory = DecoderFactory()
    decoders: dict[str, Any] = {}
    for raw in reader.messages(wanted, start_ns, end_ns):
        decode = decoders.get(raw.topic)
        if decode is None:
            schema = reader.schema(raw.topic)
            try:
                decode = factory.decoder_for('cdr', schema)
            except Exception as exc:  # mcap_ros2 raises several types for bad definitions
                raise BagError(f"Cannot decode topic '{raw.topic}' (type '{schema.name}', "
                               f"schema encoding '{schema.encoding}'): {exc}") from None
            if decode is None:
                raise BagError(f"Cannot decode topic '{raw.topic}': schema encoding "
                               f"'{schema.encoding}' is not ros2msg")
            decoders[raw.topic] = decode
        yield Message(raw.topic, raw.type, raw.log_time, raw.publish_time,
                      (raw.log_time - reader.start_ns) * 1e-9, decode(raw.data))


def to_dict(msg: Any) -> Any:
    """A decoded message as nested dicts and lists (the field names of the .msg file)."""
    if hasattr(msg, '__slots__') and not isinstance(msg, (str, bytes)):
        return {k: to_dict(getattr(msg, k)) for k in msg.__slots__}
    if isinstance(msg, (list, tuple)):
        return [to_dict(v) for v in msg]
    if isinstance(msg, (bytes, bytearray)):
        return list(msg)
    return msg
