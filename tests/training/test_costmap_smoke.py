"""--smoke runs of the cost-map collector and trainer (each a few seconds)."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

from gaitnet_planner.checkpoints import checkpoint_meta, load_costmap
from test_costmap_dataset import write_samples
import torch

ROOT = Path(__file__).resolve().parents[2]


def run(script: str, *args: str) -> str:
    out = subprocess.run([sys.executable, str(ROOT / 'training' / script), *args],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    return out.stdout


def test_collect_smoke(tmp_path: Path) -> None:
    out = tmp_path / 'cm'
    log = run('collect_costmaps.py', '--out', str(out), '--smoke', '--seed', '3')
    assert '1 samples' in log
    assert (out / 'w0_s00000' / 'metadata.yaml').is_file()
    assert (out / 'w0_state.pkl').is_file()
    log = run('collect_costmaps.py', '--out', str(out), '--smoke', '--resume')
    assert '2 samples' in log
    from gaitnet_training import train_costmap as tc
    ds = tc.load_dataset(out)
    assert ds.maps.shape == (2, 4, 5, 5) and ds.maps.min() >= 0 and ds.maps.max() <= 1
    assert ds.collect_seconds and ds.collect_seconds > 0


def test_train_smoke(tmp_path: Path) -> None:
    write_samples(tmp_path / 'data', 16)
    ckpt = tmp_path / 'costmap.pt'
    run('train_costmap.py', '--data', str(tmp_path / 'data'), '--out', str(ckpt), '--smoke',
        '--figures', str(tmp_path / 'fig'))
    model = load_costmap(ckpt)
    assert model(torch.zeros(2, 18)).shape == (2, 4, 5, 5)
    meta = checkpoint_meta(ckpt)
    assert 'val_within_one_cell' in meta['metrics'] and meta['samples'] == 16
    assert ckpt.with_suffix('.md').read_text().startswith('# Model card: costmap')
    assert {p.name for p in (tmp_path / 'fig').iterdir()} == {
        'costmap_examples.png', 'costmap_coverage.png', 'costmap_training.png'}


def test_aggregate_smoke_adds_policy_states(tmp_path: Path) -> None:
    out = tmp_path / 'cm'
    run('collect_costmaps.py', '--out', str(out), '--smoke', '--seed', '3')
    log = run('aggregate_costmaps.py', '--data', str(out), '--smoke', '--duration', '3')
    assert '1 new samples' in log
    assert (out / 'w100_s00000' / 'metadata.yaml').is_file()
    from gaitnet_training import train_costmap as tc
    ds = tc.load_dataset(out)
    workers = sorted(m['worker'] for m in ds.meta)
    assert workers == [0, 100], 'tree-search and aggregated samples in one dataset'
    agg = next(i for i, m in enumerate(ds.meta) if m['worker'] == 100)
    assert ds.meta[agg]['depth'] >= 1  # the planner tick of a state in WALK
    assert ds.maps[agg].min() >= 0 and ds.maps[agg].max() <= 1
    # A second run without --resume refuses to overwrite the worker's state.
    bad = subprocess.run([sys.executable, str(ROOT / 'training' / 'aggregate_costmaps.py'),
                          '--data', str(out), '--smoke'], capture_output=True, text=True,
                         timeout=300, cwd=ROOT)
    assert bad.returncode != 0 and 'resume' in bad.stderr
