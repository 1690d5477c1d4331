"""The planner benchmark runs end to end (tiny sizes; benchmarks measure, tests never time)."""

from __future__ import annotations

import pytest

from bench import bench_planner
from bench.harness import Results


def test_bench_planner_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    for name, value in (('N_DECISIONS', 3), ('BATCH', 2), ('N_BATCH_STEPS', 2),
                        ('N_IN_A_ROW', 3)):
        monkeypatch.setattr(bench_planner, name, value)
    results = Results()
    bench_planner.run(results)
    names = [m.name for m in results.measurements]
    assert 'planner.decision gaitnet top_k=8 (1 thread)' in names
    assert any(n.startswith('planner.batch rollout step N=2') for n in names)
    assert all(m.p50 > 0 for m in results.measurements)
