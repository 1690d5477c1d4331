"""Topic names and marker QoS over real DDS, with every node under a namespace.

/clock and /diagnostics are absolute (they stay put under `__ns`), the graph's own topics
move with the namespace, the sim's terrain markers are transient local (a viewer started
after the sim still gets them) and the planner's markers are a separate, volatile topic.
"""

from __future__ import annotations

from nodes import ros2_run, wait_log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from rosutil import spinning_node, wait_for
from visualization_msgs.msg import MarkerArray

NS = '/gaitnet_ns_test'


def test_namespaced_graph_keeps_clock_and_diagnostics_absolute(tmp_path) -> None:
    remaps = [f'__ns:={NS}']
    sim_params = {'mode': 'realtime', 'realtime_wait_for_command': False,
                  'terrain.kind': 'flat'}
    with ros2_run('gaitnet_sim', 'sim', sim_params, tmp_path / 'sim.log', remaps), \
            ros2_run('gaitnet_planner', 'planner', {'mode': 'lockstep', 'policy': 'single_leg'},
                     tmp_path / 'planner.log', remaps), \
            ros2_run('gaitnet_control', 'controller', {'mode': 'lockstep'},
                     tmp_path / 'controller.log', remaps):
        wait_log(tmp_path / 'sim.log', 'sim ready', 90)
        # A viewer that starts after the sim published the terrain (once, at start).
        with spinning_node('late_viewer') as node:
            terrain: list[MarkerArray] = []
            clocks: list[Clock] = []
            latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                 reliability=ReliabilityPolicy.RELIABLE)
            node.create_subscription(MarkerArray, f'{NS}/gaitnet/terrain_markers',
                                     terrain.append, latched)
            node.create_subscription(Clock, '/clock', clocks.append, 10)
            wait_for(lambda: bool(terrain), 30, 'the latched terrain markers')
            wait_for(lambda: bool(clocks), 30, 'a /clock message')
            boxes = [m for m in terrain[0].markers if m.action == m.ADD]
            assert boxes, 'the terrain markers hold no boxes'

            def publishers(topic: str) -> dict[str, list]:
                out: dict[str, list] = {}
                for info in node.get_publishers_info_by_topic(topic):
                    out.setdefault(info.node_name, []).append(info)
                return out

            wait_for(lambda: {'sim', 'planner', 'controller'} <= set(publishers('/diagnostics')),
                     60, 'the three nodes publishing /diagnostics')
            for info in (i for v in publishers('/diagnostics').values() for i in v):
                assert info.node_namespace == NS
            assert set(publishers('/clock')) == {'sim'}
            names = {n for n, _ in node.get_topic_names_and_types()}
            assert f'{NS}/clock' not in names and f'{NS}/diagnostics' not in names, names
            assert f'{NS}/gaitnet/robot_state' in names, names
            assert '/gaitnet/markers' not in names and f'{NS}/gaitnet/markers' not in names
            sim_markers = publishers(f'{NS}/gaitnet/terrain_markers')
            assert set(sim_markers) == {'sim'}
            assert sim_markers['sim'][0].qos_profile.durability == \
                DurabilityPolicy.TRANSIENT_LOCAL
            wait_for(lambda: bool(publishers(f'{NS}/gaitnet/planner_markers')), 30,
                     'the planner markers publisher')
            planner_markers = publishers(f'{NS}/gaitnet/planner_markers')
            assert set(planner_markers) == {'planner'}
            assert planner_markers['planner'][0].qos_profile.durability == \
                DurabilityPolicy.VOLATILE
