"""A subset of ros2cli for machines where it is not installable (ROS 2 from PyPI wheels).

Same syntax and output style as ros2cli for: `ros2 run`, `ros2 topic list|echo|hz|info|pub`,
`ros2 interface show`, `ros2 node list|info`, `ros2 service list|call`,
`ros2 param list|get|set|describe` (the last three in gaitnet_tools.ros2cli_graph) and
`ros2 bag record|play|info`. When a real ros2cli
is on PATH, the `ros2` entry point hands over to it (see `main`). Built on rclpy,
ament_index_python and the installed interface definitions (share/<pkg>/msg/*.msg).
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import shutil
import sys
import time
from typing import Any

import yaml

from gaitnet_tools.graph_query import DISCOVERY_S, GraphQuery
from gaitnet_tools.interfaces import (
    CliError,
    get_interface,
    msg_to_obj,
    msg_to_yaml,
    set_fields,
    show_interface,
)

SUPPORTED = ('run', 'topic', 'interface', 'node', 'service', 'param', 'bag')
ACK_TIMEOUT_S = 5.0  # s `topic pub` waits for its subscribers to acknowledge (heartbeat: 3 s)


def _abs(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


def _qos_for(graph: GraphQuery, topic: str) -> Any:
    """Match the publishers' reliability/durability, like ros2cli's qos adaptation."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    infos = graph.node.get_publishers_info_by_topic(topic)
    qos = QoSProfile(depth=10)
    if infos and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos):
        qos.reliability = ReliabilityPolicy.RELIABLE
    else:
        qos.reliability = ReliabilityPolicy.BEST_EFFORT
    if infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos):
        qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


def cmd_topic_list(args: argparse.Namespace) -> int:
    g = GraphQuery('topic_list')
    try:
        g.discover()
        for name, types in sorted(g.topics().items()):
            print(f'{name} [{", ".join(types)}]' if args.show_types else name)
    finally:
        g.close()
    return 0


def _topic_type(g: GraphQuery, topic: str, wait: float) -> str:
    type_name = g.wait_for_topic_type(topic, wait)
    if type_name is None:
        raise CliError(f'WARNING: topic [{topic}] does not appear to be published yet\n'
                       f"Could not determine the type for the passed topic '{topic}'", 1)
    return type_name


def cmd_topic_echo(args: argparse.Namespace) -> int:
    topic = _abs(args.topic)
    g = GraphQuery('echo', args.use_sim_time)
    try:
        type_name = args.message_type or _topic_type(g, topic, 5.0)
        cls = get_interface(type_name)
        fields = args.field.split('.') if args.field else []
        received = []

        def on_msg(msg: Any) -> None:
            value = msg
            for f in fields:
                if not hasattr(value, f):
                    raise CliError(f"Invalid field '{args.field}': "
                                   f"'{type(value).__name__}' object has no attribute '{f}'", 1)
                value = getattr(value, f)
            text = msg_to_yaml(value) if hasattr(value, 'get_fields_and_field_types') \
                else yaml.safe_dump(msg_to_obj(value), default_flow_style=None).rstrip('\n')
            print(text.removesuffix('\n...'))
            print('---', flush=True)
            received.append(1)

        g.node.create_subscription(cls, topic, on_msg, _qos_for(g, topic))
        while not (args.once and received):
            g.rclpy.spin_once(g.node, timeout_sec=0.1)
    finally:
        g.close()
    return 0


def cmd_topic_hz(args: argparse.Namespace) -> int:
    topic = _abs(args.topic)
    g = GraphQuery('hz', args.use_sim_time)
    try:
        type_name = _topic_type(g, topic, 5.0)
        cls = get_interface(type_name)
        stamps: list[float] = []
        clock = g.node.get_clock()

        def on_msg(_msg: Any) -> None:
            now = time.monotonic() if args.wall_time else clock.now().nanoseconds * 1e-9
            stamps.append(now)
            del stamps[:-(args.window + 1)]

        g.node.create_subscription(cls, topic, on_msg, _qos_for(g, topic), raw=True)
        printed = 0
        next_print = time.monotonic() + 1.0
        while args.count is None or printed < args.count:
            g.rclpy.spin_once(g.node, timeout_sec=0.01)
            if time.monotonic() < next_print:
                continue
            next_print += 1.0
            if len(stamps) < 2:
                print('no new messages', flush=True)
                continue
            deltas = [b - a for a, b in zip(stamps, stamps[1:]) if b > a]
            if not deltas:
                print('no new messages', flush=True)
                continue
            mean = sum(deltas) / len(deltas)
            std = math.sqrt(sum((d - mean) ** 2 for d in deltas) / len(deltas))
            print(f'average rate: {1.0 / mean:.3f}\n\tmin: {min(deltas):.3f}s max: '
                  f'{max(deltas):.3f}s std dev: {std:.5f}s window: {len(deltas)}', flush=True)
            printed += 1
    finally:
        g.close()
    return 0


def cmd_topic_info(args: argparse.Namespace) -> int:
    topic = _abs(args.topic)
    g = GraphQuery('info')
    try:
        if g.wait_for_topic_type(topic, 3 * DISCOVERY_S) is None:
            raise CliError(f"Unknown topic '{topic}'", 1)
        g.spin(0.2)  # let the endpoints of the other participants arrive too
        types = g.topics()[topic]

        def endpoints() -> tuple[list, list]:
            return (g.node.get_publishers_info_by_topic(topic),
                    g.node.get_subscriptions_info_by_topic(topic))

        pubs, subs = endpoints()
        end = time.monotonic() + 3 * DISCOVERY_S
        # An endpoint can be discovered before its participant's node names.
        while any(i.node_name == '_NODE_NAME_UNKNOWN_' for i in pubs + subs) \
                and time.monotonic() < end:
            g.spin(0.1)
            pubs, subs = endpoints()
        print(f'Type: {", ".join(types)}')
        for label, infos in (('Publisher', pubs), ('Subscription', subs)):
            print(f'{label} count: {len(infos)}')
            if not args.verbose:
                continue
            print()
            for i in infos:
                q = i.qos_profile
                print(f'Node name: {i.node_name}\nNode namespace: {i.node_namespace}\n'
                      f'Topic type: {i.topic_type}\nEndpoint type: {i.endpoint_type.name}\n'
                      f'GID: {".".join(f"{b:02x}" for b in i.endpoint_gid)}\n'
                      f'QoS profile:\n  Reliability: {q.reliability.name}\n'
                      f'  History (Depth): {q.history.name} ({q.depth})\n'
                      f'  Durability: {q.durability.name}\n')
    finally:
        g.close()
    return 0


def cmd_topic_pub(args: argparse.Namespace) -> int:
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile

    topic = _abs(args.topic)
    cls = get_interface(args.message_type)
    try:
        values = yaml.safe_load(args.values) if args.values else {}
    except yaml.YAMLError as exc:
        raise CliError(f'The passed value needs to be a dictionary in YAML format: {exc}', 1) \
            from None
    msg = cls()
    set_fields(msg, values)
    g = GraphQuery('pub')
    try:
        pub = g.node.create_publisher(cls, topic, QoSProfile(depth=10))
        print('publisher: beginning loop', flush=True)
        end = time.monotonic() + args.wait_matching
        while pub.get_subscription_count() == 0 and time.monotonic() < end:
            g.spin(0.05)
        count = 0
        period = 1.0 / args.rate if args.rate > 0 else 1.0
        times = 1 if args.once else args.times
        while times is None or count < times:
            count += 1
            pub.publish(msg)
            print(f'publishing #{count}: {msg}\n', flush=True)
            if times is not None and count >= times:
                break
            g.spin(period)
        # Before the node goes away, every subscriber must have the messages: one that matched
        # this publisher late (DDS matches the two ends separately) gets them on the next
        # writer heartbeat (Fast DDS: up to 3 s).
        pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
    finally:
        g.close()
    return 0


def cmd_node_list(args: argparse.Namespace) -> int:
    g = GraphQuery('node_list')
    try:
        g.discover()
        own = g.node.get_name()
        names = sorted(
            (ns.rstrip('/') + '/' + n) for n, ns in g.node.get_node_names_and_namespaces()
            if n != own and not n.startswith('_ros2cli_'))
        for name in names:
            print(name)
    finally:
        g.close()
    return 0


def cmd_interface_show(args: argparse.Namespace) -> int:
    for line in show_interface(args.type):
        print(line)
    return 0


# --------------------------------------------------------------------------------- run
def cmd_run(args: argparse.Namespace, extra: list[str]) -> int:
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(args.package_name))
    except PackageNotFoundError:
        raise CliError(f"Package '{args.package_name}' not found", 1) from None
    exe = prefix / 'lib' / args.package_name / args.executable_name
    if not (exe.is_file() and os.access(exe, os.X_OK)):
        raise CliError('No executable found', 1)
    argv = [str(exe), *args.argv, *extra]
    if args.prefix:
        argv = [*args.prefix.split(), *argv]
    os.execvp(argv[0], argv)
    return 1  # not reached


# ------------------------------------------------------------------------------ parser
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='ros2', description='ros2 subset (GaitNet, no ros2cli here)')
    verbs = p.add_subparsers(dest='verb',
                             metavar='Call `ros2 <command> -h` for more detailed usage.')

    run = verbs.add_parser('run', help='Run a package specific executable')
    run.add_argument('--prefix', help='Prefix command, e.g. "gdb -ex run --args"')
    run.add_argument('package_name')
    run.add_argument('executable_name')
    run.add_argument('argv', nargs=argparse.REMAINDER)

    topic = verbs.add_parser('topic', help='Various topic related sub-commands')
    tv = topic.add_subparsers(dest='topic_verb')
    tl = tv.add_parser('list', help='Output a list of available topics')
    tl.add_argument('-t', '--show-types', action='store_true')
    echo_p = tv.add_parser('echo', help='Output messages from a topic')
    echo_p.add_argument('topic')
    echo_p.add_argument('message_type', nargs='?')
    echo_p.add_argument('--once', action='store_true')
    echo_p.add_argument('--field')
    echo_p.add_argument('--use-sim-time', action='store_true')
    th = tv.add_parser('hz', help='Print the average publishing rate to screen')
    th.add_argument('topic')
    th.add_argument('-w', '--window', type=int, default=10000)
    th.add_argument('--wall-time', action='store_true', help='measure with the wall clock')
    th.add_argument('--use-sim-time', action='store_true')
    th.add_argument('--count', type=int, default=None,
                    help='(subset extension) exit after this many reports')
    ti = tv.add_parser('info', help='Print information about a topic')
    ti.add_argument('topic')
    ti.add_argument('-v', '--verbose', action='store_true')
    tp = tv.add_parser('pub', help='Publish a message to a topic')
    tp.add_argument('topic')
    tp.add_argument('message_type')
    tp.add_argument('values', nargs='?', default='{}')
    tp.add_argument('-r', '--rate', type=float, default=1.0)
    tp.add_argument('-1', '--once', action='store_true')
    tp.add_argument('-t', '--times', type=int, default=None)
    tp.add_argument('-w', '--wait-matching', type=float, default=10.0,
                    help='at most this many seconds to wait for a matching subscription')

    interface = verbs.add_parser('interface', help='Show information about ROS interfaces')
    iv = interface.add_subparsers(dest='interface_verb')
    ish = iv.add_parser('show', help='Output the interface definition')
    ish.add_argument('type')

    node = verbs.add_parser('node', help='Various node related sub-commands')
    nv = node.add_subparsers(dest='node_verb')
    nv.add_parser('list', help='Output a list of available nodes')
    ni = nv.add_parser('info', help='Output information about a node')
    ni.add_argument('node_name')

    from gaitnet_tools import ros2cli_graph

    ros2cli_graph.add_parsers(verbs)

    verbs.add_parser('bag', help='Various rosbag related sub-commands', add_help=False)
    return p


def _other_ros2() -> str | None:
    """A real ros2cli later on PATH (not this script), if one exists."""
    me = Path(sys.argv[0]).resolve() if sys.argv and sys.argv[0] else None
    for directory in os.environ.get('PATH', '').split(os.pathsep):
        candidate = shutil.which('ros2', path=directory)
        if candidate and Path(candidate).resolve() != me:
            head = Path(candidate).read_bytes()[:400]
            if b'gaitnet_tools' not in head:
                return candidate
    return None


def dispatch(argv: list[str]) -> int:
    if argv and argv[0] == 'bag':
        from gaitnet_tools import bag

        return bag.main(argv[1:])
    if argv and not argv[0].startswith('-') and argv[0] not in SUPPORTED:
        print(f"ros2: '{argv[0]}' is not supported by this ros2 subset "
              f'(no ros2cli on this machine); supported: {", ".join(SUPPORTED)}',
              file=sys.stderr)
        return 2
    parser = build_parser()
    if argv and argv[0] == 'run':
        args, extra = parser.parse_known_args(argv)
        return cmd_run(args, extra)
    args = parser.parse_args(argv)
    table = {
        ('topic', 'list'): cmd_topic_list, ('topic', 'echo'): cmd_topic_echo,
        ('topic', 'hz'): cmd_topic_hz, ('topic', 'info'): cmd_topic_info,
        ('topic', 'pub'): cmd_topic_pub, ('node', 'list'): cmd_node_list,
        ('interface', 'show'): cmd_interface_show,
    }
    from gaitnet_tools import ros2cli_graph

    table.update(ros2cli_graph.handlers())
    sub = getattr(args, f'{args.verb}_verb', None) if args.verb else None
    handler = table.get((args.verb, sub))
    if handler is None:
        parser.print_help(sys.stderr)
        return 2
    return handler(args)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if os.environ.get('GAITNET_ROS2_SUBSET') != '1':
        real = _other_ros2()
        if real:
            os.execv(real, [real, *argv])
    try:
        return dispatch(argv)
    except CliError as exc:
        print(exc, file=sys.stderr)
        return exc.code
    except (KeyboardInterrupt, BrokenPipeError):
        return 0


if __name__ == '__main__':
    sys.exit(main())
