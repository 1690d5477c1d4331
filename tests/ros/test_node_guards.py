"""Guarded node inputs over real DDS: forged ticks from a second publisher, absurd height
maps, /cmd_vel limits, resets only through /gaitnet/reset (also in lockstep), a stray first
state after an episode change, and parameters refused at start and at runtime."""

from __future__ import annotations

import math
import subprocess

from diagnostic_msgs.msg import DiagnosticArray
from gaitnet_common import ros_io
from gaitnet_common.types import HeightMap
from gaitnet_common.types import RobotState as CoreState
from gaitnet_msgs.msg import ControllerStatus, RobotState
from gaitnet_msgs.msg import HeightMap as HeightMapMsg
from gaitnet_msgs.srv import ResetSim
from geometry_msgs.msg import Twist
from nodes import ros2_run, wait_log
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosutil import publish_acked, spinning_node, wait_for
from std_msgs.msg import UInt64


def diag_of(diags: list[DiagnosticArray], name: str) -> dict[str, str]:
    for d in reversed(diags):
        for st in d.status:
            if st.name == name:
                return {kv.key: kv.value for kv in st.values}
    return {}


def count(diags: list[DiagnosticArray], name: str, key: str) -> int:
    return int(diag_of(diags, name).get(key, '0'))


def heightmap(rows: int = 25, cols: int = 25, resolution: float = 0.015,
              tick: int = 0) -> HeightMapMsg:
    hm = HeightMap(heights=np.zeros((4, rows, cols), np.float32),
                   valid=np.ones((4, rows, cols), bool), centers=np.zeros((4, 2)), yaw=0.0,
                   resolution=resolution, tick=tick)
    return ros_io.heightmap_to_msg(hm, 0.0)


@pytest.mark.slow
def test_forged_inputs_are_rejected_and_the_robot_stays_up(tmp_path) -> None:
    logs = {n: tmp_path / f'{n}.log' for n in ('sim', 'controller', 'planner')}
    states: list[RobotState] = []
    statuses: list[ControllerStatus] = []
    diags: list[DiagnosticArray] = []
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    lock = {'mode': 'lockstep'}
    with spinning_node('guard_probe') as node:
        node.create_subscription(RobotState, 'gaitnet/robot_state', states.append, reliable)
        node.create_subscription(ControllerStatus, 'gaitnet/controller_status',
                                 statuses.append, reliable)
        node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 100)
        forge = node.create_publisher(RobotState, 'gaitnet/robot_state', reliable)
        hm_pub = node.create_publisher(HeightMapMsg, 'gaitnet/heightmap', 10)
        vel = node.create_publisher(Twist, 'cmd_vel', 10)
        reset = node.create_client(ResetSim, 'gaitnet/reset')
        with ros2_run('gaitnet_sim', 'sim', {**lock, 'terrain.kind': 'flat'}, logs['sim']), \
                ros2_run('gaitnet_control', 'controller', lock, logs['controller']) as ctrl, \
                ros2_run('gaitnet_planner', 'planner', {**lock, 'policy': 'single_leg'},
                         logs['planner']) as planner:
            wait_log(logs['controller'], 'controller ready', 60)
            wait_for(lambda: any(s.mode == s.MODE_WALK for s in statuses), 90, 'WALK mode')
            wait_for(lambda: forge.get_subscription_count() >= 2, 10, 'subscribers')
            # the probe's own reader of robot_state may match the sim after WALK is seen
            wait_for(lambda: len(states) > 0, 30, 'a robot_state at the probe')

            def sim_time() -> float:
                return ros_io.stamp_to_sec(states[-1].header.stamp)

            def runs_on(seconds: float, what: str) -> None:
                t = sim_time()
                wait_for(lambda: sim_time() > t + seconds, 60, what)

            # A far-future tick and a tick 0 with absurd joint angles from a second
            # publisher: rejected or ignored; the lockstep graph keeps running.
            bad = states[-1]
            bad.joint_position = [2.5] * 12
            bad.tick = states[-1].tick + 10**6
            forge.publish(bad)
            wait_for(lambda: count(diags, 'gaitnet_control',
                                   'rejected_robot_state_far_future') >= 1, 10,
                     'the far-future state counted')
            bad.tick = 0
            forge.publish(bad)
            runs_on(0.5, 'the graph running on after forged states')
            assert not any(s.mode == s.MODE_STANDUP for s in statuses[-10:])
            assert states[-1].base_pose.position.z > 0.2

            # Height maps with an absurd resolution and a wrong grid: rejected by both.
            hm_pub.publish(heightmap(resolution=1e-310))
            hm_pub.publish(heightmap(rows=10, cols=10))
            for name in ('gaitnet_control', 'gaitnet_planner'):
                wait_for(lambda n=name: count(diags, n, 'rejected_heightmap') >= 2, 10,
                         f'{name} rejecting the height maps')
            # /cmd_vel: 2 m/s is clamped to 0.2 m/s, NaN is rejected.
            vel.publish(Twist())
            fast = Twist()
            fast.linear.x = 2.0
            vel.publish(fast)
            nan = Twist()
            nan.angular.z = math.nan
            vel.publish(nan)
            for name in ('gaitnet_control', 'gaitnet_planner'):
                wait_for(lambda n=name: count(diags, n, 'cmd_vel_clamped') >= 1
                         and count(diags, n, 'rejected_cmd_vel') >= 1, 10,
                         f'{name} clamping and rejecting /cmd_vel')
            vel.publish(Twist())
            runs_on(0.5, 'the graph running on after bad inputs')
            assert ctrl.poll() is None and planner.poll() is None
            assert states[-1].base_pose.position.z > 0.2

            # /gaitnet/reset in lockstep: a new episode for every node, the graph goes on.
            episode = int(diag_of(diags, 'gaitnet_control')['episode'])
            assert reset.wait_for_service(timeout_sec=10)
            future = reset.call_async(
                ResetSim.Request(seed=-1, void_density=-1.0, terrain_kind='', level=0))
            wait_for(future.done, 20, 'the reset reply')
            assert future.result().success, future.result().message
            wait_for(lambda: diag_of(diags, 'gaitnet_control').get('episode')
                     == str(episode + 1), 20, 'the controller in the next episode')
            wait_for(lambda: states[-1].tick > 500 and states[-1].tick < 10**5, 60,
                     '0.5 s of the new episode')
            assert ctrl.poll() is None and planner.poll() is None
    ctrl_log = logs['controller'].read_text()
    assert f'sim episode {episode + 1}: controller reset' in ctrl_log
    assert ctrl_log.count('rejected heightmap') <= 2  # one line per cause per second


@pytest.mark.slow
def test_bad_parameters_are_refused_at_start() -> None:
    cases = [('gaitnet_control', 'controller', 'torque_limit', '-10.0'),
             ('gaitnet_control', 'controller', 'tilt_limit', 'nan'),
             ('gaitnet_control', 'controller', 'cmd_vel_limits', '[0.2, -1.0, 0.4]'),
             ('gaitnet_planner', 'planner', 'heightmap_rows', '0'),
             ('gaitnet_sim', 'sim', 'command_timeout', '-1.0')]
    procs = [subprocess.Popen(['ros2', 'run', pkg, exe, '--ros-args', '-p', f'{k}:={v}'],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for pkg, exe, k, v in cases]
    for (_, exe, name, value), proc in zip(cases, procs):
        out, _ = proc.communicate(timeout=90)
        assert proc.returncode != 0, f'{exe} started with {name}:={value}:\n{out[-2000:]}'
        assert name in out, out[-2000:]


def test_runtime_parameter_changes_are_refused(tmp_path) -> None:
    log = tmp_path / 'controller.log'
    with spinning_node('param_probe') as node, \
            ros2_run('gaitnet_control', 'controller', {'mode': 'realtime'}, log):
        wait_log(log, 'controller ready', 60)
        client = node.create_client(SetParameters, '/controller/set_parameters')
        assert client.wait_for_service(timeout_sec=20)
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=5.0)
        future = client.call_async(SetParameters.Request(
            parameters=[Parameter(name='torque_limit', value=value)]))
        wait_for(future.done, 20, 'the set_parameters reply')
        result = future.result().results[0]
        assert not result.successful and 'read-only' in result.reason


def test_a_stray_first_state_after_an_episode_change_cannot_capture_the_stream(
        tmp_path) -> None:
    """A new episode starts at tick 0: a replayed state of the old episode arriving first is
    rejected (far future of tick 0) and the live stream from tick 0 is followed."""
    log = tmp_path / 'controller.log'
    diags: list[DiagnosticArray] = []
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)

    def state(tick: int) -> RobotState:
        return ros_io.state_to_msg(CoreState(tick=tick, time=tick * 1e-3))

    def controller_tick() -> str:
        return diag_of(diags, 'gaitnet_control').get('tick', '')

    with spinning_node('episode_probe') as node, \
            ros2_run('gaitnet_control', 'controller', {'mode': 'realtime'}, log):
        node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 100)
        states = node.create_publisher(RobotState, 'gaitnet/robot_state', reliable)
        episodes = node.create_publisher(UInt64, 'gaitnet/episode', latched)
        wait_log(log, 'controller ready', 60)
        wait_for(lambda: states.get_subscription_count() >= 1
                 and episodes.get_subscription_count() >= 1, 20, 'the controller subscribing')
        publish_acked(episodes, UInt64(data=7), 20, 'episode 7')
        # joining a running stream: its first tick is taken as it comes
        for tick in range(5000, 5010):
            publish_acked(states, state(tick), 20, f'state {tick}')
        wait_for(lambda: controller_tick() == '5009', 20, 'the controller at tick 5009')
        publish_acked(episodes, UInt64(data=8), 20, 'episode 8')
        wait_log(log, 'sim episode 8: controller reset', 20)
        publish_acked(states, state(5010), 20, 'the stray state of the old episode')
        for tick in range(10):
            publish_acked(states, state(tick), 20, f'state {tick} of episode 8')
        wait_for(lambda: controller_tick() == '9', 20, 'the controller following episode 8')
        d = diag_of(diags, 'gaitnet_control')
    assert d['rejected_robot_state_far_future'] == '1', d
    assert 'rejected_robot_state_out_of_order' not in d, d
