"""The `ros2` subset over real DDS: run, topic list/echo/hz/info/pub, interface show, node list."""

from __future__ import annotations

import os
import subprocess
import sys

from geometry_msgs.msg import Twist
import pytest
from rosutil import spinning_node, wait_for
from std_msgs.msg import String


def ros2(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, GAITNET_ROS2_SUBSET='1')
    return subprocess.run(['ros2', *args], capture_output=True, text=True, timeout=timeout,
                          env=env)


def test_interface_show_lists_fields() -> None:
    out = ros2('interface', 'show', 'gaitnet_msgs/msg/FootstepAction')
    assert out.returncode == 0, out.stderr
    for field in ('std_msgs/Header header', 'int8 leg', 'float32 dx', 'float32 dy',
                  'float32 swing_duration'):
        assert field in out.stdout
    # nested definitions are expanded with a tab indent, as ros2cli does
    assert '\tbuiltin_interfaces/Time stamp' in out.stdout


@pytest.mark.parametrize('args, message', [
    (('interface', 'show', 'gaitnet_msgs/msg/NoSuchType'), 'Could not find'),
    (('interface', 'show', 'not_a_package/msg/X'), "Unknown package 'not_a_package'"),
    (('run', 'no_such_pkg', 'exe'), "Package 'no_such_pkg' not found"),
    (('run', 'gaitnet_sim', 'no_such_exe'), 'No executable found'),
    (('topic', 'pub', '/x', 'gaitnet_msgs/msg/Nope', '{}'), 'is invalid'),
    (('topic', 'pub', '/x', 'geometry_msgs/msg/Twist', '{linear: {x: [1'), 'YAML'),
    (('topic', 'pub', '/x', 'geometry_msgs/msg/Twist', '{linear: {q: 1}}'), "no attribute 'q'"),
    (('launch', 'x'), 'not supported'),
])
def test_bad_input_gives_clear_error_and_nonzero_exit(args: tuple[str, ...],
                                                      message: str) -> None:
    out = ros2(*args)
    assert out.returncode != 0
    assert message in out.stderr, out.stderr


def test_unsupported_verb_exits_2() -> None:
    assert ros2('doctor').returncode == 2


def test_topic_tools_against_a_live_publisher() -> None:
    with spinning_node('cli_test_talker') as node:
        pub = node.create_publisher(String, 'cli_test/chatter', 10)
        timer = node.create_timer(0.01, lambda: pub.publish(String(data='hello')))
        listed = ros2('topic', 'list', '-t')
        assert '/cli_test/chatter [std_msgs/msg/String]' in listed.stdout, listed.stdout
        echo = ros2('topic', 'echo', '/cli_test/chatter', '--once')
        assert echo.returncode == 0 and 'data: hello' in echo.stdout and '---' in echo.stdout
        field = ros2('topic', 'echo', '/cli_test/chatter', '--once', '--field', 'data')
        assert field.stdout.splitlines()[0] == 'hello', field.stdout
        info = ros2('topic', 'info', '/cli_test/chatter', '-v')
        assert 'Type: std_msgs/msg/String' in info.stdout and 'Publisher count: 1' in info.stdout
        assert 'Node name: cli_test_talker' in info.stdout
        hz = ros2('topic', 'hz', '/cli_test/chatter', '--wall-time', '--count', '2')
        rates = [float(line.split(':')[1]) for line in hz.stdout.splitlines()
                 if line.startswith('average rate')]
        assert rates and 50.0 < rates[-1] < 150.0, hz.stdout
        nodes = ros2('node', 'list')
        assert '/cli_test_talker' in nodes.stdout
        node.destroy_timer(timer)


def test_topic_pub_once_is_received() -> None:
    got: list[Twist] = []
    with spinning_node('cli_test_listener') as node:
        node.create_subscription(Twist, '/cmd_vel', got.append, 10)
        out = ros2('topic', 'pub', '/cmd_vel', 'geometry_msgs/msg/Twist',
                   '{linear: {x: 0.1}}', '--once')
        assert out.returncode == 0, out.stderr
        wait_for(lambda: bool(got), 5.0, 'the published Twist')
    assert got[0].linear.x == pytest.approx(0.1)


def test_ros2_run_starts_an_installed_executable() -> None:
    # `ros2 run` resolves lib/<pkg>/<exe> through the ament index and execs it.
    out = ros2('run', 'gaitnet_tools', 'bringup', '--help')
    assert out.returncode == 0, out.stderr
    assert 'usage' in out.stdout.lower()


def test_subset_hands_over_to_a_real_ros2cli(tmp_path) -> None:
    fake = tmp_path / 'ros2'
    fake.write_text('#!/bin/sh\necho real-ros2cli "$@"\n')
    fake.chmod(0o755)
    env = dict(os.environ)
    env.pop('GAITNET_ROS2_SUBSET', None)
    env['PATH'] = f'{os.environ["PATH"]}{os.pathsep}{tmp_path}'
    out = subprocess.run(['ros2', 'topic', 'list'], capture_output=True, text=True, env=env,
                         timeout=30)
    assert out.stdout.strip() == 'real-ros2cli topic list', (out.stdout, out.stderr, sys.path)


def test_topic_list_and_hz_with_the_sim_node_running(tmp_path) -> None:
    from nodes import ros2_run, wait_log

    log = tmp_path / 'sim.log'
    params = {'mode': 'realtime', 'realtime_wait_for_command': False, 'terrain.kind': 'flat'}
    with ros2_run('gaitnet_sim', 'sim', params, log):
        wait_log(log, 'sim ready', 60)
        listed = ros2('topic', 'list')
        for topic in ('/clock', '/gaitnet/robot_state', '/gaitnet/heightmap', '/joint_states',
                      '/odom', '/gaitnet/terrain_markers', '/diagnostics'):
            assert topic in listed.stdout.splitlines(), listed.stdout
        hz = ros2('topic', 'hz', '/gaitnet/heightmap', '--use-sim-time', '--count', '3',
                  timeout=60)
        rates = [float(line.split(':')[1]) for line in hz.stdout.splitlines()
                 if line.startswith('average rate')]
        assert rates and abs(rates[-1] - 25.0) < 2.0, hz.stdout


def test_env_sh_without_a_build_fails_clearly(tmp_path) -> None:
    from pathlib import Path
    import shutil

    root = Path(__file__).resolve().parents[2]
    shutil.copy(root / 'env.sh', tmp_path / 'env.sh')
    (tmp_path / '.venv' / 'bin').mkdir(parents=True)
    (tmp_path / '.venv' / 'bin' / 'activate').write_text('')
    out = subprocess.run(['bash', '-c', f'source {tmp_path}/env.sh'], capture_output=True,
                         text=True, timeout=30)
    assert out.returncode != 0
    assert 'the workspace is not built' in out.stderr and 'make setup' in out.stderr
    (tmp_path / '.venv' / 'bin' / 'activate').unlink()
    out = subprocess.run(['bash', '-c', f'source {tmp_path}/env.sh'], capture_output=True,
                         text=True, timeout=30)
    assert out.returncode != 0 and 'no virtual environment' in out.stderr
