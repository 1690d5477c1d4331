"""train_ppo.py end to end: --smoke, --resume continues the iteration count, --export.

The cost-map checkpoint here is a freshly initialised net saved in a tmp dir (the
plumbing is tested, not the cost maps)."""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
import sys

from gaitnet_planner.checkpoints import checkpoint_meta, load_gaitnet, save_checkpoint
from gaitnet_planner.networks import CostMapModel
from gaitnet_training import train_ppo
import pytest
import torch


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / 'metrics.csv').open() as f:
        return list(csv.DictReader(f))


def _untrained_costmap(tmp_path: Path) -> Path:
    """A freshly initialised cost-map checkpoint (seed 0) in tmp_path."""
    torch.manual_seed(0)
    return save_checkpoint(tmp_path / 'costmap.pt', CostMapModel(), data='untrained test net')


class _Terminal(io.StringIO):
    def isatty(self) -> bool:  # a stderr tqdm would draw on
        return True


def test_smoke_resume_and_export(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    costmap = _untrained_costmap(tmp_path)
    out = tmp_path / 'run'
    export = tmp_path / 'gaitnet.pt'
    base = ['--smoke', '--costmap', str(costmap), '--out', str(out), '--no-tensorboard']
    quiet = _Terminal()
    monkeypatch.setattr(sys, 'stderr', quiet)
    assert train_ppo.main(base + ['--export', str(export), '--no-progress']) == 0
    assert quiet.getvalue() == ''  # no bar, even on a terminal
    assert [ln[:7] for ln in capsys.readouterr().out.splitlines()
            if ln.startswith('it ')] == ['it    1', 'it    2']
    rows = _rows(out)
    assert [int(r['iteration']) for r in rows] == [1, 2]
    assert int(rows[-1]['decisions']) == 2 * 2 * 6
    assert (out / 'checkpoint.pt').is_file() and (out / 'ppo_curves.png').is_file()
    model = load_gaitnet(export)
    assert not torch.all(model.xg_std == 1.0)  # normalisation was set
    meta = checkpoint_meta(export)
    assert meta['metrics']['iterations'] == 2
    assert meta['metrics']['training_decisions'] == 24
    card = export.with_suffix('.md').read_text()
    assert 'training_decisions' in card and 'thesis' in card

    drawn = _Terminal()
    monkeypatch.setattr(sys, 'stderr', drawn)
    assert train_ppo.main(base + ['--resume', '--iterations', '3']) == 0
    monkeypatch.undo()
    assert '3/3' in drawn.getvalue()  # the bar starts at the resumed iteration
    assert 'it    3 dec' in capsys.readouterr().out
    rows = _rows(out)
    assert [int(r['iteration']) for r in rows] == [1, 2, 3]
    assert int(rows[-1]['decisions']) == 36
    payload = torch.load(out / 'checkpoint.pt', weights_only=False)
    assert payload['iteration'] == 3 and len(payload['env_state']['levels']) == 2
    # A run resumes only on the planner rule it trained with.
    with pytest.raises(SystemExit, match='overlap-min-speed'):
        train_ppo.main(base + ['--resume', '--iterations', '4', '--overlap-min-speed', '0'])
    with pytest.raises(SystemExit, match='--terrain'):
        train_ppo.main(base + ['--resume', '--iterations', '4', '--terrain', 'strip'])
    assert len(_rows(out)) == 3

    # Export only, an earlier iteration's weights (equal budgets across variants).
    # It writes nothing into the run folder: args.json stays the training command's, and
    # no TensorBoard events file appears.
    early = tmp_path / 'gaitnet_it2.pt'
    before = {p: p.stat().st_mtime_ns for p in out.rglob('*')}
    assert train_ppo.main(base[:-1] + ['--resume', '--iterations', '0',
                                       '--export-iteration', '2', '--export', str(early)]) == 0
    assert {p: p.stat().st_mtime_ns for p in out.rglob('*')} == before
    assert json.loads((out / 'args.json').read_text())['iterations'] == 3
    meta = checkpoint_meta(early)
    assert meta['metrics']['iterations'] == 2 and meta['training_args']['iterations'] == 3
    assert len(_rows(out)) == 3  # nothing trained


def test_export_only_needs_a_trained_run(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'typo'
    with pytest.raises(SystemExit) as exc:
        train_ppo.main(['--smoke', '--out', str(out), '--resume', '--iterations', '0',
                        '--export', str(tmp_path / 'x.pt')])
    assert exc.value.code == 2 and 'nothing to export' in capsys.readouterr().err
    assert not out.exists() and not (tmp_path / 'x.pt').exists()


def test_export_refuses_an_untrained_costmap(tmp_path: Path) -> None:
    args = train_ppo.parse_args(['--smoke', '--costmap', 'random', '--out', str(tmp_path),
                                 '--export', str(tmp_path / 'x.pt')])
    with pytest.raises(SystemExit):
        train_ppo.export(args, None, {}, [], '', None, None)  # type: ignore[arg-type]


def test_help_lists_the_flags(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        train_ppo.parse_args(['--help'])
    text = capsys.readouterr().out
    for flag in ('--num-envs', '--steps-per-env', '--iterations', '--ablate-cost',
                 '--fixed-duration', '--costmap', '--resume', '--smoke', '--workers',
                 '--export', '--no-progress'):
        assert flag in text


def test_fine_tune_from_init_warms_up_the_critic_first(tmp_path: Path) -> None:
    costmap = _untrained_costmap(tmp_path)
    first = tmp_path / 'first'
    init = tmp_path / 'init.pt'
    assert train_ppo.main(['--smoke', '--costmap', str(costmap), '--out', str(first),
                           '--no-tensorboard', '--iterations', '1',
                           '--export', str(init)]) == 0
    out = tmp_path / 'fine'
    assert train_ppo.main(['--smoke', '--costmap', str(costmap), '--out', str(out),
                           '--no-tensorboard', '--init', str(init), '--critic-warmup', '1',
                           '--desired-kl', '0.01', '--commands', 'forward']) == 0
    fine = tmp_path / 'fine.pt'
    assert train_ppo.main(['--smoke', '--costmap', str(costmap), '--out', str(out),
                           '--no-tensorboard', '--init', str(init), '--critic-warmup', '1',
                           '--desired-kl', '0.01', '--commands', 'forward', '--resume',
                           '--iterations', '0', '--export', str(fine)]) == 0
    # The card states the policy's whole PPO budget: this run's decisions plus the init's.
    first_decisions = checkpoint_meta(init)['metrics']['training_decisions']
    assert checkpoint_meta(init)['metrics']['ppo_decisions_total'] == first_decisions > 0
    fine_metrics = checkpoint_meta(fine)['metrics']
    assert fine_metrics['ppo_decisions_total'] == (fine_metrics['training_decisions']
                                                   + first_decisions)
    assert f"the policy has had {fine_metrics['ppo_decisions_total']}" in (
        fine.with_suffix('.md').read_text())
    # An export of an older version (no ppo_decisions_total) counts its own decisions; a
    # behaviour clone counts none.
    legacy = save_checkpoint(tmp_path / 'legacy.pt', load_gaitnet(init),
                             metrics={'training_decisions': 123},
                             meta={'totals': {'decisions': 123}})
    assert train_ppo.init_ppo_decisions(str(legacy)) == 123
    chained = save_checkpoint(tmp_path / 'chained.pt', load_gaitnet(init),
                              metrics={'training_decisions': 10},
                              meta={'totals': {'decisions': 10},
                                    'training_args': {'init': str(legacy)}})
    assert train_ppo.init_ppo_decisions(str(chained)) == 133  # its own init's added
    clone = save_checkpoint(tmp_path / 'clone.pt', load_gaitnet(init), metrics={'val_ce': 0.6})
    assert train_ppo.init_ppo_decisions(str(clone)) == 0
    assert train_ppo.init_ppo_decisions('') == 0
    rows = _rows(out)
    assert [int(r['critic_warmup']) for r in rows] == [1, 0]
    assert float(rows[0]['ppo_learning_rate']) == pytest.approx(3e-4)  # not adapted
    start = load_gaitnet(init).state_dict()
    snaps = [torch.load(out / 'snapshots' / f'it_{i:05d}.pt', weights_only=True)['model']
             for i in (1, 2)]
    actor = [k for k in start if k.startswith('actor.')]
    critic = [k for k in start if k.startswith(('critic.', 'value_mlp.'))]
    assert actor and critic
    assert all(torch.equal(snaps[0][k], start[k]) for k in actor)  # warm-up: actor frozen
    assert any(not torch.equal(snaps[0][k], start[k]) for k in critic)
    assert any(not torch.equal(snaps[1][k], start[k]) for k in actor)  # then PPO proper
    args = train_ppo.parse_args(['--commands', 'forward'])
    env_cfg = train_ppo.make_configs(args)[0]
    assert env_cfg.commands.vy_range == (0.0, 0.0) and env_cfg.commands.vx_range[0] > 0.0
    with pytest.raises(SystemExit):
        train_ppo.parse_args(['--commands', 'sideways'])
    with pytest.raises(SystemExit):  # a mixed env splits its robots in two
        train_ppo.parse_args(['--terrain', 'mixed', '--num-envs', '3'])
    assert train_ppo.parse_args(['--terrain', 'mixed', '--num-envs', '4']).terrain == 'mixed'
    # --init ranks its own cost maps: another cost-map net is refused.
    other = save_checkpoint(tmp_path / 'other.pt', CostMapModel(), data='another net')
    assert train_ppo.costmap_for(train_ppo.parse_args(
        ['--init', str(init), '--costmap', str(costmap)])) == str(costmap)
    with pytest.raises(SystemExit, match='not the cost-map net'):
        train_ppo.costmap_for(train_ppo.parse_args(['--init', str(init), '--costmap',
                                                    str(other)]))


def test_update_threads_follow_the_workers() -> None:
    assert train_ppo.update_threads(1) == 1
    assert train_ppo.update_threads(0) == 1
    assert 1 <= train_ppo.update_threads(10_000) <= (os.cpu_count() or 1)
