"""Write the sample bags under bags/ (synthetic, type-correct content; deterministic).

    source env.sh && python bags/make_samples.py [--out bags] [--duration 2.0]

`sample_all_types/`: every gaitnet_msgs message type on the graph's topics plus /clock,
/cmd_vel, /joint_states, /odom, /diagnostics, /gaitnet/terrain_markers (transient local) and
/gaitnet/planner_markers at the graph's rates, written with gaitnet_tools.bag_format.BagWriter
(the recorder's writer) on a sim-time base (log time = header stamp = tick * 1 ms).
`make_message` is also used by tests/bags.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import shutil
from typing import Any

SIM_DT_NS = 1_000_000  # 1 kHz physics tick
LEGS = ('FL', 'FR', 'RL', 'RR')
JOINTS = [f'{leg}_{j}_joint' for leg in LEGS for j in ('hip', 'thigh', 'calf')]
# (topic, type, rate in Hz) as the graph publishes them
SAMPLE_TOPICS = [
    ('/clock', 'rosgraph_msgs/msg/Clock', 1000.0),
    ('/gaitnet/robot_state', 'gaitnet_msgs/msg/RobotState', 1000.0),
    ('/gaitnet/joint_command', 'gaitnet_msgs/msg/JointCommand', 1000.0),
    ('/gaitnet/controller_status', 'gaitnet_msgs/msg/ControllerStatus', 50.0),
    ('/gaitnet/heightmap', 'gaitnet_msgs/msg/HeightMap', 25.0),
    ('/gaitnet/footstep_candidates', 'gaitnet_msgs/msg/FootstepCandidates', 25.0),
    ('/gaitnet/footstep_action', 'gaitnet_msgs/msg/FootstepAction', 25.0),
    ('/cmd_vel', 'geometry_msgs/msg/Twist', 10.0),
    ('/joint_states', 'sensor_msgs/msg/JointState', 100.0),
    ('/odom', 'nav_msgs/msg/Odometry', 100.0),
    ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 1.0),
    ('/gaitnet/terrain_markers', 'visualization_msgs/msg/MarkerArray', 5.0),
    ('/gaitnet/planner_markers', 'visualization_msgs/msg/MarkerArray', 25.0),
]


def _stamp(msg: Any, ns: int, frame: str = 'odom') -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    msg.header.frame_id = frame


def _joints(i: int, phase: float = 0.0) -> list[float]:
    return [0.1 * math.sin(0.01 * i + k + phase) + (0.8 if k % 3 == 1 else -1.5 * (k % 3 == 2))
            for k in range(12)]


def make_message(type_name: str, i: int, stamp_ns: int) -> Any:
    """An rclpy message of `type_name` with content that depends on the index i."""
    from gaitnet_tools.ros2cli import get_interface

    msg = get_interface(type_name)()
    x = 0.001 * i
    builder = _BUILDERS[type_name]
    builder(msg, i, x, stamp_ns)
    return msg


def _clock(m: Any, i: int, x: float, ns: int) -> None:
    m.clock.sec, m.clock.nanosec = divmod(ns, 1_000_000_000)


def _robot_state(m: Any, i: int, x: float, ns: int) -> None:
    _stamp(m, ns)
    m.tick = i
    m.base_pose.position.x, m.base_pose.position.y, m.base_pose.position.z = x, 0.01 * x, 0.3
    m.base_pose.orientation.z = math.sin(0.05 * x)
    m.base_pose.orientation.w = math.cos(0.05 * x)
    m.base_lin_vel.x, m.base_ang_vel.z = 0.3, 0.1 * math.sin(x)
    m.gravity_base.z = -1.0
    m.joint_position = _joints(i)
    m.joint_velocity = _joints(i, 1.0)
    m.joint_effort = [2.0 * v for v in _joints(i, 2.0)]
    m.foot_position_base = [0.19 * (1 - 2 * (k // 6)) if k % 3 == 0 else
                            (0.05 * (1 - 2 * ((k // 3) % 2)) if k % 3 == 1 else -0.3)
                            for k in range(12)]
    m.foot_contact = [(i // 200 + k) % 2 == 0 for k in range(4)]


def _joint_command(m: Any, i: int, x: float, ns: int) -> None:
    _stamp(m, ns, '')
    m.tick = i
    m.position = _joints(i)
    m.velocity = [0.0] * 12
    m.kp = [20.0] * 12
    m.kd = [0.5] * 12
    m.effort = _joints(i, 0.5)


def _controller_status(m: Any, i: int, x: float, ns: int) -> None:
    _stamp(m, ns, '')
    m.mode = 2 if i > 500 else 1
    m.mode_reason = 'walking' if i > 500 else 'standing up'
    m.in_swing = [(i // 200 + k) % 2 == 1 for k in range(4)]
    m.swing_remaining = [0.125 if s else 0.0 for s in m.in_swing]
    m.mpc_solve_ms, m.mpc_solve_ms_p99 = 0.75, 1.5
    m.accepted_actions, m.rejected_actions = i // 40, i // 1000
    m.last_reject_reason = '' if i < 1000 else 'swing_duration out of range'
    m.overruns = i // 500


def _heightmap(m: Any, i: int, x: float, ns: int) -> None:
    from geometry_msgs.msg import Point

    _stamp(m, ns)
    m.tick = i
    m.rows = m.cols = 5
    m.resolution = 0.04
    m.yaw = 0.05 * x
    m.center = [Point(x=x + 0.19 * (1 - 2 * (k // 2)), y=0.13 * (1 - 2 * (k % 2)), z=0.0)
                for k in range(4)]
    m.heights = [0.02 * math.sin(0.3 * c + x) for c in range(100)]
    m.valid = [0 if (c + i) % 17 == 0 else 1 for c in range(100)]


def _candidates(m: Any, i: int, x: float, ns: int) -> None:
    _stamp(m, ns)
    m.tick = i
    m.grid_size, m.grid_pitch = 5, 0.04
    m.cost_maps = [((c * 7 + i) % 25) / 25.0 for c in range(100)]
    m.leg = [-1, 0, 1, 2, 3]
    m.dx = [0.0, 0.04, -0.04, 0.0, 0.08]
    m.dy = [0.0, 0.0, 0.04, -0.04, 0.0]
    m.cost = [0.5, 0.25, 0.125, 0.75, 0.375]
    m.logit = [0.0, 1.5, -0.5, 0.25, 2.0]
    m.duration = [0.0, 0.2, 0.2, 0.25, 0.15]
    m.chosen = (i // 40) % 5


def _action(m: Any, i: int, x: float, ns: int) -> None:
    _stamp(m, ns)
    m.tick = i
    m.leg = (i // 40) % 5 - 1
    m.dx, m.dy, m.swing_duration = 0.04, -0.02, 0.2
    m.target_world.x, m.target_world.y = x + 0.23, 0.11
    m.probability = 0.625


def _twist(m: Any, i: int, x: float, ns: int) -> None:
    m.linear.x, m.linear.y, m.angular.z = 0.3, 0.01 * math.sin(x), 0.1


def _joint_state(m: Any, i: int, x: float, ns: int) -> None:
    _stamp(m, ns, '')
    m.name = list(JOINTS)
    m.position = _joints(i)
    m.velocity = _joints(i, 1.0)
    m.effort = _joints(i, 2.0)


def _odometry(m: Any, i: int, x: float, ns: int) -> None:
    _stamp(m, ns)
    m.child_frame_id = 'base_link'
    m.pose.pose.position.x, m.pose.pose.position.z = x, 0.3
    m.pose.pose.orientation.w = 1.0
    m.pose.covariance = [0.001 * (k % 7 == 0) for k in range(36)]
    m.twist.twist.linear.x = 0.3
    m.twist.covariance = [0.002 * (k % 7 == 0) for k in range(36)]


def _diagnostics(m: Any, i: int, x: float, ns: int) -> None:
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    _stamp(m, ns, '')
    for name, level in (('gaitnet_control: loop', 0), ('gaitnet_sim: realtime factor', 1)):
        status = DiagnosticStatus(level=bytes([level]), name=name, hardware_id='go1_sim',
                                  message='OK' if level == 0 else 'slow')
        status.values = [KeyValue(key='tick', value=str(i)), KeyValue(key='rtf', value='0.97')]
        m.status.append(status)


def _markers(m: Any, i: int, x: float, ns: int) -> None:
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker

    for k, leg in enumerate(LEGS):
        mk = Marker()
        _stamp(mk, ns)
        mk.ns, mk.id, mk.type, mk.action = f'footholds/{leg}', k, Marker.SPHERE_LIST, Marker.ADD
        mk.pose.orientation.w = 1.0
        mk.scale.x = mk.scale.y = mk.scale.z = 0.03
        mk.color = ColorRGBA(r=1.0, g=0.5, b=0.0, a=0.75)
        mk.lifetime.nanosec = 200_000_000
        mk.points = [Point(x=x + 0.04 * p, y=0.1 * k, z=0.0) for p in range(3)]
        mk.colors = [ColorRGBA(r=0.25 * p, g=1.0, b=0.0, a=1.0) for p in range(3)]
        mk.text = f'{leg} tick {i}'
        m.markers.append(mk)


_BUILDERS = {
    'rosgraph_msgs/msg/Clock': _clock,
    'gaitnet_msgs/msg/RobotState': _robot_state,
    'gaitnet_msgs/msg/JointCommand': _joint_command,
    'gaitnet_msgs/msg/ControllerStatus': _controller_status,
    'gaitnet_msgs/msg/HeightMap': _heightmap,
    'gaitnet_msgs/msg/FootstepCandidates': _candidates,
    'gaitnet_msgs/msg/FootstepAction': _action,
    'geometry_msgs/msg/Twist': _twist,
    'sensor_msgs/msg/JointState': _joint_state,
    'nav_msgs/msg/Odometry': _odometry,
    'diagnostic_msgs/msg/DiagnosticArray': _diagnostics,
    'visualization_msgs/msg/MarkerArray': _markers,
}


def plain(value: Any, field_type: str = '') -> Any:
    """Any decoded message (rclpy, mcap_ros2 or rosbags) as nested dicts/lists of numbers.

    For comparing decoded values across decoders: arrays become lists, numpy scalars Python
    numbers, rclpy `byte` fields ints (the others decode them as ints).
    """
    import dataclasses

    if hasattr(value, 'get_fields_and_field_types'):  # rclpy message
        return {k: plain(getattr(value, k), t)
                for k, t in value.get_fields_and_field_types().items()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):  # rosbags
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if not f.name.startswith('__') and not f.name.isupper()}  # no constants
    if hasattr(value, '__slots__') and not isinstance(value, (str, bytes)):  # mcap_ros2
        return {k: plain(getattr(value, k)) for k in value.__slots__}
    if isinstance(value, (bytes, bytearray)):
        return value[0] if field_type == 'octet' and len(value) == 1 else list(value)
    if hasattr(value, 'tolist'):  # numpy arrays and scalars, array.array
        return plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def assert_same(a: Any, b: Any, where: str = 'msg') -> None:
    """Recursive equality of plain() values; floats to float32 precision."""
    if isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), f'{where}: fields {sorted(a)} != {sorted(b)}'
        for k in a:
            assert_same(a[k], b[k], f'{where}.{k}')
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), f'{where}: length {len(a)} != {len(b)}'
        for n, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f'{where}[{n}]')
    elif isinstance(a, float) or isinstance(b, float):
        assert isinstance(a, (int, float)) and isinstance(b, (int, float)), f'{where}: {a!r} {b!r}'
        assert math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-30), f'{where}: {a!r} != {b!r}'
    else:
        assert a == b, f'{where}: {a!r} != {b!r}'


def write_sample_bag(folder: Path, duration_s: float = 2.0,
                     topics: list[tuple[str, str, float]] | None = None) -> dict[str, Any]:
    """Write one bag with every sample topic at its rate; returns the metadata written."""
    from gaitnet_tools.bag_format import BagWriter, qos_to_dict
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message

    topics = SAMPLE_TOPICS if topics is None else topics
    reliable = qos_to_dict(QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    best_effort = qos_to_dict(QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    latched = qos_to_dict(QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    qos = {'/clock': best_effort, '/gaitnet/terrain_markers': latched}
    writer = BagWriter(folder)
    for topic, type_name, _ in topics:
        writer.add_topic(topic, type_name, [qos.get(topic, reliable)])
    ticks = int(round(duration_s * 1e9 / SIM_DT_NS))
    for tick in range(1, ticks + 1):
        stamp = tick * SIM_DT_NS
        for topic, type_name, rate in topics:
            every = max(1, int(round(1000.0 / rate)))
            if tick % every == 0 or tick == 1:
                data = serialize_message(make_message(type_name, tick, stamp))
                writer.write(topic, data, stamp)
    return writer.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--out', type=Path, default=Path(__file__).resolve().parent)
    parser.add_argument('--duration', type=float, default=2.0, help='seconds of sim time')
    args = parser.parse_args()
    folder = args.out / 'sample_all_types'
    if folder.exists():
        shutil.rmtree(folder)
    info = write_sample_bag(folder, args.duration)
    size = sum(f.stat().st_size for f in folder.iterdir())
    print(f"{folder}: {info['message_count']} messages, "
          f"{len(info['topics_with_message_count'])} topics, {size / 1024:.0f} KiB")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
