"""End-to-end graph tests over real DDS (three processes)."""

from __future__ import annotations

import time

from gaitnet_msgs.msg import ControllerStatus, RobotState
from geometry_msgs.msg import Twist
from nodes import ros2_run, stop, wait_log
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosutil import spinning_node, wait_for


def sim_time(m: RobotState) -> float:
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def test_killing_the_planner_leaves_the_robot_standing_and_a_restart_resumes(tmp_path) -> None:
    """Sim and controller in lockstep without waiting for the planner; the planner (scripted,
    so no checkpoint is involved) decides on the latest state as it would in realtime."""
    logs = {n: tmp_path / f'{n}.log' for n in ('sim', 'controller', 'planner', 'planner2')}
    states: list[RobotState] = []
    statuses: list[ControllerStatus] = []
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    with spinning_node('graph_probe') as node:
        node.create_subscription(RobotState, 'gaitnet/robot_state',
                                 lambda m: states.append(m) if m.tick % 40 == 0 else None,
                                 reliable)
        node.create_subscription(ControllerStatus, 'gaitnet/controller_status',
                                 statuses.append, reliable)
        pub = node.create_publisher(Twist, 'cmd_vel', 10)
        twist = Twist()
        twist.linear.x = 0.1
        node.create_timer(0.02, lambda: pub.publish(twist))
        planner = {'mode': 'realtime', 'policy': 'scripted'}
        with ros2_run('gaitnet_control', 'controller', {'mode': 'lockstep'},
                      logs['controller']), \
                ros2_run('gaitnet_sim', 'sim', {'mode': 'lockstep', 'terrain.kind': 'flat'},
                         logs['sim']):
            with ros2_run('gaitnet_planner', 'planner', planner, logs['planner']) as proc:
                wait_log(logs['planner'], 'planner ready', 60)
                wait_for(lambda: bool(statuses) and statuses[-1].accepted_actions >= 6, 120,
                         'the robot walking (6 steps)')
                stop(proc)  # the planner dies mid-run
            steps_at_kill = statuses[-1].accepted_actions
            x_kill, t_kill = states[-1].base_pose.position.x, sim_time(states[-1])
            wait_for(lambda: sim_time(states[-1]) > t_kill + 1.5, 120, '1.5 s without planner')
            x_mid = states[-1].base_pose.position.x
            wait_for(lambda: sim_time(states[-1]) > t_kill + 3.0, 120, '3 s without planner')
            assert statuses[-1].accepted_actions <= steps_at_kill + 1  # one may be in flight
            assert statuses[-1].mode == ControllerStatus.MODE_WALK, statuses[-1].mode_reason
            assert states[-1].base_pose.position.z > 0.24
            # It settles over its support (<= support_lead_limit 0.08 m ahead) and stands.
            assert abs(states[-1].base_pose.position.x - x_kill) < 0.13
            assert abs(states[-1].base_pose.position.x - x_mid) < 0.01
            with ros2_run('gaitnet_planner', 'planner', planner, logs['planner2']):
                wait_log(logs['planner2'], 'planner ready', 60)
                wait_for(lambda: statuses[-1].accepted_actions >= steps_at_kill + 6, 120,
                         'walking again (6 more steps)')
                time.sleep(0.5)
            assert states[-1].base_pose.position.z > 0.24
            assert states[-1].base_pose.position.x > x_kill + 0.02
