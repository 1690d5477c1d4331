"""The controller node with the sim over real DDS: standing, faults, stale state."""

from __future__ import annotations

import math
import os
import signal
import time

from gaitnet_msgs.msg import ControllerStatus, FootstepAction, RobotState
from nodes import ros2_run, wait_log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosutil import spinning_node, wait_for
from std_msgs.msg import UInt64


def test_stands_rejects_bad_actions_and_damps_on_stale_state(tmp_path) -> None:
    sim_log, ctrl_log = tmp_path / 'sim.log', tmp_path / 'controller.log'
    statuses: list[ControllerStatus] = []
    states: list[RobotState] = []
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    with spinning_node('controller_probe') as node:
        node.create_subscription(ControllerStatus, 'gaitnet/controller_status',
                                 statuses.append, reliable)
        node.create_subscription(RobotState, 'gaitnet/robot_state', states.append, 10)
        pub = node.create_publisher(FootstepAction, 'gaitnet/footstep_action', reliable)
        episode_pub = node.create_publisher(UInt64, 'gaitnet/episode', QoSProfile(
            depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
            reliability=ReliabilityPolicy.RELIABLE))
        # Lockstep, so the test holds however loaded the machine is; the watchdog is the
        # realtime one, switched on for lockstep here, on wall time alone (no sim clock: a
        # frozen sim would otherwise be held, tests/ros/test_realtime_hold.py) with a
        # stale timeout below the freeze and above the gaps a loaded machine makes (those
        # are holds).
        ctrl_params = {'mode': 'lockstep', 'watchdog_in_lockstep': True,
                       'sim_clock_topic': "''", 'stale_timeout': 0.4}
        with ros2_run('gaitnet_control', 'controller', ctrl_params, ctrl_log) as ctrl, \
                ros2_run('gaitnet_sim', 'sim', {'mode': 'lockstep', 'terrain.kind': 'flat'},
                         sim_log) as sim:
            wait_log(ctrl_log, 'controller ready', 60)
            wait_for(lambda: any(s.mode == s.MODE_WALK for s in statuses), 60, 'WALK mode')
            wait_for(lambda: pub.get_subscription_count() > 0, 10, 'controller subscribing')
            # the probe's own reader of robot_state may match the sim after WALK is seen
            wait_for(lambda: len(states) > 0, 30, 'a robot_state at the probe')
            z_walk = states[-1].base_pose.position.z
            assert 0.25 < z_walk < 0.32, z_walk

            # Faults: NaN offset, duration out of range, then a valid swing of FL and a
            # second action for FL while it swings.
            def action(leg: int, dx: float = 0.0, duration: float = 0.25) -> FootstepAction:
                return FootstepAction(leg=leg, dx=dx, dy=0.0, swing_duration=duration)

            def expect_reject(a: FootstepAction, why: str) -> None:
                before = statuses[-1].rejected_actions
                pub.publish(a)
                wait_for(lambda: statuses[-1].rejected_actions == before + 1, 10, why)
                assert why in statuses[-1].last_reject_reason, statuses[-1].last_reject_reason

            expect_reject(action(0, dx=math.nan), 'finite')
            expect_reject(action(1, duration=0.5), 'duration')
            accepted = statuses[-1].accepted_actions
            pub.publish(action(0, dx=0.03, duration=0.3))
            pub.publish(action(3, dx=0.03, duration=0.3))
            wait_for(lambda: statuses[-1].accepted_actions == accepted + 2, 10,
                     f'two swings {statuses[-1]}')
            expect_reject(action(0, dx=0.03), 'already in swing')
            expect_reject(action(1, dx=0.03), 'legs already in swing')  # a third leg
            t_now = states[-1].header.stamp.sec + states[-1].header.stamp.nanosec * 1e-9
            wait_for(lambda: states[-1].header.stamp.sec + states[-1].header.stamp.nanosec * 1e-9
                     > t_now + 1.0, 30, '1 s of sim time')
            assert states[-1].base_pose.position.z > 0.22  # robot unaffected

            # Stale state: freeze the sim process for 0.7 s -> DAMPING; resume -> stands.
            os.kill(sim.pid, signal.SIGSTOP)
            time.sleep(0.7)
            os.kill(sim.pid, signal.SIGCONT)
            wait_for(lambda: any(s.mode == s.MODE_DAMPING for s in statuses[-20:]), 10,
                     'DAMPING after the stale period')
            n = len(statuses)
            wait_for(lambda: any(s.mode in (s.MODE_STAND, s.MODE_WALK)
                                 for s in statuses[n:]), 30, 'standing again')
            time.sleep(1.0)
            assert states[-1].base_pose.position.z > 0.22

            # A new episode while no state comes (a sim rebuilding its terrain): the watchdog
            # waits for the episode's first state, as at start-up. It neither damps nor
            # publishes a command for the tick before the first (-1, which ended the node).
            damping_lines = ctrl_log.read_text().count('damping mode')
            os.kill(sim.pid, signal.SIGSTOP)
            episode_pub.publish(UInt64(data=987_654_321))
            wait_log(ctrl_log, 'sim episode 987654321: controller reset', 10)
            time.sleep(0.8)  # twice stale_timeout
            os.kill(sim.pid, signal.SIGCONT)
            time.sleep(0.5)
            assert ctrl.poll() is None, ctrl_log.read_text()[-2000:]
            assert ctrl_log.read_text().count('damping mode') == damping_lines
    assert 'damping mode' in ctrl_log.read_text()
