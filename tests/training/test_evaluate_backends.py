"""The backends of the fan-out (gaitnet_training.fanout): Ray actors on a local Ray instance
give evaluate.py the rows, pretrain_bc.py the demonstrations and collect_costmaps.py the
samples of the local process pool (wall times aside), and the backend options are checked."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from gaitnet_training.evaluation import cli as evaluate
import pytest

GRID = ['--policy', 'scripted', '--void-densities', '0,0.4', '--velocities', '0.15',
        '--duration', '1', '--trials', '2', '--seed', '11', '--batch', '1', '--workers', '2',
        '--no-progress']


def stable_rows(out: Path) -> list[dict[str, str]]:
    with (out / 'results.csv').open(newline='') as f:
        rows = [{k: v for k, v in r.items() if k != 'wall_time'} for r in csv.DictReader(f)]
    return sorted(rows, key=lambda r: (r['cell'], int(r['trial'])))


@pytest.mark.slow
def test_ray_writes_the_rows_of_the_process_pool(tmp_path: Path) -> None:
    assert evaluate.main([*GRID, '--out', str(tmp_path / 'mp')]) == 0
    assert evaluate.main([*GRID, '--backend', 'ray', '--out', str(tmp_path / 'ray')]) == 0
    mp_rows, ray_rows = stable_rows(tmp_path / 'mp'), stable_rows(tmp_path / 'ray')
    assert len(mp_rows) == 4
    assert ray_rows == mp_rows
    run = json.loads((tmp_path / 'ray' / 'summary.json').read_text())['runs'][-1]
    assert (run['backend'], run['workers'], run['episodes_run']) == ('ray', 2, 4)
    # the backend is not part of the run's config: a ray run resumes an mp folder
    assert ((tmp_path / 'ray' / 'config.json').read_text()
            == (tmp_path / 'mp' / 'config.json').read_text())


def test_backend_options_are_checked(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert evaluate.main([*GRID, '--ray-address', 'auto', '--out', str(tmp_path / 'a')]) == 2
    assert '--ray-address needs --backend ray' in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        evaluate.main([*GRID, '--backend', 'dask', '--out', str(tmp_path / 'b')])
    assert exc.value.code == 2
    assert not (tmp_path / 'a').exists() and not (tmp_path / 'b').exists()


# The other two collection stages on the same fan-out (gaitnet_training.fanout).

def test_ray_collects_the_demonstrations_of_the_process_pool(tmp_path: Path) -> None:
    """pretrain_bc.py: the driver writes the episodes in the plan's order, so demos.npz and
    the episode log (wall times aside) are the same on Ray as on the pool."""
    from gaitnet_planner.checkpoints import save_checkpoint
    from gaitnet_planner.networks import CostMapModel
    from gaitnet_training import pretrain_bc
    import numpy as np
    import torch

    torch.manual_seed(0)
    net = save_checkpoint(tmp_path / 'costmap.pt', CostMapModel(), data='untrained test net')
    common = ['--smoke', '--costmap', str(net), '--workers', '2', '--no-progress']
    assert pretrain_bc.main([*common, '--out', str(tmp_path / 'mp')]) == 0
    assert pretrain_bc.main([*common, '--backend', 'ray', '--out', str(tmp_path / 'ray')]) == 0
    a, b = np.load(tmp_path / 'mp' / 'demos.npz'), np.load(tmp_path / 'ray' / 'demos.npz')
    assert sorted(a.files) == sorted(b.files) and len(a['label']) > 0
    for k in a.files:
        assert np.array_equal(a[k], b[k]), k

    def log(name: str) -> list[dict]:
        entries = json.loads((tmp_path / name / 'episodes.json').read_text())
        return [{k: v for k, v in e.items() if k != 'wall_s'} for e in entries]

    assert log('ray') == log('mp') and len(log('mp')) == 2


def test_ray_collects_the_cost_map_samples_of_the_process_pool(tmp_path: Path) -> None:
    """collect_costmaps.py: two workers on Ray write the samples two pool workers write."""
    from gaitnet_training import collect_costmaps, train_costmap
    import numpy as np

    common = ['--smoke', '--seed', '3', '--workers', '2']
    assert collect_costmaps.main([*common, '--out', str(tmp_path / 'mp')]) == 0
    assert collect_costmaps.main([*common, '--backend', 'ray',
                                  '--out', str(tmp_path / 'ray')]) == 0
    a, b = train_costmap.load_dataset(tmp_path / 'mp'), train_costmap.load_dataset(
        tmp_path / 'ray')
    assert a.maps.shape[0] == 2  # one sample per worker
    order_a, order_b = np.lexsort(a.xc.T), np.lexsort(b.xc.T)
    assert np.array_equal(a.xc[order_a], b.xc[order_b])
    assert np.array_equal(a.maps[order_a], b.maps[order_b])


def test_the_collectors_check_their_backend_options(tmp_path: Path) -> None:
    from gaitnet_training import collect_costmaps, pretrain_bc

    with pytest.raises(SystemExit, match='--ray-address needs --backend ray'):
        collect_costmaps.main(['--smoke', '--ray-address', 'auto', '--out', str(tmp_path / 'c')])
    with pytest.raises(SystemExit) as exc:
        pretrain_bc.main(['--smoke', '--ray-address', 'auto', '--out', str(tmp_path / 'p')])
    assert exc.value.code == 2
    assert not (tmp_path / 'c').exists() and not (tmp_path / 'p').exists()
