"""Cost-map collection throughput: search iterations (= samples) per core-minute of
training/collect_costmaps.py, the new collector on the batched rollout engine against the
old one, side by side in one run.

Each collector runs in its own process (bench/costmap_rate.py) for ITERATIONS iterations of
the same seeded search (a fresh tree: its root, then its nodes), timed in process CPU
seconds of new_root + run_iteration (the engine's set-up, e.g. building its sims, is
reported apart as setup_cpu_s):
- the old collector: training/collect_costmaps.py of commit OLD_COMMIT (100 rollouts one
  after another on one Go1Sim + Controller), from a temporary git worktree whose
  gaitnet_control, gaitnet_sim and gaitnet_planner come first on PYTHONPATH;
- the new one at --batch 100 and 25 with the default controller (DAQP MPC);
- the new one with --mpc-solver osqp (the MPC's other solver);
then the ratios new / old (target >= 5x), how far the first sample's factors of each new
run are from the old one's (same root, same footsteps), and each new run's ceiling: the old
collector's search CPU over the new one's CPU inside MuJoCo's step alone (the same steps
cost the same wherever they run, so no collector doing them can beat that ratio).
"""

from __future__ import annotations

import json
from pathlib import Path
import sys

import numpy as np

from bench.harness import Results, old_checkout, run_json, summarize

ROOT = Path(__file__).resolve().parents[1]
OLD_COMMIT = '971c442'  # main before the batched engine: one rollout after another
ITERATIONS = 3  # search iterations per collector (the first one expands the root)
SEED = 0
NEW_RUNS = {'new, batch 100': ['--batch', '100'],
            'new, batch 25': ['--batch', '25'],
            'new, batch 100, osqp': ['--batch', '100', '--mpc-solver', 'osqp']}
RATE_TIMEOUT_S = 1800  # one costmap_rate run


def run(results: Results) -> None:
    old = _old_rate()
    if old is not None:
        _report(results, f'costmaps (old {OLD_COMMIT})', old)
    for name, extra in NEW_RUNS.items():
        new = _rate(ROOT, extra)
        _report(results, f'costmaps ({name})', new)
        if old is not None:
            results.add(summarize(f'costmaps: {name} vs old, per core-minute',
                                  np.array([new['per_core_min'] / old['per_core_min']]), 'x',
                                  target='>= 5x',
                                  first_factors_max_rel=_max_rel(new, old)))
            # The most any collector could gain over the old one doing the same MuJoCo
            # steps: the old one's search CPU over this one's physics CPU alone.
            results.add(summarize(f'costmaps: {name}, ceiling (old cpu / new physics cpu)',
                                  np.array([old['cpu_s'] / new['physics_cpu_s']]), 'x',
                                  physics_share=f'{new["physics_cpu_s"] / new["cpu_s"]:.0%}'))


def _report(results: Results, name: str, r: dict) -> None:
    print(f'{name}: ' + json.dumps({k: v for k, v in r.items() if k != 'first_factors'}),
          flush=True)
    results.add(summarize(name, np.array([r['per_core_min']]), '1/min',
                          iterations=r['iterations'], n_samples=r['samples'],
                          cpu_s=round(r['cpu_s'], 1),
                          physics_cpu_s=round(r.get('physics_cpu_s', float('nan')), 1),
                          setup_cpu_s=round(r['setup_cpu_s'], 1),
                          factors_sha=r['factors_sha']))


def _max_rel(a: dict, b: dict) -> str:
    """Largest relative difference of two runs' first-sample factors (and failure match)."""
    fa = np.array([np.nan if v is None else v for v in a['first_factors']])
    fb = np.array([np.nan if v is None else v for v in b['first_factors']])
    if fa.shape != fb.shape or fa.size == 0:
        return 'n/a'
    same_failed = bool(np.array_equal(np.isnan(fa), np.isnan(fb)))
    ok = ~np.isnan(fa) & ~np.isnan(fb)
    rel = np.abs(fa[ok] - fb[ok]) / np.maximum(np.abs(fb[ok]), 1e-12)
    worst = float(rel.max()) if rel.size else 0.0
    return f'{worst:.1e}' + ('' if same_failed else ' (failed cells differ)')


def _rate(root: Path, extra: list[str], env: dict | None = None) -> dict:
    cmd = [sys.executable, str(ROOT / 'bench' / 'costmap_rate.py'), '--training',
           str(root / 'training'), '--iterations', str(ITERATIONS), '--seed', str(SEED)]
    if extra:
        cmd += ['--', *extra]
    return run_json(cmd, env, RATE_TIMEOUT_S)


def _old_rate() -> dict | None:
    """The old collector's rate, from a temporary worktree of OLD_COMMIT (None without git)."""
    with old_checkout(ROOT, OLD_COMMIT) as old:
        if old is None:
            return None
        tree, env = old
        return _rate(tree, [], env=env)
