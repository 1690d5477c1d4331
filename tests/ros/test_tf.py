"""/tf and /tf_static from the sim over real DDS, read by a tf2-style listener in rclpy; the
latched /robot_description names the same frames."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from gaitnet_common.constants import LEG_NAMES
from gaitnet_msgs.msg import RobotState
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.urdf import robot_description
from nav_msgs.msg import Odometry
from nodes import ros2_run, wait_log
import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosutil import spinning_node, wait_for
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

LINKS = [f'{leg}_{link}' for leg in LEG_NAMES for link in ('hip', 'thigh', 'calf', 'foot')]


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    return qmul(qmul(q, np.array([0.0, *v])), q * np.array([1, -1, -1, -1]))[1:]


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class TfBuffer:
    """What tf2's Buffer keeps, exact-time only: dynamic transforms per (child, stamp) and the
    static ones per child; lookup composes the chain from the source frame up to the target."""

    def __init__(self) -> None:
        self.dynamic: dict[tuple[str, int], tuple[str, np.ndarray, np.ndarray]] = {}
        self.static: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}
        self.parents: dict[str, str] = {}
        self.tf_stamps: list[int] = []

    @staticmethod
    def _entry(t) -> tuple[str, np.ndarray, np.ndarray]:
        v, q = t.transform.translation, t.transform.rotation
        return t.header.frame_id, np.array([v.x, v.y, v.z]), np.array([q.w, q.x, q.y, q.z])

    def on_tf(self, msg: TFMessage) -> None:
        stamps = {stamp_ns(t.header.stamp) for t in msg.transforms}
        assert len(stamps) == 1, 'one TFMessage, one stamp'
        self.tf_stamps.append(stamps.pop())
        for t in msg.transforms:
            entry = self._entry(t)
            assert self.parents.setdefault(t.child_frame_id, entry[0]) == entry[0]
            self.dynamic[(t.child_frame_id, stamp_ns(t.header.stamp))] = entry

    def on_tf_static(self, msg: TFMessage) -> None:
        for t in msg.transforms:
            self.static[t.child_frame_id] = self._entry(t)

    def _to_root(self, frame: str, ns: int) -> tuple[list[str], np.ndarray, np.ndarray]:
        """The frame's pose in the tree's root, and the chain walked."""
        p, q, chain = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), [frame]
        while frame in self.static or frame in self.parents:
            parent, tr, rot = (self.static[frame] if frame in self.static
                               else self.dynamic[(frame, ns)])
            p, q = tr + qrot(rot, p), qmul(rot, q)
            frame = parent
            chain.append(frame)
        return chain, p, q

    def lookup(self, target: str, source: str, ns: int) -> tuple[np.ndarray, np.ndarray]:
        """The source frame's pose in the target frame at stamp ns."""
        chain_s, ps, qs = self._to_root(source, ns)
        chain_t, pt, qt = self._to_root(target, ns)
        assert chain_s[-1] == chain_t[-1], f'{source} and {target} are not connected'
        inv = qt * np.array([1, -1, -1, -1])
        return qrot(inv, ps - pt), qmul(inv, qs)


def test_tf_matches_odom_and_the_foot_positions(tmp_path) -> None:
    log = tmp_path / 'sim.log'
    buf = TfBuffer()
    odoms: list[Odometry] = []
    states: dict[int, RobotState] = {}
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    # realtime without a controller: the robot falls under joint damping, so every joint moves
    params = {'mode': 'realtime', 'realtime_wait_for_command': False, 'terrain.kind': 'flat'}
    with spinning_node('tf_listener') as node:
        node.create_subscription(TFMessage, '/tf', buf.on_tf, reliable)
        node.create_subscription(TFMessage, '/tf_static', buf.on_tf_static, latched)
        node.create_subscription(Odometry, '/odom', odoms.append, 100)
        node.create_subscription(RobotState, '/gaitnet/robot_state',
                                 lambda m: states.__setitem__(stamp_ns(m.header.stamp), m),
                                 reliable)
        with ros2_run('gaitnet_sim', 'sim', params, log):
            wait_log(log, 'sim ready', 60)
            # a busy reader drops some 1 kHz states: wait until 20 /odom stamps have one
            wait_for(lambda: len(buf.tf_stamps) >= 30 and len(odoms) >= 30 and buf.static
                     and sum(stamp_ns(o.header.stamp) in states for o in list(odoms)) >= 20,
                     60, '30 /tf and /odom messages, 20 robot states at /odom stamps and '
                     '/tf_static')
            # a reader that joins late still gets the URDF (latched, as robot_state_publisher)
            descriptions: list[String] = []
            node.create_subscription(String, '/robot_description', descriptions.append, latched)
            wait_for(lambda: descriptions, 30, 'the latched /robot_description')
        odom_list, tf_stamps = list(odoms), sorted(set(buf.tf_stamps))

    # the documented rate: 50 Hz of sim time
    assert set(np.diff(tf_stamps)) == {20_000_000}, np.unique(np.diff(tf_stamps))
    assert {'FL_foot', 'FR_foot', 'RL_foot', 'RR_foot', 'imu', 'head'} <= set(buf.static)
    matched = feet_matched = 0
    for od in odom_list:
        ns = stamp_ns(od.header.stamp)
        if ('base_link', ns) not in buf.dynamic:
            continue
        matched += 1
        assert (od.header.frame_id, od.child_frame_id) == ('odom', 'base_link')
        p, q = buf.lookup('odom', 'base_link', ns)
        pose = od.pose.pose
        want_p = np.array([pose.position.x, pose.position.y, pose.position.z])
        want_q = np.array([pose.orientation.w, pose.orientation.x, pose.orientation.y,
                           pose.orientation.z])
        assert np.abs(p - want_p).max() < 1e-6, (p, want_p)
        assert min(np.abs(q - want_q).max(), np.abs(q + want_q).max()) < 1e-6, (q, want_q)
        for link in LINKS:
            lp, lq = buf.lookup('odom', link, ns)
            assert np.all(np.isfinite(lp)) and abs(np.linalg.norm(lq) - 1.0) < 1e-9, link
        state = states.get(ns)
        if state is not None:  # base_link -> foot is the state's foot position
            feet_matched += 1
            feet = np.array(state.foot_position_base).reshape(4, 3)
            for i, leg in enumerate(LEG_NAMES):
                fp, _ = buf.lookup('base_link', f'{leg}_foot', ns)
                assert np.abs(fp - feet[i]).max() < 1e-6, (leg, fp, feet[i])
    assert matched >= 20, f'only {matched} /odom messages had a /tf of the same stamp'
    # the URDF the node sends is the core's, and its links are the frames /tf names
    assert descriptions[0].data == robot_description(Go1Sim(SimConfig()))
    links = {e.get('name') for e in ET.fromstring(descriptions[0].data).iter('link')}
    assert links == set(buf.parents) | set(buf.static)  # every child frame of /tf, /tf_static
    assert feet_matched >= 20, f'only {feet_matched} robot states had a /tf of the same stamp'


def test_tf2_msgs_has_the_type_hash_of_a_real_ros2_install() -> None:
    # The hash a Jazzy install (geometry2's tf2_msgs) announces for /tf: peers on a real ROS 2
    # graph match the workspace's /tf only if the definitions agree.
    from gaitnet_tools.bag_format import type_hash

    assert type_hash('tf2_msgs/msg/TFMessage') == \
        'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
