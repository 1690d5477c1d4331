"""The Foxglove bridge over real DDS: a WebSocket client (Foxglove's protocol) gets the
graph's channels with ros2msg schemas and decodes /gaitnet/robot_state and /tf from them."""

from __future__ import annotations

import asyncio
import json
import os
from pathlib import Path
import re
import signal
import struct
import subprocess
import time

from mcap_ros2._dynamic import generate_dynamic
from nodes import ros2_run, stop, wait_log
import pytest
import websockets

PROTOCOL = 'foxglove.sdk.v1'  # foxglove-sdk's subprotocol (the Foxglove app offers it)
WANTED = ('/gaitnet/robot_state', '/tf', '/tf_static')


def start_bridge(log: Path, *args: str) -> subprocess.Popen:
    out = log.open('w')
    return subprocess.Popen(['ros2', 'run', 'gaitnet_tools', 'foxglove_bridge', *args],
                            stdout=out, stderr=subprocess.STDOUT,
                            env=dict(os.environ, PYTHONUNBUFFERED='1'))


def bridge_port(log: Path) -> int:
    wait_log(log, 'foxglove bridge ready', 60)
    return int(re.search(r'ws://127\.0\.0\.1:(\d+)', log.read_text()).group(1))


async def receive(port: int, timeout: float) -> tuple[dict, dict[str, list]]:
    """Connect, subscribe to WANTED once advertised; returns (channels by topic, decoded
    messages by topic)."""
    channels: dict[str, dict] = {}
    decoded: dict[str, list] = {t: [] for t in WANTED}
    by_sub: dict[int, tuple[str, object]] = {}
    end = time.monotonic() + timeout
    async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=[PROTOCOL]) as ws:
        assert ws.subprotocol == PROTOCOL
        while time.monotonic() < end:
            if len(decoded['/gaitnet/robot_state']) >= 20 and len(decoded['/tf']) >= 5 \
                    and decoded['/tf_static']:
                break
            try:
                frame = await asyncio.wait_for(ws.recv(), max(0.1, end - time.monotonic()))
            except TimeoutError:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                unknown = re.fullmatch(r'Unknown channel ID: (\d+)', msg.get('message', ''))
                if msg['op'] == 'status' and unknown:
                    # foxglove-sdk advertises a new channel a moment before it takes
                    # subscriptions to it: subscribe again
                    await asyncio.sleep(0.1)
                    channel = int(unknown.group(1))
                    sub = next(s for s, (c, _) in by_sub.items() if c == channel)
                    await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                        {'id': sub, 'channelId': channel}]}))
                if msg['op'] != 'advertise':
                    continue
                for ch in msg['channels']:
                    channels[ch['topic']] = ch
                    if ch['topic'] in WANTED and ch['id'] not in {c for c, _ in
                                                                  by_sub.values()}:
                        sub = len(by_sub) + 1
                        parse = generate_dynamic(ch['schemaName'], ch['schema'])
                        by_sub[sub] = (ch['id'], (ch['topic'], parse[ch['schemaName']]))
                        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                            {'id': sub, 'channelId': ch['id']}]}))
                continue
            assert frame[0] == 0x01, f'opcode {frame[0]}'  # message data
            sub, log_ns = struct.unpack_from('<IQ', frame, 1)
            topic, parse = by_sub[sub][1]
            decoded[topic].append((log_ns, parse(frame[13:])))
    return channels, decoded


@pytest.mark.parametrize('sim_time', [False, True], ids=['system_clock', 'sim_time'])
def test_client_receives_decoded_robot_state_and_tf(tmp_path, sim_time: bool) -> None:
    sim_log, bridge_log = tmp_path / 'sim.log', tmp_path / 'bridge.log'
    params = {'mode': 'realtime', 'realtime_wait_for_command': False, 'terrain.kind': 'flat'}
    with ros2_run('gaitnet_sim', 'sim', params, sim_log):
        wait_log(sim_log, 'sim ready', 60)
        bridge = start_bridge(bridge_log, '--port', '0',
                              *(['--use-sim-time'] if sim_time else []))
        try:
            port = bridge_port(bridge_log)
            channels, decoded = asyncio.run(receive(port, 60))
        finally:
            code = stop(bridge)
    assert code == 0, bridge_log.read_text()
    for topic, type_name in (('/gaitnet/robot_state', 'gaitnet_msgs/msg/RobotState'),
                             ('/tf', 'tf2_msgs/msg/TFMessage'),
                             ('/clock', 'rosgraph_msgs/msg/Clock')):
        ch = channels[topic]
        assert (ch['encoding'], ch['schemaEncoding'], ch['schemaName']) == \
            ('cdr', 'ros2msg', type_name), ch
    assert 'MSG: geometry_msgs/Pose' in channels['/gaitnet/robot_state']['schema']
    log_times = [t for t, _ in decoded['/gaitnet/robot_state']]
    states = [m for _, m in decoded['/gaitnet/robot_state']]
    assert len(states) >= 20, {t: len(v) for t, v in decoded.items()}
    stamps = [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in states]
    if sim_time:  # the latest /clock handled at arrival: at most a little behind the state
        assert all(-500_000_000 < t - st <= 0 for t, st in zip(log_times, stamps)), \
            list(zip(log_times, stamps))[:5]
    else:
        assert all(abs(t - time.time_ns()) < 120 * 10**9 for t in log_times)
    ticks = [s.tick for s in states]
    assert ticks == sorted(ticks) and ticks[-1] > ticks[0]
    assert all(s.header.frame_id == 'odom' and len(s.joint_position) == 12 for s in states)
    assert 0.0 < states[-1].base_pose.position.z < 0.5
    tf = decoded['/tf'][-1][1]
    pairs = {(t.header.frame_id, t.child_frame_id) for t in tf.transforms}
    assert ('odom', 'base_link') in pairs and ('FL_calf', 'FL_thigh') not in pairs
    assert {('base_link', 'FL_hip'), ('FL_hip', 'FL_thigh'), ('RR_thigh', 'RR_calf')} <= pairs
    # /tf_static is latched: the bridge re-sends its message to the client that subscribes
    static = {t.child_frame_id for t in decoded['/tf_static'][0][1].transforms}
    assert {'FL_foot', 'imu'} <= static


def test_bad_arguments_and_a_busy_port(tmp_path) -> None:
    out = subprocess.run(['ros2', 'run', 'gaitnet_tools', 'foxglove_bridge', '--port', '70000'],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and 'not a port number' in out.stderr
    first_log = tmp_path / 'first.log'
    first = start_bridge(first_log, '--port', '0')
    try:
        port = bridge_port(first_log)
        busy = subprocess.run(['ros2', 'run', 'gaitnet_tools', 'foxglove_bridge', '--port',
                               str(port)], capture_output=True, text=True, timeout=60)
        assert busy.returncode == 1 and f'cannot serve on 127.0.0.1:{port}' in busy.stderr
    finally:
        first.send_signal(signal.SIGINT)
        assert stop(first) == 0


@pytest.mark.parametrize('path', ['layouts/gaitnet.foxglove.json'])
def test_shipped_layout_names_topics_the_graph_publishes(path: str) -> None:
    root = Path(__file__).resolve().parents[2] / 'ros2_ws' / 'src' / 'gaitnet_tools'
    layout = json.loads((root / path).read_text())
    text = json.dumps(layout['configById'])
    for topic in ('/gaitnet/terrain_markers', '/gaitnet/planner_markers', '/gaitnet/robot_state',
                  '/gaitnet/controller_status', '/diagnostics', '/robot_description'):
        assert topic in text, topic
    panels = set(layout['configById'])

    def leaves(node: object) -> set[str]:
        if isinstance(node, str):
            return {node}
        return leaves(node['first']) | leaves(node['second'])

    assert leaves(layout['layout']) == panels


def test_bringup_starts_the_bridge_with_the_graph(tmp_path) -> None:
    from gaitnet_tools.bringup import Graph, GraphConfig, parse_args

    assert 'foxglove_bridge' not in parse_args([])[0].nodes
    cfg = parse_args(['--no-planner', '--foxglove', '--foxglove-port', '0'])[0]
    assert cfg.nodes[-1] == 'foxglove_bridge' and cfg.foxglove_port == 0
    cfg = GraphConfig(mode='lockstep', nodes=('sim', 'controller', 'foxglove_bridge'),
                      terrain='flat', void_density=0.0, duration=1.0, foxglove_port=0,
                      log_dir=tmp_path)
    graph = Graph(cfg)
    try:
        graph.start()
        node, code = graph.wait(timeout=180)
        assert (node, code) == ('sim', 0), graph.tail(node)
        log = (tmp_path / 'foxglove_bridge.log').read_text()
        assert 'foxglove bridge ready' in log and "Subscribed to topic '/tf'" in log, log
    finally:
        graph.stop()
