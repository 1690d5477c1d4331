"""`ros2 bag record` and `ros2 bag play` as subprocesses against real rclpy nodes over DDS.

Each module runs on its own ROS_DOMAIN_ID (localhost discovery, UDPv4 only: no shared memory
left behind by killed processes); the recorder is stopped with SIGINT like a user would.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator
import os
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from typing import Any

from gaitnet_tools.bag_format import BagReader, BagWriter, qos_to_dict
from gaitnet_tools.ros2cli import get_interface
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from bags.make_samples import SAMPLE_TOPICS, assert_same, make_message, plain

MATCH_TIMEOUT_S = 20.0


class Ros:
    """An rclpy context on the test's domain, one node, spinning in a thread."""

    def __init__(self, domain: int) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(f'bag_test_{os.getpid()}', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=5.0)
        self.thread.join(timeout=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope='module')
def domain() -> int:
    return random.Random(os.getpid() ^ time.time_ns()).randint(100, 199)


@pytest.fixture(scope='module')
def ros_env(domain: int) -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                FASTDDS_BUILTIN_TRANSPORTS='UDPv4', GAITNET_ROS2_SUBSET='1',
                PYTHONUNBUFFERED='1')


@pytest.fixture
def ros(domain: int) -> Iterator[Ros]:
    saved = os.environ.get('FASTDDS_BUILTIN_TRANSPORTS')
    os.environ['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    ros = Ros(domain)
    try:
        yield ros
    finally:
        ros.close()
        if saved is None:
            os.environ.pop('FASTDDS_BUILTIN_TRANSPORTS', None)
        else:
            os.environ['FASTDDS_BUILTIN_TRANSPORTS'] = saved


def ros2(*args: str) -> list[str]:
    """The project's `ros2` command line (the venv's entry point, else the module)."""
    exe = shutil.which('ros2')
    return [exe, *args] if exe else [sys.executable, '-m', 'gaitnet_tools.ros2cli', *args]


def wait_matched(pubs: list[Any], proc: subprocess.Popen[str] | None = None) -> None:
    end = time.monotonic() + MATCH_TIMEOUT_S
    while any(p.get_subscription_count() == 0 for p in pubs):
        assert proc is None or proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, 'the recorder did not subscribe in time'
        time.sleep(0.05)


def stop(proc: subprocess.Popen[str]) -> tuple[int, str, str]:
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=20)
    return proc.returncode, out, err


def test_record_every_type_live_and_stop_with_sigint(ros: Ros, ros_env: dict[str, str],
                                                     tmp_path: Path) -> None:
    """Live publishers of every graph type -> `ros2 bag record` -> SIGINT -> equal values."""
    out_dir = tmp_path / 'live'
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {topic: ros.node.create_publisher(get_interface(t), topic, reliable)
            for topic, t, _ in SAMPLE_TOPICS}
    proc = subprocess.Popen(ros2('bag', 'record', *pubs, '-o', str(out_dir)), env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_matched(list(pubs.values()), proc)
        sent: dict[str, list[Any]] = defaultdict(list)
        ticks = 20
        for tick in range(1, ticks + 1):
            for topic, type_name, _ in SAMPLE_TOPICS:  # /clock first
                msg = make_message(type_name, tick, tick * 1_000_000)
                pubs[topic].publish(msg)
                sent[topic].append(plain(msg))
            time.sleep(0.005)
        time.sleep(1.0)  # reliable delivery to the recorder
        code, _, err = stop(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert code == 0, err
    assert (out_dir / 'metadata.yaml').is_file(), err

    with Reader(out_dir) as reader:
        store = get_typestore(Stores.EMPTY)
        types: dict[str, Any] = {}
        for conn in reader.connections:
            types.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        store.register(types)
        got: dict[str, list[Any]] = defaultdict(list)
        stamps = []
        for conn, timestamp, raw in reader.messages():
            got[conn.topic].append(plain(store.deserialize_cdr(raw, conn.msgtype)))
            stamps.append(timestamp)
    assert set(got) == set(sent)
    for topic, msgs in sent.items():
        assert len(got[topic]) == ticks, topic
        for a, b in zip(got[topic], msgs):
            assert_same(a, b, topic)
    # /clock was published: log times are sim time (the stamps' base), 1..ticks ms
    assert 1_000_000 <= min(stamps) and max(stamps) <= ticks * 1_000_000, err

    info = subprocess.run(ros2('bag', 'info', str(out_dir)), env=ros_env, capture_output=True,
                          text=True, timeout=30)
    assert info.returncode == 0, info.stderr
    for topic, type_name, _ in SAMPLE_TOPICS:
        assert f'Topic: {topic} | Type: {type_name} | Count: {ticks} |' in info.stdout


def _play_bag(folder: Path) -> None:
    """1 s of RobotState at 50 Hz (ticks 1..50, 20 ms apart) and /cmd_vel at 10 Hz."""
    writer = BagWriter(folder)
    qos = [qos_to_dict(QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))]
    writer.add_topic('/gaitnet/robot_state', 'gaitnet_msgs/msg/RobotState', qos)
    writer.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist', qos)
    start = 1_700_000_000 * 1_000_000_000
    for i in range(50):
        t = start + i * 20_000_000
        writer.write('/gaitnet/robot_state',
                     serialize_message(make_message('gaitnet_msgs/msg/RobotState', i + 1, t)), t)
        if i % 5 == 0:
            writer.write('/cmd_vel', serialize_message(make_message(
                'geometry_msgs/msg/Twist', i, t)), t)
    writer.close()


def test_play_into_subscriber_in_order_scaled_by_rate(ros: Ros, ros_env: dict[str, str],
                                                      tmp_path: Path) -> None:
    from gaitnet_msgs.msg import RobotState
    from geometry_msgs.msg import Twist
    from rosgraph_msgs.msg import Clock

    folder = tmp_path / 'play'
    _play_bag(folder)
    bag = BagReader(folder)
    arrivals: list[tuple[float, int]] = []
    clocks: list[int] = []
    twists: list[Any] = []
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    ros.node.create_subscription(RobotState, '/gaitnet/robot_state',
                                 lambda m: arrivals.append((time.monotonic(), m.tick)), reliable)
    ros.node.create_subscription(Twist, '/cmd_vel', twists.append, reliable)
    ros.node.create_subscription(
        Clock, '/clock', lambda m: clocks.append(m.clock.sec * 1_000_000_000 + m.clock.nanosec),
        reliable)

    run = subprocess.run(
        ros2('bag', 'play', str(folder), '--rate', '2', '--topics', '/gaitnet/robot_state',
             '--clock', '50', '--wait-for-subscribers', str(MATCH_TIMEOUT_S)),
        env=ros_env, capture_output=True, text=True, timeout=60)
    time.sleep(0.3)
    assert run.returncode == 0, run.stderr
    assert [tick for _, tick in arrivals] == list(range(1, 51)), run.stderr
    assert twists == [], '--topics must filter /cmd_vel out'
    # after the first message, playback may pause until the subscriber acknowledged it
    span = arrivals[-1][0] - arrivals[1][0]
    assert 0.2 < span < 1.5, f'0.96 s of bag at rate 2 took {span:.3f} s'
    assert clocks, 'no /clock published with --clock'
    assert clocks == sorted(clocks)
    assert bag.start_ns <= clocks[0] and clocks[-1] <= bag.end_ns + 100_000_000

    arrivals.clear()
    run = subprocess.run(
        ros2('bag', 'play', str(folder), '--rate', '4', '--start-offset', '0.5',
             '--topics', 'gaitnet/robot_state', '--wait-for-subscribers', str(MATCH_TIMEOUT_S)),
        env=ros_env, capture_output=True, text=True, timeout=60)
    time.sleep(0.3)
    assert run.returncode == 0, run.stderr
    assert [tick for _, tick in arrivals] == list(range(26, 51)), run.stderr


def test_play_qos_overrides_replace_the_recorded_qos(ros: Ros, ros_env: dict[str, str],
                                                    tmp_path: Path) -> None:
    """`--qos-profile-overrides-path`: the player offers the file's profile for the topics it
    names (seen in the graph's endpoint info) and the recorded one for the rest."""
    from gaitnet_msgs.msg import RobotState
    from rclpy.qos import DurabilityPolicy

    folder = tmp_path / 'play'
    _play_bag(folder)
    overrides = tmp_path / 'overrides.yaml'
    overrides.write_text('/gaitnet/robot_state:\n  reliability: best_effort\n'
                         '  durability: transient_local\n  depth: 5\n')
    best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    ros.node.create_subscription(RobotState, '/gaitnet/robot_state', lambda m: None,
                                 best_effort)
    proc = subprocess.Popen(
        ros2('bag', 'play', str(folder), '--qos-profile-overrides-path', str(overrides),
             '--delay', '30', '--loop'),
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        seen: dict[str, Any] = {}
        end = time.monotonic() + MATCH_TIMEOUT_S
        while len(seen) < 2 and time.monotonic() < end:
            assert proc.poll() is None, proc.communicate()
            for topic in ('/gaitnet/robot_state', '/cmd_vel'):
                for info in ros.node.get_publishers_info_by_topic(topic):
                    if info.node_name == 'rosbag2_player':
                        seen[topic] = info.qos_profile
            time.sleep(0.1)
        assert set(seen) == {'/gaitnet/robot_state', '/cmd_vel'}, seen
        assert seen['/gaitnet/robot_state'].reliability == ReliabilityPolicy.BEST_EFFORT
        assert seen['/gaitnet/robot_state'].durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert seen['/cmd_vel'].reliability == ReliabilityPolicy.RELIABLE  # as recorded
        assert seen['/cmd_vel'].durability == DurabilityPolicy.VOLATILE
    finally:
        code, _, err = stop(proc)
    assert code == 0, err


def test_record_all_discovers_new_topics_and_switches_to_sim_time(
        ros: Ros, ros_env: dict[str, str], tmp_path: Path) -> None:
    """`record -a` started before the sim: early messages and later topics, one time base."""
    from gaitnet_msgs.msg import RobotState
    from geometry_msgs.msg import Twist
    from rosgraph_msgs.msg import Clock

    out_dir = tmp_path / 'all'
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    cmd = ros.node.create_publisher(Twist, '/cmd_vel', reliable)
    proc = subprocess.Popen(ros2('bag', 'record', '-a', '-o', str(out_dir)), env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_matched([cmd], proc)
        for i in range(5):  # before any /clock: recorded on the system clock, for now
            cmd.publish(Twist())
            time.sleep(0.05)
        clock = ros.node.create_publisher(Clock, '/clock', reliable)
        state = ros.node.create_publisher(RobotState, '/gaitnet/robot_state', reliable)
        wait_matched([clock, state], proc)  # new topics discovered while recording
        for tick in range(1, 21):
            clock.publish(make_message('rosgraph_msgs/msg/Clock', tick, tick * 1_000_000))
            state.publish(make_message('gaitnet_msgs/msg/RobotState', tick, tick * 1_000_000))
            time.sleep(0.005)
        time.sleep(1.0)
        code, _, err = stop(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert code == 0, err
    bag = BagReader(out_dir)
    counts = {t: i.message_count for t, i in bag.topics.items()}
    assert counts['/cmd_vel'] == 5 and counts['/clock'] == 20, counts
    assert counts['/gaitnet/robot_state'] == 20, counts
    times = [m.log_time for m in bag.messages()]
    assert max(times) <= 20_000_000, 'every log time is sim time (no system-clock stamps)'
    early = [m.log_time for m in bag.messages(['/cmd_vel'])]
    assert early == [1_000_000] * 5, 'early messages take the first /clock time'
