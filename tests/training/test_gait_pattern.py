"""Gait-pattern figures on hand-made swing schedules."""

from __future__ import annotations

import csv
from pathlib import Path

from gaitnet_training import gait_pattern as gp
import pytest

CRAWL = [0, 3, 1, 2]  # FL, RR, FR, RL


def crawl(n: int, period: float = 0.25, duration: float = 0.2) -> list[tuple[int, float, float]]:
    return [(CRAWL[i % 4], i * period, duration) for i in range(n)]


def test_crawl_is_regular_and_never_overlaps() -> None:
    g = gp.episode_pattern(crawl(12), end_time=3.0)
    assert (g.swings, g.overlapping, g.episodes_with_overlap) == (12, 0, 0)
    assert g.two_in_swing_s == 0.0
    assert g.order_regularity == pytest.approx(1.0)
    assert g.walking_s == pytest.approx(3.0)


def test_touchdown_at_the_next_lift_off_is_no_overlap() -> None:
    g = gp.episode_pattern([(0, 0.0, 0.2), (1, 0.2, 0.2)], end_time=1.0)
    assert g.overlapping == 0 and g.two_in_swing_s == pytest.approx(0.0)


def test_overlap_and_two_in_swing_time() -> None:
    # FL 0.0-0.2, FR 0.1-0.3, RL 0.15-0.25: three swings, two of them lift off mid-swing;
    # >= 2 legs in swing from 0.1 to 0.25 (three of them 0.15-0.2).
    swings = [(0, 0.0, 0.2), (1, 0.1, 0.2), (2, 0.15, 0.1)]
    g = gp.episode_pattern(swings, end_time=1.0)
    assert g.overlapping == 2 and g.episodes_with_overlap == 1
    assert g.two_in_swing_s == pytest.approx(0.15)
    assert g.two_in_swing_share == pytest.approx(0.15)
    assert g.overlap_share == pytest.approx(2 / 3)


def test_irregular_order_scores_below_a_cycle() -> None:
    legs = [0, 3, 1, 0, 2, 3, 1, 2, 0, 1, 3, 2]
    g = gp.episode_pattern([(leg, 0.3 * i, 0.2) for i, leg in enumerate(legs)], 4.0)
    # Successors: 0 -> {3, 2, 1}, 3 -> {1, 1, 2}, 1 -> {0, 2, 3}, 2 -> {3, 0}: modal
    # counts 1 + 2 + 1 + 1 = 5 of 11 pairs.
    assert g.order_regularity == pytest.approx(5 / 11)


def test_no_swings_and_pooling() -> None:
    empty = gp.episode_pattern([], end_time=2.0)
    assert empty.swings == 0 and empty.episodes == 1
    pooled = empty.add(gp.episode_pattern(crawl(8), end_time=2.0))
    assert (pooled.episodes, pooled.swings) == (2, 8)


@pytest.mark.parametrize('text', ['1:0.5', 'x:0.1:0.2', '1:nan:0.2', '1:0.1:-0.2'])
def test_bad_swing_records_are_refused(text: str) -> None:
    with pytest.raises(ValueError, match='swing record'):
        gp.parse_swings(text)


def write_results(folder: Path, swings: list[str]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    fields = ['cell', 'void_density', 'velocity', 'trial', 'seed', 'survived', 'reason', 'time',
              'ticks', 'swings']
    with (folder / 'results.csv').open('w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for i, text in enumerate(swings):
            w.writerow({'cell': 'd0.10_v0.10', 'void_density': '0.10', 'velocity': '0.10',
                        'trial': i, 'seed': 100 + i, 'survived': 1, 'reason': 'time_out',
                        'time': '2.000', 'ticks': 2000, 'swings': text})


def test_analyse_draws_the_overlap_and_removes_a_stale_figure(tmp_path: Path) -> None:
    write_results(tmp_path, ['0:0.000:0.200 3:0.250:0.200', '0:0.000:0.200 1:0.100:0.200'])
    pattern, fig = gp.analyse(tmp_path, 'test')
    assert pattern.episodes == 2 and pattern.episodes_with_overlap == 1
    assert fig is not None and fig.stat().st_size > 1000
    write_results(tmp_path, ['0:0.000:0.200 3:0.250:0.200'])
    _, fig = gp.analyse(tmp_path)
    assert fig is None and not (tmp_path / 'two_in_swing.png').exists()


def test_cli_errors_on_a_folder_without_results(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert gp.main([str(tmp_path)]) == 2
    assert 'no results.csv' in capsys.readouterr().err


def test_simultaneous_lift_offs_overlap() -> None:
    g = gp.episode_pattern(gp.parse_swings('0:1.000:0.300 1:1.000:0.300'), end_time=2.0)
    assert g.overlapping == 1 and g.two_in_swing_s == pytest.approx(0.3)


def test_read_rows_skips_partial_and_repeated_rows(tmp_path: Path) -> None:
    write_results(tmp_path, ['0:0.000:0.200', '1:0.000:0.200'])
    path = tmp_path / 'results.csv'
    lines = path.read_text().splitlines()
    # the first episode again, then a row cut off while it was being written
    path.write_text('\n'.join([*lines, lines[1], lines[2][:12]]) + '\n')
    before = path.read_text()
    rows = gp.read_rows(tmp_path)
    assert [r['trial'] for r in rows] == ['0', '1']
    assert path.read_text() == before  # read-only: a running evaluation may append
