"""`ros2 bag record`: raw (CDR) subscriptions written to a rosbag2-compatible MCAP bag.

Time base of the log times (and so of the bag's start, duration and playback timing):
- `--use-sim-time`: the latest /clock value received (messages that arrive before the first
  /clock message are held and stamped with it);
- default (auto): sim time if a /clock publisher is discovered before the decision, else the
  system clock (as rosbag2 without --use-sim-time). The decision waits AUTO_CLOCK_WAIT_S after
  the first publisher of another node is discovered (DDS discovery can take seconds), at most
  AUTO_CLOCK_MAX_WAIT_S after the start. Messages are held until then, so none are lost
  (unless the recorder is killed in that window). For the sim graph, pass --use-sim-time when
  the recorder may start before the sim.
  A /clock appearing later does not change the base (a warning says so): one bag, one time
  base, the same as the graph's header stamps.
Publish times are the DDS source timestamps (system clock), as rosbag2 writes them.
"""

from __future__ import annotations

from collections.abc import Sequence
import re
import signal
import threading
import time
from typing import Any

from gaitnet_tools.bag_format import BagError, BagWriter, qos_to_dict

AUTO_CLOCK_WAIT_S = 0.3
AUTO_CLOCK_MAX_WAIT_S = 5.0
DISCOVERY_PERIOD_S = 0.5
FLUSH_TIMER_S = 0.05
SUBSCRIPTION_DEPTH = 100
MAX_PENDING = 200_000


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
    """

    def __init__(self, node: Any, writer: BagWriter, topics: Sequence[str] | None,
                 use_sim_time: bool = False, include_hidden: bool = False,
                 regex: str | None = None, exclude_regex: str | None = None) -> None:
        from rclpy.clock import Clock, ClockType

        self.node = node
        self.writer = writer
        self.all = not topics
        self.requested = {t if t.startswith('/') else '/' + t for t in topics or []}
        self.include_hidden = include_hidden
        self.regex = re.compile(regex) if regex else None
        self.exclude = re.compile(exclude_regex) if exclude_regex else None
        self.log = node.get_logger()
        self.mode: str | None = 'sim' if use_sim_time else None  # None: auto, undecided
        self.sim_ns: int | None = None
        self.pending: list[tuple[str, bytes, int, int]] = []
        self.dropped = 0
        self.subscriptions: dict[str, Any] = {}
        self.recorded: set[str] = set()
        self.skipped: set[str] = set()
        self.late_clock_warned = False
        self.start = time.monotonic()
        self.decide_at = self.start + AUTO_CLOCK_MAX_WAIT_S
        self.foreign_seen = False
        steady = Clock(clock_type=ClockType.STEADY_TIME)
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
        from gaitnet_tools.ros2cli import CliError, get_interface

        own = self.node.get_name()
        for topic, types in self.node.get_topic_names_and_types():
            if self.mode is None and not self.foreign_seen and any(
                    i.node_name != own for i in self.node.get_publishers_info_by_topic(topic)):
                self.foreign_seen = True
                self.decide_at = min(self.decide_at, time.monotonic()
                                     + AUTO_CLOCK_WAIT_S)
            record = self._wanted(topic)
            need_clock = topic == '/clock' and self.mode != 'wall'
            if topic in self.subscriptions or topic in self.skipped or not (record or need_clock):
                continue
            if topic == '/clock' and self.mode is None:
                self.mode = 'sim'
                self.log.info("Found /clock publishers: log times use sim time (from '/clock')")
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
            self.subscriptions[topic] = self.node.create_subscription(
                cls, topic, self._callback(topic), _recording_qos(infos), raw=True)
            if record:
                self.log.info(f"Subscribed to topic '{topic}'")
        if self.mode == 'wall' and '/clock' in dict(self.node.get_topic_names_and_types()) \
                and not self.late_clock_warned:
            self.late_clock_warned = True
            self.log.warn('/clock appeared after recording started: log times stay on the '
                          'system clock (restart with --use-sim-time for sim time)')

    # ------------------------------------------------------------------- messages
    def _callback(self, topic: str) -> Any:
        def on_message(data: bytes, info: dict[str, Any]) -> None:
            self.on_message(topic, data, int(info.get('source_timestamp') or 0))
        return on_message

    def on_message(self, topic: str, data: bytes, publish_ns: int) -> None:
        arrival = time.time_ns()
        if topic == '/clock' and self.mode == 'sim':
            self._on_clock(data)
        if topic not in self.recorded:
            return
        publish_ns = publish_ns or arrival
        if self.mode == 'wall':
            self.writer.write(topic, data, arrival, publish_ns)
        elif self.mode == 'sim' and self.sim_ns is not None:
            self.writer.write(topic, data, self.sim_ns, publish_ns)
        elif len(self.pending) < MAX_PENDING:
            self.pending.append((topic, data, arrival, publish_ns))
        else:
            self.dropped += 1

    def _on_clock(self, data: bytes) -> None:
        from rclpy.serialization import deserialize_message
        from rosgraph_msgs.msg import Clock

        clock = deserialize_message(data, Clock).clock
        first = self.sim_ns is None
        self.sim_ns = clock.sec * 1_000_000_000 + clock.nanosec
        if first:
            self._drain(self.sim_ns)
            self.writer.flush()

    def _drain(self, sim_ns: int | None) -> None:
        """Write the held messages: at `sim_ns` (sim time), or at their arrival times."""
        for topic, data, arrival, publish_ns in self.pending:
            self.writer.write(topic, data, arrival if sim_ns is None else sim_ns, publish_ns)
        self.pending.clear()

    def tick(self) -> None:
        if self.mode is None and time.monotonic() >= self.decide_at:
            self.mode = 'wall'
            self.log.info('No /clock publisher: log times use the system clock')
            self._drain(None)
            self.writer.flush()
        self.writer.flush_if_due()

    def finish(self) -> None:
        """Write what is still held (no /clock ever came: arrival times) and warn of drops."""
        if self.pending:
            if self.mode == 'sim':
                self.log.warn(f'No /clock message arrived: {len(self.pending)} messages are '
                              'stamped with the system clock')
            self._drain(None)
        if self.dropped:
            self.log.warn(f'{self.dropped} messages were dropped while waiting for /clock')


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
    try:
        node.get_logger().info('Listening for topics...')
        recorder = Recorder(node, writer, topics, use_sim_time, include_hidden, regex,
                            exclude_regex)
        node.get_logger().info('Recording...')
        spinner = threading.Thread(target=executor.spin, name='bag_record_spin', daemon=True)
        spinner.start()
        deadline = None if not max_duration else time.monotonic() + max_duration
        while not stop.is_set():
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                break
            stop.wait(0.2 if remaining is None else min(0.2, remaining))
        executor.shutdown(timeout_sec=5.0)
        spinner.join(timeout=5.0)
        recorder.finish()
        info = writer.close()
        node.get_logger().info(f"Recording stopped: {info['message_count']} messages on "
                               f"{len(recorder.recorded)} topics in '{writer.uri}'")
    finally:
        if not writer.closed:
            writer.close()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
