"""training/failure_census.py: the classes of a failed episode, on hand-made traces."""

from __future__ import annotations

import math

from gaitnet_common.types import FootstepAction
from gaitnet_training import failure_census as fc
from gaitnet_training.trace_episode import Tick
import numpy as np
import pytest

INF = math.inf


def tick(t: float, swing=(0, 0, 0, 0), contact=(1, 1, 1, 1), dist=(INF,) * 4,
         rl_x: float = 0.0) -> Tick:
    feet = np.zeros((4, 3))
    feet[2, 0] = rl_x  # RL foot x, m
    return Tick(t, 0.28, 0.0, 0.0, 0.1, np.array(contact, dtype=bool),
                np.array(swing, dtype=bool), feet, list(dist), FootstepAction())


def test_a_stance_foot_that_landed_clear_and_slid_in() -> None:
    # RL swings, lands 3 cm from a void at t = 0.2, slides 3 cm into it by the end
    ticks = [tick(0.0, swing=(0, 0, 1, 0)), tick(0.04, swing=(0, 0, 1, 0)),
             tick(0.2, dist=(INF, INF, 0.03, INF)), tick(0.24, dist=(INF, INF, 0.02, INF),
                                                           rl_x=0.01)]
    end = tick(0.3, dist=(INF, INF, 0.0, INF), rl_x=0.03)
    out = fc.classify(ticks, end, 'foot_in_void')
    assert out['class'] == 'slid_into_void' and out['leg'] == 2
    assert float(out['touchdown_void_dist']) == pytest.approx(0.03)
    assert float(out['slide']) == pytest.approx(0.03)
    assert out['unloaded'] is False


def test_an_edge_landing_a_swing_into_a_void_and_a_tip_over() -> None:
    ticks = [tick(0.0, swing=(0, 0, 1, 0)), tick(0.2, dist=(INF, INF, 0.004, INF))]
    end = tick(0.3, dist=(INF, INF, 0.0, INF))
    assert fc.classify(ticks, end, 'foot_in_void')['class'] == 'landed_at_edge'
    end = tick(0.3, swing=(0, 0, 1, 0), dist=(INF, INF, 0.0, INF))
    assert fc.classify(ticks, end, 'foot_in_void')['class'] == 'swing_into_void'
    # FL (stance) loses contact for two planner ticks before the robot rolls over
    ticks = [tick(0.0), tick(0.04, contact=(0, 1, 1, 1)), tick(0.08, contact=(0, 1, 1, 1))]
    out = fc.classify(ticks, tick(0.1), 'bad_orientation')
    assert out['class'] == 'tipped_over' and out['unloaded'] is True
    # The sim saw a foot in a void that the trace puts over no void cell.
    assert fc.classify(ticks, tick(0.1), 'foot_in_void')['class'] == 'void_unlocated'


def test_not_an_evaluation_folder_exits_2(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        fc.main([str(tmp_path)])
    assert exc.value.code == 2
    assert 'not an evaluate.py output folder' in capsys.readouterr().err


def test_census_reruns_the_failures_of_an_evaluation(tmp_path, capsys) -> None:
    import csv

    from gaitnet_training.evaluation import cli as evaluate

    out = tmp_path / 'eval'
    # Without the stance hold and the contact-loss rule, under the project protocol: the
    # controller before them fails often enough in 4 s on these seeds (the census re-runs
    # with the folder's own settings and protocol, which must then be the same).
    assert evaluate.main(['--policy', 'scripted', '--void-densities', '0.4', '--velocities',
                          '0.2', '--duration', '4', '--trials', '3', '--no-progress',
                          '--stance-hold', '0,0', '--contact-loss', '0', '--protocol',
                          'project', '--seed', 'tuning',
                          '--out', str(out)]) == 0
    with (out / 'results.csv').open() as f:
        rows = list(csv.DictReader(f))
    failed = [r for r in rows if r['survived'] == '0']
    assert failed, 'the scripted policy survived every 40 % episode: pick a harder cell'
    assert fc.main([str(out)]) == 0
    with (out / 'failure_census.csv').open() as f:
        census = list(csv.DictReader(f))
    assert [(c['trial'], c['reason']) for c in census] == \
        [(r['trial'], r['reason']) for r in failed]
    assert all(c['class'] in fc.CLASSES for c in census)
    assert f'{len(failed)} failures: ' in capsys.readouterr().out

    # a results.csv that the re-run does not reproduce is an error, not a census
    for r in rows:
        if r is failed[0]:
            r['time'] = '1.234'
    with (out / 'results.csv').open('w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    assert fc.main([str(out)]) == 1
    assert 'not the same episode' in capsys.readouterr().err
