"""pretrain_bc.py: the scripted teacher's labels are GaitNet candidates of its leg, a
--smoke run writes a loadable GaitNet checkpoint, train_ppo.py --init starts from it, and
--student (DAgger) lets a GaitNet drive while the teacher labels."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
import shutil
import sys

from gaitnet_planner.checkpoints import checkpoint_meta, load_gaitnet, save_checkpoint
from gaitnet_planner.networks import CostMapModel
from gaitnet_training import pretrain_bc, train_ppo
import numpy as np
import pytest
import torch


@pytest.fixture(scope='module')
def costmap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp('cm') / 'costmap.pt', CostMapModel(),
                           data='untrained test net')


@pytest.fixture(scope='module')
def smoke(costmap: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('bc')
    assert pretrain_bc.main(['--smoke', '--costmap', str(costmap), '--out', str(out)]) == 0
    return out


def test_labels_are_candidates_of_the_teachers_leg(smoke: Path) -> None:
    d = np.load(smoke / 'demos.npz')
    n, k = d['noaction'].shape
    assert n > 20 and k == 4 * 16 + 1
    label, noaction, cand = d['label'], d['noaction'], d['cand']
    assert np.all((label >= 0) & (label < k))
    step = ~noaction[np.arange(n), label]
    assert step.any(), 'the scripted crawl stepped'
    # A step label is a leg row (one-hot set) with the teacher's duration; a no-action
    # label is the first no-action row (the others are masked out of the distribution).
    assert np.all(cand[np.arange(n), label, :4][step].sum(1) == 1.0)
    assert np.all((d['duration'][step] >= 0.1) & (d['duration'][step] <= 0.3))
    first_noaction = noaction.argmax(1)
    assert np.all(label[~step] == first_noaction[~step])
    assert np.all(d['duration'][~step] == 0.0)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:  # a stderr tqdm would draw on
        return True


def test_resume_skips_recorded_episodes(smoke: Path, costmap: Path,
                                        monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    before = np.load(smoke / 'demos.npz')['label'].size
    with pytest.raises(SystemExit) as exc:  # bc.pt exists: retraining needs --force
        pretrain_bc.main(['--smoke', '--costmap', str(costmap), '--out', str(smoke)])
    assert exc.value.code == 2
    capsys.readouterr()
    # Retrained with --no-progress on a terminal: no bar, the epoch log lines stay.
    err = _Terminal()
    monkeypatch.setattr(sys, 'stderr', err)
    assert pretrain_bc.main(['--smoke', '--costmap', str(costmap), '--out', str(smoke),
                             '--force', '--no-progress']) == 0
    monkeypatch.undo()
    assert err.getvalue() == ''
    out = capsys.readouterr().out
    assert 'epoch 1: val ce' in out and 'epoch 2: val ce' in out
    assert np.load(smoke / 'demos.npz')['label'].size == before


def test_demonstrations_keep_to_the_cost_map_net_they_were_labelled_through(
        smoke: Path, costmap: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Each episode records the cost-map net of its candidates; resuming or training on the
    folder with another --costmap is refused (the policy would pair with a net whose
    candidates it never saw), and the exported card's reproduce line names the net."""
    digest = checkpoint_digest(costmap)
    assert {e['costmap'] for e in json.loads((smoke / 'episodes.json').read_text())} == {digest}
    torch.manual_seed(1)
    other = save_checkpoint(tmp_path / 'costmap_b.pt', CostMapModel(), data='another test net')
    for f in ('demos.npz', 'episodes.json'):
        shutil.copy(smoke / f, tmp_path / f)
    for extra, fix in (([], ', or collect into another --out'), (['--train-only'], '$')):
        with pytest.raises(SystemExit, match=f'sha256 prefix {digest}, not '
                                             f'{checkpoint_digest(other)} .*--costmap {other}'
                                             f'.*; pass the --costmap of that sha256 '
                                             f'prefix{fix}'):
            pretrain_bc.main(['--smoke', '--costmap', str(other), '--out', str(tmp_path),
                              '--name', 'other'] + extra)
    assert not (tmp_path / 'other.pt').exists()
    export = tmp_path / 'exported.pt'
    assert pretrain_bc.main(['--smoke', '--costmap', str(costmap), '--out', str(tmp_path),
                             '--train-only', '--name', 'same', '--ablate-cost',
                             '--export', str(export)]) == 0
    notes = export.with_suffix('.md').read_text()
    assert f'--costmap {costmap} --collect-only' in notes
    training = (f'`python training/pretrain_bc.py --teacher crawl --train-only --seed 1000 '
                f'--epochs 2 --costmap {costmap} --ablate-cost --out OUT`')
    assert training in notes
    # --export-from writes the card of the checkpoint's own training, whatever is passed now
    again = tmp_path / 'again.pt'
    assert pretrain_bc.main(['--out', str(tmp_path), '--train-only', '--seed', '7',
                             '--export-from', str(tmp_path / 'same.pt'),
                             '--export', str(again)]) == 0
    assert training in again.with_suffix('.md').read_text()
    # ... and is refused for a folder labelled through another net
    log = json.loads((tmp_path / 'episodes.json').read_text())
    (tmp_path / 'episodes.json').write_text(json.dumps(
        [dict(e, costmap=checkpoint_digest(other)) for e in log]))
    with pytest.raises(SystemExit, match=f'trained through the cost-map net of sha256 '
                                         f'prefix {digest}, but'):
        pretrain_bc.main(['--out', str(tmp_path), '--train-only', '--export-from',
                          str(tmp_path / 'same.pt'), '--export', str(tmp_path / 'third.pt')])
    # Entries that predate the record are not checked; a collection beside them warns.
    (tmp_path / 'episodes.json').write_text(json.dumps(
        [{k: v for k, v in e.items() if k != 'costmap'} for e in log]))
    capsys.readouterr()
    assert pretrain_bc.main(['--smoke', '--costmap', str(other), '--out', str(tmp_path),
                             '--episodes', '3', '--collect-only']) == 0
    assert 'predate the cost-map record' in capsys.readouterr().err


def test_reproduce_lines_name_shipped_nets_by_their_source_path(tmp_path: Path) -> None:
    from gaitnet_planner.checkpoints import default_model_path, model_dirs

    assert pretrain_bc.costmap_option('') == ''
    for d in model_dirs():  # the install share or the source tree: the source path
        assert pretrain_bc.costmap_option(str(d / 'costmap_a3.pt')) == (
            'ros2_ws/src/gaitnet_planner/models/costmap_a3.pt')
    assert default_model_path('costmap').parent in model_dirs()
    mine = tmp_path / 'models' / 'costmap_mine.pt'  # not a package directory: as given
    assert pretrain_bc.costmap_option(str(mine)) == str(mine)


def checkpoint_digest(path: Path) -> str:
    from gaitnet_planner.checkpoints import file_digest

    return file_digest(path)[:12]


def test_no_progress_is_not_a_training_setting(tmp_path: Path) -> None:
    args = pretrain_bc.parse(['--out', str(tmp_path), '--no-progress'])
    assert pretrain_bc.no_progress(args)
    assert not pretrain_bc.no_progress(pretrain_bc.parse(['--out', str(tmp_path)]))
    assert 'no_progress' not in pretrain_bc.asdict(args)  # not recorded in bc_args


def test_each_named_net_keeps_its_own_training_history(smoke: Path, costmap: Path,
                                                      tmp_path: Path) -> None:
    # Nets trained on one folder's demonstrations (--train-only --name) write their epoch
    # logs side by side, each named after its checkpoint.
    for f in ('demos.npz', 'episodes.json'):
        shutil.copy(smoke / f, tmp_path / f)
    for name in ('first', 'second'):
        assert pretrain_bc.main(['--smoke', '--costmap', str(costmap), '--out', str(tmp_path),
                                 '--train-only', '--name', name, '--no-progress']) == 0
    for name in ('first', 'second'):
        history = json.loads((tmp_path / f'{name}_history.json').read_text())
        assert history and [m['epoch'] for m in history] == list(range(1, len(history) + 1))
    assert not (tmp_path / 'bc_history.json').exists()


def test_checkpoint_loads_and_ppo_starts_from_it(smoke: Path, costmap: Path,
                                                 tmp_path: Path) -> None:
    model = load_gaitnet(smoke / 'bc.pt')
    assert model.cfg.top_k == 16
    assert not torch.all(model.xg_std == 1.0)
    meta = checkpoint_meta(smoke / 'bc.pt')
    assert 'val_accuracy' in meta['metrics'] and meta['costmap_sha256']
    out = tmp_path / 'ppo'
    export = tmp_path / 'gaitnet.pt'
    base = ['--smoke', '--costmap', str(costmap), '--out', str(out), '--no-tensorboard',
            '--iterations', '0', '--export', str(export)]
    assert train_ppo.main(base + ['--top-k', '16', '--init', str(smoke / 'bc.pt')]) == 0
    # No PPO iteration ran: the export holds the warm start's weights.
    exported = load_gaitnet(export)
    for (name, a), b in zip(model.state_dict().items(), exported.state_dict().values()):
        assert torch.equal(a, b), name
    assert 'Fine-tuned from --init' in export.with_suffix('.md').read_text()
    with pytest.raises(SystemExit, match='differs'):
        train_ppo.main(base + ['--force', '--init', str(smoke / 'bc.pt')])  # top_k 8 != 16


def test_dagger_the_student_drives_and_the_teacher_labels(smoke: Path, costmap: Path,
                                                          tmp_path: Path) -> None:
    out = tmp_path / 'dagger'
    argv = ['--smoke', '--costmap', str(costmap), '--out', str(out),
            '--student', str(smoke / 'bc.pt')]
    assert pretrain_bc.main(argv) == 0
    taught = {e['seed']: e for e in json.loads((smoke / 'episodes.json').read_text())}
    log = json.loads((out / 'episodes.json').read_text())
    assert [e['seed'] for e in log] == sorted(taught)  # the same terrains and commands
    for e in log:
        assert e['student'].endswith('bc.pt') and 0.0 <= e['agreement'] <= 1.0
    # A 2-epoch student does not reproduce its teacher: other steps, other episodes.
    assert any(e['agreement'] < 1.0 for e in log)
    assert [e['distance'] for e in log] != [taught[e['seed']]['distance'] for e in log]
    d = np.load(out / 'demos.npz')
    step = ~d['noaction'][np.arange(d['label'].size), d['label']]
    assert np.all(d['cand'][np.arange(d['label'].size), d['label'], :4][step].sum(1) == 1.0)
    assert f'driven by {smoke.name}/bc.pt' in str(checkpoint_meta(out / 'bc.pt')['data'])


def test_a_missing_student_is_a_usage_error(tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        pretrain_bc.main(['--smoke', '--out', str(tmp_path), '--student',
                          str(tmp_path / 'missing.pt')])
    assert exc.value.code == 2


def test_cost_footholds_label_the_cheapest_candidate_of_the_teachers_leg(
        costmap: Path, tmp_path: Path) -> None:
    out = tmp_path / 'cost'
    assert pretrain_bc.main(['--smoke', '--costmap', str(costmap), '--out', str(out),
                             '--foothold', 'cost']) == 0
    d = np.load(out / 'demos.npz')
    n = d['label'].size
    cand, noaction, label = d['cand'], d['noaction'], d['label']
    step = np.flatnonzero(~noaction[np.arange(n), label])
    assert step.size
    for i in step:
        leg_rows = (cand[i, :, :4].argmax(1) == cand[i, label[i], :4].argmax()) & ~noaction[i]
        assert cand[i, label[i], 6] == cand[i, leg_rows, 6].min()
    assert json.loads((out / 'episodes.json').read_text())[0]['foothold'] == 'cost'
    with pytest.raises(SystemExit, match='foothold'):  # one kind of label per folder
        pretrain_bc.main(['--smoke', '--costmap', str(costmap), '--out', str(out), '--force'])


def test_strip_plan_is_the_forward_plan_of_earlier_collections(tmp_path: Path) -> None:
    """--commands strip (the default) plans what every earlier collection planned: the
    density then the forward speed of each episode from one generator seeded with --seed
    (those collections ran the project protocol: --protocol project reruns them)."""
    args = pretrain_bc.parse(['--out', str(tmp_path), '--seed', '1000', '--episodes', '5'])
    rng = np.random.default_rng(1000)
    want = [(1000 + i, float(rng.choice(pretrain_bc.DENSITIES)), float(rng.uniform(0.05, 0.2)))
            for i in range(5)]
    plan = pretrain_bc.episode_plan(args)
    assert [(e.seed, e.void_density, e.u[0]) for e in plan] == want
    assert all(e.u[1:] == (0.0, 0.0) and e.terrain == 'strip' for e in plan)


def test_thesis_plan_draws_a3_commands_on_void_tiles(tmp_path: Path) -> None:
    from gaitnet_training.env import CommandConfig

    a3 = CommandConfig()
    args = pretrain_bc.parse(['--out', str(tmp_path), '--commands', 'thesis', '--episodes',
                              '200'])
    plan = pretrain_bc.episode_plan(args)
    u = np.array([e.u for e in plan])
    for axis, (lo, hi) in enumerate((a3.vx_range, a3.vy_range, a3.wz_range)):
        assert lo <= u[:, axis].min() < 0.5 * lo and 0.5 * hi < u[:, axis].max() <= hi
    assert 1 <= int(np.all(u == 0, axis=1).sum()) <= 25  # A.3's 5 % zero commands
    assert {e.terrain for e in plan} == {'tile'}
    cfg = plan[0].terrain_config()
    assert cfg.kind == 'curriculum' and cfg.tile_size == pretrain_bc.TILE_M
    assert math.isclose(cfg.density(), plan[0].void_density)


def test_side_by_side_collection_equals_one_episode_at_a_time(costmap: Path,
                                                             tmp_path: Path) -> None:
    """--robots only changes how many episodes one process steps at once."""
    common = ['--smoke', '--costmap', str(costmap), '--commands', 'thesis', '--teacher',
              'free', '--no-progress']
    assert pretrain_bc.main([*common, '--robots', '1', '--out', str(tmp_path / 'one')]) == 0
    assert pretrain_bc.main([*common, '--robots', '2', '--out', str(tmp_path / 'two')]) == 0
    a, b = np.load(tmp_path / 'one' / 'demos.npz'), np.load(tmp_path / 'two' / 'demos.npz')
    assert len(a['label']) > 20
    for k in a.files:
        assert np.array_equal(a[k], b[k]), k
    log = json.loads((tmp_path / 'two' / 'episodes.json').read_text())
    assert len({e['wall_s'] for e in log}) == 1  # one batch: its wall time shared out
    assert [e['terrain'] for e in log] == ['tile', 'tile']
    assert all(e['protocol'] == 'thesis' and len(e['command']) == 3 for e in log)


def test_collections_name_the_commands_an_episode_log_came_from() -> None:
    def entry(seed: int, plan: int, commands: str = 'strip', student: str = '') -> dict:
        e = {'seed': seed, 'plan_seed': plan, 'commands': commands, 'protocol': 'thesis',
             'teacher': 'free', 'foothold': 'nearest',
             'terrain': 'tile' if commands == 'thesis' else 'strip'}
        return dict(e, student=student) if student else e

    # --seed 1000 --episodes 3 then --seed 1003: adjacent seeds, two plans (a plan's draws
    # depend on its --seed); the first resumed after the second; an entry without the plan
    # fields predates them
    log = [entry(1000, 1000, 'thesis', 's.pt'), entry(1003, 1003), entry(1001, 1000,
           'thesis', 's.pt'), entry(1002, 1000, 'thesis', 's.pt'), {'seed': 7}, {'seed': 8}]
    runs = pretrain_bc.collections(log)
    assert [(r['commands'], r['seed'], r['episodes'], r['student'], r['protocol'])
            for r in runs] == [('thesis', 1000, 3, 's.pt', 'thesis'),
                               ('strip', 1003, 1, '', 'thesis'), ('strip', 7, 2, '', 'project')]
    assert pretrain_bc.collection_command(runs[0]) == (
        '`python training/pretrain_bc.py --teacher free --foothold nearest --commands thesis '
        '--protocol thesis --seed 1000 --episodes 3 --student s.pt --collect-only --out OUT`')
    assert runs[2]['teacher'] == 'crawl'  # the default before the field


def test_resume_refuses_an_episode_of_another_collection(tmp_path: Path) -> None:
    """The thesis plan numbers its episodes from --seed as the strip plan does: a recorded
    seed is resumed only when it is this collection's episode."""
    strip = pretrain_bc.parse(['--out', str(tmp_path), '--episodes', '2'])
    a3 = pretrain_bc.parse(['--out', str(tmp_path), '--episodes', '2', '--commands', 'thesis'])
    ep = pretrain_bc.episode_plan(strip)[0]
    old = {'seed': ep.seed, 'command': list(ep.u)}  # predates terrain and protocol
    assert pretrain_bc.differs(old, ep, strip) == "protocol 'project', not 'thesis'"
    project = pretrain_bc.parse(['--out', str(tmp_path), '--protocol', 'project'])
    assert pretrain_bc.differs(old, ep, project) == ''
    assert 'terrain' in pretrain_bc.differs(old, pretrain_bc.episode_plan(a3)[0], a3)
    # in collect(): refused before anything runs
    (tmp_path / 'episodes.json').write_text(json.dumps([dict(old, teacher='crawl')]))
    np.savez(tmp_path / 'demos.npz', **{k: np.zeros(0) for k in
                                        ('xg', 'cand', 'noaction', 'label', 'duration',
                                         'episode')})
    with pytest.raises(SystemExit, match='another collection'):
        pretrain_bc.collect(strip, tmp_path)
