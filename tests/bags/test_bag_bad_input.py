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
