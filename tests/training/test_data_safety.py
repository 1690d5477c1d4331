"""Data safety of the training writers: a --smoke run leaves the repository unchanged, an
existing output is refused without the explicit flag (non-zero exit, file untouched),
truncated CSV lines are dropped on resume, and unsafe files are refused."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
import pickle
import subprocess
import sys

from gaitnet_planner.checkpoints import file_digest, save_checkpoint
from gaitnet_planner.networks import CostMapModel
from gaitnet_training import outputs, pretrain_bc, train_costmap, train_ppo
from gaitnet_training.evaluation import cli as evaluate
import pytest
from test_costmap_dataset import write_samples
import torch

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / 'ros2_ws/src/gaitnet_planner/models').glob('*'))


def repo_state() -> tuple[set[str], dict[str, str]]:
    """`git status --porcelain` entries and the digests of the shipped models."""
    status = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=all'],
                            cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return set(status.splitlines()), {p.name: file_digest(p) for p in SHIPPED if p.is_file()}


def assert_repo_unchanged(before: tuple[set[str], dict[str, str]]) -> None:
    after = repo_state()
    new = after[0] - before[0]
    assert not new, f'new or changed files in the repository: {sorted(new)}'
    assert after[1] == before[1], 'a shipped model or card changed'


@pytest.fixture(scope='module')
def costmap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp('cm') / 'costmap.pt', CostMapModel(),
                           data='untrained test net')


# ------------------------------------------------------------------ the helpers


def test_drop_partial_line_replaces_the_file(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / 'metrics.csv'
    path.write_text('a,b\n1,2\n3,')
    inode = path.stat().st_ino
    assert outputs.drop_partial_line(path) == 2
    assert path.read_text() == 'a,b\n1,2\n'
    assert path.stat().st_ino != inode, 'repaired by rename, not in place'
    assert 'truncated last line' in capsys.readouterr().err
    assert outputs.drop_partial_line(path) == 0


def test_refuse_existing_exits_2(tmp_path: Path) -> None:
    (tmp_path / 'x').write_text('keep')
    with pytest.raises(SystemExit) as exc:
        outputs.refuse_existing([tmp_path / 'y', tmp_path / 'x'])
    assert exc.value.code == 2 and (tmp_path / 'x').read_text() == 'keep'


# ------------------------------------------------------------------ train_costmap


def run_costmap(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(ROOT / 'training/train_costmap.py'), *args],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)


def test_train_costmap_smoke_leaves_the_repo_alone(tmp_path: Path) -> None:
    write_samples(tmp_path / 'data', 8)
    before = repo_state()
    out = run_costmap('--data', str(tmp_path / 'data'), '--smoke')  # no --out, from ROOT
    assert out.returncode == 0, out.stderr[-3000:]
    assert 'smoke run: writing into' in out.stdout
    assert_repo_unchanged(before)


def test_train_costmap_refuses_an_existing_checkpoint(tmp_path: Path) -> None:
    write_samples(tmp_path / 'data', 8)
    ckpt = tmp_path / 'costmap.pt'
    ckpt.write_bytes(b'old')
    with pytest.raises(SystemExit) as exc:
        train_costmap.main(['--data', str(tmp_path / 'data'), '--smoke', '--out', str(ckpt)])
    assert exc.value.code == 2 and ckpt.read_bytes() == b'old'
    assert train_costmap.main(['--data', str(tmp_path / 'data'), '--smoke', '--out',
                               str(ckpt), '--force']) == 0
    assert ckpt.read_bytes() != b'old'


def test_train_costmap_refuses_code_in_a_search_state(tmp_path: Path) -> None:
    write_samples(tmp_path / 'data', 4)

    class Exploit:
        def __reduce__(self) -> tuple:
            return (os.system, (f'touch {tmp_path / "pwned"}',))

    (tmp_path / 'data' / 'w0_state.pkl').write_bytes(pickle.dumps(Exploit()))
    with pytest.raises(SystemExit, match='not a collect_costmaps.py search state'):
        train_costmap.load_dataset(tmp_path / 'data')
    assert not (tmp_path / 'pwned').exists()


def test_train_costmap_missing_data_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match='is not a folder'):
        train_costmap.main(['--data', str(tmp_path / 'none'), '--smoke'])


# ------------------------------------------------------------------ train_ppo


@pytest.mark.slow
def test_train_ppo_smoke_refusal_and_truncated_metrics(
        costmap: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(ROOT)
    before = repo_state()
    base = ['--smoke', '--costmap', str(costmap), '--no-tensorboard']
    assert train_ppo.main(base) == 0  # no --out: a temporary folder
    assert_repo_unchanged(before)
    run = Path(capsys.readouterr().out.split('smoke run: writing into ')[1].split()[0])
    assert (run / 'checkpoint.pt').is_file()

    # An existing run is refused without --resume / --force, and left as it was.
    metrics = (run / 'metrics.csv').read_bytes()
    with pytest.raises(SystemExit) as exc:
        train_ppo.main(base + ['--out', str(run)])
    assert exc.value.code == 2 and (run / 'metrics.csv').read_bytes() == metrics
    assert '--resume' in capsys.readouterr().err

    # A killed run's partial last row is dropped on resume with a warning.
    (run / 'metrics.csv').write_bytes(metrics + b'3,36,1.5')
    assert train_ppo.main(base + ['--out', str(run), '--resume', '--iterations', '3']) == 0
    assert 'truncated last line' in capsys.readouterr().err
    with (run / 'metrics.csv').open() as f:
        assert [int(r['iteration']) for r in csv.DictReader(f)] == [1, 2, 3]

    # --force starts a new run there; the old rows are kept aside.
    assert train_ppo.main(base + ['--out', str(run), '--force', '--iterations', '1']) == 0
    with (run / 'metrics.csv').open() as f:
        assert [int(r['iteration']) for r in csv.DictReader(f)] == [1]
    assert len(list(run.glob('metrics.*.csv'))) == 1


def test_train_ppo_refuses_an_existing_export(costmap: Path, tmp_path: Path) -> None:
    export = tmp_path / 'gaitnet.pt'
    export.write_bytes(b'shipped')
    with pytest.raises(SystemExit) as exc:
        train_ppo.main(['--smoke', '--costmap', str(costmap), '--out', str(tmp_path / 'run'),
                        '--export', str(export), '--no-tensorboard'])
    assert exc.value.code == 2 and export.read_bytes() == b'shipped'
    assert not (tmp_path / 'run').exists()


def test_train_ppo_checkpoint_loads_weights_only(tmp_path: Path) -> None:
    bad = tmp_path / 'checkpoint.pt'
    torch.save({'model': {}, 'extra': outputs.Path('x')}, bad)  # a non-plain object
    with pytest.raises(SystemExit, match='not a loadable train_ppo.py checkpoint'):
        train_ppo.load_run_checkpoint(bad)
    bad.write_bytes(b'\x80\x04truncated')
    with pytest.raises(SystemExit, match='not a loadable'):
        train_ppo.load_run_checkpoint(bad)


def test_train_ppo_bad_arguments(tmp_path: Path) -> None:
    for argv in (['--learning-rate', 'nan'], ['--resume', '--force'],
                 ['--fixed-duration', '2']):
        with pytest.raises(SystemExit) as exc:
            train_ppo.parse_args(['--out', str(tmp_path), *argv])
        assert exc.value.code == 2


# ------------------------------------------------------------------ evaluate

GRID = ['--policy', 'scripted', '--void-densities', '0', '--velocities', '0.15',
        '--duration', '0.5', '--trials', '1', '--seed', '3', '--no-progress']


def test_evaluate_smoke_other_run_refused_and_atomic_outputs(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    before = repo_state()
    out = tmp_path / 'eval'
    assert evaluate.main(GRID + ['--out', str(out)]) == 0
    assert_repo_unchanged(before)
    results = (out / 'results.csv').read_bytes()
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['episodes'] == 1
    assert not list(out.glob('.*.tmp')), 'no temporary files left behind'
    # Another run's settings in the same folder: refused, nothing written.
    assert evaluate.main(GRID[:-3] + ['--seed', '4', '--no-progress', '--out', str(out)]) == 2
    assert (out / 'results.csv').read_bytes() == results
    # A partial last row is dropped by rename, not by editing the file in place.
    (out / 'results.csv').write_bytes(results + b'0.00_0.15,0,0.15,1,')
    inode = (out / 'results.csv').stat().st_ino
    assert evaluate.main(GRID + ['--out', str(out)]) == 0
    assert (out / 'results.csv').read_bytes() == results
    assert (out / 'results.csv').stat().st_ino != inode


def test_evaluate_corrupt_files_and_arguments_exit_2(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]
                                                     ) -> None:
    out = tmp_path / 'eval'
    out.mkdir()
    (out / 'config.json').write_text('{"policy": ')
    assert evaluate.main(GRID + ['--out', str(out)]) == 2
    assert 'corrupt' in capsys.readouterr().err
    (tmp_path / 'file').write_text('')
    assert evaluate.main(GRID + ['--out', str(tmp_path / 'file')]) == 2
    assert evaluate.main(GRID + ['--out', str(tmp_path / 'x'), '--max-wall-minutes', 'nan']) == 2
    other = tmp_path / 'other'
    other.mkdir()
    (other / 'results.csv').write_text('a,b\n1,2\n')
    assert evaluate.main(GRID + ['--out', str(other)]) == 2
    assert (other / 'results.csv').read_text() == 'a,b\n1,2\n'


# ------------------------------------------------------------------ pretrain_bc


def test_pretrain_bc_refuses_existing_checkpoints(costmap: Path, tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    before = repo_state()
    out = tmp_path / 'bc'
    out.mkdir()
    (out / 'bc.pt').write_bytes(b'trained')
    with pytest.raises(SystemExit) as exc:
        pretrain_bc.main(['--smoke', '--costmap', str(costmap), '--out', str(out)])
    assert exc.value.code == 2 and (out / 'bc.pt').read_bytes() == b'trained'
    assert not (out / 'demos.npz').exists(), 'refused before collecting'
    export = tmp_path / 'gaitnet.pt'
    export.write_bytes(b'shipped')
    with pytest.raises(SystemExit) as exc:
        pretrain_bc.main(['--smoke', '--costmap', str(costmap), '--out', str(tmp_path / 'b2'),
                          '--export', str(export)])
    assert exc.value.code == 2 and export.read_bytes() == b'shipped'
    assert_repo_unchanged(before)
