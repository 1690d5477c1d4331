"""The PPO environment benchmark runs end to end (tiny sizes; benchmarks measure, tests
never time)."""

from __future__ import annotations

import pytest

from bench import bench_env
from bench.harness import Results


def test_bench_env_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    for name, value in (('NUM_ENVS', 2), ('WARMUP_STEPS', 1), ('STEPS', 2),
                        ('UPDATE_DECISIONS', 4), ('UPDATE_REPEATS', 1)):
        monkeypatch.setattr(bench_env, name, value)
    results = Results()
    bench_env.run(results)
    names = [m.name for m in results.measurements]
    assert names == ['ppo env: 2 robots, one decision step',
                     'ppo env: decisions per second (1 process)',
                     'ppo update: 4 decisions, 1 thread(s)',
                     'ppo update: 4 decisions, 2 thread(s)']
    assert all(m.p50 > 0 for m in results.measurements)
    assert 'controller' in results.measurements[0].extra
