"""The evaluation protocol end to end on a tiny grid: outputs, resumption, determinism,
network policies from fresh checkpoints, argument errors."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from gaitnet_planner.checkpoints import save_checkpoint
from gaitnet_planner.networks import CostMapModel, GaitNetActorCritic, GaitNetConfig
from gaitnet_training.evaluation import cli as evaluate
from gaitnet_training.evaluation.report import read_rows
from gaitnet_training.evaluation.spec import (
    CSV_FIELDS,
    DEFAULT_SEED_SET,
    EXTENDED_DENSITIES,
    EXTENDED_VELOCITIES,
    SEED_SETS,
    THESIS_DENSITIES,
    THESIS_VELOCITIES,
    PolicySpec,
    UsageError,
    run_seed,
    seed_set_name,
    strip_terrain,
)
import pytest
import torch

GRID = ['--void-densities', '0,0.4', '--velocities', '0.15', '--duration', '2',
        '--seed', '7', '--no-progress']
VOLATILE = {'wall_time'}


def rows_of(out: Path) -> list[dict[str, str]]:
    with (out / 'results.csv').open(newline='') as f:
        return list(csv.DictReader(f))


def stable(row: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in row.items() if k not in VOLATILE}


@pytest.fixture(scope='module')
def scripted_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('scripted')
    args = ['--policy', 'scripted', *GRID, '--trials', '2', '--out', str(out),
            '--schedule-cell', '0.4,0.15']
    assert evaluate.main(args) == 0
    return out


@pytest.fixture(scope='module')
def checkpoints(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Freshly initialised (untrained) cost-map and GaitNet checkpoints."""
    d = tmp_path_factory.mktemp('models')
    torch.manual_seed(0)
    save_checkpoint(d / 'costmap.pt', CostMapModel(), data='untrained (test)', commit='test')
    save_checkpoint(d / 'gaitnet.pt', GaitNetActorCritic(GaitNetConfig()),
                    data='untrained (test)', commit='test')
    return d


def test_tiny_grid_outputs(scripted_run: Path) -> None:
    rows = rows_of(scripted_run)
    assert len(rows) == 4
    assert {(r['cell'], r['trial']) for r in rows} == {
        ('d0.00_v0.15', '0'), ('d0.00_v0.15', '1'), ('d0.40_v0.15', '0'),
        ('d0.40_v0.15', '1')}
    assert len({r['seed'] for r in rows}) == 4
    for r in rows:
        assert r['reason'] in ('time_out', 'foot_in_void', 'bad_orientation',
                               'root_height_below_minimum', 'terrain_out_of_bounds')
        assert r['survived'] == str(int(r['reason'] == 'time_out'))
        assert int(r['swings_n']) == len(r['swing_durations'].split())
    summary = json.loads((scripted_run / 'summary.json').read_text())
    assert summary['cells_done'] == 2 and summary['episodes'] == 4 and summary['complete']
    rates = [c['survival'] for c in summary['cells'].values()]
    assert summary['survival_mean'] == pytest.approx(sum(rates) / 2)
    assert summary['hardware']['cpu'] and summary['wall_s_total'] > 0.0
    assert summary['command'].startswith('python training/evaluate.py --policy scripted')
    for cell in summary['cells'].values():
        assert cell['steps_per_s_mean'] > 0.0 and cell['sim_s_per_wall_s'] > 0.0
    for name in ('survival.png', 'schedule.png', 'swing_durations.png'):
        assert (scripted_run / name).stat().st_size > 1000


def test_rerun_resumes_and_extends(scripted_run: Path, tmp_path: Path) -> None:
    out = tmp_path / 'copy'
    out.mkdir()
    for name in ('results.csv', 'config.json', 'summary.json'):
        (out / name).write_bytes((scripted_run / name).read_bytes())
    before = rows_of(out)
    assert evaluate.main(['--policy', 'scripted', *GRID, '--trials', '2',
                          '--out', str(out)]) == 0
    assert rows_of(out) == before  # nothing recomputed
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['runs'][-1]['episodes_run'] == 0 and len(summary['runs']) == 2
    # One more trial per cell runs only the two new episodes.
    assert evaluate.main(['--policy', 'scripted', *GRID, '--trials', '3',
                          '--out', str(out)]) == 0
    after = rows_of(out)
    assert after[:4] == before and len(after) == 6
    assert {r['trial'] for r in after[4:]} == {'2'}


def test_same_seed_same_results(scripted_run: Path, tmp_path: Path) -> None:
    # The episode seed depends on (seed, density, velocity, trial) only: a smaller grid
    # reproduces the same episode.
    assert evaluate.main(['--policy', 'scripted', '--void-densities', '0.4',
                          '--velocities', '0.15', '--duration', '2', '--seed', '7',
                          '--no-progress', '--trials', '1', '--out', str(tmp_path)]) == 0
    again = rows_of(tmp_path)
    first = [r for r in rows_of(scripted_run) if r['cell'] == 'd0.40_v0.15'
             and r['trial'] == '0']
    assert [stable(r) for r in again] == [stable(r) for r in first]


@pytest.mark.slow
def test_parallel_workers_match_in_process(scripted_run: Path, tmp_path: Path) -> None:
    assert evaluate.main(['--policy', 'scripted', *GRID, '--trials', '1', '--workers', '2',
                          '--out', str(tmp_path)]) == 0
    parallel = sorted((stable(r) for r in rows_of(tmp_path)), key=lambda r: r['cell'])
    serial = sorted((stable(r) for r in rows_of(scripted_run) if r['trial'] == '0'),
                    key=lambda r: r['cell'])
    assert parallel == serial


def test_batched_episodes_match_one_at_a_time(scripted_run: Path, tmp_path: Path) -> None:
    # The fixture ran --batch 8 (the default): the same rows with one episode per batch.
    assert evaluate.main(['--policy', 'scripted', *GRID, '--trials', '1', '--batch', '1',
                          '--no-progress', '--out', str(tmp_path)]) == 0
    alone = sorted((stable(r) for r in rows_of(tmp_path)), key=lambda r: r['cell'])
    batched = sorted((stable(r) for r in rows_of(scripted_run) if r['trial'] == '0'),
                     key=lambda r: r['cell'])
    assert alone == batched and len(alone) > 1


def test_untrained_network_policies(checkpoints: Path, tmp_path: Path) -> None:
    small = ['--void-densities', '0.2', '--velocities', '0.2', '--duration', '1.6',
             '--trials', '1', '--no-progress']
    assert evaluate.main(['--policy', 'single_leg', '--costmap',
                          str(checkpoints / 'costmap.pt'), *small,
                          '--out', str(tmp_path / 'single')]) == 0
    assert evaluate.main(['--policy', str(checkpoints / 'gaitnet.pt'), '--costmap',
                          str(checkpoints / 'costmap.pt'), *small,
                          '--out', str(tmp_path / 'gaitnet')]) == 0
    assert evaluate.main(['--policy', 'single_leg', '--costmap',
                          str(checkpoints / 'costmap.pt'), '--support-margin', '-0.03', *small,
                          '--out', str(tmp_path / 'support')]) == 0
    config = json.loads((tmp_path / 'support' / 'config.json').read_text())
    assert config['policy']['support_margin'] == -0.03
    assert 'support_margin' not in json.loads(
        (tmp_path / 'single' / 'config.json').read_text())['policy']
    # The planner's defaults: the overlap rule on for GaitNet (off for single_leg), the hold on.
    for name, label in (('single', 'single_leg+hold'),
                        ('gaitnet', 'gaitnet[gaitnet]+overlap0.12+hold'),
                        ('support', 'single_leg+support-3cm+hold')):
        rows = rows_of(tmp_path / name)
        assert len(rows) == 1 and int(rows[0]['steps']) > 0  # the network stepped
        summary = json.loads((tmp_path / name / 'summary.json').read_text())
        assert summary['policy'] == label


@pytest.mark.parametrize('bad', [
    ['--policy', 'no_such_policy'],
    ['--policy', 'scripted', '--void-densities', '0,0.5'],
    ['--policy', 'scripted', '--void-densities', 'a,b'],
    ['--policy', 'scripted', '--velocities', '0'],
    ['--policy', 'scripted', '--trials', '0'],
    ['--policy', 'scripted', '--schedule-cell', '0.3,0.15', '--void-densities', '0'],
    ['--policy', 'single_leg', '--costmap', '/nonexistent/costmap.pt'],
    ['--policy', '/nonexistent/model.pt'],
    ['--policy', 'scripted', '--support-margin', '-0.03'],
    ['--policy', 'scripted', '--seed', 'held_out'],
    ['--policy', 'scripted', '--seed', '-1'],
])
def test_bad_arguments_exit_2(bad: list[str], tmp_path: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    assert evaluate.main([*bad, '--out', str(tmp_path / 'out')]) == 2
    assert 'error' in capsys.readouterr().err


def test_other_run_in_same_dir_is_refused(scripted_run: Path, tmp_path: Path) -> None:
    out = tmp_path / 'copy'
    out.mkdir()
    (out / 'config.json').write_bytes((scripted_run / 'config.json').read_bytes())
    assert evaluate.main(['--policy', 'scripted', *GRID, '--seed', '8', '--trials', '1',
                          '--out', str(out)]) == 2


def test_compare_and_results_page(scripted_run: Path, tmp_path: Path) -> None:
    from gaitnet_training import compare, make_results
    root = tmp_path / 'results'
    (root / 'scripted').mkdir(parents=True)
    for f in scripted_run.iterdir():
        (root / 'scripted' / f.name).write_bytes(f.read_bytes())
    md = tmp_path / 'cmp.md'
    assert compare.main([str(root / 'scripted'), '--markdown', str(md),
                         '--figure', str(tmp_path / 'cmp.png')]) == 0
    text = md.read_text()
    assert '| scripted+hold | this repo, thesis protocol, seed 7 (reduced) | 2/2 | 2 |' in text
    assert '69.4%' in text and '25.6%' in text and '77.7%' in text and '67.2%' in text
    page = tmp_path / 'docs' / 'RESULTS.md'
    assert make_results.main(['--results', str(root), '--out', str(page)]) == 0
    body = page.read_text()
    assert 'Reduced protocol' in body and 'python training/evaluate.py --policy scripted' in body
    assert '](../results/scripted/survival.png)' in body
    assert (root / 'comparison.png').is_file()
    assert '## Gait pattern' in body and '| scripted+hold | 4 |' in body
    assert '## The cells GaitNet and the baseline are compared on' in body
    # Two folders: paired by seed. A copy with its first survived episode turned into a
    # fall has one episode only the first folder survived.
    rows = rows_of(scripted_run)
    assert rows[0]['survived'] == '1'
    other = root / 'other'
    other.mkdir()
    for f in scripted_run.iterdir():
        (other / f.name).write_bytes(f.read_bytes())
    with (other / 'results.csv').open(newline='') as f:
        reader = csv.DictReader(f)
        fields, copied = reader.fieldnames, list(reader)
    copied[0]['survived'] = '0'
    with (other / 'results.csv').open('w', newline='') as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(copied)
    assert compare.main([str(root / 'scripted'), str(other), '--markdown', str(md)]) == 0
    assert f'| scripted+hold ({other}) | 4 | 1 | 0 | 1 |' in md.read_text()
    # Another episode length is not paired; a folder without results.csv is an error.
    summary = json.loads((other / 'summary.json').read_text())
    (other / 'summary.json').write_text(json.dumps({**summary, 'duration': 5.0}))
    assert compare.main([str(root / 'scripted'), str(other), '--markdown', str(md)]) == 0
    assert 'not paired: another protocol or episode length' in md.read_text()
    (other / 'summary.json').write_text(json.dumps(summary))
    (other / 'results.csv').unlink()
    assert compare.main([str(root / 'scripted'), str(other)]) == 2


def test_paired_matches_cell_and_seed() -> None:
    from gaitnet_training.compare import paired
    a = [{'cell': 'c1', 'seed': '1', 'survived': '1'}, {'cell': 'c1', 'seed': '2',
                                                        'survived': '0'},
         {'cell': 'c2', 'seed': '1', 'survived': '1'}, {'cell': 'c3', 'seed': '9',
                                                        'survived': '1'}]
    b = [{'cell': 'c1', 'seed': '1', 'survived': '0'}, {'cell': 'c1', 'seed': '2',
                                                        'survived': '1'},
         {'cell': 'c2', 'seed': '1', 'survived': '1'}, {'cell': 'c3', 'seed': '8',
                                                        'survived': '0'}]
    assert paired(a, b) == (3, 1, 1)  # c3 ran other seeds: not paired
    assert paired(a[3:], b[3:]) == (0, 0, 0)


def test_wilson_interval() -> None:
    from gaitnet_training import make_results
    lo, hi = make_results.wilson(19, 20)  # hand-computed: 0.764 .. 0.991
    assert lo == pytest.approx(0.7639, abs=1e-4) and hi == pytest.approx(0.9911, abs=1e-4)
    assert make_results.wilson(0, 5)[0] == 0.0 and make_results.wilson(20, 20)[1] == 1.0


def test_mcnemar_exact() -> None:
    from gaitnet_training import make_results
    # 11 vs 1 discordant pairs: 2 * (1 + 12) / 2**12 (hand-computed binomial tail)
    assert make_results.mcnemar_p(11, 1) == pytest.approx(26 / 4096)
    assert make_results.mcnemar_p(2, 2) == 1.0 and make_results.mcnemar_p(0, 0) == 1.0


def test_partial_last_line_is_dropped_on_resume(scripted_run: Path, tmp_path: Path) -> None:
    for name in ('results.csv', 'config.json'):
        (tmp_path / name).write_bytes((scripted_run / name).read_bytes())
    text = (tmp_path / 'results.csv').read_text()
    cut = text.rstrip('\n').rsplit('\n', 1)[0] + '\n' + text.rstrip('\n').rsplit('\n', 1)[1][:30]
    (tmp_path / 'results.csv').write_text(cut)  # as if killed while writing the last row
    rows = read_rows(tmp_path / 'results.csv')
    assert len(rows) == 3
    assert (tmp_path / 'results.csv').read_text().endswith('\n')
    assert read_rows(tmp_path / 'results.csv') == rows


def test_wall_budget_stops_early_and_writes_outputs(tmp_path: Path) -> None:
    args = ['--policy', 'scripted', '--void-densities', '0,0.1,0.2', '--velocities', '0.1',
            '--duration', '0.5', '--trials', '1', '--no-progress', '--out', str(tmp_path),
            '--max-wall-minutes', '1e-6']
    assert evaluate.main(args) == 0
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['episodes'] == 1 and not summary['complete']
    assert summary['runs'][-1]['stopped'].startswith('wall budget')
    assert (tmp_path / 'survival.png').is_file()
    assert evaluate.main(args[:-2]) == 0  # resumes the other two
    assert len(rows_of(tmp_path)) == 3


def test_folder_in_use_is_refused(tmp_path: Path, capsys) -> None:
    import fcntl
    out = tmp_path / 'busy'
    out.mkdir()
    with (out / '.lock').open('w') as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        args = ['--policy', 'scripted', *GRID, '--trials', '1', '--out', str(out)]
        assert evaluate.main(args) == 2
    assert 'in use by another evaluate.py run' in capsys.readouterr().err


def test_an_episode_written_twice_counts_once(scripted_run: Path, tmp_path: Path) -> None:
    out = tmp_path / 'dup'
    out.mkdir()
    text = (scripted_run / 'results.csv').read_text()
    lines = text.splitlines()
    (out / 'results.csv').write_text('\n'.join(lines + [lines[1]]) + '\n')
    rows = read_rows(out / 'results.csv')
    assert len(rows) == len(lines) - 1
    assert len({(r['cell'], r['trial']) for r in rows}) == len(rows)
    assert len(rows_of(out)) == len(rows)  # the file was rewritten without the duplicate


def test_paired_lines_count_the_discordant_episodes() -> None:
    from gaitnet_training import make_results

    cell = 'd0.10_v0.10'
    a = [{'cell': cell, 'trial': str(t), 'survived': '1'} for t in range(4)]
    b = [{'cell': cell, 'trial': str(t), 'survived': '1' if t < 1 else '0'} for t in range(4)]
    b.append({'cell': cell, 'trial': '9', 'survived': '1'})  # no partner: not paired
    lines = make_results.paired_lines(a, b, 'gaitnet_ppo', 'gaitnet')
    assert 'only gaitnet_ppo survived' in lines[2]
    row = next(line for line in lines if line.startswith('| 10%, 0.10'))
    assert row == f'| 10%, 0.10 | 4 | 3 | 0 | {make_results.mcnemar_p(3, 0):.3g} |'


def test_grid_pairs_count_per_void_density(tmp_path: Path) -> None:
    from gaitnet_training import make_results

    def rows(survived: list[str], density: str) -> list[dict[str, str]]:
        cell = f'd{density}_v0.10'
        return [{'cell': cell, 'trial': str(t), 'survived': s, 'void_density': density}
                for t, s in enumerate(survived)]

    a = rows(['1', '1', '1', '0'], '0.40') + rows(['1', '1'], '0.00')
    b = rows(['0', '0', '1', '1'], '0.40') + rows(['1', '1'], '0.00')
    names = [tmp_path / 'gaitnet_dagger_hold', tmp_path / 'single_leg_hold']
    lines = make_results.grid_pair_lines(names, [a, b])
    assert '| 40% | 4 | 3 | 2 | 1 | 1 |' in lines
    assert '| 0% | 2 | 2 | 0 | 0 | 1 |' in lines
    assert '| all | 6 | 5 | 2 | 1 | 1 |' in lines
    assert make_results.grid_pair_lines(names[:1], [a]) == []  # no reference grid


def test_overlap_lines_pair_the_rule_with_the_same_policy_and_the_baseline(
        tmp_path: Path) -> None:
    from gaitnet_training import make_results

    hold = [400.0, 20.0]
    runs = {'gaitnet_dagger_hold_overlap': ({'kind': 'gaitnet_dagger', 'stance_hold': hold,
                                             'overlap_min_speed': 0.12,
                                             'name': 'gaitnet_dagger+overlap0.12+hold'},
                                            ['1', '1', '1']),
            'gaitnet_dagger_hold': ({'kind': 'gaitnet_dagger', 'stance_hold': hold,
                                     'name': 'gaitnet_dagger+hold'}, ['1', '0', '0']),
            'single_leg_hold': ({'kind': 'single_leg', 'stance_hold': hold,
                                 'name': 'single_leg+hold'}, ['0', '1', '1']),
            'single_leg': ({'kind': 'single_leg', 'name': 'single_leg'}, ['0', '0', '0']),
            # The rule together with another setting: not paired here (another controller).
            'gaitnet_dagger_hold_overlap_cl': ({'kind': 'gaitnet_dagger', 'stance_hold': hold,
                                                'overlap_min_speed': 0.12, 'contact_loss': 0.02,
                                                'name': 'gaitnet_dagger+overlap0.12+hold+cl'},
                                               ['0', '0', '0']),
            # The rule on a policy that never ran without it: no effect to show here.
            'gaitnet_dagger_ppo_hold_overlap': ({'kind': 'gaitnet_dagger_ppo',
                                                 'stance_hold': hold, 'overlap_min_speed': 0.12,
                                                 'name': 'gaitnet_dagger_ppo+overlap0.12+hold'},
                                                ['1', '1', '0'])}
    for name, (policy, survived) in runs.items():
        folder = tmp_path / f'{make_results.KEY_PREFIX}{name}'
        folder.mkdir()
        (folder / 'config.json').write_text(json.dumps({'policy': policy}))
        with (folder / 'results.csv').open('w', newline='') as f:
            writer = csv.DictWriter(f, fieldnames=CSV_FIELDS, restval='0')
            writer.writeheader()
            writer.writerows({'cell': 'd0.10_v0.10', 'trial': t, 'survived': s}
                             for t, s in enumerate(survived))
    lines = make_results.overlap_lines(tmp_path)
    assert lines[0] == '## The overlap rule' and '0.12 m/s' in lines[2]
    head = next(line for line in lines if line.startswith('| void density, v (m/s) | gaitnet'))
    assert 'single_leg+hold' in head and '| single_leg |' not in head  # same controller only
    pairs = [line for line in lines if line.startswith('| 10%, 0.10 | 3 |')]
    assert pairs == ['| 10%, 0.10 | 3 | 2 | 0 | 0.5 |', '| 10%, 0.10 | 3 | 1 | 0 | 1 |']
    assert not any('+cl' in line or 'dagger_ppo' in line for line in lines)
    for name in ('gaitnet_dagger_hold_overlap', 'gaitnet_dagger_hold_overlap_cl'):
        rm = tmp_path / f'{make_results.KEY_PREFIX}{name}'
        for f in rm.iterdir():
            f.unlink()
        rm.rmdir()
    assert make_results.overlap_lines(tmp_path) == []  # no run with the rule alone


def test_stance_hold_in_the_spec_and_the_run_config() -> None:
    from gaitnet_control.controller import ControllerConfig

    base = PolicySpec('single_leg', '', '', 'single_leg')
    cfg = ControllerConfig()
    on = base.with_stance_hold(None)  # the controller's default: on
    assert on.stance_hold == (cfg.stance_hold_kp, cfg.stance_hold_kd)
    assert on.name == 'single_leg+hold'
    assert on.to_dict()['stance_hold'] == [cfg.stance_hold_kp, cfg.stance_hold_kd]
    assert on.controller_overrides() == {'stance_hold_kp': cfg.stance_hold_kp,
                                         'stance_hold_kd': cfg.stance_hold_kd,
                                         'contact_loss_time': 0.0}
    off = base.with_stance_hold('0,0')
    # Off: no entry, as in the folders from before the hold existed, and those ran without it.
    assert off.stance_hold is None and off.name == 'single_leg'
    assert 'stance_hold' not in off.to_dict()
    assert off.controller_overrides() == {'stance_hold_kp': 0.0, 'stance_hold_kd': 0.0,
                                          'contact_loss_time': 0.0}
    assert base.with_stance_hold('100,5').name == 'single_leg+hold100,5'
    for bad in ('1', '1,2,3', '-1,0', 'a,b'):
        with pytest.raises(UsageError):
            base.with_stance_hold(bad)


def test_overlap_rule_in_the_spec_and_the_planner_config() -> None:
    from gaitnet_planner.policies import PlannerConfig

    base = PolicySpec('gaitnet_dagger', '', '', 'gaitnet_dagger')
    default = PlannerConfig().overlap_min_speed
    assert base.with_overlap_min_speed(None).overlap_min_speed == (default or None)
    off = base.with_overlap_min_speed(0.0)
    assert off == base and 'overlap_min_speed' not in off.to_dict()  # older folders resume
    assert off.planner_config().overlap_min_speed == 0.0  # off even if the default is on
    on = base.with_overlap_min_speed(0.12)
    assert on.name == 'gaitnet_dagger+overlap0.12' and on.to_dict()['overlap_min_speed'] == 0.12
    assert on.planner_config().overlap_min_speed == 0.12
    for bad in (-0.1, float('nan')):
        with pytest.raises(UsageError):
            base.with_overlap_min_speed(bad)
    single = PolicySpec('single_leg', '', '', 'single_leg')
    assert single.with_overlap_min_speed(None) == single  # one leg at a time anyway
    with pytest.raises(UsageError, match='GaitNet'):
        single.with_overlap_min_speed(0.12)


def test_contact_loss_in_the_spec_and_the_run_config() -> None:
    from gaitnet_control.controller import ControllerConfig

    base = PolicySpec('single_leg', '', '', 'single_leg')
    assert ControllerConfig().contact_loss_time == 0.0
    default = base.with_controller(None, None)  # the controller's defaults: hold on, gate off
    assert default.name == 'single_leg+hold' and default.contact_loss is None
    # Off: no entry, as in the folders from before the gate existed, and those ran without it.
    assert 'contact_loss' not in default.to_dict()
    assert default.controller_overrides()['contact_loss_time'] == 0.0
    on = base.with_controller(None, '0.02')
    assert on.name == 'single_leg+hold+cl' and on.to_dict()['contact_loss'] == 0.02
    assert on.controller_overrides()['contact_loss_time'] == 0.02
    assert base.with_contact_loss('0.05').name == 'single_leg+cl0.05'
    assert base.with_contact_loss('0').contact_loss is None
    for bad in ('-0.01', 'nan', 'a', 'inf'):
        with pytest.raises(UsageError):
            base.with_contact_loss(bad)


def test_named_seed_sets() -> None:
    """--seed takes a set's name or an integer; the reporting default is the held-out set,
    which is not the tuning set that every earlier grid ran on."""
    assert DEFAULT_SEED_SET == 'heldout'
    assert SEED_SETS['tuning'] == 0 and SEED_SETS['heldout'] != SEED_SETS['tuning']
    assert run_seed('tuning') == 0 and run_seed('heldout') == SEED_SETS['heldout']
    assert run_seed('7') == 7 and run_seed(7) == 7
    assert seed_set_name(0) == 'tuning' and seed_set_name(7) == 'seed 7'
    for bad in ('held_out', '-3', '1.5', ''):
        with pytest.raises(UsageError, match='--seed'):
            run_seed(bad)
    parsed = evaluate.build_parser().parse_args(['--policy', 'scripted', '--out', 'x'])
    assert parsed.seed == DEFAULT_SEED_SET


def test_summary_names_the_seed_set(scripted_run: Path) -> None:
    summary = json.loads((scripted_run / 'summary.json').read_text())
    assert summary['seed_set'] == 'seed 7' and summary['config']['seed'] == 7
    assert summary['runs'][0]['seed'] == 7 and summary['runs'][0]['seed_set'] == 'seed 7'


def test_a_folder_of_another_seed_says_so(scripted_run: Path, capsys) -> None:
    assert evaluate.main(['--policy', 'scripted', *GRID[:-3], '--no-progress', '--trials', '2',
                          '--seed', 'tuning', '--out', str(scripted_run)]) == 2
    assert 'only the run seed differs: it ran --seed 7' in capsys.readouterr().err


def test_each_protocol_has_its_grid_and_density_cap() -> None:
    """--protocol picks the default grid: the thesis' for thesis and project, the extended
    block for extended, which alone takes voids beyond the thesis' 40 %."""
    def grid(*extra: str) -> tuple:
        args = evaluate.build_parser().parse_args(['--policy', 'scripted', '--out', 'x',
                                                   *extra])
        return evaluate.check_args(args)[:2]

    from gaitnet_sim.protocol import PROTOCOLS
    from gaitnet_training.evaluation.spec import GRIDS, MAX_DENSITY

    assert set(GRIDS) == set(MAX_DENSITY) == set(PROTOCOLS)  # every protocol has both
    assert grid() == (THESIS_DENSITIES, THESIS_VELOCITIES)
    assert grid('--protocol', 'project') == (THESIS_DENSITIES, THESIS_VELOCITIES)
    assert grid('--protocol', 'extended') == (EXTENDED_DENSITIES, EXTENDED_VELOCITIES)
    assert min(EXTENDED_DENSITIES) > max(THESIS_DENSITIES)
    assert max(EXTENDED_VELOCITIES) > max(THESIS_VELOCITIES)
    assert grid('--protocol', 'extended', '--void-densities', '0.6') == ((0.6,),
                                                                         EXTENDED_VELOCITIES)
    with pytest.raises(UsageError, match='--protocol extended'):
        grid('--void-densities', '0.45')
    with pytest.raises(UsageError, match=r'\[0, 0.6\]'):
        grid('--protocol', 'extended', '--void-densities', '0.65')


def test_the_strip_is_long_enough_for_the_speed_and_unchanged_on_the_thesis_grid() -> None:
    from gaitnet_sim.terrain import TerrainConfig

    default = TerrainConfig(kind='strip', void_density=0.4, seed=3)
    for v in THESIS_VELOCITIES:
        assert strip_terrain(0.4, v, 20.0, 3) == default  # the thesis rows' terrain
    for v in (*THESIS_VELOCITIES, *EXTENDED_VELOCITIES, 0.3):
        t = strip_terrain(0.5, v, 20.0, 3)
        t.validate()
        # spawn at the platform's centre, 25 % faster than commanded, still on the strip
        assert t.strip_length - t.platform_length / 2 > 1.25 * v * 20.0
        assert (t.strip_length > default.strip_length) == (v > max(THESIS_VELOCITIES))


def test_an_extended_episode_runs_on_its_longer_denser_strip(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from gaitnet_training.evaluation import runner, spec

    # a 1 s episode needs no longer strip: a larger margin makes it need one
    monkeypatch.setattr(spec, 'STRIP_EXTRA_M', 6.0)
    out = tmp_path / 'ext'
    assert evaluate.main(['--policy', 'scripted', '--protocol', 'extended', '--trials', '1',
                          '--void-densities', '0.55', '--velocities', '0.3', '--duration', '1',
                          '--seed', '7', '--no-progress', '--out', str(out)]) == 0
    (row,) = rows_of(out)
    assert row['cell'] == 'd0.55_v0.30' and int(row['ticks']) > 0
    built = runner.WORKER['sim'].terrain.cfg  # the episode ran in this process
    assert (built.void_density, built.strip_length) == (0.55, 6.375)
    config = json.loads((out / 'config.json').read_text())
    assert config['protocol']['name'] == 'extended'
    assert config['protocol']['max_tilt'] == pytest.approx(0.3490658503988659)
