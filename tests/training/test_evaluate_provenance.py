"""Provenance of results folders: every row carries the commit and config that ran it;
evaluate.py resumes only the same run, and make_results.py refuses a folder with a row of
another config or commit (writing nothing), leaves superseded folders out and labels legacy
ones."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from gaitnet_training import make_results
from gaitnet_training.evaluation import cli as evaluate
from gaitnet_training.evaluation.spec import CSV_FIELDS
from gaitnet_training.results_io import PROVENANCE, config_digest, provenance_problem
import pytest

GRID = ['--policy', 'scripted', '--void-densities', '0', '--velocities', '0.15',
        '--duration', '1', '--trials', '2', '--no-progress']


def read(folder: Path) -> list[dict[str, str]]:
    with (folder / 'results.csv').open(newline='') as f:
        return list(csv.DictReader(f))


def write(folder: Path, rows: list[dict[str, str]], fields=CSV_FIELDS) -> None:
    with (folder / 'results.csv').open('w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=list(fields), extrasaction='ignore')
        w.writeheader()
        w.writerows(rows)


@pytest.fixture(scope='module')
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two runs of the same grid under different seeds: two configs."""
    root = tmp_path_factory.mktemp('results')
    for seed in ('1', '2'):
        assert evaluate.main([*GRID, '--seed', seed, '--out', str(root / f's{seed}')]) == 0
    return root / 's1', root / 's2'


def copy_folder(src: Path, dst: Path) -> Path:
    dst.mkdir(parents=True)
    for name in ('results.csv', 'config.json', 'summary.json'):
        (dst / name).write_bytes((src / name).read_bytes())
    return dst


def test_rows_carry_commit_and_config(runs: tuple[Path, Path]) -> None:
    s1, _ = runs
    config = json.loads((s1 / 'config.json').read_text())
    commit = json.loads((s1 / 'summary.json').read_text())['runs'][-1]['commit']
    assert {r[PROVENANCE] for r in read(s1)} == {f'{commit}/{config_digest(config)}'}
    assert provenance_problem(s1) == ''


def test_a_row_from_another_folder_is_refused(runs: tuple[Path, Path], tmp_path: Path) -> None:
    s1, s2 = runs
    mixed = copy_folder(s1, tmp_path / 'results' / 'mixed')
    write(mixed, read(s1)[:1] + read(s2)[1:])  # trial 1 copied from the other run
    assert 'rows from another run' in provenance_problem(mixed)
    page = tmp_path / 'RESULTS.md'
    assert make_results.main(['--results', str(tmp_path / 'results'), '--out', str(page)]) == 1
    assert not page.exists()
    # marked superseded, it is left out (and listed), and the page is written
    (mixed / 'SUPERSEDED').write_text('assembled by hand, for this test')
    assert make_results.main(['--results', str(tmp_path / 'results'), '--out', str(page)]) == 0
    assert '- `mixed/`: assembled by hand, for this test' in page.read_text()


def test_a_row_of_another_commit_is_refused_and_not_resumed(runs: tuple[Path, Path],
                                                            tmp_path: Path) -> None:
    s1, _ = runs
    other = copy_folder(s1, tmp_path / 'other')
    rows = read(s1)
    digest = rows[0][PROVENANCE].rpartition('/')[2]
    rows[1][PROVENANCE] = f'0000000/{digest}'
    write(other, rows)
    assert 'commit 0000000' in provenance_problem(other)
    # evaluate.py does not add to a folder of another commit (here: more trials)
    grid = [a if a != '2' else '3' for a in GRID]
    assert evaluate.main([*grid, '--seed', '1', '--out', str(other)]) == 2
    assert len(read(other)) == 2


def test_legacy_folder_is_labelled_and_not_extended(runs: tuple[Path, Path],
                                                    tmp_path: Path) -> None:
    s1, _ = runs
    legacy = copy_folder(s1, tmp_path / 'results' / 'legacy')
    write(legacy, read(s1), fields=CSV_FIELDS[:-1])
    assert provenance_problem(legacy) == ''  # cannot be checked
    page = tmp_path / 'RESULTS.md'
    assert make_results.main(['--results', str(tmp_path / 'results'), '--out', str(page)]) == 0
    assert 'Provenance: legacy' in page.read_text()
    grid = [a if a != '2' else '3' for a in GRID]
    assert evaluate.main([*grid, '--seed', '1', '--out', str(legacy)]) == 2


def test_the_protocol_is_recorded_thesis_by_default(runs: tuple[Path, Path]) -> None:
    s1, _ = runs
    config = json.loads((s1 / 'config.json').read_text())
    assert config['policy']['protocol'] == 'thesis'
    assert config['protocol']['name'] == 'thesis'
    assert config['protocol']['min_base_height'] == 0.15
    assert config['protocol']['init_joint_scale'] == [0.45, 0.55]
