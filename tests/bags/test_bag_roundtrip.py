"""Bags written by gaitnet_tools.bag_format read back by independent readers (no DDS).

Every gaitnet_msgs type and the standard types of the graph, written with BagWriter, decode
to the same values with rosbags (typestore built from the bag's own ros2msg schemas), with
mcap + mcap_ros2 and with training/bagio; the MCAP layout is rosbag2's; `ros2 bag info` shows
the right counts, duration and types.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

from gaitnet_tools import bag
from gaitnet_tools.bag_format import DELIMITER, parse_qos, type_hash
from gaitnet_training import bagio
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from bags.make_samples import SAMPLE_TOPICS, assert_same, make_message, plain, write_sample_bag

DURATION_S = 0.3
GRAPH_TYPES = {
    'gaitnet_msgs/msg/RobotState', 'gaitnet_msgs/msg/HeightMap',
    'gaitnet_msgs/msg/FootstepCandidates', 'gaitnet_msgs/msg/FootstepAction',
    'gaitnet_msgs/msg/JointCommand', 'gaitnet_msgs/msg/ControllerStatus',
    'rosgraph_msgs/msg/Clock', 'geometry_msgs/msg/Twist', 'sensor_msgs/msg/JointState',
    'nav_msgs/msg/Odometry', 'diagnostic_msgs/msg/DiagnosticArray',
    'visualization_msgs/msg/MarkerArray',
}


def expected_messages(duration_s: float) -> dict[str, list[tuple[int, Any]]]:
    """What write_sample_bag writes: topic -> [(log time, plain value)] in order."""
    out: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    for tick in range(1, int(round(duration_s * 1000)) + 1):
        for topic, type_name, rate in SAMPLE_TOPICS:
            every = max(1, int(round(1000.0 / rate)))
            if tick % every == 0 or tick == 1:
                out[topic].append((tick * 1_000_000, plain(make_message(type_name, tick,
                                                                        tick * 1_000_000))))
    return out


@pytest.fixture(scope='module')
def sample_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp('bags') / 'sample'
    write_sample_bag(folder, DURATION_S)
    return folder


def test_samples_cover_every_graph_type() -> None:
    assert {t for _, t, _ in SAMPLE_TOPICS} == GRAPH_TYPES
    msg_dir = Path(__file__).resolve().parents[2] / 'ros2_ws/src/gaitnet_msgs/msg'
    ours = {f'gaitnet_msgs/msg/{p.stem}' for p in msg_dir.glob('*.msg')}
    assert ours and ours <= GRAPH_TYPES


def test_rosbags_reads_equal_values(sample_bag: Path) -> None:
    expected = expected_messages(DURATION_S)
    got: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with Reader(sample_bag) as reader:
        store = get_typestore(Stores.EMPTY)
        types: dict[str, Any] = {}
        for conn in reader.connections:
            assert conn.msgdef.format.name == 'MSG'
            types.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            assert conn.digest == type_hash(conn.msgtype)
            qos = conn.ext.offered_qos_profiles
            assert len(qos) == 1 and qos[0].reliability.name in ('RELIABLE', 'BEST_EFFORT')
        store.register(types)
        assert {c.topic for c in reader.connections} == set(expected)
        for conn, timestamp, raw in reader.messages():
            got[conn.topic].append((timestamp, plain(store.deserialize_cdr(raw, conn.msgtype))))
        assert reader.message_count == sum(len(v) for v in expected.values())
    for topic, msgs in expected.items():
        assert [t for t, _ in got[topic]] == [t for t, _ in msgs], topic
        for (_, a), (_, b) in zip(got[topic], msgs):
            assert_same(a, b, topic)


def test_mcap_ros2_decoder_reads_equal_values(sample_bag: Path) -> None:
    expected = expected_messages(DURATION_S)
    got: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    mcap_file = next(sample_bag.glob('*.mcap'))
    with open(mcap_file, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            got[channel.topic].append((message.log_time, plain(decoded)))
    assert set(got) == set(expected)
    for topic, msgs in expected.items():
        assert [t for t, _ in got[topic]] == [t for t, _ in msgs], topic
        for (_, a), (_, b) in zip(got[topic], msgs):
            assert_same(a, b, topic)


def test_mcap_layout_is_rosbag2s(sample_bag: Path) -> None:
    with open(next(sample_bag.glob('*.mcap')), 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == sum(
            len(v) for v in expected_messages(DURATION_S).values())
        assert summary.chunk_indexes, 'messages must be in indexed chunks'
        for schema in summary.schemas.values():
            assert schema.encoding == 'ros2msg'
            assert schema.name in GRAPH_TYPES
        robot = next(s for s in summary.schemas.values()
                     if s.name == 'gaitnet_msgs/msg/RobotState').data.decode()
        sections = robot.split(DELIMITER + '\n')
        names = [s.split('\n', 1)[0] for s in sections[1:]]
        assert names == ['MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time',
                         'MSG: geometry_msgs/Pose', 'MSG: geometry_msgs/Point',
                         'MSG: geometry_msgs/Quaternion', 'MSG: geometry_msgs/Vector3']
        assert sections[0].startswith('# Ground-truth state of the Go1')
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
            [profile] = parse_qos(channel.metadata['offered_qos_profiles'])
            assert profile['history'] == 'keep_last'
        metadata = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        assert len(metadata) == 2 and 'serialized_metadata' in metadata[-1].metadata


def test_info_shows_counts_duration_types(sample_bag: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert bag.main(['info', str(sample_bag)]) == 0
    out = capsys.readouterr().out
    assert 'Storage id:        mcap' in out
    assert 'Duration:          0.299000000s' in out
    expected = expected_messages(DURATION_S)
    assert f'Messages:          {sum(len(v) for v in expected.values())}' in out
    for topic, type_name, _ in SAMPLE_TOPICS:
        line = (f'Topic: {topic} | Type: {type_name} | Count: {len(expected[topic])} | '
                'Serialization Format: cdr')
        assert line in out


def test_info_of_a_single_mcap_file(sample_bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert bag.main(['info', str(next(sample_bag.glob('*.mcap')))]) == 0
    assert 'Topic: /gaitnet/robot_state |' in capsys.readouterr().out


def test_bagio_topic_and_time_window(sample_bag: Path) -> None:
    expected = expected_messages(DURATION_S)
    summary = bagio.info(sample_bag)
    assert summary.topics['/gaitnet/heightmap'] == ('gaitnet_msgs/msg/HeightMap',
                                                    len(expected['/gaitnet/heightmap']))
    assert summary.duration == pytest.approx(0.299)
    window = list(bagio.read_messages(sample_bag, topics=['/gaitnet/robot_state'],
                                      start=0.1, end=0.2))
    assert [m.msg.tick for m in window] == list(range(101, 201))
    assert all(0.1 <= m.t < 0.2 for m in window)
    assert_same(plain(window[0].msg), next(v for t, v in expected['/gaitnet/robot_state']
                                           if t == window[0].log_time))
    assert bagio.to_dict(window[0].msg)['tick'] == 101
    all_topics = {m.topic for m in bagio.read_messages(sample_bag)}
    assert all_topics == set(expected)


def test_playback_qos_follows_the_recorded_profiles(sample_bag: Path) -> None:
    from gaitnet_tools.bag_format import BagReader, playback_qos
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    topics = BagReader(sample_bag).topics
    clock = playback_qos(topics['/clock'].offered_qos_profiles)
    assert clock.reliability == ReliabilityPolicy.BEST_EFFORT
    terrain = playback_qos(topics['/gaitnet/terrain_markers'].offered_qos_profiles)
    assert terrain.durability == DurabilityPolicy.TRANSIENT_LOCAL
    planner = playback_qos(topics['/gaitnet/planner_markers'].offered_qos_profiles)
    assert planner.durability == DurabilityPolicy.VOLATILE
    state = playback_qos(topics['/gaitnet/robot_state'].offered_qos_profiles)
    assert state.reliability == ReliabilityPolicy.RELIABLE
    assert state.durability == DurabilityPolicy.VOLATILE
    # metadata <= v8 int enums (rosbag2 test bags): reliable=1, transient_local=1
    old = [{'history': 3, 'depth': 0, 'reliability': 1, 'durability': 1}]
    qos = playback_qos(old)
    assert qos.reliability == ReliabilityPolicy.RELIABLE
    assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    mixed = old + [{'history': 1, 'depth': 5, 'reliability': 2, 'durability': 2}]
    assert playback_qos(mixed).durability == DurabilityPolicy.VOLATILE
