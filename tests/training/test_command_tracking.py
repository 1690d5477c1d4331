"""training/track_commands.py (gaitnet_training.command_tracking): the velocity measurement
on known motions, and a tiny table end to end with its resume and argument checks."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from gaitnet_training import command_tracking as ct
import pytest


def test_measured_velocities_of_a_circle_and_a_side_step() -> None:
    # 0.1 m/s forward while turning at 0.3 rad/s: a circle of radius 1/3 m, from t = 1 s
    v, w = 0.1, 0.3
    ts = [0.04 * k for k in range(301)]
    circle = [(t, v / w * math.sin(w * t), v / w * (1 - math.cos(w * t)), w * t) for t in ts]
    walk, vx, vy, wz = ct.measured([(0.0, 5.0, 5.0, 0.0), *circle[25:]], since=1.0)
    assert walk == pytest.approx(ts[-1] - 1.0)
    assert vx == pytest.approx(v, rel=1e-3) and abs(vy) < 1e-3 and wz == pytest.approx(w)
    # facing +y (yaw pi/2) and moving -x in the world: +0.1 m/s to the robot's left
    side = [(t, -0.1 * t, 0.0, math.pi / 2) for t in ts]
    _, vx, vy, wz = ct.measured(side, since=0.0)
    assert abs(vx) < 1e-9 and vy == pytest.approx(0.1) and abs(wz) < 1e-9
    # the yaw is unwrapped across +-pi
    spin = [(t, 0.0, 0.0, math.remainder(0.3 * t + 3.0, 2 * math.pi)) for t in ts]
    assert ct.measured(spin, since=0.0)[3] == pytest.approx(0.3)
    assert math.isnan(ct.measured(side[:1], since=0.0)[1])
    assert math.isnan(ct.measured(side, since=math.nan)[1])  # never walked


def test_a_tiny_table_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / 'trk'
    args = ['--policy', 'scripted', '--vx', '0.1', '--vy', '0', '--wz', '0,0.3',
            '--terrains', 'flat', '--episodes', '1', '--duration', '2.5', '--seed', '5',
            '--out', str(out)]
    assert ct.main([*args, '--doc', str(tmp_path / 'doc.md')]) == 0
    with (out / 'tracking.csv').open(newline='') as f:
        rows = list(csv.DictReader(f))
    assert [(r['wz_cmd'], r['survived']) for r in rows] == [('0.00', '1'), ('0.30', '1')]
    turned = float(rows[1]['wz'])
    assert 0.15 < turned < 0.45  # the scripted crawl turns (the controller follows w_z)
    text = (out / 'tracking.md').read_text()
    assert '| flat | 0.10 | 0.00 | 0.30 | 1/1 |' in text
    assert 'yaw rate within 30 % of the command in' in text
    assert (tmp_path / 'doc.md').read_text().startswith('# Command tracking')
    # a rerun resumes (nothing new to run); another config is refused; --doc is kept
    assert ct.main(args) == 0
    with (out / 'tracking.csv').open(newline='') as f:
        assert len(list(csv.DictReader(f))) == 2
    assert ct.main([*args[:-2], '--duration', '3', '--out', str(out)]) == 2
    with pytest.raises(SystemExit):
        ct.main([*args, '--doc', str(tmp_path / 'doc.md')])


@pytest.mark.parametrize('bad', [['--vx', '0.3'], ['--wz', '0.5'], ['--terrains', 'stairs'],
                                 ['--episodes', '0'], ['--policy', 'nope']])
def test_bad_arguments(bad: list[str], tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        ct.main(['--policy', 'scripted', '--out', str(tmp_path / 'x'), *bad])
    assert exc.value.code == 2
    assert not (tmp_path / 'x').exists()


def test_workers_write_the_rows_of_one_process(tmp_path: Path) -> None:
    """--workers fans the batches out; the driver writes the same rows (order aside)."""
    args = ['--policy', 'scripted', '--vx', '0.1', '--vy', '0', '--wz', '0,-0.3',
            '--terrains', 'flat', '--episodes', '1', '--duration', '2', '--batch', '1']

    def rows(name: str, *extra: str) -> list[dict[str, str]]:
        assert ct.main([*args, *extra, '--out', str(tmp_path / name)]) == 0
        with (tmp_path / name / 'tracking.csv').open(newline='') as f:
            return sorted(csv.DictReader(f), key=lambda r: r['wz_cmd'])

    one, two = rows('one'), rows('two', '--workers', '2')
    assert len(one) == 2 and one == two


def test_paired_with_another_tracking_folder(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """--paired-with on a finished run: no new episode, the pairs at the end of tracking.md;
    a folder that would not pair is refused before anything is written."""
    def args(out: Path, duration: str = '2', protocol: str = 'thesis') -> list[str]:
        return ['--policy', 'scripted', '--vx', '0.1', '--vy', '0', '--wz', '0', '--terrains',
                'flat', '--episodes', '1', '--duration', duration, '--protocol', protocol,
                '--out', str(out)]

    a, b = tmp_path / 'a', tmp_path / 'b'
    assert ct.main(args(a)) == 0 and ct.main(args(b)) == 0
    assert ct.main([*args(a), '--paired-with', str(b)]) == 0
    assert len(ct.read_rows(a)) == 1
    text = (a / 'tracking.md').read_text()
    assert '| flat | 1 | 0 | 0 | 1 |' in text and 'only b (`scripted' in text
    (tmp_path / 'empty').mkdir()
    x = tmp_path / 'x'
    for argv, target, why in [(args(x, duration='3'), b, 'duration 2.0 (this run: 3.0)'),
                              (args(x, protocol='project'), b, 'protocol thesis'),
                              ([*args(x), '--seed', '9'], b, 'seed'),
                              (args(x), tmp_path / 'empty', 'not a tracking folder'),
                              (args(a), a, 'own --out')]:
        with pytest.raises(SystemExit) as exc:
            ct.main([*argv, '--paired-with', str(target)])
        assert exc.value.code == 2 and why in capsys.readouterr().err
    assert not (tmp_path / 'x').exists()


def test_paired_counts_the_episodes_only_one_policy_survived() -> None:
    def row(terrain: str, episode: int, survived: int, seed: int = 7) -> dict[str, str]:
        return {'terrain': terrain, 'vx_cmd': '0.10', 'vy_cmd': '0.00', 'wz_cmd': '0.30',
                'episode': str(episode), 'seed': str(seed), 'survived': str(survived)}

    a = [row('flat', 0, 1), row('flat', 1, 1), row('flat', 2, 0), row('voids', 0, 0),
         row('voids', 1, 1, seed=8)]
    b = [row('flat', 0, 0), row('flat', 1, 1), row('flat', 2, 1), row('voids', 0, 1),
         row('voids', 1, 0, seed=9)]  # another seed: not a pair
    assert ct.paired(a, b) == {'flat': (3, 1, 1), 'voids': (1, 0, 1)}
    text = ct.paired_text('A', 'B', Path('results/b'), ct.paired(a, b))
    assert '| flat | 3 | 1 | 1 | 1 |' in text and '| voids | 1 | 0 | 1 | 1 |' in text
