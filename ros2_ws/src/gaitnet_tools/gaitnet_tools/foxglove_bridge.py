"""`ros2 run gaitnet_tools foxglove_bridge`: the running graph, live in Foxglove.

Serves the graph's topics on a local WebSocket (Foxglove's protocol, foxglove-sdk; default
ws://127.0.0.1:8765) with their `ros2msg` schemas and the CDR bytes as published, so
Foxglove decodes them as it decodes a bag. Topic discovery, QoS adaptation and the schema
text are the bag recorder's (bag_record.Recorder, bag_format.message_definition): a topic
that appears later is served from then on; one whose type is not installed is skipped with
a warning.

Log times (Foxglove's "receive time"): the system clock at arrival; with `--use-sim-time`,
the latest /clock the bridge has handled (messages before the first /clock: the system
clock). /clock shares the executor with the 1 kHz state stream, so under load it trails a
message's own header stamp by tens of ms: plots keyed on `headerStamp` are exact. Latched topics
(all publishers transient local: /tf_static, /robot_description, /gaitnet/terrain_markers,
/gaitnet/episode)
re-send their last message to each client that subscribes, as a late ROS subscriber gets it.

  ros2 run gaitnet_tools foxglove_bridge [TOPIC ...] [--port 8765] [--host 127.0.0.1]
       [-e REGEX] [-x REGEX] [--include-hidden-topics] [--use-sim-time]
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import signal
import sys
import threading
import time
from typing import Any

from gaitnet_tools.bag_format import BagError, message_definition, normalize_type, type_hash
from gaitnet_tools.bag_record import Recorder, read_clock_ns

DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8765


class FoxgloveSink:
    """The recorder's writer interface (add_topic, write, flush...), sending each message to
    the WebSocket clients subscribed to its channel instead of writing a bag."""

    def __init__(self, context: Any, uri: str) -> None:
        self.context = context
        self.uri = uri
        self.closed = False
        self.channels: dict[str, Any] = {}
        self.latched: set[str] = set()
        self.last: dict[str, tuple[bytes, int]] = {}  # latched topic -> (data, log time)
        self.sent = 0

    def add_topic(self, name: str, type_name: str,
                  offered_qos_profiles: Sequence[dict[str, Any]] = ()) -> int:
        import foxglove

        if name in self.channels:
            return self.channels[name].id()
        pkg, short = normalize_type(type_name)
        full = f'{pkg}/msg/{short}'
        schema = foxglove.Schema(name=full, encoding='ros2msg',
                                 data=message_definition(full).encode())
        channel = foxglove.Channel(name, schema=schema, message_encoding='cdr',
                                   context=self.context,
                                   metadata={'topic_type_hash': type_hash(full)})
        if offered_qos_profiles and all(q.get('durability') == 'transient_local'
                                        for q in offered_qos_profiles):
            self.latched.add(name)
        self.channels[name] = channel
        return channel.id()

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        if topic in self.latched:
            self.last[topic] = (bytes(data), log_time_ns)
        self.channels[topic].log(bytes(data), log_time=log_time_ns)
        self.sent += 1

    def resend_latched(self, topic: str) -> None:
        """Send a latched topic's last message again (a client just subscribed to it)."""
        last = self.last.get(topic)
        if last is not None:
            self.channels[topic].log(last[0], log_time=last[1])

    def restart(self) -> None:
        """Nothing to rewrite: a live view has no file."""

    def flush(self) -> None:
        """Messages leave at once."""

    def flush_if_due(self) -> None:
        """Messages leave at once."""


class LiveRecorder(Recorder):
    """The recorder's discovery and subscriptions; each message is sent as the recorder's
    drain takes it (every bag_record.DRAIN_PERIOD_S, in order of arrival)."""

    def _on_message(self, topic: str, data: bytes, publish_ns: int, received_ns: int) -> None:
        arrival = received_ns or time.time_ns()
        if topic == '/clock':
            self._on_clock_live(data)
        if topic not in self.recorded:
            return
        log_ns = self.sim_ns if self.mode == 'sim' and self.sim_ns is not None else arrival
        self.writer.write(topic, data, log_ns, publish_ns or arrival)

    def _on_clock_live(self, data: bytes) -> None:
        ns = read_clock_ns(data, self.log)
        if ns is not None:
            self.sim_ns = ns

    def tick(self) -> None:
        """No time-base switch and nothing to flush."""


def _listener(sink: FoxgloveSink) -> Any:
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            sink.resend_latched(channel.topic)

    return Listener()


def serve(topics: Sequence[str] | None, host: str, port: int, use_sim_time: bool,
          include_hidden: bool = False, regex: str | None = None,
          exclude_regex: str | None = None, max_duration: float | None = None) -> int:
    """Serve until SIGINT/SIGTERM (or max_duration wall seconds)."""
    import foxglove
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    context = foxglove.Context()
    sink = FoxgloveSink(context, f'ws://{host}:{port}')
    try:
        server = foxglove.start_server(name='gaitnet', host=host, port=port, context=context,
                                       server_listener=_listener(sink))
    except (RuntimeError, OSError, ValueError, OverflowError) as exc:  # port in use, bad host
        raise BagError(f'cannot serve on {host}:{port}: {exc}', code=1) from None
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT,
                                                                      signal.SIGTERM)}
    ros = rclpy.Context()
    rclpy.init(context=ros, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('foxglove_bridge', context=ros, start_parameter_services=False)
    executor = SingleThreadedExecutor(context=ros)
    executor.add_node(node)
    try:
        LiveRecorder(node, sink, topics, use_sim_time, include_hidden, regex, exclude_regex)
        node.get_logger().info(f'foxglove bridge ready: ws://{host}:{server.port} '
                               '(Foxglove: Open connection > Foxglove WebSocket)')
        spinner = threading.Thread(target=executor.spin, name='foxglove_bridge_spin',
                                   daemon=True)
        spinner.start()
        stop.wait(max_duration)
        executor.shutdown(timeout_sec=5.0)
        spinner.join(timeout=5.0)
        node.get_logger().info(f'foxglove bridge stopped: {sink.sent} messages on '
                               f'{len(sink.channels)} topics')
    finally:
        server.stop()
        node.destroy_node()
        rclpy.try_shutdown(context=ros)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='foxglove_bridge', description=__doc__.split('\n\n')[0])
    p.add_argument('topics', nargs='*', help='topics to serve (default: all, as discovered)')
    p.add_argument('--host', default=DEFAULT_HOST,
                   help=f'address to listen on (default {DEFAULT_HOST}: this machine only)')
    p.add_argument('--port', type=int, default=DEFAULT_PORT,
                   help=f'WebSocket port (default {DEFAULT_PORT}; 0 = any free port)')
    p.add_argument('-e', '--regex', help='serve only topics matching the regular expression')
    p.add_argument('-x', '--exclude-regex', help='do not serve topics matching the expression')
    p.add_argument('--include-hidden-topics', action='store_true',
                   help='also serve hidden topics (a name part starting with _)')
    p.add_argument('--use-sim-time', action='store_true',
                   help='log times from /clock instead of the system clock')
    p.add_argument('--max-duration', type=float, default=None,
                   help='stop after this many wall seconds (default: until Ctrl-C)')
    return p


def main(argv: list[str] | None = None) -> int:
    # `ros2 run` appends `--ros-args ...` when launched: those belong to rclpy, not here.
    argv = list(sys.argv[1:] if argv is None else argv)
    if '--ros-args' in argv:
        argv = argv[:argv.index('--ros-args')]
    args = build_parser().parse_args(argv)
    if not 0 <= args.port <= 65535:
        print(f'foxglove_bridge: error: --port {args.port} is not a port number', file=sys.stderr)
        return 2
    if args.max_duration is not None and not args.max_duration > 0:
        print('foxglove_bridge: error: --max-duration must be > 0', file=sys.stderr)
        return 2
    try:
        return serve(args.topics or None, args.host, args.port, args.use_sim_time,
                     args.include_hidden_topics, args.regex, args.exclude_regex,
                     args.max_duration)
    except BagError as exc:
        print(f'foxglove_bridge: error: {exc}', file=sys.stderr)
        return exc.code


if __name__ == '__main__':
    sys.exit(main())
