"""A corrupt chunk in a closed bag: readers raise BagError naming the file and offset, and
`ros2 bag info` lists the chunk and exits 2."""

from __future__ import annotations

from pathlib import Path

from gaitnet_tools import bag
from gaitnet_tools.bag_format import BagError, BagReader
from gaitnet_training import bagio
from mcap.reader import make_reader
import pytest

from bags.make_samples import write_sample_bag


def corrupt_first_chunk(folder: Path) -> int:
    """Overwrite bytes inside the first chunk's compressed data; returns its offset."""
    path = next(folder.glob('*.mcap'))
    with path.open('rb') as f:
        first = make_reader(f).get_summary().chunk_indexes[0]
    data = bytearray(path.read_bytes())
    mid = first.chunk_start_offset + first.chunk_length // 2
    data[mid:mid + 64] = b'\x00' * 64
    path.write_bytes(bytes(data))
    return first.chunk_start_offset


def test_clean_bag_has_no_corrupt_chunks(tmp_path: Path) -> None:
    write_sample_bag(tmp_path / 'ok', 0.2)
    assert BagReader(tmp_path / 'ok').corrupt_chunks() == []
    assert bag.main(['info', str(tmp_path / 'ok')]) == 0


def test_corrupt_chunk_is_a_bag_error_and_info_exits_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / 'bad'
    write_sample_bag(folder, 0.2)
    offset = corrupt_first_chunk(folder)
    problems = BagReader(folder).corrupt_chunks()
    assert len(problems) == 1 and f'byte offset {offset}' in problems[0]
    with pytest.raises(BagError, match='corrupt data near byte offset'):
        list(BagReader(folder).messages())
    with pytest.raises(BagError, match='.mcap'):
        list(bagio.read_messages(folder))
    assert bag.main(['info', str(folder)]) == 2
    err = capsys.readouterr().err
    assert '1 corrupt chunk' in err and f'byte offset {offset}' in err
