"""The `ros2` subset's service, param and node-info verbs over real DDS."""

from __future__ import annotations

import dataclasses
import os
import subprocess

from gaitnet_control.config import ControllerConfig
from gaitnet_control.node import ControllerNodeConfig
from nodes import ros2_run, wait_log
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosutil import spinning_node, wait_for
from std_msgs.msg import UInt64
from std_srvs.srv import Trigger

ROS_OWN = ('use_sim_time', 'start_type_description_service')  # rclpy's, on every node


def ros2(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, GAITNET_ROS2_SUBSET='1')
    return subprocess.run(['ros2', *args], capture_output=True, text=True, timeout=timeout,
                          env=env)


def test_param_node_and_service_verbs_on_a_live_node() -> None:
    with spinning_node('cli_param_probe') as node:
        node.declare_parameter('gain', 1.5, ParameterDescriptor(
            description='a test gain',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=10.0)]))
        node.declare_parameter('label', 'abc')
        calls: list[int] = []

        def on_trigger(_req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
            calls.append(1)
            resp.success, resp.message = True, f'triggered {len(calls)}'
            return resp

        node.create_service(Trigger, 'cli_probe/trigger', on_trigger)

        listed = ros2('param', 'list', '/cli_param_probe')
        assert listed.returncode == 0, listed.stderr
        assert {'  gain', '  label', '  use_sim_time'} <= set(listed.stdout.splitlines())
        typed = ros2('param', 'list', '/cli_param_probe', '--param-type')
        assert '  gain (type: double)' in typed.stdout.splitlines(), typed.stdout

        got = ros2('param', 'get', '/cli_param_probe', 'gain')
        assert got.stdout.strip() == 'Double value is: 1.5', (got.stdout, got.stderr)
        assert ros2('param', 'get', '/cli_param_probe', 'label', '--hide-type').stdout \
            .strip() == 'abc'

        ok = ros2('param', 'set', '/cli_param_probe', 'gain', '3.25')
        assert ok.returncode == 0 and ok.stdout.strip() == 'Set parameter successful', ok.stderr
        assert node.get_parameter('gain').value == 3.25
        out_of_range = ros2('param', 'set', '/cli_param_probe', 'gain', '30.0')
        assert out_of_range.returncode == 1 and 'Set parameter failed' in out_of_range.stderr
        assert node.get_parameter('gain').value == 3.25  # a refused set changes nothing
        undeclared = ros2('param', 'set', '/cli_param_probe', 'nope', '1')
        assert undeclared.returncode == 1 and 'not declared' in undeclared.stderr

        described = ros2('param', 'describe', '/cli_param_probe', 'gain')
        assert described.stdout.splitlines() == [
            'Parameter name: gain', '  Type: double', '  Description: a test gain',
            '  Constraints:', '    Min value: 0.0', '    Max value: 10.0'], described.stdout

        info = ros2('node', 'info', '/cli_param_probe')
        assert info.returncode == 0, info.stderr
        lines = info.stdout.splitlines()
        assert lines[0] == '/cli_param_probe'
        servers = lines[lines.index('  Service Servers:') + 1:lines.index('  Service Clients:')]
        assert '    /cli_probe/trigger: std_srvs/srv/Trigger' in servers, info.stdout
        assert '    /cli_param_probe/set_parameters: rcl_interfaces/srv/SetParameters' in servers

        services = ros2('service', 'list', '-t')
        assert '/cli_probe/trigger [std_srvs/srv/Trigger]' in services.stdout.splitlines()

        called = ros2('service', 'call', '/cli_probe/trigger', 'std_srvs/srv/Trigger')
        assert called.returncode == 0, called.stderr
        assert 'requester: making request: std_srvs.srv.Trigger_Request()' in called.stdout
        assert "message='triggered 1'" in called.stdout and calls == [1]
        wrong_type = ros2('service', 'call', '/cli_probe/trigger', 'std_srvs/srv/Empty')
        assert wrong_type.returncode == 1 and 'has the type std_srvs/srv/Trigger' \
            in wrong_type.stderr
        assert calls == [1]


def test_bad_input_to_the_graph_verbs() -> None:
    cases = [
        (('param', 'get', '/no_such_node', 'x'), 'Node not found'),
        (('node', 'info', '/no_such_node'), 'Node not found'),
        (('service', 'call', '/x', 'gaitnet_msgs/srv/NoSuch', '{}'), 'is invalid'),
        (('service', 'call', '/x', 'gaitnet_msgs/srv/ResetSim', '{nope: 1}'),
         "no attribute 'nope'"),
        (('service', 'call', '/x', 'gaitnet_msgs/srv/ResetSim', '{seed: [1'), 'YAML'),
        (('service', 'call', '/no_such_service', 'std_srvs/srv/Trigger', '--timeout', '1'),
         'did not become available'),
    ]
    for args, message in cases:
        out = ros2(*args)
        assert out.returncode != 0 and message in out.stderr, (args, out.stderr)


def test_service_call_resets_the_running_sim(tmp_path) -> None:
    log = tmp_path / 'sim.log'
    episodes: list[int] = []
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
    params = {'mode': 'realtime', 'realtime_wait_for_command': False, 'terrain.kind': 'flat'}
    with spinning_node('cli_reset_probe') as node, ros2_run('gaitnet_sim', 'sim', params, log):
        node.create_subscription(UInt64, '/gaitnet/episode', lambda m: episodes.append(m.data),
                                 latched)
        wait_log(log, 'sim ready', 60)
        wait_for(lambda: bool(episodes), 20, 'the episode id')
        first = episodes[-1]
        out = ros2('service', 'call', '/gaitnet/reset', 'gaitnet_msgs/srv/ResetSim',
                   '{seed: 7, void_density: 0.1, terrain_kind: strip, level: 0}')
        assert out.returncode == 0, out.stderr
        assert 'success=True' in out.stdout, out.stdout
        assert "message='reset: strip, 10% voids, seed 7'" in out.stdout, out.stdout
        wait_for(lambda: episodes[-1] == first + 1, 20, 'the next episode after the reset')
        rejected = ros2('service', 'call', '/gaitnet/reset', 'gaitnet_msgs/srv/ResetSim',
                        '{terrain_kind: lava}')
        assert rejected.returncode == 0 and 'success=False' in rejected.stdout
        assert episodes[-1] == first + 1  # a rejected reset keeps the episode


def test_param_describe_shows_the_controller_torque_limit(tmp_path) -> None:
    log = tmp_path / 'controller.log'
    with ros2_run('gaitnet_control', 'controller', {'mode': 'lockstep'}, log):
        wait_log(log, 'controller ready', 60)
        out = ros2('param', 'describe', '/controller', 'torque_limit')
        assert out.returncode == 0, out.stderr
        lines = out.stdout.splitlines()
        assert lines[:2] == ['Parameter name: torque_limit', '  Type: double'], out.stdout
        assert any(line.startswith('  Description: ') for line in lines), out.stdout
        assert '    Min value: 0.0' in lines and any(line.startswith('    Max value: ')
                                                    for line in lines), out.stdout
        refused = ros2('param', 'set', '/controller', 'torque_limit', '10.0')
        assert refused.returncode == 1 and 'Set parameter failed' in refused.stderr
        got = ros2('param', 'get', '/controller', 'torque_limit')
        assert got.stdout.strip() == 'Double value is: 45.43', got.stdout
        # Every parameter of the node: typed, described, read-only; numbers with a range.
        listed = ros2('param', 'list', '/controller', '--param-type')
        assert listed.returncode == 0, listed.stderr
        names = [line.split()[0] for line in listed.stdout.splitlines()
                 if line.startswith('  ') and line.split()[0] not in ROS_OWN]
        fields = dataclasses.fields(ControllerNodeConfig) + dataclasses.fields(ControllerConfig)
        assert sorted(names) == sorted(f.name for f in fields)
        described = ros2('param', 'describe', '/controller', *names)
        assert described.returncode == 0, described.stderr
        blocks = described.stdout.split('Parameter name: ')[1:]
        assert len(blocks) == len(names)
        for block in blocks:
            kind = block.splitlines()[1]
            assert kind.startswith('  Type: ') and kind != '  Type: not set', block
            assert '  Description: ' in block and '    Read only: true' in block, block
            assert 'Dynamic typing' not in block, block
            if kind.split(': ')[1] in ('integer', 'double', 'integer array', 'double array'):
                assert '    Min value: ' in block and '    Max value: ' in block, block
