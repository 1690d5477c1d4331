"""`ros2 bag record`: raw (CDR) subscriptions written to a rosbag2-compatible MCAP bag.

Time base of the log times (and so of the bag's start, duration and playback timing):
- `--use-sim-time`: the latest /clock value received. Messages that arrive before the first
  /clock message are held in memory and stamped with it.
- default (auto): sim time as soon as /clock messages arrive, else the system clock (as
  rosbag2 without --use-sim-time). Until the first /clock message, messages are written at
  once with their system-clock arrival time (crash-safe) and a copy is kept; when the first
  /clock message arrives within AUTO_SWITCH_S of the start, the bag file is started again
  with those early messages stamped with that first /clock time, and everything after is on
  sim time. So a recorder started before the sim (as `make demo` does) still gives a bag on
  one time base, the sim time of the graph's header stamps. A /clock that first appears
  later than AUTO_SWITCH_S leaves the bag on the system clock (a warning says so).
Publish times are the DDS source timestamps (system clock), as rosbag2 writes them.

Taking messages: the subscriptions live on a capture node that no executor spins; every
DRAIN_PERIOD_S a timer takes what every subscription has queued and handles it in order of
arrival (the DDS received timestamps), as per-message callbacks would, but with one wake
for many messages: rclpy rebuilds its wait set from every entity on each wake, which per
message at 1 kHz on a dozen topics costs most of a core.
"""

from __future__ import annotations

from collections.abc import Sequence
import re
import signal
import threading
import time
from typing import Any

from gaitnet_tools.bag_format import BagError, BagWriter, qos_to_dict

AUTO_SWITCH_S = 30.0
DISCOVERY_PERIOD_S = 0.5
FLUSH_TIMER_S = 0.05
DRAIN_PERIOD_S = 0.01  # 10 messages per 1 kHz topic per drain
SUBSCRIPTION_DEPTH = 500  # keep last: rides out executor stalls at 1 kHz
MAX_HELD = 100_000  # messages kept in memory for a time-base switch (or until the 1st /clock)
MAX_HELD_BYTES = 64 << 20


def read_clock_ns(data: bytes, log: Any) -> int | None:
    """A raw /clock message's time in ns, or None (with a throttled warning) for bytes that
    are not a Clock: the message itself is still recorded as received."""
    from gaitnet_common import cdr

    try:
        return cdr.decode_clock_ns(data)
    except cdr.CdrError as exc:
        log.warning(f'/clock message ignored for the time base: {exc}',
                    throttle_duration_sec=5.0)
        return None


def _recording_qos(infos: Sequence[Any]) -> Any:
    """Adapt to the publishers, as rosbag2 does: reliable/transient local only if all are."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SUBSCRIPTION_DEPTH)
    reliable = bool(infos) and all(
        i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    qos.reliability = ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT
    latched = bool(infos) and all(
        i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    qos.durability = DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
    return qos


class Recorder:
    """Subscribes to topics as they appear and writes every message to a BagWriter.

    All callbacks run on one single-threaded executor, so the writer needs no lock.
    mode: 'auto' (system clock, may switch to sim once), 'sim' or 'wall' (final).
    """

    def __init__(self, node: Any, writer: BagWriter, topics: Sequence[str] | None,
                 use_sim_time: bool = False, include_hidden: bool = False,
                 regex: str | None = None, exclude_regex: str | None = None) -> None:
        import rclpy
        from rclpy.clock import Clock, ClockType

        self.node = node
        self.writer = writer
        self.all = not topics
        self.requested = {t if t.startswith('/') else '/' + t for t in topics or []}
        self.include_hidden = include_hidden
        self.regex = re.compile(regex) if regex else None
        self.exclude = re.compile(exclude_regex) if exclude_regex else None
        self.log = node.get_logger()
        self.mode = 'sim' if use_sim_time else 'auto'
        self.sim_ns: int | None = None
        self.held: list[tuple[str, bytes, int, int]] = []  # (topic, data, arrival, publish)
        self.held_bytes = 0
        self.overflow = 0
        self.subscriptions: dict[str, Any] = {}
        self.recorded: set[str] = set()
        self.skipped: set[str] = set()
        self.late_clock_warned = False
        self.error: OSError | None = None  # a write failed (disk full): recording stops
        self.start = time.monotonic()
        self.capture = rclpy.create_node(f'_{node.get_name()}_capture', context=node.context,
                                         start_parameter_services=False, enable_rosout=False)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.drain_timer = node.create_timer(DRAIN_PERIOD_S, self.drain, clock=steady)
        self.discovery_timer = node.create_timer(DISCOVERY_PERIOD_S, self.discover, clock=steady)
        self.flush_timer = node.create_timer(FLUSH_TIMER_S, self.tick, clock=steady)
        self.discover()

    # ------------------------------------------------------------------ discovery
    def _wanted(self, topic: str) -> bool:
        if not self.all:
            return topic in self.requested
        if not self.include_hidden and any(p.startswith('_') for p in topic.split('/')):
            return False
        if self.regex and not self.regex.search(topic):
            return False
        return not (self.exclude and self.exclude.search(topic))

    def discover(self) -> None:
        from gaitnet_tools.interfaces import CliError, get_interface

        for topic, types in self.node.get_topic_names_and_types():
            record = self._wanted(topic)
            need_clock = topic == '/clock' and self.mode != 'wall'
            if topic == '/clock' and self.mode == 'wall' and not self.late_clock_warned:
                self.late_clock_warned = True
                self.log.warn(f'/clock appeared more than {AUTO_SWITCH_S:g} s after the start: '
                              'log times stay on the system clock (use --use-sim-time)')
            if topic in self.subscriptions or topic in self.skipped or not (record or need_clock):
                continue
            if len(types) > 1:
                self.log.warn(f"Topic '{topic}' has several types {types}: recording {types[0]}")
            try:
                cls = get_interface(types[0])
            except CliError:
                self.log.warn(f"Topic '{topic}' has type '{types[0]}', which is not installed "
                              'here: not recorded')
                self.skipped.add(topic)
                continue
            infos = self.node.get_publishers_info_by_topic(topic)
            if record:
                try:
                    self.writer.add_topic(topic, types[0], [qos_to_dict(i.qos_profile)
                                                            for i in infos])
                except BagError as exc:
                    self.log.warn(f"Topic '{topic}': {exc}: not recorded")
                    self.skipped.add(topic)
                    continue
                self.recorded.add(topic)
            self.subscriptions[topic] = self.capture.create_subscription(
                cls, topic, lambda _data: None, _recording_qos(infos), raw=True)
            if record:
                self.log.info(f"Subscribed to topic '{topic}'")

    # ------------------------------------------------------------------- messages
    def drain(self) -> None:
        """Handle every queued message of every subscription, in order of arrival."""
        batch: list[tuple[int, int, str, bytes, int]] = []
        for topic, sub in list(self.subscriptions.items()):
            with sub.handle:
                for _ in range(SUBSCRIPTION_DEPTH):
                    taken = sub.handle.take_message(sub.msg_type, True)
                    if taken is None:
                        break
                    data, info = taken
                    batch.append((int(info.get('received_timestamp') or 0), len(batch), topic,
                                  data, int(info.get('source_timestamp') or 0)))
        batch.sort()
        for received_ns, _, topic, data, publish_ns in batch:
            self.on_message(topic, data, publish_ns, received_ns)

    def _hold(self, item: tuple[str, bytes, int, int]) -> None:
        if len(self.held) < MAX_HELD and self.held_bytes < MAX_HELD_BYTES:
            self.held.append(item)
            self.held_bytes += len(item[1])
        else:
            self.overflow += 1

    def on_message(self, topic: str, data: bytes, publish_ns: int,
                   received_ns: int = 0) -> None:
        """One message: publish_ns its DDS source time, received_ns its arrival (system
        clock; 0 = now)."""
        if self.error is not None:
            return
        try:
            self._on_message(topic, data, publish_ns, received_ns)
        except OSError as exc:
            self.fail(exc)

    def fail(self, exc: OSError) -> None:
        """A write failed (e.g. ENOSPC): stop writing; record() ends with the error."""
        if self.error is None:
            self.error = exc
            self.log.error(f"Writing '{self.writer.uri}' failed: {exc}: recording stops")

    def _on_message(self, topic: str, data: bytes, publish_ns: int, received_ns: int) -> None:
        arrival = received_ns or time.time_ns()
        if topic == '/clock' and self.mode != 'wall':
            self._on_clock(data)
        if topic not in self.recorded:
            return
        publish_ns = publish_ns or arrival
        if self.mode == 'sim':
            if self.sim_ns is None:
                self._hold((topic, data, arrival, publish_ns))
            else:
                self.writer.write(topic, data, self.sim_ns, publish_ns)
            return
        self.writer.write(topic, data, arrival, publish_ns)
        if self.mode == 'auto':
            self._hold((topic, data, arrival, publish_ns))

    def _on_clock(self, data: bytes) -> None:
        ns = read_clock_ns(data, self.log)
        if ns is None:
            return
        first = self.sim_ns is None
        self.sim_ns = ns
        if not first:
            return
        if self.mode == 'auto':
            if self.overflow:
                self._settle_on_wall(f'/clock arrived after more than {MAX_HELD} early messages')
                return
            self.writer.restart()
            self.log.info(f'/clock is published: log times use sim time; {len(self.held)} '
                          'messages received before it are stamped with its first value')
            self.mode = 'sim'
        self._write_held(self.sim_ns)
        self.writer.flush()

    def _write_held(self, stamp_ns: int | None) -> None:
        """Write the held messages at `stamp_ns` (None: at their arrival times)."""
        for topic, data, arrival, publish_ns in self.held:
            self.writer.write(topic, data, arrival if stamp_ns is None else stamp_ns, publish_ns)
        self._forget_held()

    def _forget_held(self) -> None:
        self.held.clear()
        self.held_bytes = 0

    def _settle_on_wall(self, reason: str) -> None:
        self.mode = 'wall'
        self._forget_held()
        self.log.warn(f'{reason}: log times stay on the system clock (use --use-sim-time)')

    def tick(self) -> None:
        if self.mode == 'auto' and time.monotonic() - self.start > AUTO_SWITCH_S:
            self.mode = 'wall'
            self._forget_held()
            self.log.info(f'No /clock within {AUTO_SWITCH_S:g} s: log times use the system clock')
        if self.error is None:
            try:
                self.writer.flush_if_due()
            except OSError as exc:
                self.fail(exc)

    def finish(self) -> None:
        """Write what is still queued and held (no /clock ever came: arrival times) and warn
        of drops."""
        self.drain()
        if self.mode == 'sim' and self.sim_ns is None:
            if self.held:
                self.log.warn(f'No /clock message arrived: {len(self.held)} messages are '
                              'stamped with the system clock')
            self._write_held(None)
            if self.overflow:
                self.log.warn(f'{self.overflow} messages were dropped while waiting for /clock')


def _close_after_failure(writer: BagWriter) -> None:
    """Close the bag if the disk lets us (summary, metadata.yaml); else leave the chunks."""
    try:
        writer.close()
    except OSError:
        pass  # the complete chunks on disk stay readable through `ros2 bag reindex`


def record(output: str, topics: Sequence[str] | None, max_duration: float | None,
           use_sim_time: bool, include_hidden: bool = False, regex: str | None = None,
           exclude_regex: str | None = None) -> int:
    """Record until SIGINT/SIGTERM or max_duration (wall seconds); metadata.yaml at close."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    writer = BagWriter(output)
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT,
                                                                      signal.SIGTERM)}
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('rosbag2_recorder', context=context,
                             start_parameter_services=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    recorder = None
    try:
        node.get_logger().info('Listening for topics...')
        recorder = Recorder(node, writer, topics, use_sim_time, include_hidden, regex,
                            exclude_regex)
        node.get_logger().info('Recording...')
        spinner = threading.Thread(target=executor.spin, name='bag_record_spin', daemon=True)
        spinner.start()
        deadline = None if not max_duration else time.monotonic() + max_duration
        while not stop.is_set() and recorder.error is None:
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                break
            stop.wait(0.2 if remaining is None else min(0.2, remaining))
        executor.shutdown(timeout_sec=5.0)
        spinner.join(timeout=5.0)
        if recorder.error is not None:
            _close_after_failure(writer)
            raise BagError(f"recording stopped: writing '{writer.uri}' failed "
                           f'({recorder.error}); the chunks written before are kept (if '
                           f'the bag has no metadata.yaml: ros2 bag reindex {writer.uri})',
                           code=1)
        recorder.finish()
        info = writer.close()
        node.get_logger().info(f"Recording stopped: {info['message_count']} messages on "
                               f"{len(recorder.recorded)} topics in '{writer.uri}'")
    finally:
        if not writer.closed:
            _close_after_failure(writer)
        if recorder is not None:
            recorder.capture.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
