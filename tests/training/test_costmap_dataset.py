"""Cost-map data set: sample message round trip through a bag, loading, split, metrics."""

from __future__ import annotations

from pathlib import Path

from gaitnet_training import bagio
from gaitnet_training import collect_costmaps as cc
from gaitnet_training import train_costmap as tc
import numpy as np


def write_samples(out: Path, n: int, seed: int = 0, discard: list[int] | None = None
                  ) -> list[dict]:
    """n random samples in shard w0_s00000 of out; returns what was written."""
    rng = np.random.default_rng(seed)
    st = cc.SearchState(0, rng)
    writer = cc.ShardWriter(out, st)
    written = []
    for i in range(n):
        raw = rng.normal(size=(4, 5, 5))
        raw[0, 0, i % 5] = np.inf
        factors = rng.normal(size=(7, 4, 5, 5))
        factors[:, 0, 0, i % 5] = np.nan
        s = dict(xc=rng.normal(size=18).astype(np.float32),
                 maps=np.stack([cc.costs.normalize_map(c) for c in raw]).astype(np.float32),
                 costs=raw.astype(np.float32), factors=factors.astype(np.float32),
                 meta=dict(worker=0, tree=i // 4, node=i, parent=i - 1, depth=i % 4,
                           fallen=i, branch=i // 2))
        writer.write(cc.SAMPLE_TOPIC, cc.pack_sample(
            s['xc'], s['maps'], s['costs'], s['factors'],
            [s['meta'][k] for k in cc.META_FIELDS]))
        written.append(s)
    if discard:
        writer.write(cc.DISCARD_TOPIC, cc.pack_discard(discard))
    writer.close()
    return written


def test_round_trip(tmp_path: Path) -> None:
    written = write_samples(tmp_path, 3)
    msgs = list(bagio.read_messages(tmp_path / 'w0_s00000', topics=[cc.SAMPLE_TOPIC]))
    assert len(msgs) == 3
    for m, s in zip(msgs, written):
        assert m.type == cc.MSG_TYPE
        assert [(d.label, d.size) for d in m.msg.layout.dim] == list(cc.SAMPLE_SEGMENTS)
        back = cc.unpack_sample(m.msg.data)
        for key in ('xc', 'maps', 'costs', 'factors'):
            np.testing.assert_array_equal(back[key], s[key])
        assert back['meta'] == s['meta']


def test_load_drops_discarded_and_splits_by_group(tmp_path: Path) -> None:
    write_samples(tmp_path, 12, discard=[3, 4])
    ds = tc.load_dataset(tmp_path)
    assert len(ds.xc) == 10 and ds.discarded == 2
    assert sorted(m['node'] for m in ds.meta) == [0, 1, 2, 5, 6, 7, 8, 9, 10, 11]
    train, val = tc.split_by_group(ds.group, 0.3, seed=1)
    assert len(val) >= 3 and len(train) + len(val) == 10
    assert not set(ds.group[train]) & set(ds.group[val])


def test_within_one_cell() -> None:
    truth = np.ones((2, 4, 5, 5))
    pred = np.ones((2, 4, 5, 5))
    truth[:, :, 2, 2] = 0.0
    pred[0, :, 3, 3] = 0.0  # diagonal neighbour: hit
    pred[1, :, 0, 2] = 0.0  # two rows away: miss
    truth[1, 3] = 1.0  # all failed: not scored
    hit, valid = tc.within_one_cell(pred, truth)
    assert hit[0].all() and not hit[1].any()
    assert valid.sum() == 7
    assert tc.rates(hit, valid)['within_one_cell'] == 4 / 7
