"""The ROS graph in lockstep reproduces the in-process loop (training/loop.py) exactly.

Same seed, same scripted planner (policy: scripted, through the real planner node), same
command: the final RobotState of the three-process graph equals the in-process state to
1e-6 per component.
"""

from __future__ import annotations

from contextlib import ExitStack
import subprocess
import time

from gaitnet_common import ros_io
from gaitnet_control.controller import Controller
from gaitnet_msgs.msg import RobotState
from gaitnet_planner.scripted_policy import ScriptedPolicy
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
from gaitnet_training.loop import run_episode
from geometry_msgs.msg import Twist
from nodes import ros2_run, wait_log
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosutil import spinning_node, wait_for

DURATION = 2.5  # s of sim time: stand-up, settle and > 1 s of scripted walking
SPEED = 0.15
TERRAIN = {'kind': 'strip', 'void_density': 0.1, 'seed': 4}


def in_process() -> tuple[np.ndarray, int]:
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(**TERRAIN)))
    ctrl = Controller()
    result = run_episode(sim, ctrl, ScriptedPolicy(), [SPEED, 0.0, 0.0],
                         seed=TERRAIN['seed'], duration=DURATION)
    assert result.steps > 3, 'the scripted planner must have stepped'
    s = sim.state()
    return flat(s), result.steps


def flat(s) -> np.ndarray:
    return np.concatenate([s.base_pos, s.base_quat, s.base_lin_vel, s.base_ang_vel, s.q,
                           s.qd, s.foot_pos_base.ravel()])


@pytest.mark.parametrize('order', ['consumers_first', 'sim_first'])
def test_lockstep_graph_equals_in_process_loop(tmp_path, order: str) -> None:
    """sim_first: the sim starts alone and the others join late, so the lockstep re-sends
    (state, height map, status, action) must carry the run through without a difference."""
    expected, steps = in_process()
    final: list[RobotState] = []
    ticks = int(round(DURATION / 0.001))
    with spinning_node('parity_probe') as node:
        node.create_subscription(
            RobotState, 'gaitnet/robot_state',
            lambda m: final.append(m) if m.tick == ticks else None,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        pub = node.create_publisher(Twist, 'cmd_vel', 10)
        twist = Twist()
        twist.linear.x = SPEED
        node.create_timer(0.02, lambda: pub.publish(twist))
        common = {'mode': 'lockstep'}
        planner = dict(common, policy='scripted')
        controller = dict(common, wait_for_planner=True)
        sim = dict(common, max_duration=DURATION, **{f'terrain.{k}': v
                                                      for k, v in TERRAIN.items()})
        logs = {n: tmp_path / f'{n}.log' for n in ('sim', 'controller', 'planner')}
        with ExitStack() as stack:
            def start(name: str, pkg: str, exe: str, params: dict) -> subprocess.Popen:
                return stack.enter_context(ros2_run(pkg, exe, params, logs[name]))

            if order == 'sim_first':
                proc = start('sim', 'gaitnet_sim', 'sim', sim)
                wait_log(logs['sim'], 'sim ready', 60)
                time.sleep(1.0)
            start('controller', 'gaitnet_control', 'controller', controller)
            wait_log(logs['controller'], 'controller ready', 60)
            if order == 'sim_first':
                time.sleep(1.0)
            start('planner', 'gaitnet_planner', 'planner', planner)
            wait_log(logs['planner'], 'planner ready', 60)
            if order == 'consumers_first':
                wait_for(lambda: pub.get_subscription_count() >= 2, 20, 'cmd_vel subscribers')
                time.sleep(0.5)  # both nodes hold the command before the first tick
                proc = start('sim', 'gaitnet_sim', 'sim', sim)
            assert proc.wait(timeout=600) == 0, logs['sim'].read_text()[-3000:]
            wait_for(lambda: bool(final), 10, f'the state of tick {ticks}')
    got = flat(ros_io.msg_to_state(final[-1]))
    err = np.abs(got - expected)
    # On a failure, the node logs say whether a tick was skipped or an input came late.
    tails = '\n'.join(f'--- {n}.log:\n{logs[n].read_text()[-1500:]}' for n in logs)
    assert err.max() <= 1e-6, \
        f'max deviation {err.max():.3e} at component {err.argmax()}\n{tails}'
