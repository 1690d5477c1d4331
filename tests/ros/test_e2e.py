"""The whole graph with the shipped baseline, recorded, and the bag replayed into a planner.

1. sim + controller + planner (single_leg, the shipped cost-map network) in lockstep for
   6 s of sim time on flat ground at 0.1 m/s, recorded with `ros2 bag record -a`: the robot
   stays up, moves forward, and the bag holds every topic of the graph.
2. That bag played back (state, height map, status, command) into a lone planner node
   reproduces the recorded decisions, tick by tick.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess

from diagnostic_msgs.msg import DiagnosticArray
from gaitnet_msgs.msg import FootstepAction
from gaitnet_tools.bringup import Graph, GraphConfig
from gaitnet_training.bagio import info, read_messages
from geometry_msgs.msg import Twist
from nodes import ros2_run, wait_log
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosutil import spinning_node, wait_for

DURATION = 6.0
GRAPH_TOPICS = ('/clock', '/cmd_vel', '/joint_states', '/odom', '/diagnostics',
                '/gaitnet/robot_state', '/gaitnet/planner_state', '/gaitnet/heightmap',
                '/gaitnet/joint_command',
                '/gaitnet/footstep_action', '/gaitnet/footstep_candidates',
                '/gaitnet/controller_status', '/gaitnet/terrain_markers',
                '/gaitnet/planner_markers')


@pytest.fixture(scope='module')
def demo_bag(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp('e2e')
    bag = tmp / 'bag'
    recorder = subprocess.Popen(['ros2', 'bag', 'record', '-a', '-o', str(bag)],
                                stdout=(tmp / 'record.log').open('w'),
                                stderr=subprocess.STDOUT)
    cfg = GraphConfig(mode='lockstep', terrain='flat', void_density=0.0, seed=1,
                      duration=DURATION, policy='single_leg', log_dir=tmp / 'logs')
    graph = Graph(cfg)
    with spinning_node('e2e_cmd') as node:
        pub = node.create_publisher(Twist, 'cmd_vel', 10)
        twist = Twist()
        twist.linear.x = 0.1
        node.create_timer(0.02, lambda: pub.publish(twist))
        try:
            wait_log(tmp / 'record.log', 'Recording', 30)
            graph.start()
            node_name, code = graph.wait(timeout=900)
            assert (node_name, code) == ('sim', 0), graph.tail(node_name)
        finally:
            graph.stop()
            recorder.send_signal(signal.SIGINT)
            recorder.wait(timeout=30)
    return bag


def test_graph_walks_with_the_shipped_baseline_and_records_every_topic(demo_bag) -> None:
    summary = info(demo_bag)
    for topic in GRAPH_TOPICS:
        assert topic in summary.topics, f'{topic} missing from the bag: {summary.topics}'
    states = [m.msg for m in read_messages(demo_bag, ['/gaitnet/robot_state'])]
    assert states[-1].header.stamp.sec >= DURATION - 1
    z = [s.base_pose.position.z for s in states[::50]]
    assert min(z[50:]) > 0.2, 'the robot fell'
    x0 = states[0].base_pose.position.x
    assert states[-1].base_pose.position.x > x0 + 0.1, 'the robot did not move forward'
    actions = [m.msg for m in read_messages(demo_bag, ['/gaitnet/footstep_action'])]
    assert sum(a.leg >= 0 for a in actions) >= 10
    diags = [m.msg for m in read_messages(demo_bag, ['/diagnostics'])]
    sim_terms = [kv.value for d in diags for s in d.status if s.name == 'gaitnet_sim'
                 for kv in s.values if kv.key == 'termination']
    assert sim_terms and not any(sim_terms), sim_terms


def test_replayed_bag_reproduces_the_planner_decisions(demo_bag, tmp_path) -> None:
    # `record -a` subscribes to each topic as it discovers it, so under load the bag can
    # miss the first messages of one topic but not of another (seen: heightmap 0 missing,
    # action 0 recorded). A replay can only reproduce a decision whose inputs are in the bag.
    actions = {m.msg.tick: m.msg for m in read_messages(demo_bag, ['/gaitnet/footstep_action'])}
    inputs = [{m.msg.tick for m in read_messages(demo_bag, [topic])} for topic in
              ('/gaitnet/heightmap', '/gaitnet/planner_state', '/gaitnet/controller_status')]
    recorded = {t: a for t, a in actions.items() if all(t in ticks for ticks in inputs)}
    heightmaps = len(inputs[0])
    assert len(recorded) >= 0.9 * heightmaps, (len(recorded), len(actions), heightmaps)
    got: dict[int, FootstepAction] = {}
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    log = tmp_path / 'planner.log'
    planner_diags: list[DiagnosticArray] = []
    with spinning_node('replay_probe') as node:
        node.create_subscription(FootstepAction, 'gaitnet/footstep_action',
                                 lambda m: got.setdefault(m.tick, m), reliable)
        # Created after the action subscription, so the planner learns of it later (DDS
        # announces a participant's endpoints in order): once the planner's 1 Hz
        # diagnostics arrive here, its action publisher has matched the probe too, and no
        # decision is published before the probe can receive it (volatile: none would be
        # re-sent to a subscription matched later). This replaces a fixed 1 s sleep.
        node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: planner_diags.append(m) if any(
                st.name == 'gaitnet_planner' for st in m.status) else None, 10)
        params = {'mode': 'lockstep', 'policy': 'single_leg', 'seed': 1}
        with ros2_run('gaitnet_planner', 'planner', params, log):
            wait_log(log, 'planner ready', 60)
            wait_for(lambda: bool(planner_diags), 30,
                     'the planner matching the probe (its diagnostics arriving)')
            play = subprocess.run(
                ['ros2', 'bag', 'play', str(demo_bag), '--rate', '0.25',
                 '--wait-for-subscribers', '20', '--topics', '/gaitnet/planner_state',
                 '/gaitnet/heightmap', '/gaitnet/controller_status', '/cmd_vel'],
                capture_output=True, text=True, timeout=600, env=dict(os.environ))
            assert play.returncode == 0, play.stderr
            wait_for(lambda: set(recorded) <= set(got), 30,
                     f'the {len(recorded)} recorded decisions (have {len(got)}, missing '
                     f'{sorted(set(recorded) - set(got))[:10]}); '
                     f'{play.stdout[-500:]} {play.stderr[-500:]} {log.read_text()[-1000:]}')
    assert set(recorded) <= set(got), sorted(set(recorded) - set(got))[:10]
    for tick, a in recorded.items():
        b = got[tick]
        assert (b.leg, b.dx, b.dy, b.swing_duration) == (a.leg, a.dx, a.dy, a.swing_duration), \
            f'tick {tick}: replay {b} vs recorded {a}'


