"""The sim node over real DDS: rates in sim time, reset, malformed commands, exit."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from gaitnet_common import ros_io
from gaitnet_common.constants import STAND_JOINT_POS
from gaitnet_common.types import JointCommand
from gaitnet_msgs.msg import HeightMap, RobotState
from gaitnet_msgs.msg import JointCommand as JointCommandMsg
from gaitnet_msgs.srv import ResetSim
from nodes import ros2_run, wait_log
import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosutil import publish_acked, spinning_node, wait_for


def stamp(m) -> float:
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def test_sim_publishes_state_at_1khz_and_heightmap_at_25hz_sim_time(tmp_path) -> None:
    log = tmp_path / 'sim.log'
    params = {'mode': 'realtime', 'realtime_wait_for_command': False, 'terrain.kind': 'flat'}
    states: list[RobotState] = []
    maps: list[HeightMap] = []
    with spinning_node('sim_rate_probe') as node:
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(RobotState, 'gaitnet/robot_state', states.append, qos)
        node.create_subscription(HeightMap, 'gaitnet/heightmap', maps.append, qos)
        with ros2_run('gaitnet_sim', 'sim', params, log):
            wait_log(log, 'sim ready', 60)
            wait_for(lambda: len(maps) >= 30, 30, '30 height maps')
        s = list(states)
        m = list(maps)
    span = stamp(s[-1]) - stamp(s[0])
    state_rate = (len(s) - 1) / span
    hm_rate = (len(m) - 1) / (stamp(m[-1]) - stamp(m[0]))
    assert state_rate >= 950.0, f'robot_state at {state_rate:.1f} Hz of sim time'
    assert abs(hm_rate - 25.0) < 0.5, f'heightmap at {hm_rate:.2f} Hz of sim time'
    assert all(x.tick % 40 == 0 for x in m)
    assert len(m[0].heights) == 4 * m[0].rows * m[0].cols


def _command(kp: float, n: int = 12, nan: bool = False) -> JointCommandMsg:
    c = JointCommand(q=np.array(STAND_JOINT_POS, dtype=float))
    c.kp[:] = kp
    c.kd[:] = 2.0
    msg = ros_io.command_to_msg(c, 0, 0.0)
    if n != 12:
        msg.position = msg.position[:n]
    if nan:
        msg.effort = [float('nan')] * 12
    return msg


def test_malformed_commands_rejected_previous_stays_and_reset_works(tmp_path) -> None:
    log = tmp_path / 'sim.log'
    # One command must hold the robot up for seconds: the command timeout is off here.
    params = {'mode': 'realtime', 'realtime_wait_for_command': False, 'terrain.kind': 'flat',
              'diagnostics_rate': 10.0, 'command_timeout': 0.0}
    states: list[RobotState] = []
    diags: list[DiagnosticArray] = []
    with spinning_node('sim_fault_probe') as node:
        node.create_subscription(RobotState, 'gaitnet/robot_state', states.append, 10)
        node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        pub = node.create_publisher(JointCommandMsg, 'gaitnet/joint_command', reliable)
        reset = node.create_client(ResetSim, 'gaitnet/reset')
        with ros2_run('gaitnet_sim', 'sim', params, log):
            wait_log(log, 'sim ready', 60)
            wait_for(lambda: pub.get_subscription_count() > 0, 10, 'the sim subscribing')
            # A stiff stand command holds the robot up (or stands it up again, if the sim
            # ran without a command for a while before it arrived).
            publish_acked(pub, _command(80.0), 30, 'the sim acknowledging the stand command')
            wait_for(lambda: bool(states), 30, 'a robot state')
            t_stand = stamp(states[-1]) + 2.0
            wait_for(lambda: stamp(states[-1]) > t_stand, 30, '2 s of standing')
            z_before = states[-1].base_pose.position.z
            assert z_before > 0.2, z_before
            pub.publish(_command(80.0, n=11))
            pub.publish(_command(80.0, nan=True))

            def sim_diag() -> dict[str, str]:
                for d in reversed(diags):
                    for st in d.status:
                        if st.name == 'gaitnet_sim':
                            return {kv.key: kv.value for kv in st.values}
                return {'rejected_commands': '0'}

            wait_for(lambda: int(sim_diag()['rejected_commands']) >= 2, 10,
                     'two rejections in /diagnostics')
            assert sim_diag()['last_rejection'].endswith(': effort contains NaN or inf')
            t_reject = stamp(states[-1])
            wait_for(lambda: stamp(states[-1]) > t_reject + 1.0, 30, '1 s more')
            z_after = states[-1].base_pose.position.z
            assert z_after > 0.2 and abs(z_after - z_before) < 0.02, (z_before, z_after)
            assert 'position has 11 values, expected 12' in log.read_text()  # logged reason

            assert reset.wait_for_service(timeout_sec=10)
            req = ResetSim.Request(seed=3, void_density=0.3, terrain_kind='strip', level=0)
            future = reset.call_async(req)
            wait_for(future.done, 20, 'the reset reply')
            assert future.result().success, future.result().message
            n = len(states)
            wait_for(lambda: len(states) > n + 10, 10, 'states after the reset')
            assert min(s.tick for s in states[n:]) < 500
            bad = reset.call_async(ResetSim.Request(seed=1, void_density=0.9,
                                                    terrain_kind='strip'))
            wait_for(bad.done, 20, 'the bad reset reply')
            assert not bad.result().success and 'void' in bad.result().message.lower()


def test_sim_exits_zero_after_max_duration(tmp_path) -> None:
    log = tmp_path / 'sim.log'
    params = {'mode': 'realtime', 'realtime_wait_for_command': False, 'max_duration': 0.5,
              'terrain.kind': 'flat'}
    with ros2_run('gaitnet_sim', 'sim', params, log) as proc:
        assert proc.wait(timeout=60) == 0
    assert 'sim stopped at t = 0.500 s' in log.read_text()
