"""The three nodes turn the robot on command: sim + controller + planner (the shipped default
policy) in lockstep on flat ground, 0.05 m/s forward and 0.3 rad/s on /cmd_vel. In 12 s of
sim time the base turns >= 2 rad (issue #24), stays up (trunk tilt below the thesis' 20 deg
bad_orientation limit, base above its 0.15 m), and the sim ends without a termination."""

from __future__ import annotations

import math
import threading

from diagnostic_msgs.msg import DiagnosticArray
from gaitnet_common.geometry import quat_to_mat, yaw_of
from gaitnet_sim.protocol import THESIS_MAX_TILT, THESIS_MIN_BASE_HEIGHT
from gaitnet_tools.bringup import Graph, GraphConfig
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import numpy as np
from rosutil import spinning_node

SIM_SECONDS = 12.0
FORWARD = 0.05  # m/s
YAW_RATE = 0.3  # rad/s
MIN_TURN = 2.0  # rad in SIM_SECONDS (issue #24)


def test_the_graph_turns_on_a_yaw_rate_command(tmp_path) -> None:
    cfg = GraphConfig(mode='lockstep', terrain='flat', void_density=0.0, seed=3,
                      duration=SIM_SECONDS, log_dir=tmp_path / 'logs')
    poses: list[tuple[float, float, float, float]] = []  # (t, yaw, tilt, z)
    terms: list[str] = []
    lock = threading.Lock()

    def on_odom(msg: Odometry) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        quat = np.array([q.w, q.x, q.y, q.z])
        # tilt: the angle between the trunk's z axis and the world's
        tilt = math.acos(float(np.clip(quat_to_mat(quat)[2, 2], -1.0, 1.0)))
        with lock:
            poses.append((t, yaw_of(quat), tilt, p.z))

    def on_diag(msg: DiagnosticArray) -> None:
        with lock:
            terms.extend(kv.value for s in msg.status if s.name == 'gaitnet_sim'
                         for kv in s.values if kv.key == 'termination')

    graph = Graph(cfg)
    with spinning_node('turn_cmd') as node:
        pub = node.create_publisher(Twist, 'cmd_vel', 10)
        twist = Twist()
        twist.linear.x, twist.angular.z = FORWARD, YAW_RATE
        node.create_timer(0.02, lambda: pub.publish(twist))
        node.create_subscription(Odometry, 'odom', on_odom, 100)
        node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
        try:
            graph.start()
            node_name, code = graph.wait(timeout=540)  # inside pytest's 600 s
            assert (node_name, code) == ('sim', 0), graph.tail(node_name)
        finally:
            graph.stop()
    with lock:
        s = np.array(sorted(poses))
    assert len(s) > 100 and s[-1, 0] >= SIM_SECONDS - 0.5, f'{len(s)} odometry messages'
    turned = float(np.unwrap(s[:, 1])[-1] - s[0, 1])
    tilt, z = float(s[:, 2].max()), float(s[s[:, 0] > 2.0, 3].min())
    assert tilt < THESIS_MAX_TILT and z > THESIS_MIN_BASE_HEIGHT, (
        f'the robot fell: tilt {math.degrees(tilt):.1f} deg, base {z:.3f} m; '
        f'{graph.tail("controller")}')
    print(f'turned {turned:.2f} rad in {SIM_SECONDS} s, max tilt {math.degrees(tilt):.1f} deg, '
          f'lowest base {z:.3f} m')  # shown with pytest -s
    assert turned >= MIN_TURN, f'turned {turned:.2f} rad in {SIM_SECONDS} s'
    assert terms and not any(terms), terms
