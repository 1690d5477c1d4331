"""The PPO environment benchmark runs end to end (tiny sizes; benchmarks measure, tests
never time)."""

from __future__ import annotations

import pytest

from bench import bench_env
from bench.harness import Results


@pytest.mark.slow
def test_bench_env_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    for name, value in (('BATCHES', {2: 1}), ('WORKER_RUN', (2, 2, 1)), ('OLD_ROBOTS', 1),
                        ('OLD_STEPS', 1), ('WARMUP', 1), ('NUM_ENVS', 2), ('STEPS', 2),
                        ('UPDATE_DECISIONS', 4), ('UPDATE_REPEATS', 1), ('PAIRS', 1)):
        monkeypatch.setattr(bench_env, name, value)
    results = Results()
    bench_env.run(results)
    names = [m.name for m in results.measurements]
    assert names == ['ppo env (new): 2 robots, 1 process',
                     'ppo env (new, mpc osqp): 2 robots, 1 process',
                     'ppo env (new): 2 robots, 2 processes',
                     f'ppo env (old {bench_env.OLD_COMMIT}): 1 robots, 1 process',
                     'ppo env: new 2 robots vs old, per process',
                     'ppo env: new 2 robots vs old, medians of 2 alternating runs',
                     'ppo update: 4 decisions, 1 thread(s)',
                     'ppo update: 4 decisions, 2 thread(s)']
    assert all(m.p50 > 0 for m in results.measurements)
    first = results.measurements[0].extra
    assert 'controller' in first and float(first['floor_per_s']) > 0
