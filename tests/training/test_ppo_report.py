"""ppo_report.py's blocks on a hand-made metrics.csv, and its errors."""

from __future__ import annotations

from pathlib import Path

from gaitnet_training import ppo_report as pr
import pytest

HEADER = ('iteration,decisions,wall_s,episodes,survival,level_mean,ppo_anchor_kl,'
          'ppo_approx_kl,ppo_learning_rate,ppo_entropy,swing_mean,decisions_per_s')


def write_run(folder: Path, rows: list[str], tail: str = '') -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / 'metrics.csv').write_text('\n'.join([HEADER, *rows]) + '\n' + tail)
    return folder


# Three iterations of 100 decisions: 4 episodes at survival 0.5 (2 falls), none, 2 all
# survived; the anchor KL empty in the first (a critic-only iteration).
ROWS = ['1,100,10.0,4,0.5,5.0,,0.01,1e-4,0.5,0.20,200',
        '2,200,20.0,0,nan,5.0,0.02,0.02,2e-4,0.6,0.21,300',
        '3,300,30.0,2,1.0,6.0,0.04,0.03,3e-4,0.7,0.22,400']


def test_blocks_count_falls_and_decisions(tmp_path: Path) -> None:
    rows = pr.read_metrics(write_run(tmp_path / 'run', ROWS) / 'metrics.csv')
    first, second = pr.blocks(rows, every=2)
    assert (first.first, first.last, first.decisions, first.falls, first.episodes) == (
        1, 2, 200, 2, 4)
    assert first.falls_per_1k == pytest.approx(10.0)
    assert first.survival == pytest.approx(0.5)
    assert first.anchor_kl == pytest.approx(0.02)  # the empty cell is left out of the mean
    assert first.level == pytest.approx(5.0)
    assert (second.first, second.last, second.decisions, second.falls) == (3, 3, 100, 0)
    assert second.wall_s == pytest.approx(30.0)


def test_first_iteration_and_a_killed_runs_last_line(tmp_path: Path) -> None:
    run = write_run(tmp_path / 'run', ROWS, tail='4,400,40')  # truncated: left out
    rows = pr.read_metrics(run / 'metrics.csv')
    assert [int(r['iteration']) for r in rows] == [1, 2, 3]
    (only,) = pr.blocks(rows, every=10, first=2)
    # Decisions from the cumulative column: iterations 2 and 3 collected 100 each.
    assert (only.first, only.last, only.decisions, only.falls) == (2, 3, 200, 0)
    with pytest.raises(ValueError, match='every'):
        pr.blocks(rows, every=0)


def test_cli_table_and_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = write_run(tmp_path / 'run', ROWS)
    assert pr.main([str(run), '--every', '3']) == 0
    out = capsys.readouterr().out
    assert '| 1-3 | 300 | 6.67 | 6 (0.667) |' in out
    assert '300 decisions in all' in out
    assert pr.main([str(tmp_path / 'missing')]) == 2
    assert 'no ' in capsys.readouterr().err
    assert pr.main([str(run), '--first', '9']) == 2
    assert 'no iteration from 9 on' in capsys.readouterr().err
    empty = write_run(tmp_path / 'empty', [])
    assert pr.main([str(empty)]) == 2
    assert 'no complete metrics row' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        pr.main([str(run), '--every', '0'])


def test_a_mixed_run_splits_survival_by_terrain(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    header = HEADER + ',survival_curriculum,survival_strip'
    rows = ['1,100,10.0,4,0.5,5.0,,0.01,1e-4,0.5,0.20,200,1.0,0.0',
            '2,200,20.0,2,1.0,5.0,0.02,0.02,2e-4,0.6,0.21,300,1.0,nan',
            '3,300,30.0,2,0.5,6.0,0.04,0.03,3e-4,0.7,0.22,400,0.0,1.0']
    folder = tmp_path / 'mixed'
    folder.mkdir()
    (folder / 'metrics.csv').write_text('\n'.join([header, *rows]) + '\n')
    (block,) = pr.blocks(pr.read_metrics(folder / 'metrics.csv'), every=3)
    # Weighted by each iteration's episodes (both terrains): (4 x 1 + 2 x 1 + 2 x 0) / 8 on
    # the tiles; the empty strip cell is left out: (4 x 0 + 2 x 1) / 6.
    assert block.survival_tiles == pytest.approx(0.75)
    assert block.survival_strip == pytest.approx(1 / 3)
    assert pr.main([str(folder), '--every', '3']) == 0
    out = capsys.readouterr().out
    assert 'survival tiles / strip' in out and '| 0.750 / 0.333 |' in out
    # A run on one terrain has no such column.
    assert pr.main([str(write_run(tmp_path / 'one', ROWS)), '--every', '3']) == 0
    assert 'tiles / strip' not in capsys.readouterr().out
