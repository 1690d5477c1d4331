"""training/trace_episode.py: one evaluation episode, traced per planner tick."""

from __future__ import annotations

from gaitnet_training import trace_episode
import pytest


def test_trace_prints_every_planner_tick_and_the_episode_end(capsys) -> None:
    code = trace_episode.main(['--policy', 'scripted', '--void-density', '0.2', '--velocity',
                               '0.1', '--trial', '3', '--duration', '1.5', '--since', '1.0',
                               '--seed', 'tuning'])
    assert code == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith('scripted+hold: void density 0.2, 0.1 m/s, trial 3 (episode seed ')
    ticks = [float(line.split()[0]) for line in out[2:-1]]
    assert ticks == pytest.approx([1.0 + 0.04 * k for k in range(len(ticks))])
    assert ticks[-1] == pytest.approx(1.48)  # 25 Hz from --since to the end
    assert all('->' in line for line in out[2:-1])
    assert out[-1].startswith('end: time_out at 1.500 s')


def test_void_distance_is_zero_over_a_void_and_inf_far_from_one() -> None:
    from gaitnet_sim.terrain import Terrain, TerrainConfig
    import numpy as np

    terrain = Terrain(TerrainConfig(kind='strip', void_density=0.3, seed=1))
    i, j = np.argwhere(~terrain.solid)[0]
    assert trace_episode.void_distance(terrain, *terrain.cell_center(i, j)) == 0.0
    # from the middle of the void's edge, 3 cm into the solid neighbour (if it is solid)
    x, y = terrain.cell_center(i, j)
    if terrain.solid[i - 1, j] and terrain.solid[i - 1, j - 1] and terrain.solid[i - 1, j + 1]:
        d = trace_episode.void_distance(terrain, x - terrain.cell_size / 2 - 0.03, y)
        assert d == pytest.approx(0.03, abs=trace_episode.EDGE_STEP_M)
    flat = Terrain(TerrainConfig(kind='flat'))
    assert trace_episode.void_distance(flat, 0.0, 0.0) == float('inf')


@pytest.mark.parametrize('argv, message', [
    (['--policy', 'nope', '--void-density', '0.1', '--velocity', '0.1', '--trial', '0'],
     'unknown policy'),
])
def test_bad_policy_is_a_message_and_exit_2(argv, message, capsys) -> None:
    assert trace_episode.main(argv) == 2
    assert message in capsys.readouterr().err


def test_bad_arguments_exit_2(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        trace_episode.main(['--policy', 'scripted', '--void-density', '0.9', '--velocity',
                            '0.1', '--trial', '0'])
    assert exc.value.code == 2
    assert 'must be in [0, 0.4]' in capsys.readouterr().err
