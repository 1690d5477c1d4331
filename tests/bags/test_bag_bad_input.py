"""Bad input to `ros2 bag`: a clear one-line error, exit code 2, nothing overwritten."""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import struct
import subprocess
import sys

from gaitnet_tools import bag
from gaitnet_tools.bag_format import BagError, BagWriter
from gaitnet_tools.bag_recover import reindex
from gaitnet_training import bagio
import pytest

from bags.make_samples import write_sample_bag


def ros2(*args: str) -> list[str]:
    exe = shutil.which('ros2')
    return [exe, *args] if exe else [sys.executable, '-m', 'gaitnet_tools.ros2cli', *args]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob('*') if p.is_file()}


@pytest.mark.parametrize('verb', ['info', 'play', 'reindex'])
def test_missing_path(verb: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert bag.main([verb, str(tmp_path / 'nope')]) == 2
    err = capsys.readouterr().err
    assert 'does not exist' in err and 'Traceback' not in err


@pytest.mark.parametrize('verb', ['info', 'play', 'reindex'])
def test_not_a_bag(verb: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / 'notes'
    folder.mkdir()
    (folder / 'notes_0.mcap').write_text('this is not an MCAP file\n')
    before = snapshot(folder)
    assert bag.main([verb, str(folder)]) == 2
    assert 'not an MCAP file' in capsys.readouterr().err
    assert bag.main([verb, str(folder / 'notes_0.mcap')]) == 2
    assert 'not an MCAP file' in capsys.readouterr().err
    assert snapshot(folder) == before


def test_folder_without_bag_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / 'readme.txt').write_text('hello')
    for verb in ('info', 'play', 'reindex'):
        assert bag.main([verb, str(tmp_path)]) == 2
        assert '.mcap' in capsys.readouterr().err


def test_broken_metadata_yaml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / 'b'
    write_sample_bag(folder, 0.01)
    (folder / 'metadata.yaml').write_text('rosbag2_bagfile_information: [1, 2\n')
    assert bag.main(['info', str(folder)]) == 2
    assert 'metadata' in capsys.readouterr().err


def _unknown_type_bag(folder: Path) -> None:
    writer = BagWriter(folder)
    writer.add_topic('/mystery', 'nonexistent_msgs/msg/Mystery', definition='int32 value\n',
                     type_description_hash='')
    for i in range(3):
        writer.write('/mystery', b'\x00\x01\x00\x00' + struct.pack('<i', 7 + i), 1000 + i)
    writer.close()


def test_unknown_type(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / 'mystery'
    _unknown_type_bag(folder)
    before = snapshot(folder)
    assert bag.main(['play', str(folder)]) == 2
    err = capsys.readouterr().err
    assert "'nonexistent_msgs/msg/Mystery', which is not installed" in err
    assert bag.main(['info', str(folder)]) == 0  # info needs no types
    assert 'Type: nonexistent_msgs/msg/Mystery | Count: 3' in capsys.readouterr().out
    # bagio decodes from the bag's own schema: no package needed
    assert [m.msg.value for m in bagio.read_messages(folder)] == [7, 8, 9]
    assert snapshot(folder) == before


def test_record_refuses_existing_output(tmp_path: Path) -> None:
    out = tmp_path / 'existing'
    out.mkdir()
    (out / 'keep.txt').write_text('precious')
    env = dict(os.environ, GAITNET_ROS2_SUBSET='1')
    run = subprocess.run(ros2('bag', 'record', '-a', '-o', str(out)), env=env,
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, run.stderr
    assert 'already exists' in run.stderr
    assert snapshot(out) == {'keep.txt': b'precious'}


def test_record_needs_topics(capsys: pytest.CaptureFixture[str]) -> None:
    assert bag.main(['record']) == 2
    assert '--all' in capsys.readouterr().err


def test_bad_play_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / 'ok'
    write_sample_bag(folder, 0.01)
    assert bag.main(['play', str(folder), '--rate', '0']) == 2
    assert '--rate' in capsys.readouterr().err


def test_crashed_bag_points_to_reindex(tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / 'crashed'
    write_sample_bag(folder, 0.2)
    (folder / 'metadata.yaml').unlink()
    mcap_file = next(folder.glob('*.mcap'))
    data = mcap_file.read_bytes()
    mcap_file.write_bytes(data[:len(data) * 2 // 3])  # as a killed recorder leaves it
    assert bag.main(['info', str(folder)]) == 2
    assert 'ros2 bag reindex' in capsys.readouterr().err
    with pytest.raises(BagError, match='reindex'):
        next(bagio.read_messages(folder))
    _, reports, info = reindex(folder)
    assert len(reports) == 1 and 0 < reports[0].messages == info['message_count']
    assert bag.main(['info', str(folder)]) == 0


def test_qos_overrides_parsed_with_ros_defaults(tmp_path: Path) -> None:
    from gaitnet_tools.bag_format import qos_overrides
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    f = tmp_path / 'o.yaml'
    f.write_text('/a:\n  history: keep_all\n  durability: transient_local\n'
                 '  deadline: {sec: 1, nsec: 500000000}\n'
                 '/b:\n  reliability: BEST_EFFORT\n  depth: 3\n')
    got = qos_overrides(f)
    assert set(got) == {'/a', '/b'}
    a, b = got['/a'], got['/b']
    assert a.history == HistoryPolicy.KEEP_ALL and a.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert a.reliability == ReliabilityPolicy.RELIABLE  # left out: ROS's default
    assert a.deadline.nanoseconds == 1_500_000_000
    assert b.reliability == ReliabilityPolicy.BEST_EFFORT and b.depth == 3
    assert b.history == HistoryPolicy.KEEP_LAST and b.durability == DurabilityPolicy.VOLATILE


@pytest.mark.parametrize('text, says', [
    ('- /a\n', 'expected a mapping of topic names'),
    ('/a: reliable\n', 'expected a mapping of policies'),
    ('/a:\n  reliability: sometimes\n', "reliability 'sometimes' is not one of"),
    ('/a:\n  depth: -1\n', 'depth -1 is not a count'),
    ('/a:\n  depth: ten\n', "depth 'ten' is not a count"),
    ('/a:\n  lifespan: {sec: 1}\n', 'lifespan needs both sec and nsec'),
    ('/a:\n  deph: 10\n', "unknown policy 'deph'"),
    ('/a: [\n', 'is not YAML (line 2)'),
    ('1:\n  depth: 10\n', 'a topic name must be a non-empty string'),
    ('/a:\n  depth: 2147483648\n', 'is not a count from 0 to'),
    ('/a:\n  depth: 10\n  deadline: {sec: true, nsec: 0}\n', 'deadline needs both sec'),
    ('/a:\n  depth: 10\n  lifespan: {sec: 10000000000, nsec: 0}\n', 'too long for a ROS'),
    ('/a:\n  depth: 0\n', 'depth 0 with keep_last would store nothing'),
    ('/a:\n  reliability: reliable\n', 'History and/or depth settings are required'),
    ('/a:\n  history: keep_last\n', 'KEEP_LAST without a depth'),
])
def test_bad_qos_overrides_file(text: str, says: str, tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / 'b'
    write_sample_bag(folder, 0.01)
    f = tmp_path / 'o.yaml'
    f.write_text(text)
    assert bag.main(['play', str(folder), '--qos-profile-overrides-path', str(f)]) == 2
    err = capsys.readouterr().err
    assert says in err and 'Traceback' not in err, err
    assert len(err.strip().splitlines()) == 1, err


def test_missing_qos_overrides_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / 'b'
    write_sample_bag(folder, 0.01)
    assert bag.main(['play', str(folder), '--qos-profile-overrides-path',
                     str(tmp_path / 'none.yaml')]) == 2
    assert 'Cannot read QoS overrides' in capsys.readouterr().err
