"""SIGKILL during `ros2 bag record`: `ros2 bag reindex` recovers a valid bag losing < 1 s."""

from __future__ import annotations

import os
from pathlib import Path
import random
import shutil
import subprocess
import sys
import threading
import time

from gaitnet_msgs.msg import RobotState
from gaitnet_tools.bag_format import BagReader
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

RATE_HZ = 500.0
RECORD_S = 2.0
MAX_LOSS_S = 1.0


def ros2(*args: str) -> list[str]:
    exe = shutil.which('ros2')
    return [exe, *args] if exe else [sys.executable, '-m', 'gaitnet_tools.ros2cli', *args]


def test_sigkill_mid_record_then_reindex_loses_under_a_second(tmp_path: Path) -> None:
    domain = random.Random(os.getpid() ^ time.time_ns()).randint(100, 199)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               FASTDDS_BUILTIN_TRANSPORTS='UDPv4', GAITNET_ROS2_SUBSET='1')
    saved = os.environ.get('FASTDDS_BUILTIN_TRANSPORTS')
    os.environ['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('bag_kill_test', context=context)
    pub = node.create_publisher(RobotState, '/gaitnet/robot_state',
                                QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    out_dir = tmp_path / 'killed'
    proc = subprocess.Popen(ros2('bag', 'record', '/gaitnet/robot_state', '-o', str(out_dir)),
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    running = threading.Event()
    running.set()
    sent: list[int] = []

    def publish() -> None:
        msg = RobotState()
        start = time.monotonic()
        tick = 0
        while running.is_set():
            tick += 1
            msg.tick = tick
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(time.time_ns(),
                                                                    1_000_000_000)
            msg.joint_position[0] = tick * 1e-3
            pub.publish(msg)
            sent.append(tick)
            time.sleep(max(0.0, start + tick / RATE_HZ - time.monotonic()))

    publisher = threading.Thread(target=publish, daemon=True)
    try:
        end = time.monotonic() + 20.0
        while pub.get_subscription_count() == 0:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < end, 'the recorder did not subscribe in time'
            time.sleep(0.05)
        publisher.start()
        time.sleep(RECORD_S)
        proc.kill()  # SIGKILL: no summary, no metadata.yaml
        kill_ns = time.time_ns()
        sent_before_kill = len(sent)
        proc.communicate(timeout=10)
        time.sleep(0.2)
    finally:
        running.clear()
        if publisher.is_alive():
            publisher.join(timeout=5)
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        if saved is None:
            os.environ.pop('FASTDDS_BUILTIN_TRANSPORTS', None)
        else:
            os.environ['FASTDDS_BUILTIN_TRANSPORTS'] = saved

    assert not (out_dir / 'metadata.yaml').exists()
    info = subprocess.run(ros2('bag', 'info', str(out_dir)), env=env, capture_output=True,
                          text=True, timeout=30)
    assert info.returncode == 2 and 'ros2 bag reindex' in info.stderr, info.stderr

    fix = subprocess.run(ros2('bag', 'reindex', str(out_dir)), env=env, capture_output=True,
                         text=True, timeout=60)
    assert fix.returncode == 0, fix.stderr
    assert (out_dir / 'metadata.yaml').is_file()
    assert list(out_dir.glob('*.mcap.truncated')), 'the damaged original is kept'

    bag = BagReader(out_dir)  # indexed again: summary and statistics
    assert bag.topics['/gaitnet/robot_state'].message_count == bag.message_count > 0
    with Reader(out_dir) as reader:
        store = get_typestore(Stores.EMPTY)
        [conn] = reader.connections
        store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        msgs = [store.deserialize_cdr(raw, conn.msgtype) for _, _, raw in reader.messages()]
    ticks = [m.tick for m in msgs]
    assert ticks == sorted(set(ticks)), 'recovered messages in order, each once'
    assert len(ticks) >= sent_before_kill // 2, f'recovered only {len(ticks)}/{sent_before_kill}'
    last = msgs[-1].header.stamp
    loss_s = (kill_ns - (last.sec * 1_000_000_000 + last.nanosec)) * 1e-9
    print(f'SIGKILL at {RATE_HZ:.0f} Hz: recovered {len(msgs)} of {sent_before_kill} messages '
          f'sent before the kill; lost the last {loss_s:.3f} s')
    assert 0.0 <= loss_s < MAX_LOSS_S, f'lost {loss_s:.3f} s of data'
