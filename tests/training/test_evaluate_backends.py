"""evaluate.py's backends: Ray actors on a local Ray instance write the same rows as the
local process pool (wall times aside), and the backend options are checked."""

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
