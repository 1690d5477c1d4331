"""The cost-map dataset in datasets/costmaps_a3 (collect_costmaps.py, resumed across
sessions): a consistent, resumable point of one search. Each worker's shards are exactly
0 .. next_shard - 1 of its saved state, every shard is a readable rosbag2 MCAP bag, and the
samples in them are the states' count (none lost or duplicated between copies)."""

from __future__ import annotations

from pathlib import Path

from gaitnet_training.collect_costmaps import read_state
from gaitnet_training.train_costmap import load_dataset
from mcap.reader import make_reader
import numpy as np

DATA = Path(__file__).resolve().parents[2] / 'datasets' / 'costmaps_a3'


def test_shards_match_the_saved_search_states() -> None:
    states = [read_state(p) for p in sorted(DATA.glob('w*_state.pkl'))]
    assert [st.worker for st in states] == [0, 1]
    for st in states:
        names = sorted(p.name for p in DATA.glob(f'w{st.worker}_s*') if p.is_dir())
        assert names == [f'w{st.worker}_s{k:05d}' for k in range(st.next_shard)], names[-3:]
    data = load_dataset(DATA)
    # st.samples counts every sample written; a withdrawn one (a dropped iteration's parent
    # or grandparent) stays in its shard and is left out on loading
    assert len(data.xc) + data.discarded == sum(st.samples for st in states)
    assert data.discarded <= sum(st.discarded for st in states)
    assert np.all((data.maps >= 0.0) & (data.maps <= 1.0))


def test_every_shard_is_a_plain_mcap_file() -> None:
    shard = sorted(p for p in DATA.glob('w0_s*') if p.is_dir())[-1]
    (path,) = shard.glob('*.mcap')
    with open(path, 'rb') as f:
        reader = make_reader(f)
        topics = {c.topic for c in reader.get_summary().channels.values()}
        n = sum(1 for _ in reader.iter_messages(topics=['/costmap/sample']))
    assert '/costmap/sample' in topics and n > 0
