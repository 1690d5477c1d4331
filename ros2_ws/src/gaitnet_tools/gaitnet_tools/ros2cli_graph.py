"""`ros2 service list|call`, `ros2 param list|get|set|describe` and `ros2 node info` for the
ros2 subset (gaitnet_tools.ros2cli), with ros2cli's syntax and output.

Parameters go through the nodes' standard parameter services (rclpy's AsyncParameterClient);
a service call fills its request from YAML exactly as `topic pub` fills a message.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import yaml

from gaitnet_tools.graph_query import GraphQuery
from gaitnet_tools.interfaces import CliError, get_interface, set_fields

CALL_TIMEOUT_S = 10.0  # s a parameter request waits for its response
HIDDEN_PREFIX = '_ros2cli_'


def add_parsers(verbs: Any) -> None:
    """The `service`, `param` and `node info` sub-commands on the top-level subparsers."""
    service = verbs.add_parser('service', help='Various service related sub-commands')
    sv = service.add_subparsers(dest='service_verb')
    sl = sv.add_parser('list', help='Output a list of available services')
    sl.add_argument('-t', '--show-types', action='store_true')
    sc = sv.add_parser('call', help='Call a service')
    sc.add_argument('service_name')
    sc.add_argument('service_type')
    sc.add_argument('values', nargs='?', default='{}')
    sc.add_argument('-r', '--rate', type=float, default=None,
                    help='repeat the call at this rate (Hz); default: once')
    sc.add_argument('--timeout', type=float, default=None,
                    help='(subset extension) give up after this many seconds without the '
                         'service or its response; default: wait forever, as ros2cli')

    param = verbs.add_parser('param', help='Various param related sub-commands')
    pv = param.add_subparsers(dest='param_verb')
    pl = pv.add_parser('list', help='Output a list of available parameters')
    pl.add_argument('node_name', nargs='?')
    pl.add_argument('--param-type', action='store_true', help='print the parameter types')
    pg = pv.add_parser('get', help='Get parameter')
    pg.add_argument('node_name')
    pg.add_argument('parameter_name')
    pg.add_argument('--hide-type', action='store_true', help='print only the value')
    ps = pv.add_parser('set', help='Set parameter')
    ps.add_argument('node_name')
    ps.add_argument('parameter_name')
    ps.add_argument('value')
    pd = pv.add_parser('describe', help='Show descriptive information about parameters')
    pd.add_argument('node_name')
    pd.add_argument('parameter_names', nargs='+')


def handlers() -> dict[tuple[str, str], Any]:
    return {('service', 'list'): cmd_service_list, ('service', 'call'): cmd_service_call,
            ('param', 'list'): cmd_param_list, ('param', 'get'): cmd_param_get,
            ('param', 'set'): cmd_param_set, ('param', 'describe'): cmd_param_describe,
            ('node', 'info'): cmd_node_info}


# ----------------------------------------------------------------------------- services
def cmd_service_list(args: argparse.Namespace) -> int:
    g = GraphQuery('service_list')
    try:
        g.discover()
        for name, types in sorted(g.node.get_service_names_and_types()):
            if name.startswith('/' + HIDDEN_PREFIX):
                continue
            print(f'{name} [{", ".join(types)}]' if args.show_types else name)
    finally:
        g.close()
    return 0


def _request(service_type: str, values: str) -> Any:
    srv = get_interface(service_type)
    if not hasattr(srv, 'Request'):
        raise CliError(f"The passed service type '{service_type}' is invalid", 2)
    try:
        parsed = yaml.safe_load(values) if values else {}
    except yaml.YAMLError as exc:
        raise CliError(f'The passed value needs to be a dictionary in YAML format: {exc}', 1) \
            from None
    request = srv.Request()
    set_fields(request, parsed)
    return srv, request


def _server_types(g: GraphQuery, service: str) -> list[str]:
    """The types the servers of `service` offer (the graph's list counts clients too)."""
    own = g.node.get_name()
    types: set[str] = set()
    for node, ns in g.node.get_node_names_and_namespaces():
        if node != own:
            for name, offered in g.node.get_service_names_and_types_by_node(node, ns):
                if name == service:
                    types.update(offered)
    return sorted(types)


def cmd_service_call(args: argparse.Namespace) -> int:
    name = args.service_name if args.service_name.startswith('/') else '/' + args.service_name
    srv, request = _request(args.service_type, args.values)
    g = GraphQuery('service_call')
    try:
        client = g.node.create_client(srv, name)
        start = time.monotonic()
        wanted = args.service_type.replace('/srv/', '/')
        while not client.wait_for_service(timeout_sec=1.0):
            # A client of another type never matches the server: say so instead of waiting.
            offered = _server_types(g, name)
            if offered and all(t.replace('/srv/', '/') != wanted for t in offered):
                raise CliError(f"Service '{name}' has the type {', '.join(offered)}, not "
                               f"'{args.service_type}'", 1)
            if args.timeout is not None and time.monotonic() - start > args.timeout:
                raise CliError(f"Service '{name}' did not become available within "
                               f'{args.timeout} s', 1)
            print('waiting for service to become available...', flush=True)
        while True:
            print(f'requester: making request: {request!r}\n', flush=True)
            future = client.call_async(request)
            g.rclpy.spin_until_future_complete(g.node, future, timeout_sec=args.timeout)
            if not future.done():
                raise CliError(f"No response from '{name}' within {args.timeout} s", 1)
            print(f'response:\n{future.result()!r}\n', flush=True)
            if not args.rate:
                return 0
            g.spin(1.0 / args.rate)
    finally:
        g.close()


# ------------------------------------------------------------------------------- nodes
def _split_node(full: str) -> tuple[str, str]:
    full = full if full.startswith('/') else '/' + full
    ns, _, name = full.rpartition('/')
    return name, ns or '/'


def _find_node(g: GraphQuery, full: str, wait: float = 4.0) -> tuple[str, str]:
    name, ns = _split_node(full)
    end = time.monotonic() + wait
    while (name, ns) not in g.node.get_node_names_and_namespaces():
        if time.monotonic() > end:
            raise CliError('Node not found', 1)
        g.spin(0.1)
    return name, ns


def _full(name: str, ns: str) -> str:
    return ns.rstrip('/') + '/' + name


def cmd_node_info(args: argparse.Namespace) -> int:
    g = GraphQuery('node_info')
    try:
        name, ns = _find_node(g, args.node_name)
        g.spin(0.3)  # the node's endpoints can arrive after the node itself
        n = g.node
        sections = (
            ('Subscribers', n.get_subscriber_names_and_types_by_node(name, ns)),
            ('Publishers', n.get_publisher_names_and_types_by_node(name, ns)),
            ('Service Servers', n.get_service_names_and_types_by_node(name, ns)),
            ('Service Clients', n.get_client_names_and_types_by_node(name, ns)),
        )
        print(_full(name, ns))
        for title, entries in sections:
            print(f'  {title}:')
            for topic, types in sorted(entries):
                print(f'    {topic}: {", ".join(types)}')
        print('  Action Servers:\n\n  Action Clients:\n')
    finally:
        g.close()
    return 0


# -------------------------------------------------------------------------- parameters
TYPE_NAMES = {0: 'not set', 1: 'boolean', 2: 'integer', 3: 'double', 4: 'string',
              5: 'byte array', 6: 'boolean array', 7: 'integer array', 8: 'double array',
              9: 'string array'}
GET_LABELS = {1: 'Boolean value is', 2: 'Integer value is', 3: 'Double value is',
              4: 'String value is', 5: 'Byte values are', 6: 'Boolean values are',
              7: 'Integer values are', 8: 'Double values are', 9: 'String values are'}


class _Params:
    """A parameter client to one remote node, on a short-lived graph node."""

    def __init__(self, full_name: str, verb: str) -> None:
        from rclpy.parameter_client import AsyncParameterClient

        self.g = GraphQuery(f'param_{verb}')
        try:
            name, ns = _find_node(self.g, full_name)
            self.node_name = _full(name, ns)
            self.client = AsyncParameterClient(self.g.node, self.node_name)
            if not self.client.wait_for_services(timeout_sec=CALL_TIMEOUT_S):
                raise CliError(f'Node {self.node_name} offers no parameter services', 1)
        except BaseException:
            self.g.close()
            raise

    def call(self, future: Any) -> Any:
        self.g.rclpy.spin_until_future_complete(self.g.node, future, timeout_sec=CALL_TIMEOUT_S)
        if not future.done() or future.result() is None:
            raise CliError(f'No response from {self.node_name} within {CALL_TIMEOUT_S} s', 1)
        return future.result()

    def close(self) -> None:
        self.g.close()


def _list_names(p: _Params) -> list[str]:
    return sorted(p.call(p.client.list_parameters()).result.names)


def cmd_param_list(args: argparse.Namespace) -> int:
    if args.node_name:
        targets = [args.node_name]
    else:
        g = GraphQuery('param_nodes')
        try:
            g.discover()
            targets = sorted(_full(n, ns) for n, ns in g.node.get_node_names_and_namespaces()
                             if not n.startswith(HIDDEN_PREFIX))
        finally:
            g.close()
    for target in targets:
        try:
            p = _Params(target, 'list')
        except CliError:
            if args.node_name:
                raise
            continue  # a node without parameter services (or gone meanwhile)
        try:
            names = _list_names(p)
            types = (p.call(p.client.get_parameter_types(names)).types
                     if args.param_type and names else [])
        finally:
            p.close()
        if not args.node_name:
            print(f'{target}:')
        for i, name in enumerate(names):
            suffix = f' (type: {TYPE_NAMES.get(types[i], "?")})' if types else ''
            print(f'  {name}{suffix}')
    return 0


def _format_value(value: Any) -> str:
    from rclpy.parameter import parameter_value_to_python

    python = parameter_value_to_python(value)
    return str(python)


def cmd_param_get(args: argparse.Namespace) -> int:
    p = _Params(args.node_name, 'get')
    try:
        values = p.call(p.client.get_parameters([args.parameter_name])).values
    finally:
        p.close()
    if not values or values[0].type == 0:
        raise CliError('Parameter not set.', 1)
    text = _format_value(values[0])
    print(text if args.hide_type else f'{GET_LABELS[values[0].type]}: {text}')
    return 0


def cmd_param_set(args: argparse.Namespace) -> int:
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rclpy.parameter import get_parameter_value

    p = _Params(args.node_name, 'set')
    try:
        if args.parameter_name not in _list_names(p):
            raise CliError(f"Set parameter failed: parameter '{args.parameter_name}' is not "
                           f'declared by {p.node_name}', 1)
        msg = ParameterMsg(name=args.parameter_name, value=get_parameter_value(args.value))
        result = p.call(p.client.set_parameters([msg])).results[0]
    finally:
        p.close()
    if not result.successful:
        raise CliError(f'Set parameter failed: {result.reason}' if result.reason
                       else 'Set parameter failed', 1)
    print('Set parameter successful')
    return 0


def describe_lines(d: Any) -> list[str]:
    """A ParameterDescriptor as `ros2 param describe` prints it."""
    lines = [f'Parameter name: {d.name}', f'  Type: {TYPE_NAMES.get(d.type, "?")}']
    if d.description:
        lines.append(f'  Description: {d.description}')
    ranges = list(d.floating_point_range) + list(d.integer_range)
    if d.read_only or d.dynamic_typing or d.additional_constraints or ranges:
        lines.append('  Constraints:')
        if d.read_only:
            lines.append('    Read only: true')
        if d.dynamic_typing:
            lines.append('    Dynamic typing: true')
        if d.additional_constraints:
            lines.append(f'    Additional constraints: {d.additional_constraints}')
        for r in ranges:
            lines += [f'    Min value: {r.from_value}', f'    Max value: {r.to_value}']
            if r.step:
                lines.append(f'    Step: {r.step}')
    return lines


def cmd_param_describe(args: argparse.Namespace) -> int:
    p = _Params(args.node_name, 'describe')
    try:
        declared = set(_list_names(p))
        missing = [n for n in args.parameter_names if n not in declared]
        if missing:
            raise CliError(f'Parameter not set: {", ".join(missing)} (not declared by '
                           f'{p.node_name})', 1)
        descriptors = p.call(p.client.describe_parameters(args.parameter_names)).descriptors
    finally:
        p.close()
    for d in descriptors:
        for line in describe_lines(d):
            print(line)
    return 0
