"""`ros2 bag play`: publish the stored CDR bytes with the recorded timing and QoS.

Messages go out in log-time order; message i is published at wall time
start + (log_time_i - first_log_time) / rate. With `--clock HZ`, /clock
(rosgraph_msgs/Clock) carries the bag time of that schedule at HZ, so sim-time nodes
(the planner) run on the recorded time base. Publishers offer the recorded QoS
(`playback_qos`: best effort, or transient local, only where every recorded publisher
was) or, for a topic named in `--qos-profile-overrides-path FILE` (rosbag2's YAML schema,
`bag_format.qos_overrides`), the profile given there.

`--wait-for-subscribers S` waits (up to S s) until every played topic has a subscription,
then makes sure each reliable topic's subscriptions have matched the player from their own
side: DDS matches the two ends of a topic separately, so a publisher can count a subscription
that does not yet accept its messages, and what it sends meanwhile comes late or, past its
history depth, never. Before the second message of each reliable topic, playback pauses
until every subscription has acknowledged the first (up to S s; Fast DDS acknowledges on its
writer heartbeat, so this can take up to ~3 s), then resumes on the same schedule (/clock
stands still meanwhile). The pauses of topics that start together overlap.
"""

from __future__ import annotations

from collections.abc import Sequence
import signal
import threading
import time
from typing import Any

from gaitnet_tools.bag_format import BagError, BagReader, playback_qos, qos_overrides

IDLE_SLICE_S = 0.05  # longest sleep between checks of the stop flag
ACK_TIMEOUT_S = 5.0  # s for the last messages' acks (Fast DDS heartbeats: 3 s)


class _Schedule:
    """Wall-clock pacing of bag time, publishing /clock while it waits."""

    def __init__(self, bag_start_ns: int, rate: float, clock_pub: Any, clock_hz: float,
                 stop: threading.Event) -> None:
        self.bag_start_ns = bag_start_ns
        self.rate = rate
        self.clock_pub = clock_pub
        self.clock_period = 1.0 / clock_hz if clock_pub is not None else 0.0
        self.stop = stop
        self.wall_start = time.monotonic()
        self.next_clock = self.wall_start

    def pause(self, seconds: float) -> None:
        """Shift the rest of the schedule (and /clock) by a pause of `seconds`."""
        self.wall_start += seconds
        self.next_clock += seconds

    def bag_now_ns(self) -> int:
        return self.bag_start_ns + int((time.monotonic() - self.wall_start) * self.rate * 1e9)

    def _publish_clock(self) -> None:
        from rosgraph_msgs.msg import Clock

        ns = self.bag_now_ns()
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(ns, 1_000_000_000)
        self.clock_pub.publish(msg)

    def wait_for(self, log_time_ns: int) -> bool:
        """Sleep until the wall time of `log_time_ns`; False if asked to stop."""
        target = self.wall_start + (log_time_ns - self.bag_start_ns) / self.rate * 1e-9
        while not self.stop.is_set():
            now = time.monotonic()
            if self.clock_pub is not None and self.next_clock <= now:
                self._publish_clock()
                self.next_clock = max(self.next_clock + self.clock_period, now)
                continue
            if now >= target:
                return True
            wake = min(target, now + IDLE_SLICE_S)
            if self.clock_pub is not None:
                wake = min(wake, self.next_clock)
            time.sleep(max(0.0, wake - now))
        return False


def play(path: str, rate: float = 1.0, loop: bool = False, topics: Sequence[str] | None = None,
         start_offset: float = 0.0, clock_hz: float = 0.0, delay: float = 0.0,
         wait_for_subscribers: float = 0.0, qos_overrides_path: str | None = None) -> int:
    """Play a bag folder or .mcap file; returns the exit code (BagError for bad input)."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock

    from gaitnet_tools.interfaces import CliError, get_interface

    if rate <= 0:
        raise BagError(f'Invalid --rate {rate}: must be > 0')
    if start_offset < 0:
        raise BagError(f'Invalid --start-offset {start_offset}: must be >= 0')
    overrides = qos_overrides(qos_overrides_path) if qos_overrides_path else {}
    reader = BagReader(path)
    wanted = [t if t.startswith('/') else '/' + t for t in topics] if topics else None
    selected = [t for t in reader.topics if wanted is None or t in wanted]
    classes = {}
    for topic in selected:
        info = reader.topics[topic]
        try:
            classes[topic] = get_interface(info.type)
        except CliError:
            raise BagError(f"Topic '{topic}' has type '{info.type}', which is not installed "
                           'here: cannot play it (source its workspace, or leave it out with '
                           '--topics)') from None
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT,
                                                                      signal.SIGTERM)}
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('rosbag2_player', context=context, start_parameter_services=False)
    log = node.get_logger()
    try:
        for t in sorted(set(wanted or []) - set(reader.topics)):
            log.warn(f"Topic '{t}' is not in the bag")
        for t in sorted(set(overrides) - set(selected)):
            hint = f" (did you mean '/{t}'?)" if f'/{t}' in selected else ''
            log.warn(f"QoS override for '{t}', which is not played: ignored{hint}")
        pubs = {t: node.create_publisher(
                    classes[t], t,
                    overrides[t] if t in overrides
                    else playback_qos(reader.topics[t].offered_qos_profiles))
                for t in selected}
        clock_pub = None
        if clock_hz > 0:
            clock_pub = node.create_publisher(
                Clock, '/clock', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        end = time.monotonic() + wait_for_subscribers
        while any(p.get_subscription_count() == 0 for p in pubs.values()) \
                and time.monotonic() < end and not stop.is_set():
            time.sleep(0.05)
        # Reliable topics whose first message waits for every subscription's acknowledgement.
        unconfirmed = {t for t, p in pubs.items()
                       if p.qos_profile.reliability == ReliabilityPolicy.RELIABLE} \
            if wait_for_subscribers > 0 else set()
        awaiting_ack: set[str] = set()
        if delay > 0:
            stop.wait(delay)
        log.info(f"Playing '{path}': {sum(reader.topics[t].message_count for t in selected)} "
                 f'messages on {len(selected)} topics at rate {rate:g}')
        start_ns = reader.start_ns + int(start_offset * 1e9)
        published = 0
        while not stop.is_set():
            schedule = _Schedule(start_ns, rate, clock_pub, clock_hz, stop)
            this_pass = 0
            for msg in reader.messages(selected, start_ns=start_ns):
                if not schedule.wait_for(msg.log_time):
                    break
                if msg.topic in awaiting_ack:  # a second message: the first ones acknowledged?
                    t0 = time.monotonic()
                    for topic in sorted(awaiting_ack):  # their acknowledgements come together
                        left = max(0.0, t0 + wait_for_subscribers - time.monotonic())
                        if not pubs[topic].wait_for_all_acked(Duration(seconds=left)):
                            log.warn(f"'{topic}': not every subscription acknowledged the first "
                                     f'message within {wait_for_subscribers:g} s')
                    awaiting_ack.clear()
                    paused = time.monotonic() - t0
                    schedule.pause(paused)
                    if paused > 0.1:
                        log.info(f'paused {paused:.2f} s until every subscription acknowledged '
                                 'the first message of its topic')
                pubs[msg.topic].publish(msg.data)
                this_pass += 1
                if msg.topic in unconfirmed:
                    unconfirmed.discard(msg.topic)
                    awaiting_ack.add(msg.topic)
            published += this_pass
            if not loop or this_pass == 0:
                break
        for pub in pubs.values():
            pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
        log.info(f'Playback finished: {published} messages published')
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
