"""Fuzzing the node graph over real DDS: invalid messages on every subscribed topic.

`run_fuzz` starts sim + controller + planner (scripted policy) in realtime on flat terrain
through the bring-up, waits until the robot walks, and floods every topic a node subscribes
to (robot_state, planner_state, joint_command, footstep_action, heightmap, cmd_vel,
controller_status) with
messages from a seeded numpy generator: NaN/inf, huge and negative values, wrong array
sizes and grids, and ticks in the past, duplicated, 0 or far in the future; half of them
with odd stamps and frame ids, half with headers like the real ones (so that the content and
tick checks decide), at up to `rate` messages/s in all. Every generated message is invalid
by a rule of the nodes (valid-looking content with an odd tick, or invalid content with any
tick), so each one must show up in a rejection counter of every node that subscribes to it.

Used by tests/ros/test_fuzz.py (short) and bench/bench_fuzz.py (>= 10,000 per topic).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import math
from pathlib import Path
import tempfile
import threading
import time

import numpy as np

TOPICS = ('robot_state', 'planner_state', 'joint_command', 'footstep_action', 'heightmap',
          'cmd_vel', 'controller_status')
# topic -> (diagnostics status, prefixes of the keys whose sum counts that topic's rejections)
COUNTERS: dict[str, tuple[tuple[str, tuple[str, ...]], ...]] = {
    'robot_state': (('gaitnet_control', ('rejected_robot_state',)),),
    'planner_state': (('gaitnet_planner', ('rejected_planner_state',)),),
    'joint_command': (('gaitnet_sim', ('rejected_joint_command', 'stale_commands')),),
    'footstep_action': (('gaitnet_control', ('rejected_footstep_action',)),),
    'heightmap': (('gaitnet_control', ('rejected_heightmap',)),
                  ('gaitnet_planner', ('rejected_heightmap',))),
    'cmd_vel': (('gaitnet_control', ('rejected_cmd_vel', 'cmd_vel_clamped')),
                ('gaitnet_planner', ('rejected_cmd_vel', 'cmd_vel_clamped'))),
    'controller_status': (('gaitnet_planner', ('rejected_controller_status',)),),
}
FRAMES = ('', 'map', 'odom', 'base_link', 'x' * 300, '\u00e9\u00e8/\u4e2d')


# The frame each topic's real messages carry (ros_io: 'odom'; commands and statuses: '')
REAL_FRAME = {'robot_state': 'odom', 'heightmap': 'odom', 'footstep_action': 'odom',
              'joint_command': '', 'controller_status': ''}


@dataclass
class FuzzReport:
    sent: dict[str, int]
    kinds: dict[str, dict[str, int]]  # topic -> generator kind -> messages
    counted: dict[str, dict[str, int]]  # topic -> 'node' -> rejections counted during the flood
    crashed: dict[str, int | None]  # node -> exit code (None: still running)
    min_z: float  # lowest base height from 2 s before the flood to the end, m
    rate_before: float  # joint commands / s (wall) in the 2 s before the flood
    rate_after: float  # joint commands / s in the second after the first second after it
    # The same as joint commands per robot state the probe received in those windows: the
    # command rate in sim time, which the machine's load does not change (the wall rates
    # follow the sim's real-time factor)
    answered_before: float
    answered_after: float
    flood_s: float  # wall seconds of the flood
    diag: dict[str, dict[str, str]] = field(default_factory=dict)  # the last diagnostics
    # wall times (s from the flood's start) of the joint commands and states the probe got
    command_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    state_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    logs: Path | None = None

    def answered(self, t0: float, t1: float) -> float:
        """Joint commands per robot state the probe received between t0 and t1 (s from the
        flood's start)."""
        def n(a: np.ndarray) -> int:
            return int(np.count_nonzero((a >= t0) & (a < t1)))
        return n(self.command_times) / max(1, n(self.state_times))

    def missing(self) -> list[str]:
        """Topics/nodes that counted fewer rejections than invalid messages were sent."""
        return [f'{topic} at {node}: {n} counted < {self.sent[topic]} sent'
                for topic, per in self.counted.items() for node, n in per.items()
                if n < self.sent[topic]]

    def summary(self) -> str:
        counted = '; '.join(f'{t} {self.sent[t]} sent, counted '
                            + ', '.join(f'{n} {c}' for n, c in per.items())
                            for t, per in self.counted.items())
        ctrl = self.diag.get('gaitnet_control', {})
        return (f'flood {sum(self.sent.values())} messages in {self.flood_s:.1f} s; {counted}; '
                f'crashed {[n for n, c in self.crashed.items() if c is not None]}; lowest base '
                f'z {self.min_z:.3f} m; joint commands {self.rate_before:.0f}/s before, '
                f'{self.rate_after:.0f}/s 1-2 s after (wall), per state '
                f'{self.answered_before:.3f} before, {self.answered_after:.3f} after; '
                f'controller damp_events '
                f'{ctrl.get("damp_events", "?")}, publishers on robot_state '
                f'{ctrl.get("publishers_robot_state", "?")}')


class Generator:
    """Invalid messages for each topic, from a seeded generator and the newest real ones."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    # ------------------------------------------------------------------ pieces
    def _pick(self, options):
        return options[int(self.rng.integers(len(options)))]

    def bad_float(self, allow_huge: bool = True) -> float:
        options = [math.nan, math.inf, -math.inf]
        if allow_huge:
            options += [float(self.rng.choice([-1, 1]) * 10.0 ** self.rng.uniform(5, 300))]
        return float(self._pick(options))

    def huge32(self) -> float:
        return float(self.rng.choice([-1, 1]) * 10.0 ** self.rng.uniform(4, 37))

    def odd_header(self, msg, topic: str) -> None:
        """Half the messages get a header like the real ones (so that their content or tick
        must reject them), the others an odd stamp or frame."""
        h = msg.header
        if self.rng.random() < 0.5:
            h.frame_id = REAL_FRAME[topic]
            h.stamp.sec = int(self.rng.integers(0, 10 ** 5))
            h.stamp.nanosec = int(self.rng.integers(0, 10 ** 9))
            return
        h.stamp.sec = int(self._pick([0, -1, -(2 ** 31), 2 ** 31 - 1,
                                      int(self.rng.integers(-10 ** 6, 10 ** 6))]))
        h.stamp.nanosec = int(self._pick([0, 999_999_999, 2 ** 32 - 1,
                                          int(self.rng.integers(0, 2 ** 32))]))
        h.frame_id = self._pick(FRAMES)
        if h.frame_id == REAL_FRAME[topic] and h.stamp.sec >= 0 and h.stamp.nanosec < 10 ** 9:
            h.stamp.nanosec = int(self.rng.integers(10 ** 9, 2 ** 32))  # make it odd

    def odd_tick(self, newest: int, last: int, step: int = 1) -> tuple[str, int]:
        """('past' | 'duplicate' | 'zero' | 'future', tick) relative to the stream's newest
        real tick `newest` and the newest real message of the topic `last`."""
        kind = self._pick(('past', 'duplicate', 'zero', 'future'))
        if kind == 'past':
            return kind, max(0, last - step * int(self.rng.integers(2, 50)))
        if kind == 'duplicate':
            return kind, max(0, last)
        if kind == 'zero':
            return kind, 0
        return kind, newest + int(10 ** self.rng.uniform(4, 12))

    # ------------------------------------------------------------------ topics
    def robot_state(self, real, newest: int):
        m = real
        kind = self._pick(('nan', 'huge', 'quaternion', 'tick'))
        if kind == 'tick':
            kind, m.tick = self.odd_tick(newest, newest)
        else:
            m.tick = newest + int(self.rng.integers(1, 5))  # a plausible next tick
            if kind == 'quaternion':
                o = m.base_pose.orientation
                s = float(self._pick([0.0, 3.0, 1e6]))
                o.w, o.x, o.y, o.z = o.w * s, o.x * s, o.y * s, o.z * s
            else:
                v = self.bad_float(False) if kind == 'nan' \
                    else float(self.rng.choice([-1, 1]) * 10.0 ** self.rng.uniform(5, 300))
                name = self._pick(('joint_position', 'joint_velocity', 'joint_effort',
                                   'foot_position_base', 'base_lin_vel', 'base_ang_vel',
                                   'position', 'gravity_base'))
                if name == 'position':
                    m.base_pose.position.z = v
                elif name in ('base_lin_vel', 'base_ang_vel', 'gravity_base'):
                    setattr(getattr(m, name), self._pick('xyz'), v)
                else:
                    arr = getattr(m, name)
                    arr[int(self.rng.integers(len(arr)))] = v
        self.odd_header(m, 'robot_state')
        return kind, m

    def joint_command(self, newest: int):
        from gaitnet_msgs.msg import JointCommand

        m = JointCommand()
        # Content that would throw the legs around if it were applied.
        m.position = self.rng.uniform(-10, 10, 12).tolist()
        m.velocity = self.rng.uniform(-100, 100, 12).tolist()
        m.kp = (10.0 ** self.rng.uniform(2, 6, 12)).tolist()
        m.kd = (10.0 ** self.rng.uniform(0, 3, 12)).tolist()
        m.effort = self.rng.uniform(-1e3, 1e3, 12).tolist()
        kind = self._pick(('nan', 'size', 'negative_gain', 'tick'))
        name = self._pick(('position', 'velocity', 'kp', 'kd', 'effort'))
        if kind == 'tick':
            # no 'duplicate' here: the newest command's tick may be answered again
            kind = self._pick(('past', 'zero', 'future'))
            m.tick = {'past': max(0, newest - int(self.rng.integers(50, 1000))), 'zero': 0,
                      'future': newest + int(10 ** self.rng.uniform(4, 12))}[kind]
        else:
            m.tick = max(0, newest - int(self.rng.integers(0, 3)))
            if kind == 'nan':
                values = list(getattr(m, name))
                values[int(self.rng.integers(12))] = self.bad_float(False)
                setattr(m, name, values)
            elif kind == 'size':
                n = int(self._pick([0, 1, 11, 13, 100]))
                setattr(m, name, self.rng.uniform(-1, 1, n).tolist())
            else:
                gain = self._pick(('kp', 'kd'))
                values = list(getattr(m, gain))
                values[int(self.rng.integers(12))] = -float(10.0 ** self.rng.uniform(-3, 6))
                setattr(m, gain, values)
        self.odd_header(m, 'joint_command')
        return kind, m

    def footstep_action(self, newest: int):
        from gaitnet_msgs.msg import FootstepAction

        m = FootstepAction(leg=int(self.rng.integers(4)), dx=0.0, dy=0.0, swing_duration=0.2,
                           probability=1.0)
        kind = self._pick(('leg', 'nan', 'huge', 'duration'))
        if kind == 'leg':
            m.leg = int(self._pick([int(self.rng.integers(4, 128)),
                                    int(self.rng.integers(-128, -1))]))
        elif kind == 'nan':
            setattr(m, self._pick(('dx', 'dy', 'swing_duration')), self.bad_float(False))
        elif kind == 'huge':
            setattr(m, self._pick(('dx', 'dy')),
                    float(self.rng.choice([-1, 1]) * 10.0 ** self.rng.uniform(0, 37)))
        else:
            m.swing_duration = float(self._pick([0.0, -0.2, 0.05, 0.5, 1e30]))
        m.tick = int(self._pick([0, newest, newest + 10 ** 9, max(0, newest - 500)]))
        self.odd_header(m, 'footstep_action')
        return kind, m

    def heightmap(self, real, newest: int):
        m = real
        kind = self._pick(('nan', 'huge', 'size', 'grid', 'resolution', 'center', 'yaw',
                           'tick'))
        if kind == 'tick':
            kind, m.tick = self.odd_tick(newest, int(real.tick), step=40)
        else:
            m.tick = int(real.tick) + 40 * int(self.rng.integers(1, 3))
            heights = np.asarray(m.heights, dtype=np.float32)
            if kind in ('nan', 'huge'):
                heights[int(self.rng.integers(heights.size))] = (
                    self.bad_float(False) if kind == 'nan' else self.huge32())
                m.heights = heights
            elif kind == 'size':
                n = heights.size + int(self._pick([-1, 1, -heights.size, 100]))
                m.heights = np.zeros(n, dtype=np.float32)
            elif kind == 'grid':
                rows, cols = int(self.rng.integers(1, 60)), int(self.rng.integers(1, 60))
                if (rows, cols) == (m.rows, m.cols):
                    rows += 1
                m.rows, m.cols = rows, cols
                m.heights = np.zeros(4 * rows * cols, dtype=np.float32)
                m.valid = bytes(4 * rows * cols)
            elif kind == 'resolution':
                m.resolution = float(self._pick([0.0, -0.015, 1e-310, math.inf, math.nan,
                                                 1.0, 1e300]))
            elif kind == 'center':
                c = m.center[int(self.rng.integers(4))]
                c.x = float(self._pick([math.nan, math.inf, 1e9, -1e300]))
            else:
                m.yaw = float(self._pick([math.nan, math.inf, 1e9]))
        self.odd_header(m, 'heightmap')
        return kind, m

    def cmd_vel(self):
        from geometry_msgs.msg import Twist

        m = Twist()
        from gaitnet_common.guard import CMD_VEL_IMPLAUSIBLE

        # 'huge': beyond what the nodes take as a velocity command (rejected). A value
        # between the limits and that bound is a valid command, clamped (tested in
        # tests/ros/test_node_guards.py), not an invalid message.
        kind = self._pick(('nan', 'huge'))
        low = math.log10(CMD_VEL_IMPLAUSIBLE) + 0.01
        v = self.bad_float(False) if kind == 'nan' \
            else float(self.rng.choice([-1, 1]) * 10.0 ** self.rng.uniform(low, 300))
        part, axis = self._pick((('linear', 'x'), ('linear', 'y'), ('angular', 'z')))
        setattr(getattr(m, part), axis, v)
        return kind, m

    def controller_status(self, real, newest: int):
        m = real
        kind = self._pick(('mode', 'nan', 'negative', 'huge', 'tick'))
        if kind == 'tick':
            kind = self._pick(('past', 'zero', 'future'))  # an equal tick is a re-send
            m.tick = {'past': max(0, int(real.tick) - 40 * int(self.rng.integers(1, 50))),
                      'zero': 0, 'future': newest + int(10 ** self.rng.uniform(4, 12))}[kind]
        else:
            m.tick = int(real.tick)
            if kind == 'mode':
                m.mode = int(self.rng.integers(4, 256))
            else:
                value = {'nan': self.bad_float(False), 'negative': -float(
                    10.0 ** self.rng.uniform(-3, 30)), 'huge': float(
                    10.0 ** self.rng.uniform(1.1, 30))}[kind]
                remaining = list(m.swing_remaining)
                remaining[int(self.rng.integers(4))] = value
                m.swing_remaining = remaining
        self.odd_header(m, 'controller_status')
        return kind, m


def _sum(d: dict[str, str], prefixes: tuple[str, ...]) -> int:
    return sum(int(v) for k, v in d.items() if k.startswith(prefixes) and v.isdigit())


def run_fuzz(per_topic: int, rate: float = 1000.0, seed: int = 0,
             log_dir: Path | None = None, print_progress: bool = False) -> FuzzReport:
    """Flood the running graph with per_topic invalid messages per topic at `rate`/s."""
    from diagnostic_msgs.msg import DiagnosticArray
    from gaitnet_msgs.msg import (
        ControllerStatus,
        FootstepAction,
        HeightMap,
        JointCommand,
        RobotState,
    )
    from gaitnet_tools.bringup import Graph, GraphConfig
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message, serialize_message

    logs = log_dir or Path(tempfile.mkdtemp(prefix='gaitnet_fuzz_'))
    lock = threading.Lock()
    diag: dict[str, dict[str, str]] = {}
    diag_at: dict[str, float] = {}
    latest: dict[str, object] = {}
    raws: dict[str, deque[bytes]] = {'robot_state': deque(maxlen=50),
                                     'planner_state': deque(maxlen=2),
                                     'heightmap': deque(maxlen=2)}
    cmd_times: list[float] = []
    z: list[tuple[float, float]] = []  # (monotonic, base z)
    walking = threading.Event()

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('gaitnet_fuzz', context=ctx)
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

    def on_diag(m: DiagnosticArray) -> None:
        with lock:
            for s in m.status:
                diag[s.name] = {kv.key: kv.value for kv in s.values}
                diag_at[s.name] = time.monotonic()

    state_times: list[float] = []
    # Hashes of what the probe published: it receives its own messages too, and must neither
    # copy nor count them. Raw subscriptions: the 1 kHz streams cost no deserialisation.
    own: set[int] = set()

    def on_state(raw: bytes) -> None:
        if hash(raw) not in own:
            raws['robot_state'].append(raw)
            state_times.append(time.monotonic())

    def on_command(raw: bytes) -> None:
        if hash(raw) not in own:
            cmd_times.append(time.monotonic())

    def on_heightmap(raw: bytes) -> None:
        if hash(raw) not in own:
            raws['heightmap'].append(raw)

    def on_planner_state(raw: bytes) -> None:
        if hash(raw) not in own:
            raws['planner_state'].append(raw)

    def on_status(raw: bytes) -> None:
        if hash(raw) in own:
            return
        m = deserialize_message(raw, ControllerStatus)
        latest['controller_status'] = raw
        if m.mode == m.MODE_WALK:
            walking.set()

    deep_sub = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(JointCommand, 'gaitnet/joint_command', on_command, deep_sub,
                             raw=True)
    node.create_subscription(RobotState, 'gaitnet/robot_state', on_state, deep_sub, raw=True)
    node.create_subscription(HeightMap, 'gaitnet/heightmap', on_heightmap, reliable, raw=True)
    node.create_subscription(RobotState, 'gaitnet/planner_state', on_planner_state, reliable,
                             raw=True)
    node.create_subscription(ControllerStatus, 'gaitnet/controller_status', on_status,
                             reliable, raw=True)
    node.create_subscription(Odometry, 'odom',
                             lambda m: z.append((time.monotonic(), m.pose.pose.position.z)), 100)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 100)
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {'robot_state': node.create_publisher(RobotState, 'gaitnet/robot_state', deep),
            'planner_state': node.create_publisher(RobotState, 'gaitnet/planner_state', deep),
            'joint_command': node.create_publisher(JointCommand, 'gaitnet/joint_command',
                                                   deep),
            'footstep_action': node.create_publisher(FootstepAction,
                                                     'gaitnet/footstep_action', deep),
            'heightmap': node.create_publisher(HeightMap, 'gaitnet/heightmap', deep),
            'cmd_vel': node.create_publisher(Twist, 'cmd_vel', deep),
            'controller_status': node.create_publisher(ControllerStatus,
                                                       'gaitnet/controller_status', deep)}
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    spin = threading.Thread(target=ex.spin, daemon=True)
    spin.start()
    graph = Graph(GraphConfig(mode='realtime', terrain='flat', void_density=0.0, duration=0.0,
                              policy='scripted', log_dir=logs,
                              extra={'sim': ['diagnostics_rate:=2.0']}))
    gen = Generator(seed)
    sent = dict.fromkeys(TOPICS, 0)
    kinds: dict[str, dict[str, int]] = {t: {} for t in TOPICS}

    def newest_real(name: str, kind):
        """A fresh copy of the newest real message of a raw-subscribed topic."""
        return deserialize_message(raws[name][-1], kind)

    def snapshot(after: float, timeout: float = 20.0) -> dict[str, dict[str, str]]:
        """Diagnostics of every node published after `after` (monotonic)."""
        names = ('gaitnet_sim', 'gaitnet_control', 'gaitnet_planner')
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with lock:
                if all(diag_at.get(n, 0.0) > after for n in names):
                    return {n: dict(diag[n]) for n in names}
            time.sleep(0.05)
        raise AssertionError(f'no fresh diagnostics from all of {names} in {timeout} s')

    try:
        graph.start()
        if not walking.wait(120):
            raise AssertionError('the controller did not reach WALK in 120 s')
        for _ in range(400):  # until each topic the generator copies has a real message
            if raws['robot_state'] and raws['planner_state'] and raws['heightmap'] \
                    and 'controller_status' in latest:
                break
            time.sleep(0.05)
        # every node that counts the topic's rejections, plus this node's own reader
        read_here = {sub.topic_name for sub in node.subscriptions}
        readers = {t: len(COUNTERS[t]) + (p.topic_name in read_here) for t, p in pubs.items()}
        while any(p.get_subscription_count() < readers[t] for t, p in pubs.items()):
            time.sleep(0.05)
        time.sleep(3.0)  # the pre-flood rate windows
        before = snapshot(time.monotonic())
        t_start = time.monotonic()
        order = list(TOPICS)
        total = per_topic * len(TOPICS)
        for i in range(total):
            if i % len(order) == 0:
                gen.rng.shuffle(order)
            topic = order[i % len(order)]
            state = newest_real('robot_state', RobotState)
            newest = int(state.tick)
            if topic == 'robot_state':
                kind, msg = gen.robot_state(state, newest)
            elif topic == 'planner_state':  # its ticks are the planner's (every 40th)
                planner_state = newest_real('planner_state', RobotState)
                kind, msg = gen.robot_state(planner_state, int(planner_state.tick))
            elif topic == 'heightmap':
                kind, msg = gen.heightmap(newest_real('heightmap', HeightMap), newest)
            elif topic == 'controller_status':
                kind, msg = gen.controller_status(
                    deserialize_message(latest['controller_status'], ControllerStatus), newest)
            elif topic == 'joint_command':
                kind, msg = gen.joint_command(newest)
            elif topic == 'footstep_action':
                kind, msg = gen.footstep_action(newest)
            else:
                kind, msg = gen.cmd_vel()
            data = serialize_message(msg)
            own.add(hash(data))
            pubs[topic].publish(data)
            sent[topic] += 1
            kinds[topic][kind] = kinds[topic].get(kind, 0) + 1
            delay = t_start + (i + 1) / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            if print_progress and (i + 1) % 6000 == 0:
                print(f'fuzz: {i + 1}/{total} messages', flush=True)
        t_end = time.monotonic()
        pubs['cmd_vel'].publish(Twist())
        time.sleep(max(0.0, t_end + 4.2 - time.monotonic()))  # the post-flood windows
        after = snapshot(time.monotonic())
        crashed = {n: p.poll() for n, p in graph.procs.items()}
        t_done = time.monotonic()  # the robot's heights count until here, not while stopping
    finally:
        graph.stop()
        ex.shutdown()
        spin.join(timeout=5)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    counted = {t: {n: _sum(after[n], prefixes) - _sum(before[n], prefixes)
                   for n, prefixes in COUNTERS[t]} for t in TOPICS}
    times, st = np.array(cmd_times), np.array(state_times)

    def n(a: np.ndarray, t0: float, t1: float) -> int:
        return int(np.count_nonzero((a >= t0) & (a < t1)))

    rate_before = n(times, t_start - 2.0, t_start) / 2.0
    rate_after = float(n(times, t_end + 1.0, t_end + 2.0))
    answered_before = n(times, t_start - 2.0, t_start) / max(1, n(st, t_start - 2.0, t_start))
    answered_after = n(times, t_end + 1.0, t_end + 2.0) / max(1, n(st, t_end + 1.0,
                                                                   t_end + 2.0))
    return FuzzReport(sent=sent, kinds=kinds, counted=counted, crashed=crashed,
                      min_z=min((h for t, h in z if t_start - 2.0 <= t <= t_done),
                                default=math.nan),
                      rate_before=rate_before, answered_before=answered_before,
                      answered_after=answered_after,
                      rate_after=rate_after, flood_s=t_end - t_start, diag=after, logs=logs,
                      command_times=times - t_start, state_times=st - t_start)
